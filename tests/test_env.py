"""RTRobotEnv: Gymnasium contract, determinism, pickling, bad input, divergence, metric."""

import contextlib
import copy
import io
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sosmc_gym as sg
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.metrics import metric_window
from sosmc_gym.sim.trajectories import MAX_EPISODE_STEPS


def test_gymnasium_check_env_without_warnings():
    env = gym.make("RTRobot-v0")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in rec] == []


def test_sb3_check_env_without_warnings():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        sb3_checker.check_env(sg.RTRobotEnv(), warn=True)
    assert [str(w.message) for w in rec] == []


def test_registered_ids_and_fresh_interpreter():
    env = gym.make("RTRobotRigid-v0")
    assert env.unwrapped.plant.rigid
    code = "import gymnasium as gym; e = gym.make('sosmc_gym:RTRobot-v0'); print(type(e.unwrapped).__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "RTRobotEnv"


def test_spaces_and_layout():
    env = sg.RTRobotEnv()
    assert env.action_space.shape == (2,)
    assert env.observation_space.shape == (14,)
    assert env.observation_space.dtype == np.float32
    assert len(env.obs_names) == 14
    obs, info = env.reset()
    # q(0) = q_d(0), q_dot(0) = 0
    np.testing.assert_allclose(obs[0:2], obs[4:6])
    np.testing.assert_array_equal(obs[2:4], 0.0)
    assert obs[4] == pytest.approx(0.75)
    assert info["t"] == 0.0
    # the motor states are not observed, but are in info
    np.testing.assert_array_equal(info["f"], 0.0)


def test_truncates_after_two_revolutions_and_reports_the_metric():
    env = gym.make("RTRobot-v0")
    ctrl = sg.AdaptiveSOSMC(gamma=100)
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, reward, term, trunc, info = env.step(ctrl.act(obs))
        n += 1
        assert isinstance(reward, float)
        assert type(term) is bool
        if term or trunc:
            break
    assert n == 400
    assert trunc
    assert not term
    res = env.unwrapped.result()
    err = res.series["err"]
    assert metric_window(400, 200) == (200, 400)
    assert info["rms_r"] == pytest.approx(np.sqrt(np.mean(err[200:400, 0] ** 2)), rel=1e-15)
    assert info["rms_phi"] == pytest.approx(np.sqrt(np.mean(err[200:400, 1] ** 2)), rel=1e-15)
    # the phi error is the angular error scaled by r_d
    s = res.series
    np.testing.assert_allclose(err[:, 1], s["q_d"][:, 0] * (s["q_d"][:, 1] - s["q"][:, 1]))
    assert s["t"][-1] == pytest.approx(4.0)
    assert s["u"].shape == (400, 2)


def test_reward_is_sum_of_terms_and_tracks_the_metric():
    env = sg.RTRobotEnv(control_cost_weight=0.3, reward_clip=50.0, reward="quadratic")  # (the log one: test_reward)
    obs, _ = env.reset()
    ctrl = sg.Kelly()
    total = 0.0
    for _ in range(30):
        obs, reward, _, _, info = env.step(ctrl.act(obs))
        assert reward == pytest.approx(info["reward/tracking"] + info["reward/control"] + info["reward/divergence"])
        raw = info["reward/tracking_r"] + info["reward/tracking_phi"]
        assert info["reward/tracking"] == pytest.approx(max(raw, -50.0))
        e = info["qbar"]
        assert -raw == pytest.approx((e[0] ** 2 + (info["q_d"][0] * e[1]) ** 2) / 1e-8, rel=1e-9)
        total += reward
    assert total < 0


def test_same_seed_same_rollout_with_noise():
    def rollout(seed):
        env = sg.RTRobotEnv(noise_std=(1e-5, 1e-5, 1e-3, 1e-3), quantization=(1e-6, 1e-6))
        ctrl = sg.AdaptiveSOSMC()
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(100):
            obs, *_ = env.step(ctrl.act(obs))
            out.append(obs)
        return np.array(out)

    a, b, c = rollout(3), rollout(3), rollout(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_quantization_of_the_measurement():
    env = sg.RTRobotEnv(quantization=(1e-3, 1e-3))
    obs, _ = env.reset()
    obs, *_ = env.step(np.array([0.1, 0.1], dtype=np.float32))
    q = obs[0:2].astype(np.float64)
    np.testing.assert_allclose(np.round(q / 1e-3) * 1e-3, q, atol=1e-7)


def test_pickle_round_trip_mid_episode():
    env = sg.RTRobotEnv()
    env.reset(seed=1)
    a = np.array([0.05, 0.1], dtype=np.float32)
    for _ in range(10):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_deepcopy_mid_episode_with_noise():
    env = sg.RTRobotEnv(noise_std=(1e-4, 1e-4, 1e-3, 1e-3))
    env.reset(seed=2)
    a = np.array([0.05, 0.1], dtype=np.float32)
    for _ in range(10):
        env.step(a)
    clone = copy.deepcopy(env)
    for _ in range(10):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


_ROLLOUT = """
import hashlib, numpy as np, sosmc_gym as sg
env = sg.RTRobotEnv(noise_std=(1e-4, 1e-4, 1e-3, 1e-3), quantization=(1e-6, 1e-6))
ctrl = sg.AdaptiveSOSMC()
obs, _ = env.reset(seed=5)
h = hashlib.sha256(obs.tobytes())
for _ in range(60):
    obs, reward, *_ = env.step(ctrl.act(obs))
    h.update(obs.tobytes())
    h.update(np.float64(reward).tobytes())
print(h.hexdigest())
"""


def test_same_seed_same_rollout_across_processes():
    runs = [subprocess.run([sys.executable, "-c", _ROLLOUT], capture_output=True, text=True, check=True) for _ in "ab"]
    namespace = {}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(_ROLLOUT, namespace)  # and in this process
    assert runs[0].stdout == runs[1].stdout == out.getvalue()


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan, 0.0]), "finite"),
        (np.array([0.0, np.inf]), "finite"),
        (np.zeros(3), "shape"),
        (np.zeros((1, 2)), "shape"),
        ([float("nan"), 0.0], "finite"),
        (np.array([np.nan, 0.0], dtype=np.float16), "finite"),
        (np.array([np.inf, 0.0], dtype=np.longdouble), "finite"),
        ([[0.0], [0.0, 1.0]], r"shape \(2,\)"),
        (0.5, r"must have shape \(2,\), got shape \(\)"),
    ],
)
def test_bad_actions(action, match):
    env = sg.RTRobotEnv()
    env.reset()
    with pytest.raises(ValueError, match=match):
        env.step(action)


@pytest.mark.parametrize(
    "action",
    [np.array(["a", "b"]), np.array([1 + 0j, 0]), np.array([True, False]), np.array([0.1, None], dtype=object)],
    ids=["str", "complex", "bool", "object"],
)
def test_non_real_actions_raise_type_error(action):
    env = sg.RTRobotEnv()
    env.reset()
    with pytest.raises(TypeError, match=f"action must be numeric.*got dtype {action.dtype}"):
        env.step(action)


@pytest.mark.parametrize("dtype", ["float16", ">f8", "<f8", ">f4", "longdouble", "int64", "int8", "uint8"])
def test_actions_of_any_real_dtype_act_as_float64(dtype):
    """float16, big-endian and longdouble actions once raised a numba TypingError; ints worked already."""
    values = np.array([1, -1]) if np.dtype(dtype).kind in "iu" else np.array([0.5, -0.25])
    if np.dtype(dtype).kind == "u":
        values = np.array([1, 0])
    env, ref = sg.RTRobotEnv(), sg.RTRobotEnv()
    env.reset(seed=0)
    ref.reset(seed=0)
    for _ in range(3):
        o1, r1, *_ = env.step(values.astype(dtype))
        o2, r2, *_ = ref.step(values.astype(np.float64))
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_huge_longdouble_action_is_a_saturated_action():
    if np.finfo(np.longdouble).max <= np.finfo(np.float64).max:
        pytest.skip("longdouble is float64 on this platform")
    env, ref = sg.RTRobotEnv(), sg.RTRobotEnv()
    env.reset()
    ref.reset()
    o1, *_ = env.step(np.array([np.longdouble("1e400"), 0], dtype=np.longdouble))
    o2, *_ = ref.step(np.array([1.0, 0.0]))
    np.testing.assert_array_equal(o1, o2)


def test_non_contiguous_and_read_only_actions():
    env, ref = sg.RTRobotEnv(), sg.RTRobotEnv()
    env.reset()
    ref.reset()
    strided = np.array([0.3, 9.0, -0.2, 9.0])[::2]
    frozen = np.array([0.3, -0.2])
    frozen.flags.writeable = False
    for a in (strided, frozen):
        np.testing.assert_array_equal(env.step(a)[0], ref.step(np.array([0.3, -0.2]))[0])


def _twins(**kwargs):
    kw = {"noise_std": (1e-4, 1e-4, 1e-3, 1e-3), **kwargs}
    a, b = sg.RTRobotEnv(**kw), sg.RTRobotEnv(**kw)
    a.reset(seed=7)
    b.reset(seed=7)
    act = np.array([0.05, -0.02])
    for _ in range(3):
        a.step(act)
        b.step(act)
    return a, b


def _assert_same_future(a, b, n=5):
    act = np.array([0.1, 0.05])
    for _ in range(n):
        oa, ra, ta, ua, ia = a.step(act)
        ob, rb, tb, ub, ib = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        assert (ra, ta, ua, ia["t"]) == (rb, tb, ub, ib["t"])
    assert a.plant == b.plant


@pytest.mark.parametrize("action", [np.array([np.nan, 0.0]), np.array([0.0, np.inf], dtype=np.float32)])
def test_rejected_step_consumes_no_noise_draw(action):
    """A NaN action was rejected only after the noise draw: the env then differed from its twin."""
    env, twin = _twins()
    with pytest.raises(ValueError, match="finite"):
        env.step(action)
    _assert_same_future(env, twin)


@pytest.mark.parametrize(
    ("seed", "options", "error"),
    [
        (None, {"plant": sg.PlantParams(theta1=20.0), "q0": (np.nan, 0.0)}, ValueError),
        (None, {"plant": sg.PlantParams(theta1=20.0), "q_dot0": "fast"}, TypeError),
        (3, {"q0": (0.7,)}, ValueError),
        (-1, None, ValueError),
        (1.5, None, TypeError),
        (3, [1, 2], TypeError),
        (3, {"plant": "nominal"}, ValueError),
        (3, {"alpha": 2, 7: 1}, ValueError),
    ],
)
def test_rejected_reset_changes_nothing(seed, options, error):
    """The plant option was committed before q0 was checked, and the generator reseeded before either."""
    env, twin = _twins()
    with pytest.raises(error):
        env.reset(seed=seed, options=options)
    _assert_same_future(env, twin)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"seed": 1.5}, r"seed must be None or an int >= 0, got 1\.5 of type float"),
        ({"seed": "1"}, "seed must be None or an int"),
        ({"seed": True}, "seed must be None or an int"),
        ({"options": [1, 2]}, "options must be a dict or None, got list"),
        ({"options": "q0"}, "options must be a dict or None, got str"),
    ],
)
def test_reset_argument_types(kwargs, match):
    with pytest.raises(TypeError, match=match):
        sg.RTRobotEnv().reset(**kwargs)


def test_numpy_int_seed_is_an_int_seed():
    a = sg.RTRobotEnv(noise_std=(1e-3, 1e-3, 1e-3, 1e-3))
    b = sg.RTRobotEnv(noise_std=(1e-3, 1e-3, 1e-3, 1e-3))
    np.testing.assert_array_equal(a.reset(seed=np.int64(5))[0], b.reset(seed=5)[0])
    with pytest.raises(ValueError, match="seed must be None or an int >= 0, got seed=-1"):
        a.reset(seed=-1)


def test_step_before_reset():
    with pytest.raises(ValueError, match=r"reset\(\) before step\(\)"):
        sg.RTRobotEnv().step(np.zeros(2, dtype=np.float32))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"Ts": 0.0}, "Ts"),
        ({"n_revolutions": 1e-9}, "at least one sample"),
        ({"u_max": (0.0, 10.0)}, r"u_max\[0\]"),
        ({"noise_std": (-1, 0, 0, 0)}, "noise_std"),
        ({"trajectory": "spiral"}, "Available"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"plant": "nominal"}, "PlantParams"),
        ({"rtol": float("nan")}, "rtol"),
        ({"noise_std": (0, 0, 0)}, "noise_std"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sg.RTRobotEnv(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"Ts": "0.01"}, ["Ts", "'0.01'", "str", "[s]"]),
        ({"n_revolutions": "2"}, ["n_revolutions", "'2'", "revolutions"]),
        ({"rtol": None}, ["rtol", "None"]),
        ({"reward_clip": "1"}, ["reward_clip", "'1'"]),
        ({"control_cost_weight": [0.1]}, ["control_cost_weight", "list"]),
        ({"Ts": True}, ["Ts", "bool"]),
        ({"noise_std": ("0", "0", "0", "0")}, ["noise_std", "real number", "m, rad, m/s, rad/s"]),
        ({"quantization": (1j, 0)}, ["quantization", "complex"]),
        ({"rigid": "no"}, ["rigid must be a bool", "'no'"]),
        ({"rigid": 1}, ["rigid must be a bool", "int"]),
        ({"render_mode": 1}, ["render_mode", "str"]),
        ({"trajectory": 3}, ["trajectory"]),
    ],
)
def test_constructor_argument_types(kwargs, words):
    """``Ts="0.01"`` gave "'>' not supported ..." and ``rigid="no"`` meant rigid=True."""
    with pytest.raises((TypeError, ValueError)) as exc:
        sg.RTRobotEnv(**kwargs)
    assert all(w in str(exc.value) for w in words), str(exc.value)
    if "trajectory" not in kwargs:
        assert exc.type is TypeError


@pytest.mark.parametrize("scale", [1e-200, 1e-160, 1e300])
def test_reward_length_scale_keeps_the_reward_finite(scale):
    """1e-200 raised ZeroDivisionError, 1e-160 gave inf (NaN at zero error) rewards, 1e300 OverflowError."""
    with pytest.raises(SosmcError, match=r"reward_length_scale must keep 1/l\^2 a finite float64"):
        sg.RTRobotEnv(reward_length_scale=scale)
    env = sg.RTRobotEnv(reward_length_scale=1e-150)
    env.reset()
    assert np.isfinite(env.step(np.zeros(2))[1])


def test_rigid_accepts_numpy_bool():
    assert sg.RTRobotEnv(rigid=np.bool_(True)).plant.rigid is True
    assert sg.RTRobotEnv(rigid=False).plant.rigid is False


@pytest.mark.parametrize(
    "kwargs",
    [{"n_revolutions": 1e12}, {"n_revolutions": 1e308}, {"Ts": 1e-300}, {"Ts": 5e-324}, {"n_revolutions": 5001}],
)
def test_episode_length_is_capped(kwargs):
    """n_revolutions=1e7 grew to 24 GB and was killed, 1e12 raised MemoryError, 1e308 OverflowError."""
    with pytest.raises(SosmcError, match=r"too long.*more than MAX_EPISODE_STEPS=1000000") as exc:
        sg.RTRobotEnv(**kwargs)
    assert next(iter(kwargs)) in str(exc.value)


def test_the_cap_itself_is_accepted():
    assert MAX_EPISODE_STEPS == 10**6
    env = sg.RTRobotEnv(n_revolutions=MAX_EPISODE_STEPS / 200)
    assert env.n_steps == MAX_EPISODE_STEPS
    with pytest.raises(SosmcError, match="MAX_EPISODE_STEPS"):
        env.trajectory.reference_table(0.01, MAX_EPISODE_STEPS + 1)


def test_unknown_reset_option():
    with pytest.raises(ValueError, match="Unknown reset options"):
        sg.RTRobotEnv().reset(options={"alpha": 2})


def test_reset_options_override_the_plant_and_start():
    env = sg.RTRobotEnv()
    obs, _ = env.reset(options={"plant": sg.PlantParams(theta1=20.0), "q0": (0.7, 0.01)})
    assert env.plant.theta1 == 20.0
    assert obs[0] == pytest.approx(0.7)
    assert obs[10] == pytest.approx(0.05, abs=1e-7)


def test_diverging_run_ends_cleanly():
    env = sg.RTRobotEnv()
    res = sg.evaluate(sg.AdaptiveSOSMC(gamma=0, alpha=0.3), env=env)
    assert res.diverged
    assert res.rms_r is None
    assert res.rms_phi is None
    assert 0 < res.divergence_time < 4.0
    assert res.reason
    # the last observation and reward of that episode are finite
    env2 = sg.RTRobotEnv()
    ctrl = sg.AdaptiveSOSMC(gamma=0, alpha=0.3)
    obs, _ = env2.reset()
    while True:
        obs, reward, term, trunc, info = env2.step(ctrl.act(obs))
        assert np.all(np.isfinite(obs))
        assert np.isfinite(reward)
        if term or trunc:
            break
    assert term
    assert info["diverged"]
    assert info["rms_r"] is None
    assert info["divergence_time"] == pytest.approx(res.divergence_time)


def test_huge_commands_never_give_nan():
    env = sg.RTRobotEnv(u_max=(1e12, 1e12))
    obs, _ = env.reset()
    for _ in range(400):
        obs, reward, term, trunc, _ = env.step(np.array([1.0, -1.0], dtype=np.float32))
        assert np.all(np.isfinite(obs))
        assert np.isfinite(reward)
        if term or trunc:
            break
    assert term


def test_step_after_end_warns_once():
    env = sg.RTRobotEnv(n_revolutions=0.05)
    env.reset()
    a = np.zeros(2, dtype=np.float32)
    for _ in range(env.n_steps):
        env.step(a)
    with pytest.warns(UserWarning, match="after the episode ended"):
        env.step(a)


def test_actuator_limit_clips():
    env = sg.RTRobotEnv(u_max=(10.0, 20.0))
    env.reset()
    _, _, _, _, info = env.step(np.array([3.0, -5.0], dtype=np.float32))
    np.testing.assert_array_equal(info["u"], [10.0, -20.0])


def test_rigid_variant_delivers_u():
    env = sg.RTRobotEnv(rigid=True)
    env.reset()
    _, _, _, _, info = env.step(np.array([0.2, -0.1], dtype=np.float32))
    np.testing.assert_allclose(info["f"], info["u"])


def test_evaluate_matches_env_info_and_accepts_callables():
    ctrl = sg.AdaptiveSOSMC(gamma=10)
    res = sg.evaluate(ctrl)
    res2 = sg.evaluate(sg.AdaptiveSOSMC(gamma=10).act)  # a plain callable obs -> action
    assert res.rms_r == res2.rms_r
    with pytest.raises(TypeError, match="together with env"):
        sg.evaluate(ctrl, env=sg.RTRobotEnv(), Ts=0.01)
