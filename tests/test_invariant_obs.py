"""The invariant residual observations (issue 16): no episode clock, no absolute angle, sigma-signed phi-channels.

The robot, the reference laws and their adaptation are invariant to a rotation ``phi -> phi + c`` and
equivariant under the mirror ``phi -> -phi``; these tests check that both invariant observations
(``"invariant"``: ``sigma = sign(phi_dot_d)``; ``"turning"``: the sign of the path's curvature) and their
sigma-signed action turn both into the same episode for a policy, that the turning sense is the sign of the
Cartesian curvature, that the batched env equals the scalar wrapper bit for bit, and that the agent loader
builds, evaluates and infers the invariant task.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium import spaces

from sosmc_gym import Context, RTRobotEnv
from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv
from sosmc_gym.envs.wrappers import (
    INVARIANT_OBS_INDEX,
    INVARIANT_OBS_NAMES,
    INVARIANT_OBSERVATIONS,
    N_INVARIANT_OBS,
    RESIDUAL_OBS_NAMES,
    ResidualAction,
    make_residual_env,
    path_sense,
    turning_sense,
)
from sosmc_gym.errors import SosmcError
from sosmc_gym.policies import agents

#: The benchmark circle (centre (0.5, 0) m) and its images under the symmetries of the robot.
CCW = Context()
CW = Context().replace(**{"path.direction": -1})  # the mirror image y -> -y, i.e. phi -> -phi
#: The benchmark circle rotated a quarter turn about the robot's axis: centre (0, 0.5) m, started a
#: quarter turn later (phase pi/2), so that x_d(t) = R(pi/2) x_d,benchmark(t) exactly.
ROT90 = Context().replace(**{"path.x_c": 0.0, "path.y_c": 0.5, "path.phase": math.pi / 2})
#: A circle around the axis (r_d = 0.5 m, phi_d grows 2 pi per revolution): here the start phase alone
#: is a rotation.
AXIS = Context().replace(**{"path.x_c": 0.0, "path.y_c": 0.0, "path.radius": 0.5})
AXIS90 = AXIS.replace(**{"path.phase": math.pi / 2})
#: The figure eight: its curvature changes sign twice per period.
EIGHT = Context().replace(**{"path.kind": "figure_eight"})

_RNG = np.random.default_rng(16)
#: A fixed deterministic policy of the invariant observation: a small linear map plus a constant.
W = _RNG.normal(0.0, 0.05, (2, N_INVARIANT_OBS))
B = np.array([0.2, 0.3])


def linear_policy(o: np.ndarray) -> np.ndarray:
    return np.clip(W @ o + B, -1.0, 1.0).astype(np.float32)


def episode(ctx: Context, observation: str = "invariant", policy=linear_policy, base: str = "sosmc"):
    """One episode of the scalar residual env: observations (n + 1, n_obs), sigmas, applied residuals, last info."""
    env = ResidualAction(RTRobotEnv(context=ctx), base=base, observation=observation)
    o, _ = env.reset(seed=0)
    obs, sig, res = [o], [env.sigma], []
    while True:
        a = policy(o) if policy is not None else np.zeros(2, dtype=np.float32)
        o, _, term, trunc, info = env.step(a)
        obs.append(o)
        sig.append(env.sigma)
        res.append(info["u_residual"])
        if term or trunc:
            return np.array(obs), np.array(sig), np.array(res), info


# -- the features ------------------------------------------------------------------------------


def test_names_and_space():
    assert len(INVARIANT_OBS_NAMES) == N_INVARIANT_OBS == 21
    kept = [RESIDUAL_OBS_NAMES[i] for i in INVARIANT_OBS_INDEX]
    assert [n.removeprefix("sigma_") for n in INVARIANT_OBS_NAMES] == kept
    for gone in ("phi/scaled", "phi_d/scaled", "sin_phase", "cos_phase", "progress"):
        assert gone not in kept
    signed = {n.removeprefix("sigma_") for n in INVARIANT_OBS_NAMES if n.startswith("sigma_")}
    assert signed == {"phi_dot/scaled", "phi_dot_d/scaled", "phi_ddot_d/scaled", "phibar/scaled",
                      "phibar_dot/scaled", "u_base_T/100Nm", "s_phi/5e-4", "s_dot_phi/7e-3"}  # fmt: skip
    env = make_residual_env(observation="invariant")
    assert env.observation_space.shape == (21,)
    assert env.observation_space.dtype == np.float32
    assert (env.observation_space.low == -10).all()
    assert (env.observation_space.high == 10).all()
    assert env.obs_names == INVARIANT_OBS_NAMES
    assert make_residual_env().observation_space.shape == (26,)  # the default stays the full observation


def test_path_sense():
    np.testing.assert_array_equal(path_sense(np.array([-2.0, -1e-300, 0.0, -0.0, 1e-300, 3.0, np.nan])),
                                  [-1, -1, 1, 1, 1, 1, 1])  # fmt: skip


def _reference_obs(path, t: np.ndarray) -> np.ndarray:
    """RTRobot observations (len(t), 14) holding ``path``'s polar reference at ``t`` (the plant's entries 0)."""
    q, q_dot, q_ddot = path.polar(t)
    obs = np.zeros((len(t), 14))
    obs[:, 4:6], obs[:, 6:8], obs[:, 8:10] = q.T, q_dot.T, q_ddot.T
    return obs


@pytest.mark.parametrize("seed", range(4))
def test_the_turning_sense_is_the_sign_of_the_cartesian_curvature(seed):
    """turning_sense works in polar coordinates; the check computes x_dot y_ddot - y_dot x_ddot in Cartesian ones."""
    from sosmc_gym.sim.trajectories import Lissajous

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4.0, 4001)
    for _ in range(5):  # Lissajous curves with inflections, off the axis, both senses of motion
        w = 2 * math.pi / rng.uniform(1.0, 3.0)
        path = Lissajous(rng.uniform(0.3, 0.7), rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.2), rng.uniform(0.05, 0.2),
                         w * rng.choice([1, 2, -2]), w * rng.choice([1, -1, 3]), rng.uniform(0, 6), rng.uniform(0, 6),
                         2 * math.pi / w)  # fmt: skip
        _, (xd, yd), (xdd, ydd) = path.cartesian(t)
        cross = xd * ydd - yd * xdd
        clear = np.abs(cross) > 1e-9 * np.max(np.abs(cross))  # away from the inflection points
        sigma = turning_sense(_reference_obs(path, t))
        np.testing.assert_array_equal(sigma[clear], np.where(cross < 0, -1.0, 1.0)[clear])
    assert turning_sense(np.zeros(14)) == 1.0  # at rest: +1, as path_sense at phi_dot_d = 0
    assert turning_sense(np.full(14, np.nan)) == 1.0


def test_the_turning_sense_is_constant_along_any_circle():
    """Wherever its centre (the axis inside or outside it), a circle turns one way; sign(phi_dot_d) does not."""
    from sosmc_gym.sim.trajectories import Circle

    t = np.linspace(0.0, 2.0, 801)
    for centre, radius in (((0.5, 0.0), 0.25), ((0.0, 0.0), 0.5), ((0.1, 0.05), 0.3), ((0.45, -0.05), 0.18)):
        path = Circle(centre, radius)
        obs = _reference_obs(path, t)
        np.testing.assert_array_equal(turning_sense(obs), 1.0)
        obs[:, [5, 7, 9]] *= -1  # the mirror image phi -> -phi: the clockwise circle
        np.testing.assert_array_equal(turning_sense(obs), -1.0)
    flips = np.diff(path_sense(_reference_obs(Circle(), t)[:, 7])) != 0
    assert flips.sum() == 2  # the benchmark circle seen by sign(phi_dot_d): two flips per revolution


@pytest.mark.parametrize("base", ["sosmc", "kelly", "pd"])
def test_invariant_features_are_the_full_ones_selected_and_signed(base):
    """With zero residual both observations see the same episode; each invariant entry is +-1 times a full one."""
    full, _, _, info_f = episode(CCW, "full", None, base)
    inv, sig, res, info_i = episode(CCW, "invariant", None, base)
    assert info_f["rms_r"] == info_i["rms_r"]
    assert (res == 0).all()
    phi_dot_d = full[:, RESIDUAL_OBS_NAMES.index("phi_dot_d/scaled")]
    np.testing.assert_array_equal(sig, np.where(phi_dot_d < 0, -1.0, 1.0))
    assert (sig == 1).any()
    assert (sig == -1).any()  # the benchmark circle: phi_dot_d changes sign
    sign = np.where([n.startswith("sigma_") for n in INVARIANT_OBS_NAMES], sig[:, None], 1.0)
    np.testing.assert_array_equal(inv, full[:, list(INVARIANT_OBS_INDEX)] * sign.astype(np.float32))


def test_the_turning_features_are_the_invariant_ones_with_the_turning_sense():
    """On a circle the turning observation is the full one selected, its phi-channels never flipped; on the
    figure eight sigma flips with the curvature."""
    full, _, _, info_f = episode(CCW, "full", None)
    turn, sig, res, info_t = episode(CCW, "turning", None)
    assert info_f["rms_r"] == info_t["rms_r"]
    assert (res == 0).all()
    np.testing.assert_array_equal(sig, 1.0)
    np.testing.assert_array_equal(turn, full[:, list(INVARIANT_OBS_INDEX)])
    _, sig_cw, _, _ = episode(CW, "turning", None)
    np.testing.assert_array_equal(sig_cw, -1.0)
    _, sig8, _, _ = episode(EIGHT, "turning", None)
    assert set(sig8.tolist()) == {-1.0, 1.0}


def test_the_wide_turning_features_are_the_turning_ones_with_s_ten_times_wider():
    """``"turning_wide"`` is ``"turning"`` but for ``s``: divided by 3e-3 m and 5e-3 rad instead of 3e-4 and
    5e-4, so that it is clipped only beyond 30 mm and 50 mrad; every other feature, sigma and the episode are
    the same (zero residual: the same closed loop)."""
    from sosmc_gym.envs.wrappers import TURNING_WIDE_OBS_NAMES, WIDE_S_FACTOR, residual_obs_names, s_scale

    turn, sig, _, info_t = episode(CCW, "turning", None)
    wide, sig_w, _, info_w = episode(CCW, "turning_wide", None)
    assert info_w["rms_r"] == info_t["rms_r"]
    np.testing.assert_array_equal(sig_w, sig)
    s_idx = [INVARIANT_OBS_NAMES.index(n) for n in ("s_r/3e-4", "sigma_s_phi/5e-4")]
    rest = [i for i in range(N_INVARIANT_OBS) if i not in s_idx]
    np.testing.assert_array_equal(wide[:, rest], turn[:, rest])
    inside = np.abs(turn[:, s_idx]) < 10.0  # turning's s not clipped there
    assert inside.any()
    assert (~inside).any()  # SOSMC alone: s passes 3e-4 m or 5e-4 rad in the start transient
    np.testing.assert_allclose(wide[:, s_idx][inside] * WIDE_S_FACTOR, turn[:, s_idx][inside], rtol=1e-6)
    assert (np.abs(wide[:, s_idx][~inside]) >= 1.0 - 1e-6).all()
    assert residual_obs_names("turning_wide") == TURNING_WIDE_OBS_NAMES
    assert [TURNING_WIDE_OBS_NAMES[i] for i in s_idx] == ["s_r/3e-3", "sigma_s_phi/5e-3"]
    assert [TURNING_WIDE_OBS_NAMES[i] for i in rest] == [INVARIANT_OBS_NAMES[i] for i in rest]
    np.testing.assert_array_equal(s_scale("turning_wide"), [3e-3, 5e-3])
    np.testing.assert_allclose(s_scale("turning_wide"), WIDE_S_FACTOR * s_scale("turning"), rtol=1e-15)
    np.testing.assert_array_equal(s_scale("turning"), [3e-4, 5e-4])
    assert make_residual_env(observation="turning_wide").obs_names == TURNING_WIDE_OBS_NAMES


def test_bad_observation_names_are_refused():
    for bad in ("scaled", "Invariant", None, 3):
        with pytest.raises(SosmcError, match="Unknown residual observation"):
            make_residual_env(observation=bad)
        with pytest.raises(SosmcError, match="Unknown residual observation"):
            RTRobotResidualVectorEnv(2, observation=bad)


# -- the symmetries ----------------------------------------------------------------------------


#: Feature tolerance of the rotation test per kind. ``"turning_wide"`` does not clip ``s`` under the linear
#: policy, which then feeds it back: a rounding difference of one float32 feature grows along that loop
#: (measured: 6e-16 at sample 300, 8e-7 at 350, 3e-5 at 400), so its features are compared more loosely; a
#: broken invariance differs by order one (the full observation below: more than 1).
ROTATION_TOL = {"invariant": 1e-6, "turning": 1e-6, "turning_wide": 1e-3}


@pytest.mark.parametrize("kind", INVARIANT_OBSERVATIONS)
def test_a_quarter_turn_rotation_is_the_same_episode(kind):
    ref, sig0, res0, info0 = episode(CCW, kind)
    rot, sig1, res1, info1 = episode(ROT90, kind)
    tol = ROTATION_TOL[kind]
    np.testing.assert_allclose(rot, ref, rtol=tol, atol=tol)
    np.testing.assert_array_equal(sig1, sig0)
    np.testing.assert_allclose(res1, res0, rtol=tol, atol=1e-3 * tol)
    for key in ("rms_r", "rms_phi"):
        assert info1[key] == pytest.approx(info0[key], rel=1e-6)
    # the full observation sees the rotation (phi, phi_d) and the clock: it is not invariant
    full0, *_ = episode(CCW, "full", None)
    full1, *_ = episode(ROT90, "full", None)
    assert np.abs(full1 - full0).max() > 1.0


def test_a_circle_around_the_axis_started_a_quarter_turn_later_is_the_same_episode():
    """The start phase of a circle around the axis is a rotation; the integrator's error control scales with
    ``|phi|`` (rtol), so its steps (not the observation) differ at its tolerance: a looser bound on the features."""
    ref, sig0, _, info0 = episode(AXIS)
    late, sig1, _, info1 = episode(AXIS90)
    assert not info0["diverged"]
    np.testing.assert_array_equal(sig1, sig0)
    np.testing.assert_allclose(late, ref, rtol=1e-4, atol=1e-4)
    for key in ("rms_r", "rms_phi"):
        assert info1[key] == pytest.approx(info0[key], rel=1e-6)


@pytest.mark.parametrize("kind", INVARIANT_OBSERVATIONS)
@pytest.mark.parametrize("base", ["sosmc", "sosmc_modified", "kelly", "pd"])
def test_the_clockwise_circle_is_the_mirrored_episode(base, kind):
    ref, sig0, res0, info0 = episode(CCW, kind, base=base)
    cw, sig1, res1, info1 = episode(CW, kind, base=base)
    np.testing.assert_allclose(cw, ref, rtol=1e-6, atol=1e-6)  # measured: equal bit for bit
    np.testing.assert_array_equal(sig1, -sig0)
    np.testing.assert_allclose(res1, res0 * [1.0, -1.0], rtol=1e-6, atol=1e-9)  # the torque residual mirrored
    for key in ("rms_r", "rms_phi"):
        assert info1[key] == pytest.approx(info0[key], rel=1e-6)
    full0, *_ = episode(CCW, "full", None, base)
    full1, *_ = episode(CW, "full", None, base)
    assert np.abs(full1 - full0).max() > 1.0  # the full observation is not mirror-invariant


# -- batched == scalar -------------------------------------------------------------------------

MIXED = [
    Context(n_revolutions=0.3).replace(**{"path.direction": -1}),
    Context(n_revolutions=0.25).replace(theta1=17.0, Ts=0.005),
    Context(n_revolutions=0.2).with_alpha(0.6).replace(**{"path.x_c": 0.0, "path.y_c": 0.5, "path.phase": 1.6}),
    Context(n_revolutions=0.35).replace(**{"sensor_r.noise_q": 1e-5, "sensor_phi.noise_q_dot": 1e-3, "delay": 2,
                                           "path.direction": -1}),
    Context(n_revolutions=0.15).replace(**{"path.period": 1.5, "friction_phi.F_v": 2.0}),
]


@pytest.mark.parametrize(("mode", "base", "kind"), [
    ("SameStep", "sosmc", "invariant"), ("NextStep", "sosmc", "invariant"), ("SameStep", "kelly", "invariant"),
    ("SameStep", "sosmc", "turning"), ("NextStep", "kelly", "turning"),
])  # fmt: skip
def test_batched_equals_scalar_bit_for_bit(mode, base, kind):
    n = len(MIXED)
    venv = RTRobotResidualVectorEnv(n, base=base, observation=kind, context=MIXED, autoreset_mode=mode)
    assert venv.single_observation_space.shape == (21,)
    assert venv.obs_names == INVARIANT_OBS_NAMES
    scalars = [ResidualAction(RTRobotEnv(context=c), base=base, observation=kind, theta_hat0=c.theta_hat0)
               for c in MIXED]  # fmt: skip
    obs, info = venv.reset(seed=3)
    for i, e in enumerate(scalars):
        o, inf = e.reset(seed=3 + i)
        np.testing.assert_array_equal(obs[i], o)
        np.testing.assert_array_equal(info["u_base"][i], inf["u_base"])
    acts = np.random.default_rng(5).uniform(-1.2, 1.2, (160, n, 2)).astype(np.float32)
    pending, ends, seen = [False] * n, 0, set()
    for t in range(160):
        sig_before = venv.sigma
        obs, r, term, trunc, info = venv.step(acts[t])
        for i, e in enumerate(scalars):
            if pending[i]:  # NextStep: this step reset the row
                o, _ = e.reset()
                rr, te, tr, pending[i] = 0.0, False, False, False
            else:
                assert e.sigma == sig_before[i]
                o, rr, te, tr, inf = e.step(acts[t, i])
                step_info = info["final_info"] if mode == "SameStep" and (te or tr) else info
                np.testing.assert_array_equal(step_info["u_residual"][i], inf["u_residual"])
                np.testing.assert_array_equal(step_info["u_base"][i], inf["u_base"])
                for key in ("reward/tracking", "reward/control", "k"):
                    assert step_info[key][i] == inf[key]
                if te or tr:
                    ends += 1
                    if mode == "SameStep":
                        np.testing.assert_array_equal(info["final_obs"][i], o)
                        o, _ = e.reset()
                    else:
                        pending[i] = True
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {t}, row {i}")
            assert (r[i], term[i], trunc[i]) == (rr, te, tr), f"step {t}, row {i}"
            assert venv.sigma[i] == e.sigma
        seen |= set(venv.sigma.tolist())
    assert ends >= 5  # several autoresets
    assert seen == {-1.0, 1.0}  # both turning senses acted on


def test_batched_default_observation_is_unchanged():
    """The default batched env is the full 26-feature task (its bit-for-bit tests: tests/test_residual_vec.py)."""
    v = RTRobotResidualVectorEnv(2)
    assert v.single_observation_space.shape == (26,)
    assert v.observation_kind == "full"
    v.reset(seed=0)
    v.step(np.ones((2, 2), dtype=np.float32))
    np.testing.assert_array_equal(v.sigma, [1.0, 1.0])


# -- the agent loader --------------------------------------------------------------------------

RES = {"base": "sosmc", "base_kwargs": {"gamma": 100.0, "alpha": 1.0}, "scale": [10.0, 20.0]}


def _meta(**wrappers) -> dict:
    return {"metadata_version": 1, "algo": "ppo", "task": "RTRobotResidual-v0", "wrappers": wrappers}


def test_metadata_observation_kinds_are_checked():
    ok = agents.parse_metadata(json.dumps(_meta(residual=RES, observation="invariant")), "m.json")
    assert agents.residual_observation(ok["wrappers"]) == "invariant"
    assert agents.residual_observation(_meta(residual=RES)["wrappers"]) == "full"
    assert agents.residual_observation(_meta(residual=None)["wrappers"]) is None
    turning = agents.parse_metadata(json.dumps(_meta(residual=RES, observation="turning")), "m.json")
    assert agents.residual_observation(turning["wrappers"]) == "turning"
    wide = agents.parse_metadata(json.dumps(_meta(residual=RES, observation="turning_wide")), "m.json")
    assert agents.residual_observation(wide["wrappers"]) == "turning_wide"
    kinds = r"\['full', 'invariant', 'turning', 'turning_wide'\]"
    with pytest.raises(SosmcError, match=r"of a residual agent must be one of " + kinds):
        agents.parse_metadata(json.dumps(_meta(residual=RES, observation="scaled")), "m.json")
    with pytest.raises(SosmcError, match=r"of a direct agent must be one of \['scaled', 'raw'\]"):
        agents.parse_metadata(json.dumps(_meta(residual=None, observation="invariant")), "m.json")


@pytest.mark.parametrize("kind", INVARIANT_OBSERVATIONS)
def test_wrap_for_task_and_the_batched_env_use_the_invariant_observation(kind):
    from sosmc_gym.bench.suite2.batch import agent_vector_env

    wrappers = {"residual": RES, "observation": kind}
    env = agents.wrap_for_task(RTRobotEnv(), wrappers)
    assert isinstance(env, ResidualAction)
    assert env.observation_kind == kind
    assert env.observation_space.shape == (21,)
    assert agents.wrap_for_task(env, wrappers) is env  # already wrapped the right way
    with pytest.raises(SosmcError, match=f"'full' observation, but the agent acts on the '{kind}' one"):
        agents.wrap_for_task(make_residual_env(), wrappers)
    full = agents.wrap_for_task(RTRobotEnv(), {"residual": RES})
    assert full.observation_kind == "full"
    fake = SimpleNamespace(metadata=_meta(**wrappers))
    venv = agent_vector_env(fake, [Context(), CW])
    assert venv.observation_kind == kind
    assert venv.single_observation_space.shape == (21,)
    assert agent_vector_env(SimpleNamespace(metadata=_meta(residual=RES)), [Context()]).observation_kind == "full"


def test_infer_task_knows_the_invariant_shape():
    model = SimpleNamespace(observation_space=spaces.Box(-10, 10, (21,), np.float32),
                            action_space=spaces.Box(-1, 1, (2,), np.float32))  # fmt: skip
    env_id, wrappers = agents.infer_task(model, "m.zip")
    assert env_id == "RTRobotResidual-v0"
    assert wrappers["observation"] == "invariant"
    assert wrappers["residual"]["base"] == "sosmc"
    assert agents.infer_task(model, "m.zip", env_id="RTRobotResidual-v0")[1] == wrappers
    model26 = SimpleNamespace(observation_space=spaces.Box(-10, 10, (26,), np.float32),
                              action_space=spaces.Box(-1, 1, (2,), np.float32))  # fmt: skip
    assert "observation" not in agents.infer_task(model26, "m.zip")[1]  # the full one, as before


@pytest.mark.slow
def test_an_invariant_sb3_agent_loads_and_its_leaderboard_rms_is_the_scalar_envs(tmp_path):
    """(slow: torch) An untrained PPO on the invariant task: load_agent, evaluate, the suite-2.0 leaderboard."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from sosmc_gym import evaluate
    from sosmc_gym.bench.leaderboard import suite2 as lb2
    from sosmc_gym.bench.leaderboard.policies import PolicySpec, single_thread_torch

    single_thread_torch()
    model = PPO("MlpPolicy", make_residual_env(observation="invariant"), n_steps=64, batch_size=32, seed=0,
                device="cpu")  # fmt: skip
    model.save(tmp_path / "inv.zip")
    meta = _meta(residual=RES, observation="invariant") | {"exposure": {"trained_on": [], "selected_on": []}}
    (tmp_path / "inv.json").write_text(json.dumps(meta), encoding="utf-8")
    agent = agents.load_agent(tmp_path / "inv.zip")
    assert agent.is_residual
    assert agent.wrappers["observation"] == "invariant"
    # the scalar env stepped by hand with the agent's deterministic action
    env = agent.wrap_env(RTRobotEnv())
    assert env.observation_space.shape == (21,)
    o, _ = env.reset(seed=0)
    while True:
        a, _ = agent.predict(o, deterministic=True)
        o, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert not info["diverged"]
    res = evaluate(agent, seed=0)  # suite 1.0 and plot: the scalar path through wrap_env
    assert res.rms_r == pytest.approx(info["rms_r"], rel=1e-3)
    board = lb2.run_suite2([PolicySpec("RL inv", "agent", str(tmp_path / "inv.zip"))], sets=["nominal"], jobs=1)
    (draw,) = board.results["RL inv"]["nominal"]
    assert draw["rms_r"] == pytest.approx(info["rms_r"], rel=1e-3)  # torch: batched predict, loose
    assert draw["rms_phi"] == pytest.approx(info["rms_phi"], rel=1e-3)
