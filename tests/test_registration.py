"""The registered ids: spec fields, the TimeLimit of gym.make, vector entry points, Gymnasium's checker.

Every id registers ``max_episode_steps=None``: its entry point puts the env in a ``ContextTimeLimit`` at the
context's own horizon (2 revolutions of the nominal circle: 400 samples by default), and leaves
``reward_threshold`` None (the registration comment says why). The env truncates itself, so that ``TimeLimit``
must end no episode differently: these tests roll the same episodes through ``gym.make`` and through the bare
classes and compare them step by step.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import TimeAwareObservation, TimeLimit

import sosmc_gym as sg
from sosmc_gym.envs.env import ContextTimeLimit
from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv
from sosmc_gym.envs.vector_env import RTRobotVectorEnv
from sosmc_gym.envs.wrappers import make_residual_env
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

IDS = ("RTRobot-v0", "RTRobotRigid-v0", "RTRobotResidual-v0")
#: The one warning Gymnasium's checker gives for any env that gym.make wrapped (it recommends env.unwrapped,
#: which for the residual id would skip the residual task itself).
WRAPPED_WARNING = "is different from the unwrapped version"


def _bare(env_id: str, **kwargs):
    if env_id == "RTRobotResidual-v0":
        return make_residual_env(**kwargs)
    return sg.RTRobotEnv(rigid=env_id == "RTRobotRigid-v0", **kwargs)


def _policy(env_id: str, diverge: bool):
    """Actions for an episode that reaches the horizon, or one that diverges (full force and torque)."""
    if diverge:
        return lambda obs, t: np.array([1.0, 1.0], dtype=np.float32)
    if env_id == "RTRobotResidual-v0":
        return lambda obs, t: np.zeros(2, dtype=np.float32)  # SOSMC gamma = 100 alone
    ctrl = sg.AdaptiveSOSMC(gamma=100.0)
    return lambda obs, t: ctrl.act(obs)


def _rollout(env, policy, seed: int = 0, limit: int = 2000):
    obs, _ = env.reset(seed=seed)
    steps = []
    for t in range(limit):
        obs, r, te, tr, info = env.step(policy(obs, t))
        steps.append((obs.copy(), r, te, tr, info.get("reason")))
        if te or tr:
            break
    return steps


@pytest.mark.parametrize("env_id", IDS)
def test_spec_fields(env_id):
    spec = gym.spec(env_id)
    assert spec.max_episode_steps is None  # the limit is the context's (ContextTimeLimit), not a fixed number
    assert spec.reward_threshold is None
    assert spec.vector_entry_point is not None
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == Context().n_steps == 400
    assert env.unwrapped.n_steps == 400
    limits = []
    while isinstance(env, gym.Wrapper):
        if isinstance(env, TimeLimit):
            limits.append(env)
        env = env.env
    assert [type(w) for w in limits] == [ContextTimeLimit]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("diverge", [False, True], ids=["horizon", "diverges"])
def test_time_limit_changes_no_episode(env_id, diverge):
    # a residual as large as 4 x the actuator limit: SOSMC in the loop cannot stop the divergence
    kw = {"scale": (1000.0, 4000.0)} if env_id == "RTRobotResidual-v0" and diverge else {}
    got = _rollout(gym.make(env_id, **kw), _policy(env_id, diverge))  # a fresh controller per rollout
    want = _rollout(_bare(env_id, **kw), _policy(env_id, diverge))
    assert len(got) == len(want)
    for (o1, r1, te1, tr1, why1), (o2, r2, te2, tr2, why2) in zip(got, want, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, te1, tr1, why1) == (r2, te2, tr2, why2)
    *_, (_, _, te, tr, _) = got
    if diverge:
        assert (te, tr) == (True, False)
        assert len(got) < 400
    else:
        assert (te, tr) == (False, True)
        assert len(got) == 400  # the env's own truncation and the TimeLimit: the same step


def test_shorter_and_longer_horizons_through_gym_make():
    """Shorter and longer horizons run to their end; an explicit max_episode_steps is honoured."""
    hold = _policy("RTRobot-v0", False)
    assert len(_rollout(gym.make("RTRobot-v0", n_revolutions=1.0), hold)) == 200
    for limit in (600, -1, None):
        hold = _policy("RTRobot-v0", False)
        long = _rollout(gym.make("RTRobot-v0", n_revolutions=3.0, max_episode_steps=limit), hold)
        assert len(long) == 600
        assert long[-1][3]
    hold = _policy("RTRobot-v0", False)
    assert len(_rollout(gym.make("RTRobot-v0", n_revolutions=3.0, max_episode_steps=250), hold)) == 250


@pytest.mark.parametrize("env_id", IDS)
def test_time_aware_observation_works(env_id):
    env = TimeAwareObservation(gym.make(env_id))
    n = gym.make(env_id).observation_space.shape[0]
    assert env.observation_space.shape == (n + 1,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (n + 1,)
    assert obs[-1] == 0
    for k in range(1, 4):
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
        assert obs[-1] == k
    env = TimeAwareObservation(gym.make(env_id), normalize_time=True)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert obs[-1] == pytest.approx(1 / 400)  # elapsed steps over the spec's max_episode_steps


@pytest.mark.parametrize("env_id", IDS)
def test_every_id_has_a_vector_entry_point(env_id):
    envs = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    want = RTRobotResidualVectorEnv if env_id == "RTRobotResidual-v0" else RTRobotVectorEnv
    assert isinstance(envs, want)
    assert envs.num_envs == 3
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, gym.make(env_id).observation_space.shape[0])
    obs, r, te, tr, _ = envs.step(np.zeros((3, 2), dtype=np.float32))
    assert r.shape == te.shape == tr.shape == (3,)
    # the first rows equal the scalar id's episode (seed + i per row)
    ref, _ = gym.make(env_id).reset(seed=1)
    np.testing.assert_array_equal(envs.reset(seed=0)[0][1], ref)
    envs.close()


@pytest.mark.parametrize("env_id", IDS)
def test_vector_entry_point_limit(env_id):
    """The registration passes no limit: any horizon runs; a given limit shorter than a row's horizon is refused."""
    short = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", n_revolutions=1.0)
    assert {c.n_steps for c in short.contexts} == {200}
    with pytest.raises(SosmcError, match=r"max_episode_steps=400 .* shorter than the env's own horizon n_steps=600"):
        gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", n_revolutions=3.0,
                     max_episode_steps=400)  # fmt: skip
    for limit in (600, -1, None):
        envs = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", n_revolutions=3.0,
                            max_episode_steps=limit)  # fmt: skip
        assert {c.n_steps for c in envs.contexts} == {600}
    with pytest.raises(SosmcError, match="max_episode_steps must be an integer >= 1"):
        gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=0)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_passes(env_id):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        check_env(gym.make(env_id), skip_render_check=True)  # the whole stack: the task, the TimeLimit
        check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    assert [str(w.message) for w in rec if WRAPPED_WARNING not in str(w.message)] == []
    assert len(rec) <= 1
