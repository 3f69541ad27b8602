"""Matplotlib figures of the reproduction (Figs. 2 to 5 and the extended horizon), as PNG bytes.

The paper's line types mark the adaptation gain: gamma = 0 solid, 1 dashed, 10 dotted,
100 dash-dotted. Each figure has two panels, the RMS of r and of r_d (phi_d - phi), both
in metres. Curves are drawn through the stable runs only, so they stop where the loop
went unstable; every diverged run is marked by a cross in a strip at the top of the
panel (one row of crosses per curve, in the curve's colour).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .experiments import LINESTYLES, MODIFIED, ORIGINAL, TAU_E_NOMINAL, TAU_M_NOMINAL

Row = dict[str, Any]

_ALPHA = "\N{GREEK SMALL LETTER ALPHA}"

#: Colours per gamma (the line type carries the paper's distinction; colour only helps).
GAMMA_COLORS = {0.0: "black", 1.0: "tab:blue", 10.0: "tab:green", 100.0: "tab:red"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _to_png(fig: Any, dpi: int = 90, colors: int = 128) -> bytes:
    """Render ``fig`` as PNG; with Pillow (a matplotlib dependency) reduced to a ``colors`` palette.

    The palette keeps the line art intact and makes the files about 3 times smaller.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white")
    _pyplot().close(fig)
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        return buf.getvalue()
    buf.seek(0)
    with Image.open(buf) as im:
        small = im.convert("RGB").quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
    out = io.BytesIO()
    small.save(out, format="PNG", optimize=True)
    return out.getvalue()


def _decade_label(v: float, pos: int) -> str:
    e = math.log10(v) if v > 0 else math.nan
    if not math.isfinite(e) or abs(e - round(e)) > 1e-9:
        return ""
    return f"{v:g}" if -2 <= round(e) <= 3 else f"1e{round(e):d}"


def _log_axis(ax: Any, which: str) -> None:
    """Logarithmic ``which`` ("x" or "y") axis with plain-text decade labels (no mathtext: faster to draw)."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    getattr(ax, f"set_{which}scale")("log")
    axis = getattr(ax, f"{which}axis")
    axis.set_major_formatter(FuncFormatter(_decade_label))
    axis.set_minor_formatter(NullFormatter())


def _curves(rows: Sequence[Row]) -> dict[tuple[str, float], list[Row]]:
    out: dict[tuple[str, float], list[Row]] = {}
    for r in rows:
        out.setdefault((r["controller"], float(r["gamma"])), []).append(r)
    return out


def sweep_figure(
    rows: Sequence[Row],
    param: str,
    title: str,
    xlabel: str,
    x_scale: float = 1.0,
    log_x: bool = False,
    nominal: float | None = None,
    style: Any = None,
) -> bytes:
    """Two panels (rms_r, rms_phi [m]) against ``param`` for every (controller, gamma) curve.

    Parameters
    ----------
    rows : sequence of dict
        Result rows with ``controller``, ``gamma``, ``param``, ``rms_r``, ``rms_phi``, ``diverged``.
    param : str
        Swept column (``alpha``, ``tau_e``, ``tau_m``).
    title, xlabel : str
        Figure title and x label.
    x_scale : float
        Factor applied to the swept values (1e3 for seconds -> ms).
    log_x : bool
        Logarithmic x axis.
    nominal : float, optional
        Nominal value of ``param`` (unscaled), drawn as a vertical line.
    style : callable, optional
        ``(controller, gamma) -> (label, color, linestyle)``; by default the gamma line types.

    Returns
    -------
    bytes
        The PNG image.
    """
    plt = _pyplot()
    if style is None:

        def style(controller: str, gamma: float) -> tuple[str, str, str]:
            return f"gamma = {gamma:g}", GAMMA_COLORS.get(gamma, "gray"), LINESTYLES.get(gamma, "-")

    fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.8), sharex=True)
    curves = sorted(_curves(rows).items(), key=lambda kv: (kv[0][0] != ORIGINAL, kv[0][1]))
    any_div = False
    for ax, col, name in zip(axes, ("rms_r", "rms_phi"), ("r", "r_d·φ"), strict=True):
        for i, ((controller, gamma), crow) in enumerate(curves):
            label, color, ls = style(controller, gamma)
            crow = sorted(crow, key=lambda r: float(r[param]))
            x = np.array([float(r[param]) * x_scale for r in crow])
            y = np.array([np.nan if r["diverged"] else float(r[col]) for r in crow])
            ax.plot(x, y, ls=ls, color=color, lw=1.6, label=label)
            xd = x[[bool(r["diverged"]) for r in crow]]
            if len(xd):
                any_div = True
                ypos = 0.97 - 0.035 * i
                ax.plot(
                    xd,
                    np.full(len(xd), ypos),
                    ls="none",
                    marker="x",
                    ms=4,
                    mew=1.0,
                    color=color,
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                )
        if nominal is not None:
            ax.axvline(nominal * x_scale, color="gray", lw=0.8, ls="-", alpha=0.7)
        _log_axis(ax, "y")
        if log_x:
            _log_axis(ax, "x")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"RMS of {name} error [m]")
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        ax.set_ylim(top=ax.get_ylim()[1] * (4.0 if any_div else 1.0))
    handles, labels = axes[0].get_legend_handles_labels()
    if any_div:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], ls="none", marker="x", color="gray"))
        labels.append("diverged run")
    if nominal is not None:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="gray", lw=0.8))
        labels.append("nominal")
    ncol = min(len(labels), 6 if max(len(s) for s in labels) <= 14 else 3)
    n_rows = -(-len(labels) // ncol)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0.0, 0.02 + 0.06 * n_rows, 1.0, 1.0))
    return _to_png(fig)


def fig2(rows: Sequence[Row], nominal: float = 1.0) -> bytes:
    """Fig. 2: RMS against the initial estimate scale alpha, for each gamma (``nominal``: the base's alpha)."""
    return sweep_figure(
        rows,
        "alpha",
        "Fig. 2: RMS against initial parameter estimates (SOSMC)",
        f"initial estimate scale {_ALPHA}  (theta_hat(0) = {_ALPHA} · theta_nom)",
        nominal=nominal,
    )


def fig3(rows: Sequence[Row], nominal: float = TAU_E_NOMINAL) -> bytes:
    """Fig. 3: RMS against the electrical time constant tau_e (L varied; ``nominal``: the base's) [s]."""
    return sweep_figure(
        rows,
        "tau_e",
        "Fig. 3: RMS against the electrical time constant τ_e (L varied)",
        "τ_e [ms]",
        x_scale=1e3,
        log_x=True,
        nominal=nominal,
    )


def fig4(rows: Sequence[Row], nominal: float = TAU_M_NOMINAL) -> bytes:
    """Fig. 4: RMS against the mechanical time constant tau_m (k_m varied; ``nominal``: the base's) [s]."""
    return sweep_figure(
        rows,
        "tau_m",
        "Fig. 4: RMS against the mechanical time constant τ_m (k_m varied)",
        "τ_m [ms]",
        x_scale=1e3,
        log_x=True,
        nominal=nominal,
    )


def fig5(rows: Sequence[Row], nominal: float = 1.0) -> bytes:
    """Fig. 5: original against modified SOSMC (black against red), gamma line types (``nominal``: base alpha)."""

    def style(controller: str, gamma: float) -> tuple[str, str, str]:
        law = "modified" if controller == MODIFIED else "original"
        return f"{law}, gamma = {gamma:g}", "tab:red" if controller == MODIFIED else "black", LINESTYLES.get(gamma, "-")

    return sweep_figure(
        rows,
        "alpha",
        "Fig. 5: original against modified SOSMC (without -Lambda s_dot)",
        f"initial estimate scale {_ALPHA}",
        nominal=nominal,
        style=style,
    )


def horizon(per_rev: Sequence[Row]) -> bytes:
    """RMS over each revolution of the extended-horizon runs: one panel column per gamma, one line per alpha."""
    plt = _pyplot()
    gammas = sorted({float(r["gamma"]) for r in per_rev})
    alphas = sorted({float(r["alpha"]) for r in per_rev})
    cmap = plt.get_cmap("viridis")
    fig, axes = plt.subplots(
        2, len(gammas), figsize=(3.0 * len(gammas) + 1.0, 5.4), sharex=True, sharey="row", squeeze=False
    )
    for jg, g in enumerate(gammas):
        for ia, a in enumerate(alphas):
            rr = sorted(
                (r for r in per_rev if float(r["gamma"]) == g and float(r["alpha"]) == a),
                key=lambda r: int(r["revolution"]),
            )
            if not rr:
                continue
            rev = [int(r["revolution"]) for r in rr]
            ref = a == 1.0
            kw = {
                "color": "black" if ref else cmap(ia / max(1, len(alphas) - 1)),
                "lw": 2.2 if ref else 1.2,
                "ls": LINESTYLES.get(g, "-"),
                "label": f"alpha = {a:g}",
            }
            axes[0, jg].plot(rev, [r["rms_r"] for r in rr], **kw)
            axes[1, jg].plot(rev, [r["rms_phi"] for r in rr], **kw)
        axes[0, jg].set_title(f"gamma = {g:g}", fontsize=10)
        axes[1, jg].set_xlabel("revolution")
        for ax in axes[:, jg]:
            _log_axis(ax, "y")
            ax.grid(True, which="both", lw=0.3, alpha=0.5)
            ax.axvline(2, color="gray", lw=0.8)
    axes[0, 0].set_ylabel("RMS of r error [m]")
    axes[1, 0].set_ylabel("RMS of r_d·φ error [m]")
    handles, labels = axes[0, -1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(8, len(labels)), frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(
        "Extended horizon: RMS over each revolution (alpha = 1 in black; the paper's metric is revolution 2)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0.0, 0.05, 1.0, 1.0))
    return _to_png(fig)


def render(figure: str, rows: Sequence[Row], nominal: float | None = None) -> bytes:
    """The PNG of ``figure`` (``"fig2"`` .. ``"fig5"``, ``"horizon"``) from its rows (picklable, for a pool).

    ``nominal`` marks the base context's value of the swept parameter (default: the paper's nominal;
    ignored by ``"horizon"``).
    """
    funcs = {"fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5, "horizon": horizon}
    if figure not in funcs:
        raise ValueError(f"Unknown figure {figure!r}. Available: {sorted(funcs)}")
    if nominal is None or figure == "horizon":
        return funcs[figure](rows)
    return funcs[figure](rows, nominal)
