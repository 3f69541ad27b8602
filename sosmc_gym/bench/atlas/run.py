"""Running an atlas: the grid of contexts in batches on the vector env, then the stability boundary by bisection.

Every grid point is one episode of :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` (one row per
context, ``RTRobotVectorEnv(context=[...])``) driven by the controller's batched kernel
(:mod:`sosmc_gym.controllers.laws`), fed and converted as :meth:`ReferenceController.predict` does
(float64 observations, float32 actions ``clip(u / u_max, -1, 1)``, every row seeded 0 as
:func:`~sosmc_gym.evaluate`'s default): a grid point equals ``evaluate(controller, context=ctx)``.

The **stability boundary** is found per row of the map (fixed ``y``) along ``x``: between every two
neighbouring grid points of which one diverged (SPEC section 5) and the other did not, the edge is
bisected ``n_bisect`` times in the axis' spacing (geometric on a log axis); all brackets of all rows
of one policy advance together, one batch per bisection step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...controllers.base import command_to_action
from ...errors import SosmcError
from ...sim.context import Context
from .spec import Axis, PolicySpec

#: Rows per vector-env batch (a larger map runs in several batches: the progress bar moves per batch).
DEFAULT_BATCH = 1024


@dataclass
class Outcome:
    """Per-context results of :func:`simulate_contexts` (arrays over the contexts).

    Attributes
    ----------
    rms_r, rms_phi : ndarray of float
        Metric [m]; NaN where the run diverged (never a number then: see ``diverged``).
    diverged : ndarray of bool
    divergence_time : ndarray of float
        [s]; NaN where the run did not diverge.
    """

    rms_r: np.ndarray
    rms_phi: np.ndarray
    diverged: np.ndarray
    divergence_time: np.ndarray

    @property
    def rms(self) -> np.ndarray:
        """``hypot(rms_r, rms_phi)`` [m]; NaN where diverged."""
        return np.hypot(self.rms_r, self.rms_phi)


def _run_batch(policy: PolicySpec, contexts: Sequence[Context], num_threads: int) -> Outcome:
    """One vector-env batch of ``contexts`` (one common ``Ts``) under ``policy``."""
    from ...controllers.laws import N_CTRL_STATE, N_DIAG
    from ...envs.vector_env import RTRobotVectorEnv

    n = len(contexts)
    Ts = contexts[0].Ts
    kernel = policy.kernel()
    gains = policy.gain_rows(contexts)
    env = RTRobotVectorEnv(num_envs=n, context=list(contexts), num_threads=num_threads)
    state = np.zeros((n, N_CTRL_STATE))
    diag = np.zeros((n, N_DIAG))
    fresh = np.ones(n, dtype=np.bool_)
    u = np.zeros((n, 2))
    u_max = np.array([c.u_max for c in contexts])
    out = Outcome(np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, dtype=np.bool_), np.full(n, np.nan))
    active = np.ones(n, dtype=np.bool_)
    obs, _ = env.reset(seed=[0] * n)  # as evaluate(seed=0) seeds each run
    for _ in range(max(c.n_steps for c in contexts)):
        kernel(np.asarray(obs, dtype=np.float64), state, gains, fresh, Ts, u, diag)
        fresh[:] = False
        a = command_to_action(u, u_max)
        a[~active] = 0.0  # finished rows: their auto-reset episode is not recorded
        obs, _, terminated, truncated, info = env.step(a)
        done = (terminated | truncated) & active
        if done.any():
            idx = np.flatnonzero(done)
            out.rms_r[idx] = info["rms_r"][idx]
            out.rms_phi[idx] = info["rms_phi"][idx]
            out.divergence_time[idx] = info["divergence_time"][idx]
            out.diverged[idx] = np.isfinite(info["divergence_time"][idx])
            active &= ~done
            if not active.any():
                break
    env.close()
    return out


def simulate_contexts(
    policy: PolicySpec,
    contexts: Sequence[Context],
    *,
    batch: int = DEFAULT_BATCH,
    num_threads: int = 1,
    progress: Callable[[int], None] | None = None,
) -> Outcome:
    """Run one episode of ``policy`` on each context (batched; contexts of one ``Ts`` share a batch).

    Parameters
    ----------
    policy : PolicySpec
    contexts : sequence of Context
    batch : int
        Largest vector-env batch.
    num_threads : int
        numba threads of the vector env's integration (same results for any value).
    progress : callable, optional
        Called with the number of episodes finished after each batch.
    """
    n = len(contexts)
    out = Outcome(np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, dtype=np.bool_), np.full(n, np.nan))
    by_ts: dict[float, list[int]] = {}
    for i, c in enumerate(contexts):
        by_ts.setdefault(c.Ts, []).append(i)
    for idx in by_ts.values():
        for s in range(0, len(idx), batch):
            part = idx[s : s + batch]
            res = _run_batch(policy, [contexts[i] for i in part], num_threads)
            for name in ("rms_r", "rms_phi", "diverged", "divergence_time"):
                getattr(out, name)[part] = getattr(res, name)
            if progress is not None:
                progress(len(part))
    return out


@dataclass
class Edge:
    """One stability edge on a row of the map: between ``x_stable`` and ``x_unstable`` (bisected)."""

    iy: int
    y: float
    x_stable: float
    x_unstable: float
    n_bisections: int

    @property
    def unstable_side(self) -> str:
        """``"high"`` if the diverged side is at larger ``x``, else ``"low"``."""
        return "high" if self.x_unstable > self.x_stable else "low"


def bisect_boundary(
    policy: PolicySpec,
    base: Context,
    x: Axis,
    y: Axis,
    xs: np.ndarray,
    ys: np.ndarray,
    diverged: np.ndarray,
    n_bisect: int,
    **run_kw: Any,
) -> list[Edge]:
    """The stability edges of every row: each stable/diverged neighbour pair along ``x`` bisected ``n_bisect`` times.

    Parameters
    ----------
    diverged : ndarray of bool, shape (len(ys), len(xs))
        The grid's verdicts (row ``iy``, column ``ix``).
    n_bisect : int
        Bisection steps per edge (0: the grid's own brackets); an integer axis stops at neighbours.
    **run_kw
        Passed to :func:`simulate_contexts`.
    """
    edges: list[Edge] = []
    for iy in range(len(ys)):
        for ix in range(len(xs) - 1):
            a, b = bool(diverged[iy, ix]), bool(diverged[iy, ix + 1])
            if a != b:
                xs_, xu = (xs[ix], xs[ix + 1]) if b else (xs[ix + 1], xs[ix])
                edges.append(Edge(iy, float(ys[iy]), float(xs_), float(xu), 0))
    for _ in range(n_bisect):
        todo = []
        for e in edges:
            m = x.midpoint(e.x_stable, e.x_unstable)
            if m not in (e.x_stable, e.x_unstable):
                todo.append((e, m))
        if not todo:
            break
        contexts = [base.replace(**x.setting(m), **y.setting(e.y)) for e, m in todo]
        res = simulate_contexts(policy, contexts, **run_kw)
        for (e, m), div in zip(todo, res.diverged, strict=True):
            if div:
                e.x_unstable = m
            else:
                e.x_stable = m
            e.n_bisections += 1
    return edges


def grid_contexts(base: Context, x: Axis, y: Axis, xs: np.ndarray, ys: np.ndarray) -> list[Context]:
    """The contexts of the map, row-major (``y`` rows, ``x`` columns).

    Raises
    ------
    SosmcError
        If a grid point is not a valid context (the message names the point and the problem).
    """
    def point(xv: float, yv: float, make: Callable[[], Context]) -> Context:
        try:
            return make()
        except (SosmcError, TypeError) as exc:
            raise SosmcError(f"the atlas point {x.feature}={xv:g}, {y.feature}={yv:g} is not a valid context: "
                             f"{exc}") from None  # fmt: skip

    names = [f.name for f in dataclasses.fields(base)]

    def changed(v: float, ax: Axis) -> dict[str, Any] | None:
        try:
            c = base.replace(**ax.setting(v))
        except (SosmcError, TypeError):
            return None  # invalid alone: the combined point reports it
        return {n: getattr(c, n) for n in names if getattr(c, n) != getattr(base, n)}

    cx = [changed(v, x) for v in xs]
    cy = [changed(v, y) for v in ys]
    out = []
    for iy, yv in enumerate(ys):
        for ix, xv in enumerate(xs):
            dx, dy = cx[ix], cy[iy]
            if dx is not None and dy is not None and not set(dx) & set(dy):
                # the two settings touch different fields: one validated construction from the parts
                out.append(point(xv, yv, lambda dx=dx, dy=dy: dataclasses.replace(base, **dx, **dy)))
            else:  # they interact (e.g. motor_r.R and motor_r.tau_e): the full replace, in its order
                out.append(point(xv, yv, lambda xv=xv, yv=yv: base.replace(**x.setting(xv), **y.setting(yv))))
    return out


def check_axes(x: Axis, y: Axis) -> None:
    """The two axes must set different features."""
    shared = sorted(set(x.targets) & set(y.targets))
    if shared:
        raise SosmcError(f"the x and y axes both set {shared}: choose two different features")


def edge_value(x: Axis, e: Edge) -> float:
    """The edge estimate: the bisection midpoint of its last bracket."""
    v = x.midpoint(e.x_stable, e.x_unstable)
    return v if not x.integer else 0.5 * (e.x_stable + e.x_unstable)


def finite_or_none(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


__all__ = ["DEFAULT_BATCH", "Edge", "Outcome", "bisect_boundary", "check_axes", "edge_value", "grid_contexts",
           "simulate_contexts"]  # fmt: skip
