r"""The robustness atlas: a 2-D map of the tracking RMS and the stability boundary over two context features.

>>> from sosmc_gym.bench.atlas import Axis, run_atlas
>>> atlas = run_atlas(Axis("alpha", 0.2, 2.0, 64, "log"), Axis("tau_e", 1e-3, 1e-2, 64, "log"),
...                   ["sosmc:gamma=0", "sosmc:gamma=100", "sosmc_modified:gamma=100"])  # doctest: +SKIP
>>> atlas.write("out/atlas")  # doctest: +SKIP

The command line is ``sosmc-gym atlas --x alpha --y tau_e --policy sosmc:gamma=100 --out DIR``.

What is mapped. For each policy and each grid point ``(x_i, y_j)``: one episode on the base context
(default :data:`~sosmc_gym.bench.reproduce.experiments.PAPER_CONTEXT`, the benchmark with the actuator
limit off, as the paper's model; ``base=`` / ``--context FILE.json`` for any other) with the two features
set (:mod:`~sosmc_gym.bench.atlas.spec`: any dotted feature of ``Context.replace``, the derived ``alpha``,
``motor_r.tau_e``, ..., both-joint names ``motor.X``, ``friction.X``, ...; ``tau_e``/``tau_m`` are **both**
motors). The controller's initial estimate is the point's ``theta_hat0``. Result: ``rms =
hypot(rms_r, rms_phi)`` over the last revolution (SPEC section 5) or *diverged*; the map shows
``log10(rms)``; a diverged point is never a number (grey in the PNG, empty cells in the CSV).
The stability boundary is bisected per row along ``x`` (:func:`~sosmc_gym.bench.atlas.run.bisect_boundary`).

Files (:meth:`Atlas.write`, a directory claimed with :func:`sosmc_gym.files.claim_dir`, every file written
atomically): ``atlas.csv`` (one line per policy and grid point), ``boundary.csv`` (one line per edge),
``atlas.json`` (axes, base context, policies, summaries, edges, timing, provenance) and ``atlas.png``
(one panel per policy, side by side, one shared log colour scale, each panel with its own boundary and
the other policies' dashed).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import SosmcError
from ...sim.context import Context
from .run import DEFAULT_BATCH, Edge, Outcome, bisect_boundary, check_axes, edge_value, grid_contexts, simulate_contexts
from .spec import Axis, PolicySpec

#: Default bisection steps per edge (the edge to 1/256 of a grid cell).
DEFAULT_BISECT = 8

#: Columns of ``atlas.csv``.
CSV_FIELDS = ("policy", "ix", "iy", "x", "y", "rms_r", "rms_phi", "rms", "diverged", "divergence_time")

#: Columns of ``boundary.csv``.
BOUNDARY_FIELDS = ("policy", "iy", "y", "x_stable", "x_unstable", "edge", "unstable_side", "n_bisections")

#: The files :meth:`Atlas.write` writes.
FILES = ("atlas.csv", "boundary.csv", "atlas.json", "atlas.png")


def default_base() -> Context:
    """The default base context: the benchmark with the actuator limit off (the paper's model, SPEC 6)."""
    from ..reproduce.experiments import PAPER_CONTEXT

    return PAPER_CONTEXT


@dataclass
class PolicyMap:
    """One policy's map: the grid's outcome (shape ``(ny, nx)``) and its stability edges."""

    policy: PolicySpec
    rms_r: np.ndarray
    rms_phi: np.ndarray
    diverged: np.ndarray
    divergence_time: np.ndarray
    edges: list[Edge]
    seconds: float

    @property
    def rms(self) -> np.ndarray:
        """``hypot(rms_r, rms_phi)`` [m], NaN where diverged."""
        return np.hypot(self.rms_r, self.rms_phi)

    def summary(self) -> dict[str, Any]:
        """Stable fraction, RMS range and its location, number of edges, seconds."""
        rms = self.rms
        ok = np.isfinite(rms)
        out: dict[str, Any] = {"label": self.policy.label, "points": int(rms.size),
                               "stable_fraction": float(ok.mean()), "edges": len(self.edges),
                               "seconds": self.seconds}  # fmt: skip
        if ok.any():
            out["rms_min"] = float(np.nanmin(rms))
            out["rms_max"] = float(np.nanmax(rms))
            out["rms_median"] = float(np.nanmedian(rms))
        return out


@dataclass
class Atlas:
    """What :func:`run_atlas` produced; :meth:`write` stores it."""

    x: Axis
    y: Axis
    xs: np.ndarray
    ys: np.ndarray
    base: Context
    maps: list[PolicyMap]
    n_bisect: int
    wall_time: float
    meta: dict[str, Any] = field(default_factory=dict)

    # ---- files ---------------------------------------------------------------------------------
    def csv_text(self) -> str:
        """``atlas.csv``: one line per policy and grid point; floats by ``repr``, empty where undefined."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(CSV_FIELDS)
        for m in self.maps:
            rms = m.rms
            for iy, yv in enumerate(self.ys):
                for ix, xv in enumerate(self.xs):
                    div = "true" if m.diverged[iy, ix] else "false"
                    w.writerow([m.policy.label, ix, iy, repr(float(xv)), repr(float(yv)), _cell(m.rms_r[iy, ix]),
                                _cell(m.rms_phi[iy, ix]), _cell(rms[iy, ix]), div, _cell(m.divergence_time[iy, ix])])
        return buf.getvalue()

    def boundary_rows(self) -> list[dict[str, Any]]:
        """The rows of ``boundary.csv``."""
        return [{"policy": m.policy.label, "iy": e.iy, "y": e.y, "x_stable": e.x_stable, "x_unstable": e.x_unstable,
                 "edge": edge_value(self.x, e), "unstable_side": e.unstable_side, "n_bisections": e.n_bisections}
                for m in self.maps for e in m.edges]  # fmt: skip

    def boundary_text(self) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=BOUNDARY_FIELDS, lineterminator="\n")
        w.writeheader()
        for r in self.boundary_rows():
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})
        return buf.getvalue()

    def to_dict(self) -> dict[str, Any]:
        """``atlas.json``: axes, grid, base context, policies and their summaries, edges, timing, provenance."""
        return {
            "atlas_version": 1,
            "x": self.x.to_dict(),
            "y": self.y.to_dict(),
            "xs": [float(v) for v in self.xs],
            "ys": [float(v) for v in self.ys],
            "base_context": self.base.to_dict(),
            "metric": "rms = hypot(rms_r, rms_phi) over the last revolution [m]; diverged per SPEC section 5",
            "n_bisect": self.n_bisect,
            "policies": [{**m.policy.to_dict(), "summary": m.summary()} for m in self.maps],
            "boundary": self.boundary_rows(),
            "wall_time_s": self.wall_time,
            **self.meta,
        }

    def png(self, dpi: int = 100) -> bytes:
        """``atlas.png`` (matplotlib, the ``plots`` extra)."""
        from .plot import atlas_png

        return atlas_png(self, dpi=dpi)

    def write(self, out_dir: str | os.PathLike[str], force: bool = False, figure: bool = True) -> list[Path]:
        """Write :data:`FILES` into ``out_dir`` (claimed exclusively; refused if it holds a result, unless ``force``).

        Returns the written paths. ``figure=False`` skips the PNG (no matplotlib needed).
        """
        from ...files import claim_dir

        png = self.png() if figure else None  # before the claim: a missing matplotlib leaves nothing behind
        with claim_dir(out_dir, force=force) as claim:
            paths = [claim.write("atlas.csv", self.csv_text()), claim.write("boundary.csv", self.boundary_text())]
            if png is not None:
                paths.append(claim.write("atlas.png", png))
            paths.append(claim.write("atlas.json", json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"))
        return paths


def _cell(v: float) -> str:
    return "" if not math.isfinite(float(v)) else repr(float(v))


def run_atlas(
    x: Axis,
    y: Axis,
    policies: Sequence[str | PolicySpec],
    *,
    base: Context | None = None,
    n_bisect: int = DEFAULT_BISECT,
    batch: int = DEFAULT_BATCH,
    num_threads: int = 1,
    progress: bool | Callable[[int], None] = False,
) -> Atlas:
    """Map ``rms`` and the stability boundary of each policy over the ``x`` by ``y`` grid.

    Parameters
    ----------
    x, y : Axis
        The axes (features, ranges, grid sizes, scales); checked against ``base``.
    policies : sequence of str or PolicySpec
        ``NAME`` or ``NAME:gamma=G`` (:class:`PolicySpec`), one panel each, in order.
    base : Context, optional
        Every other feature of the task (default :func:`default_base`).
    n_bisect : int
        Bisection steps per stability edge, 0 .. 30.
    batch : int
        Largest vector-env batch [rows].
    num_threads : int
        numba threads of the vector env (same results for any value).
    progress : bool or callable
        A progress bar over the episodes on stderr (True; rich), or a callable given the episodes finished.

    Raises
    ------
    SosmcError
        Unknown feature or policy, equal axes, a grid point that is no valid context, a bad number.
    """
    if base is None:
        base = default_base()
    if not isinstance(base, Context):
        raise TypeError(f"base must be a sosmc_gym.sim.context.Context, got {type(base).__name__}")
    if not isinstance(x, Axis) or not isinstance(y, Axis):
        raise TypeError("x and y must be sosmc_gym.bench.atlas.Axis objects")
    if isinstance(n_bisect, bool) or not isinstance(n_bisect, int) or not 0 <= n_bisect <= 30:
        raise SosmcError(f"n_bisect must be an integer in 0 .. 30, got {n_bisect!r}")
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise SosmcError(f"batch must be an integer >= 1, got {batch!r}")
    if isinstance(policies, (str, PolicySpec)):
        policies = [policies]
    specs = [p if isinstance(p, PolicySpec) else PolicySpec.parse(p) for p in policies]
    if not specs:
        raise SosmcError("run_atlas needs at least one policy")
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise SosmcError(f"a policy is given twice: {labels}")
    x, y = x.bind(base), y.bind(base)
    check_axes(x, y)
    xs, ys = x.values(), y.values()
    t0 = time.perf_counter()
    contexts = grid_contexts(base, x, y, xs, ys)
    bar = None
    if progress is True:  # rich, on stderr, as the leaderboard's
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn())  # fmt: skip
        bar = Progress(*columns, console=Console(stderr=True))
        task = bar.add_task("atlas", total=len(contexts) * len(specs))
        bar.start()

        def tick(n: int) -> None:
            bar.advance(task, n)
    else:
        tick = progress or None  # type: ignore[assignment]
    maps = []
    try:
        for spec in specs:
            t = time.perf_counter()
            if bar is not None:
                bar.update(task, description=f"atlas {spec.label}")
            out: Outcome = simulate_contexts(spec, contexts, batch=batch, num_threads=num_threads, progress=tick)
            shape = (len(ys), len(xs))
            div = out.diverged.reshape(shape)
            if bar is not None:
                bar.update(task, description=f"atlas {spec.label}: boundary")
            edges = bisect_boundary(spec, base, x, y, xs, ys, div, n_bisect, batch=batch, num_threads=num_threads)
            maps.append(PolicyMap(spec, out.rms_r.reshape(shape), out.rms_phi.reshape(shape), div,
                                  out.divergence_time.reshape(shape), edges, time.perf_counter() - t))  # fmt: skip
    finally:
        if bar is not None:
            bar.stop()
    from ..export import provenance_record

    meta = {"provenance": provenance_record(), "num_threads": num_threads}
    return Atlas(x, y, xs, ys, base, maps, n_bisect, time.perf_counter() - t0, meta)


__all__ = ["BOUNDARY_FIELDS", "CSV_FIELDS", "DEFAULT_BISECT", "FILES", "Atlas", "Axis", "PolicyMap", "PolicySpec",
           "default_base", "run_atlas"]  # fmt: skip
