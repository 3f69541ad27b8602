"""Suite-2.0 leaderboard outputs: the printed table, ``leaderboard.{md,csv,json}`` and performance profiles.

The generalization ranking comes first everywhere; every row shows the policy's errors (the median RMS of
its successful draws per test set and its nominal RMS, in micrometres), not only ratios. Files are written
atomically into a claimed directory as in suite 1.0 (:mod:`sosmc_gym.bench.leaderboard.output`).
"""

from __future__ import annotations

import io
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...files import ResultDir, atomic_write
from ...tables import PrintedTable
from .output import ResultFormat, csv_number, csv_text, markdown_head, markdown_tail
from .output import format_um as _um
from .output import md_table as _md_table

#: Columns of the suite-2.0 leaderboard.csv (one row per policy, set and draw).
CSV_COLUMNS2 = (
    "policy", "set", "index", "component", "seed", "ratio", "failed", "rms_r", "rms_phi", "rms", "diverged",
    "divergence_time", "reason", "error_kind", "error",
)  # fmt: skip

#: Test-set columns of the headline table: set -> header.
SET_HEADERS = {"interpolation": "interp", "extrapolation": "extrap", "unseen_paths": "unseen", "nominal": "nominal",
               "repeat": "repeat"}  # fmt: skip

EXPOSURE_TEXT = {"none": "-", "unknown": "unknown", "declared": "declared", "repeat": "learns on the task"}


def _pct(v: float) -> str:
    return f"{100 * v:.0f}" if v == 0 or v >= 0.1 else f"{100 * v:.1f}"


def _ratio(v: float) -> str:
    return f"{v:.3g}" if v >= 1e-3 else f"{v:.2e}"


def _row_entry(report: dict[str, Any], set_name: str, policy: str) -> dict[str, Any] | None:
    for r in report["sets"].get(set_name, {}).get("ranking", []):
        if r["policy"] == policy:
            return r
    return None


def set_cell(report: dict[str, Any], set_name: str, policy: str) -> str:
    """``median RMS [um]`` of ``policy``'s successful draws on ``set_name``, with ``(k fail)`` after it;
    ``excl.`` if it is left out of that set, ``-`` if it did not run there."""
    if any(e["policy"] == policy for e in report["sets"].get(set_name, {}).get("excluded", [])):
        return "excl."
    r = _row_entry(report, set_name, policy)
    if r is None:
        return "-"
    med = "all fail" if r["rms_median"] is None else _um(r["rms_median"])
    return med + (f" ({r['n_failed']} fail)" if r["n_failed"] and r["rms_median"] is not None else "")


def track_rows(report: dict[str, Any], track: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows of a track's ranking (as printed and in leaderboard.md)."""
    t = report["tracks"][track]
    exposure = {p["label"]: p["exposure"]["status"] for p in report["policies"]}
    cols = list(t["sets"]) + (["nominal"] if "nominal" not in t["sets"] and "nominal" in report["sets"]
                              and "ranking" in report["sets"]["nominal"] else [])  # fmt: skip
    header = ["rank", "policy", "fail % [95% CI]", "IQM rho [95% CI]", "P(better)",
              *[f"{SET_HEADERS.get(c, c)} [um]" for c in cols], "exposure"]  # fmt: skip
    rows = []
    for r in t["ranking"]:
        rows.append([
            str(r["rank"]), r["policy"],
            f"{_pct(r['failure_rate'])} [{_pct(r['failure_ci_low'])}, {_pct(r['failure_ci_high'])}]",
            f"{_ratio(r['iqm_ratio'])} [{_ratio(r['ci_low'])}, {_ratio(r['ci_high'])}]",
            f"{r['prob_improvement']:.2f}",
            *[set_cell(report, c, r["policy"]) for c in cols],
            EXPOSURE_TEXT.get(exposure.get(r["policy"], "unknown"), "unknown"),
        ])  # fmt: skip
    for e in t["excluded"]:
        rows.append(["-", e["policy"], "", "", "", *["" for _ in cols], "excluded: " + e["reason"]])
    return header, rows


def track_tables(report: dict[str, Any]) -> list[PrintedTable]:
    """One printed table per track, generalization first, with the policies' errors (and, under the first,
    the skips): a grid where the terminal is wide enough, one block per policy where it is not
    (:class:`~sosmc_gym.tables.PrintedTable`)."""
    out: list[PrintedTable] = []
    ref = report["scoring"]["reference"]
    for name, t in report["tracks"].items():
        title = (f"sosmc-gym leaderboard, suite {report['suite_version']}, track {name} ({', '.join(t['sets'])}): "
                 f"rho = RMS / RMS({ref}) per draw; fail = diverged, raised or RMS > 1 mm; cells: median RMS "
                 "of the successful draws [um]")  # fmt: skip
        notes = policy_error_lines(report, t["sets"], bullet="")
        if not out:  # the first table also names the policies that were refused or skipped
            notes += [f"skipped {sk['label']}: {sk['reason']}" for sk in report.get("skipped", [])]
        header, rows = track_rows(report, name)
        out.append(PrintedTable(header, rows, title=title, caption="\n".join(notes) or None,
                                left=(1, len(header) - 1)))  # fmt: skip
    return out


def rich_tables(report: dict[str, Any]) -> list[Any]:
    """One :class:`rich.table.Table` per track, generalization first: the grids of :func:`track_tables`."""
    return [t.rich() for t in track_tables(report)]


def effort_rows(report: dict[str, Any], track: str = "generalization") -> tuple[list[str], list[list[str]]]:
    """Control effort and chattering on a track's sets, in the track's ranking order.

    Per policy, over its successful draws: the medians of the applied command's RMS (``rms_u``) and of its
    total variation per second (``chattering``, :func:`sosmc_gym.sim.metrics.effort_stats`), and the median
    over the draws both succeeded on of ``chattering / chattering(reference)``, the mean of the two joints'.
    """
    t = report["tracks"][track]
    ref = report["scoring"]["reference"]
    runs = {p["label"]: [r for name in t["sets"] for r in p["sets"].get(name, {}).get("runs", [])]
            for p in report["policies"]}  # fmt: skip
    ref_runs = {(r["index"], r["seed"], r["component"]): r for r in runs.get(ref, [])}
    header = ["policy", "rms u_F [N]", "rms u_T [N m]", "chattering F [N/s]", "chattering T [N m/s]",
              f"chattering / {ref}"]  # fmt: skip
    rows = []
    for entry in t["ranking"]:
        mine = [r for r in runs.get(entry["policy"], []) if r.get("chattering") is not None]
        if not mine:
            rows.append([entry["policy"], "-", "-", "-", "-", "-"])
            continue
        u = np.array([r["rms_u"] for r in mine])
        c = np.array([r["chattering"] for r in mine])
        ratios = []
        for r in mine:
            other = ref_runs.get((r["index"], r["seed"], r["component"]))
            if other is not None and other.get("chattering") is not None and min(other["chattering"]) > 0:
                ratios.append(float(np.mean(np.asarray(r["chattering"]) / np.asarray(other["chattering"]))))
        med = np.median(u, axis=0), np.median(c, axis=0)
        rows.append([entry["policy"], f"{med[0][0]:.4g}", f"{med[0][1]:.4g}", f"{med[1][0]:.4g}", f"{med[1][1]:.4g}",
                     f"{np.median(ratios):.3g}" if ratios else "-"])  # fmt: skip
    return header, rows


def set_rows(report: dict[str, Any], set_name: str) -> tuple[list[str], list[list[str]]]:
    """Per-set ranking rows: rank, policy, failures, IQM with CI, P(better) with CI, median RMS."""
    s = report["sets"][set_name]
    header = ["rank", "policy", "failed", "fail % [95% CI]", "IQM rho [95% CI]", "P(better) [95% CI]",
              "median RMS [um]"]  # fmt: skip
    rows = [[str(r["rank"]), r["policy"], f"{r['n_failed']}/{r['n_draws']}",
             f"{_pct(r['failure_rate'])} [{_pct(r['failure_ci_low'])}, {_pct(r['failure_ci_high'])}]",
             f"{_ratio(r['iqm_ratio'])} [{_ratio(r['ci_low'])}, {_ratio(r['ci_high'])}]",
             f"{r['prob_improvement']:.2f} [{r['poi_ci_low']:.2f}, {r['poi_ci_high']:.2f}]",
             _um(r["rms_median"])] for r in s["ranking"]]  # fmt: skip
    rows += [["-", e["policy"], "", "", "", "", "excluded: " + e["reason"]] for e in s.get("excluded", [])]
    return header, rows


def policy_error_lines(report: dict[str, Any], sets: Sequence[str] | None = None, bullet: str = "- ") -> list[str]:
    """One line per policy and distinct error of a run that raised (on ``sets``, default all): the policy,
    how many draws (the first three named), the error kind and message."""
    out = []
    for p in report["policies"]:
        seen: dict[str, list[str]] = {}
        for name, entry in p["sets"].items():
            if sets is not None and name not in sets:
                continue
            for r in entry["runs"]:
                if r.get("error"):
                    seen.setdefault(f"{r.get('error_kind')}: {r['error']}", []).append(f"{name}/{r['index']}")
        for err, where in seen.items():
            more = f" and {len(where) - 3} more" if len(where) > 3 else ""
            out.append(f"{bullet}{p['label']} ({len(where)} draws: {', '.join(where[:3])}{more}): {err}")
    return out


def _errors(report: dict[str, Any]) -> list[str]:
    return policy_error_lines(report)


def render_markdown2(report: dict[str, Any], plots: Sequence[str] = ()) -> str:
    """leaderboard.md of a suite-2.0 run: the tracks (generalization first), the sets, exposure, provenance."""
    ref = report["scoring"]["reference"]
    out = [
        *markdown_head(report),
        "",
        f"Per draw, rho = RMS / RMS({ref}) on the same draw, RMS = hypot(rms_r, rms_phi) over the last revolution. "
        "A run fails when it diverges, raises, times out or its RMS exceeds 1 mm; a failed draw counts as "
        "rho = 1 mm / RMS(reference). IQM: interquartile mean of rho with a 95 % stratified bootstrap CI "
        "(10 000 resamples within each set component); P(better) = P(rho < 1) + P(rho = 1) / 2; failure "
        "rates with Wilson 95 % intervals. Rank: fewest failures, then IQM; overlapping CIs share a rank. "
        "Cells: median RMS of the successful draws in micrometres (k fail: failed draws). Lower is better.",
    ]
    for name, t in report["tracks"].items():
        header, rows = track_rows(report, name)
        out += ["", f"## Track {name}: {t['description']}", "", _md_table(header, rows)]
        errs = policy_error_lines(report, t["sets"])
        if errs:
            out += ["", "Policy errors on this track (counted as failures):", "", *errs]
    rep = [p for p in report["policies"] if p.get("trials")]
    if rep:
        out += ["", "### Repeated trials", ""]
        for p in rep:
            for set_name, per_draw in p["trials"].items():
                for j, tr in enumerate(per_draw):
                    first, last = tr[0], tr[-1]
                    f = "div" if first["rms_r"] is None else _um(float(np.hypot(first["rms_r"], first["rms_phi"])))
                    la = "div" if last["rms_r"] is None else _um(float(np.hypot(last["rms_r"], last["rms_phi"])))
                    out.append(f"- {p['label']}, {set_name}/{j}: {len(tr) - 1} trials, RMS {f} um (trial 0) -> "
                               f"{la} um (trial {len(tr) - 1})")  # fmt: skip
    out += ["", "## Sets"]
    for name, s in report["sets"].items():
        if "ranking" not in s:
            continue
        header, rows = set_rows(report, name)
        out += ["", f"### {name} ({s['role']}, {s['n_draws']} draws, seed {s['seed']}): {s['description']}", "",
                _md_table(header, rows)]  # fmt: skip
    comp_rows = []
    for name, s in report["sets"].items():
        for c in s["components"]:
            comp_rows.append([name, s["role"], c["name"], str(c["n"]), str(c["seed"]), c["note"] or "-"])
        if not s["components"]:
            comp_rows.append([name, s["role"], "-", "any", "< 2**32", s["description"]])
    out += ["", "## Distributions (suite 2.0; ranges in leaderboard.json)", "",
            _md_table(["set", "role", "component", "draws", "seed", "what"], comp_rows)]  # fmt: skip
    exp_rows = []
    for p in report["policies"]:
        e = p["exposure"]
        exp_rows.append([p["label"], e["status"], ", ".join(e["trained_on"]) or "-", ", ".join(e["selected_on"]) or "-",
                         ", ".join(e["touches"]) or "-"])  # fmt: skip
    if "generalization" in report["tracks"]:
        header, rows = effort_rows(report, "generalization")
        out += ["", "## Control effort (track generalization; medians over the successful draws)", "",
                _md_table(header, rows)]  # fmt: skip
    out += ["", "## Exposure (declared in the agents' metadata; unknown: no declaration)", "",
            _md_table(["policy", "status", "trained on", "selected on", "test sets touched"], exp_rows)]  # fmt: skip
    errs = _errors(report)
    if errs:
        out += ["", "## Policy errors (counted as failures)", "", *errs]
    out += markdown_tail(report, plots, "Performance profiles (fraction of draws with rho <= tau)")
    return "\n".join(out) + "\n"


def render_csv2(report: dict[str, Any]) -> str:
    """leaderboard.csv of a suite-2.0 run: one row per (policy, set, draw), columns :data:`CSV_COLUMNS2`
    (floats by ``repr``; empty where a value is None)."""
    return csv_text(CSV_COLUMNS2, _csv_rows(report))


def _csv_rows(report: dict[str, Any]) -> Iterable[dict[str, Any]]:
    num = csv_number
    for p in report["policies"]:
        for name, entry in p["sets"].items():
            for r in entry["runs"]:
                yield {
                    "policy": p["label"], "set": name, "index": r["index"], "component": r["component"],
                    "seed": r["seed"], "ratio": num(r["ratio"]), "failed": r["failed"], "rms_r": num(r["rms_r"]),
                    "rms_phi": num(r["rms_phi"]), "rms": num(r["rms"]), "diverged": r["diverged"],
                    "divergence_time": num(r.get("divergence_time")), "reason": r.get("reason", ""),
                    "error_kind": r.get("error_kind", ""), "error": r.get("error", ""),
                }  # fmt: skip


#: The files of a suite-2.0 run (written by :func:`~sosmc_gym.bench.leaderboard.output.write_results`).
SUITE2_FORMAT = ResultFormat(render_csv2, render_markdown2)


def plot_profiles(report: dict[str, Any], out_dir: Path | ResultDir) -> list[Path]:
    """One PNG per scored set of more than one draw, ``profile_<set>.png``: each ranked policy's performance
    profile, the fraction of draws with ``rho <= tau`` against ``tau`` (log axis; a failed draw sits at its cap).
    Each policy has its colour of :func:`~sosmc_gym.bench.leaderboard.plots.policy_styles` in every figure;
    the legend lists the set's ranking in order, without rank numbers (a set's ranks are not a track's);
    the line ``tau = 1`` is the reference's RMS. Needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...bench import stats
    from ..suite2.scoring import profile_taus
    from .plots import policy_styles

    write: Callable[[Path, bytes], Path]
    if isinstance(out_dir, ResultDir):
        claim = out_dir

        def write(path: Path, data: bytes) -> Path:
            return claim.write(path.name, data)

        base = claim.path
    else:
        base = Path(out_dir)
        write = atomic_write
    runs = {p["label"]: p["sets"] for p in report["policies"]}
    styles = policy_styles(list(runs))  # one colour per policy, the same in every figure
    ref = report["scoring"]["reference"]
    taus = profile_taus()
    paths = []
    for name, s in report["sets"].items():
        if "ranking" not in s or s["n_draws"] < 2:
            continue
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        ax.axvline(1.0, color="0.45", lw=1.0, ls=":", zorder=0, label=f"tau = 1: the RMS of {ref}")
        for r in s["ranking"]:
            rho = [d["ratio"] for d in runs[r["policy"]][name]["runs"]]
            ax.step(taus, stats.performance_profile(rho, taus), where="post", lw=1.4, label=r["policy"],
                    **styles[r["policy"]])  # fmt: skip
        ax.set_xscale("log")
        ax.set_xlabel(f"tau (rho = RMS / RMS({ref}))")
        ax.set_ylabel("fraction of draws with rho <= tau")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"performance profiles, set {name} ({s['n_draws']} draws)", loc="left")
        ax.set_title("better: up and left \u2196", loc="right", fontsize=9, color="0.3")
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5),
                  title="in the order of this set's ranking", title_fontsize=7)  # fmt: skip
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(write(base / f"profile_{name}.png", buf.getvalue()))
    return paths


__all__ = [
    "CSV_COLUMNS2",
    "SUITE2_FORMAT",
    "effort_rows",
    "plot_profiles",
    "render_csv2",
    "render_markdown2",
    "rich_tables",
    "set_cell",
    "set_rows",
    "track_rows",
    "track_tables",
]
