"""sosmc-gym: the RT-robot benchmark of adaptive second-order sliding mode control.

Importing the package registers the environments:

>>> import gymnasium as gym
>>> import sosmc_gym
>>> env = gym.make("RTRobot-v0")
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register, registry

from .controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly, make_controller
from .envs.env import RTRobotEnv
from .envs.evaluation import evaluate
from .sim.context import Choice, Context, ContextSpace, LogUniform, Uniform
from .sim.metrics import TrackingResult
from .sim.params import GainParams, MotorParams, PlantParams
from .sim.trajectories import Circle, FigureEight, Lissajous

try:
    __version__ = version("sosmc-gym")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"


def _register(env_id: str, **kwargs: object) -> None:
    if env_id not in registry:
        register(id=env_id, **kwargs)  # type: ignore[arg-type]


# --- The benchmark family -------------------------------------------------
# Every id: the default reward (RTRobotEnv, Rewards): the log tracking reward -log(1 + c), capped at its value at
# the divergence threshold, with divergence charged that cap for every remaining step (reward="quadratic",
# divergence_penalty=False give the former reward); the benchmark metric is the RMS, not the reward.
# max_episode_steps=None: the entry points put the env in a ContextTimeLimit, a TimeLimit at the horizon of the
# env's own context (n_steps: 400 by default; it follows reset(options={"context": ...})), so that gym.make(id,
# context=ctx) runs the whole horizon of any context and env.spec.max_episode_steps is that horizon; the env
# truncates itself on the same step. An explicit max_episode_steps for gym.make is honoured (Gymnasium's TimeLimit
# on top); gym.make_vec's vector entry points refuse one shorter than a row's horizon.
# reward_threshold stays None: "solved" means an RMS goal (the leaderboard's rho < 1 against SOSMC gamma = 100),
# and a return threshold would stand for it only loosely (the return mixes both errors through a log, and
# depends on reward_length_scale and the reward option).
_VEC = "sosmc_gym.envs.vector_env:make_vector_env"  # native batched env for gym.make_vec (RTRobotVectorEnv)
_ENV = "sosmc_gym.envs.env:make_env"  # RTRobotEnv in a ContextTimeLimit
_register("RTRobot-v0", entry_point=_ENV, vector_entry_point=_VEC, max_episode_steps=None)  # robot with motors
_register("RTRobotRigid-v0", entry_point=_ENV, vector_entry_point=_VEC, max_episode_steps=None,
          kwargs={"rigid": True})  # no motor dynamics (f = u)
# SOSMC gamma=100 in the loop, the agent adds a bounded residual
_register("RTRobotResidual-v0", entry_point="sosmc_gym.envs.wrappers:make_registered_residual_env",
          vector_entry_point="sosmc_gym.envs.residual_vec:make_residual_vector_env",  # batched residual env
          max_episode_steps=None)

__all__ = [
    "AdaptiveSOSMC",
    "Choice",
    "Circle",
    "ComputedTorquePD",
    "Context",
    "ContextSpace",
    "FigureEight",
    "GainParams",
    "Kelly",
    "Lissajous",
    "LogUniform",
    "MotorParams",
    "PlantParams",
    "RTRobotEnv",
    "TrackingResult",
    "Uniform",
    "__version__",
    "evaluate",
    "make_controller",
]
