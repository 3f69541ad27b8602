"""The atlas figure: one panel per policy, side by side, log10(rms) on one shared colour scale.

Diverged points are grey (they have no RMS); each panel draws its policy's stability edges (white dots)
and the other policies' edges (small coloured marks), and a star at the base context's own point.
matplotlib is an optional dependency (the ``plots`` extra); the figure is built without pyplot state.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import numpy as np

from ...sim.context import DERIVED_FEATURES
from .run import edge_value

if TYPE_CHECKING:
    from . import Atlas
    from .spec import Axis


def figure_class() -> Any:
    """matplotlib's ``Figure`` class; ``DependencyNotInstalled`` (exit 3 on the command line) without matplotlib."""
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'matplotlib is not installed: the atlas figure needs it, run `pip install "sosmc-gym[plots]"` '
            "(or --no-figure)"
        ) from exc
    return Figure


def _base_value(atlas: Atlas, ax: Axis) -> float | None:
    t = ax.targets[0]
    v = DERIVED_FEATURES[t].get(atlas.base) if t in DERIVED_FEATURES else atlas.base.features().get(t)
    return float(v) if isinstance(v, (int, float)) and v is not None else None


def _edges(ax_x: Axis, ys: np.ndarray, rows: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([edge_value(ax_x, e) for e in rows]), np.array([e.y for e in rows])


def _cell_edges(values: np.ndarray, scale: str) -> np.ndarray:
    """Cell boundaries around grid points (geometric midpoints on a log axis)."""
    v = np.log(values) if scale == "log" else values.astype(float)
    if len(v) == 1:
        e = np.array([v[0] - 0.5, v[0] + 0.5])
    else:
        mid = 0.5 * (v[1:] + v[:-1])
        e = np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    return np.exp(e) if scale == "log" else e


def atlas_png(atlas: Atlas, dpi: int = 100) -> bytes:
    """The atlas figure as PNG bytes."""
    from matplotlib.colors import Normalize
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    Figure = figure_class()
    n = len(atlas.maps)
    fig = Figure(figsize=(4.2 * n + 1.2, 4.2), layout="constrained")
    axes = fig.subplots(1, n, sharex=True, sharey=True, squeeze=False)[0]
    logs = [np.log10(m.rms) for m in atlas.maps]
    finite = np.concatenate([v[np.isfinite(v)] for v in logs]) if logs else np.array([])
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (-6.0, -3.0)
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    norm = Normalize(vmin=lo, vmax=hi)
    import matplotlib

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.55")
    xe, ye = _cell_edges(atlas.xs, atlas.x.scale), _cell_edges(atlas.ys, atlas.y.scale)
    bx, by = _base_value(atlas, atlas.x), _base_value(atlas, atlas.y)
    mesh = None
    for i, (ax, m, lg) in enumerate(zip(axes, atlas.maps, logs, strict=True)):
        mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(lg), cmap=cmap, norm=norm, shading="flat")
        for j, other in enumerate(atlas.maps):
            if not other.edges:
                continue
            ex, ey = _edges(atlas.x, atlas.ys, other.edges)
            if j == i:
                ax.plot(ex, ey, "o", ms=2.6, mfc="white", mec="black", mew=0.4, ls="none", label="own edge", zorder=4)
            else:
                ax.plot(ex, ey, ".", ms=2.0, color=f"C{(j + 1) % 10}", ls="none", alpha=0.9,
                        label=f"edge of {other.policy.label}", zorder=3)  # fmt: skip
        if bx is not None and by is not None:
            ax.plot([bx], [by], "*", ms=9, mfc="red", mec="white", mew=0.6, ls="none", label="base context", zorder=5)
        frac = float(np.isfinite(m.rms).mean())
        ax.set_title(f"{m.policy.label}\nstable {100 * frac:.0f} % of the map", fontsize=9)
        ax.set_xscale(atlas.x.scale)
        ax.set_yscale(atlas.y.scale)
        for axis, a in ((ax.xaxis, atlas.x), (ax.yaxis, atlas.y)):
            if a.scale == "log":  # 1-2-5 ticks with plain labels (the default minor labels overlap)
                axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
                axis.set_major_formatter(FormatStrFormatter("%g"))
                axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(atlas.x.feature)
        if i == 0:
            ax.set_ylabel(atlas.y.feature)
        if n > 1 or any(mm.edges for mm in atlas.maps):
            ax.legend(loc="upper left", fontsize=6, framealpha=0.7)
    cb = fig.colorbar(mesh, ax=list(axes), shrink=0.9)
    cb.set_label("log10 rms [m]  (grey: diverged)")
    fig.suptitle(f"robustness atlas: {atlas.x.feature} x {atlas.y.feature}  ({len(atlas.xs)} x {len(atlas.ys)})",
                 fontsize=10)  # fmt: skip
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white")
    return buf.getvalue()


__all__ = ["atlas_png", "figure_class"]
