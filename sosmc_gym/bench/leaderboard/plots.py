"""Leaderboard figures (PNG, next to the tables); needs matplotlib (``pip install sosmc-gym[plots]``).

- ``leaderboard_rms.png``: one panel per suite entry, a bar per policy with its RMS
  ``hypot(rms_r, rms_phi)`` [m] on a log axis (the randomized set: the mean over the draws,
  with the worst case as a tick); a diverged run is a hatched red bar up to the panel's top.
- ``leaderboard_xy.png``: the end-effector path ``(r cos phi, r sin phi)`` of the best-ranked
  policy against adaptive SOSMC gamma = 100 and the desired path on the nominal scenario
  (last revolution, the error magnified by a power of ten), with the tracking error
  ``hypot(r_d - r, r_d (phi_d - phi))`` over time below.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...files import ResultDir, atomic_write

#: ``write(path, png_bytes) -> path``: how a figure is stored (default :func:`sosmc_gym.files.atomic_write`).
Writer = Callable[[Path, bytes], Path]

#: The colour of each shipped policy, the same in every figure of both suites (label -> colour; a key ending
#: in "*" matches the labels it starts, e.g. both suites' re-learned ILC). Picked to be told apart: any two are
#: at least 25 apart in CIELAB (delta E 1976; ``tests/test_cli_output.py`` checks it), the reference is black.
POLICY_COLORS: dict[str, str] = {
    "SOSMC gamma=100": "#000000",
    "SOSMC gamma=0": "#9ecae1",
    "SOSMC gamma=1": "#4292c6",
    "SOSMC gamma=10": "#08306b",
    "modified SOSMC gamma=100": "#ff7f00",
    "Kelly gamma=100": "#33a02c",
    "computed-torque PD": "#984ea3",
    "SOSMC tuned": "#e31a1c",
    "modified SOSMC tuned": "#f781bf",
    "ILC (shipped, nominal-trained, frozen)": "#8c564b",
    "ILC re-learned*": "#bcbd22",
    "RL ppo_residual_sosmc_suite2_turning_wide": "#00c5cd",
    "RL ppo_residual_sosmc_suite2_turning": "#7f7f7f",
    "RL recurrent_ppo_residual_sosmc_suite2_inv": "#fdbf6f",
}

#: Colours of the other policies (yours, an agent not listed above), drawn dashed: each label gets the first
#: free one from a hash of the label, among the policies of the run (:func:`policy_styles`).
EXTRA_COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#a6761d", "#6a3d9a", "#b15928",
                "#fb9a99", "#b2df8a", "#cab2d6", "#666666")  # fmt: skip


def shipped_color(label: str) -> str | None:
    """The colour of :data:`POLICY_COLORS` for ``label``, or None for a policy not listed there."""
    if label in POLICY_COLORS:
        return POLICY_COLORS[label]
    for key, color in POLICY_COLORS.items():
        if key.endswith("*") and label.startswith(key[:-1]):
            return color
    return None


def policy_styles(labels: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Line style (``color``, ``ls``) of each of ``labels``, the policies of one run: the shipped ones their
    :data:`POLICY_COLORS` (solid), the others a colour of :data:`EXTRA_COLORS` chosen by a CRC-32 of the label,
    the next free one if another label of the run has it (dashed). The same for every figure drawn with the
    same labels, whatever their order, and for a label on its own the same in every run where it does not
    collide."""
    import zlib

    out: dict[str, dict[str, Any]] = {}
    for label in labels:
        color = shipped_color(label)
        if color is not None:
            out[label] = {"color": color, "ls": "-"}
    used: set[str] = set()
    for label in sorted(set(labels) - set(out)):
        start = zlib.crc32(label.encode()) % len(EXTRA_COLORS)
        picks = [EXTRA_COLORS[(start + k) % len(EXTRA_COLORS)] for k in range(len(EXTRA_COLORS))]
        color = next((c for c in picks if c not in used), picks[0])  # more than 12 others: colours repeat
        used.add(color)
        out[label] = {"color": color, "ls": "--"}
    return out


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path, write: Writer | None = None) -> Path:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    (write or atomic_write)(path, buf.getvalue())
    return path


def plot_rms_bars(report: dict[str, Any], path: Path, write: Writer | None = None) -> Path:
    """Per-entry bar chart of each policy's RMS (log scale); returns ``path`` (stored by ``write``)."""
    plt = _pyplot()
    entries = [e["name"] for e in report["suite"]]
    policies = report["policies"]
    labels = [p["label"] for p in policies]
    n = len(entries)
    ncol = min(5, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 0.28 * len(labels) * nrow + 1.5 * nrow),
                             sharey=True, squeeze=False)  # fmt: skip
    y = np.arange(len(labels))
    colors = [policy_styles(labels)[label]["color"] for label in labels]  # as in every figure
    for ax, name in zip(axes.flat, entries, strict=False):
        vals = []
        worst = []
        div = []
        for p in policies:
            e = p["scenarios"][name]
            vals.append(e["rms_mean"])
            worst.append(e["rms_worst"])
            div.append(e["n_diverged"] > 0)
        finite = [v for v in vals + worst if v is not None]
        top = max(finite) * 3 if finite else 1.0
        bottom = min(finite) / 3 if finite else 1e-6
        for i, (v, w, d) in enumerate(zip(vals, worst, div, strict=True)):
            if v is None:  # every run diverged
                ax.barh(i, top - bottom, left=bottom, color="none", edgecolor="tab:red", hatch="///")
                ax.text(bottom * 1.1, i, "diverged", va="center", fontsize=7, color="tab:red")
                continue
            ax.barh(i, v - bottom, left=bottom, color=colors[i])
            if d:
                ax.text(v * 1.1, i, "some diverged", va="center", fontsize=6, color="tab:red")
            elif w is not None and w != v:
                ax.plot([w], [i], marker="|", color="k", markersize=8)
        ax.set_xscale("log")
        ax.set_xlim(bottom, top)
        ax.set_title(name, fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_yticks(y, labels, fontsize=7)
        ax.grid(axis="x", which="both", alpha=0.3)
    axes.flat[0].invert_yaxis()  # shared y: the best-ranked policy on top everywhere
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.supxlabel("RMS hypot(rms_r, rms_phi) [m] (randomized: mean, | = worst)", fontsize=9)
    fig.suptitle(f"sosmc-gym leaderboard, suite {report['provenance']['suite_version']}", fontsize=10)
    fig.tight_layout()
    _save(fig, path, write)
    plt.close(fig)
    return path


def _xy(q: np.ndarray) -> np.ndarray:
    """End-effector position ``[x, y]`` (2, K) [m] from joint positions ``q`` (K, 2) [m, rad]."""
    return np.array([q[:, 0] * np.cos(q[:, 1]), q[:, 0] * np.sin(q[:, 1])])


def plot_xy(
    series: dict[str, dict[str, Any]], best: str, reference: str, path: Path, n_revolutions: float = 2.0,
    write: Writer | None = None, labels: Sequence[str] | None = None,
) -> Path:
    """xy tracking picture of ``best`` against ``reference`` on the nominal scenario.

    Parameters
    ----------
    series : dict of str to dict
        Policy label -> ``{"t", "q", "q_d"}`` (lists or arrays: (K+1,), (K+1, 2), (K+1, 2)).
    best, reference : str
        Labels to draw (``best`` may equal ``reference``).
    path : Path
        Output PNG.
    n_revolutions : float
        Revolutions in the episode (the xy panel shows the last one).
    write : callable, optional
        ``write(path, png_bytes)`` stores the figure (default: an atomic write).
    labels : sequence of str, optional
        Every policy of the run, for the colours of :func:`policy_styles` (default: the keys of ``series``).
    """
    plt = _pyplot()
    fig, (ax, ax_e) = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [1, 1.3]})
    colors = policy_styles([*(labels or series), reference, best])  # each policy's colour in every figure
    labels = [lab for lab in dict.fromkeys((reference, best)) if lab in series]
    styles = [{"color": colors[lab]["color"], "lw": 1.2, "ls": "-" if i == 0 else "--"} for i, lab in enumerate(labels)]
    curves = []
    for label in labels:
        s = series[label]
        t, q, q_d = np.asarray(s["t"]), np.asarray(s["q"]), np.asarray(s["q_d"])
        n = min(len(t), len(q), len(q_d))
        t, q, q_d = t[:n], q[:n], q_d[:n]
        curves.append((label, t, q, q_d))
    # Magnify the error of the last revolution so that its largest value draws as ~5 cm.
    last = []
    for _, t, q, q_d in curves:
        m = t >= t[-1] - (t[-1] - t[0]) / n_revolutions - 1e-9
        last.append(np.max(np.hypot(*(_xy(q[m]) - _xy(q_d[m])))) if np.any(m) else 0.0)
    worst = max([v for v in last if np.isfinite(v) and v > 0], default=1e-4)
    mag = 10.0 ** math.floor(math.log10(0.05 / worst))
    for i, ((label, t, q, q_d), style) in enumerate(zip(curves, styles, strict=False)):
        m = t >= t[-1] - (t[-1] - t[0]) / n_revolutions - 1e-9
        p_d, p = _xy(q_d[m]), _xy(q[m])
        if i == 0:
            ax.plot(*p_d, color="k", lw=3, alpha=0.25, label="desired")
        ax.plot(*(p_d + mag * (p - p_d)), label=label, **style)
        err = np.hypot(q_d[:, 0] - q[:, 0], q_d[:, 0] * (q_d[:, 1] - q[:, 1]))
        ax_e.semilogy(t, np.maximum(err, 1e-7), label=label, **style)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"nominal, last revolution: path with the error x {mag:g}")
    ax.legend(fontsize=8)
    ax_e.set_xlabel("t [s]")
    ax_e.set_ylabel("|error| = hypot(r_d - r, r_d (phi_d - phi)) [m]")
    t_end = max(float(c[1][-1]) for c in curves) if curves else 0.0
    ax_e.axvspan(t_end - t_end / n_revolutions, t_end, color="k", alpha=0.06, label="metric window")
    ax_e.set_title("tracking error over the episode")
    ax_e.grid(alpha=0.3, which="both")
    ax_e.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path, write)
    plt.close(fig)
    return path


def make_plots(
    report: dict[str, Any], episodes: Sequence[Any], out_dir: Path | ResultDir, reference: str
) -> list[Path]:
    """Both figures into ``out_dir``; returns their paths (the xy picture only with nominal results).

    ``out_dir`` is a directory, or a claimed :class:`~sosmc_gym.files.ResultDir` (the figures
    are then recorded in its ``.incomplete`` marker as they are written).
    """
    write: Writer | None = None
    if isinstance(out_dir, ResultDir):
        claim = out_dir

        def write(path: Path, data: bytes) -> Path:
            return claim.write(path.name, data)

        out_dir = claim.path
    out_dir = Path(out_dir)
    paths = [plot_rms_bars(report, out_dir / "leaderboard_rms.png", write)]
    series = {ep.policy: ep.series for ep in episodes if ep.scenario == "nominal" and ep.series and not ep.error}
    ranked = [p["label"] for p in report["policies"]]
    if not ranked:
        return paths
    if ranked[0] != reference:
        best: str | None = ranked[0]
    else:  # the reference leads: draw it against the runner-up
        best = next((lab for lab in ranked[1:] if lab in series), None)
    if series and reference in series and best is not None:
        paths.append(plot_xy(series, best, reference, out_dir / "leaderboard_xy.png", write=write, labels=ranked))
    return paths


__all__ = ["EXTRA_COLORS", "POLICY_COLORS", "make_plots", "plot_rms_bars", "plot_xy", "policy_styles", "shipped_color"]
