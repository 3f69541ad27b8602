"""The reward of RTRobotEnv: its documented formulas (log and quadratic), caps and divergence penalty.

``RTRobotEnv`` (Rewards) documents ``reward = -tracking - control_cost_weight |a|^2 - divergence`` with
``tracking = min(log(1 + c), cap)`` (``reward="log"``, the default, capped by default at the value at the
divergence threshold) or ``min(c, cap)`` (``reward="quadratic"``, the former reward), ``c = (e_r^2 + e_phi^2) / l^2``,
and, on the step that diverges, ``divergence = D (n_steps - k)``; the terms are in ``info["reward/..."]``.
``reward_terms`` (the kernel) documents that each error enters capped at 1 m, so that the reward stays finite
when a run diverges. The caps are pinned here by exact values: moving the 1 m cap (to 5 m, say) or the clip
changes a number these tests compare. The scalar env, the batched env and the batched residual env compute the
reward in the same kernel functions: the last tests compare them bit for bit.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import sosmc_gym  # noqa: F401  (registers the ids)
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv
from sosmc_gym.envs.vector_env import RTRobotVectorEnv
from sosmc_gym.envs.wrappers import make_residual_env
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.kernel import divergence_cost, reward_terms, worst_tracking_cost
from sosmc_gym.sim.metrics import MAX_ERR_R

#: The documented cap of each error [m].
ERROR_CAP = 1.0


#: The former reward (the quadratic one, no divergence penalty): what the first tests pin.
QUADRATIC = {"reward": "quadratic", "divergence_penalty": False}


def terms(e_r: float, e_phi: float, scale: float = 1e-4, clip: float = math.inf, w: float = 0.0, a2: float = 0.0,
          log: float = 0.0):  # fmt: skip
    return reward_terms(np.array([e_r, e_phi], dtype=np.float64), a2, 1.0 / scale**2, clip, w, log)


# -- the 1 m error cap ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("e_r", "e_phi"),
    [(0.3, -0.2), (-0.999, 0.5), (1e-6, -1e-6), (0.0, 0.0)],
)
def test_below_the_error_cap_the_cost_is_the_squared_error_over_l2(e_r, e_phi):
    c_r, c_phi, tracking, control = terms(e_r, e_phi, scale=1e-4)
    assert c_r == pytest.approx(e_r**2 / 1e-8, rel=1e-12, abs=0.0)
    assert c_phi == pytest.approx(e_phi**2 / 1e-8, rel=1e-12, abs=0.0)
    assert tracking == pytest.approx(c_r + c_phi, rel=1e-15, abs=0.0)
    assert control == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_at_the_error_cap(sign):
    c_r, c_phi, tracking, _ = terms(sign * ERROR_CAP, -sign * ERROR_CAP, scale=1e-4)
    assert c_r == c_phi == pytest.approx(1e8, rel=1e-12)
    assert tracking == pytest.approx(2e8, rel=1e-12)


@pytest.mark.parametrize("e", [1.0 + 1e-9, 1.5, 3.0, -4.9, 5.0, 1e6, math.inf, -math.inf, math.nan])
def test_above_the_error_cap_each_error_counts_as_1_m(e):
    c_r, c_phi, tracking, _ = terms(e, 0.2, scale=1e-2)
    assert c_r == pytest.approx(ERROR_CAP**2 / 1e-4, rel=1e-12)  # 1e4, whatever the error beyond 1 m
    assert c_phi == pytest.approx(0.2**2 / 1e-4, rel=1e-12)
    assert tracking == pytest.approx(1e4 + 400.0, rel=1e-12)
    c_r2, c_phi2, _, _ = terms(0.2, e, scale=1e-2)  # the same cap on the angular error
    assert (c_r2, c_phi2) == (pytest.approx(400.0, rel=1e-12), pytest.approx(1e4, rel=1e-12))


def test_the_capped_cost_is_continuous_at_the_cap_and_flat_beyond():
    below, above = terms(ERROR_CAP - 1e-12, 0.0)[0], terms(ERROR_CAP + 1e-12, 0.0)[0]
    assert above == pytest.approx(below, rel=1e-9)
    assert terms(2.0, 0.0)[0] == terms(4.0, 0.0)[0] == terms(ERROR_CAP, 0.0)[0]


# -- reward_clip and the control term ----------------------------------------------------------
def test_reward_clip_caps_the_tracking_sum_only():
    # c_r + c_phi = 0.3^2/l^2 + 0.4^2/l^2 = 2500 with scale = 1e-2
    assert terms(0.3, 0.4, scale=1e-2, clip=3000.0)[2] == pytest.approx(2500.0, rel=1e-12)  # below the clip
    assert terms(0.3, 0.4, scale=1e-2, clip=2500.0)[2] == pytest.approx(2500.0, rel=1e-12)  # at it
    c_r, c_phi, tracking, _ = terms(0.3, 0.4, scale=1e-2, clip=20.0)  # above: clipped
    assert tracking == 20.0
    assert (c_r, c_phi) == (pytest.approx(900.0, rel=1e-12), pytest.approx(1600.0, rel=1e-12))  # terms unclipped


def test_control_term_is_the_weight_times_the_squared_action():
    assert terms(0.0, 0.0, w=0.25, a2=2.0)[3] == 0.5
    assert terms(0.0, 0.0, w=0.0, a2=2.0)[3] == 0.0


# -- the same through the environment (the Rewards section of its docstring) ---------------------
def _first_step(q_dot0, **env_kwargs):
    env = RTRobotEnv(**{**QUADRATIC, **env_kwargs})
    env.reset(seed=0, options={"q_dot0": q_dot0})
    action = np.array([0.5, -0.5])
    _, reward, terminated, _, info = env.step(action)
    return reward, terminated, info, action


def _expected_costs(info, scale):
    e_r = info["qbar"][0]
    e_phi = info["q_d"][0] * info["qbar"][1]  # r_d (phi_d - phi)
    return min(abs(e_r), ERROR_CAP) ** 2 / scale**2, min(abs(e_phi), ERROR_CAP) ** 2 / scale**2, e_r, e_phi


def test_env_reward_below_the_cap_is_the_documented_formula():
    scale, w = 1e-2, 0.1
    reward, terminated, info, a = _first_step([10.0, 0.0], reward_length_scale=scale, control_cost_weight=w)
    c_r, c_phi, e_r, _ = _expected_costs(info, scale)
    assert not terminated
    assert 0.05 < abs(e_r) < ERROR_CAP  # r moved about 0.1 m in the 10 ms step: below the cap
    assert -info["reward/tracking_r"] == pytest.approx(c_r, rel=1e-12)
    assert -info["reward/tracking_phi"] == pytest.approx(c_phi, rel=1e-12)
    assert -info["reward/control"] == pytest.approx(w * float(a @ a), rel=1e-12)
    assert reward == pytest.approx(-(c_r + c_phi) - w * float(a @ a), rel=1e-12)
    assert reward == pytest.approx(info["reward/tracking"] + info["reward/control"], rel=1e-15)


def test_env_reward_above_the_cap_on_divergence_counts_1_m():
    scale = 1e-2
    reward, terminated, info, _ = _first_step([300.0, 0.0], reward_length_scale=scale)
    _, c_phi, e_r, _ = _expected_costs(info, scale)
    assert terminated
    assert info["diverged"]
    assert 2.0 < abs(e_r) < 5.0  # r shot past r_d by about 3 m
    assert -info["reward/tracking_r"] == pytest.approx(ERROR_CAP**2 / scale**2, rel=1e-12)  # 1e4, not e_r^2 / l^2
    assert reward == pytest.approx(-(ERROR_CAP**2 / scale**2 + c_phi), rel=1e-12)
    assert math.isfinite(reward)


def test_env_reward_clip_on_divergence():
    reward, terminated, info, _ = _first_step([300.0, 0.0], reward_length_scale=1e-2, reward_clip=20.0)
    assert terminated
    assert reward == -20.0
    assert info["reward/tracking"] == -20.0
    assert -info["reward/tracking_r"] == pytest.approx(1e4, rel=1e-12)  # the terms before the clip


# -- the log reward ------------------------------------------------------------------------------
W = math.log1p((0.25 / 1e-4) ** 2)  # the documented worst value at l = 0.1 mm: 15.65


def test_the_worst_value_is_the_cost_of_one_error_at_the_divergence_threshold():
    assert worst_tracking_cost("log", 1e-4) == pytest.approx(15.648092, abs=1e-6) == W
    assert worst_tracking_cost("quadratic", 1e-4) == pytest.approx(6.25e6, rel=1e-12)
    assert terms(MAX_ERR_R, 0.0, log=1.0)[2] == pytest.approx(W, rel=1e-15)  # the kernel's log cost there
    with pytest.raises(ValueError, match="Unknown reward 'huber'"):
        worst_tracking_cost("huber", 1e-4)


@pytest.mark.parametrize(("e_r", "e_phi"), [(0.0, 0.0), (1e-4, 0.0), (3e-3, -2e-3), (0.2, 0.1), (1.0, 1.0)])
def test_kernel_log_cost_is_log1p_of_the_quadratic_cost(e_r, e_phi):
    c_r, c_phi, tracking, _ = terms(e_r, e_phi, log=1.0)
    assert (c_r, c_phi) == terms(e_r, e_phi)[:2]  # the info terms stay the quadratic costs
    assert tracking == math.log1p(c_r + c_phi)
    assert 0.0 <= tracking <= math.log1p(2e8)  # each error capped at 1 m: at most 19.1 without a cap


def test_env_log_reward_is_minus_log1p_of_the_quadratic_cost_at_every_step():
    """Uncapped (a clip of 20 never binds at l = 0.1 mm) and without the penalty: exactly -log1p(c) - w |a|^2."""
    env = RTRobotEnv(reward="log", reward_clip=20.0, divergence_penalty=False, control_cost_weight=0.1)
    env.reset(seed=0, options={"q_dot0": [0.3, 0.0]})
    for k in range(1, 40):
        a = np.array([0.2, -0.3 + 0.01 * k])
        _, reward, terminated, _, info = env.step(a)
        c = -(info["reward/tracking_r"] + info["reward/tracking_phi"])
        assert c > 0
        assert reward == -math.log1p(c) - 0.1 * float(a @ a)
        assert reward == info["reward/tracking"] + info["reward/control"] + info["reward/divergence"]
        assert info["reward/divergence"] == 0.0
        if terminated:
            break


def _diverge(env: RTRobotEnv, a=(1.0, 1.0)):
    """Full force and torque throw the robot off the path: the steps' (reward, info) until it diverges."""
    env.reset(seed=0)
    out = []
    while True:
        _, reward, terminated, truncated, info = env.step(np.array(a, dtype=np.float32))
        out.append((reward, info))
        if terminated or truncated:
            return out, terminated


def test_default_reward_is_bounded_by_the_worst_value_and_divergence_costs_the_rest():
    env = RTRobotEnv()  # the default: log reward capped at W, divergence penalty W per remaining step
    assert (env.reward, env.divergence_penalty, env.tracking_cap, env.divergence_cost) == ("log", True, W, W)
    steps, terminated = _diverge(env)
    assert terminated
    k = len(steps)
    assert 0 < k < env.n_steps - 100
    for reward, info in steps:
        c = -(info["reward/tracking_r"] + info["reward/tracking_phi"])
        assert info["reward/tracking"] == -min(math.log1p(c), W)
        assert -W <= info["reward/tracking"] <= 0.0
        assert reward == info["reward/tracking"] + info["reward/control"] + info["reward/divergence"]
    assert any(-info["reward/tracking"] == W for _, info in steps)  # the cap binds near the divergence
    assert all(info["reward/divergence"] == 0.0 for _, info in steps[:-1])
    last_reward, last = steps[-1]
    assert last["k"] == k
    assert last["reward/divergence"] == -W * (env.n_steps - k)  # the worst value for every remaining step
    assert last_reward == pytest.approx(-W * (env.n_steps - k + 1), rel=1e-15)  # at the cap on that step too
    # so the diverged episode's return is the worst a full episode can score, minus what it already paid
    assert sum(r for r, _ in steps) <= -W * (env.n_steps - k)


def test_divergence_penalty_options():
    for option, want in ((16.0, 16.0), (False, 0.0), (True, W)):
        env = RTRobotEnv(divergence_penalty=option)
        steps, _ = _diverge(env)
        k = len(steps)
        assert env.divergence_cost == want
        assert steps[-1][1]["reward/divergence"] == -want * (env.n_steps - k)
    # the quadratic reward: D is its cap, or the quadratic cost at the threshold when uncapped
    assert RTRobotEnv(reward="quadratic", reward_clip=20.0).divergence_cost == 20.0
    assert RTRobotEnv(reward="quadratic").divergence_cost == pytest.approx(6.25e6, rel=1e-12)
    assert RTRobotEnv(reward="quadratic").tracking_cap == math.inf  # the former reward: no default cap


def test_divergence_cost_kernel():
    assert divergence_cost(0, 10, 400, 16.0) == 0.0  # STATUS_OK: no penalty
    assert divergence_cost(2, 10, 400, 16.0) == 16.0 * 390
    assert divergence_cost(3, 400, 400, 16.0) == 0.0  # diverged on the last sample: nothing remains
    assert divergence_cost(1, 10, 400, 0.0) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"reward": "huber"}, SosmcError, r"Unknown reward 'huber'. Available: \['log', 'quadratic'\]"),
        ({"reward": None}, SosmcError, "Unknown reward None"),
        ({"divergence_penalty": -1.0}, SosmcError, "divergence_penalty must be > 0"),
        ({"divergence_penalty": 0.0}, SosmcError, "divergence_penalty must be > 0"),
        ({"divergence_penalty": math.inf}, SosmcError, "divergence_penalty must be a finite number"),
        ({"divergence_penalty": "16"}, TypeError, "divergence_penalty"),
    ],
)
def test_bad_reward_options_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        RTRobotEnv(**kwargs)
    with pytest.raises(error, match=match):
        RTRobotVectorEnv(2, **kwargs)


@pytest.mark.parametrize("env_id", ["RTRobot-v0", "RTRobotRigid-v0", "RTRobotResidual-v0"])
def test_registered_ids_default_to_the_bounded_log_reward(env_id):
    env = gym.make(env_id).unwrapped
    assert (env.reward, env.tracking_cap, env.divergence_cost) == ("log", W, W)
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    inner = getattr(venv, "venv", venv)  # the batched residual env holds an RTRobotVectorEnv
    assert (inner.reward, inner.tracking_cap, inner.divergence_cost) == ("log", W, W)


# -- scalar == batched == batched residual, bit for bit ------------------------------------------
REWARD_OPTIONS = [
    {},  # the default: log, capped, divergence penalty
    {"reward": "log", "reward_clip": 20.0, "divergence_penalty": 16.0},  # the direct agents' training reward
    {"reward": "quadratic", "reward_clip": 20.0, "divergence_penalty": False},  # the residual agents'
    {"reward": "quadratic", "control_cost_weight": 0.3, "divergence_penalty": True},
]

REWARD_KEYS = ("reward/tracking_r", "reward/tracking_phi", "reward/tracking", "reward/control", "reward/divergence")


def _actions(n: int, t: int) -> np.ndarray:
    a = np.zeros((n, 2), dtype=np.float32)
    a[0] = (0.02, -0.01)  # tracks for a while
    a[1] = (1.0, 1.0)  # diverges within some 15 steps
    a[2] = (0.3 * np.sin(0.1 * t), -0.6)  # diverges later
    return a


def _lockstep_terminations(venv, scalars) -> int:
    """Step the batched env and its scalar twins with the same actions; every reward, flag and reward term is
    equal bit for bit. Returns how many rows terminated (diverged)."""
    n = len(scalars)
    venv.reset(seed=0)
    for i, e in enumerate(scalars):
        e.reset(seed=i)
    live = np.ones(n, dtype=bool)
    n_term = 0
    for t in range(120):
        a = _actions(n, t)
        _, r, te, tr, info = venv.step(a)
        for i in np.flatnonzero(live):
            _, rr, tte, ttr, ii = scalars[i].step(a[i])
            assert r[i] == rr, (t, i)
            assert (te[i], tr[i]) == (tte, ttr)
            for key in REWARD_KEYS:
                assert info[key][i] == ii[key], (key, t, i)
            if tte or ttr:
                live[i] = False
                n_term += int(tte)
        if not live.any():
            break
    return n_term


@pytest.mark.parametrize("options", REWARD_OPTIONS)
def test_scalar_and_batched_rewards_are_bit_equal(options):
    n = 3
    venv = RTRobotVectorEnv(n, n_revolutions=0.5, **options)
    scalars = [RTRobotEnv(n_revolutions=0.5, **options) for _ in range(n)]
    assert _lockstep_terminations(venv, scalars) >= 2  # the penalty was charged (with options that have it)


@pytest.mark.parametrize("options", REWARD_OPTIONS)
def test_scalar_and_batched_residual_rewards_are_bit_equal(options):
    n = 3
    scale = (1000.0, 4000.0)  # a residual of 4 x the actuator limit: SOSMC in the loop cannot stop a divergence
    venv = RTRobotResidualVectorEnv(n, scale=scale, n_revolutions=0.5, **options)
    scalars = [make_residual_env(scale=scale, n_revolutions=0.5, **options) for _ in range(n)]
    assert _lockstep_terminations(venv, scalars) >= 1
