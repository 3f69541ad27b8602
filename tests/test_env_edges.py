"""Edges of the environments' API (issue 30): horizons through gym.make, sizes, vector resets, the compile
cache, rendering without pygame, run_episode's inputs and a context's initial estimate."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sosmc_gym as sg
from sosmc_gym.sim.context import Context

IDS = ("RTRobot-v0", "RTRobotRigid-v0", "RTRobotResidual-v0")

# --- the registered limit follows the context's horizon ---------------------------------------------------
LONG_CONTEXTS = {
    "Ts_5ms": Context().replace(Ts=0.005),  # 800 samples
    "3_revolutions": Context().replace(n_revolutions=3.0),  # 600 samples
    "period_3s": Context().replace(**{"path.period": 3.0}),  # 600 samples
}


def _run(env, policy):
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        n += 1
        if terminated or truncated:
            return n, terminated, truncated, info


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("name", list(LONG_CONTEXTS))
def test_gym_make_runs_the_contexts_whole_horizon(env_id, name):
    ctx = LONG_CONTEXTS[name]
    assert ctx.n_steps > 400
    env = gym.make(env_id, context=ctx)
    assert env.spec.max_episode_steps == ctx.n_steps
    if env_id == "RTRobotResidual-v0":
        policy = lambda obs: np.zeros(2, dtype=np.float32)  # noqa: E731  (SOSMC gamma = 100 alone)
    else:
        ctrl = sg.AdaptiveSOSMC(gamma=100.0)
        policy = ctrl.act
    n, terminated, truncated, info = _run(env, policy)
    assert (n, terminated, truncated) == (ctx.n_steps, False, True)
    assert info["rms_r"] is not None
    assert 0 < info["rms_r"] < 1e-3
    assert info["rms_phi"] is not None


def test_gym_make_limit_follows_a_context_given_at_reset():
    env = gym.make("RTRobot-v0")
    assert env.spec.max_episode_steps == 400
    ctx = LONG_CONTEXTS["3_revolutions"]
    ctrl = sg.AdaptiveSOSMC(gamma=100.0)
    obs, _ = env.reset(seed=0, options={"context": ctx})
    for k in range(1, 601):
        obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
        assert not terminated
        assert truncated == (k == 600)
    assert info["rms_r"] is not None


def test_an_explicit_max_episode_steps_is_honoured():
    env = gym.make("RTRobot-v0", context=LONG_CONTEXTS["Ts_5ms"], max_episode_steps=300)
    n, terminated, truncated, info = _run(env, sg.AdaptiveSOSMC(gamma=100.0).act)
    assert (n, terminated, truncated) == (300, False, True)
    assert "rms_r" not in info  # cut by the user's limit before the env's horizon: no metric
    envs = gym.make_vec("RTRobot-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        context=LONG_CONTEXTS["Ts_5ms"])  # fmt: skip
    assert {c.n_steps for c in envs.contexts} == {800}  # the vector entry point takes the same input
