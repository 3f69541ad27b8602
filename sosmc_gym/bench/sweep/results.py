"""Gather a sweep's trials into one table: per configuration, each metric over the seeds.

Files written by :func:`write_results` into the sweep folder:

- ``results.json``: the spec, the base context (``"context"``, :meth:`Context.to_dict`), the backend,
  the reference results, every trial (its config, status, attempts, final metrics and history) and
  the per-configuration summaries; a sweep with a context also has the :data:`CONTEXT_METRICS`;
- ``trials.csv``: one row per trial (seed) with the final metrics;
- ``summary.csv`` and ``summary.md``: one row per (configuration, metric) with n, mean,
  95 % bootstrap CI, IQM, median, std (see :mod:`sosmc_gym.bench.sweep.stats`);
- ``plots/<metric>.png``: per configuration the seeds (dots), the mean with its 95 % CI
  (bar) and the IQM (diamond).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...files import atomic_write
from .stats import Summary, summarize

#: Metrics of the table: (key in the trial metrics, label with unit, lower is better).
METRICS: tuple[tuple[str, str, bool], ...] = (
    ("score", "leaderboard score (1 = SOSMC gamma=100)", True),
    ("rms_nominal", "nominal RMS hypot(rms_r, rms_phi) [m]", True),
    ("rms_r_nominal", "nominal rms_r [m]", True),
    ("rms_phi_nominal", "nominal rms_phi [m]", True),
    ("n_diverged", "diverged evaluation runs", True),
    ("train_wall_time_s", "training wall time [s]", True),
)


#: Metrics of a sweep with a context (:attr:`SweepSpec.has_context`): the trial's own task, besides the suite.
CONTEXT_METRICS: tuple[tuple[str, str, bool], ...] = (
    ("rms_context", "RMS hypot(rms_r, rms_phi) on the trial's context [m]", True),
    ("ratio_context", "RMS / SOSMC gamma=100's on the trial's context", True),
)


def metrics_for(spec: Any) -> tuple[tuple[str, str, bool], ...]:
    """The metrics of ``spec``'s tables: :data:`METRICS`, plus :data:`CONTEXT_METRICS` if it has a context."""
    return METRICS + CONTEXT_METRICS if spec.has_context else METRICS


def _labels() -> dict[str, str]:
    return {k: lab for k, lab, _ in (*METRICS, *CONTEXT_METRICS)}


def trial_record(config: dict[str, Any], metrics: dict[str, Any] | None, error: str = "",
                 history: Sequence[dict[str, Any]] = ()) -> dict[str, Any]:
    """One trial's entry of ``results.json`` (``config``: a :meth:`TrialConfig.to_dict`)."""
    from .spec import TrialConfig

    t = TrialConfig.from_dict(config)
    m = dict(metrics or {})
    status = "ok" if m.get("done") and not error else ("error" if error else "incomplete")
    return {"trial": t.name, "group": t.group, "seed": t.seed, "config": config, "status": status,
            "error": error, "attempts": m.get("attempts"), "timesteps": m.get("timesteps"),
            "metrics": m, "history": list(history)}  # fmt: skip


def _value(record: dict[str, Any], key: str) -> float | None:
    v = record["metrics"].get(key) if record["status"] == "ok" else None
    return None if v is None else float(v)


def summarize_groups(records: Sequence[dict[str, Any]], groups: Sequence[str],
                     metrics: Sequence[tuple[str, str, bool]] = METRICS) -> dict[str, dict[str, Summary]]:
    """``{group: {metric: Summary}}`` over the seeds of each group (finished trials only)."""
    out: dict[str, dict[str, Summary]] = {}
    for g in groups:
        mine = [r for r in records if r["group"] == g]
        out[g] = {key: summarize([_value(r, key) for r in mine]) for key, _, _ in metrics}
    return out


def _fmt(v: float | None, key: str) -> str:
    if v is None:
        return "-"
    if key.startswith("rms"):
        return f"{v * 1e6:.2f} um"
    if key == "n_diverged":
        return f"{v:.2f}"
    return f"{v:.4g}"


def summary_rows(summaries: dict[str, dict[str, Summary]]) -> list[dict[str, Any]]:
    """Flat rows (group, metric, n, mean, ci_low, ci_high, iqm, median, std)."""
    rows = []
    for g, per in summaries.items():
        for key, s in per.items():
            rows.append({"group": g, "metric": key, "n": s.n, "mean": s.mean, "ci_low": s.ci_low,
                         "ci_high": s.ci_high, "iqm": s.iqm, "median": s.median, "std": s.std})
    return rows


def _csv(rows: Sequence[dict[str, Any]], header: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(header), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in header})
    return buf.getvalue()


def render_markdown(summaries: dict[str, dict[str, Summary]], metrics: Sequence[str] = ("score", "rms_nominal",
                                                                                          "n_diverged")) -> str:
    """A Markdown table: one row per configuration, ``mean [95 % CI] (IQM)`` per metric."""
    labels = _labels()
    head = ["configuration", "seeds", *[labels[m] for m in metrics]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g, per in summaries.items():
        cells = [g, str(max(s.n for s in per.values()))]
        for m in metrics:
            s = per[m]
            ci = f" [{_fmt(s.ci_low, m)}, {_fmt(s.ci_high, m)}]" if s.ci_low is not None else ""
            iq = f" (IQM {_fmt(s.iqm, m)})" if s.iqm is not None else ""
            cells.append(f"{_fmt(s.mean, m)}{ci}{iq}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_metric(records: Sequence[dict[str, Any]], summaries: dict[str, dict[str, Summary]], key: str,
                path: Path) -> Path:
    """One figure: per configuration, the seeds, the mean with its 95 % CI and the IQM."""
    from matplotlib.figure import Figure

    label = _labels()[key]
    groups = list(summaries)
    fig = Figure(figsize=(max(4.0, 1.3 * len(groups) + 2), 3.6), layout="constrained")
    ax = fig.add_subplot()
    for i, g in enumerate(groups):
        vals = [v for r in records if r["group"] == g and (v := _value(r, key)) is not None]
        ax.plot([i] * len(vals), vals, "o", color="0.6", ms=4, label="seeds" if i == 0 else None)
        s = summaries[g][key]
        if s.mean is not None:
            lo = s.mean - s.ci_low if s.ci_low is not None else 0.0
            hi = s.ci_high - s.mean if s.ci_high is not None else 0.0
            ax.errorbar([i + 0.15], [s.mean], yerr=[[lo], [hi]], fmt="s", color="C0", capsize=4,
                        label="mean, 95 % bootstrap CI" if i == 0 else None)
            ax.plot([i + 0.3], [s.iqm], "D", color="C1", ms=5, label="IQM" if i == 0 else None)
    if key in ("score", "ratio_context"):
        ax.axhline(1.0, color="k", lw=0.8, ls="--", label="SOSMC gamma=100")
    ax.set_xticks(range(len(groups)), groups, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel(key, fontsize=8)
    ax.set_title(label, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return atomic_write(path, buf.getvalue())


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite_or_none(x) for x in v]
    return v


def write_results(out_dir: Path, report: dict[str, Any], plots: bool = True) -> list[Path]:
    """Write ``results.json``, the CSV and Markdown tables and (``plots``) one PNG per metric.

    Each file is written atomically (:func:`sosmc_gym.files.atomic_write`): a reader, or a
    resumed sweep, never sees half a file.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    records = report["trials"]
    summaries = {g: {k: Summary(**s) for k, s in per.items()} for g, per in report["summary"].items()}
    present = {k for per in summaries.values() for k in per}
    metrics = [m for m in (*METRICS, *CONTEXT_METRICS) if m[0] in present or m in METRICS]
    written = []
    p = out_dir / "results.json"
    atomic_write(p, json.dumps(_finite_or_none(report), indent=1))
    written.append(p)
    trial_header = ["trial", "group", "seed", "status", "attempts", "timesteps", *[k for k, _, _ in metrics], "error"]
    rows = [{**r, **{k: r["metrics"].get(k) for k, _, _ in metrics}} for r in records]
    p = out_dir / "trials.csv"
    atomic_write(p, _csv(rows, trial_header))
    written.append(p)
    p = out_dir / "summary.csv"
    atomic_write(p, _csv(summary_rows(summaries), ["group", "metric", "n", "mean", "ci_low", "ci_high", "iqm",
                                                   "median", "std"]))
    written.append(p)
    p = out_dir / "summary.md"
    shown = ("score", "rms_nominal", "n_diverged", *(k for k, _, _ in CONTEXT_METRICS if k in present))
    atomic_write(p, render_markdown(summaries, shown))
    written.append(p)
    if plots:
        for key, _, _ in metrics:
            if any(s[key].n for s in summaries.values() if key in s):
                written.append(plot_metric(records, summaries, key, out_dir / "plots" / f"{key}.png"))
    return written


__all__ = [
    "CONTEXT_METRICS",
    "METRICS",
    "metrics_for",
    "plot_metric",
    "render_markdown",
    "summarize_groups",
    "summary_rows",
    "trial_record",
    "write_results",
]
