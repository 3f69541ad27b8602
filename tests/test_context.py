"""sosmc_gym.sim.context: the context type and the context space of issue 13 (data layer).

Defaults equal today's benchmark; every validation rule refuses with a message naming the feature;
JSON round trips are exact; sampling is reproducible across processes and per-feature independent;
``contains`` tells samples from contexts outside the ranges.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sosmc_gym.bench.scenarios import get_scenario
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import (
    CONTEXT_VERSION,
    DERIVED_FEATURES,
    FEATURES,
    PATH_KINDS,
    Choice,
    CirclePath,
    Context,
    ContextSpace,
    FigureEightPath,
    JointMotor,
    LissajousPath,
    LogUniform,
    Uniform,
    feature_info,
    feature_names,
)
from sosmc_gym.sim.params import G_THETA_HAT0, THETA_HAT_NOMINAL, GainParams, MotorParams, PlantParams
from sosmc_gym.sim.trajectories import Circle, FigureEight, Lissajous, make_trajectory

# ---------------------------------------------------------------------------------------------------
# defaults are today's benchmark
# ---------------------------------------------------------------------------------------------------


def test_defaults_equal_todays_plant_and_motors():
    ctx = Context()
    assert ctx.to_plant_params() == PlantParams()
    assert ctx.to_plant_params(rigid=True) == PlantParams().as_rigid()
    mp = MotorParams()
    for motor, i in ((ctx.motor_r, mp.i_r), (ctx.motor_phi, mp.i_phi)):
        assert (motor.R, motor.L, motor.k_m, motor.J_m, motor.i) == (mp.R, mp.L, mp.k_m, mp.J_m, i)
        assert motor.tau_e == mp.tau_e
        assert motor.tau_m == mp.tau_m
    assert (ctx.theta1_total, ctx.theta2, ctx.theta3) == (15.51, 5.0, 8.85)


def test_defaults_equal_the_envs_constructor():
    ctx = Context()
    env = RTRobotEnv()  # no arguments: the default context
    assert env.context == ctx
    assert (env.Ts, env.u_max, env.noise_std, env.quantization) == (0.01, (250.0, 1000.0), (0.0,) * 4, (0.0, 0.0))
    assert (ctx.Ts, ctx.u_max, ctx.noise_std, ctx.quantization) == (env.Ts, env.u_max, env.noise_std, env.quantization)
    assert ctx.n_revolutions == env.n_revolutions == 2.0
    assert ctx.trajectory() == env.trajectory == make_trajectory("circle") == Circle()
    assert ctx.n_steps == RTRobotEnv().n_steps == 400
    assert ctx.delay == 0
    assert ctx.dq0 == (0.0, 0.0)
    assert ctx.q_dot0 == (0.0, 0.0)
    for group in (ctx.friction_r, ctx.friction_phi):
        assert (group.F_v, group.F_c, group.v_s) == (0.0, 0.0, 1e-3)
    for group in (ctx.disturbance_r, ctx.disturbance_phi):
        assert (group.d0, group.d1) == (0.0, 0.0)


def test_theta_hat0_and_alpha_equal_the_gain_vector_bit_for_bit():
    assert Context().theta_hat0 == THETA_HAT_NOMINAL
    assert Context().alpha == 1.0
    for alpha in (0.5, 0.7, 2.2):
        g = GainParams().as_array(gamma=1.0, alpha=alpha)
        assert Context.from_alpha(alpha).theta_hat0 == tuple(g[G_THETA_HAT0 : G_THETA_HAT0 + 3])
        assert Context().with_alpha(alpha).alpha == pytest.approx(alpha, rel=1e-15)
    assert Context().replace(**{"theta_hat0.theta2": 1.0}).alpha is None


def test_paths_equal_todays_trajectories():
    assert FigureEightPath().trajectory() == FigureEight()
    assert LissajousPath().trajectory() == Lissajous()
    assert CirclePath(period=1.0).trajectory() == make_trajectory("fast_circle")
    # the mirrored circle: phi_d -> -phi_d, r_d unchanged
    t = np.linspace(0.0, 2.0, 101)
    ccw, cw = CirclePath().trajectory().polar(t), CirclePath(direction=-1).trajectory().polar(t)
    np.testing.assert_allclose(cw[0][0], ccw[0][0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(cw[0][1], -ccw[0][1], rtol=0, atol=1e-15)
    # the start phase moves the start point: p0 = pi/2 starts at (0.5, 0.25)
    (x, y), _, _ = CirclePath(phase=math.pi / 2).trajectory().cartesian(0.0)
    assert (float(x), float(y)) == pytest.approx((0.5, 0.25), abs=1e-15)


def test_payload_equals_the_payload_scenario():
    assert Context(payload=3.0).to_plant_params() == get_scenario("payload").plant


def test_tau_helpers_change_one_parameter_only():
    ctx = Context().replace(**{"motor_r.tau_e": 10e-3, "motor_phi.tau_m": 4e-3})
    assert ctx.motor_r.L == 10e-3 * 1.6
    assert ctx.motor_r.R == ctx.motor_phi.R == 1.6
    assert ctx.motor_phi.k_m == math.sqrt(27e-6 * 1.6 / 4e-3)
    assert ctx.motor_phi.J_m == 27e-6
    assert ctx.motor_r.tau_m == MotorParams().tau_m
    assert JointMotor(i=0.05).with_tau_e(10e-3) == ctx.motor_r


def test_context_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Context().Ts = 0.02  # type: ignore[misc]


# ---------------------------------------------------------------------------------------------------
# the feature table
# ---------------------------------------------------------------------------------------------------


def test_feature_table_covers_every_feature_with_the_defaults():
    covered = set()
    for kind, cls in PATH_KINDS.items():
        ctx = Context() if kind == "circle" else Context(path=cls())
        features = ctx.features()
        assert tuple(features) == feature_names(kind)
        for name, value in features.items():
            row = feature_info(name, kind)
            if name == "path.kind":  # one row; its default is the default context's kind
                assert row.default == "circle"
                covered.add(name)
                continue
            assert row.default == value, name
            assert type(row.default) is type(value), name
            for part in (row.symbol, row.unit, row.valid, row.meaning, row.enters):
                assert part, name
            covered.add(f"{name}@{kind}" if name.startswith("path.") and name != "path.kind" else name)
    assert covered == set(FEATURES)


def test_feature_names_are_dotted_and_replace_accepts_each():
    ctx = Context()
    names = feature_names()
    for name in ("motor_r.L", "friction_phi.F_v", "path.radius", "delay", "u_max.phi", "theta_hat0.theta3"):
        assert name in names
    for name, value in ctx.features().items():
        if name != "path.kind":
            assert ctx.replace(**{name: value}) == ctx
    assert ctx.with_features({"motor_r.L": 8e-3}).motor_r.L == 8e-3
    assert ctx.replace(**{"path.kind": "figure_eight", "path.width": 0.12}).path == FigureEightPath(width=0.12)


# ---------------------------------------------------------------------------------------------------
# validation: each rule, with the message naming the feature
# ---------------------------------------------------------------------------------------------------

BAD = [
    ({"theta1": -1.0}, "theta1"),
    ({"theta1": 0.0}, "theta1"),
    ({"theta3": 0.0}, "theta3"),
    ({"payload": -0.5}, "payload"),
    ({"motor_r.R": 0.0}, "motor_r.R"),
    ({"motor_phi.L": -4e-3}, "motor_phi.L"),
    ({"motor_r.k_m": 0.0}, "motor_r.k_m"),
    ({"motor_phi.J_m": 0.0}, "motor_phi.J_m"),
    ({"motor_phi.i": 0.0}, "motor_phi.i"),
    ({"motor_r.tau_e": 0.0}, "motor_r.tau_e"),
    ({"motor_phi.tau_m": -1e-3}, "motor_phi.tau_m"),
    ({"Ts": 0.0}, "Ts"),
    ({"Ts": -0.01}, "Ts"),
    ({"Ts": math.inf}, "Ts"),
    ({"n_revolutions": 0.0}, "n_revolutions"),
    ({"friction_r.F_v": -1.0}, "friction_r.F_v"),
    ({"friction_phi.F_c": -1.0}, "friction_phi.F_c"),
    ({"friction_r.v_s": 0.0}, "friction_r.v_s"),
    ({"disturbance_phi.f_d": -1.0}, "disturbance_phi.f_d"),
    ({"disturbance_r.d0": math.nan}, "disturbance_r.d0"),
    ({"sensor_phi.noise_q": -1e-5}, "sensor_phi.noise_q"),
    ({"sensor_r.quantization": -1e-5}, "sensor_r.quantization"),
    ({"u_max.phi": 0.0}, "u_max.phi"),
    ({"theta_hat0.theta2": math.nan}, "theta_hat0.theta2"),
    ({"q_dot0.r": math.inf}, "q_dot0.r"),
    ({"alpha": 0.0}, "alpha"),
    ({"delay": -1}, "delay"),
    ({"delay": 400}, "0..399"),
    ({"delay": 200, "n_revolutions": 1.0}, "0..199"),
    ({"path.direction": 0}, "path.direction"),
    ({"path.direction": 2}, "path.direction"),
    ({"path.radius": 0.0}, "path.radius"),
    ({"path.period": 0.0}, "path.period"),
    ({"path.radius": 0.5}, "leaves the workspace"),  # through the axis (a circle around it is valid)
    ({"path.x_c": 0.25}, "path.x_c=0.25"),
    ({"path.kind": "figure_eight", "path.x_c": 0.0}, "leaves the workspace"),
    ({"path.kind": "lissajous", "path.x_c": 0.25}, "leaves the workspace"),
    ({"dq0.r": -0.8}, "dq0.r"),
    ({"theta3": 0.1}, "theta1 r^2 - 2 theta2 r + theta3"),
    ({"theta2": 12.0}, "theta1 r^2 - 2 theta2 r + theta3"),
    ({"path.kind": "spiral"}, "path.kind"),
    ({"Ts": 1e-6, "n_revolutions": 1e4}, "too long"),
    ({"Ts": 10.0}, "Ts must be in (0, 1] [s], got Ts=10.0"),
    ({"Ts": 0.5}, "at least 8"),
]


@pytest.mark.parametrize(("features", "needle"), BAD, ids=[str(f) for f, _ in BAD])
def test_bad_value_is_refused_naming_the_feature(features, needle):
    with pytest.raises(SosmcError) as e:
        Context().replace(**features)
    assert needle in str(e.value)


BAD_TYPES = [
    ({"delay": 1.5}, "delay"),
    ({"delay": True}, "delay"),
    ({"path.direction": 1.5}, "direction"),
    ({"Ts": "0.01"}, "Ts"),
    ({"motor_r.L": None}, "motor_r.L"),
    ({"u_max.r": "big"}, "u_max.r"),
]


@pytest.mark.parametrize(("features", "needle"), BAD_TYPES, ids=[str(f) for f, _ in BAD_TYPES])
def test_wrong_type_is_a_type_error_naming_the_feature(features, needle):
    with pytest.raises(TypeError, match=needle):
        Context().replace(**features)


def test_inertia_message_names_the_range_and_the_parameters():
    with pytest.raises(SosmcError) as e:
        Context(theta3=0.1)
    msg = str(e.value)
    assert "[0.25, 0.75] m" in msg
    assert "theta3=0.1" in msg
    assert "theta1=15.51" in msg


def test_inertia_is_checked_over_the_paths_range_only():
    # theta1 theta3 < theta2^2: H is singular near r = theta2 / theta1 = 0.32 m, but the path stays at r >= 0.75 m
    far = Context(theta3=1.0, path=CirclePath(x_c=1.0))
    assert far.theta3 == 1.0
    with pytest.raises(SosmcError, match="theta1 r"):
        Context(theta3=1.0)
    with pytest.raises(SosmcError, match="theta2"):  # PlantParams needs H > 0 for every r
        far.to_plant_params()


def test_payload_enters_the_inertia_check():
    # theta3 = 2.0: 15.51 r^2 - 10 r + 2 > 0 for all r (15.51 * 2 > 25); a negative payload is refused anyway,
    # and a payload cannot make the inertia negative (it only adds theta1 r^2 >= 0)
    assert Context(theta3=2.0, payload=30.0).theta1_total == 45.51


def test_unknown_feature_lists_the_valid_groups_and_close_matches():
    with pytest.raises(SosmcError) as e:
        Context().replace(**{"motro_r.L": 1e-3})
    msg = str(e.value)
    assert "'motor_r.L'" in msg
    assert "did you mean" in msg
    assert "friction_phi.*" in msg  # the valid groups are listed, compactly (issue 30)
    assert len(msg) < 600
    with pytest.raises(SosmcError, match="figure_eight"):
        Context().replace(**{"path.width": 0.1})  # a feature of another path kind


def test_derived_feature_and_the_stored_one_it_sets_conflict():
    with pytest.raises(SosmcError, match=r"alpha and theta_hat0\.theta1"):
        Context().replace(alpha=2.0, **{"theta_hat0.theta1": 30.0})
    with pytest.raises(SosmcError, match=r"motor_r\.tau_e and motor_r\.L"):
        Context().replace(**{"motor_r.tau_e": 1e-3, "motor_r.L": 1e-3})


def test_vector_fields_need_the_right_length():
    with pytest.raises(SosmcError, match="u_max"):
        Context(u_max=(250.0,))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="theta_hat0"):
        Context(theta_hat0=15.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="motor_r"):
        Context(motor_r=MotorParams())  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------------------------------

WIDE = ContextSpace(
    {
        "theta1": Uniform(12.0, 20.0),
        "payload": Uniform(0.0, 5.0),
        "motor_r.R": LogUniform(0.8, 3.2),
        "motor_phi.tau_e": LogUniform(1e-3, 1e-2),
        "friction_r.F_v": Uniform(0.0, 20.0),
        "friction_phi.F_c": Uniform(0.0, 2.0),
        "disturbance_r.d1": Uniform(-5.0, 5.0),
        "disturbance_phi.p_d": Uniform(-math.pi, math.pi),
        "sensor_r.noise_q": LogUniform(1e-7, 1e-5),
        "delay": Choice([0, 1, 2]),
        "u_max.r": Uniform(100.0, 300.0),
        "dq0.phi": Uniform(-0.05, 0.05),
        "q_dot0.r": Uniform(-0.1, 0.1),
        "alpha": Uniform(0.4, 2.2),
        "path.radius": Uniform(0.1, 0.3),
        "path.direction": Choice([-1, 1]),
        "path.phase": Uniform(0.0, 2 * math.pi),
        "path.period": Choice([1.5, 2.0, 3.0]),
        "n_revolutions": Choice([1.0, 2.0]),
    }
)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**63 - 1), j=st.integers(0, 3))
def test_json_round_trip_is_exact_for_sampled_contexts(seed, j):
    ctx = WIDE.sample(4, seed)[j]
    back = Context.from_json(ctx.to_json())
    assert back == ctx
    assert back.to_json() == ctx.to_json()
    for name, value in back.features().items():  # bit for bit, and the same type
        assert type(value) is type(ctx.features()[name])
        if isinstance(value, float):
            assert value.hex() == ctx.features()[name].hex(), name
    assert WIDE.contains(back)


@pytest.mark.parametrize("kind", sorted(PATH_KINDS))
def test_json_round_trip_of_each_path_kind(kind):
    ctx = Context().replace(**{"path.kind": kind, "path.x_c": 0.1 + 0.2 + 0.4, "Ts": 0.1 + 0.2 - 0.29})
    d = json.loads(ctx.to_json())
    assert d["context_version"] == CONTEXT_VERSION
    assert d["path.kind"] == kind
    assert Context.from_dict(d) == ctx


def test_from_dict_refuses_unknown_missing_and_versions():
    d = Context().to_dict()
    with pytest.raises(SosmcError, match="unknown context feature 'gravity'"):
        Context.from_dict({**d, "gravity": 9.81})
    missing = {k: v for k, v in d.items() if k != "motor_r.L"}
    with pytest.raises(SosmcError, match=r"misses the features \['motor_r.L'\]"):
        Context.from_dict(missing)
    with pytest.raises(SosmcError, match="context_version"):
        Context.from_dict({**d, "context_version": CONTEXT_VERSION + 1})
    with pytest.raises(SosmcError, match="context_version"):
        Context.from_dict({k: v for k, v in d.items() if k != "context_version"})
    with pytest.raises(SosmcError, match="not a valid context JSON"):
        Context.from_json("{not json")
    with pytest.raises(TypeError):
        Context.from_dict([1, 2])  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------------
# the context space
# ---------------------------------------------------------------------------------------------------


def test_sample_is_reproducible_and_seed_dependent():
    a, b = WIDE.sample(20, 7), WIDE.sample(20, 7)
    assert a == b
    assert WIDE.sample(20, 8) != a
    assert WIDE.sample(5, 7) == a[:5]  # one stream per feature: a shorter draw is a prefix
    assert len({c.theta1 for c in a}) == 20


SUBPROCESS = """
import hashlib, json, sys
from sosmc_gym.sim.context import ContextSpace
space = ContextSpace.from_json(sys.stdin.read())
text = json.dumps([c.to_dict() for c in space.sample(25, 12345)])
print(hashlib.sha256(text.encode()).hexdigest())
"""


def test_sample_is_the_same_in_a_fresh_process():
    text = json.dumps([c.to_dict() for c in WIDE.sample(25, 12345)])
    here = hashlib.sha256(text.encode()).hexdigest()
    out = subprocess.run(
        [sys.executable, "-c", SUBPROCESS], input=WIDE.to_json(), capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == here


def test_adding_a_range_leaves_the_other_features_draws_unchanged():
    one = ContextSpace({"theta1": Uniform(12.0, 20.0)}).sample(10, 3)
    more = ContextSpace(
        {"theta1": Uniform(12.0, 20.0), "motor_r.L": LogUniform(1e-3, 1e-2), "Ts": Choice([0.01, 0.005]),
         "alpha": Uniform(0.5, 2.0)}
    ).sample(10, 3)  # fmt: skip
    assert [c.theta1 for c in one] == [c.theta1 for c in more]
    assert [c.motor_r.L for c in more] != [c.motor_r.L for c in one]


def test_draws_respect_the_ranges_and_the_fixed_features():
    samples = WIDE.sample(50, 1)
    assert all(WIDE.contains(c) for c in samples)
    for c in samples:
        assert 12.0 <= c.theta1 <= 20.0
        assert c.delay in (0, 1, 2)
        assert c.path.direction in (-1, 1)
        assert 0.4 - 1e-12 <= c.alpha <= 2.2 + 1e-12
        assert c.theta3 == 8.85  # not ranged: the base's value
    assert {c.path.direction for c in samples} == {-1, 1}


def test_contains_is_false_outside_one_range_and_names_it():
    ctx = WIDE.sample(1, 0)[0]
    outside = ctx.replace(theta1=25.0)
    assert not WIDE.contains(outside)
    assert WIDE.violations(outside) == ["theta1=25.0 is outside Uniform(lo=12.0, hi=20.0)"]
    fixed_changed = ctx.replace(theta3=9.0)
    assert not WIDE.contains(fixed_changed)
    assert "theta3=9.0 differs" in WIDE.violations(fixed_changed)[0]
    assert not WIDE.contains(ctx.replace(delay=3))
    assert not WIDE.contains(ctx.with_alpha(3.0))
    assert not WIDE.contains(ctx.replace(**{"theta_hat0.theta1": 20.0}))  # no longer alpha * nominal
    assert not WIDE.contains(ctx.replace(**{"path.kind": "figure_eight"}))


def test_fixed_values_are_applied_to_the_base():
    space = ContextSpace({"Ts": 0.005, "theta1": Uniform(14.0, 16.0)})
    assert space.base.Ts == 0.005
    assert all(c.Ts == 0.005 for c in space.sample(3, 0))
    assert not space.contains(Context())  # Ts differs from the fixed one


def test_invalid_draws_raise_rather_than_resample():
    space = ContextSpace({"delay": Choice([0, 150]), "n_revolutions": Choice([0.5, 2.0])})
    with pytest.raises(SosmcError, match="does not resample"):
        space.sample(50, 0)
    assert space.contains(Context(delay=150))  # the box holds invalid combinations, the space is not resampled


def test_space_refuses_bad_ranges():
    with pytest.raises(SosmcError, match="delay takes int"):
        ContextSpace({"delay": Uniform(0.0, 2.0)})
    with pytest.raises(TypeError, match="delay"):
        ContextSpace({"delay": Choice([0.0, 0.5])})  # whole floats are ints (issue 30), 0.5 is not
    with pytest.raises(SosmcError, match="unknown context feature 'theta4'"):
        ContextSpace({"theta4": Uniform(0.0, 1.0)})
    with pytest.raises(SosmcError, match=r"path\.kind can only be fixed"):
        ContextSpace({"path.kind": Choice(["circle", "figure_eight"])})
    with pytest.raises(SosmcError, match=r"alpha and theta_hat0\.theta1"):
        ContextSpace({"alpha": Uniform(0.5, 2.0), "theta_hat0.theta1": Uniform(10.0, 20.0)})
    with pytest.raises(SosmcError, match="lo < hi"):
        Uniform(1.0, 1.0)
    with pytest.raises(SosmcError, match=r"LogUniform\.lo"):
        LogUniform(0.0, 1.0)
    with pytest.raises(SosmcError, match="at least one"):
        Choice([])
    with pytest.raises(SosmcError, match="distinct"):
        Choice([1, 1])
    with pytest.raises(SosmcError, match="n and seed"):
        WIDE.sample(1, -1)
    with pytest.raises(TypeError, match="seed"):
        WIDE.sample(1, 1.5)  # type: ignore[arg-type]


def test_space_json_round_trip():
    back = ContextSpace.from_json(WIDE.to_json())
    assert back == WIDE
    assert back.sample(5, 9) == WIDE.sample(5, 9)
    d = WIDE.to_dict()
    with pytest.raises(SosmcError, match="exactly the keys"):
        ContextSpace.from_dict({**d, "extra": 1})
    with pytest.raises(SosmcError, match="range of 'theta1'"):
        ContextSpace.from_dict({**d, "ranges": {"theta1": {"type": "normal", "lo": 1, "hi": 2}}})
    with pytest.raises(SosmcError, match="context_space_version"):
        ContextSpace.from_dict({**d, "context_space_version": 99})


def test_derived_features_table_names_what_they_set():
    assert set(DERIVED_FEATURES) == {"alpha", "motor_r.tau_e", "motor_r.tau_m", "motor_phi.tau_e", "motor_phi.tau_m"}
    assert DERIVED_FEATURES["alpha"].sets("theta_hat0.theta2")
    assert DERIVED_FEATURES["motor_r.tau_e"].sets("motor_r.L")
    assert not DERIVED_FEATURES["motor_r.tau_e"].sets("motor_phi.L")
