"""The native batched env (sosmc_gym.envs.vector_env): equal to N scalar envs, and Gymnasium's vector API."""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

import sosmc_gym
from sosmc_gym import PlantParams, RTRobotEnv
from sosmc_gym.controllers import AdaptiveSOSMC
from sosmc_gym.envs.vector_env import RTRobotVectorEnv

PLANTS = [
    PlantParams(),
    PlantParams(rigid=True),
    PlantParams().with_tau_e(0.01),
    PlantParams(theta1=12.0, theta3=7.0),
    PlantParams().with_tau_m(0.02),
    PlantParams(theta2=4.0, rigid=True),
]


def _same(a, b) -> bool:
    """Values equal to 1e-12 (relative), None in the scalar env <-> NaN in the vector env."""
    if a is None or b is None:
        na = a is None or (isinstance(a, float) and math.isnan(a))
        nb = b is None or (isinstance(b, float) and math.isnan(b))
        return na and nb
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return False
    both_nan = np.isnan(a) & np.isnan(b)
    return bool(np.all(both_nan | np.isclose(a, b, rtol=1e-12, atol=1e-300)))


def _compare_info(sync_info: dict, vec_info: dict, n: int, where: str) -> None:
    for key, value in sync_info.items():
        if key.startswith("_"):
            continue
        assert key in vec_info, f"{where}: key {key!r} missing from the vector info"
        if isinstance(value, dict):  # final_info
            _compare_info(value, vec_info[key], n, f"{where}/{key}")
            continue
        mask = sync_info["_" + key]
        np.testing.assert_array_equal(vec_info["_" + key], mask, err_msg=f"{where}: mask of {key!r}")
        for i in np.flatnonzero(mask):
            assert _same(value[i], vec_info[key][i]), f"{where}: {key}[{i}] {value[i]!r} != {vec_info[key][i]!r}"
    for key in vec_info:
        if not key.startswith("_") and key not in sync_info:
            assert not np.any(vec_info["_" + key]), f"{where}: extra key {key!r} set in the vector info"


@pytest.mark.parametrize(
    ("mode", "noise"),
    [(AutoresetMode.NEXT_STEP, False), (AutoresetMode.NEXT_STEP, True), (AutoresetMode.SAME_STEP, False)],
)
def test_batch_equals_scalar_rollouts(mode: AutoresetMode, noise: bool) -> None:
    """N scalar envs in a SyncVectorEnv and one RTRobotVectorEnv agree to 1e-12 at every step.

    Mixed plants (rigid and with motors, several parameter sets), per-env seeds, rows driven
    by SOSMC (reach the horizon and truncate) and rows driven by random actions (diverge and
    terminate), over several autoresets; with and without measurement noise.
    """
    n = len(PLANTS)
    kw = {"n_revolutions": 0.5}  # 100-step episodes: the metric window starts at k = 0
    if noise:
        kw["noise_std"] = (1e-5, 1e-5, 1e-4, 1e-4)
    sync = SyncVectorEnv([lambda p=p: RTRobotEnv(plant=p, **kw) for p in PLANTS], autoreset_mode=mode)
    vec = RTRobotVectorEnv(num_envs=n, plant=PLANTS, autoreset_mode=mode, **kw)
    ctrl = AdaptiveSOSMC(gamma=100.0)
    random_rows = np.array([False, True, False, True, False, False])
    rng = np.random.default_rng(7)

    o_s, i_s = sync.reset(seed=11)
    o_v, i_v = vec.reset(seed=11)
    np.testing.assert_array_equal(o_v, o_s)
    _compare_info(i_s, i_v, n, "reset")
    start = np.ones(n, dtype=bool)
    n_term = n_trunc = 0
    for t in range(260):
        a = ctrl.predict(o_v, episode_start=start)[0]
        a[random_rows] = rng.uniform(-1.0, 1.0, (int(random_rows.sum()), 2))
        if t % 37 == 0:
            a[0] = 3.0 * rng.standard_normal(2)  # outside [-1, 1]: clipped by both
        o_s, r_s, te_s, tr_s, i_s = sync.step(a.copy())
        o_v, r_v, te_v, tr_v, i_v = vec.step(a.copy())
        where = f"step {t}"
        np.testing.assert_array_equal(o_v, o_s, err_msg=where)
        np.testing.assert_allclose(r_v, r_s, rtol=1e-12, atol=0, err_msg=where)
        np.testing.assert_array_equal(te_v, te_s, err_msg=where)
        np.testing.assert_array_equal(tr_v, tr_s, err_msg=where)
        _compare_info(i_s, i_v, n, where)
        if mode == AutoresetMode.SAME_STEP:
            for i in np.flatnonzero(i_s.get("_final_obs", np.zeros(n, bool))):
                np.testing.assert_array_equal(i_v["final_obs"][i], i_s["final_obs"][i])
            start = te_v | tr_v
        else:
            start = te_v | tr_v  # the next step resets those rows: the controller restarts on it
        n_term += int(te_v.sum())
        n_trunc += int(tr_v.sum())
    assert n_term >= 4, "some rows must diverge"
    assert n_trunc >= 4, "some rows must reach the horizon"


def test_make_vec_returns_the_native_env() -> None:
    for env_id, rigid in (("RTRobot-v0", 0.0), ("RTRobotRigid-v0", 1.0)):
        env = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
        assert isinstance(env, RTRobotVectorEnv)
        assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        np.testing.assert_array_equal(env.plant_array[:, 8], rigid)
        env.close()
    env = gym.make_vec("RTRobot-v0", num_envs=2, vectorization_mode="vector_entry_point", n_revolutions=1.0)
    assert env.n_steps == 200


def test_spaces_and_dtypes() -> None:
    env = RTRobotVectorEnv(num_envs=5)
    assert env.single_observation_space == RTRobotEnv().observation_space
    assert env.single_action_space == RTRobotEnv().action_space
    assert env.observation_space == batch_space(env.single_observation_space, 5)
    assert env.action_space == batch_space(env.single_action_space, 5)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs2, r, te, tr, _ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs2)
    assert r.dtype == np.float64
    assert r.shape == (5,)
    assert te.dtype == np.bool_
    assert tr.dtype == np.bool_
    assert obs2 is not env._obs  # a fresh array each step


def test_next_step_autoreset_contract() -> None:
    """After a terminal step the row's next step is its reset: reset obs, reward 0, flags False."""
    env = RTRobotVectorEnv(num_envs=2, n_revolutions=0.05)  # 10-step episodes
    obs0, _ = env.reset(seed=0)
    a = np.zeros((2, 2), dtype=np.float32)
    a[1] = 1.0  # row 1 diverges eventually; row 0 (u = 0) drifts slowly
    done_at = None
    for t in range(10):
        obs, r, te, tr, info = env.step(a)
        if (te | tr).any():
            done_at = t
            break
    assert done_at is not None
    ended = te | tr
    obs, r, te, tr, info = env.step(np.full((2, 2), 0.7, dtype=np.float32))
    np.testing.assert_array_equal(obs[ended], obs0[ended])
    np.testing.assert_array_equal(r[ended], 0.0)
    assert not te[ended].any()
    assert not tr[ended].any()
    np.testing.assert_array_equal(info["k"][ended], 0)
    assert not info["_reward/tracking"][ended].any()


def test_truncation_at_horizon_and_metric_info() -> None:
    """With SOSMC the benchmark's rows reach k = 400 and report the scalar env's rms_r, rms_phi."""
    n = 3
    env = RTRobotVectorEnv(num_envs=n)
    ctrl = AdaptiveSOSMC(gamma=100.0)
    obs, _ = env.reset(seed=0)
    for k in range(400):
        obs, _, te, tr, info = env.step(ctrl.act(obs))
        assert not te.any()
        assert tr.all() == (k == 399)
    ref = sosmc_gym.evaluate(AdaptiveSOSMC(gamma=100.0))
    np.testing.assert_allclose(info["rms_r"], ref.rms_r, rtol=1e-12)
    np.testing.assert_allclose(info["rms_phi"], ref.rms_phi, rtol=1e-12)
    assert info["_rms_r"].all()
    np.testing.assert_array_equal(info["episode_n_rhs_evals"], ref.n_rhs_evals)


def test_domain_randomization_per_env_plants() -> None:
    """Per-row plants in one batch: each row equals the scalar env with its plant."""
    rng = np.random.default_rng(3)
    plants = [
        PlantParams(theta1=float(rng.uniform(12, 18))).with_tau_e(float(rng.uniform(1e-3, 5e-3))) for _ in range(4)
    ]
    env = RTRobotVectorEnv(num_envs=4, plant=plants)
    np.testing.assert_array_equal(env.plant_array, np.array([p.as_array() for p in plants]))
    ctrl = AdaptiveSOSMC(gamma=10.0)
    obs, _ = env.reset(seed=0)
    for _ in range(400):
        obs, _, _, _, info = env.step(ctrl.act(obs))
    for i, p in enumerate(plants):
        ref = sosmc_gym.evaluate(AdaptiveSOSMC(gamma=10.0), plant=p)
        assert info["rms_r"][i] == pytest.approx(ref.rms_r, rel=1e-12)
    # options["plant"] replaces the plants of the reset rows only
    mask = np.array([True, False, False, True])
    env.reset(options={"plant": PlantParams(rigid=True), "reset_mask": mask})
    np.testing.assert_array_equal(env.plant_array[:, 8], [1.0, 0.0, 0.0, 1.0])
    scalar = RTRobotEnv(plant=PlantParams(rigid=True))
    scalar.reset(seed=0)
    act = np.full((4, 2), 0.05, dtype=np.float32)
    for _ in range(5):  # the new plant is the one simulated
        obs_v = env.step(act)[0]
        obs_s = scalar.step(act[0])[0]
    np.testing.assert_array_equal(obs_v[0], obs_s)
    env.reset(options={"plant": env.plant_array * np.array([1.0] * 8 + [0.0] + [1.0] * 17)})
    np.testing.assert_array_equal(env.plant_array[:, 8], 0.0)


def test_seeding_and_determinism() -> None:
    kw = {"num_envs": 3, "noise_std": (1e-4, 1e-4, 1e-3, 1e-3)}
    a = RTRobotVectorEnv(**kw)
    b = RTRobotVectorEnv(**kw)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=[5, 6, 7])
    np.testing.assert_array_equal(oa, ob)
    assert not np.array_equal(oa[0], oa[1])  # per-row generators
    act = np.zeros((3, 2), dtype=np.float32)
    for _ in range(20):
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    with pytest.raises(ValueError, match="num_envs=3 entries"):
        a.reset(seed=[1, 2])


def test_reset_mask_and_initial_state_options() -> None:
    env = RTRobotVectorEnv(num_envs=3)
    obs0, _ = env.reset(seed=0)
    for _ in range(5):
        env.step(np.full((3, 2), 0.1, dtype=np.float32))
    mask = np.array([False, True, False])
    obs, info = env.reset(options={"reset_mask": mask, "q0": (0.7, 0.1)})
    np.testing.assert_array_equal(info["_k"], mask)
    assert env._k.tolist() == [5, 0, 5]
    assert obs[1, 0] == pytest.approx(0.7)
    assert obs[1, 1] == pytest.approx(0.1)
    assert obs[1, 10] == pytest.approx(obs0[1, 4] - 0.7, abs=1e-7)  # rbar = r_d - r
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
    with pytest.raises(ValueError, match=r"Unknown reset options \['bogus'\]"):
        env.reset(options={"bogus": 1})


def test_bad_input_errors() -> None:
    env = RTRobotVectorEnv(num_envs=2)
    with pytest.raises(ValueError, match="Call reset"):
        env.step(np.zeros((2, 2)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match=r"rows \[1\]"):
        env.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(TypeError, match="numeric"):
        env.step(np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(ValueError, match="num_envs"):
        RTRobotVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="one PlantParams per env"):
        RTRobotVectorEnv(num_envs=3, plant=[PlantParams()] * 2)
    with pytest.raises(ValueError, match="Available: \\['NextStep', 'SameStep'\\]"):
        RTRobotVectorEnv(num_envs=1, autoreset_mode="Disabled")
    with pytest.raises(ValueError, match=r"Ts must be > 0 \[s\], got Ts=-0.01"):
        RTRobotVectorEnv(num_envs=1, Ts=-0.01)
    with pytest.raises(ValueError, match="give either context= or the keywords \\['Ts'\\]"):
        RTRobotVectorEnv(num_envs=1, context=sosmc_gym.Context(), Ts=0.01)
    # a period that is not a whole number of samples is a valid task (SPEC section 7): window floor(P / Ts)
    env = RTRobotVectorEnv(num_envs=1, Ts=0.003)
    assert (env.n_steps, env.steps_per_revolution) == (1333, 666)


def _vec_twins(n: int = 3, **kwargs) -> tuple[RTRobotVectorEnv, RTRobotVectorEnv]:
    kw = {"num_envs": n, "noise_std": (1e-4, 1e-4, 1e-3, 1e-3), **kwargs}
    a, b = RTRobotVectorEnv(**kw), RTRobotVectorEnv(**kw)
    a.reset(seed=11)
    b.reset(seed=11)
    act = np.full((n, 2), 0.03)
    for _ in range(3):
        a.step(act)
        b.step(act)
    return a, b


def _assert_same_future(a: RTRobotVectorEnv, b: RTRobotVectorEnv, steps: int = 4) -> None:
    np.testing.assert_array_equal(a.plant_array, b.plant_array)
    act = np.full((a.num_envs, 2), 0.07)
    for _ in range(steps):
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)


@pytest.mark.parametrize("dtype", ["float16", ">f8", ">f4", "longdouble", "int64", "int16"])
def test_batched_actions_of_any_real_dtype_act_as_float64(dtype: str) -> None:
    """float16, big-endian and longdouble actions raised a numba TypingError in the batched env too."""
    values = np.array([[1, -1], [0, 1]]) if np.dtype(dtype).kind == "i" else np.array([[0.5, -0.25], [0.125, 1.0]])
    env, ref = RTRobotVectorEnv(num_envs=2), RTRobotVectorEnv(num_envs=2)
    env.reset(seed=0)
    ref.reset(seed=0)
    for _ in range(3):
        o1, r1, *_ = env.step(values.astype(dtype))
        o2, r2, *_ = ref.step(values.astype(np.float64))
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


@pytest.mark.parametrize(
    "actions",
    [np.zeros((2, 2), dtype=complex), np.zeros((2, 2), dtype=bool), np.full((2, 2), None, dtype=object)],
    ids=["complex", "bool", "object"],
)
def test_batched_non_real_actions_raise_type_error(actions: np.ndarray) -> None:
    env = RTRobotVectorEnv(num_envs=2)
    env.reset(seed=0)
    with pytest.raises(TypeError, match=f"actions must be numeric.*got dtype {actions.dtype}"):
        env.step(actions)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2\), got shape \(3, 2\)"):
        env.step(np.zeros((3, 2)))


def test_nan_row_rejected_without_touching_any_row() -> None:
    env, twin = _vec_twins()
    before = pickle.dumps(env)
    bad = np.zeros((3, 2))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"rows \[2\]"):
        env.step(bad)
    assert pickle.dumps(env) == before
    _assert_same_future(env, twin)


def _bad_plant(index: int, value: float, n: int = 3) -> np.ndarray:
    P = np.array([PlantParams().as_array()] * n)
    P[n - 1, index] = value
    return P


@pytest.mark.parametrize(
    ("seed", "options", "error", "match"),
    [
        (None, {"plant": _bad_plant(5, 0.0)}, ValueError, r"options\['plant'\] row 2: L must be > 0"),
        (None, {"plant": _bad_plant(0, -15.0)}, ValueError, r"row 2: theta1 must be > 0, got theta1=-15\.0 \[kg\]"),
        (None, {"plant": _bad_plant(2, 0.5)}, ValueError, "positive definite"),
        (None, {"plant": _bad_plant(8, 0.5)}, ValueError, r"rigid entry .* must be 0\.0 or 1\.0"),
        (None, {"plant": np.array([["x"] * 9] * 3)}, TypeError, "real numbers"),
        (9, {"plant": PlantParams(theta1=20.0), "q0": (np.nan, 0.0)}, ValueError, "q0"),
        (9, {"q_dot0": np.zeros((2, 2))}, ValueError, r"q_dot0 .* shape \(3, 2\)"),
        (9, {"reset_mask": np.array([True, False])}, ValueError, "reset_mask"),
        (9, {"bogus": 1, 2: 3}, ValueError, "Unknown reset options"),
        (9, [1, 2], TypeError, "options must be a dict or None, got list"),
        ([1, -2, 3], None, ValueError, r"seed\[1\] must be None or an int >= 0"),
        ([1, 2], None, ValueError, "num_envs=3 entries"),
        ([1, 2.5, 3], None, TypeError, r"seed\[1\] must be None or an int"),
        (1.5, None, TypeError, "seed must be None, an int >= 0 or a sequence of num_envs=3 ints"),
        ("abc", None, TypeError, "seed must be None, an int >= 0 or a sequence"),
        (-1, None, ValueError, "seed must be None or an int >= 0, got seed=-1"),
    ],
)
def test_rejected_batched_reset_changes_nothing(seed, options, error, match) -> None:
    """An L = 0 plant raised ZeroDivisionError after the plant rows were overwritten (the env then
    reported the new plants and simulated the old ones); theta1 = -15 was accepted; seeds were
    applied before the options were checked."""
    env, twin = _vec_twins()
    before = pickle.dumps(env)
    with pytest.raises(error, match=match):
        env.reset(seed=seed, options=options)
    assert pickle.dumps(env) == before
    _assert_same_future(env, twin)


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))], ids=["deepcopy", "pickle"])
def test_copy_mid_episode(clone) -> None:
    env, _ = _vec_twins()
    other = clone(env)
    _assert_same_future(env, other, steps=10)


def test_numpy_seeds_are_int_seeds() -> None:
    kw = {"num_envs": 3, "noise_std": (1e-3, 1e-3, 1e-3, 1e-3)}
    a, b, c = RTRobotVectorEnv(**kw), RTRobotVectorEnv(**kw), RTRobotVectorEnv(**kw)
    oa, _ = a.reset(seed=np.int64(4))
    ob, _ = b.reset(seed=np.array([4, 5, 6]))
    oc, _ = c.reset(seed=(4, 5, 6))
    np.testing.assert_array_equal(oa, oc)
    np.testing.assert_array_equal(ob, oc)


def test_batched_constructor_types_and_episode_cap() -> None:
    with pytest.raises(TypeError, match="rigid must be a bool"):
        RTRobotVectorEnv(num_envs=2, rigid="no")
    with pytest.raises(TypeError, match=r"Ts must be a real number \[s\], got Ts='0\.01'"):
        RTRobotVectorEnv(num_envs=2, Ts="0.01")
    with pytest.raises(ValueError, match=r"too long.*MAX_EPISODE_STEPS=1000000"):
        RTRobotVectorEnv(num_envs=2, n_revolutions=1e12)
    with pytest.raises(ValueError, match="row 1: L must be > 0"):
        RTRobotVectorEnv(num_envs=2, plant=_bad_plant(5, 0.0, n=2))


def test_sb3_adapter_equals_dummy_vec_env() -> None:
    """The SB3 adapter steps like SB3's DummyVecEnv over scalar envs (same-step autoreset, terminal_observation)."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sosmc_gym.envs.sb3_vec import make_sb3_vec_env

    plants = PLANTS[:4]
    kw = {"n_revolutions": 0.25}
    ours = make_sb3_vec_env(4, seed=3, stagger=False, plant=plants, **kw)
    ref = DummyVecEnv([lambda p=p: RTRobotEnv(plant=p, **kw) for p in plants])
    ref.seed(3)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(120):
        a = rng.uniform(-0.3, 0.3, (4, 2)).astype(np.float32)
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = ref.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)  # SB3 buffers rewards as float32
        np.testing.assert_array_equal(d1, d2)
        for i in np.flatnonzero(d1):
            n_done += 1
            np.testing.assert_array_equal(i1[i]["terminal_observation"], i2[i]["terminal_observation"])
            assert i1[i]["TimeLimit.truncated"] == i2[i]["TimeLimit.truncated"]
            assert _same(i1[i]["rms_r"], i2[i]["rms_r"])
    assert n_done >= 4
    assert ours.get_attr("Ts") == [0.01] * 4
    assert ours.env_is_wrapped(object) == [False] * 4


def test_sb3_adapter_smoke_training() -> None:
    """PPO trains on the native batched env through the adapter."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from sosmc_gym.envs.sb3_vec import SB3VecEnvAdapter, make_sb3_vec_env

    venv = make_sb3_vec_env(8, seed=0, n_revolutions=0.25, reward_clip=100.0)
    assert isinstance(venv, SB3VecEnvAdapter)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (8, 2)


def test_gamma_sweep_in_one_batch() -> None:
    """Per-row gains (set_row_params): one batch of a gamma/alpha sweep equals the separate runs."""
    gammas = np.array([0.0, 1.0, 10.0, 100.0])
    alphas = np.array([1.0, 0.8, 1.0, 1.2])
    ctrl = AdaptiveSOSMC().set_row_params(gamma=gammas, alpha=alphas)
    env = RTRobotVectorEnv(num_envs=4, n_revolutions=1.0)
    obs, _ = env.reset(seed=0)
    for _ in range(env.n_steps):
        obs, _, _, _, info = env.step(ctrl.act(obs))
    for i, (g, a) in enumerate(zip(gammas, alphas, strict=True)):
        ref = sosmc_gym.evaluate(AdaptiveSOSMC(gamma=g, alpha=a), n_revolutions=1.0)
        assert info["rms_r"][i] == pytest.approx(ref.rms_r, rel=1e-12)
        assert info["rms_phi"][i] == pytest.approx(ref.rms_phi, rel=1e-12)
    ctrl.reset()
    with pytest.raises(ValueError, match="4 rows, the batch has 3"):
        ctrl.act(obs[:3])


def test_lane_integrator_is_bitwise_the_scalar_one() -> None:
    """bs32_zoh_rows (SIMD lanes) == bs32_zoh_into row by row, bit for bit, failures and per-row Ts included."""
    from sosmc_gym.sim.dynamics import N_COEFFS, rhs_coefficients
    from sosmc_gym.sim.integrate import bs32_zoh_into, bs32_zoh_rows

    rng = np.random.default_rng(5)
    n = 203  # not a multiple of the lane count
    P = np.array([PLANTS[i % len(PLANTS)].as_array() for i in range(n)])
    X0 = np.zeros((n, 6))
    X0[:, 0] = 0.75 + rng.normal(0.0, 0.1, n)
    X0[:, 2:] = rng.normal(0.0, 1.0, (n, 4)) * [0.1, 1.0, 50.0, 50.0]
    X0[7] = np.nan  # fails at once
    X0[12, 3] = 1e200  # overflows: non-finite stages, the step size collapses (a plant with motors)
    U = rng.uniform(-1.0, 1.0, (n, 2)) * [250.0, 1000.0]
    h0 = rng.uniform(1e-5, 2e-2, n)
    Ts = np.array([(0.01, 0.005, 0.0133)[i % 3] for i in range(n)])  # each row its own sample time
    Cf = np.empty((n, N_COEFFS))
    for i in range(n):
        rhs_coefficients(P[i], Cf[i])
    Xa, ha = X0.copy(), h0.copy()
    nea, oka = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=bool)
    work = np.empty((7, N_COEFFS))
    for i in range(n):
        ha[i], nea[i], oka[i] = bs32_zoh_into(Xa[i], U[i], P[i], Ts[i], 5e-5, 1e-8, h0[i], work, 0.0)
    Xb, hb = X0.copy(), h0.copy()
    neb, okb = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=bool)
    rows = rng.permutation(n)[: n - 3]  # a subset, in any order
    bs32_zoh_rows(rows, Xb, U, Cf, Ts, 5e-5, 1e-8, hb, neb, okb)
    np.testing.assert_array_equal(Xb[rows], Xa[rows])
    np.testing.assert_array_equal(hb[rows], ha[rows])
    np.testing.assert_array_equal(neb[rows], nea[rows])
    np.testing.assert_array_equal(okb[rows], oka[rows])
    rest = np.setdiff1d(np.arange(n), rows)
    np.testing.assert_array_equal(Xb[rest], X0[rest])  # rows not asked for are untouched
    assert not oka[7]
    assert not oka[12]
    assert oka.sum() >= n - 2


def test_threads_give_the_same_results() -> None:
    """num_threads > 1 integrates row blocks on numba's threads: bit for bit the one-thread results."""
    plants = PLANTS * 5
    kw = {"num_envs": len(plants), "plant": plants, "n_revolutions": 0.25}
    one, two = RTRobotVectorEnv(**kw), RTRobotVectorEnv(num_threads=2, **kw)
    np.testing.assert_array_equal(one.reset(seed=1)[0], two.reset(seed=1)[0])
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = rng.uniform(-0.5, 0.5, (len(plants), 2)).astype(np.float32)
        r1, r2 = one.step(a), two.step(a)
        for x, y in zip(r1[:4], r2[:4], strict=True):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="num_threads"):
        RTRobotVectorEnv(num_envs=2, num_threads=0)
