"""Tuned classical baselines (issue 18): the gain space, the objective, a seeded study, the shipped records, CLI."""

from __future__ import annotations

import json
import math
import pickle
import sys

import numpy as np
import pytest

from sosmc_gym.bench.leaderboard.policies import TUNED_POLICIES, default_policies, reference_kwargs, tuned_specs
from sosmc_gym.bench.leaderboard.suite2 import policy_exposure
from sosmc_gym.bench.scenarios import get_scenario
from sosmc_gym.bench.suite2.batch import run_controller_batch
from sosmc_gym.bench.suite2.sets import sample_train
from sosmc_gym.bench.tuning import (
    FAIL_PENALTY,
    PARAMETERS,
    DrawObjective,
    check_point,
    chosen_kwargs,
    controller_kwargs,
    flat_kwargs,
    paper_point,
    read_record,
    shipped_record,
    space,
    tune,
    write_record,
)
from sosmc_gym.bench.tuning.record import RECORD_FILE, comparable, record_json, shipped_path
from sosmc_gym.cli import main
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.params import GainParams

optuna = pytest.importorskip("optuna")


@pytest.fixture(scope="module")
def train2():
    return DrawObjective.on_train("sosmc", 2, 0)


# -- the search space ----------------------------------------------------------------------------------


def test_space_is_log_around_the_papers_gains_and_positive():
    paper = paper_point()
    assert set(paper) == set(PARAMETERS)
    assert controller_kwargs(flat_kwargs(paper)) == {"gamma": 100.0, "gains": GainParams()}
    for r in space.RANGES:
        assert 0 < r.lo < r.paper < r.hi
        if r.name != "gamma":  # the paper's gain is the geometric centre of its range
            assert math.isclose(math.sqrt(r.lo * r.hi), r.paper, rel_tol=1e-12)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    for _ in range(50):
        p = space.suggest(study.ask())
        assert check_point(p) == p
        kw = controller_kwargs(flat_kwargs(p))
        g = kw["gains"]  # GainParams refuses a non-positive gain
        assert min(min(g.K_p), min(g.K_d), min(g.Omega), min(g.Lambda), min(g.K_s), min(g.Phi)) > 0
        assert kw["gamma"] > 0
        assert g.K_p == (p["K_p.r"], p["K_p.phi"])
        assert g.Phi == (p["Phi.r"], p["Phi.phi"])
        assert space.point_of_gains(g, kw["gamma"]) == p


@pytest.mark.parametrize(
    ("change", "match"),
    [({"K_p.r": 1e5}, "outside its range"), ({"Phi.phi": 0.0}, "outside its range"),
     ({"gamma": float("nan")}, "finite number"), ({"K_x": 1.0}, "unknown"), ({"K_d.r": None}, "missing")],
)  # fmt: skip
def test_space_refuses_points_outside_it(change, match):
    p = {**paper_point(), **change}
    if change.get("K_d.r", 0) is None:
        del p["K_d.r"]
    with pytest.raises(SosmcError, match=match):
        check_point(p)


# -- the objective ----------------------------------------------------------------------------------


def test_objective_of_the_papers_gains_is_the_reference(train2):
    """SOSMC gamma=100 with the paper's gains is the reference: rho = 1 on every draw, J = 0."""
    ev = train2.evaluate(paper_point())
    assert (ev.objective, ev.mean_log_ratio, ev.n_failed, ev.iqm_ratio) == (0.0, 0.0, 0, 1.0)
    assert train2.results(paper_point()) == train2.reference


def test_objective_ranks_a_bad_gain_set_worse_and_a_failing_one_worst(train2):
    soft = {**paper_point(), "K_p.r": 22.5, "K_d.r": 3.0}  # a soft radial loop: stable, much less accurate
    ev = train2.evaluate(soft)
    assert ev.n_failed == 0
    assert ev.objective > 0.5
    # its J is the mean log ratio of its own per-draw RMS against the reference's
    res = run_controller_batch("sosmc", controller_kwargs(flat_kwargs(soft)), train2.contexts, train2.seeds)
    mlr = np.mean([math.log(a["rms"] / b["rms"]) for a, b in zip(res, train2.reference, strict=True)])
    assert math.isclose(ev.objective, mlr, rel_tol=1e-12)
    stiff = {**paper_point(), "K_d.r": 300.0, "K_d.phi": 300.0}  # K_d Ts = 3: the sampled loop diverges
    bad = train2.evaluate(stiff)
    assert bad.n_failed == 2
    assert bad.objective >= 2 * FAIL_PENALTY > ev.objective


def test_objective_refuses_an_untunable_controller():
    with pytest.raises(SosmcError, match="tunable controllers"):
        DrawObjective("kelly", sample_train(1, 0), [0])


# -- the study ----------------------------------------------------------------------------------


def test_seeded_tune_is_deterministic_and_starts_from_the_papers_gains():
    a = tune("sosmc", 3, seed=5, n_draws=2, top_k=2)
    b = tune("sosmc", 3, seed=5, n_draws=2, top_k=2)
    assert comparable(a) == comparable(b)
    assert json.loads(record_json(a)) == a
    assert [t["number"] for t in a["trials"]] == [0, 1, 2]
    assert a["trials"][0]["params"] == paper_point()
    assert a["trials"][0]["train"]["objective"] == 0.0
    assert a["exposure"] == {"trained_on": ["train"], "selected_on": ["validation"]}
    # the chosen trial is the best on validation among the top-2 on train
    top = sorted(a["trials"], key=lambda t: (t["train"]["objective"], t["number"]))[:2]
    assert [s["number"] for s in a["selection"]] == [t["number"] for t in top]
    best = min(a["selection"], key=lambda s: (s["validation"]["objective"], s["train_objective"], s["number"]))
    assert a["chosen"]["number"] == best["number"]
    assert chosen_kwargs(a) == flat_kwargs(a["trials"][best["number"]]["params"])
    c = tune("sosmc", 3, seed=6, n_draws=2, top_k=2)
    assert c["trials"][1]["params"] != a["trials"][1]["params"]  # another seed, other draws of the sampler


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"controller": "kelly"}, "tunable"), ({"n_trials": 0}, "n_trials"), ({"seed": 2**32}, "seed"),
     ({"n_draws": 0}, "n_draws"), ({"top_k": True}, "top_k")],
)  # fmt: skip
def test_tune_refuses_bad_arguments(kwargs, match):
    args = {"controller": "sosmc", "n_trials": 1, "seed": 0, "n_draws": 1, "top_k": 1, **kwargs}
    with pytest.raises(SosmcError, match=match):
        tune(args.pop("controller"), args.pop("n_trials"), **args)


def test_record_files_are_claimed_and_read_back(tmp_path):
    rec = tune("sosmc_modified", 2, seed=1, n_draws=2, top_k=1)
    paths = write_record(rec, tmp_path / "t", figure=False)
    assert [p.name for p in paths] == [RECORD_FILE]
    assert read_record(paths[0]) == rec
    with pytest.raises(SosmcError, match="not empty"):
        write_record(rec, tmp_path / "t", figure=False)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**rec, "schema": "other"}))
    with pytest.raises(SosmcError, match="not a"):
        read_record(bad)


# -- the shipped tuned controllers -------------------------------------------------------------------


@pytest.mark.parametrize(("label", "controller"), TUNED_POLICIES)
def test_shipped_records_give_the_tuned_reference_policies(label, controller):
    rec = shipped_record(controller)
    assert rec["label"] == label
    assert rec["controller"] == controller
    assert rec["exposure"] == {"trained_on": ["train"], "selected_on": ["validation"]}
    chosen = rec["chosen"]
    assert chosen["params"] == rec["trials"][chosen["number"]]["params"]
    assert chosen["kwargs"] == json.loads(json.dumps(flat_kwargs(chosen["params"])))
    assert chosen["validation"]["n_failed"] == 0
    assert chosen["validation"]["objective"] == min(s["validation"]["objective"] for s in rec["selection"])
    spec = next(s for s in tuned_specs()[0] if s.label == label)
    assert dict(spec.kwargs) == flat_kwargs(chosen["params"])
    assert pickle.loads(pickle.dumps(spec)) == spec
    json.dumps(spec.describe(), allow_nan=False)
    kw = reference_kwargs(spec)
    ctrl = spec.build(get_scenario("nominal"))
    assert (ctrl.gains, ctrl.gamma, ctrl.modified) == (kw["gains"], kw["gamma"], controller == "sosmc_modified")
    exp = policy_exposure(spec)
    assert exp == {"status": "declared", "trained_on": ["train"], "selected_on": ["validation"], "touches": []}


def test_shipped_record_is_what_its_command_produces():
    """The first trials of the shipped study, re-run: the same gains, the same train objective (the seeded
    sampler's next point depends only on the trials before it). Equal bit for bit on the recording machine; on
    another CPU numpy's SIMD kernels (in the sampler and the simulation) move the last bit (measured: one ulp of a
    gain on an AVX2 machine against the AVX-512 one that recorded it), hence rel 1e-9."""
    rec = shipped_record("sosmc")
    assert rec["command"][:2] == ["sosmc-gym", "tune"]
    n = 12
    again = tune("sosmc", n, seed=rec["seed"], n_draws=rec["trials"][0]["train"]["n_draws"], top_k=1)
    for a, b in zip(again["trials"], rec["trials"][:n], strict=True):
        assert a["params"].keys() == b["params"].keys()
        for key, value in b["params"].items():
            assert math.isclose(a["params"][key], value, rel_tol=1e-9), key
        assert math.isclose(a["train"]["objective"], b["train"]["objective"], rel_tol=1e-9, abs_tol=1e-12)


def test_tuned_policies_are_in_the_default_set():
    specs, skipped = default_policies(include_agents=False, include_ilc=False)
    labels = [s.label for s in specs]
    assert {"SOSMC tuned", "modified SOSMC tuned"} <= set(labels)
    assert not [s for s in skipped if "tuned" in s["label"]]
    assert "SOSMC tuned" not in [s.label for s in default_policies(False, False, include_tuned=False)[0]]
    paper = next(s for s in specs if s.label == "SOSMC gamma=100")
    assert policy_exposure(paper)["status"] == "none"


def test_a_spec_named_tuned_with_other_gains_declares_nothing():
    from sosmc_gym.bench.leaderboard.policies import PolicySpec

    spec = PolicySpec("SOSMC tuned", "reference", "sosmc_modified", (("gamma", 1.0),))
    assert policy_exposure(spec)["status"] == "none"


def test_shipped_record_of_an_unknown_controller_is_refused():
    assert not shipped_path("kelly").exists()
    with pytest.raises(SosmcError, match="no shipped tuning record"):
        shipped_record("kelly")


# -- the command -------------------------------------------------------------------------------------


def test_cli_tune_writes_the_record_and_its_figure(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "run"
    argv = ["tune", "--trials", "2", "--draws", "2", "--top-k", "1", "--seed", "4", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "SOSMC tuned: trial" in printed
    assert "validation: J" in printed
    rec = read_record(out / RECORD_FILE)
    assert rec["command"][:2] == ["sosmc-gym", "tune"]
    assert rec["seed"] == 4
    assert rec["n_trials"] == 2
    assert (out / "history.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(argv) == 2  # the directory holds a result now
    assert "not empty" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [["--trials", "0"], ["--controller", "kelly"], ["--seed", "-1"], ["--draws", "0"], ["--out", ""], []],
)
def test_cli_tune_bad_input_exits_2_with_one_line(tmp_path, capsys, args):
    argv = ["tune", *args] + ([] if "--out" in args or not args else ["--out", str(tmp_path / "x")])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "error" in err


def test_cli_tune_without_optuna_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna raises ModuleNotFoundError
    assert main(["tune", "--trials", "1", "--out", str(tmp_path / "x")]) == 3
    err = capsys.readouterr().err
    assert "sosmc-gym[tune]" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
