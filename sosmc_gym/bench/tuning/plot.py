"""The optimisation history figure of a tuning record (PNG): train ``J`` per trial, the best so far, the choice.

matplotlib is an optional dependency (the ``plots`` extra); the figure is built without pyplot state.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from .objective import FAIL_PENALTY


def figure_class() -> Any:
    """matplotlib's ``Figure`` class; ``DependencyNotInstalled`` (exit 3 on the command line) without matplotlib."""
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'matplotlib is not installed: the tuning history figure needs it, run `pip install "sosmc-gym[plots]"` '
            "(or --no-figure)"
        ) from exc
    return Figure


def history_png(record: dict[str, Any], dpi: int = 110) -> bytes:
    """The figure of ``record`` as PNG bytes.

    Left: the mean log ratio on the train draws per trial (trials with failed draws as crosses at the top),
    the best train ``J`` so far, the paper's gains (0 for SOSMC by construction) and the chosen trial.
    Right: the top trials' train against validation mean log ratio (crosses: failed validation draws).
    """
    Figure = figure_class()
    trials = record["trials"]
    n = np.array([t["number"] for t in trials])
    mlr = np.array([t["train"]["mean_log_ratio"] for t in trials])
    nf = np.array([t["train"]["n_failed"] for t in trials])
    J = np.array([t["train"]["objective"] for t in trials])
    ok = nf == 0
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax, bx = fig.subplots(1, 2, width_ratios=(2.2, 1.0))
    ax.scatter(n[ok], mlr[ok], s=12, color="C0", label="trial (no failed draw)")
    top = float(np.max(mlr[ok])) if ok.any() else 1.0
    if (~ok).any():
        ax.scatter(n[~ok], np.full((~ok).sum(), top), marker="x", s=14, color="C3",
                   label=f"trial with failed draws (J + {FAIL_PENALTY:g} per draw)")  # fmt: skip
    best = np.minimum.accumulate(J)
    ax.step(n, np.where(best < FAIL_PENALTY, best, np.nan), where="post", color="k", lw=1.2, label="best J so far")
    ax.axhline(record["paper"]["train"]["mean_log_ratio"], color="C2", ls="--", lw=1, label="paper's gains")
    c = record["chosen"]["number"]
    ax.scatter([c], [record["chosen"]["train"]["mean_log_ratio"]], s=80, facecolors="none", edgecolors="C1",
               lw=2, label=f"chosen (trial {c})")  # fmt: skip
    ax.set_xlabel("trial")
    ax.set_ylabel("mean log(rms / rms SOSMC gamma=100) on train")
    ax.set_title(f"{record['label']}: {record['n_trials']} trials, seed {record['seed']}")
    ax.legend(fontsize=7, loc="upper right")
    sel = record["selection"]
    tx = [trials[s["number"]]["train"]["mean_log_ratio"] for s in sel]
    vy = [s["validation"]["mean_log_ratio"] for s in sel]
    vf = np.array([s["validation"]["n_failed"] for s in sel]) > 0
    bx.scatter(np.array(tx)[~vf], np.array(vy)[~vf], color="C0", s=18, label="no failed draw")
    if vf.any():
        bx.scatter(np.array(tx)[vf], np.array(vy)[vf], color="C3", marker="x", s=22, label="failed draws (not chosen)")
    for s, x, y in zip(sel, tx, vy, strict=True):
        nf = s["validation"]["n_failed"]
        text = str(s["number"]) + (f" ({nf} failed)" if nf else "")
        bx.annotate(text, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    bx.scatter([record["chosen"]["train"]["mean_log_ratio"]], [record["chosen"]["validation"]["mean_log_ratio"]],
               s=80, facecolors="none", edgecolors="C1", lw=2)  # fmt: skip
    bx.set_xlabel("train mean log ratio")
    bx.set_ylabel("validation mean log ratio")
    bx.set_title(f"top {len(sel)} re-evaluated on validation", fontsize=9)
    bx.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


__all__ = ["figure_class", "history_png"]
