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
_VEC = "sosmc_gym.envs.vector_env:make_vector_env"  # native batched env for gym.make_vec (RTRobotVectorEnv)
# The environment truncates at its own horizon (two revolutions by default), so no TimeLimit.
_ENV = "sosmc_gym.envs.env:RTRobotEnv"
_register("RTRobot-v0", entry_point=_ENV, vector_entry_point=_VEC)  # robot with motors
_register("RTRobotRigid-v0", entry_point=_ENV, vector_entry_point=_VEC, kwargs={"rigid": True})
# SOSMC gamma=100 in the loop, the agent adds a bounded residual
_register("RTRobotResidual-v0", entry_point="sosmc_gym.envs.wrappers:make_residual_env",
          vector_entry_point="sosmc_gym.envs.residual_vec:make_residual_vector_env")  # batched residual env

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
