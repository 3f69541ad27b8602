"""Leaderboard outputs: the report, a rich table, and ``leaderboard.{md,csv,json}``.

Files are written with :mod:`sosmc_gym.files`: each atomically (a temporary file in the same
directory, then :func:`os.replace`), so a reader never sees half a file, into a directory
claimed exclusively by :func:`claim_out_dir`. An existing result is never overwritten
silently, not even by a second run started at the same moment on the same ``--out``: the
claim picks ``DIR`` if it holds no result, else the first free ``DIR-2``, ``DIR-3``, ...
(unless ``force``), and the choice and the claim are one atomic step. The directory holds an
``.incomplete`` marker until its last file is in place.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ...files import ResultDir, atomic_write, check_dir_path, claim_dir
from ...provenance import git_commit, machine_info, package_version
from ...tables import PrintedTable

#: Version of the leaderboard.json layout.
SCHEMA_VERSION = 1

#: The files of one result (the PNG plots are written next to them).
RESULT_FILES = ("leaderboard.json", "leaderboard.csv", "leaderboard.md")

#: Columns of leaderboard.csv (one row per policy and fixed scenario).
CSV_COLUMNS = (
    "rank", "policy", "score", "n_diverged", "scenario", "entry", "alpha", "seed", "ratio",
    "rms_r", "rms_phi", "rms", "diverged", "divergence_time", "reason",
    "rms_u_r", "rms_u_phi", "chattering_r", "chattering_phi", "peak_u_r", "peak_u_phi", "wall_time", "context",
)  # fmt: skip


# ---------------------------------------------------------------------------
# provenance


def provenance(wall_time: float, jobs: int, argv: Sequence[str] | None, suite_seeds: dict[str, list[int]],
               episode_timeout: float | None = None) -> dict:  # fmt: skip
    """Everything needed to reproduce a run: versions, commit, suite, seeds, time, machine.

    ``git`` is ``{"commit": sha, "dirty": bool}`` when sosmc-gym runs from its own git
    checkout, ``{"commit": None, "dirty": None}`` otherwise (see :mod:`sosmc_gym.provenance`).
    """
    from ..scenarios import SUITE_VERSION

    return {
        "package": "sosmc-gym",
        "package_version": package_version(),
        "git": git_commit() or {"commit": None, "dirty": None},
        "suite_version": SUITE_VERSION,
        "seeds": suite_seeds,
        "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "wall_time_s": round(float(wall_time), 3),
        "jobs": jobs,
        "episode_timeout_s": episode_timeout,
        "command": list(argv) if argv is not None else None,
        "machine": machine_info(),
    }


# ---------------------------------------------------------------------------
# the report


def _json_float(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None  # never NaN/inf in a result file
    return v


def build_report(
    episodes: Sequence[Any],
    scores: Sequence[Any],
    scenarios: Sequence[Any],
    policies: Sequence[Any],
    skipped: Sequence[dict[str, str]],
    prov: dict[str, Any],
    reference: str,
) -> dict[str, Any]:
    """The JSON document of a run (also the source of the table, the Markdown and the CSV).

    Layout: ``schema_version``, ``provenance``, ``scoring`` (the reference and the rule),
    ``suite`` (every entry's resolved definition, :meth:`~sosmc_gym.bench.scenarios.Scenario.to_dict`:
    each fixed scenario's ``context`` in the JSON form of :meth:`~sosmc_gym.sim.context.Context.to_dict`,
    a randomized set's under ``draws``), ``policies`` (ranked: label, kind, rank,
    score, n_diverged, and per entry ``ratio``, ``rms_mean``, ``rms_worst``, ``n_runs``,
    ``n_diverged`` and its ``runs`` with every metric, the ``error`` of a failed policy and
    its ``error_kind``: build, episode, timeout or worker), ``skipped`` (label, reason).
    """
    from . import scoring

    by_key = {(ep.policy, ep.scenario): ep for ep in episodes}
    spec_by_label = {p.label: p for p in policies}
    fixed_of = {entry.name: _fixed(entry) for entry in scenarios}
    ranked = []
    for ps in scores:
        entries = {}
        for g, gs in ps.groups.items():
            runs = []
            for fixed in fixed_of[g]:
                ep = by_key[(ps.label, fixed.name)]
                m = {k: _json_float(v) for k, v in ep.metrics.items()}
                runs.append({"scenario": fixed.name, "alpha": fixed.alpha, "seed": fixed.seed,
                             "ratio": gs.run_ratios.get(fixed.name), **m,
                             "error": ep.error, "error_kind": getattr(ep, "error_kind", "") if ep.error else "",
                             "wall_time": round(ep.wall_time, 4)})  # fmt: skip
            entries[g] = {"ratio": gs.ratio, "rms_mean": gs.rms_mean, "rms_worst": gs.rms_worst,
                          "n_runs": gs.n_runs, "n_diverged": gs.n_diverged, "runs": runs}  # fmt: skip
        spec = spec_by_label.get(ps.label)
        ranked.append({
            "rank": ps.rank, "label": ps.label, "score": ps.score, "n_diverged": ps.n_diverged,
            "spec": spec.describe() if spec is not None else None, "scenarios": entries,
        })  # fmt: skip
    return {
        "schema_version": SCHEMA_VERSION,
        "provenance": prov,
        "scoring": {
            "reference": reference,
            "score": "geometric mean over suite entries of the geometric mean over their runs of "
                     "hypot(rms_r, rms_phi) / the reference's; a diverged run counts as the scenario's "
                     "worst non-diverged RMS hypot(0.25 m, max r_d * 1 rad); lower is better",
            "rank": "sorted by (number of diverged runs, score); equal keys share a rank",
            "doc": scoring.__doc__,
        },
        "suite": [entry.to_dict() for entry in scenarios],
        "policies": ranked,
        "skipped": list(skipped),
    }


def _fixed(entry: Any) -> tuple[Any, ...]:
    from ..scenarios import expand

    return expand(entry)


def _score(v: float) -> str:
    """A score with 3 decimals, or in scientific notation below 0.1."""
    return f"{v:.3f}" if v >= 0.1 else f"{v:.2e}"


def _um(v: float | None) -> str:
    """An RMS [m] in micrometres: 1 decimal from 1 um, 2 significant digits below."""
    if v is None:
        return "-"
    um = v * 1e6
    if um >= 1000:
        return f"{um:.0f}"
    if um >= 1:
        return f"{um:.1f}"
    return f"{um:.2g}"


def entry_cell(entry: dict[str, Any]) -> str:
    """Compact table cell of one suite entry: RMS in micrometres, or the divergence."""
    runs = entry["runs"]
    if entry["n_runs"] == 1:
        r = runs[0]
        if r.get("error"):
            return "error"
        if r["diverged"]:
            t = r.get("divergence_time")
            return "div" if t is None else f"div@{t:.2f}s"
        return _um(r["rms"])
    worst = _um(entry["rms_worst"]) if entry["n_diverged"] == 0 else f"{entry['n_diverged']} div"
    return f"{_um(entry['rms_mean'])} / {worst}"


def table_rows(report: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the ranking table (as printed and in leaderboard.md)."""
    names = [e["name"] for e in report["suite"]]
    header = ["rank", "policy", "score", "diverged", *names]
    rows = []
    for p in report["policies"]:
        rows.append([str(p["rank"]), p["label"], _score(p["score"]), str(p["n_diverged"]),
                     *[entry_cell(p["scenarios"][n]) for n in names]])  # fmt: skip
    return header, rows


def effort_rows(report: dict[str, Any], scenario: str = "nominal") -> tuple[list[str], list[list[str]]]:
    """Per-policy metrics on one fixed scenario: rms_r, rms_phi, effort, chattering, peak |u|."""
    header = ["policy", "rms_r [m]", "rms_phi [m]", "RMS u [N, N m]", "chattering [N/s, N m/s]", "peak |u| [N, N m]"]
    rows = []
    for p in report["policies"]:
        entry = p["scenarios"].get(scenario)
        if entry is None:
            continue
        r = entry["runs"][0]

        def pair(v: Any, fmt: str = ".1f") -> str:
            return "-" if v is None else f"{v[0]:{fmt}}, {v[1]:{fmt}}"

        def sci(v: Any) -> str:
            return "-" if v is None else f"{v:.3e}"

        if r["diverged"]:
            rr = rp = "diverged" if not r.get("error") else "error"
        else:
            rr, rp = sci(r["rms_r"]), sci(r["rms_phi"])
        rows.append([p["label"], rr, rp, pair(r["rms_u"]), pair(r["chattering"], ".0f"), pair(r["peak_u"])])
    return header, rows


def compact_rows(report: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """A narrow ranking: rank, policy, score, diverged, nominal RMS, randomized, worst entry."""
    header = ["rank", "policy", "score", "diverged", "nominal [um]", "randomized [um]", "worst scenario (ratio)"]
    rows = []
    for p in report["policies"]:
        sc = p["scenarios"]
        worst = max(sc, key=lambda n: sc[n]["ratio"])
        rows.append([str(p["rank"]), p["label"], _score(p["score"]), str(p["n_diverged"]),
                     entry_cell(sc["nominal"]) if "nominal" in sc else "-",
                     entry_cell(sc["randomized"]) if "randomized" in sc else "-",
                     f"{worst} ({sc[worst]['ratio']:.3g})"])  # fmt: skip
    return header, rows


def ranking_table(report: dict[str, Any], compact: bool = False) -> PrintedTable:
    """The printed ranking (``compact``: :func:`compact_rows`), with the policies' errors and the skips under
    it: a grid where the terminal is wide enough, one block per policy where it is not
    (:class:`~sosmc_gym.tables.PrintedTable`)."""
    prov = report["provenance"]
    title = (f"sosmc-gym leaderboard (suite {prov['suite_version']}): RMS hypot(rms_r, rms_phi) in um, "
             f"score relative to {report['scoring']['reference']} (lower is better)")  # fmt: skip
    broken = unbuildable_policies(report)
    lines = [f"{label}: could not be built or loaded, every run counted as diverged: {error}"
             for label, error in broken]  # fmt: skip
    names = {label for label, _ in broken}
    lines += [f"{label}: error in {len(where)} run(s) ({', '.join(where[:3])}{' ...' if len(where) > 3 else ''}), "
              f"counted as diverged: {error}" for label, error, where in policy_errors(report) if label not in names]
    lines += [f"skipped {sk['label']}: {sk['reason']}" for sk in report.get("skipped", [])]
    header, rows = compact_rows(report) if compact else table_rows(report)
    return PrintedTable(header, rows, title=title, caption="\n".join(lines) or None, left=(1,))


def rich_table(report: dict[str, Any], compact: bool = False) -> Any:
    """The ranking as a :class:`rich.table.Table` (``compact``: :func:`compact_rows`); the grid of
    :func:`ranking_table`."""
    return ranking_table(report, compact).rich()


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    esc = [[c.replace("|", "\\|") for c in row] for row in rows]
    head = [c.replace("|", "\\|") for c in header]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


def unbuildable_policies(report: dict[str, Any]) -> list[tuple[str, str]]:
    """Policies that could not be built or loaded for any run: ``(label, error)``, in rank order.

    Every run of such a policy failed before it acted (``error_kind == "build"``), so its
    row of the ranking says nothing about control: the table, the Markdown and the command's
    stderr name it with its (first) error.
    """
    out = []
    for p in report["policies"]:
        runs = [r for entry in p["scenarios"].values() for r in entry["runs"]]
        if runs and all(r.get("error") and r.get("error_kind") == "build" for r in runs):
            out.append((p["label"], runs[0]["error"]))
    return out


def policy_errors(report: dict[str, Any]) -> list[tuple[str, str, list[str]]]:
    """Runs whose policy raised: ``(label, error, [scenarios])``, one entry per distinct error."""
    out: dict[tuple[str, str], list[str]] = {}
    for p in report["policies"]:
        for entry in p["scenarios"].values():
            for r in entry["runs"]:
                if r.get("error"):
                    out.setdefault((p["label"], r["error"]), []).append(r["scenario"])
    return [(label, err, runs) for (label, err), runs in out.items()]


def _estimate_text(d: dict[str, Any]) -> str:
    """``alpha`` of a fixed scenario's dict, or its ``theta_hat0`` when that is not a multiple of the nominal."""
    if d.get("alpha") is not None:
        return f"{d['alpha']:g}"
    th = d.get("theta_hat0")
    return "theta_hat0 = [" + ", ".join(f"{v:g}" for v in th) + "]" if th else "-"


def _alpha_cell(entry: dict[str, Any]) -> str:
    """The initial estimate of a suite entry (of its draws for a randomized set): ``alpha``, else ``theta_hat0``."""
    if "draws" in entry:
        return ", ".join(sorted({_estimate_text(d) for d in entry["draws"]}))
    return _estimate_text(entry)


def suite_contexts(report: dict[str, Any]) -> dict[str, dict[str, Any] | None]:
    """Fixed scenario name -> its context (JSON form, None for a custom path object) from ``report["suite"]``."""
    out: dict[str, dict[str, Any] | None] = {}
    for entry in report["suite"]:
        for d in entry.get("draws", [entry]):
            out[d["name"]] = d.get("context")
    return out


def markdown_head(report: dict[str, Any]) -> list[str]:
    """The first lines of either suite's leaderboard.md: the title and the provenance line (suite, version, commit,
    time, wall time, machine, workers). The suite is the report's ``suite_version`` (suite 2.0), else its
    provenance's (suite 1.0)."""
    prov = report["provenance"]
    git = prov["git"]
    commit = "unknown" if git["commit"] is None else git["commit"][:12] + (" (dirty)" if git["dirty"] else "")
    m = prov["machine"]
    return [
        "# sosmc-gym leaderboard",
        "",
        f"Suite {report.get('suite_version', prov['suite_version'])}, sosmc-gym {prov['package_version']}, "
        f"commit {commit}, {prov['created_utc']}, wall time {prov['wall_time_s']:.1f} s on {m['cpu_count']} x "
        f"{m['cpu']} ({m['platform']}, Python {m['python']}, {prov['jobs']} worker(s)).",
    ]


def markdown_tail(report: dict[str, Any], plots: Sequence[str], plots_title: str) -> list[str]:
    """The last sections of either suite's leaderboard.md: the skipped policies and the plots (under
    ``plots_title``)."""
    out: list[str] = []
    if report["skipped"]:
        out += ["", "## Skipped", ""] + [f"- {s['label']}: {s['reason']}" for s in report["skipped"]]
    if plots:
        out += ["", f"## {plots_title}", ""] + [f"![{Path(p).stem}]({Path(p).name})" for p in plots]
    return out


def render_markdown(report: dict[str, Any], plots: Sequence[str] = ()) -> str:
    """leaderboard.md: the ranking, the nominal effort table, the suite, skips and provenance."""
    prov = report["provenance"]
    header, rows = table_rows(report)
    e_header, e_rows = effort_rows(report)
    out = [
        *markdown_head(report),
        "",
        "Cells: RMS `hypot(rms_r, rms_phi)` over the last revolution in micrometres; `div@t` = diverged at "
        "time t; randomized: mean / worst over the draws. Score: geometric mean over scenarios of the RMS "
        f"relative to {report['scoring']['reference']} (a diverged run counts as the worst possible); "
        "rank: fewest diverged runs first, then score. Lower is better.",
        "",
        _md_table(header, rows),
        "",
        "## Nominal scenario: accuracy and control effort",
        "",
        _md_table(e_header, e_rows),
        "",
        "## Scenarios",
        "",
        _md_table(["scenario", "description", "alpha", "seeds"],
                  [[e["name"], e["description"], _alpha_cell(e),
                    ", ".join(str(s) for s in prov["seeds"].get(e["name"], []))] for e in report["suite"]]),
    ]  # fmt: skip
    broken = unbuildable_policies(report)
    if broken:
        out += ["", "## Policies that could not be built or loaded (every run counted as diverged)", ""]
        out += [f"- {label}: {err}" for label, err in broken]
    failures = [f for f in policy_errors(report) if f[0] not in {label for label, _ in broken}]
    if failures:
        out += ["", "## Policy errors (counted as diverged)", ""]
        out += [f"- {label} on {', '.join(runs)}: {err}" for label, err, runs in failures]
    out += markdown_tail(report, plots, "Plots")
    return "\n".join(out) + "\n"


def csv_number(v: Any) -> str:
    """A number of leaderboard.csv: ``repr`` of the float (reads back to the digit), empty for None."""
    return "" if v is None else repr(float(v))


def csv_text(columns: Sequence[str], rows: Iterable[dict[str, Any]]) -> str:
    """The text of either suite's leaderboard.csv: a header of ``columns``, then one line per row (``\\n``
    line ends)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def render_csv(report: dict[str, Any]) -> str:
    """leaderboard.csv: one row per (policy, fixed scenario), columns :data:`CSV_COLUMNS`.

    ``ratio`` is the run's ``rms / rms(reference)`` as scored (a diverged run: the bound's);
    floats are written with ``repr``, so they read back to the digit. ``context`` is the fixed
    scenario's context as one line of JSON (``Context.from_json`` reads it back; empty for a custom
    path object); ``alpha`` is empty when its ``theta_hat0`` is not a multiple of the nominal.
    """
    contexts = {name: "" if c is None else json.dumps(c, separators=(",", ":"), allow_nan=False)
                for name, c in suite_contexts(report).items()}  # fmt: skip
    return csv_text(CSV_COLUMNS, _csv_rows(report, contexts))


def _csv_rows(report: dict[str, Any], contexts: dict[str, str]) -> Iterable[dict[str, Any]]:
    num = csv_number
    for p in report["policies"]:
        for entry_name, entry in p["scenarios"].items():
            for r in entry["runs"]:
                def comp(key: str, j: int, r: dict = r) -> Any:
                    v = r.get(key)
                    return "" if v is None else repr(float(v[j]))

                yield {
                    "rank": p["rank"], "policy": p["label"], "score": repr(p["score"]), "n_diverged": p["n_diverged"],
                    "scenario": r["scenario"], "entry": entry_name, "alpha": r["alpha"], "seed": r["seed"],
                    "ratio": num(r.get("ratio")),
                    "rms_r": num(r["rms_r"]), "rms_phi": num(r["rms_phi"]), "rms": num(r["rms"]),
                    "diverged": r["diverged"], "divergence_time": num(r.get("divergence_time")),
                    "reason": r.get("reason", ""),
                    "rms_u_r": comp("rms_u", 0), "rms_u_phi": comp("rms_u", 1),
                    "chattering_r": comp("chattering", 0), "chattering_phi": comp("chattering", 1),
                    "peak_u_r": comp("peak_u", 0), "peak_u_phi": comp("peak_u", 1),
                    "wall_time": r.get("wall_time", ""), "context": contexts.get(r["scenario"], ""),
                }  # fmt: skip


# ---------------------------------------------------------------------------
# writing


def has_result(directory: Path) -> bool:
    """True if ``directory`` holds any of the :data:`RESULT_FILES`."""
    return any((Path(directory) / name).exists() for name in RESULT_FILES)


def check_out_dir(out: str | Path) -> Path:
    """``out`` as a Path, refusing an empty path and a file (before a run, so that none is wasted)."""
    return check_dir_path(out, "--out directory")


def claim_out_dir(out: str | Path, force: bool = False) -> ResultDir:
    """Claim the directory to write a run to, never overwriting a result silently.

    ``out`` itself if it holds no result (created if needed) or if ``force``; otherwise the
    first free ``out-2``, ``out-3``, ... Another run writing ``out`` at the same moment
    makes this one move on too (or fail, with ``force``). See :func:`sosmc_gym.files.claim_dir`.
    """
    check_out_dir(out)
    return claim_dir(out, force=force, next_free=not force, is_result=has_result)


@dataclass(frozen=True)
class ResultFormat:
    """How a suite's report becomes its :data:`RESULT_FILES`: leaderboard.json is the report itself (the same
    for every suite), leaderboard.csv is ``render_csv(report)`` and leaderboard.md is
    ``render_markdown(report, plots)``. A suite declares one; :func:`write_results` writes any."""

    render_csv: Callable[[dict[str, Any]], str]
    render_markdown: Callable[[dict[str, Any], Sequence[str]], str]

    def files(self, report: dict[str, Any], plots: Sequence[str] = ()) -> dict[str, str]:
        """File name -> text of the :data:`RESULT_FILES` of ``report``."""
        return {
            "leaderboard.json": json.dumps(report, indent=2, allow_nan=False) + "\n",
            "leaderboard.csv": self.render_csv(report),
            "leaderboard.md": self.render_markdown(report, plots),
        }


#: The files of a suite-1.0 run.
SUITE1_FORMAT = ResultFormat(render_csv, render_markdown)


def write_results(out_dir: Path | ResultDir, report: dict[str, Any], plots: Sequence[str] = (),
                  fmt: ResultFormat = SUITE1_FORMAT) -> list[Path]:  # fmt: skip
    """Write leaderboard.json, .csv and .md of a run of any suite into ``out_dir`` (atomically); return the paths.

    ``out_dir`` is a claimed :class:`~sosmc_gym.files.ResultDir` (the files are recorded in its
    ``.incomplete`` marker; the caller completes it) or an existing directory. ``fmt`` renders the suite's
    CSV and Markdown (default: suite 1.0's; suite 2.0's is
    :data:`~sosmc_gym.bench.leaderboard.output2.SUITE2_FORMAT`).
    """
    paths = []
    for name, text in fmt.files(report, plots).items():
        if isinstance(out_dir, ResultDir):
            paths.append(out_dir.write(name, text))
        else:
            paths.append(atomic_write(Path(out_dir) / name, text))
    return paths


#: Public names of the table helpers (for the suite-2.0 outputs).
md_table = _md_table
format_um = _um

__all__ = [
    "CSV_COLUMNS",
    "RESULT_FILES",
    "SCHEMA_VERSION",
    "SUITE1_FORMAT",
    "ResultFormat",
    "build_report",
    "check_out_dir",
    "claim_out_dir",
    "compact_rows",
    "csv_number",
    "csv_text",
    "effort_rows",
    "format_um",
    "has_result",
    "markdown_head",
    "markdown_tail",
    "md_table",
    "policy_errors",
    "provenance",
    "ranking_table",
    "render_csv",
    "render_markdown",
    "rich_table",
    "suite_contexts",
    "table_rows",
    "unbuildable_policies",
    "write_results",
]
