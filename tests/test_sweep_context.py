"""Sweeps with a base context and context-feature axes (issue 13): spec, trials, train argv, evaluation, CLI."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import pytest

from sosmc_gym.bench.sweep import SweepSpec, TrialConfig
from sosmc_gym.bench.sweep.results import CONTEXT_METRICS, METRICS, metrics_for, summarize_groups, trial_record
from sosmc_gym.bench.sweep.spec import is_context_axis, read_context_file
from sosmc_gym.bench.sweep.trial import (
    CONTEXT_SCENARIO,
    context_scenario,
    evaluate_on_context,
    train_argv,
    trial_slug,
)
from sosmc_gym.cli import main
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

DELAY1 = Context(delay=1)


def spec_with(**kw) -> SweepSpec:
    base = {"seeds": (0, 1), "timesteps": 400, "chunks": 2, "n_envs": 1, "scenarios": ("nominal",)}
    return SweepSpec(**{**base, **kw})


def test_axes_split_into_hyperparameters_and_context_features():
    spec = spec_with(grid=(("learning_rate", (1e-4, 3e-4)), ("delay", (0, 1)), ("friction_r.F_v", (0.0, 20.0))),
                     context=Context(theta3=9.0))  # fmt: skip
    assert [k for k, _ in spec.hyperparameter_axes()] == ["learning_rate"]
    assert [k for k, _ in spec.context_axes()] == ["delay", "friction_r.F_v"]
    trials = spec.trials()
    assert len(trials) == 2 * 2 * 2 * 2
    assert len(spec.groups()) == 8
    t = trials[2]
    assert t.overrides == (("learning_rate", 0.0001),)
    assert t.context == (("delay", 0), ("friction_r.F_v", 20.0))
    assert t.group == "ppo/sosmc/learning_rate=0.0001/delay=0/friction_r.F_v=20.0"
    ctx = spec.trial_context(t)
    assert (ctx.theta3, ctx.delay, ctx.friction_r.F_v) == (9.0, 0, 20.0)  # the axes vary the base
    assert SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert TrialConfig.from_dict(json.loads(json.dumps(t.to_dict()))) == t
    assert Context.from_dict(spec.to_dict()["context"]) == Context(theta3=9.0)
    assert spec.has_context
    assert metrics_for(spec) == METRICS + CONTEXT_METRICS


def test_without_a_context_the_spec_and_trials_are_todays():
    spec = spec_with(grid=(("learning_rate", (1e-4, 3e-4)),))
    assert not spec.has_context
    assert "context" not in spec.to_dict()  # spec.json of today's sweeps unchanged (their resume still works)
    assert all("context" not in t.to_dict() for t in spec.trials())
    assert [t.group for t in spec.trials()][::2] == ["ppo/sosmc/learning_rate=0.0001", "ppo/sosmc/learning_rate=0.0003"]
    assert spec.trial_context(spec.trials()[0]) is None
    assert "--context" not in train_argv(spec.trials()[0], spec, 200, Path("out"), None)
    assert metrics_for(spec) == METRICS
    # a base context alone (no axes): every trial trains on it
    with_base = spec_with(context=DELAY1)
    assert with_base.trial_context(with_base.trials()[0]) == DELAY1
    assert is_context_axis("alpha")
    assert is_context_axis("motor_phi.tau_e")
    assert not is_context_axis("gamma")


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"grid": (("friction_r.Fv", (1.0,)),)}, SosmcError,
         r"grid axis 'friction_r.Fv': unknown context feature 'friction_r.Fv' \(did you mean 'friction_r.F_v'"),
        ({"grid": (("delay", (-1,)),)}, SosmcError, r"grid axis 'delay': delay must be in 0\.\.399"),
        ({"grid": (("delay", (1.5,)),)}, TypeError, "delay must be an int"),
        ({"grid": (("alpha", (0.0,)),)}, SosmcError, r"alpha must be > 0"),
        ({"grid": (("n_revolutions", (0.01,)), ("delay", (1, 2)))}, SosmcError, r"context axes .*delay must be in"),
        ({"context": DELAY1, "randomize": True}, SosmcError, "cannot be combined with randomize"),
        ({"grid": (("delay", (0, 1)),), "randomize": True}, SosmcError, "cannot be combined with randomize"),
        ({"fixed": (("delay", 1),)}, SosmcError, r"fixed sets hyperparameters only.*\['delay'\]"),
        ({"context": {"delay": 1}}, TypeError, "context must be a sosmc_gym.sim.context.Context"),
    ],
)  # fmt: skip
def test_bad_context_axes_are_refused(kwargs, error, message):
    with pytest.raises(error, match=message):
        spec_with(**kwargs)


def test_unknown_feature_lists_the_valid_ones_of_its_group():
    # compactly (issue 30): the features of the group named, not all 54
    with pytest.raises(SosmcError, match=r"the features of motor_r: \['motor_r.i', 'motor_r.R', 'motor_r.L'"):
        spec_with(grid=(("motor_r.resistance", (1.0,)),))


def test_train_argv_carries_the_context_file(tmp_path):
    train = pytest.importorskip("sosmc_gym.baselines.train")
    spec = spec_with(grid=(("delay", (0, 1)),))
    f = tmp_path / "context.json"
    f.write_text(spec.trial_context(spec.trials()[2]).to_json())
    argv = train_argv(spec.trials()[2], spec, 200, tmp_path / "train", None, f)
    assert argv[-2:] == ["--context", str(f)]
    p = argparse.ArgumentParser()
    train.add_arguments(p)
    assert p.parse_args(argv).context == DELAY1  # the trainer reads the file back into the same context


def test_read_context_file_errors_are_one_line_naming_the_file(tmp_path):
    good = tmp_path / "ok.json"
    good.write_text(DELAY1.to_json(indent=2))
    assert read_context_file(good) == DELAY1
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    for path, message in ((tmp_path / "none.json", "no such file"), (tmp_path, "not a regular file"),
                          (deep, "nested too deeply|not a valid context JSON")):  # fmt: skip
        with pytest.raises(SosmcError, match=message) as exc:
            read_context_file(path)
        assert str(path) in str(exc.value)
        assert "\n" not in str(exc.value)


def test_the_trial_is_evaluated_on_its_context():
    pytest.importorskip("sosmc_gym.bench.leaderboard.policies")
    from sosmc_gym.bench.leaderboard.policies import REFERENCE_LABEL, reference_specs

    ref = next(s for s in reference_specs() if s.label == REFERENCE_LABEL)
    assert context_scenario(DELAY1).context == DELAY1
    assert context_scenario(DELAY1).name == CONTEXT_SCENARIO
    m = evaluate_on_context(ref, DELAY1)  # the reference against itself: ratio 1, the delayed task's RMS
    assert m["ratio_context"] == 1.0
    assert not m["diverged_context"]
    assert 3e-3 < m["rms_context"] < 1e-2  # SPEC section 8: about 5.5 mm per DOF with one sample of delay
    assert m["rms_context"] == pytest.approx(math.hypot(m["rms_r_context"], m["rms_phi_context"]))
    nominal = evaluate_on_context(ref, Context())
    assert nominal["rms_context"] < 2e-4 < m["rms_context"]


def test_context_metrics_are_summarized():
    spec = spec_with(grid=(("delay", (0, 1)),), seeds=(0, 1, 2))
    recs = [trial_record(t.to_dict(), {"score": 1.0, "rms_context": 1e-3 * (1 + t.seed), "ratio_context": 2.0,
                                       "done": True}) for t in spec.trials()]  # fmt: skip
    s = summarize_groups(recs, spec.groups(), metrics_for(spec))
    g = spec.groups()[1]
    assert g.endswith("/delay=1")
    assert s[g]["rms_context"].mean == pytest.approx(2e-3)
    assert s[g]["ratio_context"].n == 3


def test_cli_context_and_context_axes(tmp_path, capsys):
    from sosmc_gym.commands import sweep as sweep_cmd

    good = tmp_path / "task.json"
    good.write_text(DELAY1.to_json())
    p = argparse.ArgumentParser()
    sweep_cmd.add_arguments(p)
    args = p.parse_args(["--context", str(good), "--grid", "friction_r.F_v=0,20", "--grid", "learning_rate=1e-4",
                         "--seeds", "0"])  # fmt: skip
    spec = sweep_cmd.build_spec(args)
    assert spec.context == DELAY1
    assert [t.group for t in spec.trials()] == ["ppo/sosmc/learning_rate=0.0001/friction_r.F_v=0",
                                                "ppo/sosmc/learning_rate=0.0001/friction_r.F_v=20"]  # fmt: skip
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    for argv, message in (
        (["--context", str(bad)], "bad.json': a context dict needs a 'context_version' key"),
        (["--context", str(tmp_path / "nope.json")], "nope.json': no such file"),
        (["--grid", "friction_r.Fv=1"], "unknown context feature 'friction_r.Fv'"),
        (["--grid", "delay=-1"], r"delay must be in 0\.\.399"),
        (["--grid", "lerning_rate=1"], "unknown hyperparameter 'lerning_rate'.*or a context feature"),
    ):
        assert main(["sweep", *argv, "--out", str(tmp_path / "o")]) == 2, argv
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert re.search(message, err), err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_tiny_local_sweep_trains_and_evaluates_on_the_contexts(tmp_path):
    pytest.importorskip("stable_baselines3")
    from sosmc_gym.bench.sweep import run_sweep

    tiny = (("n_steps", 100), ("batch_size", 50), ("n_epochs", 1))
    spec = spec_with(seeds=(0,), timesteps=200, chunks=1, fixed=tiny, grid=(("delay", (0, 1)),),
                     context=Context(theta3=9.0))  # fmt: skip
    report = run_sweep(spec, tmp_path / "sw", backend="local", num_cpus=1)
    assert Context.from_dict(report["context"]) == Context(theta3=9.0)
    saved = json.loads((tmp_path / "sw" / "results.json").read_text())
    assert SweepSpec.from_dict(saved["spec"]) == spec
    by_delay = {}
    for rec in report["trials"]:
        assert rec["status"] == "ok", rec["error"]
        d = tmp_path / "sw" / "trials" / trial_slug(TrialConfig.from_dict(rec["config"]))
        ctx = Context.from_json((d / "context.json").read_text())
        meta = json.loads((d / "train" / "final.json").read_text())
        assert Context.from_dict(meta["train_env"]["context"]) == ctx  # trained on it
        by_delay[ctx.delay] = rec["metrics"]
        assert ctx.theta3 == 9.0
    assert sorted(by_delay) == [0, 1]
    # a residual agent after 200 steps is about its base controller: the delay costs it as it costs SOSMC
    assert by_delay[1]["rms_context"] > 10 * by_delay[0]["rms_context"]
    assert 0.5 < by_delay[1]["ratio_context"] < 2.0
    assert "RMS / SOSMC gamma=100's on the trial's context" in (tmp_path / "sw" / "summary.md").read_text()


def test_train_context_option_is_checked_before_training(tmp_path, capsys):
    pytest.importorskip("sosmc_gym.baselines.train")
    good = tmp_path / "delay1.json"
    good.write_text(DELAY1.to_json())
    odd = tmp_path / "odd.json"
    odd.write_text(DELAY1.replace(**{"theta_hat0.theta3": 10.0}).to_json())
    bad = tmp_path / "bad.json"
    bad.write_text('{"context_version": 1, "delay": 1}')
    cases = (
        (["--context", str(bad)], "bad.json': path.kind must be one of"),
        (["--context", str(good), "--randomize"], "--context and --randomize cannot be combined"),
        (["--context", str(odd)], r"theta_hat0=\(15\.0, 5\.0, 10\.0\) is not one"),
    )
    for argv, message in cases:
        out = tmp_path / "run"
        assert main(["train", *argv, "--timesteps", "100", "--out", str(out)]) == 2, argv
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert re.search(message, err), err
        assert not out.exists()
