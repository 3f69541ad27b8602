"""The suite-2.0 leaderboard: report schema, rankings, exposure, the CLI's suite/track/set selection."""

from __future__ import annotations

import json

import pytest

from sosmc_gym.bench.leaderboard import suite2 as lb2
from sosmc_gym.bench.leaderboard.output2 import render_csv2, render_markdown2, track_rows
from sosmc_gym.bench.leaderboard.policies import PolicySpec, reference_specs
from sosmc_gym.bench.suite2 import scoring
from sosmc_gym.bench.suite2.batch import draw_result
from sosmc_gym.cli import main
from sosmc_gym.errors import SosmcError

SPECS = [s for s in reference_specs() if s.label in ("SOSMC gamma=100", "SOSMC gamma=0", "Kelly gamma=100")]


@pytest.fixture(scope="module")
def small() -> lb2.Leaderboard2:
    """The nominal and repeat tracks (nominal and repeat sets) with three controllers, in this process."""
    return lb2.run_suite2(SPECS, tracks=["nominal", "repeat"], jobs=1)


def test_report_schema(small: lb2.Leaderboard2) -> None:
    r = small.report
    assert r["suite_version"] == "2.0"
    assert r["provenance"]["suite_version"] == "2.0"
    assert list(r["tracks"]) == ["nominal", "repeat"]
    keys = {"policy", "rank", "failure_rate", "iqm_ratio", "ci_low", "ci_high", "prob_improvement", "n_draws"}
    for t in r["tracks"].values():
        assert t["sets"]
        for row in t["ranking"]:
            assert keys <= set(row)
    for name in ("train", "validation", "interpolation", "extrapolation", "unseen_paths", "nominal", "repeat"):
        assert {"n_draws", "seed", "ranges"} <= set(r["sets"][name])
    assert "ranking" in r["sets"]["repeat"]
    assert "ranking" not in r["sets"]["interpolation"]  # not run
    runs = {p["label"]: p["sets"]["repeat"]["runs"] for p in r["policies"]}
    assert [d["index"] for d in runs["SOSMC gamma=100"]] == list(range(4))
    assert all(d["ratio"] == 1.0 for d in runs["SOSMC gamma=100"])
    json.dumps(r, allow_nan=False)  # a valid JSON document, no NaN


def test_rankings_follow_the_rule(small: lb2.Leaderboard2) -> None:
    rk = small.report["tracks"]["repeat"]["ranking"]
    assert [row["policy"] for row in rk] == ["SOSMC gamma=100", "SOSMC gamma=0", "Kelly gamma=100"]
    ref = rk[0]
    assert ref["rank"] == 1
    assert ref["prob_improvement"] == 0.5
    assert ref["iqm_ratio"] == 1.0
    assert rk[0]["failure_rate"] <= rk[1]["failure_rate"] <= rk[2]["failure_rate"]
    assert rk[2]["n_failed"] >= 1  # Kelly exceeds 1 mm on some train draws
    assert rk[1]["rank"] > 1  # SOSMC gamma=0 is worse than the reference with disjoint intervals


def test_ties_share_a_rank() -> None:
    def res(rms: list[float]) -> list[dict]:
        return [draw_result(v, 0.0, False) for v in rms]

    ref = [1e-4, 2e-4, 3e-4, 4e-4]
    wobble = [v * f for v, f in zip(ref, (0.8, 1.2, 0.9, 1.1), strict=True)]
    results = {"ref": {"s": res(ref)}, "same": {"s": res(wobble)},
               "better": {"s": res([v / 10 for v in ref])}, "failing": {"s": res([2e-3, *ref[1:]])}}  # fmt: skip
    ranked = scoring.score_group(results, {"s": ["a", "a", "b", "b"]}, "ref")
    ranks = {s.policy: s.rank for s in ranked}
    assert ranks["better"] == 1
    assert ranks["ref"] == ranks["same"] == 2  # overlapping intervals: tied
    assert ranks["failing"] == 4  # more failures ranks below all, whatever its IQM
    failing = next(s for s in ranked if s.policy == "failing")
    assert failing.n_failed == 1
    assert failing.failure_ci_low == pytest.approx(0.0456, abs=1e-4)  # Wilson, 1 of 4
    assert failing.failure_ci_high < 1.0


def test_failed_draws_enter_at_the_cap() -> None:
    ref = [draw_result(1e-4, 0.0, False), draw_result(2e-4, 0.0, False)]
    pol = [draw_result(None, None, True, 1.5, "diverged"), draw_result(1.5e-3, 0.0, False)]
    rho = scoring.draw_ratios(pol, ref)
    assert rho.tolist() == [pytest.approx(10.0), pytest.approx(5.0)]  # 1 mm / rms(ref), both failures
    assert all(scoring.is_failure(r) for r in pol)


def test_exposure(monkeypatch: pytest.MonkeyPatch) -> None:
    class Fake:
        def __init__(self) -> None:
            self.metadata = {"exposure": {"trained_on": ["train", "interpolation"], "selected_on": ["validation"]}}

    fake = Fake()

    from sosmc_gym.bench.leaderboard import policies

    monkeypatch.setattr(policies, "cached_agent", lambda target: fake)
    e = lb2.policy_exposure(PolicySpec("RL fake", "agent", "fake"))
    assert e["status"] == "declared"
    assert e["touches"] == ["interpolation"]
    fake.metadata = {}
    assert lb2.policy_exposure(PolicySpec("RL fake", "agent", "fake"))["status"] == "unknown"
    assert lb2.policy_exposure(SPECS[0])["status"] == "none"


def test_a_policy_that_touched_a_test_set_is_left_out_of_its_ranking(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lb2, "policy_exposure", lambda spec: {
        "status": "declared" if spec.label == "SOSMC gamma=0" else "none", "trained_on": [], "selected_on": [],
        "touches": ["repeat"] if spec.label == "SOSMC gamma=0" else []})  # fmt: skip
    lb = lb2.run_suite2(SPECS[:2], sets=["repeat"], jobs=1)
    s = lb.report["sets"]["repeat"]
    assert [row["policy"] for row in s["ranking"]] == ["SOSMC gamma=100"]
    assert s["excluded"][0]["policy"] == "SOSMC gamma=0"
    assert "repeat" in s["excluded"][0]["reason"]


def test_outputs_show_the_errors(small: lb2.Leaderboard2) -> None:
    header, rows = track_rows(small.report, "repeat")
    assert header[:5] == ["rank", "policy", "fail % [95% CI]", "IQM rho [95% CI]", "P(better)"]
    assert "repeat [um]" in header
    kelly = next(r for r in rows if r[1] == "Kelly gamma=100")
    assert "fail)" in kelly[header.index("repeat [um]")] or kelly[header.index("repeat [um]")] == "all fail"
    md = render_markdown2(small.report)
    assert md.index("## Track nominal") < md.index("## Track repeat") < md.index("## Sets")
    csv_text = render_csv2(small.report)
    assert csv_text.splitlines()[0].startswith("policy,set,index,component,seed,ratio,failed")
    assert len(csv_text.splitlines()) == 1 + 3 * 5  # 3 policies x (1 nominal + 4 repeat draws)


def test_unknown_names(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SosmcError, match=r"Valid tracks: \['generalization', 'nominal', 'repeat'\]"):
        lb2.select(["headline"])
    with pytest.raises(SosmcError, match="Valid sets"):
        lb2.select(None, ["test"])
    for argv, what in ((["--suite", "3.0"], "Valid suites: ['2.0', '1.0']"), (["--track", "x"], "Valid tracks"),
                       (["--set", "x"], "Valid sets"), (["--suite", "2.0", "-s", "nominal"], "suite-1.0 options"),
                       (["--suite", "1.0", "--track", "nominal"], "suite-2.0 options")):  # fmt: skip
        assert main(["leaderboard", "--no-progress", "--no-agents", "--no-ilc", *argv]) == 2
        err = capsys.readouterr().err
        assert what in err
        assert len(err.strip().splitlines()) == 1


def test_cli_suite2_writes_the_files(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "lb"
    assert main(["leaderboard", "--out", str(out), "--track", "nominal", "--no-agents", "--no-ilc",
                 "--no-progress", "-j", "1"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "track nominal" in text
    assert "71.5" in text  # SOSMC gamma=100's nominal RMS [um], visible in the printed table
    report = json.loads((out / "leaderboard.json").read_text())
    assert report["suite_version"] == "2.0"
    assert report["provenance"]["command"][:4] == ["sosmc-gym", "leaderboard", "--out", str(out)]
    assert (out / "leaderboard.md").exists()
    assert (out / "leaderboard.csv").exists()


def test_which_suite_runs() -> None:
    """2.0 by default; --suite 1.0, --scenario or --context run suite 1.0 (the run() of before)."""
    from sosmc_gym.cli import build_parser
    from sosmc_gym.commands.leaderboard import choose_suite

    def suite(*argv: str) -> str:
        return choose_suite(build_parser(load=["leaderboard"]).parse_args(["leaderboard", *argv]))

    assert suite() == "2.0"
    assert suite("--track", "nominal") == "2.0"
    assert suite("--suite", "1.0") == "1.0"
    assert suite("-s", "nominal") == "1.0"
    assert suite("--suite", "1.0", "-s", "nominal") == "1.0"


def test_the_report_gives_control_effort_beside_the_rms():
    """Effort and chattering per policy on the generalization track; the reference's own ratio is 1."""
    from sosmc_gym.bench.leaderboard.output2 import effort_rows, render_markdown2
    from sosmc_gym.bench.leaderboard.policies import REFERENCE_LABEL, reference_specs
    from sosmc_gym.bench.leaderboard.suite2 import run_suite2

    specs = [s for s in reference_specs() if s.label in (REFERENCE_LABEL, "computed-torque PD")]
    lb = run_suite2(specs, tracks=["generalization"], jobs=1)
    header, rows = effort_rows(lb.report, "generalization")
    assert header[-1] == f"chattering / {REFERENCE_LABEL}"
    by = {r[0]: r for r in rows}
    assert by[REFERENCE_LABEL][-1] == "1"
    assert all(float(v) > 0 for v in by[REFERENCE_LABEL][1:5])
    assert "## Control effort" in render_markdown2(lb.report, [])
