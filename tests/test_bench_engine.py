"""The pieces both benchmark suites share (issue 29): one error text, one cost order, one set of writers."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import pytest

import sosmc_gym
from sosmc_gym.errors import error_text, exception_text

PACKAGE = Path(sosmc_gym.__file__).parent

#: The modules of the two suite stacks (and their command) that used to spell the error text themselves.
SUITE_MODULES = ("bench/leaderboard", "bench/suite2", "commands/leaderboard.py")

USER_MODULE = '''
def broken(obs):
    raise RuntimeError("two\\n  lines")

class Unbuildable:
    def __init__(self, alpha=1.0):
        raise RuntimeError("cannot\\n  build")

    def __call__(self, obs):
        return None
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    name = f"engine_user_policies_{os.getpid()}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(USER_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def test_exception_text_is_one_line():
    assert exception_text(ValueError("two\n  lines\tand  spaces ")) == "ValueError: two lines and spaces"
    assert exception_text(KeyError("k")) == "KeyError: 'k'"


def test_error_text_names_where_it_was_raised():
    try:
        raise RuntimeError("boom\nagain")
    except RuntimeError as exc:
        text, line = error_text(exc), exc.__traceback__.tb_lineno  # type: ignore[union-attr]
    assert text == f"RuntimeError: boom again (test_bench_engine.py:{line})"
    assert error_text(RuntimeError("no traceback")) == "RuntimeError: no traceback"


def test_the_suites_spell_no_error_text_of_their_own():
    """The idiom lives in sosmc_gym/errors.py only (it was written out 13 times in these modules)."""
    idiom = "{type(exc).__name__}: {exc}"
    files = [p for m in SUITE_MODULES for p in ([PACKAGE / m] if m.endswith(".py") else (PACKAGE / m).rglob("*.py"))]
    assert files
    assert [str(p.relative_to(PACKAGE)) for p in files if idiom in p.read_text(encoding="utf-8")] == []
    assert idiom in (PACKAGE / "errors.py").read_text(encoding="utf-8")


def test_both_suites_record_a_failure_with_the_same_text(user_module):
    from sosmc_gym.bench.leaderboard import parse_user_policy
    from sosmc_gym.bench.leaderboard.run import run_episode
    from sosmc_gym.bench.leaderboard.suite2 import run_task
    from sosmc_gym.bench.scenarios import get_scenario
    from sosmc_gym.sim.context import Context

    spec = parse_user_policy(f"{user_module}:broken")
    ep = run_episode(spec, get_scenario("nominal"))
    row = run_task(spec, "nominal", 0, [Context()], [0])["results"][0]
    assert ep.error == row["error"]
    assert ep.error.startswith("RuntimeError: two lines (")
    assert ep.error.endswith(f"{user_module}.py:3)")
    assert (ep.error_kind, row["error_kind"]) == ("episode", "episode")


def test_one_cost_order_for_every_kind():
    from sosmc_gym.bench.leaderboard import run, suite2
    from sosmc_gym.bench.leaderboard.policies import COST_RANK, KINDS, submission_order

    assert set(COST_RANK) == set(KINDS)
    # the re-learned ILC first, then the networks, a user's callable, the frozen ILC, the controllers; ties in order
    kinds = ["reference", "ilc_shipped", "callable", "sb3", "agent", "ilc", "reference"]
    assert submission_order(kinds) == [5, 3, 4, 2, 1, 0, 6]
    assert submission_order([]) == []
    # neither runner keeps an order of its own (they disagreed: ilc_shipped 2 in suite 1.0, 3 in suite 2.0)
    assert not [m.__name__ for m in (run, suite2) for name in vars(m) if "COST" in name]


def test_one_writer_for_both_suites(tmp_path):
    """Suite 2.0's files are written by the one writer (output.write_results) with the suite's format."""
    import json

    from sosmc_gym.bench.leaderboard import output, output2
    from sosmc_gym.bench.leaderboard.suite2 import run_suite2

    assert not hasattr(output2, "write_results2")
    lb = run_suite2([], sets=["nominal"], jobs=1, skipped=[{"label": "x", "reason": "test"}])
    plots = ["profile_nominal.png"]
    paths = output.write_results(tmp_path, lb.report, plots, output2.SUITE2_FORMAT)
    assert [p.name for p in paths] == list(output.RESULT_FILES)
    assert json.loads((tmp_path / "leaderboard.json").read_text()) == lb.report
    csv_text = (tmp_path / "leaderboard.csv").read_text()
    assert csv_text == output2.render_csv2(lb.report)
    assert csv_text.splitlines()[0] == ",".join(output2.CSV_COLUMNS2)
    md = (tmp_path / "leaderboard.md").read_text()
    assert md == output2.render_markdown2(lb.report, plots)
    assert md.startswith("# sosmc-gym leaderboard\n\nSuite 2.0, sosmc-gym ")
    assert md.endswith("\n## Skipped\n\n- x: test\n\n## Performance profiles (fraction of draws with rho <= tau)\n\n"
                       "![profile_nominal](profile_nominal.png)\n")  # fmt: skip


def test_suite1_files_by_the_same_writer(tmp_path):
    from sosmc_gym.bench.leaderboard import output, run_leaderboard
    from sosmc_gym.bench.leaderboard.policies import REFERENCE_LABEL, reference_specs
    from sosmc_gym.bench.scenarios import get_scenario

    specs = [s for s in reference_specs() if s.label == REFERENCE_LABEL]
    lb = run_leaderboard(specs, [get_scenario("nominal")], jobs=1, skipped=[{"label": "x", "reason": "test"}])
    output.write_results(tmp_path, lb.report, ["leaderboard_rms.png"])
    assert output.SUITE1_FORMAT.files(lb.report, ["leaderboard_rms.png"]) == {
        name: (tmp_path / name).read_text() for name in output.RESULT_FILES
    }
    md = (tmp_path / "leaderboard.md").read_text()
    assert md.startswith("# sosmc-gym leaderboard\n\nSuite 1.0, sosmc-gym ")
    assert md.endswith("\n## Skipped\n\n- x: test\n\n## Plots\n\n![leaderboard_rms](leaderboard_rms.png)\n")
    assert (tmp_path / "leaderboard.csv").read_text().splitlines()[0] == ",".join(output.CSV_COLUMNS)


def test_both_suites_take_the_user_policies_through_one_function(user_module, tmp_path, monkeypatch, capsys):
    from sosmc_gym.cli import main
    from sosmc_gym.commands import leaderboard as cmd

    real, probes = cmd.take_user_policies, []

    def spy(args, specs, skipped, probe, timeout, err):
        probes.append(probe.name)
        return real(args, specs, skipped, probe, timeout, err)

    monkeypatch.setattr(cmd, "take_user_policies", spy)
    lines = []
    for suite in (["--suite", "1.0", "--scenario", "nominal"], ["--set", "nominal"]):
        code = main(["leaderboard", *suite, "--no-agents", "--no-ilc", "--policy", f"{user_module}:Unbuildable",
                     "--out", str(tmp_path / "out"), "-j", "1"])  # fmt: skip
        assert code == 2
        lines.append(capsys.readouterr().err.strip().splitlines())
    assert probes == ["nominal", "nominal-probe"]
    assert lines[0] == lines[1]
    assert len(lines[0]) == 1
    assert lines[0][0].endswith(f"--policy '{user_module}:Unbuildable' cannot be loaded: RuntimeError: cannot build")
    assert not (tmp_path / "out").exists()  # refused before the run
