"""The residual observation's memory (``history=K``, issue 16): what it holds, that it changes nothing else,
that it keeps the invariant observation's mirror symmetry, and that the batched env equals the scalar wrapper
bit for bit across resets."""

from __future__ import annotations

import numpy as np
import pytest

from sosmc_gym import Context, RTRobotEnv
from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv
from sosmc_gym.envs.wrappers import (
    HISTORY_CHANNELS,
    INVARIANT_OBS_NAMES,
    MAX_HISTORY,
    N_HISTORY_ENTRIES,
    RESIDUAL_OBS_NAMES,
    ResidualAction,
    history_names,
)
from sosmc_gym.errors import SosmcError
from sosmc_gym.policies.agents import wrap_for_task

K = 4
SHORT = Context(n_revolutions=0.2)
CW = SHORT.replace(**{"path.direction": -1})  # the mirror image phi -> -phi


def _actions(n: int, seed: int = 3) -> np.ndarray:
    """Random actions, some outside [-1, 1] (the memory holds them clipped)."""
    return np.random.default_rng(seed).uniform(-1.4, 1.4, (n, 2)).astype(np.float32)


def _episode(ctx: Context, history: int, observation: str = "full", acts: np.ndarray | None = None):
    env = ResidualAction(RTRobotEnv(context=ctx), observation=observation, history=history)
    o, _ = env.reset(seed=0)
    n = env.unwrapped.n_steps
    acts = _actions(n) if acts is None else acts
    obs, infos = [o], []
    for a in acts:
        o, _, term, trunc, info = env.step(a)
        obs.append(o)
        infos.append(info)
        if term or trunc:
            break
    return env, np.array(obs), acts[: len(obs) - 1], infos


def test_names_space_and_refusals():
    env = ResidualAction(RTRobotEnv(), history=K)
    n0 = len(RESIDUAL_OBS_NAMES)
    assert env.observation_space.shape == (n0 + K * N_HISTORY_ENTRIES,)
    assert len(env.obs_names) == env.observation_space.shape[0]
    assert env.obs_names[n0] == "u_base_F/50N@k-1"
    assert env.obs_names[-1] == f"a_T@k-{K}"
    inv = history_names(INVARIANT_OBS_NAMES, 1)
    signed = tuple(("sigma_" + c if "phi" in c or c.endswith("100Nm") else c) + "@k-1" for c in HISTORY_CHANNELS)
    assert inv == (*signed, "a_F@k-1", "a_T@k-1")
    for bad in (-1, MAX_HISTORY + 1, 2.0, True, "4", None):
        with pytest.raises(SosmcError, match="history must be an int"):
            ResidualAction(RTRobotEnv(), history=bad)
        with pytest.raises(SosmcError, match="history must be an int"):
            RTRobotResidualVectorEnv(2, history=bad)


@pytest.mark.parametrize("observation", ["full", "invariant"])
def test_the_memory_holds_the_last_samples_channels_and_clipped_actions(observation):
    env, obs, acts, _ = _episode(SHORT, K, observation)
    n0 = len(env.obs_names) - K * N_HISTORY_ENTRIES
    idx = [list(env.obs_names).index(n + "@k-1") for n in
           [env.obs_names[i] for i in range(n0) if env.obs_names[i].removeprefix("sigma_") in HISTORY_CHANNELS]]
    assert len(idx) == len(HISTORY_CHANNELS)
    chan = [i for i in range(n0) if env.obs_names[i].removeprefix("sigma_") in HISTORY_CHANNELS]
    for k in range(len(obs)):
        mem = obs[k, n0:].reshape(K, N_HISTORY_ENTRIES)
        for j in range(1, K + 1):
            if k - j < 0:  # before the episode: empty
                np.testing.assert_array_equal(mem[j - 1], 0.0)
                continue
            np.testing.assert_array_equal(mem[j - 1, :-2], obs[k - j, chan])
            np.testing.assert_array_equal(mem[j - 1, -2:], np.clip(acts[k - j], -1.0, 1.0))
    assert np.abs(acts).max() > 1.0  # the clipping was exercised


def test_the_memory_changes_nothing_else():
    """The same actions give the memoryless episode: its observations are the leading features, bit for bit."""
    _, plain, acts, info0 = _episode(SHORT, 0)
    _env, mem, _, info1 = _episode(SHORT, K, acts=acts)
    np.testing.assert_array_equal(mem[:, : plain.shape[1]], plain)
    assert info1[-1]["rms_r"] == info0[-1]["rms_r"]
    assert info1[-1]["rms_phi"] == info0[-1]["rms_phi"]


def test_the_invariant_memory_keeps_the_mirror_symmetry():
    """A policy of the invariant observation with memory sees the clockwise circle as the counter-clockwise one."""
    w = np.random.default_rng(5).normal(0.0, 0.05, (2, len(INVARIANT_OBS_NAMES) + K * N_HISTORY_ENTRIES))

    def run(ctx):
        env = ResidualAction(RTRobotEnv(context=ctx), observation="invariant", history=K)
        o, _ = env.reset(seed=0)
        out = [o]
        while True:
            o, _, term, trunc, info = env.step(np.clip(w @ o + 0.2, -1, 1).astype(np.float32))
            out.append(o)
            if term or trunc:
                return np.array(out), info

    ccw, i0 = run(SHORT)
    cw, i1 = run(CW)
    assert np.abs(ccw[:, len(INVARIANT_OBS_NAMES):]).max() > 0.1  # the memory is not empty
    np.testing.assert_allclose(cw, ccw, rtol=1e-6, atol=1e-6)
    assert i1["rms_phi"] == pytest.approx(i0["rms_phi"], rel=1e-6)


MIXED = [
    Context(n_revolutions=0.3).replace(**{"path.direction": -1}),
    Context(n_revolutions=0.25).replace(theta1=17.0, Ts=0.005),
    Context(n_revolutions=0.2).with_alpha(0.6),
    Context(n_revolutions=0.15).replace(**{"path.period": 1.5, "sensor_r.noise_q": 1e-5, "delay": 2}),
]


@pytest.mark.parametrize(("mode", "observation"), [("SameStep", "full"), ("NextStep", "full"),
                                                   ("SameStep", "invariant")])  # fmt: skip
def test_batched_equals_scalar_bit_for_bit_across_resets(mode, observation):
    n = len(MIXED)
    venv = RTRobotResidualVectorEnv(n, context=MIXED, autoreset_mode=mode, observation=observation, history=K)
    scalars = [ResidualAction(RTRobotEnv(context=c), theta_hat0=c.theta_hat0, observation=observation, history=K)
               for c in MIXED]  # fmt: skip
    obs, _ = venv.reset(seed=7)
    for i, e in enumerate(scalars):
        np.testing.assert_array_equal(obs[i], e.reset(seed=7 + i)[0])
    acts = np.random.default_rng(1).uniform(-1.3, 1.3, (160, n, 2)).astype(np.float32)
    pending, ends = [False] * n, 0
    for t in range(len(acts)):
        obs, r, term, trunc, info = venv.step(acts[t])
        for i, e in enumerate(scalars):
            if pending[i]:  # NextStep: this step reset the row
                o, pending[i] = e.reset()[0], False
            else:
                o, rr, te, tr, _ = e.step(acts[t, i])
                assert (r[i], term[i], trunc[i]) == (rr, te, tr)
                if te or tr:
                    ends += 1
                    if mode == "SameStep":
                        np.testing.assert_array_equal(info["final_obs"][i], o, err_msg=f"final, step {t}, row {i}")
                        o = e.reset()[0]
                    else:
                        pending[i] = True
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {t}, row {i}")
    assert ends >= 4


def test_wrap_for_task_builds_and_checks_the_memory():
    wrappers = {"residual": {"base": "sosmc", "base_kwargs": {"gamma": 100.0, "alpha": 1.0}, "scale": [10.0, 20.0]},
                "history": K}  # fmt: skip
    env = wrap_for_task(RTRobotEnv(), wrappers)
    assert env.history == K
    assert env.observation_space.shape == (len(RESIDUAL_OBS_NAMES) + K * N_HISTORY_ENTRIES,)
    assert wrap_for_task(env, wrappers) is env
    with pytest.raises(SosmcError, match="history 4, but the agent acts on history 2"):
        wrap_for_task(env, {**wrappers, "history": 2})


def test_the_registered_ids_take_the_memory():
    import gymnasium as gym

    import sosmc_gym  # noqa: F401  (registrations)

    n = len(RESIDUAL_OBS_NAMES) + K * N_HISTORY_ENTRIES
    assert gym.make("RTRobotResidual-v0", history=K).observation_space.shape == (n,)
    assert gym.make_vec("RTRobotResidual-v0", num_envs=2, history=K).single_observation_space.shape == (n,)
    inv = gym.make("RTRobotResidual-v0", history=K, observation="invariant")
    assert inv.observation_space.shape == (len(INVARIANT_OBS_NAMES) + K * N_HISTORY_ENTRIES,)
