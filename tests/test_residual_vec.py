"""The native batched residual and direct envs equal the scalar wrappers bit for bit (issue 15)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sosmc_gym  # noqa: F401  (registrations)
from sosmc_gym import AdaptiveSOSMC, Context, ContextSpace, Kelly, RTRobotEnv, Uniform
from sosmc_gym.controllers.base import command_to_action
from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv, RTRobotScaledVectorEnv
from sosmc_gym.envs.wrappers import ResidualAction, ScaledObservation, make_base_controller
from sosmc_gym.errors import SosmcError

#: Short episodes so that a test crosses several autoresets quickly.
MIXED = [
    Context(n_revolutions=0.3),
    Context(n_revolutions=0.25).replace(theta1=17.0, Ts=0.005),
    Context(n_revolutions=0.2).with_alpha(0.6).replace(**{"motor_r.L": 8e-3}),
    Context(n_revolutions=0.35).replace(**{"sensor_r.noise_q": 1e-5, "sensor_phi.noise_q_dot": 1e-3,
                                           "sensor_r.quantization": 1e-5, "delay": 2, "u_max.r": 120.0}),
    Context(n_revolutions=0.15).replace(**{"path.period": 1.5, "friction_phi.F_v": 2.0}),
]


def _scalar(ctx: Context, base: str = "sosmc", make=None) -> gym.Env:
    env = RTRobotEnv(context=ctx)
    if make is not None:
        return make(env)
    return ResidualAction(env, base=base, theta_hat0=ctx.theta_hat0)


def _rebase(env: ResidualAction, base: str, ctx: Context) -> None:
    """The scalar wrapper's base controller for a new context (the batched env follows context.theta_hat0)."""
    env.base_controller = make_base_controller(base, theta_hat0=ctx.theta_hat0)
    env.base_controller.bind_env(env.unwrapped)


def _run_side_by_side(venv, scalars, steps, actions, rebase=None):
    """Step the batched env and the scalar envs (reset as a vector env resets them) and compare everything."""
    n = venv.num_envs
    same = venv.autoreset_mode.value == "SameStep"
    obs, info = venv.reset(seed=7)
    for i, e in enumerate(scalars):
        if rebase is not None:
            rebase(e, venv.contexts[i])
        o, inf = e.reset(seed=7 + i, options={"context": venv.contexts[i]})
        np.testing.assert_array_equal(obs[i], o)
        if "u_base" in inf:
            np.testing.assert_array_equal(info["u_base"][i], inf["u_base"])
    pending = [False] * n
    ends = 0
    for t in range(steps):
        a = actions(t)
        obs, r, term, trunc, info = venv.step(a)
        for i, e in enumerate(scalars):
            if pending[i]:  # NextStep: this step reset the row
                o, inf = e.reset()
                rr, te, tr = 0.0, False, False
                pending[i] = False
            else:
                o, rr, te, tr, inf = e.step(a[i])
                step_info = info["final_info"] if same and (te or tr) else info  # SameStep: the step's info
                if "u_base" in inf:
                    np.testing.assert_array_equal(step_info["u_base"][i], inf["u_base"])
                    np.testing.assert_array_equal(step_info["u_residual"][i], inf["u_residual"])
                for key in ("reward/tracking", "reward/control", "k"):
                    assert step_info[key][i] == inf[key]
                if te or tr:
                    ends += 1
                    if same:
                        np.testing.assert_array_equal(info["final_obs"][i], o)
                        rms = info["final_info"]["rms_r"][i]
                        want = np.nan if inf["rms_r"] is None else inf["rms_r"]
                        # the metric is the batched env's (its window sums), equal to the scalar's to rounding
                        np.testing.assert_allclose(rms, want, rtol=1e-12, err_msg=f"step {t}, row {i}")
                        if rebase is not None:
                            rebase(e, venv.contexts[i])
                        o, inf = e.reset(options={"context": venv.contexts[i]})
                    else:
                        pending[i] = True
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {t}, row {i}")
            assert (r[i], term[i], trunc[i]) == (rr, te, tr), f"step {t}, row {i}"
    return ends


@pytest.mark.parametrize(("mode", "base", "steps"), [
    ("SameStep", "sosmc", 200), ("NextStep", "sosmc", 200), ("SameStep", "kelly", 100), ("NextStep", "pd", 100),
    ("SameStep", "sosmc_modified", 100),
])  # fmt: skip
def test_random_residuals_mixed_contexts_equal_scalar_envs(mode, base, steps):
    venv = RTRobotResidualVectorEnv(len(MIXED), base=base, context=MIXED, autoreset_mode=mode)
    scalars = [_scalar(c, base) for c in MIXED]
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1.3, 1.3, (steps, len(MIXED), 2)).astype(np.float32)
    ends = _run_side_by_side(venv, scalars, steps, lambda t: acts[t])
    assert ends >= steps // 30  # several autoresets


def test_zero_residual_is_the_base_controller_bit_for_bit():
    venv = RTRobotResidualVectorEnv(len(MIXED), context=MIXED, autoreset_mode="SameStep")
    scalars = [_scalar(c) for c in MIXED]
    zero = np.zeros((len(MIXED), 2), dtype=np.float32)
    _run_side_by_side(venv, scalars, 150, lambda t: zero)
    # and the base controller alone on a default row: its actions are the env's inner actions
    v1 = RTRobotResidualVectorEnv(2)
    v1.reset(seed=0)
    ctrl = AdaptiveSOSMC(gamma=100)
    ref = RTRobotEnv()
    o, _ = ref.reset(seed=0)
    for _ in range(50):
        u = ctrl.compute(o)
        np.testing.assert_array_equal(v1.u_base[0], u)
        o, *_ = ref.step(command_to_action(u, ref.u_max))
        v1.step(np.zeros((2, 2), dtype=np.float32))


def test_context_space_resamples_each_row_at_its_resets_and_equals_scalar_envs():
    space = ContextSpace({"theta1": Uniform(13.0, 18.0), "alpha": Uniform(0.6, 1.4), "path.period": Uniform(1.5, 2.5),
                          "sensor_r.noise_q": Uniform(0.0, 1e-5)}, base=Context(n_revolutions=0.2))  # fmt: skip
    venv = RTRobotResidualVectorEnv(3, context_space=space, autoreset_mode="SameStep")
    scalars = [_scalar(Context()) for _ in range(3)]
    seen: list[set] = [set() for _ in range(3)]

    def acts(t):
        for i, c in enumerate(venv.contexts):
            seen[i].add(c)
        return np.full((3, 2), 0.3 * np.sin(t / 7.0), dtype=np.float32)

    _run_side_by_side(venv, scalars, 130, acts, rebase=lambda e, c: _rebase(e, "sosmc", c))
    assert all(len(s) >= 3 for s in seen)  # a new context at every episode
    assert all(space.contains(c) for s in seen for c in s)
    np.testing.assert_array_equal(venv.theta_hat0, np.stack([c.theta_hat0 for c in venv.contexts]))
    # reproducible: the same seed draws the same contexts
    v2 = RTRobotResidualVectorEnv(3, context_space=space, autoreset_mode="SameStep")
    v2.reset(seed=7)
    v3 = RTRobotResidualVectorEnv(3, context_space=space, autoreset_mode="SameStep")
    v3.reset(seed=7)
    assert v2.contexts == v3.contexts
    assert len(set(v2.contexts)) == 3  # rows draw independently


def test_scaled_vector_env_equals_scaled_observation():
    venv = RTRobotScaledVectorEnv(len(MIXED), context=MIXED, autoreset_mode="SameStep")
    scalars = [_scalar(c, make=ScaledObservation) for c in MIXED]
    rng = np.random.default_rng(2)
    acts = rng.uniform(-0.05, 0.05, (150, len(MIXED), 2)).astype(np.float32)
    _run_side_by_side(venv, scalars, 150, lambda t: acts[t])


def test_make_vec_entry_point_and_spaces():
    envs = gym.make_vec("RTRobotResidual-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(envs, RTRobotResidualVectorEnv)
    assert envs.observation_space.shape == (4, 26)
    assert envs.action_space.shape == (4, 2)
    obs, info = envs.reset(seed=0)
    ref, _ = gym.make("RTRobotResidual-v0").reset(seed=0)
    np.testing.assert_array_equal(obs[0], ref)
    assert info["u_base"].shape == (4, 2)


def test_bad_arguments_are_refused_with_a_clear_message():
    space = ContextSpace({"theta1": Uniform(13.0, 18.0)})
    with pytest.raises(SosmcError, match="SameStep"):
        RTRobotResidualVectorEnv(2, context_space=space)
    with pytest.raises(TypeError, match="context_space"):
        RTRobotResidualVectorEnv(2, context_space=3.0, autoreset_mode="SameStep")
    with pytest.raises(SosmcError, match="num_envs=2 entries"):
        RTRobotResidualVectorEnv(2, context_space=[space], autoreset_mode="SameStep")
    with pytest.raises(SosmcError, match="scale"):
        RTRobotResidualVectorEnv(2, scale=(0.0, 1.0))
    with pytest.raises(SosmcError, match="Unknown base controller"):
        RTRobotResidualVectorEnv(2, base="lqr")

    class Custom(Kelly):
        pass

    RTRobotResidualVectorEnv(1, base=Custom())  # a subclass of a known law runs that law's kernel
    env = RTRobotResidualVectorEnv(2)
    with pytest.raises(SosmcError, match="reset"):
        env.step(np.zeros((2, 2), dtype=np.float32))
    env.reset(seed=0)
    with pytest.raises(SosmcError, match="finite"):
        env.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(SosmcError, match="shape"):
        env.step(np.zeros((3, 2)))


def test_alpha_fixes_every_rows_initial_estimate():
    env = RTRobotResidualVectorEnv(2, alpha=0.5, context=[Context(), Context().with_alpha(2.0)])
    np.testing.assert_array_equal(env.theta_hat0, 0.5 * np.array([[15.0, 5.0, 25 / 3]] * 2))
    env = RTRobotResidualVectorEnv(2, context=[Context(), Context().with_alpha(2.0)])
    np.testing.assert_array_equal(env.theta_hat0[1], Context().with_alpha(2.0).theta_hat0)


def test_sb3_residual_adapter_equals_dummy_vec_env_with_vec_monitor():
    """The native SB3 path steps like DummyVecEnv + VecMonitor over scalar residual envs, episodes included."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from sosmc_gym.envs.sb3_vec import make_sb3_residual_vec_env

    ctxs = MIXED[:4]
    ours = make_sb3_residual_vec_env(4, seed=3, stagger=False, context=ctxs)
    ref = VecMonitor(DummyVecEnv([lambda c=c: _scalar(c) for c in ctxs]))
    ref.seed(3)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(100):
        a = rng.uniform(-1.0, 1.0, (4, 2)).astype(np.float32)
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = ref.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for i in np.flatnonzero(d1):
            n_done += 1
            np.testing.assert_array_equal(i1[i]["terminal_observation"], i2[i]["terminal_observation"])
            assert i1[i]["TimeLimit.truncated"] == i2[i]["TimeLimit.truncated"]
            assert i1[i]["episode"]["l"] == i2[i]["episode"]["l"]
            # VecMonitor sums float32 rewards, the adapter float64 ones
            assert i1[i]["episode"]["r"] == pytest.approx(float(i2[i]["episode"]["r"]), rel=1e-5)
    assert n_done >= 4


def test_sb3_adapter_logs_episodes_without_vec_monitor_and_takes_a_training_reward():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from sosmc_gym.envs.sb3_vec import make_sb3_residual_vec_env, sb3_vec_env

    venv = make_sb3_residual_vec_env(8, seed=0, stagger=False, context=Context(n_revolutions=0.25), reward_clip=20.0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert len(model.ep_info_buffer) >= 8  # rollout/ep_rew_mean is logged
    assert all(ep["l"] == 50 for ep in model.ep_info_buffer)
    plain = sb3_vec_env(RTRobotResidualVectorEnv(2, autoreset_mode="SameStep"), seed=0, monitor=False,
                        reward_fn=lambda v, r, te, tr, info: np.full(v.num_envs, -1.0))  # fmt: skip
    plain.reset()
    _, r, _, _ = plain.step(np.zeros((2, 2), dtype=np.float32))
    np.testing.assert_array_equal(r, [-1.0, -1.0])
    with pytest.raises(ValueError, match="SameStep"):
        sb3_vec_env(RTRobotResidualVectorEnv(2))
