"""The paper's claims (SPEC section 6, (a) to (d)) and its convergence remark, evaluated from data.

Each evaluator takes result tables (lists of row dicts with the columns of the
reproduction's CSV files, rms values None for diverged runs) and the stability edges
found by bisection, and returns a :class:`ClaimResult`: a list of :class:`Check`
objects, each a precise, numeric reading of one part of the claim, and a verdict that
follows from the checks alone (:func:`verdict_from_checks`):

- ``holds``: every evaluable check passes;
- ``does not hold``: no evaluable check passes;
- ``partly holds``: some do, some do not;
- ``not evaluable``: the data does not allow any check (e.g. a too coarse grid).

Nothing here knows what the simulation "should" show: feed it a table where the
claim fails and the verdict says so (see ``tests/test_claims.py``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...sim.params import THETA_HAT_NOMINAL, PlantParams
from .experiments import MODIFIED, ORIGINAL

HOLDS, PARTLY, NOT_HOLD, NOT_EVALUABLE = "holds", "partly holds", "does not hold", "not evaluable"
VERDICTS = (HOLDS, PARTLY, NOT_HOLD, NOT_EVALUABLE)

Row = dict[str, Any]


@dataclass
class Check:
    """One numeric test of a part of a claim.

    Attributes
    ----------
    text : str
        What is tested, with its criterion.
    passed : bool or None
        The outcome; None if the data does not allow the test.
    value : str
        The numbers behind the outcome.
    """

    text: str
    passed: bool | None
    value: str


@dataclass
class ClaimResult:
    """A claim, its checks and the verdict computed from them.

    Attributes
    ----------
    key : str
        ``"a"`` .. ``"d"`` or ``"convergence"``.
    statement : str
        The claim as SPEC section 6 (or the paper) states it.
    checks : list of Check
    verdict : str
        One of :data:`VERDICTS`, from :func:`verdict_from_checks`.
    summary : str
        The key numbers in one line.
    tables : list of (str, list of str, list of list of str)
        Detail tables ``(title, header, rows)`` for the report.
    """

    key: str
    statement: str
    checks: list[Check]
    summary: str
    tables: list[tuple[str, list[str], list[list[str]]]] = field(default_factory=list)
    verdict: str = ""

    def __post_init__(self) -> None:
        self.verdict = verdict_from_checks(self.checks)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "key": self.key,
            "statement": self.statement,
            "verdict": self.verdict,
            "summary": self.summary,
            "checks": [{"text": c.text, "passed": c.passed, "value": c.value} for c in self.checks],
        }


def verdict_from_checks(checks: Iterable[Check]) -> str:
    """``holds`` if all evaluable checks pass, ``does not hold`` if none does, else ``partly holds``."""
    outcomes = [c.passed for c in checks if c.passed is not None]
    if not outcomes:
        return NOT_EVALUABLE
    if all(outcomes):
        return HOLDS
    if not any(outcomes):
        return NOT_HOLD
    return PARTLY


# ---------------------------------------------------------------------------
# table helpers
def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "-" if x is None else format(x, spec)


def _g(gamma: float) -> str:
    return f"{gamma:g}"


def _curve(rows: Iterable[Row], controller: str, gamma: float, param: str) -> dict[float, Row]:
    """Rows of one curve keyed by the swept value (later rows win on duplicates)."""
    out = {}
    for r in rows:
        if r["controller"] == controller and float(r["gamma"]) == float(gamma):
            out[float(r[param])] = r
    return dict(sorted(out.items()))


def _gammas(rows: Iterable[Row], controller: str = ORIGINAL) -> list[float]:
    return sorted({float(r["gamma"]) for r in rows if r["controller"] == controller})


def find_edge(edges: Iterable[Row], figure: str, controller: str, gamma: float, param: str) -> Row | None:
    """The edge row of one curve, or None."""
    for e in edges:
        if (
            e["figure"] == figure
            and e["controller"] == controller
            and float(e["gamma"]) == float(gamma)
            and e["param"] == param
        ):
            return e
    return None


def _edge_text(e: Row | None, unit_scale: float = 1.0, unit: str = "") -> str:
    if e is None:
        return "no data"
    if not e["found"]:
        lo, hi = e["grid_min"] * unit_scale, e["grid_max"] * unit_scale
        return f"none in [{lo:.4g}, {hi:.4g}]{unit}"
    return (
        f"{e['edge'] * unit_scale:.4g}{unit} (stable {e['x_stable'] * unit_scale:.4g}, "
        f"diverged {e['x_unstable'] * unit_scale:.4g})"
    )


def rank_correlation(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Spearman's rank correlation of ``x`` and ``y`` (average ranks for ties).

    Returns None for fewer than 3 pairs or a constant input (undefined).
    """
    if len(x) != len(y):
        raise ValueError(f"x and y must have the same length, got {len(x)} and {len(y)}")
    if len(x) < 3:
        return None

    def ranks(v: Sequence[float]) -> np.ndarray:
        a = np.asarray(v, dtype=float)
        order = np.argsort(a, kind="mergesort")
        r = np.empty(len(a))
        i = 0
        while i < len(a):
            j = i
            while j + 1 < len(a) and a[order[j + 1]] == a[order[i]]:
                j += 1
            r[order[i : j + 1]] = 0.5 * (i + j)
            i = j + 1
        return r

    rx, ry = ranks(x), ranks(y)
    if np.std(rx) == 0 or np.std(ry) == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def parameter_error(alpha: float, plant: PlantParams | None = None) -> float:
    """Relative error of the initial estimate, ``|alpha theta_nom - theta| / |theta|`` [1].

    ``theta_nom = [15, 5, 25/3]`` is the controllers' nominal model and ``theta`` the
    simulated plant's (Table 2), so the error is smallest near ``alpha = 1.05``, not at 1.
    """
    theta = (plant or PlantParams()).theta
    return float(np.linalg.norm(alpha * np.asarray(THETA_HAT_NOMINAL) - theta) / np.linalg.norm(theta))


# ---------------------------------------------------------------------------
# (a) stability against alpha
STATEMENT_A = (
    "Without adaptation the loop is stable only for alpha >= about 0.5; with adaptation it is "
    "stable for all alpha investigated."
)


def claim_a(fig2: Sequence[Row], edges: Sequence[Row], about: tuple[float, float] = (0.4, 0.6)) -> ClaimResult:
    """Claim (a) from the Fig. 2 runs and their lower alpha edges.

    Checks: (1) the gamma = 0 curve diverges below an edge within ``about`` and is stable
    at every grid alpha above it; (2) for each gamma > 0, no run of the alpha sweep diverged.
    """
    checks: list[Check] = []
    table: list[list[str]] = []
    gammas = _gammas(fig2)
    e0 = find_edge(edges, "fig2", ORIGINAL, 0.0, "alpha")
    c0 = _curve(fig2, ORIGINAL, 0.0, "alpha")
    if e0 is None or not c0:
        checks.append(
            Check(f"gamma = 0: stability edge in alpha within [{about[0]}, {about[1]}]", None, "no gamma = 0 data")
        )
    else:
        if e0["found"]:
            above = [a for a, r in c0.items() if a >= e0["edge"] and r["diverged"]]
            ok = about[0] <= e0["edge"] <= about[1] and not above
            val = f"edge {e0['edge']:.3f}" + (f"; diverged above it at alpha = {above}" if above else "")
        else:
            diverged = [a for a, r in c0.items() if r["diverged"]]
            ok = False
            val = (
                "stable over the whole grid"
                if not diverged
                else f"unstable at the nominal alpha = 1 (diverged at {diverged})"
            )
        checks.append(Check(f"gamma = 0: unstable below an edge in [{about[0]}, {about[1]}], stable above it", ok, val))
    for g in gammas:
        c = _curve(fig2, ORIGINAL, g, "alpha")
        div = [a for a, r in c.items() if r["diverged"]]
        e = find_edge(edges, "fig2", ORIGINAL, g, "alpha")
        table.append(
            [
                _g(g),
                str(len(c)),
                str(len(div)),
                _fmt(min(div) if div else None, ".3g"),
                _fmt(max(div) if div else None, ".3g"),
                _edge_text(e),
            ]
        )
        if g > 0:
            lo, hi = (min(c), max(c)) if c else (None, None)
            checks.append(
                Check(
                    f"gamma = {_g(g)}: stable for every alpha investigated ({_fmt(lo)} .. {_fmt(hi)})",
                    None if not c else not div,
                    f"{len(div)} of {len(c)} runs diverged" + (f" (alpha <= {max(div):.3g})" if div else ""),
                )
            )
    parts = []
    for g in gammas:
        e = find_edge(edges, "fig2", ORIGINAL, g, "alpha")
        if e is not None:
            parts.append(f"gamma={_g(g)}: {format(e['edge'], '.3f') if e['found'] else 'none'}")
    return ClaimResult(
        "a",
        STATEMENT_A,
        checks,
        "smallest stable alpha " + ", ".join(parts),
        [
            (
                "Stability against alpha (Fig. 2): edge = smallest stable alpha by bisection",
                ["gamma", "runs", "diverged", "min diverged alpha", "max diverged alpha", "edge"],
                table,
            )
        ],
    )


# ---------------------------------------------------------------------------
# (b) relative improvement of adaptation against the size of the parameter error
STATEMENT_B = "The larger the parameter error, the more adaptation helps (relative improvement over gamma = 0)."


def improvement_table(fig2: Sequence[Row]) -> dict[float, dict[float, tuple[float | None, float | None]]]:
    """Relative improvement ``1 - rms(gamma) / rms(gamma = 0)`` per gamma > 0 and alpha, per DOF.

    Returns ``{gamma: {alpha: (I_r, I_phi)}}``; an entry is None when either run diverged.
    """
    c0 = _curve(fig2, ORIGINAL, 0.0, "alpha")
    out: dict[float, dict[float, tuple[float | None, float | None]]] = {}
    for g in _gammas(fig2):
        if g == 0:
            continue
        c = _curve(fig2, ORIGINAL, g, "alpha")
        out[g] = {}
        for a, r in c.items():
            r0 = c0.get(a)
            if r0 is None or r["diverged"] or r0["diverged"]:
                out[g][a] = (None, None)
            else:
                out[g][a] = (1.0 - r["rms_r"] / r0["rms_r"], 1.0 - r["rms_phi"] / r0["rms_phi"])
    return out


def best_alpha(plant: PlantParams | None = None) -> float:
    """The alpha minimizing :func:`parameter_error`: ``theta . theta_nom / |theta_nom|^2`` [1]."""
    theta = (plant or PlantParams()).theta
    nom = np.asarray(THETA_HAT_NOMINAL)
    return float(theta @ nom / (nom @ nom))


def claim_b(fig2: Sequence[Row], min_rho: float = 0.5, plant: PlantParams | None = None) -> ClaimResult:
    """Claim (b): the relative improvement grows with the parameter error.

    For each gamma > 0, DOF and side of the error (under-estimates ``alpha <``
    :func:`best_alpha`, over-estimates above it), the rank correlation between the parameter
    error (:func:`parameter_error`) and the relative improvement ``1 - rms(gamma)/rms(0)``
    must be at least ``min_rho`` (needs 4 alphas). Alphas where either run diverged are left
    out of the correlation; those where gamma = 0 diverged and the adaptive run did not are
    counted separately ("stabilized").
    """
    imp = improvement_table(fig2)
    c0 = _curve(fig2, ORIGINAL, 0.0, "alpha")
    a_star = best_alpha(plant)
    checks: list[Check] = []
    summary: list[str] = []
    rhos: dict[tuple[float, str, str], float | None] = {}
    for g, by_alpha in imp.items():
        c = _curve(fig2, ORIGINAL, g, "alpha")
        stabilized = [a for a in c if not c[a]["diverged"] and a in c0 and c0[a]["diverged"]]
        for side, name in (("under", f"alpha < {a_star:.3f}"), ("over", f"alpha > {a_star:.3f}")):
            for j, dof in enumerate(("r", "phi")):
                pts = sorted(
                    (parameter_error(a, plant), v[j])
                    for a, v in by_alpha.items()
                    if v[j] is not None and ((a < a_star) if side == "under" else (a > a_star))
                )
                rho = rank_correlation([p[0] for p in pts], [p[1] for p in pts])
                passed = None if rho is None or len(pts) < 4 else rho >= min_rho
                extra = ""
                if pts:
                    extra = (
                        f"; improvement {pts[0][1]:+.0%} at error {pts[0][0]:.2f}, "
                        f"{pts[-1][1]:+.0%} at error {pts[-1][0]:.2f}"
                    )
                if side == "under" and stabilized:
                    extra += f"; adaptation also stabilizes {len(stabilized)} alphas where gamma = 0 diverged"
                checks.append(
                    Check(
                        f"gamma = {_g(g)}, {dof}, {name}: rank correlation(parameter error, relative improvement)"
                        f" >= {min_rho}",
                        passed,
                        f"rho = {_fmt(rho, '.2f')} over {len(pts)} alphas{extra}",
                    )
                )
                rhos[(g, side, dof)] = rho
        summary.append(
            f"g{_g(g)}: r {_fmt(rhos[(g, 'under', 'r')], '.2f')}/{_fmt(rhos[(g, 'over', 'r')], '.2f')}, "
            f"phi {_fmt(rhos[(g, 'under', 'phi')], '.2f')}/{_fmt(rhos[(g, 'over', 'phi')], '.2f')}"
        )
    # detail table on the coarse grid
    header = ["alpha", "param. error"] + [f"I_{d} g={_g(g)}" for d in ("r", "phi") for g in imp]
    alphas = sorted({a for by in imp.values() for a in by})
    coarse = [a for a in alphas if abs(a * 20 - round(a * 20)) < 1e-9] or alphas
    rows = []
    for a in coarse:
        row = [f"{a:.2f}", f"{parameter_error(a, plant):.3f}"]
        for j in range(2):
            for g in imp:
                v = imp[g].get(a, (None, None))[j]
                row.append("-" if v is None else f"{v:+.0%}")
        rows.append(row)
    return ClaimResult(
        "b",
        STATEMENT_B,
        checks,
        "rank correlation under/over-estimates: " + "; ".join(summary),
        [("Relative improvement 1 - rms(gamma)/rms(0) (Fig. 2; '-' where a run diverged)", header, rows)],
    )


# ---------------------------------------------------------------------------
# (c) tau_e
STATEMENT_C = "A large tau_e destabilizes the loop, and adaptation moves the onset of instability to smaller tau_e."


def claim_c(fig3: Sequence[Row], edges: Sequence[Row]) -> ClaimResult:
    """Claim (c) from the upper tau_e edges of Fig. 3.

    Checks: (1) for each gamma, the loop is stable at the nominal tau_e and diverges beyond
    an onset within the investigated range; (2) for each gamma > 0, its onset bracket lies
    entirely below gamma = 0's (``x_unstable(gamma) <= x_stable(0)``).
    """
    checks: list[Check] = []
    table = []
    gammas = _gammas(fig3)
    e0 = find_edge(edges, "fig3", ORIGINAL, 0.0, "tau_e")
    for g in gammas:
        e = find_edge(edges, "fig3", ORIGINAL, g, "tau_e")
        table.append([_g(g), _edge_text(e, 1e3, " ms")])
        checks.append(
            Check(
                f"gamma = {_g(g)}: stable at the nominal tau_e, unstable beyond an onset in the range",
                None if e is None else bool(e["found"]),
                _edge_text(e, 1e3, " ms"),
            )
        )
    for g in gammas:
        if g == 0:
            continue
        e = find_edge(edges, "fig3", ORIGINAL, g, "tau_e")
        if e is None or e0 is None or not e["found"] or not e0["found"]:
            passed, val = None, "an onset is missing"
        else:
            passed = e["x_unstable"] <= e0["x_stable"]
            val = f"{e['edge'] * 1e3:.3g} ms vs {e0['edge'] * 1e3:.3g} ms ({e['edge'] / e0['edge'] - 1:+.0%})"
        checks.append(Check(f"gamma = {_g(g)}: onset below gamma = 0's", passed, val))
    parts = []
    for g in gammas:
        e = find_edge(edges, "fig3", ORIGINAL, g, "tau_e")
        if e is not None:
            parts.append(f"gamma={_g(g)}: {e['edge'] * 1e3:.3g} ms" if e["found"] else f"gamma={_g(g)}: none")
    return ClaimResult(
        "c",
        STATEMENT_C,
        checks,
        "tau_e onset " + ", ".join(parts),
        [("Onset of instability in tau_e (Fig. 3, bisection)", ["gamma", "onset tau_e"], table)],
    )


# ---------------------------------------------------------------------------
# (d) modified law
STATEMENT_D = "Dropping - Lambda s_dot (modified SOSMC) helps slightly and widens the gamma = 0 stability range."


def claim_d(fig5: Sequence[Row], edges: Sequence[Row]) -> ClaimResult:
    """Claim (d) from Fig. 5.

    Checks: (1) for each gamma and DOF, the median of ``rms(modified) / rms(original)`` over
    the alphas where both are stable is below 1; (2) the modified law's smallest stable
    alpha at gamma = 0 lies below the original's (``x_unstable(mod) <= x_stable(orig)``).
    """
    checks: list[Check] = []
    table = []
    for g in _gammas(fig5, MODIFIED):
        co = _curve(fig5, ORIGINAL, g, "alpha")
        cm = _curve(fig5, MODIFIED, g, "alpha")
        common = [a for a in co if a in cm and not co[a]["diverged"] and not cm[a]["diverged"]]
        for dof in ("r", "phi"):
            ratios = [cm[a][f"rms_{dof}"] / co[a][f"rms_{dof}"] for a in common]
            if ratios:
                med = float(np.median(ratios))
                better = sum(q < 1 for q in ratios)
                val = (
                    f"median ratio {med:.3f} ({1 - med:+.1%}), range {min(ratios):.3f} .. {max(ratios):.3f}, "
                    f"better at {better} of {len(ratios)} alphas"
                )
                passed: bool | None = med < 1.0
                table.append(
                    [
                        _g(g),
                        dof,
                        str(len(ratios)),
                        f"{med:.3f}",
                        f"{min(ratios):.3f}",
                        f"{max(ratios):.3f}",
                        f"{better}/{len(ratios)}",
                    ]
                )
            else:
                val, passed = "no alpha where both are stable", None
            checks.append(
                Check(f"gamma = {_g(g)}, {dof}: modified law has the lower RMS (median ratio < 1)", passed, val)
            )
    eo = find_edge(edges, "fig5", ORIGINAL, 0.0, "alpha")
    em = find_edge(edges, "fig5", MODIFIED, 0.0, "alpha")
    if eo is None or em is None:
        passed, val = None, "no gamma = 0 edges"
    elif not eo["found"]:
        passed, val = None, "the original law is stable over the whole grid"
    elif not em["found"]:
        passed, val = True, f"modified: stable over the whole grid; original: edge {eo['edge']:.3f}"
    else:
        passed = em["x_unstable"] <= eo["x_stable"]
        val = f"smallest stable alpha: modified {em['edge']:.3f}, original {eo['edge']:.3f}"
    checks.append(Check("gamma = 0: modified law stable down to a smaller alpha", passed, val))
    em100 = find_edge(edges, "fig5", MODIFIED, 100.0, "alpha")
    summary = val + (f"; gamma=100 modified edge {_edge_text(em100)}" if em100 is not None else "")
    return ClaimResult(
        "d",
        STATEMENT_D,
        checks,
        summary,
        [
            (
                "rms(modified) / rms(original) over the alphas where both are stable (Fig. 5)",
                ["gamma", "DOF", "alphas", "median", "min", "max", "modified better"],
                table,
            )
        ],
    )


# ---------------------------------------------------------------------------
# convergence remark (Fig. 2 discussion)
STATEMENT_CONVERGENCE = (
    "The adaptation has not converged after two revolutions (the curves for gamma > 0 are not flat); "
    "over an extended period the error flattens out at the level obtained for correct initial parameters."
)


def _spread(rows_by_alpha: dict[float, tuple[float, float]]) -> tuple[float | None, float | None]:
    """max over alpha of |ln(rms(alpha) / rms(1))| for r and phi (None without alpha = 1)."""
    if 1.0 not in rows_by_alpha:
        return None, None
    ref = rows_by_alpha[1.0]
    out = []
    for j in range(2):
        vals = [abs(math.log(v[j] / ref[j])) for v in rows_by_alpha.values()]
        out.append(max(vals))
    return out[0], out[1]


def claim_convergence(per_rev: Sequence[Row], flat_tol: float = 0.25) -> ClaimResult:
    """The convergence remark, from the per-revolution RMS of the extended-horizon runs.

    For each gamma > 0 the spread of a curve is ``max_alpha |ln(rms(alpha) / rms(alpha=1))|``
    over the alphas stable through the horizon. Checks: (1) after revolution 2 the spread
    exceeds ``ln(1 + flat_tol)`` in r or phi (not converged); (2) after the last revolution it
    is at most ``ln(1 + flat_tol)`` in both (flat at the alpha = 1 level); (3) that level is
    the one of the paper's figure: ``rms(alpha = 1)`` after the last revolution is within a
    factor ``1 + flat_tol`` of its 2-revolution value in both DOF (it may drift, e.g. through
    the unmodeled motor dynamics).
    """
    checks: list[Check] = []
    if not per_rev:
        return ClaimResult(
            "convergence",
            STATEMENT_CONVERGENCE,
            [Check("extended-horizon runs", None, "not run (--revolutions 0)")],
            "not run",
        )
    n = max(int(r["n_revolutions"]) for r in per_rev)
    lim = math.log1p(flat_tol)
    table = []
    summary = []
    for g in sorted({float(r["gamma"]) for r in per_rev}):
        if g == 0:
            continue
        by: dict[int, dict[float, tuple[float, float]]] = {}
        for r in per_rev:
            if float(r["gamma"]) == g:
                by.setdefault(int(r["revolution"]), {})[float(r["alpha"])] = (r["rms_r"], r["rms_phi"])
        complete = set(by.get(n, {}))  # stable through the horizon
        at2 = {a: v for a, v in by.get(2, {}).items() if a in complete}
        atn = by.get(n, {})
        s2, sn = _spread(at2), _spread(atn)
        if s2[0] is None:
            checks.append(Check(f"gamma = {_g(g)}: not flat after 2 revolutions", None, "alpha = 1 missing"))
            checks.append(Check(f"gamma = {_g(g)}: flat after {n} revolutions", None, "alpha = 1 missing"))
            continue
        f2 = max(s2) > lim  # type: ignore[type-var]
        fn = max(sn) <= lim  # type: ignore[type-var]
        checks.append(
            Check(
                f"gamma = {_g(g)}: after 2 revolutions some alpha is off the alpha = 1 level by more than "
                f"{flat_tol:.0%}",
                bool(f2),
                f"worst factor r {math.exp(s2[0]):.2f}, phi {math.exp(s2[1]):.2f} over {len(at2)} alphas",
            )
        )
        checks.append(
            Check(
                f"gamma = {_g(g)}: after {n} revolutions every alpha is within {flat_tol:.0%} of the alpha = 1 level",
                bool(fn),
                f"worst factor r {math.exp(sn[0]):.2f}, phi {math.exp(sn[1]):.2f} over {len(atn)} alphas",
            )
        )
        drift = [atn[1.0][j] / at2[1.0][j] for j in range(2)]
        checks.append(
            Check(
                f"gamma = {_g(g)}: that level is the one of Fig. 2, i.e. rms(alpha = 1) after {n} revolutions is "
                f"within {flat_tol:.0%} of its 2-revolution value",
                all(abs(math.log(d)) <= lim for d in drift),
                f"rms(alpha = 1) revolution {n} / revolution 2: r {drift[0]:.2f}, phi {drift[1]:.2f}",
            )
        )
        table.append(
            [
                _g(g),
                f"{len(atn)}",
                f"{math.exp(s2[0]):.2f}",
                f"{math.exp(s2[1]):.2f}",
                f"{math.exp(sn[0]):.2f}",
                f"{math.exp(sn[1]):.2f}",
                f"{at2[1.0][0]:.3g} / {at2[1.0][1]:.3g}",
                f"{atn[1.0][0]:.3g} / {atn[1.0][1]:.3g}",
            ]
        )
        summary.append(f"g{_g(g)}: x{math.exp(max(s2)):.2f} -> x{math.exp(max(sn)):.2f}")
    return ClaimResult(
        "convergence",
        STATEMENT_CONVERGENCE,
        checks,
        f"worst factor vs alpha = 1, revolution 2 -> {n}: " + ", ".join(summary),
        [
            (
                f"Worst factor rms(alpha) / rms(alpha = 1) (either way), revolution 2 and revolution {n}",
                [
                    "gamma",
                    "alphas",
                    "r rev 2",
                    "phi rev 2",
                    f"r rev {n}",
                    f"phi rev {n}",
                    "alpha = 1 rms r / phi, rev 2 [m]",
                    f"alpha = 1 rms r / phi, rev {n} [m]",
                ],
                table,
            )
        ],
    )


def evaluate_claims(
    tables: dict[str, list[Row]],
    edges: Sequence[Row],
    per_revolution: Sequence[Row] = (),
    plant: PlantParams | None = None,
) -> list[ClaimResult]:
    """All claims from the figure tables (``fig2``, ``fig3``, ``fig5``), the edges and the horizon runs.

    ``plant`` is the simulated plant whose ``theta`` the parameter error of claim (b) is measured
    against (default Table 2; a reproduction around another base context passes its plant).
    """
    return [
        claim_a(tables.get("fig2", []), edges),
        claim_b(tables.get("fig2", []), plant=plant),
        claim_c(tables.get("fig3", []), edges),
        claim_d(tables.get("fig5", []), edges),
        claim_convergence(per_revolution),
    ]
