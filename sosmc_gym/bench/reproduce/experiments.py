"""The experiments of the paper (SPEC section 6): grids, one simulation, bisection, a parallel runner.

Every run is one episode of :class:`~sosmc_gym.RTRobotEnv` driven by a reference SOSMC
through :func:`~sosmc_gym.evaluate` (:func:`simulate`), or one row of a batch in
:class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` with the same control law
(:func:`simulate_batch`), in the context :meth:`RunSpec.context`: a *base context*
(:class:`~sosmc_gym.sim.context.Context`) with the run's initial estimate ``alpha``, motor time
constants ``tau_e``, ``tau_m`` and horizon put in. The default base, :data:`PAPER_CONTEXT`, is the
benchmark task (SPEC sections 1 to 5) with the actuator limit effectively off (``u_max =
U_MAX_OFF`` for the env and the controller): the paper's model has no limit. (Stable runs near the
tau_e onset command up to about 7e4 N; no run reaches 1e6.) Any other base is honoured feature by
feature (friction, disturbance, per-joint motors, sensor, delay, ``u_max``, ``Ts``, offsets, path),
its ``u_max`` included.

A run is described by a :class:`RunSpec` and gives a result row (a dict with the
:data:`CSV_FIELDS`). A diverged run has ``rms_r = rms_phi = None`` and a
``divergence_time``: it is never turned into a number.

Stability edges are found by bisection between the last stable and the first diverged
grid point, walking away from the base context's value (``alpha = 1``, nominal ``tau_e`` or
``tau_m`` for :data:`PAPER_CONTEXT`): the edge is the end of the connected stable interval that
contains that value, resolved to the grid's tolerance.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from ...controllers import make_controller
from ...controllers.base import command_to_action
from ...envs.env import RTRobotEnv
from ...envs.evaluation import evaluate
from ...errors import SosmcError
from ...sim.context import Context
from ...sim.metrics import accumulate_revolutions, revolution_rms, revolution_rms_from_sums
from ...sim.params import THETA_HAT_NOMINAL, PlantParams

#: Actuator limit used for the reproduction [N, N m]: so high that it never binds (SPEC section 6).
U_MAX_OFF = (1e6, 1e6)

#: Nominal plant (Table 2) and its motor time constants [s].
NOMINAL_PLANT = PlantParams()
TAU_E_NOMINAL = NOMINAL_PLANT.tau_e
TAU_M_NOMINAL = NOMINAL_PLANT.tau_m

#: The default base context of the reproduction: the benchmark task (SPEC sections 1 to 5: Table 2
#: plant, noise-free, no delay, the circle, theta_hat(0) = nominal) with the actuator limit off (SPEC 6).
PAPER_CONTEXT = Context(u_max=U_MAX_OFF)

#: The parameters an experiment sweeps (:meth:`RunSpec.with_param`).
SWEPT = ("alpha", "tau_e", "tau_m")

#: The paper's adaptation gains, with the line type of its legend.
PAPER_GAMMAS = (0.0, 1.0, 10.0, 100.0)
LINESTYLES = {0.0: "-", 1.0: "--", 10.0: ":", 100.0: "-."}
LINETYPE_NAMES = {0.0: "solid", 1.0: "dashed", 10.0: "dotted", 100.0: "dash-dotted"}

#: The two control laws of Fig. 5 (registry names of :mod:`sosmc_gym.controllers`).
ORIGINAL, MODIFIED = "sosmc", "sosmc_modified"

#: Columns of every per-figure CSV, in order.
CSV_FIELDS = (
    "figure", "source", "controller", "gamma", "alpha", "tau_e", "tau_m", "n_revolutions",
    "rms_r", "rms_phi", "diverged", "divergence_time", "reason", "peak_u_r", "peak_u_phi",
)  # fmt: skip

#: Columns of the stability-edge CSV.
EDGE_FIELDS = (
    "figure", "controller", "gamma", "param", "side", "found", "x_stable", "x_unstable", "edge",
    "n_bisection_runs", "stable_beyond", "grid_min", "grid_max",
)  # fmt: skip

#: Columns of the per-revolution CSV of the extended-horizon experiment.
REVOLUTION_FIELDS = ("controller", "gamma", "alpha", "n_revolutions", "revolution", "rms_r", "rms_phi")

FIGURES = ("fig2", "fig3", "fig4", "fig5", "horizon")


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b))


def check_base(base: object) -> Context:
    """``base`` if it is a :class:`~sosmc_gym.sim.context.Context` that can be the base of a reproduction.

    Raises
    ------
    TypeError
        If ``base`` is not a Context.
    SosmcError
        If its path is a :class:`~sosmc_gym.sim.context.CustomPath`: the result files record the base context
        as JSON, which a path object has not.
    """
    if not isinstance(base, Context):
        raise TypeError(f"the base context must be a sosmc_gym.sim.context.Context, got {type(base).__name__}")
    base.to_dict()  # SosmcError for a custom path (no JSON form)
    return base


def _common_tau(base: Context, which: str) -> float | None:
    """The motors' common ``tau_e`` or ``tau_m`` [s] of ``base``; None if the two motors differ in it."""
    a, b = getattr(base.motor_r, which), getattr(base.motor_phi, which)
    return a if a == b else None


def base_alpha(base: Context) -> float | None:
    """The ``alpha`` with ``alpha * [15, 5, 25/3] == base.theta_hat0`` bit for bit; None if there is none."""
    a = base.alpha
    if a is None or tuple(a * n for n in THETA_HAT_NOMINAL) != base.theta_hat0:
        return None
    return a


def base_value(base: Context, param: str) -> float:
    """The value of ``param`` in ``base``: ``alpha`` (1 if ``theta_hat0`` is not a multiple of the nominal)
    [1], or the radial motor's ``tau_e``/``tau_m`` [s]: the reference point of the edge searches."""
    if param == "alpha":
        a = base_alpha(base)
        return 1.0 if a is None else a
    if param in ("tau_e", "tau_m"):
        return float(getattr(base.motor_r, param))
    raise SosmcError(f"Unknown swept parameter {param!r}. Available: {list(SWEPT)}")


@dataclass(frozen=True)
class RunSpec:
    """One simulation of the reproduction.

    Parameters
    ----------
    controller : str
        ``"sosmc"`` (the paper's law) or ``"sosmc_modified"`` (without ``- Lambda s_dot``).
    gamma : float
        Adaptation gain scale, ``Gamma = gamma diag(10, 1, 1)`` [SI].
    alpha : float or None
        Initial-estimate scale, ``theta_hat(0) = alpha [15, 5, 25/3]`` [1]; None for the base context's
        ``theta_hat0`` (spelled by its alpha when it is one, so that equal runs share one key).
    tau_e : float or None
        Electrical motor time constant of both motors [s] (``L`` varied); None for the base's (2.5 ms).
    tau_m : float or None
        Mechanical motor time constant of both motors [s] (``k_m`` varied); None for the base's (8.816 ms).
    n_revolutions : int
        Episode length in revolutions of the path (of the circle: 2 s each); the metric is the RMS over the
        last one. It replaces the base context's ``n_revolutions``.
    base : Context
        The base context (default :data:`PAPER_CONTEXT`); every other feature of the run is its.
    """

    controller: str = ORIGINAL
    gamma: float = 0.0
    alpha: float | None = 1.0
    tau_e: float | None = None
    tau_m: float | None = None
    n_revolutions: int = 2
    base: Context = PAPER_CONTEXT

    def __post_init__(self) -> None:
        if self.controller not in (ORIGINAL, MODIFIED):
            raise SosmcError(f"Unknown controller {self.controller!r}. Available: {[ORIGINAL, MODIFIED]}")
        check_base(self.base)
        # the base's value is spelled None (alpha: the base's alpha), so that equal runs share one key
        if self.alpha is None:
            object.__setattr__(self, "alpha", base_alpha(self.base))
        for name in ("tau_e", "tau_m"):
            value, common = getattr(self, name), _common_tau(self.base, name)
            if value is not None and common is not None and _same(value, common):
                object.__setattr__(self, name, None)
        if int(self.n_revolutions) != self.n_revolutions or self.n_revolutions < 1:
            raise SosmcError(f"n_revolutions must be an integer >= 1, got {self.n_revolutions!r}")

    def context(self) -> Context:
        """The simulated task: the base context with ``n_revolutions``, ``alpha`` (if set) and, for both
        motors, ``tau_e`` (via ``L``) and ``tau_m`` (via ``k_m``) replaced."""
        kw: dict[str, Any] = {"n_revolutions": self.n_revolutions}
        if self.alpha is not None and self.alpha != base_alpha(self.base):
            kw["alpha"] = self.alpha
        for name in ("tau_e", "tau_m"):
            value = getattr(self, name)
            if value is not None:
                kw[f"motor_r.{name}"] = kw[f"motor_phi.{name}"] = value
        return self.base.replace(**kw)

    def plant(self) -> PlantParams:
        """The simulated plant as :class:`PlantParams` (one motor type: raises if the base's motors differ)."""
        return self.context().to_plant_params()

    def with_param(self, param: str, value: float) -> RunSpec:
        """A copy with ``param`` (``"alpha"``, ``"tau_e"`` or ``"tau_m"``) set to ``value``."""
        if param not in SWEPT:
            raise SosmcError(f"Unknown swept parameter {param!r}. Available: {list(SWEPT)}")
        return replace(self, **{param: float(value)})

    def value(self, param: str) -> float | None:
        """The value of ``alpha`` [1] (None if the base's estimate is no multiple of the nominal),
        ``tau_e`` [s] or ``tau_m`` [s] of this run (the radial motor's, base resolved)."""
        if param == "alpha":
            return self.alpha
        if param in ("tau_e", "tau_m"):
            v = getattr(self, param)
            return float(getattr(self.base.motor_r, param)) if v is None else v
        raise SosmcError(f"Unknown swept parameter {param!r}. Available: {list(SWEPT)}")


def _row(spec: RunSpec, ctx: Context) -> dict[str, Any]:
    """The spec's columns of a result row (``tau_e``, ``tau_m``: the simulated radial motor's [s])."""
    return {
        "controller": spec.controller,
        "gamma": spec.gamma,
        "alpha": spec.alpha,
        "tau_e": ctx.motor_r.tau_e,
        "tau_m": ctx.motor_r.tau_m,
        "n_revolutions": spec.n_revolutions,
    }


def make_reference_controller(spec: RunSpec, ctx: Context) -> Any:
    """The run's SOSMC: ``gamma``, the context's ``theta_hat0`` as initial estimate, its ``u_max``."""
    return make_controller(spec.controller, gamma=spec.gamma, alpha=1.0 if spec.alpha is None else spec.alpha,
                           theta_hat0=ctx.theta_hat0, u_max=ctx.u_max)  # fmt: skip


def simulate(spec: RunSpec) -> dict[str, Any]:
    """Run one episode and return its result row.

    The row has the :data:`CSV_FIELDS` except ``figure``/``source`` (set by the caller),
    plus ``per_revolution`` (see :func:`sosmc_gym.sim.metrics.revolution_rms`, revolutions of
    :attr:`Context.window_steps` samples). ``tau_e``, ``tau_m`` are the simulated values [s]
    (of the radial motor); ``rms_r``, ``rms_phi`` [m] are None for a diverged run, whose
    ``divergence_time`` [s] and ``reason`` say when and why; ``peak_u_r`` [N] and
    ``peak_u_phi`` [N m] are the largest commands.
    """
    ctx = spec.context()
    env = RTRobotEnv(context=ctx)
    ctrl = make_reference_controller(spec, ctx)
    res = evaluate(ctrl, env=env)  # binds Ts and u_max of the env to the controller
    return {
        **_row(spec, ctx),
        "rms_r": res.rms_r,
        "rms_phi": res.rms_phi,
        "diverged": bool(res.diverged),
        "divergence_time": res.divergence_time,
        "reason": res.reason,
        "peak_u_r": float(res.peak_u[0]),
        "peak_u_phi": float(res.peak_u[1]),
        "per_revolution": revolution_rms(res.series["err"], ctx.window_steps),
    }


def simulate_many(specs: Sequence[RunSpec], batched: bool = True) -> list[dict[str, Any]]:
    """Result rows of a chunk of specs (the unit of work sent to a worker process).

    With ``batched`` and :mod:`sosmc_gym.envs.vector_env` available, the specs of equal horizon and
    base context run together in one :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` (:func:`simulate_batch`),
    otherwise one by one through :func:`simulate`. Both give the same rows (to round-off,
    ``tests/test_reproduce.py`` checks it).
    """
    if not batched or not HAVE_VECTOR_ENV:
        return [simulate(s) for s in specs]
    out: dict[int, dict[str, Any]] = {}
    by_horizon: dict[tuple[int, Context], list[int]] = {}
    for i, s in enumerate(specs):
        by_horizon.setdefault((s.n_revolutions, s.base), []).append(i)
    for idx in by_horizon.values():
        for i, row in zip(idx, simulate_batch([specs[i] for i in idx]), strict=True):
            out[i] = row
    return [out[i] for i in range(len(specs))]


try:  # the batched env is optional here: without it every run goes through the scalar env
    from ...envs.vector_env import RTRobotVectorEnv

    HAVE_VECTOR_ENV = True
except ImportError:  # pragma: no cover - the vector env ships with the package
    HAVE_VECTOR_ENV = False


def simulate_batch(specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """:func:`simulate` for many specs of one horizon and one base context at once, in a batched environment.

    Each row of :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` gets its spec's context
    (:meth:`RunSpec.context`: the env honours every feature of it, delay, friction, ``u_max`` and the
    path included); the controllers are the batched SOSMC kernel
    :func:`~sosmc_gym.controllers.laws.sosmc_step_batch` with one gain row per spec
    (:meth:`GainParams.as_array` with the context's ``theta_hat0``), fed and converted exactly as
    :meth:`ReferenceController.predict` does (float64 observations, float32 actions
    ``clip(u / u_max, -1, 1)``). A row is recorded until its first episode ends; the
    errors of the metric are the env's (:attr:`RTRobotVectorEnv.metric_errors`), summed per
    revolution of :attr:`Context.window_steps` samples by :func:`~sosmc_gym.sim.metrics.accumulate_revolutions`.

    Parameters
    ----------
    specs : sequence of RunSpec
        Runs with one common ``n_revolutions`` and one common ``base`` (so one ``Ts``, ``u_max`` and horizon).

    Returns
    -------
    list of dict
        The rows of :func:`simulate`, in the order of ``specs``.
    """
    from ...controllers.laws import N_CTRL_STATE, N_DIAG, sosmc_step_batch
    from ...sim.params import GainParams

    if not specs:
        return []
    n_rev = {s.n_revolutions for s in specs}
    if len(n_rev) != 1:
        raise SosmcError(f"simulate_batch needs one common n_revolutions, got {sorted(n_rev)}")
    if len({s.base for s in specs}) != 1:
        raise SosmcError("simulate_batch needs one common base context (group the specs by RunSpec.base)")
    n = len(specs)
    contexts = [s.context() for s in specs]
    ctx0 = contexts[0]
    env = RTRobotVectorEnv(num_envs=n, context=contexts)
    gp = GainParams()
    gains = np.array([
        gp.as_array(s.gamma, 1.0 if s.alpha is None else s.alpha, s.controller == MODIFIED, c.theta_hat0)
        for s, c in zip(specs, contexts, strict=True)
    ])  # fmt: skip
    state = np.zeros((n, N_CTRL_STATE))
    diag = np.zeros((n, N_DIAG))
    fresh = np.ones(n, dtype=np.bool_)
    u = np.zeros((n, 2))
    u_max = np.asarray(ctx0.u_max)
    spr, n_steps, n_revs = ctx0.window_steps, ctx0.n_steps, int(specs[0].n_revolutions)
    sq = np.zeros((n, n_revs + 1, 2))  # sums of squared errors per revolution (the last slot: the final sample)
    peak = np.zeros((n, 2))
    k_last = np.full(n, n_steps)
    end: dict[int, tuple[float | None, float | None, float | None, str]] = {}
    active = np.ones(n, dtype=np.bool_)
    obs, info = env.reset(seed=[0] * n)  # every row seeded as simulate's evaluate(seed=0): equal sensor noise
    accumulate_revolutions(sq, env.metric_errors, 0, spr, active)
    for k in range(1, n_steps + 1):
        sosmc_step_batch(np.asarray(obs, dtype=np.float64), state, gains, fresh, ctx0.Ts, u, diag)
        fresh[:] = False
        a = command_to_action(u, u_max)
        a[~active] = 0.0  # finished rows: their (auto-reset) episode is not recorded
        obs, _, terminated, truncated, info = env.step(a)
        peak[active] = np.maximum(peak[active], np.abs(info["u"][active]))
        accumulate_revolutions(sq, env.metric_errors, k, spr, active)
        done = (terminated | truncated) & active
        for i in np.flatnonzero(done):
            rr, rp, td = info["rms_r"][i], info["rms_phi"][i], info["divergence_time"][i]
            end[i] = (
                None if math.isnan(rr) else float(rr),
                None if math.isnan(rp) else float(rp),
                None if math.isnan(td) else float(td),
                str(info["reason"][i]),
            )
            k_last[i] = k
        active &= ~done
        if not active.any():
            break
    rows = []
    for i, (spec, ctx) in enumerate(zip(specs, contexts, strict=True)):
        rms_r, rms_phi, t_div, reason = end[i]
        per_rev = revolution_rms_from_sums(sq[i], spr, int(k_last[i]))
        rows.append({
            **_row(spec, ctx),
            "rms_r": rms_r,
            "rms_phi": rms_phi,
            "diverged": t_div is not None,
            "divergence_time": t_div,
            "reason": reason,
            "peak_u_r": float(peak[i, 0]),
            "peak_u_phi": float(peak[i, 1]),
            "per_revolution": per_rev,
        })  # fmt: skip
    return rows


# ---------------------------------------------------------------------------
# grids
def _grid(*parts: Iterable[float], digits: int = 12) -> tuple[float, ...]:
    vals = sorted({round(float(v), digits) for part in parts for v in part})
    return tuple(vals)


@dataclass(frozen=True)
class Grid:
    """The sweep values of one reproduction.

    Attributes
    ----------
    name : str
        Registry name.
    alphas : tuple of float
        Initial-estimate scales of Figs. 2 and 5 [1].
    tau_es : tuple of float
        Electrical time constants of Fig. 3 [s].
    tau_ms : tuple of float
        Mechanical time constants of Fig. 4 [s].
    horizon_alphas : tuple of float
        Alphas of the extended-horizon experiment (must contain 1.0) [1].
    gammas, fig5_gammas : tuple of float
        Adaptation gains of Figs. 2 to 4 and of Fig. 5 [SI].
    alpha_tol : float
        Bisection resolution of alpha edges (bracket width) [1].
    tau_rel_tol : float
        Relative bisection resolution of tau edges (bracket ratio - 1) [1].
    """

    name: str
    alphas: tuple[float, ...]
    tau_es: tuple[float, ...]
    tau_ms: tuple[float, ...]
    horizon_alphas: tuple[float, ...]
    gammas: tuple[float, ...] = PAPER_GAMMAS
    fig5_gammas: tuple[float, ...] = (0.0, 100.0)
    alpha_tol: float = 1e-3
    tau_rel_tol: float = 2e-3
    notes: dict[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if 1.0 not in self.horizon_alphas:
            raise SosmcError(f"horizon_alphas must contain 1.0 (the reference level), got {self.horizon_alphas}")
        if 1.0 not in self.alphas:
            raise SosmcError(f"alphas must contain 1.0 (the nominal model), got {self.alphas}")
        if 0.0 not in self.gammas:
            raise SosmcError(f"gammas must contain 0.0 (no adaptation), got {self.gammas}")


GRIDS: dict[str, Grid] = {
    # the default: 64 alphas (0.01 steps up to 0.6, where all stability edges lie, then 0.05),
    # tau_e 0.25 .. 50 ms (1 ms steps where the onsets lie), tau_m 0.02 .. 100 ms
    "paper": Grid(
        name="paper",
        alphas=_grid(np.arange(25, 60) / 100, np.arange(60, 201, 5) / 100),
        tau_es=_grid(np.geomspace(0.25e-3, 50e-3, 21), np.arange(15, 41) * 1e-3, [TAU_E_NOMINAL]),
        tau_ms=_grid(np.geomspace(0.02e-3, 100e-3, 29), [TAU_M_NOMINAL]),
        horizon_alphas=(0.3, 0.4, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0),
    ),
    # a reduced grid for tests: a few points per curve, still bracketing the edges
    "quick": Grid(
        name="quick",
        alphas=(0.25, 0.4, 0.5, 0.6, 1.0, 2.0),
        tau_es=(1e-3, TAU_E_NOMINAL, 20e-3, 40e-3),
        tau_ms=(0.02e-3, 1e-3, TAU_M_NOMINAL, 50e-3),
        horizon_alphas=(0.5, 1.0, 2.0),
        gammas=(0.0, 100.0),
        alpha_tol=0.02,
        tau_rel_tol=0.05,
    ),
}


def get_grid(grid: str | Grid) -> Grid:
    """A :class:`Grid` by name (``"paper"``, ``"quick"``) or itself."""
    if isinstance(grid, Grid):
        return grid
    if grid not in GRIDS:
        raise SosmcError(f"Unknown grid {grid!r}. Available: {sorted(GRIDS)}")
    return GRIDS[grid]


#: Relative tolerance with which a base context's value counts as already on a grid (the grids are rounded
#: to 12 decimals, e.g. the nominal tau_m 8.816326530612245 ms is the grid value 8.816326531 ms).
GRID_RTOL = 1e-9


def _with_point(values: Sequence[float], x: float | None) -> tuple[float, ...]:
    """``values`` with ``x`` added (sorted) unless ``x`` is None or already there to :data:`GRID_RTOL`."""
    if x is None or any(abs(v - x) <= GRID_RTOL * max(abs(v), abs(x)) for v in values):
        return tuple(values)
    return tuple(sorted((*values, float(x))))


def plan(grid: Grid, revolutions: int, base: Context = PAPER_CONTEXT) -> dict[str, list[RunSpec]]:
    """The grid runs of each figure.

    Parameters
    ----------
    grid : Grid
        Sweep values.
    revolutions : int
        Horizon of the extended-horizon experiment in revolutions (0: no such experiment).
    base : Context
        Base context of every run (default :data:`PAPER_CONTEXT`). Its own ``alpha`` (if ``theta_hat0`` is a
        multiple of the nominal) and its motors' common ``tau_e``, ``tau_m`` (if the motors share them) are
        added to the swept values when the grid lacks them (to :data:`GRID_RTOL`), so that every curve
        passes through the base. Figs. 3 and 4 keep the base's initial estimate (``alpha=None``); the
        horizon experiment's alphas are the grid's.

    Returns
    -------
    dict of str to list of RunSpec
        Keys ``fig2`` (alpha, every gamma), ``fig3`` (tau_e), ``fig4`` (tau_m), ``fig5``
        (alpha, both laws, ``fig5_gammas``) and, if ``revolutions > 0``, ``horizon``.
    """
    check_base(base)
    alphas = _with_point(grid.alphas, base_alpha(base))
    tau_es = _with_point(grid.tau_es, _common_tau(base, "tau_e"))
    tau_ms = _with_point(grid.tau_ms, _common_tau(base, "tau_m"))
    out: dict[str, list[RunSpec]] = {
        "fig2": [RunSpec(ORIGINAL, g, a, base=base) for g in grid.gammas for a in alphas],
        "fig3": [RunSpec(ORIGINAL, g, None, tau_e=t, base=base) for g in grid.gammas for t in tau_es],
        "fig4": [RunSpec(ORIGINAL, g, None, tau_m=t, base=base) for g in grid.gammas for t in tau_ms],
        "fig5": [RunSpec(c, g, a, base=base) for c in (ORIGINAL, MODIFIED) for g in grid.fig5_gammas for a in alphas],
    }
    if revolutions:
        if int(revolutions) != revolutions or revolutions < 2:
            raise SosmcError(f"revolutions must be an integer >= 2 (or 0 to skip), got {revolutions!r}")
        out["horizon"] = [
            RunSpec(ORIGINAL, g, a, n_revolutions=int(revolutions), base=base)
            for g in grid.gammas
            for a in grid.horizon_alphas
        ]
    return out


#: (figure, swept parameter, side of the edge, nominal value) of the bisections; with another base context
#: than :data:`PAPER_CONTEXT` the reference value is the base's (:func:`base_value`).
EDGE_SEARCHES = (
    ("fig2", "alpha", "lower", 1.0),
    ("fig5", "alpha", "lower", 1.0),
    ("fig3", "tau_e", "upper", TAU_E_NOMINAL),
    ("fig4", "tau_m", "lower", TAU_M_NOMINAL),
)


def curve_key(row: dict[str, Any]) -> tuple[str, float]:
    """``(controller, gamma)``: one curve of a figure."""
    return (str(row["controller"]), float(row["gamma"]))


def bracket_from_grid(
    xs: Sequence[float], stable: Sequence[bool], x_ref: float, side: str
) -> tuple[float | None, float | None, list[float]]:
    """The grid bracket of the stability edge on one side of ``x_ref``.

    Parameters
    ----------
    xs : sequence of float
        Swept values (any order).
    stable : sequence of bool
        Whether the run at each ``xs`` stayed stable.
    x_ref : float
        The nominal value the stable interval must contain.
    side : {"lower", "upper"}
        Which end of the interval.

    Returns
    -------
    x_stable : float or None
        The last stable grid value before the first diverged one (None if ``x_ref`` diverged).
    x_unstable : float or None
        The first diverged grid value beyond ``x_stable`` (None if none diverged on that side).
    stable_beyond : list of float
        Stable grid values beyond ``x_unstable`` (islands of stability the edge ignores).
    """
    if side not in ("lower", "upper"):
        raise SosmcError(f"side must be 'lower' or 'upper', got {side!r}")
    pts = sorted(zip((float(x) for x in xs), (bool(s) for s in stable), strict=True), reverse=(side == "lower"))
    i_ref = min(range(len(pts)), key=lambda i: abs(pts[i][0] - x_ref), default=None)
    if i_ref is None or not pts[i_ref][1]:
        return None, None, []
    x_s = pts[i_ref][0]
    for i in range(i_ref + 1, len(pts)):
        x, ok = pts[i]
        if not ok:
            return x_s, x, [p[0] for p in pts[i + 1 :] if p[1]]
        x_s = x
    return x_s, None, []


@dataclass(frozen=True)
class EdgeTask:
    """A bisection between a stable and a diverged value of one parameter of ``base``."""

    figure: str
    base: RunSpec
    param: str
    side: str
    x_stable: float | None
    x_unstable: float | None
    stable_beyond: tuple[float, ...]
    grid_min: float
    grid_max: float
    tol: float
    geometric: bool


def bisect_edge(task: EdgeTask) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Bisect the stability edge of ``task``; return the edge row and the rows of its runs.

    The bracket ``[x_stable, x_unstable]`` shrinks until its width is at most ``tol``
    (absolute, or relative ``x_u / x_s - 1`` when ``geometric``); ``edge`` is the
    midpoint of the final bracket (geometric mean if ``geometric``). Without a diverged
    grid value no bisection runs and ``found`` is False.
    """
    edge: dict[str, Any] = {
        "figure": task.figure,
        "controller": task.base.controller,
        "gamma": task.base.gamma,
        "param": task.param,
        "side": task.side,
        "found": False,
        "x_stable": task.x_stable,
        "x_unstable": task.x_unstable,
        "edge": None,
        "n_bisection_runs": 0,
        "stable_beyond": " ".join(f"{x:.6g}" for x in task.stable_beyond),
        "grid_min": task.grid_min,
        "grid_max": task.grid_max,
    }
    rows: list[dict[str, Any]] = []
    if task.x_stable is None or task.x_unstable is None:
        return edge, rows
    x_s, x_u = float(task.x_stable), float(task.x_unstable)

    def width(a: float, b: float) -> float:
        return abs(math.log(b / a)) if task.geometric else abs(b - a)

    def mid(a: float, b: float) -> float:
        return math.sqrt(a * b) if task.geometric else 0.5 * (a + b)

    for _ in range(60):
        if width(x_s, x_u) <= task.tol:
            break
        x = mid(x_s, x_u)
        row = simulate(task.base.with_param(task.param, x))
        rows.append(row)
        if row["diverged"]:
            x_u = x
        else:
            x_s = x
    edge.update(found=True, x_stable=x_s, x_unstable=x_u, edge=mid(x_s, x_u), n_bisection_runs=len(rows))
    return edge, rows


def edge_tasks(
    grid: Grid, rows_by_figure: dict[str, list[dict[str, Any]]], base: Context = PAPER_CONTEXT
) -> list[EdgeTask]:
    """One :class:`EdgeTask` per curve and :data:`EDGE_SEARCHES` entry, bracketed by the grid rows.

    The stable interval is the one containing the base context's value of the parameter
    (:func:`base_value`); the bisection runs are ``base``'s, with the base's initial estimate for the
    tau edges.
    """
    tasks = []
    for figure, param, side, _nominal in EDGE_SEARCHES:
        x_ref = base_value(base, param)
        curves: dict[tuple[str, float], list[dict[str, Any]]] = {}
        for r in rows_by_figure.get(figure, []):
            curves.setdefault(curve_key(r), []).append(r)
        for (controller, gamma), rows in sorted(curves.items()):
            xs = [float(r[param]) for r in rows]
            x_s, x_u, beyond = bracket_from_grid(xs, [not r["diverged"] for r in rows], x_ref, side)
            geometric = param != "alpha"
            tasks.append(
                EdgeTask(
                    figure=figure,
                    base=RunSpec(controller, gamma, None, base=base),
                    param=param,
                    side=side,
                    x_stable=x_s,
                    x_unstable=x_u,
                    stable_beyond=tuple(beyond),
                    grid_min=min(xs),
                    grid_max=max(xs),
                    tol=grid.tau_rel_tol if geometric else grid.alpha_tol,
                    geometric=geometric,
                )
            )
    return tasks


# ---------------------------------------------------------------------------
# the runner
def default_workers() -> int:
    """Worker processes to use: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _chunks(items: Sequence[Any], size: int) -> Iterator[Sequence[Any]]:
    for i in range(0, len(items), size):
        yield items[i : i + size]


def run_specs(
    specs: Sequence[RunSpec],
    executor: Executor | None = None,
    chunk_size: int = 64,
    on_done: Callable[[int], None] | None = None,
    batched: bool = True,
    min_chunks: int = 1,
) -> dict[RunSpec, dict[str, Any]]:
    """Simulate each distinct spec once, in chunks, serially or on ``executor``.

    Parameters
    ----------
    specs : sequence of RunSpec
        Runs (duplicates are simulated once).
    executor : concurrent.futures.Executor, optional
        Pool to run the chunks on; serial in this process if None.
    chunk_size : int
        Runs per chunk (one batched environment per horizon in a chunk).
    on_done : callable, optional
        Called with the number of runs finished, for a progress bar.
    batched : bool
        Batched environments (:func:`simulate_batch`) instead of one scalar env per run.
    min_chunks : int
        Split each group of runs longer than two revolutions into at least this many chunks
        (the number of workers, so that the long runs do not end up on one core).

    Returns
    -------
    dict of RunSpec to dict
        The result row of every distinct spec.
    """
    unique = list(dict.fromkeys(specs))
    # long episodes first (so the pool does not end on a straggler), one horizon per chunk;
    # a long-horizon group is split over at least ``min_chunks`` chunks (one per worker)
    groups: dict[int, list[RunSpec]] = {}
    for s in sorted(unique, key=lambda s: -s.n_revolutions):
        groups.setdefault(s.n_revolutions, []).append(s)
    chunks: list[Sequence[RunSpec]] = []
    for n_rev, group in groups.items():
        n_chunks = max(math.ceil(len(group) / chunk_size), min_chunks if n_rev > 2 else 1)
        size = math.ceil(len(group) / n_chunks)
        chunks.extend(_chunks(group, size))
    out: dict[RunSpec, dict[str, Any]] = {}
    if executor is None:
        for chunk in chunks:
            for s, row in zip(chunk, simulate_many(chunk, batched), strict=True):
                out[s] = row
            if on_done:
                on_done(len(chunk))
        return out
    from concurrent.futures import as_completed

    futures = {executor.submit(simulate_many, chunk, batched): chunk for chunk in chunks}
    for fut in as_completed(futures):
        chunk = futures[fut]
        for s, row in zip(chunk, fut.result(), strict=True):
            out[s] = row
        if on_done:
            on_done(len(chunk))
    return out


def run_edges(
    tasks: Sequence[EdgeTask], executor: Executor | None = None, on_done: Callable[[int], None] | None = None
) -> list[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """:func:`bisect_edge` for every task (each bisection is sequential; tasks run in parallel)."""
    if executor is None:
        out = []
        for t in tasks:
            out.append(bisect_edge(t))
            if on_done:
                on_done(1)
        return out
    futures = [executor.submit(bisect_edge, t) for t in tasks]
    results = []
    for fut in futures:
        results.append(fut.result())
        if on_done:
            on_done(1)
    return results


def spec_dict(spec: RunSpec) -> dict[str, Any]:
    """A spec as a plain JSON-ready dict (for provenance); ``base`` in its JSON form (``Context.to_dict``)."""
    d = {f.name: getattr(spec, f.name) for f in fields(spec) if f.name != "base"}
    d["base"] = spec.base.to_dict()
    return d


def export_run(spec: RunSpec | dict[str, Any], path: Any, *, base: Context | None = None, force: bool = False) -> Any:
    """Run one reproduction run again with every time series recorded and write it (:mod:`sosmc_gym.bench.export`).

    The run is :func:`simulate`'s (same context, same controller, seed 0), so its metric is the row's.

    Parameters
    ----------
    spec : RunSpec or dict
        The run, or a result row of a reproduction CSV (its ``controller``, ``gamma``, ``alpha``, ``tau_e``,
        ``tau_m``, ``n_revolutions`` columns; ``base`` is then the reproduction's base context).
    path : str or path-like
        ``.mat``, ``.npz``, ``.csv`` or ``.parquet`` (:data:`~sosmc_gym.bench.export.EXPORT_FORMATS`).
    base : Context, optional
        With a row: the base context (default :data:`PAPER_CONTEXT`; :func:`~sosmc_gym.bench.reproduce.load_context`
        reads a reproduction's). Not with a RunSpec (it has its base).
    force : bool
        Replace an existing file (atomically); otherwise an existing file is refused.

    Returns
    -------
    Path
        The written file.
    """
    from ..export import check_export_path, record_episode, save_episode

    check_export_path(path, force=force)  # before the run
    if isinstance(spec, RunSpec):
        if base is not None:
            raise TypeError("base= is for a result row; a RunSpec has its base")
    elif isinstance(spec, dict):
        kw = {k: spec[k] for k in ("controller", "gamma", "alpha", "tau_e", "tau_m", "n_revolutions") if k in spec}
        if "n_revolutions" in kw:
            kw["n_revolutions"] = int(kw["n_revolutions"])
        spec = RunSpec(**kw, base=PAPER_CONTEXT if base is None else base)
    else:
        raise TypeError(f"spec must be a RunSpec or a result row (dict), got {type(spec).__name__}")
    ctx = spec.context()
    episode = record_episode(make_reference_controller(spec, ctx), env=RTRobotEnv(context=ctx))
    return save_episode(episode, path, force=force)
