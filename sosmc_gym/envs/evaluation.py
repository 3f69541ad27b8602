"""Run one episode of any policy on an RTRobot environment."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from ..sim.context import Context
from ..sim.metrics import TrackingResult


def _as_action_fn(policy: Any) -> Callable[[np.ndarray, bool], np.ndarray]:
    if hasattr(policy, "predict"):
        def act(obs: np.ndarray, start: bool) -> np.ndarray:
            action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
            return np.asarray(action)

        return act
    if callable(policy):
        return lambda obs, start: np.asarray(policy(obs))
    raise TypeError(f"policy must have predict(obs) or be callable, got {type(policy).__name__}")


def evaluate(
    policy: Any, env: gym.Env | None = None, seed: int | None = 0, context: Context | None = None, **env_kwargs: Any
) -> TrackingResult:
    """Run one episode of ``policy`` and return its :class:`TrackingResult`.

    >>> from sosmc_gym import evaluate
    >>> from sosmc_gym.controllers import AdaptiveSOSMC
    >>> from sosmc_gym.sim.context import Context
    >>> ctx = Context.from_alpha(2.0)
    >>> res = evaluate(AdaptiveSOSMC(gamma=100.0), context=ctx)  # starts from ctx.theta_hat0  # doctest: +SKIP

    Parameters
    ----------
    policy : object
        A reference controller, an SB3 model (anything with
        ``predict(obs, state, episode_start, deterministic)``), or a callable ``obs -> action``.
        A policy with ``wrap_env(env)`` has the env wrapped first (residual agents); one with
        ``bind_env(env)`` gets the env's ``Ts`` and ``u_max``; one with ``reset()`` is reset.
    env : gymnasium.Env, optional
        An RTRobot environment (possibly wrapped); built from ``context`` and ``env_kwargs`` if None.
    seed : int or None
        Seed of ``env.reset``.
    context : Context, optional
        The task (:class:`~sosmc_gym.sim.context.Context`): the env is ``RTRobotEnv(context=context,
        **env_kwargs)``. Not with ``env``. A reference controller built without an estimate of its own
        (neither ``alpha`` nor ``theta_hat0``) starts from the task's ``theta_hat0`` (this ``context``, or the
        given env's): :meth:`~sosmc_gym.controllers.base.ReferenceController.follow_context`, so that
        ``evaluate(AdaptiveSOSMC(), context=ctx)`` equals ``evaluate(AdaptiveSOSMC(theta_hat0=ctx.theta_hat0),
        context=ctx)``; a given estimate is kept. Other policies (agents, ILC, callables) set their own.
    **env_kwargs
        Arguments of :class:`~sosmc_gym.RTRobotEnv` when ``env`` is None (with ``context``: only the
        simulation options, e.g. ``rigid``, ``rtol``; the env refuses a task keyword such as ``plant``).

    Returns
    -------
    TrackingResult
        ``rms_r``, ``rms_phi`` (None if diverged), ``diverged`` and the time series.

    Raises
    ------
    TypeError
        ``context`` is not a Context, or ``context``/``env_kwargs`` are given together with ``env``.
    """
    from ..controllers.base import ReferenceController
    from .env import RTRobotEnv

    if context is not None and not isinstance(context, Context):
        raise TypeError(f"context must be a Context, got {type(context).__name__}")
    if env is None:
        env = RTRobotEnv(**env_kwargs) if context is None else RTRobotEnv(context=context, **env_kwargs)
    elif context is not None or env_kwargs:
        given = sorted(env_kwargs) + (["context"] if context is not None else [])
        raise TypeError(f"{', '.join(given)} given together with env (the env already has its task): pass one")
    base = env.unwrapped
    if not isinstance(base, RTRobotEnv):
        raise TypeError(f"env must be an RTRobot environment, got {type(base).__name__}")
    if hasattr(policy, "wrap_env"):  # e.g. a residual agent: its base controller runs in a wrapper
        env = policy.wrap_env(env)
    if hasattr(policy, "bind_env"):
        policy.bind_env(env)
    if isinstance(policy, ReferenceController):  # a controller without its own estimate starts from the task's
        policy.follow_context(base.context)
    if hasattr(policy, "reset"):
        policy.reset()
    act = _as_action_fn(policy)
    obs, _ = env.reset(seed=seed)
    start = True
    while True:
        obs, _, terminated, truncated, _ = env.step(act(obs, start))
        start = False
        if terminated or truncated:
            break
    return base.result()
