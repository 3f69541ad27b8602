"""Contexts in the environments (issue 13): every feature per row, bit for bit the scalar env's.

The batched env with one random context per row (path kind, direction, phase, period, sample time,
horizon, delay, friction, disturbance, unequal motors, actuator limit, initial offset, noise) equals
scalar envs with those contexts in a ``SyncVectorEnv``; a delay shifts the observation sequence by
exactly its samples; equal per-joint motors are the one-motor plant bit for bit.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import sosmc_gym
from sosmc_gym import Choice, Context, ContextSpace, LogUniform, PlantParams, RTRobotEnv, Uniform
from sosmc_gym.envs.vector_env import RTRobotVectorEnv
from sosmc_gym.sim.dynamics import X_PHI, X_PHI_DOT, X_R, X_R_DOT
from sosmc_gym.sim.kernel import O_Q, O_Q_D, O_Q_DOT, O_QBAR, O_QBAR_DOT

PHYSICS = {
    "motor_r.tau_e": LogUniform(1e-3, 6e-3),
    "motor_phi.R": Uniform(1.2, 2.0),
    "motor_phi.k_m": Uniform(0.06, 0.08),
    "friction_r.F_v": Choice((0.0, 5.0)),
    "friction_phi.F_c": Choice((0.0, 0.5)),
    "disturbance_r.d0": Choice((0.0, 2.0)),
    "disturbance_phi.d1": Choice((0.0, 1.0)),
    "disturbance_phi.f_d": Uniform(0.2, 2.0),
    "payload": Uniform(0.0, 2.0),
    "delay": Choice((0, 1, 2, 3)),
    "u_max.r": Uniform(150.0, 300.0),
    "dq0.r": Uniform(-0.01, 0.01),
    "q_dot0.phi": Uniform(-0.05, 0.05),
    "Ts": Choice((0.01, 0.005, 0.008)),
    "n_revolutions": Choice((0.25, 1.1)),  # 1.1: the metric window is the last revolution, k0 > 0
}
PATHS = [
    {"path.kind": "circle", "path.direction": Choice((1, -1)), "path.phase": Uniform(-3.0, 3.0),
     "path.period": Uniform(1.0, 1.6)},
    {"path.kind": "figure_eight", "path.period": Uniform(1.8, 2.4)},
    {"path.kind": "lissajous", "path.a_y": Uniform(0.1, 0.2), "path.w_y": Uniform(2.0, 4.0)},
]  # fmt: skip


def mixed_contexts(n_per_kind: int, seed: int, noise: bool = False) -> list[Context]:
    """Random contexts of every path kind, each feature of PHYSICS drawn per context."""
    out: list[Context] = []
    for j, path in enumerate(PATHS):
        ranges = {**PHYSICS, **path}
        if noise:
            ranges["sensor_r.noise_q"] = Choice((0.0, 1e-5))
            ranges["sensor_phi.quantization"] = Choice((0.0, 1e-5))
        out += ContextSpace(ranges).sample(n_per_kind, seed + j)
    return out


def _feedback(obs: np.ndarray, contexts: list[Context]) -> np.ndarray:
    """A PD law on the observed errors, scaled by each row's u_max: a pure function of the observation."""
    e = obs[:, O_QBAR : O_QBAR + 2].astype(np.float64)
    e_dot = obs[:, O_QBAR_DOT : O_QBAR_DOT + 2].astype(np.float64)
    u = np.array([15.0, 8.0]) * (400.0 * e + 40.0 * e_dot)
    u_max = np.array([c.u_max for c in contexts])
    return np.clip(u / u_max, -1.0, 1.0)


STEP_KEYS = ("t", "k", "q_d", "qbar", "u", "f", "n_rhs_evals", "diverged", "reward/tracking", "reward/control")


def _assert_step_equal(i_s: dict, i_v: dict, where: str) -> None:
    for key in STEP_KEYS:
        if key not in i_s:
            continue
        mask = i_s["_" + key]
        np.testing.assert_array_equal(i_v["_" + key], mask, err_msg=f"{where}: mask of {key}")
        for i in np.flatnonzero(mask):
            np.testing.assert_array_equal(np.asarray(i_v[key][i]), np.asarray(i_s[key][i]), err_msg=f"{where} {key}")
    if "rms_r" in i_s:
        for i in np.flatnonzero(i_s["_rms_r"]):
            for key in ("rms_r", "rms_phi"):
                a, b = i_s[key][i], i_v[key][i]
                # the scalar env sums the recorded window, the batch accumulates it sample by sample
                if a is None or np.isnan(a):
                    assert np.isnan(b), f"{where} {key}[{i}]"
                else:
                    assert a == pytest.approx(b, rel=1e-12), f"{where} {key}[{i}]"
            assert i_s["reason"][i] == i_v["reason"][i]


@pytest.mark.parametrize(("mode", "noise"), [(AutoresetMode.NEXT_STEP, False), (AutoresetMode.SAME_STEP, True)])
def test_random_mixed_contexts_equal_scalar_envs_bit_for_bit(mode: AutoresetMode, noise: bool) -> None:
    contexts = mixed_contexts(4, seed=3, noise=noise)
    n = len(contexts)
    assert len({(c.Ts, c.n_steps, c.delay, c.path.kind) for c in contexts}) > 6  # the rows really differ
    assert any(c.plant_vector()[12:18:2].any() or c.disturbance_r.d0 for c in contexts)  # friction/disturbance rows
    assert any(c.delay == 0 for c in contexts)
    assert any(c.delay == 3 for c in contexts)
    sync = SyncVectorEnv([lambda c=c: RTRobotEnv(context=c) for c in contexts], autoreset_mode=mode)
    vec = RTRobotVectorEnv(num_envs=n, context=contexts, autoreset_mode=mode)
    assert vec.contexts == tuple(contexts)
    with pytest.raises(AttributeError, match="the rows differ in Ts"):
        _ = vec.Ts
    assert not hasattr(vec, "n_steps")
    o_s, i_s = sync.reset(seed=5)
    o_v, i_v = vec.reset(seed=5)
    np.testing.assert_array_equal(o_v, o_s)
    rng = np.random.default_rng(0)
    random_rows = np.arange(n) % 5 == 4  # these diverge and terminate
    ends = windows_checked = 0
    for t in range(260):
        a = _feedback(o_v, contexts)
        a[random_rows] = rng.uniform(-1.0, 1.0, (int(random_rows.sum()), 2))
        o_s, r_s, te_s, tr_s, i_s = sync.step(a.copy())
        o_v, r_v, te_v, tr_v, i_v = vec.step(a.copy())
        where = f"step {t}"
        np.testing.assert_array_equal(o_v, o_s, err_msg=where)
        np.testing.assert_array_equal(r_v, r_s, err_msg=where)
        np.testing.assert_array_equal(te_v, te_s, err_msg=where)
        np.testing.assert_array_equal(tr_v, tr_s, err_msg=where)
        _assert_step_equal(i_s, i_v, where)
        if mode == AutoresetMode.SAME_STEP:
            for i in np.flatnonzero(i_s.get("_final_obs", np.zeros(n, bool))):
                np.testing.assert_array_equal(i_v["final_obs"][i], i_s["final_obs"][i])
        ends += int((te_v | tr_v).sum())
        done_rows = np.flatnonzero(tr_v)
        windows_checked += sum(1 for i in done_rows if contexts[i].n_steps > contexts[i].window_steps)
    assert ends > n  # several episodes per row, of different lengths
    assert windows_checked > 0  # episodes whose metric window starts after sample 0 were compared
    assert np.isfinite(o_v).all()


def test_contexts_change_at_reset_per_row() -> None:
    a, b = mixed_contexts(1, seed=8)[:2]
    vec = RTRobotVectorEnv(num_envs=3, context=a)
    vec.reset(seed=0)
    mask = np.array([False, True, False])
    vec.reset(seed=0, options={"context": b, "reset_mask": mask})
    assert vec.contexts == (a, b, a)
    scalar_a, scalar_b = RTRobotEnv(context=a), RTRobotEnv(context=b)
    oa, _ = scalar_a.reset(seed=0)
    ob, _ = scalar_b.reset(seed=1)
    act = np.full((3, 2), 0.02)
    for _ in range(30):
        o_v, *_ = vec.step(act)
        oa, *_ = scalar_a.step(act[0])
        ob, *_ = scalar_b.step(act[1])
    np.testing.assert_array_equal(o_v[0], oa)
    np.testing.assert_array_equal(o_v[1], ob)
    # the scalar env: reset(options={"context": ...}) switches the task of this and later episodes
    env = RTRobotEnv()
    env.reset(seed=0, options={"context": b})
    assert env.context == b
    assert env.n_steps == b.n_steps
    assert env.Ts == b.Ts
    fresh = RTRobotEnv(context=b)
    fresh.reset(seed=0)
    for _ in range(20):
        np.testing.assert_array_equal(env.step(act[0])[0], fresh.step(act[0])[0])
    env.reset(seed=0)
    assert env.context == b


@pytest.mark.parametrize("delay", [1, 3])
def test_a_delay_of_k_samples_shifts_the_observations_by_exactly_k(delay: int) -> None:
    """Open loop (the same actions): the plant is the same, and the delayed env observes q, q_dot of sample
    max(k - d, 0) while its reference entries are those of sample k (SPEC section 7)."""
    base = Context().replace(**{"sensor_r.noise_q": 1e-5, "sensor_phi.quantization": 1e-5})
    plain, late = RTRobotEnv(context=base), RTRobotEnv(context=base.replace(delay=delay))
    rng = np.random.default_rng(2)
    actions = rng.uniform(-0.02, 0.02, (120, 2))
    o0, _ = plain.reset(seed=4)
    o1, _ = late.reset(seed=4)
    obs0, obs1 = [o0], [o1]
    for a in actions:
        o0, _, te0, tr0, _ = plain.step(a)
        o1, _, te1, tr1, _ = late.step(a)
        obs0.append(o0)
        obs1.append(o1)
        np.testing.assert_array_equal(late.state, plain.state)  # the plant does not see the delay
        assert (te0, tr0) == (te1, tr1)
        if te0 or tr0:
            break
    assert len(obs0) > 30
    obs0, obs1 = np.array(obs0), np.array(obs1)
    meas = slice(O_Q, O_Q_DOT + 2)
    for k in range(len(obs1)):
        kd = max(k - delay, 0)
        np.testing.assert_array_equal(obs1[k, meas], obs0[kd, meas], err_msg=f"k={k}")
        np.testing.assert_array_equal(obs1[k, O_Q_D : O_Q_D + 6], obs0[k, O_Q_D : O_Q_D + 6])
        q_d = late.reference_table[k, 0:4]
        m = obs0[kd, meas].astype(np.float64)
        np.testing.assert_allclose(obs1[k, O_QBAR : O_QBAR + 4], (q_d - m).astype(np.float32), rtol=0, atol=1e-6)
    assert not np.array_equal(obs1[delay + 5 :, meas], obs0[delay + 5 :, meas])


def test_equal_per_joint_motors_are_the_one_motor_plant_bit_for_bit() -> None:
    plant = PlantParams().with_tau_e(0.006).with_tau_m(0.012)
    ctx = Context().replace(**{"motor_r.tau_e": 0.006, "motor_phi.tau_e": 0.006, "motor_r.tau_m": 0.012,
                               "motor_phi.tau_m": 0.012})  # fmt: skip
    np.testing.assert_array_equal(ctx.plant_vector(), plant.as_array())
    a = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0), context=ctx)
    b = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0), plant=plant)
    assert (a.rms_r, a.rms_phi, a.n_rhs_evals) == (b.rms_r, b.rms_phi, b.n_rhs_evals)
    # a different rotational motor is a different plant
    c = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0), context=ctx.replace(**{"motor_phi.tau_e": 0.012}))
    assert c.rms_phi != b.rms_phi


def test_initial_offset_actuator_limit_and_metric_window_of_any_period() -> None:
    ctx = Context().replace(**{"dq0.r": 0.01, "dq0.phi": -0.02, "q_dot0.r": 0.1, "q_dot0.phi": 0.3,
                               "u_max.r": 80.0, "u_max.phi": 300.0, "path.period": 1.995})  # fmt: skip
    env = RTRobotEnv(context=ctx)
    env.reset(seed=0)
    x = env.state
    q_d0 = env.reference_table[0]
    assert (x[X_R], x[X_PHI]) == (q_d0[0] + 0.01, q_d0[1] - 0.02)
    assert (x[X_R_DOT], x[X_PHI_DOT]) == (0.1, 0.3)
    _, _, _, _, info = env.step(np.array([1.7, -0.5]))
    np.testing.assert_array_equal(info["u"], [80.0, -150.0])  # clip(a, -1, 1) * u_max
    # 1.995 s is 199.5 samples: the episode has round(2 * 199.5) = 399 samples, the window the last 199
    assert (ctx.n_steps, ctx.window_steps) == (399, 199)
    ctrl = sosmc_gym.AdaptiveSOSMC(gamma=100.0, u_max=ctx.u_max)
    res = sosmc_gym.evaluate(ctrl, context=ctx)
    err = res.series["err"]
    assert res.rms_r == pytest.approx(float(np.sqrt(np.mean(err[200:399, 0] ** 2))), rel=1e-12)


def test_gym_make_takes_a_context() -> None:
    ctx = Context().replace(delay=1, **{"friction_r.F_v": 2.0})
    env = gym.make("RTRobot-v0", context=ctx)
    assert env.unwrapped.context == ctx
    envs = gym.make_vec("RTRobot-v0", num_envs=2, vectorization_mode="vector_entry_point", context=[ctx, Context()])
    assert envs.unwrapped.contexts == (ctx, Context())
    with pytest.raises(ValueError, match=r"give either context= or the keywords \['Ts'\]"):
        RTRobotEnv(context=ctx, Ts=0.01)
    with pytest.raises(ValueError, match="context must be a"):
        RTRobotEnv(context={"delay": 1})
    with pytest.raises(ValueError, match="sequence of num_envs=3 Contexts"):
        RTRobotVectorEnv(num_envs=3, context=[ctx, ctx])


def test_the_task_is_invariant_under_a_rotation_about_the_axis() -> None:
    """phi does not enter the dynamics: the nominal circle turned by pi about the rotation axis (centre (-0.5, 0),
    start phase pi, crossing the negative x axis where atan2 jumps) gives the nominal RMS, and a circle around the
    axis (phi_d growing by 2 pi per revolution) is tracked: the reference's phi_d is continuous."""
    nominal = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0))
    turned = Context().replace(**{"path.x_c": -0.5, "path.phase": float(np.pi)})
    env = RTRobotEnv(context=turned)
    assert np.all(np.abs(np.diff(env.reference_table[:, 1])) < 0.1)  # no 2 pi jump at the negative x axis
    res = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0), context=turned)
    assert res.rms_r == pytest.approx(nominal.rms_r, rel=1e-9)
    assert res.rms_phi == pytest.approx(nominal.rms_phi, rel=1e-9)
    around = Context().replace(**{"path.x_c": 0.1})  # |centre| < radius: the circle encloses the axis
    table = RTRobotEnv(context=around).reference_table
    assert table[-1, 1] - table[0, 1] == pytest.approx(2 * 2 * np.pi, rel=1e-12)  # two revolutions of phi_d
    res = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0), context=around)
    assert not res.diverged
    assert res.rms < 1e-4
    with pytest.raises(ValueError, match="r_d reaches 0 m"):  # through the axis: refused
        Context().replace(**{"path.x_c": 0.25})


def test_reset_with_a_rigid_plant_is_the_rigid_plant_in_both_envs() -> None:
    """reset(options={"plant": PlantParams(rigid=True)}) switches the motor model (unless rigid= was given)."""
    rigid = PlantParams(rigid=True)
    scalar = RTRobotEnv()
    scalar.reset(seed=0, options={"plant": rigid})
    assert scalar.rigid
    vec = RTRobotVectorEnv(num_envs=1)
    vec.reset(seed=0, options={"plant": rigid})
    act = np.array([0.5, 0.5])
    for _ in range(5):
        o_s, _, _, _, i_s = scalar.step(act)
        o_v, _, _, _, i_v = vec.step(act[None, :])
        np.testing.assert_array_equal(o_v[0], o_s)
        np.testing.assert_array_equal(i_s["f"], i_s["u"])  # rigid: the delivered force is the command
        np.testing.assert_array_equal(i_v["f"][0], i_s["f"])
    fixed = RTRobotEnv(rigid=False)  # rigid= given: the plant's flag does not override it
    fixed.reset(seed=0, options={"plant": rigid})
    assert not fixed.rigid


def test_the_dop853_reference_tracks_a_circle_around_the_axis_as_the_env_does() -> None:
    from sosmc_gym.bench.reference_sim import simulate_dop853

    ctx = Context(n_revolutions=1.0).replace(**{"path.x_c": 0.0, "path.radius": 0.5, "path.period": 4.0})
    env_res = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0), context=ctx)
    rms_r, rms_phi = simulate_dop853(sosmc_gym.AdaptiveSOSMC(gamma=100.0), context=ctx)
    assert rms_r is not None
    assert rms_phi == pytest.approx(env_res.rms_phi, rel=1e-3)
    assert rms_r == pytest.approx(env_res.rms_r, rel=1e-3, abs=1e-9)


def test_a_context_with_unequal_motors_renders_and_plots() -> None:
    """The renderer and the diagnostics read the env's rigid flag and the context, not a one-motor PlantParams."""
    pytest.importorskip("matplotlib")
    from sosmc_gym.bench.plotting import rollout_with_internals

    ctx = Context().replace(**{"motor_phi.L": 6e-3})
    env = RTRobotEnv(context=ctx, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(2))
    frame = env.render()
    assert frame.ndim == 3
    env.close()
    ro = rollout_with_internals(sosmc_gym.AdaptiveSOSMC(gamma=100.0), env=RTRobotEnv(context=ctx))
    np.testing.assert_array_equal(ro.plant.theta, ctx.theta)


def test_evaluate_cli_takes_a_context_file(tmp_path, capsys) -> None:
    import json

    from sosmc_gym.cli import main

    ctx = Context().replace(**{"friction_r.F_v": 20.0, "theta_hat0.theta2": 6.0})  # one component wrong
    path = tmp_path / "task.json"
    path.write_text(ctx.to_json())
    assert main(["evaluate", "-c", "sosmc", "--gamma", "100", "--context", str(path), "--json"]) == 0
    row = json.loads(capsys.readouterr().out)[0]
    ref = sosmc_gym.evaluate(sosmc_gym.AdaptiveSOSMC(gamma=100.0, theta_hat0=ctx.theta_hat0), context=ctx)
    assert (row["rms_r"], row["rms_phi"]) == (ref.rms_r, ref.rms_phi)
    assert row["theta_hat0"] == list(ctx.theta_hat0)
    for bad in (["--context", str(path), "--tau-e", "0.01"], ["--context", str(tmp_path / "missing.json")]):
        assert main(["evaluate", "-c", "sosmc", *bad]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1
        assert "--tau-e" in err or "missing.json" in err


def test_scaled_observation_follows_a_context_switched_at_reset() -> None:
    """The direct agents' phase features use the period of the current episode's path."""
    from sosmc_gym.envs.wrappers import ScaledObservation

    fast = Context().replace(**{"path.period": 1.5})
    switched = ScaledObservation(RTRobotEnv())
    switched.reset(seed=0, options={"context": fast})
    fresh = ScaledObservation(RTRobotEnv(context=fast))
    fresh.reset(seed=0)
    for _ in range(40):
        a = np.array([0.01, 0.02])
        np.testing.assert_array_equal(switched.step(a)[0], fresh.step(a)[0])
