"""Scenarios, evaluate and the leaderboard take a Context (issue 13, entry points).

- a Scenario holds a Context and a seed; the keywords of before (plant=, alpha=, ...) fold into an equal context,
  and a context together with such a keyword is refused;
- the suite's contexts are today's tasks (same plant vector, path, sensors, estimate), the randomized draws the
  same numbers;
- the policy builder starts every model-based policy from the context's theta_hat0, so an estimate wrong in one
  component only changes the result;
- ``evaluate(policy, context=ctx)``; the leaderboard's result files store each scenario's context, and
  ``sosmc-gym leaderboard --context FILE`` ranks on a user's context file (a bad file: exit 2, one line).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sosmc_gym import evaluate
from sosmc_gym.bench.leaderboard import PolicySpec, reference_specs, run_leaderboard
from sosmc_gym.bench.leaderboard.output import render_csv, suite_contexts
from sosmc_gym.bench.leaderboard.policies import REFERENCE_LABEL
from sosmc_gym.bench.scenarios import (
    ENCODER_RESOLUTION,
    SCENARIOS,
    SENSOR_NOISE_STD,
    RandomizedScenario,
    Scenario,
    expand,
    get_scenario,
    scenario_from_file,
)
from sosmc_gym.cli import main
from sosmc_gym.controllers import AdaptiveSOSMC
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context, CustomPath
from sosmc_gym.sim.params import THETA_HAT_NOMINAL, PlantParams
from sosmc_gym.sim.trajectories import CartesianPath, Circle, FigureEight

_P = PlantParams()

#: theta_hat(0) wrong in one component only: theta3 twice the nominal, theta1 and theta2 nominal.
ONE_WRONG = Context().replace(**{"theta_hat0.theta3": 2.0 * THETA_HAT_NOMINAL[2]})


def one_wrong(name: str = "theta3_x2") -> Scenario:
    return Scenario(name, "theta_hat(0) of theta3 twice the nominal, the others nominal", ONE_WRONG)


# ---------------------------------------------------------------------------
# Scenario: context form and the keywords of before


#: The suite as it was written before contexts (the keyword form), without the payload (see below).
LEGACY_SUITE = {
    "nominal": {},
    "alpha_0.5": {"alpha": 0.5},
    "alpha_2": {"alpha": 2.0},
    "slow_electrics": {"plant": _P.with_tau_e(4.0 * _P.tau_e)},
    "strong_back_emf": {"plant": _P.with_tau_m(0.5 * _P.tau_m)},
    "noisy_sensors": {"noise_std": SENSOR_NOISE_STD, "quantization": ENCODER_RESOLUTION},
    "fast_circle": {"trajectory": Circle(period=1.5)},
    "figure_eight": {"trajectory": "figure_eight"},
}


@pytest.mark.parametrize("name", list(LEGACY_SUITE))
def test_keyword_form_equals_the_suites_context_form(name):
    sc = get_scenario(name)
    legacy = Scenario(name, sc.description, **LEGACY_SUITE[name])
    assert legacy == sc
    assert legacy.context == sc.context
    assert hash(legacy) == hash(sc)


def test_payload_is_the_context_feature_with_the_plant_of_before():
    sc = get_scenario("payload")
    legacy = Scenario("payload", sc.description, plant=dataclasses.replace(_P, theta1=_P.theta1 + 3.0))
    assert sc.context.payload == 3.0
    assert sc.plant.theta1 == _P.theta1 + 3.0 == legacy.plant.theta1  # 18.509999999999998, as before
    assert round(sc.plant.theta1, 12) == 18.51
    np.testing.assert_array_equal(sc.context.plant_vector(), legacy.context.plant_vector())
    assert sc.context.replace(payload=0.0, theta1=_P.theta1 + 3.0) == legacy.context


def test_properties_are_views_of_the_context():
    sc = get_scenario("noisy_sensors")
    assert sc.noise_std == SENSOR_NOISE_STD == sc.context.noise_std
    assert sc.quantization == ENCODER_RESOLUTION
    assert sc.alpha == 1.0
    assert sc.theta_hat0 == THETA_HAT_NOMINAL
    assert sc.trajectory == Circle() == sc.path()
    assert get_scenario("figure_eight").trajectory == FigureEight()
    assert get_scenario("alpha_2").alpha == 2.0
    assert one_wrong().alpha is None  # not a multiple of the nominal
    assert one_wrong().theta_hat0 == ONE_WRONG.theta_hat0
    assert sc.env_kwargs() == {"context": sc.context}
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.context = Context()  # type: ignore[misc]


def test_replace_keeps_the_context_and_seed():
    sc = dataclasses.replace(one_wrong(), name="other", seed=5)
    assert (sc.name, sc.seed, sc.context) == ("other", 5, ONE_WRONG)


@pytest.mark.parametrize("legacy", [{"alpha": 2.0}, {"plant": _P}, {"trajectory": "circle", "noise_std": (0,) * 4}])
def test_context_with_a_legacy_keyword_is_refused_naming_them(legacy):
    with pytest.raises(SosmcError, match="not both") as info:
        Scenario("x", "d", Context(), **legacy)
    msg = str(info.value)
    assert "'x'" in msg
    for key in legacy:
        assert f"{key}=" in msg.split("got context=")[1]


def test_bad_contexts_and_legacy_combinations_are_refused():
    with pytest.raises(TypeError, match=r"context must be a Context, got PlantParams .*plant="):
        Scenario("x", "d", _P)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="context must be a Context, got dict"):
        Scenario("x", "d", {"theta1": 1.0})  # type: ignore[arg-type]
    with pytest.raises(SosmcError, match=r"plant\.rigid=True is not part of a task"):
        Scenario("x", "d", plant=_P.as_rigid())
    # a legacy combination that is not a valid context: the scenario is named, the context's reason given
    with pytest.raises(SosmcError, match="scenario 'x': the path leaves the workspace"):
        Scenario("x", "d", trajectory=Circle(radius=0.5))  # through the rotation axis
    with pytest.raises(SosmcError, match="seed must be an integer >= 0"):
        Scenario("x", "d", Context(), seed=-1)


def test_max_rms_uses_the_contexts_path_sample_time_and_length():
    ctx = Context(Ts=0.04).replace(**{"path.phase": 0.3})  # the largest r_d falls between samples
    sc = Scenario("circle_ts", "circle with a start phase at Ts = 40 ms", ctx)
    assert ctx.n_steps == 100
    q_d, _, _ = ctx.trajectory().polar(np.arange(101) * 0.04)
    assert sc.max_rms() == math.hypot(0.25, float(np.max(q_d[0])))
    q_d_10ms, _, _ = ctx.trajectory().polar(np.arange(401) * 0.01)
    assert sc.max_rms() < math.hypot(0.25, float(np.max(q_d_10ms[0])))  # not the 10 ms grid of before


def test_to_dict_stores_the_context_and_keeps_the_keys_of_before():
    for entry in SCENARIOS.values():
        for fixed in expand(entry):
            d = json.loads(json.dumps(fixed.to_dict(), allow_nan=False))
            assert Context.from_dict(d["context"]) == fixed.context
            assert {"name", "description", "plant", "trajectory", "n_revolutions", "noise_std", "quantization",
                    "alpha", "seed"} <= set(d)  # fmt: skip
    d = one_wrong().to_dict()
    assert d["alpha"] is None
    assert d["theta_hat0"] == list(ONE_WRONG.theta_hat0)
    motors = Scenario("m", "d", Context().replace(**{"motor_phi.R": 2.0})).to_dict()
    assert motors["plant"] is None  # two motor types: no PlantParams form, the context has them
    assert Context.from_dict(motors["context"]).motor_phi.R == 2.0
    custom = Scenario("c", "a custom path object", dataclasses.replace(Context(), path=CustomPath(_Ellipse())))
    assert custom.to_dict()["context"] is None  # a path object has no JSON form
    assert json.dumps(custom.to_dict())


class _Ellipse(CartesianPath):
    """A path that is not a Lissajous object: no context path kind expresses it."""

    period = 2.0

    def cartesian(self, t):
        w = 2.0 * np.pi / self.period
        c, s = np.cos(w * np.asarray(t, dtype=np.float64)), np.sin(w * np.asarray(t, dtype=np.float64))
        return (np.array([0.5 + 0.2 * c, 0.1 * s]), np.array([-0.2 * w * s, 0.1 * w * c]),
                np.array([-0.2 * w * w * c, -0.1 * w * w * s]))  # fmt: skip


def test_randomized_draws_are_contexts_with_the_numbers_of_before():
    rs = get_scenario("randomized")
    rng = np.random.default_rng(rs.seed)  # the algorithm of before, on PlantParams
    for i, d in enumerate(rs.draws()):
        f = rng.uniform(*rs.theta_scale, size=3)
        f_e = math.exp(rng.uniform(math.log(rs.tau_e_scale[0]), math.log(rs.tau_e_scale[1])))
        f_m = math.exp(rng.uniform(math.log(rs.tau_m_scale[0]), math.log(rs.tau_m_scale[1])))
        old = dataclasses.replace(_P, theta1=_P.theta1 * float(f[0]), theta2=_P.theta2 * float(f[1]),
                                  theta3=_P.theta3 * float(f[2]))  # fmt: skip
        old = old.with_tau_e(_P.tau_e * f_e).with_tau_m(_P.tau_m * f_m)
        assert d.plant == old
        np.testing.assert_array_equal(d.context.plant_vector(), old.as_array())
        assert d.context == Context.from_plant_params(old)
        assert d.seed == rs.seed + i


def test_randomized_draws_keep_the_base_contexts_other_features():
    rs = RandomizedScenario("rnd", "two draws around a one-wrong estimate", n_draws=2, base=one_wrong())
    for d in rs.draws():
        assert d.theta_hat0 == ONE_WRONG.theta_hat0
        assert d.context.path == ONE_WRONG.path
    assert [d["context"]["theta_hat0.theta3"] for d in rs.to_dict()["draws"]] == [ONE_WRONG.theta_hat0[2]] * 2


# ---------------------------------------------------------------------------
# the env and evaluate


def test_make_env_and_evaluate_take_the_context():
    sc = one_wrong()
    env = sc.make_env()
    assert isinstance(env, RTRobotEnv)
    assert env.context == ONE_WRONG
    ctrl = AdaptiveSOSMC(gamma=100.0, theta_hat0=ONE_WRONG.theta_hat0)
    a = evaluate(ctrl, context=ONE_WRONG)
    b = evaluate(AdaptiveSOSMC(gamma=100.0, theta_hat0=ONE_WRONG.theta_hat0), env=RTRobotEnv(context=ONE_WRONG))
    assert (a.rms_r, a.rms_phi) == (b.rms_r, b.rms_phi)
    with pytest.raises(TypeError, match="context given together with env"):
        evaluate(ctrl, env=RTRobotEnv(), context=ONE_WRONG)
    with pytest.raises(TypeError, match="context must be a Context"):
        evaluate(ctrl, context={"theta1": 15.51})  # type: ignore[arg-type]


# ---------------------------------------------------------------------------
# the policy builder passes theta_hat0


def _sosmc_spec() -> PolicySpec:
    return next(s for s in reference_specs() if s.label == REFERENCE_LABEL)


def test_controllers_start_from_the_contexts_estimate_and_it_changes_the_result():
    spec = _sosmc_spec()
    ctrl = spec.build(one_wrong())
    assert ctrl.theta_hat0 == ONE_WRONG.theta_hat0  # the policy really got it
    sc = one_wrong()
    res = evaluate(ctrl, sc.make_env(), seed=sc.seed)
    nominal = evaluate(spec.build(get_scenario("nominal")), get_scenario("nominal").make_env(), seed=0)
    assert not res.diverged
    assert res.rms_r != nominal.rms_r  # the one wrong component matters ...
    assert res.rms_phi > 1.2 * nominal.rms_phi  # ... mostly on the rotational joint, whose inertia it is
    # the suite's estimates are alpha * nominal: the same gains as from alpha alone, bit for bit
    for name in ("nominal", "alpha_0.5", "alpha_2"):
        sc = get_scenario(name)
        built = spec.build(sc)
        assert built.theta_hat0 == tuple(sc.alpha * v for v in THETA_HAT_NOMINAL)
        ref = AdaptiveSOSMC(gamma=100.0, alpha=sc.alpha)
        a, b = evaluate(built, sc.make_env(), seed=0), evaluate(ref, sc.make_env(), seed=0)
        assert (a.rms_r, a.rms_phi) == (b.rms_r, b.rms_phi)


def test_residual_agents_base_controller_starts_from_the_contexts_estimate(monkeypatch):
    agents = pytest.importorskip("sosmc_gym.policies.agents")
    from sosmc_gym.bench.leaderboard import policies
    from sosmc_gym.envs.wrappers import ResidualAction

    metadata = {"wrappers": {"residual": {"base": "sosmc", "base_kwargs": {"gamma": 100.0}, "scale": [10.0, 20.0]}}}

    def fake_load(path, base_alpha=None):
        return agents.LoadedAgent("weights", json.loads(json.dumps(metadata)), name="fake", base_alpha=base_alpha)

    monkeypatch.setattr(agents, "load_agent", fake_load)
    monkeypatch.setattr(agents, "is_shipped_name", lambda target: True)
    monkeypatch.setattr(policies, "_single_thread_torch", lambda: None)
    monkeypatch.setattr(policies, "_AGENT_CACHE", {})
    spec = PolicySpec("RL fake", "agent", "fake")
    sc = one_wrong()
    agent = spec.build(sc)
    env = agent.wrap_env(sc.make_env())
    assert isinstance(env, ResidualAction)
    assert env.base_controller.theta_hat0 == ONE_WRONG.theta_hat0  # the base controller got it
    env.reset(seed=0)  # the base controller acts on the first observation: it starts from the estimate
    ref = AdaptiveSOSMC(gamma=100.0, theta_hat0=ONE_WRONG.theta_hat0)
    ref.compute(RTRobotEnv(context=ONE_WRONG).reset(seed=0)[0])
    np.testing.assert_array_equal(env.base_controller.theta_hat, ref.theta_hat)
    nominal = spec.build(get_scenario("alpha_2")).wrap_env(get_scenario("alpha_2").make_env())
    assert nominal.base_controller.theta_hat0 == tuple(2.0 * v for v in THETA_HAT_NOMINAL)
    assert metadata["wrappers"]["residual"]["base_kwargs"] == {"gamma": 100.0}  # the cached metadata is untouched


def test_relearned_ilc_starts_from_the_contexts_estimate():
    pytest.importorskip("sosmc_gym.policies.ilc")
    from sosmc_gym.bench.leaderboard.policies import _build_ilc

    policy = _build_ilc(one_wrong(), n_trials=0)
    assert policy.theta_hat_start == ONE_WRONG.theta_hat0
    assert policy.controller.theta_hat0 == ONE_WRONG.theta_hat0
    assert _build_ilc(get_scenario("alpha_2"), n_trials=0).base_alpha == 2.0


@pytest.mark.slow
def test_ilc_warm_start_runs_from_theta_hat_start():
    """The warm start is one adaptive SOSMC episode from theta_hat_start: its final estimate is the learned one."""
    from sosmc_gym.policies.ilc import ILCPolicy

    sc = one_wrong()
    policy = ILCPolicy(theta_hat_start=ONE_WRONG.theta_hat0)
    policy.learn(env=sc.make_env(), n_trials=0, seed=3)
    ref = AdaptiveSOSMC(gamma=policy.warm_start_gamma, theta_hat0=ONE_WRONG.theta_hat0)
    evaluate(ref, sc.make_env(), seed=3)
    np.testing.assert_allclose(policy.theta_hat0, ref.theta_hat, rtol=1e-12)
    from_alpha = AdaptiveSOSMC(gamma=policy.warm_start_gamma)
    evaluate(from_alpha, sc.make_env(), seed=3)
    assert not np.allclose(policy.theta_hat0, from_alpha.theta_hat, rtol=1e-3)  # not the nominal start's
    with pytest.raises(SosmcError, match="theta_hat_start must be 3 finite numbers"):
        ILCPolicy(theta_hat_start=(1.0, 2.0))


USER_MODULE = '''
import numpy as np

class WithEstimate:
    def __init__(self, theta_hat0, alpha=1.0):
        self.theta_hat0, self.alpha = theta_hat0, alpha
    def __call__(self, obs):
        return np.zeros(2, dtype=np.float32)

class AlphaOnly:
    def __init__(self, alpha=1.0):
        self.alpha = alpha
    def __call__(self, obs):
        return np.zeros(2, dtype=np.float32)

class AnyKeywords:
    def __init__(self, **kw):
        self.kw = kw
    def __call__(self, obs):
        return np.zeros(2, dtype=np.float32)
'''


def test_user_factories_get_theta_hat0_or_alpha(tmp_path, monkeypatch):
    name = f"ctx_user_policies_{os.getpid()}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(USER_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    with_estimate = PolicySpec("e", "callable", f"{name}:WithEstimate")
    p = with_estimate.build(one_wrong())
    assert (p.theta_hat0, p.alpha) == (ONE_WRONG.theta_hat0, 1.0)  # no alpha for this estimate: its default
    p = with_estimate.build(get_scenario("alpha_2"))
    assert (p.theta_hat0, p.alpha) == (tuple(2.0 * v for v in THETA_HAT_NOMINAL), 2.0)
    alpha_only = PolicySpec("a", "callable", f"{name}:AlphaOnly")
    assert alpha_only.build(get_scenario("alpha_0.5")).alpha == 0.5
    with pytest.raises(SosmcError, match="takes alpha but not theta_hat0"):
        alpha_only.build(one_wrong())
    assert PolicySpec("k", "callable", f"{name}:AnyKeywords").build(get_scenario("alpha_2")).kw == {"alpha": 2.0}


# ---------------------------------------------------------------------------
# the leaderboard's results store the contexts


def test_leaderboard_results_store_each_scenarios_context():
    rnd = RandomizedScenario("rnd", "two draws", n_draws=2, seed=7)
    lb = run_leaderboard([_sosmc_spec()], [get_scenario("nominal"), one_wrong(), rnd], jobs=1)
    rep = json.loads(json.dumps(lb.report, allow_nan=False))
    contexts = suite_contexts(rep)
    assert list(contexts) == ["nominal", "theta3_x2", "rnd/0", "rnd/1"]
    assert Context.from_dict(contexts["theta3_x2"]) == ONE_WRONG
    assert [Context.from_dict(contexts[d.name]) for d in rnd.draws()] == [d.context for d in rnd.draws()]
    rows = list(csv.DictReader(io.StringIO(render_csv(rep))))
    by_name = {r["scenario"]: r for r in rows}
    assert Context.from_json(by_name["theta3_x2"]["context"]) == ONE_WRONG
    assert Context.from_json(by_name["nominal"]["context"]) == Context()
    assert by_name["theta3_x2"]["alpha"] == ""  # not a multiple of the nominal
    runs = {r["scenario"]: r for p in rep["policies"] for e in p["scenarios"].values() for r in e["runs"]}
    assert runs["theta3_x2"]["rms"] != runs["nominal"]["rms"]


# ---------------------------------------------------------------------------
# sosmc-gym leaderboard --context FILE


def _cli(tmp_path: Path, *extra: str) -> list[str]:
    return ["leaderboard", "--no-progress", "--no-plots", "--no-agents", "--no-ilc", "-j", "1",
            "--out", str(tmp_path / "out"), *extra]  # fmt: skip


def test_cli_ranks_on_a_context_file(tmp_path, capsys):
    path = tmp_path / "my_task.json"
    path.write_text(ONE_WRONG.to_json(indent=2))
    assert main(_cli(tmp_path, "--context", str(path), "--scenario", "nominal")) == 0
    rep = json.loads((tmp_path / "out" / "leaderboard.json").read_text())
    assert [e["name"] for e in rep["suite"]] == ["nominal", "my_task"]
    assert Context.from_dict(rep["suite"][1]["context"]) == ONE_WRONG
    cmd = rep["provenance"]["command"]
    assert cmd[cmd.index("--context") + 1] == str(path)
    sosmc = next(p for p in rep["policies"] if p["label"] == REFERENCE_LABEL)
    direct = evaluate(AdaptiveSOSMC(gamma=100.0, theta_hat0=ONE_WRONG.theta_hat0), context=ONE_WRONG, seed=0)
    assert sosmc["scenarios"]["my_task"]["runs"][0]["rms_r"] == direct.rms_r  # the file's task, its estimate
    capsys.readouterr()
    # without --scenario: only the given contexts
    assert main(_cli(tmp_path, "--context", str(path), "--force")) == 0
    assert [e["name"] for e in json.loads((tmp_path / "out" / "leaderboard.json").read_text())["suite"]] == [
        "my_task"]  # fmt: skip


def _bad_files(tmp_path: Path) -> list[tuple[Path, str]]:
    good = json.loads(Context().to_json())
    cases = {
        "missing": (None, "no such file"),
        "not_json": ("{theta1: 15}", "not a valid context JSON"),
        "unknown_feature": (json.dumps({**good, "theta4": 1.0}), "unknown context feature 'theta4'"),
        "bad_value": (json.dumps({**good, "theta1": -1.0}), "theta1 must be > 0"),
        "bad_type": (json.dumps({**good, "delay": "two"}), "delay must be an int"),
        "not_a_dict": ("[1, 2]", "must be a mapping"),
        "deep": ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    }
    out = []
    for stem, (text, why) in cases.items():
        p = tmp_path / f"{stem}.json"
        if text is not None:
            p.write_text(text)
        out.append((p, why))
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00")
    out.append((binary, "not UTF-8"))
    blank = tmp_path / "  .json"  # a stem of whitespace only (one with spaces inside is a fine name)
    blank.write_text(Context().to_json())
    out.append((blank, "must not be empty"))
    out.append((tmp_path, "not a regular file"))
    return out


def test_scenario_from_file_refuses_bad_files_naming_them(tmp_path):
    for path, why in _bad_files(tmp_path):
        with pytest.raises(SosmcError) as info:
            scenario_from_file(path)
        msg = str(info.value)
        assert why in msg, (path, msg)
        assert str(path) in msg
        assert "\n" not in msg
    big = tmp_path / "big.json"
    big.write_text(" " * 1_000_001)
    with pytest.raises(SosmcError, match="larger than 1000000 bytes"):
        scenario_from_file(big)
    good = tmp_path / "fine.json"
    good.write_text(ONE_WRONG.to_json())
    sc = scenario_from_file(good)
    assert (sc.name, sc.context, sc.seed) == ("fine", ONE_WRONG, 0)


@pytest.mark.parametrize("case", ["not_json", "bad_type", "missing"])
def test_cli_bad_context_file_exits_2_with_one_line(tmp_path, capsys, case):
    path, why = next((p, w) for p, w in _bad_files(tmp_path) if p.stem == case)
    assert main(_cli(tmp_path, "--context", str(path))) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(path) in err
    assert why in err
    assert not (tmp_path / "out").exists()  # refused before the run


def test_cli_context_file_named_like_a_suite_scenario_or_twice_is_refused(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    for p in (tmp_path / "nominal.json", tmp_path / "t.json", tmp_path / "a" / "t.json"):
        p.write_text(Context().to_json())
    assert main(_cli(tmp_path, "--context", str(tmp_path / "nominal.json"))) == 2
    assert "a name of the suite" in capsys.readouterr().err
    assert main(_cli(tmp_path, "--context", str(tmp_path / "t.json"), "--context", str(tmp_path / "a" / "t.json"))) == 2
    assert "as an earlier --context file" in capsys.readouterr().err
