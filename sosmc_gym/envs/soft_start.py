r"""Soft start for any policy: track a reference prefiltered from the robot's measured initial state (SPEC 9).

:class:`SoftStart` wraps a policy (a reference controller, the ILC, an SB3 agent, a callable) so that it tracks
``q_f = q_d + e_0`` instead of ``q_d``, with the start error ``e_0`` of
:mod:`sosmc_gym.controllers.prefilter` (critically damped at the rate ``lam``, started at the robot's measured
offsets, so ``q_f(0) = q(0)`` and ``q_dot_f(0) = q_dot(0)``). It is the policy's own choice: the env, its
reference, its reward and the benchmark metric (the RMS against ``q_d``) are not touched.

>>> from sosmc_gym import evaluate
>>> from sosmc_gym.controllers import AdaptiveSOSMC
>>> from sosmc_gym.envs.soft_start import SoftStart
>>> res = evaluate(SoftStart(AdaptiveSOSMC(gamma=100.0), lam=10.0))     # doctest: +SKIP

Where the filter acts:

- **Policies of the env's own observations** (the controllers, the ILC, a callable, a plain SB3 model of
  ``RTRobot-v0``): in the policy, on the observation it is given
  (:class:`~sosmc_gym.controllers.prefilter.SoftStartFilter`), one row or a batch of rows (``compute(obs,
  episode_start)`` of the batched controllers; each row records its own offsets where its ``episode_start`` is
  True). Time is counted in calls, one per sample.
- **Agents with their own task wrappers** (a :class:`~sosmc_gym.policies.agents.LoadedAgent`: residual agents,
  whose base controller runs inside the env, and direct ones): in the env, beneath the agent's wrappers
  (:meth:`SoftStart.wrap_env` puts a :class:`SoftStartObservation` directly on the RTRobot env, then the agent's
  own wrappers on top). So a residual agent's base controller tracks ``q_f`` and the agent's features hold the
  filtered reference and errors. Time is the env's own sample time ``t = k Ts``.

The batched residual and direct tasks (:class:`~sosmc_gym.envs.residual_vec.RTRobotResidualVectorEnv`, used by
the suite's batched agent runs) build their features inside the vector env and have no hook for a prefilter
yet: :meth:`SoftStart.predict` of an agent refuses to run unless :meth:`SoftStart.wrap_env` has wrapped its env.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..controllers import ReferenceController
from ..controllers.prefilter import SoftStartFilter, check_lam, filtered_observation, initial_offsets
from ..errors import SosmcError
from ..sim.kernel import N_OBS
from .wrappers import ResidualAction, ScaledObservation


def _rt(env: gym.Env) -> Any:
    from .env import RTRobotEnv

    base = getattr(env, "unwrapped", env)
    if not isinstance(base, RTRobotEnv):
        raise SosmcError(f"env must be an RTRobot environment, got {type(base).__name__}")
    return base


class SoftStartObservation(gym.Wrapper):
    """The env-side soft start: the RTRobot observation with the filtered reference in place of ``q_d``.

    At every reset it records ``dq = q - q_d`` and ``dv = q_dot - q_dot_d`` from the first observation (as
    ``-qbar``, ``-qbar_dot``: :func:`~sosmc_gym.controllers.prefilter.initial_offsets`); every observation then
    has ``q_f, q_dot_f, q_ddot_f`` in entries 4 to 9 and ``q_f - q``, ``q_dot_f - q_dot`` in entries 10 to 13, at
    the env's own time ``t = k Ts`` (:func:`~sosmc_gym.controllers.prefilter.filtered_observation`). Rewards,
    ``info`` (its ``q_d`` and ``qbar`` are the true ones), the env's reference table and its metric are
    unchanged. It must wrap an env that emits the RTRobot observation (14 entries): put it beneath a
    :class:`~sosmc_gym.envs.wrappers.ResidualAction` (the base controller and the residual features then see the
    filtered reference), never above one.

    Parameters
    ----------
    env : gym.Env
        An RTRobot env (possibly in a time limit or another wrapper that keeps its observation).
    lam : float or array_like, shape (2,)
        Rate of the start error's double pole per joint [1/s], finite and > 0.
    """

    def __init__(self, env: gym.Env, lam: Any) -> None:
        super().__init__(env)
        self._rt = _rt(env)
        e: Any = env
        while isinstance(e, gym.Wrapper):
            if isinstance(e, (ResidualAction, ScaledObservation)):
                raise SosmcError(f"SoftStartObservation filters the RTRobot observation: it goes beneath the "
                                 f"{type(e).__name__}, not on top of it")  # fmt: skip
            e = e.env
        if getattr(env.observation_space, "shape", None) != (N_OBS,):
            raise SosmcError(f"SoftStartObservation needs an env of the RTRobot observation ({N_OBS} entries), got "
                             f"observation shape {getattr(env.observation_space, 'shape', None)}")  # fmt: skip
        lam_a = check_lam(lam)
        if lam_a.ndim != 1:
            raise SosmcError(f"lam of one env must be a scalar or one value per joint (2,), got shape {lam_a.shape}")
        self.lam = lam_a
        self._dq = np.zeros(2)
        self._dv = np.zeros(2)

    @property
    def offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """``(dq, dv)`` recorded at the last reset [m, rad], [m/s, rad/s] (copies)."""
        return self._dq.copy(), self._dv.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._dq, self._dv = initial_offsets(obs)
        return self._filtered(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._filtered(obs), reward, terminated, truncated, info

    def _filtered(self, obs: np.ndarray) -> np.ndarray:
        return filtered_observation(obs, self._rt.t, self._dq, self._dv, self.lam)


class SoftStart:
    """A policy that tracks the soft-start reference ``q_f = q_d + e_0`` instead of ``q_d`` (SPEC section 9).

    Parameters
    ----------
    policy : object
        The wrapped policy: a reference controller (``compute``, ``act``, ``predict``), the ILC, an object with
        SB3's ``predict``, a callable ``obs -> action``, or an agent with ``wrap_env`` (the filter then acts in
        the env: see :mod:`sosmc_gym.envs.soft_start`).
    lam : float or array_like
        Rate of the start error's double pole [1/s]: a scalar, one per joint (2,), or, for a batch of ``N`` rows
        of a policy of the env's own observations, one per row (N, 1) / (N, 2). Finite and > 0.
    Ts : float, optional
        Sample time [s] until :meth:`bind_env` sets the env's; by default the wrapped policy's ``Ts`` (a reference
        controller's, the ILC's controller's).

    Notes
    -----
    What it knows: the first observation of each episode (its measured ``q``, ``q_dot`` and the reference
    there) and the sample count since; nothing of the plant. Cost per step: one ``exp`` and a dozen
    multiply-adds per joint, on top of the wrapped policy. A zero offset (the robot started on the reference
    at its velocity) leaves every observation bit for bit as it was: the wrapped policy acts exactly as alone.
    Attributes it does not define (``theta_hat``, ``s``, ``u_max``, ...) are read from the wrapped policy.
    """

    def __init__(self, policy: Any, lam: Any, Ts: float | None = None) -> None:
        if policy is None or not (hasattr(policy, "predict") or callable(policy)):
            raise TypeError(f"policy must have predict(obs) or be callable, got {type(policy).__name__}")
        self.policy = policy
        self.lam = check_lam(lam)
        self.in_env = hasattr(policy, "wrap_env")  # an agent of its own task wrappers: the filter goes in the env
        if self.in_env and self.lam.ndim != 1:
            raise SosmcError(f"lam of an agent (filtered in its env) must be a scalar or one value per joint (2,), "
                             f"got shape {self.lam.shape}")  # fmt: skip
        if Ts is None:
            Ts = getattr(policy, "Ts", None)
            if Ts is None:
                Ts = getattr(getattr(policy, "controller", None), "Ts", None)
        self.filter = SoftStartFilter(self.lam, Ts)
        self._env_wrapped = False

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or "policy" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.__dict__["policy"], name)

    def __repr__(self) -> str:
        return f"SoftStart({self.policy!r}, lam={self.lam.tolist()})"

    # -- configuration ---------------------------------------------------
    def bind_env(self, env: Any) -> None:
        """Take the env's sample time and bind the wrapped policy (if it binds); a wrapped reference controller
        without an estimate of its own then follows the env's context, as :func:`sosmc_gym.evaluate` has a bare
        one do (:meth:`~sosmc_gym.controllers.base.ReferenceController.follow_context`)."""
        rt = _rt(env)
        self.filter.Ts = float(rt.Ts)
        if hasattr(self.policy, "bind_env"):
            self.policy.bind_env(env)
        if isinstance(self.policy, ReferenceController):
            self.policy.follow_context(rt.context)

    def wrap_env(self, env: gym.Env) -> gym.Env:
        """The env the policy acts in: for an agent with ``wrap_env``, a :class:`SoftStartObservation` on the
        RTRobot env beneath the agent's own wrappers; for any other policy ``env`` itself (the filter acts on
        the policy's observations)."""
        if not self.in_env:
            return env
        e: Any = env
        while isinstance(e, gym.Wrapper):
            if isinstance(e, SoftStartObservation):
                raise SosmcError("env already has a SoftStartObservation: a soft start wraps the bare RTRobot env")
            if isinstance(e, (ResidualAction, ScaledObservation)):
                raise SosmcError(f"SoftStart of an agent needs the RTRobot env without the agent's wrappers (got one "
                                 f"with a {type(e).__name__}): the prefilter goes beneath them")  # fmt: skip
            e = e.env
        wrapped = self.policy.wrap_env(SoftStartObservation(env, self.lam))
        self._env_wrapped = True
        return wrapped

    def params(self) -> dict[str, Any]:
        """The wrapped policy's settings plus ``soft_start_lam`` [1/s]."""
        inner = self.policy.params() if hasattr(self.policy, "params") else {}
        return {**inner, "soft_start_lam": self.lam.tolist()}

    # -- acting ------------------------------------------------------------
    def reset(self) -> None:
        """Start an episode: the offsets are recorded at the next observation; the wrapped policy is reset."""
        self.filter.reset()
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def _check_env_side(self) -> None:
        if not self._env_wrapped:
            raise SosmcError("SoftStart of an agent filters in the env: run it through wrap_env(env) (as "
                             "sosmc_gym.evaluate does); the batched agent envs have no soft start")  # fmt: skip

    def filtered(self, obs: Any, episode_start: Any = None) -> np.ndarray:
        """The observation(s) the wrapped policy is given (advances the filter's clock); for a policy of the env's
        own observations only."""
        if self.in_env:
            raise SosmcError("SoftStart of an agent filters in its env (wrap_env), not its observations")
        return self.filter(obs, episode_start)

    def compute(self, obs: Any, episode_start: Any = None) -> np.ndarray:
        """The wrapped reference controller's command ``u`` [N, N m] for the filtered observation(s)."""
        if not hasattr(self.policy, "compute"):
            raise SosmcError(f"{type(self.policy).__name__} has no compute(): use act() or predict()")
        f = self.filtered(obs, episode_start)
        if episode_start is None:
            return self.policy.compute(f)
        return self.policy.compute(f, episode_start=episode_start)

    def act(self, obs: Any) -> np.ndarray:
        """The wrapped policy's action for the filtered observation(s) (its ``act``, else the callable or
        ``predict``)."""
        if self.in_env:
            self._check_env_side()
            return self.policy.predict(obs, deterministic=True)[0]
        f = self.filter(obs)
        if hasattr(self.policy, "act"):
            return self.policy.act(f)
        if callable(self.policy):
            return np.asarray(self.policy(f))
        return self.policy.predict(f, deterministic=True)[0]

    __call__ = act

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style ``predict`` of the wrapped policy on the filtered observation(s); ``episode_start`` marks the
        rows whose offsets are recorded here (and is passed on)."""
        if self.in_env:
            self._check_env_side()
            return self.policy.predict(observation, state=state, episode_start=episode_start,
                                       deterministic=deterministic)  # fmt: skip
        f = self.filter(observation, episode_start)
        if hasattr(self.policy, "predict"):
            return self.policy.predict(f, state=state, episode_start=episode_start, deterministic=deterministic)
        return np.asarray(self.policy(f)), None
