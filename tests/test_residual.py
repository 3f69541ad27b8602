"""Residual-control wrapper: exact zero-residual equivalence, the action law, observation scaling, DR."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sosmc_gym import AdaptiveSOSMC, ComputedTorquePD, Kelly, PlantParams, RTRobotEnv, evaluate
from sosmc_gym.envs.wrappers import (
    N_RESIDUAL_OBS,
    OBS_CLIP,
    RESIDUAL_OBS_NAMES,
    DomainRandomization,
    ResidualAction,
    ScaledObservation,
    make_residual_env,
)


def _zero(obs: np.ndarray) -> np.ndarray:
    return np.zeros(2, dtype=np.float32)


def test_zero_residual_reproduces_sosmc_to_the_last_digit():
    ref = evaluate(AdaptiveSOSMC(gamma=100))
    res = evaluate(_zero, gym.make("RTRobotResidual-v0"))
    assert res.rms_r == ref.rms_r
    assert res.rms_phi == ref.rms_phi
    np.testing.assert_array_equal(res.series["u"], ref.series["u"])
    np.testing.assert_array_equal(res.series["q"], ref.series["q"])
    assert ref.rms_r == pytest.approx(4.08e-5, rel=1e-2)  # the documented nominal number


@pytest.mark.parametrize(
    ("base", "ctrl"),
    [("kelly", Kelly(gamma=100)), ("pd", ComputedTorquePD()), ("sosmc_modified", AdaptiveSOSMC(100, modified=True))],
)
def test_zero_residual_reproduces_other_bases(base, ctrl):
    kw = {"plant": PlantParams().with_tau_e(5e-3)}
    ref = evaluate(ctrl, **kw)
    res = evaluate(_zero, ResidualAction(RTRobotEnv(**kw), base=base))
    np.testing.assert_array_equal(res.series["u"], ref.series["u"])
    assert res.rms_r == ref.rms_r


def test_zero_residual_with_alpha_and_noise():
    kw = {"noise_std": (1e-5, 1e-5, 1e-3, 1e-3)}
    ref = evaluate(AdaptiveSOSMC(gamma=100, alpha=0.5), seed=3, **kw)
    env = ResidualAction(RTRobotEnv(**kw))
    env.set_base_alpha(0.5)
    assert env.base_alpha == 0.5
    res = evaluate(_zero, env, seed=3)
    np.testing.assert_array_equal(res.series["u"], ref.series["u"])


def test_action_adds_scaled_residual():
    env = ResidualAction(RTRobotEnv(), scale=(10.0, 20.0))
    env.reset(seed=0)
    a = np.array([0.5, -0.25], dtype=np.float32)
    u_base = env._u_base.copy()
    _, _, _, _, info = env.step(a)
    np.testing.assert_allclose(info["u_residual"], [5.0, -5.0])
    np.testing.assert_allclose(info["u_base"], u_base)
    # the env applies u_base + scale * a (up to the float32 action quantization)
    np.testing.assert_allclose(info["u"], u_base + np.array([5.0, -5.0]), rtol=1e-6, atol=1e-4)
    # actions beyond [-1, 1] are clipped to the residual bound
    _, _, _, _, info = env.step(np.array([7.0, -7.0]))
    np.testing.assert_allclose(info["u_residual"], [10.0, -20.0])


def test_nonzero_residual_changes_the_result():
    ref = evaluate(AdaptiveSOSMC(gamma=100))
    res = evaluate(lambda o: np.array([0.2, 0.0], dtype=np.float32), make_residual_env())
    assert not res.diverged
    assert res.rms_r != ref.rms_r


def test_observation_layout_and_scaling():
    env = gym.make("RTRobotResidual-v0")
    assert env.observation_space.shape == (N_RESIDUAL_OBS,) == (len(RESIDUAL_OBS_NAMES),)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    rows = [obs]
    done = False
    while not done:
        obs, _, te, tr, _ = env.step(np.zeros(2, dtype=np.float32))
        rows.append(obs)
        done = te or tr
    o = np.array(rows)
    assert np.all(np.abs(o) <= OBS_CLIP)
    # order one: over the second revolution every feature's RMS lies within [1e-2, 10]
    rms = np.sqrt(np.mean(o[200:] ** 2, axis=0))
    names = np.array(RESIDUAL_OBS_NAMES)
    assert np.all(rms < 10.0), names[rms >= 10.0]
    assert np.all(rms > 1e-2), names[rms <= 1e-2]
    # phase features: sin^2 + cos^2 = 1 and progress runs 0 -> 1
    np.testing.assert_allclose(o[:, 23] ** 2 + o[:, 24] ** 2, 1.0, rtol=1e-6)
    np.testing.assert_allclose(o[[0, -1], 25], [0.0, 1.0], atol=1e-7)
    # u_base feature is the command of the sample
    env2 = ResidualAction(RTRobotEnv())
    obs, info = env2.reset(seed=0)
    np.testing.assert_allclose(obs[14:16], info["u_base"] / [50.0, 100.0], rtol=1e-6)


def test_check_env_passes():
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        # allowlist: the checker notes that a wrapper is applied, which is the point here
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        check_env(make_residual_env(), skip_render_check=True)
        check_env(ScaledObservation(RTRobotEnv()), skip_render_check=True)


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"Unknown base controller 'foo'\. Available"):
        make_residual_env(base="foo")
    with pytest.raises(ValueError, match="scale"):
        ResidualAction(RTRobotEnv(), scale=(0.0, 1.0))
    with pytest.raises(ValueError, match="RTRobot"):
        ResidualAction(gym.make("Pendulum-v1"))
    env = make_residual_env()
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(TypeError):
        ResidualAction(RTRobotEnv(), base=AdaptiveSOSMC(), gamma=1.0)


def test_domain_randomization_draws_within_ranges_and_is_seeded():
    env = DomainRandomization(ResidualAction(RTRobotEnv()), theta_scale=(0.9, 1.1), tau_e_scale=(0.5, 2.0),
                              tau_m_scale=(1.0, 1.0), alpha=(0.5, 1.5))
    nominal = PlantParams()
    draws = []
    for i in range(20):
        _, info = env.reset(seed=i if i == 0 else None)
        d = info["randomization"]
        draws.append(d["alpha"])
        p = env.unwrapped.plant
        assert 0.9 <= p.theta1 / nominal.theta1 <= 1.1
        assert 0.5 <= p.tau_e / nominal.tau_e <= 2.0
        assert p.tau_m == pytest.approx(nominal.tau_m)
        assert env.env.base_alpha == d["alpha"]
        assert 0.5 <= d["alpha"] <= 1.5
    assert len(set(draws)) == 20
    _, info0 = env.reset(seed=0)
    _, info0b = env.reset(seed=0)
    assert info0["randomization"] == info0b["randomization"]
    with pytest.raises(ValueError, match="alpha range needs a ResidualAction"):
        DomainRandomization(RTRobotEnv())


def test_residual_env_is_pickleable():
    import pickle

    env = make_residual_env()
    env.reset(seed=0)
    env2 = pickle.loads(pickle.dumps(env))
    a = np.array([0.1, -0.1], dtype=np.float32)
    o1 = env.step(a)[0]
    o2 = env2.step(a)[0]
    np.testing.assert_array_equal(o1, o2)


def test_import_without_torch_in_path():
    import subprocess
    import sys

    import sosmc_gym.policies.agents

    manifest = json.loads((Path(sosmc_gym.policies.agents.PRETRAINED_DIR) / "MANIFEST.json").read_text())
    n_agents = sum(1 for name in manifest["files"] if name.endswith(".zip"))
    assert n_agents >= 1
    code = (f"N_AGENTS = {n_agents}; "
            "import sys; import sosmc_gym, sosmc_gym.envs.wrappers, sosmc_gym.policies.agents, sosmc_gym.policies.ilc; "
            "import gymnasium as gym; "
            "gym.make('RTRobotResidual-v0').reset(); "
            "assert len(sosmc_gym.policies.agents.list_shipped_agents()) == N_AGENTS; "  # hash checks, no unpickling
            "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules, 'torch imported'")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert sosmc_gym.__version__


def test_context_switched_at_reset_is_the_wrappers_task_too():
    """reset(options={"context": ...}) on a residual env: the base controller's Ts and u_max and the phase
    features follow the new context (they were bound once, at construction, before issue 15)."""
    from sosmc_gym import Context
    from sosmc_gym.sim.context import CirclePath

    ctx = Context(Ts=0.005, n_revolutions=0.5, path=CirclePath(period=1.5)).replace(**{"u_max.r": 120.0})
    switched = ResidualAction(RTRobotEnv())
    fresh = ResidualAction(RTRobotEnv(context=ctx))
    o1, _ = switched.reset(seed=1, options={"context": ctx})
    o2, _ = fresh.reset(seed=1)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        s1, s2 = switched.step(a), fresh.step(a)
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[1] == s2[1]
        np.testing.assert_array_equal(s1[4]["u"], s2[4]["u"])
