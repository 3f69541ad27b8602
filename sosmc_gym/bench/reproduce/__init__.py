"""Reproduce the paper's Figs. 2 to 5 and evaluate its claims (SPEC section 6) in one call.

>>> from sosmc_gym.bench.reproduce import reproduce
>>> rep = reproduce("out/repro")                      # doctest: +SKIP
>>> [(c.key, c.verdict) for c in rep.claims]          # doctest: +SKIP

The command line is ``sosmc-gym reproduce --out DIR``. The directory receives one CSV per
figure (every run, bisection runs included), the PNG figures, ``stability_edges.csv``,
``horizon_per_revolution.csv``, ``context.json`` (the base context), ``claims.json`` and ``report.md``.

The experiments vary ``alpha``, ``gamma``, ``tau_e``, ``tau_m`` and the law around a *base context*
(``context=``, ``--context FILE.json``): by default :data:`~sosmc_gym.bench.reproduce.experiments.PAPER_CONTEXT`,
the benchmark task with the actuator limit off, which gives the paper's experiments; any other
:class:`~sosmc_gym.sim.context.Context` is honoured in every feature (its ``theta_hat0`` is the initial
estimate of the runs that do not set ``alpha``, its ``u_max`` the limit).

The directory is claimed exclusively for the whole run (:func:`sosmc_gym.files.claim_dir`): a
second reproduction started on the same ``DIR`` fails at once with a message naming the run
that holds it. From the claim until ``report.md`` (the last file) is in place, ``DIR`` holds
an ``.incomplete`` marker listing the files written so far; a run that was killed or failed
leaves it. A rerun on such a directory *replaces* the partial set (no ``--force`` needed): it
deletes the listed files and the stale temporary files, runs every experiment again (they
are deterministic) and writes every file anew.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ...errors import SosmcError
from ...files import ResultDir, claim_dir
from ...sim.context import Context
from ...sim.params import PlantParams
from . import figures as _figures
from .claims import ClaimResult, evaluate_claims
from .experiments import (
    CSV_FIELDS,
    EDGE_FIELDS,
    GRIDS,
    HAVE_VECTOR_ENV,
    PAPER_CONTEXT,
    REVOLUTION_FIELDS,
    Grid,
    base_value,
    check_base,
    default_workers,
    edge_tasks,
    get_grid,
    plan,
    run_edges,
    run_specs,
)
from .files import read_csv, rows_to_csv
from .report import render_report

#: File name of each figure's CSV and PNG.
FILES = {
    "fig2": "fig2_alpha",
    "fig3": "fig3_tau_e",
    "fig4": "fig4_tau_m",
    "fig5": "fig5_modified",
    "horizon": "horizon",
}

#: Default horizon of the extended-horizon experiment [revolutions].
DEFAULT_REVOLUTIONS = 50

#: File of the base context (``Context.to_json``) in a reproduction's directory.
CONTEXT_FILE = "context.json"


@dataclass
class Reproduction:
    """What :func:`reproduce` produced.

    Attributes
    ----------
    out_dir : Path
    claims : list of ClaimResult
    tables : dict of str to list of dict
        Result rows per figure (``fig2`` .. ``fig5``, ``horizon``).
    edges : list of dict
        Stability edges.
    per_revolution : list of dict
        Per-revolution RMS of the extended-horizon runs.
    wall_time : float
        Wall-clock time of simulations, claims and figures [s].
    n_runs : int
        Simulations run (distinct grid runs plus bisection runs).
    files : list of Path
    meta : dict
    """

    out_dir: Path
    claims: list[ClaimResult]
    tables: dict[str, list[dict[str, Any]]]
    edges: list[dict[str, Any]]
    per_revolution: list[dict[str, Any]]
    wall_time: float
    n_runs: int
    files: list[Path] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)


class _Progress:
    """The run's progress bar on stderr (rich, the leaderboard's style); a no-op when disabled."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.bar: Any = None
        if enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
                       TimeElapsedColumn())  # fmt: skip
            self.bar = Progress(*columns, console=Console(stderr=True))
            self.task = self.bar.add_task("reproduce", total=total)
            self.bar.start()

    def add_total(self, n: int) -> None:
        if self.bar is not None:
            total = self.bar.tasks[0].total or 0
            self.bar.update(self.task, total=total + n)

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.advance(self.task, n)

    def set(self, desc: str) -> None:
        if self.bar is not None:
            self.bar.update(self.task, description=desc)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _strip(row: dict[str, Any], figure: str, source: str) -> dict[str, Any]:
    out = {k: v for k, v in row.items() if k != "per_revolution"}
    out["figure"] = figure
    out["source"] = source
    return out


def reproduce(
    out_dir: str | os.PathLike[str],
    *,
    grid: str | Grid = "paper",
    revolutions: int = DEFAULT_REVOLUTIONS,
    workers: int | None = None,
    force: bool = False,
    progress: bool = True,
    make_figures: bool = True,
    command: str | None = None,
    batched: bool = True,
    backend: str = "local",
    address: str | None = None,
    context: Context | None = None,
) -> Reproduction:
    """Run every experiment of SPEC section 6, evaluate the claims and write the results.

    Parameters
    ----------
    out_dir : path
        Output directory; created if needed. An empty path, a file, an existing non-empty
        directory (unless ``force``) and a directory another run is writing are refused; the
        partial set of a reproduction that did not finish (its ``.incomplete`` marker) is
        replaced.
    grid : str or Grid
        Sweep values: ``"paper"`` (the default reproduction) or ``"quick"`` (a reduced grid
        for tests), see :data:`~sosmc_gym.bench.reproduce.experiments.GRIDS`.
    revolutions : int
        Horizon of the extended-horizon experiment [revolutions of 2 s]; the metric there is
        the RMS over the last revolution. 0 skips it. Figs. 2 to 5 always use the paper's two.
    workers : int, optional
        Worker processes (default: the CPUs available); 1 runs everything in this process.
    force : bool
        Overwrite the reproduction's files in a non-empty ``out_dir`` (each one atomically).
    progress : bool
        Show a progress bar over the runs (on stderr).
    make_figures : bool
        Write the PNG figures (needs matplotlib).
    command : str, optional
        The command line to quote in the report.
    batched : bool
        Run the grid in batched environments (:mod:`sosmc_gym.envs.vector_env`, same results to
        round-off, about 10 times less CPU per run); False runs one scalar env per run through
        :func:`~sosmc_gym.evaluate`. Bisections always use the scalar env.
    backend : str
        ``"local"`` (a process pool of ``workers``) or ``"ray"`` (Ray tasks: a local Ray runtime
        with ``workers`` CPUs, or the cluster at ``address``), see :mod:`sosmc_gym.bench.backends`.
        The results do not depend on it.
    address : str, optional
        Ray cluster to join (``backend="ray"`` only).
    context : Context, optional
        Base context of every run (default
        :data:`~sosmc_gym.bench.reproduce.experiments.PAPER_CONTEXT`: the paper's experiments). The runs
        replace its ``n_revolutions`` (2, or ``revolutions``), its initial estimate where they set ``alpha``
        (Figs. 2, 5, the horizon experiment and the alpha bisections) and, where they set them, both motors'
        ``tau_e`` (via ``L``) and ``tau_m`` (via ``k_m``); every other feature (``u_max`` included) is the
        base's. It is recorded in ``context.json`` and ``claims.json``; a custom path (no JSON form) is refused.

    Returns
    -------
    Reproduction
    """
    base = PAPER_CONTEXT if context is None else check_base(context)
    g = get_grid(grid)
    if revolutions is None or int(revolutions) != revolutions or revolutions < 0 or revolutions == 1:
        raise SosmcError(f"revolutions must be 0 (skip) or an integer >= 2, got {revolutions!r}")
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise SosmcError(f"workers must be >= 1, got {workers}")
    if make_figures:
        _require_matplotlib()
    with claim_dir(out_dir, force=force) as claim:  # completed after the last file, released on error
        return _reproduce(claim, out_dir, g, int(revolutions), workers, progress, make_figures, command, batched,
                          backend, address, base)  # fmt: skip


def _reproduce(claim: ResultDir, out_dir: Any, g: Grid, revolutions: int, workers: int, progress: bool,
               make_figures: bool, command: str | None, batched: bool, backend: str,
               address: str | None, base: Context) -> Reproduction:  # fmt: skip
    """The body of :func:`reproduce`, writing into the claimed directory ``claim``."""
    out = claim.path
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()

    specs_by_fig = plan(g, int(revolutions), base)
    all_specs = [s for specs in specs_by_fig.values() for s in specs]
    n_unique = len(set(all_specs))
    bar = _Progress(progress, n_unique)
    pool = None
    if workers > 1 or backend != "local" or address is not None:
        from ..backends import make_backend

        pool = make_backend(backend, workers=workers if address is None else None, address=address)
    try:
        bar.set("reproduce: grid runs")
        results = run_specs(
            all_specs,
            pool,
            on_done=bar.update,
            batched=batched,
            min_chunks=workers if pool is None else pool.parallelism,
        )
        tables = {fig: [_strip(results[s], fig, "grid") for s in specs] for fig, specs in specs_by_fig.items()}
        tasks = edge_tasks(g, tables, base)
        bar.add_total(len(tasks))
        bar.set("reproduce: bisections")
        edge_results = run_edges(tasks, pool, on_done=bar.update)
        edges = []
        n_bisection = 0
        for task, (edge, rows) in zip(tasks, edge_results, strict=True):
            edges.append(edge)
            n_bisection += len(rows)
            tables[task.figure].extend(_strip(r, task.figure, "bisection") for r in rows)
        per_rev = [
            {"controller": s.controller, "gamma": s.gamma, "alpha": s.alpha, "n_revolutions": s.n_revolutions,
             "revolution": j, "rms_r": rms_r, "rms_phi": rms_phi}
            for s in specs_by_fig.get("horizon", [])
            for j, rms_r, rms_phi in results[s]["per_revolution"]
        ]  # fmt: skip
        t_sim = time.perf_counter() - t0
        claims = evaluate_claims(tables, edges, per_rev, plant=_claims_plant(base))
        pngs: dict[str, bytes] = {}
        if make_figures:  # drawn in the pool too: matplotlib is the slowest part after batching
            swept = {"fig2": "alpha", "fig3": "tau_e", "fig4": "tau_m", "fig5": "alpha"}
            jobs = {f"{FILES[fig]}.png": (fig, tables[fig], base_value(base, p)) for fig, p in swept.items()}
            if per_rev:
                jobs["horizon.png"] = ("horizon", per_rev, None)
            bar.set("reproduce: figures")
            if pool is None:
                pngs = {name: _figures.render(*job) for name, job in jobs.items()}
            else:
                futs = {name: pool.submit(_figures.render, *job) for name, job in jobs.items()}
                pngs = {name: f.result() for name, f in futs.items()}
    except BaseException:
        if pool is not None:
            pool.terminate()  # an error or an interruption: stop the workers now
            pool = None
        raise
    finally:
        if pool is not None:
            pool.shutdown()
        bar.close()
    wall = time.perf_counter() - t0

    every = [r for rows in tables.values() for r in rows]
    stable = [r for r in every if not r["diverged"]]
    u_max = base.u_max
    at_limit = [r for r in every if r["peak_u_r"] >= 0.999 * u_max[0] or r["peak_u_phi"] >= 0.999 * u_max[1]]
    meta = {
        "command": command or f"sosmc-gym reproduce --out {out_dir}",
        "version": _version(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "grid": g.name,
        "revolutions": int(revolutions),
        "workers": workers,
        "backend": backend,
        "batched": bool(batched and HAVE_VECTOR_ENV),
        "cpus": default_workers(),
        "n_grid_runs": n_unique,
        "n_bisection_runs": n_bisection,
        "wall_time": wall,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "u_max": u_max,
        "context": base.to_dict(),
        "n_at_limit": len(at_limit),
        "n_at_limit_stable": sum(not r["diverged"] for r in at_limit),
        "sim_time": t_sim,
        "peak_u": (
            max((r["peak_u_r"] for r in stable), default=0.0),
            max((r["peak_u_phi"] for r in stable), default=0.0),
        ),
    }
    written: list[Path] = []
    csv_names = []
    for fig, rows in tables.items():
        name = f"{FILES[fig]}.csv"
        written.append(claim.write(name, rows_to_csv(rows, CSV_FIELDS)))
        csv_names.append(name)
    written.append(claim.write("stability_edges.csv", rows_to_csv(edges, EDGE_FIELDS)))
    csv_names.append("stability_edges.csv")
    if per_rev:
        written.append(claim.write("horizon_per_revolution.csv", rows_to_csv(per_rev, REVOLUTION_FIELDS)))
        csv_names.append("horizon_per_revolution.csv")
    for name, png in pngs.items():
        written.append(claim.write(name, png))
    written.append(claim.write(CONTEXT_FILE, base.to_json(indent=1) + "\n"))
    written.append(
        claim.write("claims.json", json.dumps({"meta": dict(meta), "claims": [c.to_dict() for c in claims]}, indent=2)
                    + "\n")
    )
    written.append(claim.write("report.md", render_report(claims, edges, meta, list(pngs), csv_names)))
    return Reproduction(out, claims, tables, edges, per_rev, wall, n_unique + n_bisection, written, meta)


def load_results(
    out_dir: str | os.PathLike[str],
) -> tuple[dict[str, list[dict[str, Any]]], list[dict[str, Any]], list[dict[str, Any]]]:
    """Read a reproduction's CSV files back: ``(tables, edges, per_revolution)``.

    ``evaluate_claims(*load_results(d))`` recomputes the report's verdicts from the files alone.
    """
    d = Path(out_dir)
    if not (d / "stability_edges.csv").is_file():
        raise SosmcError(f"{str(d)!r} holds no reproduction (stability_edges.csv missing)")
    tables = {fig: read_csv(d / f"{name}.csv") for fig, name in FILES.items() if (d / f"{name}.csv").is_file()}
    edges = read_csv(d / "stability_edges.csv")
    pr = d / "horizon_per_revolution.csv"
    return tables, edges, read_csv(pr) if pr.is_file() else []


def load_context(out_dir: str | os.PathLike[str]) -> Context:
    """The base context of a reproduction's directory (its ``context.json``; :data:`PAPER_CONTEXT` for a
    directory written before the file existed).

    ``evaluate_claims(*load_results(d), plant=...)`` with the plant of this context recomputes claim (b) of a
    reproduction around another base.
    """
    p = Path(out_dir) / CONTEXT_FILE
    if not p.is_file():
        return PAPER_CONTEXT
    return Context.from_json(p.read_text(encoding="utf-8"))


def _claims_plant(base: Context) -> PlantParams:
    """The plant whose ``theta`` claim (b) measures the parameter error against (the base's inertias)."""
    return PlantParams(theta1=base.theta1_total, theta2=base.theta2, theta3=base.theta3)


def _require_matplotlib() -> None:
    """Fail before any simulation if the figures cannot be drawn."""
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "the figures need matplotlib: pip install 'sosmc-gym[plots]', or pass --no-figures "
            "(make_figures=False) for the CSV files and the report only"
        ) from exc


def _version() -> str:
    from ...provenance import package_version

    return package_version()


__all__ = [
    "CONTEXT_FILE",
    "DEFAULT_REVOLUTIONS",
    "FILES",
    "GRIDS",
    "PAPER_CONTEXT",
    "Reproduction",
    "evaluate_claims",
    "load_context",
    "load_results",
    "reproduce",
]
