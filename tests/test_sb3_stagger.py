"""The SB3 adapter's staggered starts: rows cut their first episode short so that they run out of phase."""

from __future__ import annotations

import numpy as np
import pytest

from sosmc_gym import Context

pytest.importorskip("stable_baselines3")

from sosmc_gym.envs.sb3_vec import make_sb3_residual_vec_env, make_sb3_vec_env

CTX = Context(n_revolutions=0.25)


def _run(venv, n_steps, seed=0):
    """Step ``venv`` with seeded random actions; per step (obs, dones, infos)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_steps):
        a = rng.uniform(-0.05, 0.05, (venv.num_envs, 2)).astype(np.float32)
        out.append(venv.step(a))
    return out


@pytest.mark.parametrize("make", [make_sb3_vec_env, make_sb3_residual_vec_env])
def test_first_episodes_are_cut_to_spread_the_rows_over_the_episode(make):
    n = 4
    venv = make(n, seed=1, context=CTX)
    horizon = venv.venv.contexts[0].n_steps
    venv.reset()
    steps = _run(venv, 2 * horizon)
    first_end = {}
    for k, (_, _, dones, infos) in enumerate(steps, start=1):
        for i in np.flatnonzero(dones):
            first_end.setdefault(int(i), (k, infos[i]))
    expected = {i: horizon - (i * horizon) // n for i in range(n)}
    assert {i: k for i, (k, _) in first_end.items()} == expected
    for i, (_, info) in first_end.items():
        if i == 0:  # row 0 runs its whole first episode, reported as one
            assert info["episode"]["l"] == horizon
            assert "staggered" not in info
        else:  # a cut episode: a time limit for SB3's bootstrap, not an episode
            assert info["staggered"] is True
            assert info["TimeLimit.truncated"] is True
            assert "episode" not in info
            assert "rms_r" not in info
            assert info["terminal_observation"].shape == venv.observation_space.shape
    # from then on every row runs whole episodes, at distinct phases
    phases = {int(venv.venv.t[i] / CTX.Ts + 0.5) % horizon for i in range(n)}
    assert len(phases) == n
    later = [
        infos[i]["episode"]["l"]
        for _, dones, _, infos in [(o, d, d, f) for o, _, d, f in steps]
        for i in np.flatnonzero(dones)
        if "episode" in infos[i] and i != 0
    ]
    assert later
    assert all(length == horizon for length in later)


def test_a_cut_row_starts_a_fresh_episode_and_the_cut_is_the_unstaggered_step():
    """Up to the cut the staggered rows see exactly the unstaggered env; the cut row restarts from its reset state."""
    n = 3
    plain = make_sb3_vec_env(n, seed=2, stagger=False, context=CTX)
    stag = make_sb3_vec_env(n, seed=2, context=CTX)
    obs0_plain, obs0 = plain.reset(), stag.reset()
    np.testing.assert_array_equal(obs0_plain, obs0)
    horizon = stag.venv.contexts[0].n_steps
    cut_row, cut_step = n - 1, horizon - ((n - 1) * horizon) // n
    a_plain, a_stag = _run(plain, cut_step), _run(stag, cut_step)
    for (o1, r1, d1, _), (o2, r2, d2, _) in zip(a_plain[:-1], a_stag[:-1], strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
    o_plain, _, d_plain, _ = a_plain[-1]
    o_stag, _, d_stag, i_stag = a_stag[-1]
    assert not d_plain[cut_row]
    assert d_stag[cut_row]
    np.testing.assert_array_equal(i_stag[cut_row]["terminal_observation"], o_plain[cut_row])
    np.testing.assert_array_equal(o_stag[cut_row], obs0[cut_row])  # no noise: the reset state
    others = np.arange(n) != cut_row
    np.testing.assert_array_equal(o_stag[others], o_plain[others])


def test_stagger_off_and_a_single_row_never_cut():
    for venv in (make_sb3_vec_env(3, seed=0, stagger=False, context=CTX), make_sb3_vec_env(1, seed=0, context=CTX)):
        horizon = venv.venv.contexts[0].n_steps
        venv.reset()
        for k, (_, _, dones, infos) in enumerate(_run(venv, horizon), start=1):
            assert dones.all() == (k == horizon)
            assert dones.any() == (k == horizon)
            assert not any("staggered" in info for info in infos)
