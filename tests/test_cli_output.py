"""What the command line shows a person: tables that fit the terminal, the plots' colours and legends, the help.

Issue 30: at 80 columns the leaderboard's tables wrapped policy names over many lines and split numbers
("0.095" / "9"); the performance profiles gave per-set ranks in their legends and a policy a new colour in
each figure; some help texts said what the code does not do.
"""

from __future__ import annotations

import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sosmc_gym.cli import build_parser, build_parsers, main
from sosmc_gym.tables import PrintedTable, output_width

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "leaderboard.md"

#: A number as the tables print it: 12, 0.0959, 5.98e-04, 1,234.
NUMBER = re.compile(r"(?<![\w.])-?\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?(?![\w.])")


def numbers(text: str) -> list[str]:
    return [m.group(0).rstrip(",") for m in NUMBER.finditer(text)]


def md_table_after(path: Path, heading: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the first markdown table after the line that starts with ``heading``."""
    lines = path.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(heading))
    start = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("|"))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return header, rows


def render(table: PrintedTable, width: int) -> str:
    from rich.console import Console

    buf = io.StringIO()
    table.print(Console(width=width, file=buf, color_system=None, force_terminal=False))
    return buf.getvalue()


def assert_fits_and_keeps_numbers(text: str, width: int, header: list[str], rows: list[list[str]]) -> None:
    """No line of ``text`` is longer than ``width``; every number of every cell is whole on one line of the
    block of its row, and so is every cell short enough for a line."""
    lines = text.splitlines()
    too_long = [line for line in lines if len(line) > width]
    assert not too_long, f"lines over {width} columns: {too_long[:3]}"
    if "┃" in text:  # a grid: it fitted, one line per row
        for row in rows:
            assert any(all(f" {c} " in line for c in row) for line in lines), row
        return
    for row in rows:
        # the block of this row: from its head line (rank and policy) to the next head line
        start = next(i for i, line in enumerate(lines)
                     if not line.startswith(" ") and line.rstrip().endswith("  " + row[1]))  # fmt: skip
        block = []
        for line in lines[start + 1:]:
            if not line.startswith(" "):
                break
            block.append(line)
        for name, cell in zip(header[2:], row[2:], strict=True):
            for num in numbers(cell):
                assert any(re.search(rf"(?<![\w.]){re.escape(num)}(?![\w.])", line) for line in block), (
                    f"{row[1]} {name}: {num} is not whole in {block}")  # fmt: skip
            if cell and len(f"{name}: {cell}") <= width - 4:
                assert any(f"{name}: {cell}" in line for line in block), f"{row[1]}: {name}: {cell} split"


# ---------------------------------------------------------------------------
# 1. tables at 80 (and 60) columns


@pytest.mark.parametrize("width", [80, 60])
@pytest.mark.parametrize("heading", ["### Track generalization", "### Track nominal", "### Track repeat"])
def test_the_documented_suite2_tables_fit_narrow_terminals_whole(heading: str, width: int) -> None:
    header, rows = md_table_after(DOCS, heading)
    table = PrintedTable(header, rows, title=f"{heading[4:]} of the documented run", left=(1, len(header) - 1))
    assert not table.fits(width)  # too wide for a grid: one block per policy
    assert_fits_and_keeps_numbers(render(table, width), width, header, rows)


@pytest.mark.parametrize("width", [80, 60])
def test_the_documented_suite1_table_fits_narrow_terminals_whole(width: int) -> None:
    header, rows = md_table_after(DOCS, "## Suite 1.0: the current table")
    text = render(PrintedTable(header, rows, left=(1,)), width)
    assert_fits_and_keeps_numbers(text, width, header, rows)


def test_a_wide_terminal_keeps_the_grid() -> None:
    header, rows = md_table_after(DOCS, "### Track generalization")
    table = PrintedTable(header, rows, left=(1, len(header) - 1))
    assert table.fits(250)
    text = render(table, 250)
    assert "┃ rank ┃ policy" in text
    assert "[um]" in text  # cells and headers are plain text, not rich markup
    for row in rows:
        assert any(all(c in line for c in row) for line in text.splitlines()), row  # one line per policy


def test_output_width_honours_columns_and_keeps_full_width_for_pipes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "73")
    assert output_width(io.StringIO()) == 73 == shutil.get_terminal_size().columns
    monkeypatch.delenv("COLUMNS")
    assert output_width(io.StringIO(), full=200) == 200  # not a terminal: the whole grid, as before


def _printed_and_report(out: Path, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[str, dict]:
    assert main(["leaderboard", "--out", str(out), "--no-agents", "--no-plots", "--no-progress", "-j", "1",
                 *argv]) == 0  # fmt: skip
    return capsys.readouterr().out, json.loads((out / "leaderboard.json").read_text())


@pytest.mark.parametrize("width", [80, 60])
def test_leaderboard_suite2_prints_within_columns(tmp_path, capsys, monkeypatch, width: int) -> None:
    from sosmc_gym.bench.leaderboard.output2 import track_rows

    monkeypatch.setenv("COLUMNS", str(width))
    text, report = _printed_and_report(tmp_path / "lb", ["--track", "nominal"], capsys)
    header, rows = track_rows(report, "nominal")
    table = text[: text.index(" draws of ")]  # the tables, before the closing line (paths may be long)
    assert_fits_and_keeps_numbers(table, width, header, rows)
    md = (tmp_path / "lb" / "leaderboard.md").read_text()
    assert "| " + " | ".join(header) + " |" in md  # the file keeps the full layout
    assert all("| " + " | ".join(r) + " |" in md for r in rows)


def test_leaderboard_suite1_prints_within_80_columns(tmp_path, capsys, monkeypatch) -> None:
    from sosmc_gym.bench.leaderboard.output import table_rows

    monkeypatch.setenv("COLUMNS", "80")
    argv = ["--suite", "1.0", "-s", "nominal", "-s", "alpha_2", "-s", "payload", "-s", "fast_circle", "--no-ilc"]
    text, report = _printed_and_report(tmp_path / "lb", argv, capsys)
    header, rows = table_rows(report)
    assert not PrintedTable(header, rows, left=(1,)).fits(80)  # too wide for a grid here
    assert_fits_and_keeps_numbers(text[: text.index(" episodes in ")], 80, header, rows)
    assert "| " + " | ".join(header) + " |" in (tmp_path / "lb" / "leaderboard.md").read_text()


def test_leaderboard_piped_without_columns_prints_the_grid(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.delenv("COLUMNS", raising=False)
    text, _ = _printed_and_report(tmp_path / "lb", ["--track", "nominal"], capsys)
    assert "┃ rank ┃ policy" in text
    assert "nominal [um]" in text  # the "[um]" of the headers is printed (not eaten as markup)


# ---------------------------------------------------------------------------
# 2. the plots: one colour per policy, legends without per-set ranks


def _lab(color: str) -> np.ndarray:
    """CIELAB (D65) of a matplotlib colour."""
    from matplotlib.colors import to_rgb

    rgb = np.array(to_rgb(color))
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = m @ lin / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > 216 / 24389, np.cbrt(xyz), (24389 / 27 * xyz + 16) / 116)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def _shipped_labels() -> dict[str, list[str]]:
    """The policies of a default run of each suite (with every shipped agent)."""
    from sosmc_gym.bench.leaderboard import default_policies
    from sosmc_gym.bench.leaderboard.suite2 import ILC_TRIALS
    from sosmc_gym.commands.leaderboard import ILC_RELEARN_LABEL

    suite2, _ = default_policies()
    suite1, _ = default_policies(include_ilc_relearn=True)
    return {"2.0": [s.label for s in suite2] + [f"{ILC_RELEARN_LABEL} ({ILC_TRIALS} trials)"],
            "1.0": [s.label for s in suite1]}  # fmt: skip


def test_every_shipped_policy_has_its_own_distinct_colour() -> None:
    from sosmc_gym.bench.leaderboard.plots import policy_styles, shipped_color
    from sosmc_gym.policies.agents import list_shipped_agents

    for suite, labels in _shipped_labels().items():
        assert sum(label.startswith("RL ") for label in labels) == len(list_shipped_agents()) >= 1
        assert all(shipped_color(label) is not None for label in labels), suite  # a fixed colour for each
        styles = policy_styles(labels)
        colors = {label: styles[label]["color"] for label in labels}
        for i, a in enumerate(labels):
            for b in labels[i + 1:]:
                d = float(np.linalg.norm(_lab(colors[a]) - _lab(colors[b])))
                assert d >= 25, f"suite {suite}: {a} and {b} look alike ({colors[a]}, {colors[b]}, delta E {d:.1f})"
    kelly, pd = _lab(shipped_color("Kelly gamma=100")), _lab(shipped_color("computed-torque PD"))
    assert np.linalg.norm(kelly - pd) >= 25  # the two near-identical cyans of the issue


def test_colours_do_not_depend_on_the_order_or_the_other_policies() -> None:
    from sosmc_gym.bench.leaderboard.plots import policy_styles

    labels = _shipped_labels()["2.0"] + ["mine:act", "RL best (run_3)", "another:policy"]
    a = policy_styles(labels)
    assert a == policy_styles(labels[::-1])
    for label in _shipped_labels()["2.0"]:
        assert policy_styles([label])[label] == a[label]
    others = [a[x]["color"] for x in ("mine:act", "RL best (run_3)", "another:policy")]
    assert len(set(others)) == 3  # the user's policies of one run get colours of their own


def _two_set_report() -> dict:
    """A report with two sets whose rankings differ (order and ranks), as plot_profiles reads it."""
    rng = np.random.default_rng(0)
    labels = ["SOSMC gamma=100", "Kelly gamma=100", "computed-torque PD", "mine:act"]
    scale = {"a": [1.0, 3.0, 5.0, 0.5], "b": [1.0, 0.2, 4.0, 8.0]}
    policies = [{"label": lab, "sets": {s: {"runs": [{"ratio": float(scale[s][i] * rng.uniform(0.8, 1.2))}
                                                     for _ in range(8)]} for s in "ab"}}
                for i, lab in enumerate(labels)]  # fmt: skip
    sets = {}
    for s in "ab":
        order = sorted(range(4), key=lambda i: scale[s][i])
        sets[s] = {"n_draws": 8, "ranking": [{"policy": labels[i], "rank": k + 1} for k, i in enumerate(order)]}
    return {"policies": policies, "sets": sets, "scoring": {"reference": "SOSMC gamma=100"}}


def test_profiles_keep_each_policy_colour_and_give_no_per_set_ranks(tmp_path, monkeypatch) -> None:
    import matplotlib.pyplot as plt

    from sosmc_gym.bench.leaderboard.output2 import plot_profiles
    from sosmc_gym.bench.leaderboard.plots import policy_styles

    figures = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figures.append(fig), close(fig))[1])
    report = _two_set_report()
    paths = plot_profiles(report, tmp_path)
    assert [p.name for p in paths] == ["profile_a.png", "profile_b.png"]
    want = policy_styles([p["label"] for p in report["policies"]])
    seen: dict[str, set] = {}
    for fig, name in zip(figures, "ab", strict=True):
        ax = fig.axes[0]
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        ranking = [r["policy"] for r in report["sets"][name]["ranking"]]
        assert [t for t in legend if not t.startswith("tau = 1")] == ranking  # names only, no "1. "
        assert any(t.startswith("tau = 1") and "SOSMC gamma=100" in t for t in legend)  # the tau = 1 line
        assert "better: up and left" in " ".join(ax.get_title(loc) for loc in ("left", "center", "right"))
        for line in ax.get_lines():
            if line.get_label() in want:
                seen.setdefault(line.get_label(), set()).add(line.get_color())
    assert set(seen) == set(want)
    for label, colors in seen.items():
        assert colors == {want[label]["color"]}, label  # the same colour in both figures


def test_suite1_bars_use_the_policy_colours(tmp_path, monkeypatch) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_hex

    from sosmc_gym.bench.leaderboard.plots import plot_rms_bars, policy_styles

    labels = ["SOSMC gamma=100", "Kelly gamma=100", "computed-torque PD"]
    report = {"provenance": {"suite_version": "1.0"}, "suite": [{"name": "nominal"}],
              "policies": [{"label": lab, "scenarios": {"nominal": {"rms_mean": 1e-4 * (i + 1), "rms_worst": None,
                                                                    "n_diverged": 0}}}
                           for i, lab in enumerate(labels)]}  # fmt: skip
    figures = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figures.append(fig), close(fig))[1])
    plot_rms_bars(report, tmp_path / "rms.png")
    bars = [to_hex(p.get_facecolor()) for p in figures[0].axes[0].patches]
    assert bars == [policy_styles(labels)[lab]["color"] for lab in labels]


def test_docs_name_the_pngs_a_default_run_writes() -> None:
    from sosmc_gym.bench.suite2.sets import TRACKS, get_set

    sets = dict.fromkeys(s for t in TRACKS.values() for s in t)
    written = [f"profile_{s}.png" for s in sets if get_set(s).n_draws >= 2]  # plot_profiles' rule
    text = DOCS.read_text()
    assert "two PNG" not in text
    assert re.findall(r"!\[profile_\w+\]\(images/leaderboard2/(profile_\w+\.png)\)", text) == written
    assert f"{['', 'one', 'two', 'three', 'four', 'five', 'six'][len(written)]} in the default run" in text
    for name in written:
        assert (ROOT / "docs" / "images" / "leaderboard2" / name).is_file()


# ---------------------------------------------------------------------------
# 3. help texts, the docs' nominal ranking, .gitignore


def _help(command: str, option: str) -> str:
    """The help of ``option`` in ``sosmc-gym COMMAND --help``, whitespace-normalised."""
    text = build_parsers(load=[command])[1][command].format_help()
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().startswith(option))
    out = [lines[start]]
    for line in lines[start + 1:]:
        if line.strip().startswith("-") or not line.strip():
            break
        out.append(line)
    return " ".join(" ".join(out).split())


def test_top_level_quick_start_names_the_leaderboard() -> None:
    text = build_parser(load=[]).format_help()
    quick = text[text.index("quick start:"):]
    assert re.search(r"^\s+sosmc-gym leaderboard\s+\S", quick, re.M)


def test_ilc_relearn_help_says_what_the_flag_does(tmp_path, monkeypatch) -> None:
    text = _help("leaderboard", "--ilc-relearn")
    assert "suite 1.0 only" in text
    assert "suite 2.0 always ranks the ILC re-learned" in text
    assert "re-learned" in _help("leaderboard", "--no-ilc")

    # and it is true: suite 2.0 ranks the re-learned ILC without the flag, and skips it with --no-ilc
    import sosmc_gym.bench.leaderboard.suite2 as lb2
    from sosmc_gym.errors import SosmcError

    ranked: list[list[str]] = []

    def stop(specs, **_):
        ranked.append([s.label for s in specs])
        raise SosmcError("stopped by the test")

    monkeypatch.setattr(lb2, "run_suite2", stop)
    base = ["leaderboard", "--no-agents", "--no-plots", "--no-progress", "--out", str(tmp_path / "x")]
    assert main(base) == 2
    assert main([*base, "--no-ilc"]) == 2
    assert any(label.startswith("ILC re-learned") for label in ranked[0])
    assert not any(label.startswith("ILC") for label in ranked[1])


def test_train_observation_help_describes_every_choice() -> None:
    from sosmc_gym.envs.wrappers import RESIDUAL_OBSERVATIONS

    text = _help("train", "--observation")
    described = text[text.index("}") + 1:]  # after the list of choices
    for choice in RESIDUAL_OBSERVATIONS:
        assert re.search(rf"\b{choice} \(", described), f"--observation {choice} is not described: {text}"


def test_evaluate_trajectory_help_lists_the_choices() -> None:
    from sosmc_gym.sim.trajectories import TRAJECTORIES

    text = _help("evaluate", "--trajectory")
    for name in TRAJECTORIES:
        assert name in text


def test_docs_rank_the_two_ilcs_on_the_nominal_track_as_the_run_does() -> None:
    """The shipped ILC and the ILC re-learned on the nominal task give the same rho to the bit: a tie at 1."""
    from sosmc_gym.bench.leaderboard.policies import PolicySpec, shipped_ilc_specs
    from sosmc_gym.bench.leaderboard.suite2 import ILC_TRIALS, run_suite2
    from sosmc_gym.commands.leaderboard import ILC_RELEARN_LABEL

    relearn = PolicySpec(f"{ILC_RELEARN_LABEL} ({ILC_TRIALS} trials)", "ilc", "sosmc_gym.policies.ilc")
    lb = run_suite2([*shipped_ilc_specs()[0], relearn], sets=["nominal"], jobs=1)
    now = {r["policy"]: r["rank"] for r in lb.report["tracks"]["nominal"]["ranking"] if r["policy"].startswith("ILC")}
    assert len(now) == 2  # (beside the reference, which both beat)
    for heading in ("### Track nominal", "#### nominal ("):
        _, rows = md_table_after(DOCS, heading)
        docs = {r[1]: int(r[0]) for r in rows}
        for label, rank in now.items():
            assert docs[label] == rank, f"{heading}: {label} ranked {docs[label]} in the docs, {rank} by the run"


def test_every_default_out_directory_is_ignored_by_git() -> None:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    for path in ("leaderboard-results/leaderboard.md", "leaderboard-results-2/leaderboard.md",
                 "leaderboard-results-13/profile_repeat.png"):  # fmt: skip
        assert subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT).returncode == 0, path
