"""Evaluate one policy on a whole set of draws as one batch (suite 2.0).

Every draw ``j`` of a set is a :class:`~sosmc_gym.sim.context.Context` with an env seed; the scalar
protocol is ``evaluate(policy_for(ctx_j), context=ctx_j, seed=seed_j)``. This module computes the same
per-draw metrics with far fewer Python steps:

- **reference controllers** (:mod:`sosmc_gym.controllers`): one :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv`
  row per draw and one controller kernel call per sample for all rows, each row started from its
  draw's ``theta_hat0`` (:meth:`~sosmc_gym.controllers.base.ReferenceController.set_row_params`);
- **the frozen ILC** (:class:`~sosmc_gym.policies.ilc.ILCPolicy`): the same, its SOSMC rows from the
  estimate it learned and its feedforward ``u_ff[k]`` added to every row at sample ``k`` (only SOSMC
  past the end of its table, as the scalar policy does);
- **SB3 agents** (:class:`~sosmc_gym.policies.agents.LoadedAgent`): the batched env of their task
  (:class:`~sosmc_gym.envs.residual_vec.RTRobotResidualVectorEnv` with each row's base controller started from
  its draw's ``theta_hat0``, or :class:`~sosmc_gym.envs.residual_vec.RTRobotScaledVectorEnv` for a direct
  agent; :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` for a plain SB3 / RL Zoo model of the env's own
  observations) and one batched ``predict`` per sample (after the agent's VecNormalize statistics, if any);
  an agent without such an env (a base controller given as an
  object) runs one scalar env per draw, stepped in lockstep, still with one ``predict`` per sample;
- anything else (a user's callable): row by row, :func:`sosmc_gym.evaluate`.

Batched and scalar evaluation give the same per-draw metrics: bit for bit for the controllers and
the ILC (the vector env's rows are scalar envs bit for bit, the controller kernels are row-wise), to
the float32 rounding of a batched matrix product for the agents (``tests/test_suite2_batch.py``).

A policy that raises while it is built or acts fails every draw of the batch it was running
(``error_kind`` ``"build"`` or ``"episode"``), as a scalar run of each draw would have.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ...errors import SosmcError, error_text
from ...sim.context import Context
from ...sim.metrics import effort_stats

#: Keys of one draw's result (:func:`draw_result`).
RESULT_KEYS = ("rms_r", "rms_phi", "rms", "diverged", "divergence_time", "reason", "error", "error_kind", "rms_u",
               "chattering")


def draw_result(
    rms_r: float | None,
    rms_phi: float | None,
    diverged: bool,
    divergence_time: float | None = None,
    reason: str = "",
    error: str = "",
    error_kind: str = "",
    effort: tuple[Any, Any] | None = None,
) -> dict[str, Any]:
    """One draw's metrics: ``rms_r``, ``rms_phi``, ``rms = hypot`` [m] (None when diverged or failed),
    ``diverged``, ``divergence_time`` [s], ``reason``, ``error`` and ``error_kind`` (empty unless the policy
    raised), and the applied command's ``rms_u`` [N, N m] and ``chattering`` (its total variation per second
    [N/s, N m/s], :func:`sosmc_gym.sim.metrics.effort_stats`) from ``effort = (rms_u, chattering)``, None when
    the run did not succeed or recorded no commands."""
    ok = not diverged and not error and rms_r is not None and rms_phi is not None
    rms_u, chat = (None, None) if effort is None or not ok else ([float(v) for v in effort[0]],
                                                                  [float(v) for v in effort[1]])  # fmt: skip
    r = float(rms_r) if ok else None
    p = float(rms_phi) if ok else None
    return {
        "rms_r": r, "rms_phi": p, "rms": float(np.hypot(r, p)) if ok else None,
        "diverged": bool(diverged or error), "divergence_time": divergence_time, "reason": reason,
        "error": error, "error_kind": error_kind, "rms_u": rms_u, "chattering": chat,
    }  # fmt: skip


def failed_results(n: int, error: str, kind: str) -> list[dict[str, Any]]:
    """``n`` results of a policy that raised (``kind``: ``"build"``, ``"episode"``, ``"timeout"``)."""
    return [draw_result(None, None, True, None, f"policy error: {error}", error, kind) for _ in range(n)]


def _shared(contexts: Sequence[Context], attr: str) -> Any:
    values = {getattr(c, attr) for c in contexts}
    if len(values) != 1:
        raise SosmcError(f"a batch needs one {attr} for all its draws (the controllers' kernels share it), "
                         f"got {sorted(values)}")  # fmt: skip
    return values.pop()


def _check_batch(contexts: Sequence[Context], seeds: Sequence[int]) -> None:
    if not contexts:
        raise SosmcError("a batch needs at least one draw")
    if len(seeds) != len(contexts):
        raise SosmcError(f"one seed per draw: {len(contexts)} contexts, {len(seeds)} seeds")
    for c in contexts:
        if not isinstance(c, Context):
            raise TypeError(f"draws must be Contexts, got {type(c).__name__}")


def rollout_vector(
    act: Callable[[np.ndarray, np.ndarray, int], np.ndarray], contexts: Sequence[Context], seeds: Sequence[int],
    env: Any = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Run one vector env row per draw until every row's episode has ended; each row's metrics.

    ``act(obs (N, n_obs), episode_start (N,) bool, k)`` returns the actions ``(N, 2)`` for sample ``k``.
    A row whose episode ended keeps being stepped (auto-reset, its results already taken) until the
    longest episode of the batch ends. ``env`` (default ``RTRobotVectorEnv(N, context=contexts)``) may be
    any batched env of the package with those contexts (the residual or the direct task's).
    """
    from ...envs.vector_env import RTRobotVectorEnv

    _check_batch(contexts, seeds)
    n = len(contexts)
    env = RTRobotVectorEnv(n, context=list(contexts)) if env is None else env
    obs, _ = env.reset(seed=[int(s) for s in seeds])
    done = np.zeros(n, dtype=bool)
    out: list[dict[str, Any] | None] = [None] * n
    start = np.ones(n, dtype=bool)
    k = 0
    commands: list[np.ndarray] = []  # the applied command of every step, (N, 2) each
    while not done.all():
        actions = act(obs, start, k)
        obs, _, term, trunc, info = env.step(np.asarray(actions, dtype=np.float32))
        start[:] = False
        k += 1
        if "u" in info:
            commands.append(np.array(info["u"], dtype=np.float64))
        new = (term | trunc) & ~done
        for i in np.flatnonzero(new):
            dt = float(info["divergence_time"][i])
            rr, rp = float(info["rms_r"][i]), float(info["rms_phi"][i])
            diverged = bool(info["diverged"][i]) or not (math.isfinite(rr) and math.isfinite(rp))
            effort = None
            if len(commands) == k:  # row i's episode is the first k steps
                rms_u, _, chat = effort_stats(np.stack([c[i] for c in commands]), float(contexts[i].Ts))
                effort = (rms_u, chat)
            out[i] = draw_result(None if math.isnan(rr) else rr, None if math.isnan(rp) else rp, diverged,
                                 None if math.isnan(dt) else dt, str(info["reason"][i] or ""),
                                 effort=effort)  # fmt: skip
        done |= new
    env.close()
    return [r for r in out if r is not None]


def run_controller_batch(
    name: str, kwargs: dict[str, Any], contexts: Sequence[Context], seeds: Sequence[int]
) -> list[dict[str, Any]]:
    """A reference controller (:func:`~sosmc_gym.controllers.make_controller` ``name``, ``kwargs``) on every draw.

    Row ``j`` starts from ``contexts[j].theta_hat0`` (equal, bit for bit, to
    ``make_controller(name, theta_hat0=ctx.theta_hat0, **kwargs)`` on that draw alone). The draws must share
    ``Ts`` and ``u_max`` (the kernel's and the action scale's).
    """
    from ...controllers import make_controller
    from ...controllers.base import command_to_action

    _check_batch(contexts, seeds)
    Ts, u_max = _shared(contexts, "Ts"), _shared(contexts, "u_max")
    ctrl = make_controller(name, Ts=Ts, u_max=u_max, **kwargs)
    ctrl.set_row_params(theta_hat0=np.array([c.theta_hat0 for c in contexts]))
    ctrl.reset()

    def act(obs: np.ndarray, start: np.ndarray, k: int) -> np.ndarray:
        return command_to_action(ctrl.compute(obs, episode_start=start), u_max)

    return rollout_vector(act, contexts, seeds)


def run_frozen_ilc_batch(policy: Any, contexts: Sequence[Context], seeds: Sequence[int]) -> list[dict[str, Any]]:
    """A frozen :class:`~sosmc_gym.policies.ilc.ILCPolicy` on every draw: its SOSMC (gain ``policy.gamma``,
    estimate ``policy.theta_hat0``, else ``policy.alpha`` times the nominal, the same on every row: a frozen
    policy ignores the draws' ``theta_hat0``) plus ``u_ff[k]`` at sample ``k`` while ``k < len(u_ff)``."""
    from ...controllers import AdaptiveSOSMC
    from ...controllers.base import command_to_action

    _check_batch(contexts, seeds)
    Ts, u_max = _shared(contexts, "Ts"), _shared(contexts, "u_max")
    ctrl = AdaptiveSOSMC(gamma=policy.gamma, alpha=policy.alpha, theta_hat0=policy.theta_hat0, Ts=Ts, u_max=u_max)
    u_ff = np.asarray(policy.u_ff, dtype=np.float64)

    def act(obs: np.ndarray, start: np.ndarray, k: int) -> np.ndarray:
        u = ctrl.compute(obs, episode_start=start)
        if k < len(u_ff):
            u = u + u_ff[k]
        return command_to_action(u, u_max)

    return rollout_vector(act, contexts, seeds)


def agent_vector_env(agent: Any, contexts: Sequence[Context]) -> Any:
    """The batched env of ``agent``'s task on ``contexts``, or None if there is none.

    A direct agent: :class:`~sosmc_gym.envs.residual_vec.RTRobotScaledVectorEnv` (or, on the env's own
    observations, ``wrappers.observation == "raw"``: :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv`);
    a residual agent with a
    named base whose ``base_kwargs`` set at most ``gamma``, ``alpha`` and ``theta_hat0``:
    :class:`~sosmc_gym.envs.residual_vec.RTRobotResidualVectorEnv` on the agent's residual observation
    (``wrappers.observation``: ``"full"`` or an invariant one) with each row's base started from its
    context's ``theta_hat0`` (as the leaderboard starts a residual agent's base on each task).
    """
    from ...envs.residual_vec import RTRobotResidualVectorEnv, RTRobotScaledVectorEnv
    from ...envs.vector_env import RTRobotVectorEnv

    wrappers = (getattr(agent, "metadata", None) or {}).get("wrappers", {})
    res = wrappers.get("residual")
    if res is None and wrappers.get("observation", "scaled") == "raw":  # the env's own observations
        return RTRobotVectorEnv(len(contexts), context=list(contexts))
    if res is None:
        return RTRobotScaledVectorEnv(len(contexts), context=list(contexts))
    kw = dict(res.get("base_kwargs") or {})
    memory = {"history": int(wrappers["history"])} if wrappers.get("history") else {}
    if not isinstance(res.get("base"), str) or set(kw) - {"gamma", "alpha", "theta_hat0"}:
        return None
    return RTRobotResidualVectorEnv(len(contexts), base=res["base"], scale=tuple(res["scale"]), gamma=kw.get("gamma"),
                                    observation=wrappers.get("observation", "full"),
                                    context=list(contexts), **memory)  # fmt: skip


def run_agent_batch(agent: Any, contexts: Sequence[Context], seeds: Sequence[int]) -> list[dict[str, Any]]:
    """An SB3 agent (:class:`~sosmc_gym.policies.agents.LoadedAgent`) on every draw in its task's batched env
    (:func:`agent_vector_env`), one ``model.predict`` of all rows per sample; a residual agent's base starts
    from each draw's ``theta_hat0``. Agents without a batched task env run in lockstep
    (:func:`run_agent_lockstep`)."""
    from ...policies.agents import LoadedAgent

    _check_batch(contexts, seeds)
    env = agent_vector_env(agent, contexts)
    if env is None:
        def make(ctx: Context) -> Any:
            import copy

            meta = copy.deepcopy(agent.metadata)
            res = meta["wrappers"]["residual"]
            res["base_kwargs"] = {**res.get("base_kwargs", {}), "theta_hat0": tuple(ctx.theta_hat0)}
            return LoadedAgent(agent.model, meta, name=agent.name,
                               obs_normalization=getattr(agent, "obs_normalization", None))

        return run_agent_lockstep(make, contexts, seeds)

    state: list[Any] = [None]  # a recurrent model's LSTM state of all rows, passed back each sample (SB3's way)

    def act(obs: np.ndarray, start: np.ndarray, k: int) -> np.ndarray:
        # the agent's predict: its VecNormalize statistics (a plain SB3 / RL Zoo model) apply first; every row
        # is predicted at every sample (rollout_vector), so row i's state runs from its episode's start (k = 0,
        # episode_start True: zeros); a memoryless model returns None and ignores it
        actions, state[0] = agent.predict(obs, state=state[0], episode_start=start, deterministic=True)
        return actions

    return rollout_vector(act, contexts, seeds, env=env)


def run_agent_lockstep(
    make_agent: Callable[[Context], Any], contexts: Sequence[Context], seeds: Sequence[int]
) -> list[dict[str, Any]]:
    """SB3 agents (:class:`~sosmc_gym.policies.agents.LoadedAgent`) on every draw, one batched ``predict`` per sample.

    ``make_agent(ctx)`` returns the agent of one draw (e.g. a residual agent whose base controller starts
    from ``ctx.theta_hat0``); every draw's agent must share one SB3 model (only the wrappers differ). Each
    draw runs in its own scalar env, wrapped by its agent's ``wrap_env``, reset with its seed; the rows still
    running are stepped together and their wrapped observations go through one ``model.predict``. A recurrent
    model (RecurrentPPO, ``agent.is_recurrent``) predicts on every row at every sample instead (a finished
    row's last observation, its action unused), so that each row keeps its own LSTM state, carried from its
    episode's start.
    """
    from ...envs.env import RTRobotEnv

    _check_batch(contexts, seeds)
    agents = [make_agent(c) for c in contexts]
    model = agents[0].model
    if any(a.model is not model for a in agents):
        raise SosmcError("run_agent_lockstep needs one shared SB3 model for all draws")
    envs = [a.wrap_env(RTRobotEnv(context=c)) for a, c in zip(agents, contexts, strict=True)]
    obs = np.stack([e.reset(seed=int(s))[0] for e, s in zip(envs, seeds, strict=True)])
    n = len(envs)
    alive = np.ones(n, dtype=bool)
    out: list[dict[str, Any] | None] = [None] * n
    start = True
    recurrent = bool(getattr(agents[0], "is_recurrent", False))
    state = None  # a recurrent model's LSTM state of all n rows
    while alive.any():
        rows = np.flatnonzero(alive)
        if recurrent:
            every, state = agents[0].predict(obs, state=state, episode_start=np.full(n, start), deterministic=True)
            actions = every[rows]
        else:
            actions, _ = agents[0].predict(obs[rows], episode_start=np.full(len(rows), start), deterministic=True)
        start = False
        for j, i in enumerate(rows):
            o, _, term, trunc, _ = envs[i].step(actions[j])
            obs[i] = o
            if term or trunc:
                res = envs[i].unwrapped.result()
                out[i] = draw_result(res.rms_r, res.rms_phi, res.diverged, res.divergence_time, res.reason,
                                     effort=(res.rms_u, res.chattering))  # fmt: skip
                alive[i] = False
    return [r for r in out if r is not None]


def run_scalar(build: Callable[[Context], Any], contexts: Sequence[Context], seeds: Sequence[int],
               stop: Callable[[], bool] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Row by row: ``evaluate(build(ctx), context=ctx, seed=seed)`` per draw; a raise fails that draw only.

    ``stop()`` (optional) is asked before each draw: True fails the remaining draws as ``"timeout"``.
    """
    from ...envs.evaluation import evaluate
    from ..backends import must_propagate

    _check_batch(contexts, seeds)
    out = []
    for ctx, seed in zip(contexts, seeds, strict=True):
        if stop is not None and stop():
            out += failed_results(1, "the policy's time limit for this set ran out", "timeout")
            continue
        stage = "build"
        try:
            policy = build(ctx)
            stage = "episode"
            res = evaluate(policy, context=ctx, seed=int(seed))
        except BaseException as exc:
            if must_propagate(exc):
                raise
            out += failed_results(1, error_text(exc), stage)
            continue
        out.append(draw_result(res.rms_r, res.rms_phi, res.diverged, res.divergence_time, res.reason,
                               effort=(res.rms_u, res.chattering)))  # fmt: skip
    return out


def warm_up_kernels() -> bool:
    """Compile (or load from numba's cache) the kernels a leaderboard run uses, in this process; returns
    whether they were compiled before (:func:`sosmc_gym._jit.kernels_cached`).

    Run before a process pool starts, so that the workers load the kernels from the cache instead of each
    compiling them; the first compilation is announced on stderr (:data:`sosmc_gym._jit.COMPILE_NOTICE`,
    once, inherited by the workers) and the marker of :func:`sosmc_gym._jit.mark_compiled` written after it.
    """
    from ..._jit import kernels_cached, mark_compiled
    from ...envs.env import RTRobotEnv
    from ...envs.residual_vec import RTRobotResidualVectorEnv, RTRobotScaledVectorEnv

    if kernels_cached():
        return True
    ctx = [Context()]
    for name, kw in (("sosmc", {"gamma": 100.0}), ("sosmc_modified", {"gamma": 100.0}), ("kelly", {"gamma": 100.0}),
                     ("pd", {})):  # fmt: skip
        run_controller_batch(name, kw, ctx, [0])
    for env in (RTRobotResidualVectorEnv(1, context=ctx), RTRobotScaledVectorEnv(1, context=ctx)):
        env.reset(seed=[0])
        env.step(np.zeros((1, 2), dtype=np.float32))
        env.close()
    env1 = RTRobotEnv()
    env1.reset(seed=0)
    env1.step(np.zeros(2, dtype=np.float32))
    mark_compiled()
    return False


def timed(fn: Callable[..., list[dict[str, Any]]], *args: Any) -> tuple[list[dict[str, Any]], float]:
    """``fn(*args)`` and its wall time [s]."""
    t0 = time.perf_counter()
    res = fn(*args)
    return res, time.perf_counter() - t0


__all__ = [
    "RESULT_KEYS",
    "agent_vector_env",
    "draw_result",
    "failed_results",
    "rollout_vector",
    "run_agent_batch",
    "run_agent_lockstep",
    "run_controller_batch",
    "run_frozen_ilc_batch",
    "run_scalar",
    "timed",
    "warm_up_kernels",
]
