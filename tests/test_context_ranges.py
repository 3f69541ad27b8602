"""Issue 30: every context feature has a physical range, degenerate tasks are refused in one line, and the
contexts the package ships (suite 1.0, suite 2.0, the atlas, the reproduction, the tuning draws) still validate.

Also: both-joint names (``motor.tau_e``), short "did you mean" messages, integral floats for int features,
canonical paths (a clockwise circle written as a Lissajous is the clockwise circle), clean errors for huge
JSON integers, deep JSON, a custom path of the wrong shape, and a bounded ``ContextSpace.sample``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import (
    BOUNDS,
    FEATURES,
    MAX_SAMPLES,
    MIN_SAMPLES_PER_REVOLUTION,
    Choice,
    CirclePath,
    Context,
    ContextSpace,
    CustomPath,
    LissajousPath,
    bound_of,
    canonical_path,
    feature_names,
    path_spec,
    read_context_file,
)
from sosmc_gym.sim.trajectories import Lissajous

# ----------------------------------------------------------------------------------------------------------
# every shipped context validates (CRITICAL: the ranges must not refuse a task of the benchmark)
# ----------------------------------------------------------------------------------------------------------


def _shipped_contexts() -> dict[str, list[Context]]:
    from sosmc_gym.bench.atlas import Axis, default_base
    from sosmc_gym.bench.atlas.run import grid_contexts
    from sosmc_gym.bench.reproduce import DEFAULT_REVOLUTIONS
    from sosmc_gym.bench.reproduce.experiments import GRIDS, PAPER_CONTEXT, plan
    from sosmc_gym.bench.scenarios import SCENARIOS, expand
    from sosmc_gym.bench.suite2.sets import SETS, TRAIN_SPACE, sample_train
    from sosmc_gym.commands.atlas import DEFAULTS

    out: dict[str, list[Context]] = {
        "defaults": [Context(), *ContextSpace({}).sample(1, 0), PAPER_CONTEXT],
        "suite 1.0": [s.context for sc in SCENARIOS.values() for s in expand(sc)],
        "train space": TRAIN_SPACE.sample(64, 0),
        "tuning draws (tune --draws 128 --seed 0)": sample_train(128, 0),
    }
    for name, draw_set in SETS.items():
        out[f"suite 2.0 set {name}"] = [d.context for d in draw_set.draws]
    for name, grid in GRIDS.items():
        runs = plan(grid, DEFAULT_REVOLUTIONS)
        out[f"reproduce grid {name}"] = [spec.context() for specs in runs.values() for spec in specs]
    base = default_base()
    axes = [Axis(f, lo, hi, 8, scale).bind(base) for f, lo, hi, scale in DEFAULTS.values()]
    out["atlas default map"] = grid_contexts(base, axes[0], axes[1], axes[0].values(), axes[1].values())
    # the atlas examples of `sosmc-gym atlas --help`
    examples = [(("payload", 0.0, 20.0, "linear"), ("path.period", 1.0, 4.0, "linear")),
                (("friction.F_v", 0.0, 40.0, "linear"), ("delay", 0.0, 2.0, "linear"))]  # fmt: skip
    for ex in examples:
        x, y = (Axis(f, lo, hi, 5, scale).bind(base) for f, lo, hi, scale in ex)
        out[f"atlas {x.feature} x {y.feature}"] = grid_contexts(base, x, y, x.values(), y.values())
    return out


def test_every_shipped_context_validates_and_is_scored():
    shipped = _shipped_contexts()
    assert sum(len(v) for v in shipped.values()) > 500
    for where, contexts in shipped.items():
        assert contexts, where
        for ctx in contexts:
            rebuilt = Context.from_dict(ctx.to_dict())  # every feature passes its range again
            assert rebuilt == ctx, where
            ctx.check_scored()


# ----------------------------------------------------------------------------------------------------------
# the ranges
# ----------------------------------------------------------------------------------------------------------

DEGENERATE = [
    ({"path.phase": 1e300}, "phase", "[-1000, 1000]"),  # the circle became a point: "perfect" scores
    ({"u_max.phi": 1e300}, "u_max.phi", "[0.001, 1e+12]"),  # the actuator limit silently off
    ({"path.radius": 1e-300}, "radius", "[0.001, 100]"),  # a zero-size path
    ({"path.kind": "lissajous", "path.a_x": 0.0, "path.a_y": 0.0}, "point", "0.001 m"),
    ({"path.kind": "lissajous", "path.a_y": 0.0, "path.w_x": 0.0}, "point", "0.001 m"),  # x does not move
    ({"Ts": 1.0}, "Ts=1.0", "at least 8"),  # two samples per revolution
    ({"Ts": 0.25, "path.period": 0.5}, "Ts=0.25", "at least 8"),
    ({"path.kind": "lissajous", "path.w_x": 1000.0}, "path.w_x", "<= 2 pi / (8 Ts)"),
    ({"path.kind": "figure_eight", "Ts": 0.2}, "figure eight", "16 Ts"),
    ({"path.x_c": 1e154}, "x_c", "[-100, 100]"),  # overflowed in _check_workspace
    ({"path.kind": "lissajous", "path.w_x": 1e154}, "w_x", "[-100000, 100000]"),
    ({"theta1": 1e300}, "theta1", "[0.01, 10000]"),
    ({"motor_r.tau_e": 1e300}, "tau_e", "[1e-06, 10]"),
    ({"motor.L": 1e-300}, "L", "[1e-06, 10]"),
    ({"sensor_r.quantization": 1e-300}, "quantization", "0 or in [1e-09, 1]"),
    ({"disturbance_phi.f_d": 1e6}, "f_d", "[0, 1000]"),
    ({"alpha": 1e-300}, "alpha", "[0.001, 1000]"),
    ({"dq0.phi": -1e300}, "dq0.phi", "[-1, 1]"),
    ({"dq0.r": 0.5}, "dq0.r", "[-0.25, 0.25]"),  # beyond the divergence limit: diverged at reset
]


@pytest.mark.parametrize(("features", "name", "allowed"), DEGENERATE, ids=[str(f) for f, _, _ in DEGENERATE])
def test_degenerate_contexts_get_one_line_naming_the_feature_value_and_range(features, name, allowed):
    with pytest.raises(SosmcError) as e:
        Context().replace(**features)
    msg = str(e.value)
    assert "\n" not in msg
    assert name in msg
    assert allowed in msg


def test_n_revolutions_below_one_is_not_scored():
    short = Context(n_revolutions=0.5)  # the API takes it (smoke tests, short rollouts) ...
    assert short.window_steps == short.n_steps  # ... but its "last revolution" is the whole episode
    with pytest.raises(SosmcError, match=r"n_revolutions=0\.5 is shorter than one revolution"):
        short.check_scored()
    Context(n_revolutions=1.0).check_scored()


def test_a_context_file_shorter_than_one_revolution_is_refused(tmp_path):
    f = tmp_path / "short.json"
    f.write_text(Context(n_revolutions=0.5).to_json(), encoding="utf-8")
    with pytest.raises(SosmcError, match=r"short\.json.*n_revolutions=0\.5 is shorter than one revolution"):
        read_context_file(f)


def test_the_leaderboard_api_ranks_no_task_shorter_than_one_revolution():
    """``run_leaderboard`` refuses a scenario built on the API whose episode has no full revolution (plain or as the
    base of a randomized scenario), before any episode runs; one revolution is ranked."""
    from sosmc_gym.bench.leaderboard import run_leaderboard
    from sosmc_gym.bench.scenarios import RandomizedScenario, Scenario

    half = Scenario("half turn", "half a revolution", Context(n_revolutions=0.5))
    for entry in (half, RandomizedScenario("draws", "draws of a half turn", n_draws=1, base=half)):
        with pytest.raises(SosmcError, match=r"scenario '(half turn|draws)'.*shorter than one revolution"):
            run_leaderboard([], scenarios=[entry], progress=False)


def test_every_float_feature_has_a_finite_range_bar_the_episode_length():
    ctx_kinds = {kind: Context().replace(**{"path.kind": kind}) for kind in ("circle", "figure_eight", "lissajous")}
    for kind, ctx in ctx_kinds.items():
        for name, value in ctx.features().items():
            if not isinstance(value, float):
                continue
            b = bound_of(name)
            assert b is not None, name
            assert b.ok(value), (name, value)  # the defaults are inside
            assert math.isfinite(b.lo)
            assert math.isfinite(b.hi) or name == "n_revolutions", name  # bounded by MAX_EPISODE_STEPS instead
            assert FEATURES[f"{name}@{kind}" if name.startswith("path.") else name].valid.startswith(b.text())
            for bad in (math.nextafter(b.lo, -math.inf), math.nextafter(b.hi, math.inf)):
                if (b.zero and bad == 0.0) or not math.isfinite(bad):
                    continue
                with pytest.raises(SosmcError, match=name.rpartition(".")[2]):
                    ctx.replace(**{name: bad})


def test_every_bound_is_used():
    used = {bound_of(n) is not None and n for kind in ("circle", "figure_eight", "lissajous")
            for n in feature_names(kind)}  # fmt: skip
    keys = set()
    for n in used - {False}:
        head, _, tail = n.partition(".")
        keys.add(next((k for k in BOUNDS if k in (n, head, f"{head.rpartition('_')[0]}.{tail}")), n))
    assert set(BOUNDS) - keys <= {"motor.tau_e", "motor.tau_m", "alpha"}  # the derived features


# ----------------------------------------------------------------------------------------------------------
# names: both joints, suggestions
# ----------------------------------------------------------------------------------------------------------


def test_both_joint_names_set_both_joints():
    ctx = Context().replace(**{"motor.tau_e": 5e-3, "friction.F_v": 2.0, "sensor.noise_q": 1e-5})
    assert ctx.motor_r.tau_e == ctx.motor_phi.tau_e == pytest.approx(5e-3)
    assert ctx.friction_r.F_v == ctx.friction_phi.F_v == 2.0
    assert ctx.sensor_r.noise_q == ctx.sensor_phi.noise_q == 1e-5
    assert ctx == Context().replace(**{"motor_r.tau_e": 5e-3, "motor_phi.tau_e": 5e-3, "friction_r.F_v": 2.0,
                                       "friction_phi.F_v": 2.0, "sensor_r.noise_q": 1e-5,
                                       "sensor_phi.noise_q": 1e-5})  # fmt: skip
    with pytest.raises(SosmcError, match=r"motor\.L and motor_r\.L cannot be given together"):
        Context().replace(**{"motor.L": 1e-3, "motor_r.L": 2e-3})
    assert ContextSpace({"motor.L": 5e-3}).base.motor_phi.L == 5e-3  # a fixed value of a space


def test_unknown_name_is_short_and_suggests():
    with pytest.raises(SosmcError) as e:
        Context().replace(tau_e=1e-3)
    msg = str(e.value)
    assert "did you mean 'motor.tau_e' (both joints), 'motor_r.tau_e' or 'motor_phi.tau_e'?" in msg
    assert len(msg) < 600  # not the 54 names (1.5 kB)
    assert "\n" not in msg
    with pytest.raises(SosmcError, match=r"a both-joint name.*motor_r\.tau_e and motor_phi\.tau_e"):
        ContextSpace({"motor.tau_e": Choice((1e-3, 2e-3))})  # a range needs one feature


# ----------------------------------------------------------------------------------------------------------
# int features, the format version
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [-1, -1.0, np.int64(-1), np.float64(-1.0), np.float32(-1.0)])
def test_direction_takes_whole_numbers(value):
    ctx = Context().replace(**{"path.direction": value})
    assert ctx.path.direction == -1
    assert type(ctx.path.direction) is int
    assert Context.from_json(ctx.to_json().replace('"path.direction": -1', '"path.direction": -1.0')) == ctx


@pytest.mark.parametrize("value", [-0.5, 1.5, math.nan, math.inf, True, "-1"])
def test_direction_refuses_other_values(value):
    with pytest.raises((SosmcError, TypeError), match="direction"):
        Context().replace(**{"path.direction": value})


def test_delay_takes_whole_numbers():
    assert Context().replace(delay=2.0).delay == 2
    assert type(Context().replace(delay=np.float64(3.0)).delay) is int
    with pytest.raises(TypeError, match="delay must be an int"):
        Context().replace(delay=1.5)
    assert ContextSpace({"delay": Choice((0.0, 1.0))}).ranges["delay"] == Choice((0, 1))


@pytest.mark.parametrize("version", [True, 1.0, "1", 2, None])
def test_context_version_is_the_json_integer_only(version):
    d = Context().to_dict()
    d["context_version"] = version
    with pytest.raises(SosmcError, match="context_version"):
        Context.from_dict(d)
    d["context_version"] = 1
    assert Context.from_dict(d) == Context()


# ----------------------------------------------------------------------------------------------------------
# canonical paths
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("phase", [0.0, 0.7])
def test_a_clockwise_circle_written_as_a_lissajous_is_the_clockwise_circle(phase):
    cw = Context().replace(**{"path.direction": -1, "path.phase": phase})
    liss = Lissajous(a_y=-0.25, p_x=-phase, p_y=-phase)
    assert path_spec(liss) == CirclePath(direction=-1, phase=phase)
    from_obj = Context.from_env_kwargs(trajectory=liss)
    assert from_obj == cw
    assert from_obj.to_json() == cw.to_json()
    as_kind = Context().replace(**{"path.kind": "lissajous", "path.a_y": -0.25, "path.p_x": -phase,
                                   "path.p_y": -phase})  # fmt: skip
    assert as_kind == cw
    assert hash(as_kind) == hash(cw)
    assert canonical_path(as_kind.path) == cw.path
    space = ContextSpace({"path.direction": Choice((1, -1)), "path.phase": Choice((0.0, 0.7))})
    assert space.contains(from_obj)
    assert space.contains(as_kind)
    # equal reference tables, bit for bit: the canonical form is the same path
    t = np.arange(401) * 0.01
    for a, b in zip(liss.cartesian(t), cw.trajectory().cartesian(t), strict=True):
        np.testing.assert_array_equal(a, b)


def test_other_lissajous_paths_stay_what_they_are():
    ellipse = LissajousPath(a_x=0.2, a_y=0.3)
    assert canonical_path(ellipse) == ellipse
    assert Context(path=ellipse) != Context()
    assert not ContextSpace({}).contains(Context(path=ellipse))


# ----------------------------------------------------------------------------------------------------------
# tracebacks that are now errors
# ----------------------------------------------------------------------------------------------------------


def test_huge_integers_and_deep_json_are_context_errors():
    text = Context().to_json()
    with pytest.raises(SosmcError, match="not a valid context JSON document"):
        Context.from_json(text.replace('"theta1": 15.51', '"theta1": ' + "9" * 5000))
    with pytest.raises(SosmcError, match=r"theta1 must be in \[0.01, 10000\] \[kg\], got theta1=<an integer of"):
        Context.from_json(text.replace('"theta1": 15.51', '"theta1": ' + "9" * 4000))
    with pytest.raises(SosmcError, match="nested too deeply"):
        Context.from_json("[" * 100_000 + "]" * 100_000)


def test_a_custom_path_of_scalars_names_the_expected_shape():
    class Scalars(Lissajous):
        def cartesian(self, t):
            return 0.5, 0.0, 0.0

    with pytest.raises(SosmcError, match=r"cartesian\(t\) must return \(p, p_dot, p_ddot\), each an array of shape"):
        Context(path=CustomPath(Scalars()))


def test_a_huge_custom_path_is_refused_not_overflowed():
    big = CustomPath(Lissajous(x_c=1e200))  # the trajectory object itself takes any finite number
    with pytest.raises(SosmcError, match="R_MAX"):
        Context(path=big)


def test_sample_size_is_bounded():
    with pytest.raises(SosmcError, match=f"more than MAX_SAMPLES={MAX_SAMPLES}"):
        ContextSpace({}).sample(10**12, seed=0)
    assert len(ContextSpace({}).sample(2, seed=0)) == 2


def test_the_minimum_sampling_is_what_the_docs_say():
    period = 2.0
    Context(Ts=period / MIN_SAMPLES_PER_REVOLUTION)  # exactly 8 samples per revolution: valid
    with pytest.raises(SosmcError, match="samples per revolution"):
        Context(Ts=math.nextafter(period / MIN_SAMPLES_PER_REVOLUTION, 1.0))


def test_json_of_every_kind_round_trips_at_the_range_edges():
    for kind in ("circle", "figure_eight", "lissajous"):
        ctx = Context().replace(**{"path.kind": kind, "u_max.r": 1e12, "payload": 1e4, "theta3": 1e4})
        assert Context.from_json(json.loads(json.dumps(ctx.to_json()))) == ctx


def test_a_path_that_overflows_is_refused_not_a_traceback():
    with pytest.raises(SosmcError, match=r"w_x=1e\+160: the path's acceleration a_x w_x\^2 overflows"):
        Lissajous(w_x=1e160)  # w**2 raised OverflowError in cartesian()
    far = Lissajous(x_c=1e308, y_c=1e308)
    with pytest.raises(SosmcError, match="not finite"):
        far.reference_table(0.01, 10)  # was a table of inf and NaN
    with pytest.raises(SosmcError, match="R_MAX"):
        Context(path=CustomPath(far))  # and as a context's custom path, in one line
