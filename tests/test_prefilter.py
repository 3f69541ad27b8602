"""Soft start (SPEC section 9): the prefilter's math, its wrappers, and what it buys a high-gain loop.

The math: ``e_0(0) = dq`` and ``e_0'(0) = dv`` exactly (so the filtered reference starts at the measured
state), the derivatives against finite differences, the critically damped decay at the chosen rate. The
wrappers: zero offsets leave the wrapped policy bit for bit alone, the env's reference and metric are never
touched, batched rows are independent, the env-side form beneath a residual wrapper equals the policy-side form.
The behaviour: SOSMC with the recorded tuned gains on a circle started a quarter turn later saturates and fails
without the soft start and tracks to a few um with it.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from sosmc_gym.controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly
from sosmc_gym.controllers.prefilter import (
    SoftStartFilter,
    check_lam,
    filtered_observation,
    filtered_reference,
    initial_offsets,
    start_error,
)
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.envs.evaluation import evaluate
from sosmc_gym.envs.soft_start import SoftStart, SoftStartObservation
from sosmc_gym.envs.vector_env import RTRobotVectorEnv
from sosmc_gym.envs.wrappers import ResidualAction, ScaledObservation
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context
from sosmc_gym.sim.kernel import O_Q, O_Q_D, O_Q_DDOT_D, O_Q_DOT, O_Q_DOT_D, O_QBAR, O_QBAR_DOT
from sosmc_gym.sim.params import GainParams

#: The recorded "SOSMC tuned" gains (sosmc_gym/bench/tuning/data/sosmc_tuned.json, trial 936), rounded: high
#: position gains (K_p about 1600 1/s^2) that the start's velocity step drives into the actuator limit.
TUNED_GAINS = GainParams(K_p=(1580.79, 1586.34), K_d=(40.838, 17.706), Omega=(40.695, 1165.28),
                         Lambda=(1.35005, 4.08209), K_s=(45.409, 55.896), Phi=(0.287395, 0.342873))  # fmt: skip
TUNED_GAMMA = 0.114247
#: The recorded "modified SOSMC tuned" gains (sosmc_gym/bench/tuning/data/sosmc_modified_tuned.json, trial 995),
#: rounded.
MODIFIED_TUNED_GAINS = GainParams(K_p=(22.6419, 1893.12), K_d=(149.476, 27.3473), Omega=(2053.79, 305.055),
                                  Lambda=(0.199082, 15.1768), K_s=(44.506, 5.4075),
                                  Phi=(1.84906, 0.0479239))  # fmt: skip
MODIFIED_TUNED_GAMMA = 565.477


def _offsets(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0, 0.05, (64, 2)), rng.normal(0, 0.8, (64, 2)), rng.uniform(0.5, 80.0, (64, 2))


# ---------------------------------------------------------------------------------------------------------------
# the math


def test_start_error_starts_at_the_offsets_exactly() -> None:
    dq, dv, lam = _offsets(0)
    e, e_dot, _ = start_error(0.0, dq, dv, lam)
    assert np.array_equal(e, dq)
    assert np.array_equal(e_dot, dv)


def test_filtered_reference_starts_at_the_measured_state() -> None:
    rng = np.random.default_rng(1)
    dq, dv, lam = _offsets(1)
    q_d, q_dot_d, q_ddot_d = rng.normal(0, 1, (64, 2)), rng.normal(0, 1, (64, 2)), rng.normal(0, 5, (64, 2))
    q0, q_dot0 = q_d + dq, q_dot_d + dv
    q_f, q_dot_f, q_ddot_f = filtered_reference(0.0, q_d, q_dot_d, q_ddot_d, q0 - q_d, q_dot0 - q_dot_d, lam)
    # q_d + (q0 - q_d): q0 up to the one rounding of each operation
    eps = np.finfo(float).eps
    assert np.all(np.abs(q_f - q0) <= 4 * eps * (1 + np.abs(q0)))
    assert np.all(np.abs(q_dot_f - q_dot0) <= 4 * eps * (1 + np.abs(q_dot0)))
    # the acceleration is the reference's plus e_0''(0) = -lam (2 dv + lam dq)
    np.testing.assert_allclose(q_ddot_f - q_ddot_d, -lam * (2 * dv + lam * dq), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("t", [0.0, 0.013, 0.1, 0.37, 1.2])
def test_derivatives_match_finite_differences(t: float) -> None:
    dq, dv, lam = _offsets(2)
    h = 1e-6
    e_p, e_dot_p, _ = start_error(t + h, dq, dv, lam)
    e_m, e_dot_m, _ = start_error(t - h, dq, dv, lam)
    _, e_dot, e_ddot = start_error(t, dq, dv, lam)
    scale = np.abs(dq) * lam + np.abs(dv)  # the size of e_dot
    np.testing.assert_allclose((e_p - e_m) / (2 * h) / scale, e_dot / scale, rtol=0, atol=1e-7)
    np.testing.assert_allclose((e_dot_p - e_dot_m) / (2 * h) / (scale * lam), e_ddot / (scale * lam), rtol=0, atol=1e-7)


def test_start_error_is_critically_damped_at_the_chosen_rate() -> None:
    dq, dv, lam = _offsets(3)
    t = np.linspace(0.0, 3.0, 31)[:, None, None]
    e, e_dot, e_ddot = start_error(t, dq, dv, lam)
    # e_0 exp(lam t) is the degree-1 polynomial dq + (dv + lam dq) t
    np.testing.assert_allclose(e * np.exp(lam * t), dq + (dv + lam * dq) * t, rtol=1e-12, atol=1e-12)
    # the double pole at -lam: e'' + 2 lam e' + lam^2 e = 0
    scale = (np.abs(dq) * lam + np.abs(dv)) * lam
    np.testing.assert_allclose((e_ddot + 2 * lam * e_dot + lam**2 * e) / scale, 0.0, rtol=0, atol=1e-12)
    # and it is gone after many time constants
    late, late_dot, _ = start_error(60.0 / lam, dq, dv, lam)
    assert np.all(np.abs(late) < 1e-20 * (np.abs(dq) + np.abs(dv) / lam))
    assert np.all(np.abs(late_dot) < 1e-20 * (np.abs(dq) * lam + np.abs(dv)))


def test_a_faster_rate_decays_faster() -> None:
    e_slow, _, _ = start_error(0.5, 0.01, 0.2, 4.0)
    e_fast, _, _ = start_error(0.5, 0.01, 0.2, 16.0)
    assert abs(e_fast) < abs(e_slow) * math.exp(-6.0 * 0.5)


@pytest.mark.parametrize("lam", [0.0, -1.0, math.nan, math.inf, [10.0, 0.0], [1.0, -math.inf]])
def test_lam_must_be_finite_and_positive(lam: object) -> None:
    with pytest.raises(SosmcError, match="lam"):
        check_lam(lam)


@pytest.mark.parametrize("lam", ["10", None, True, [True, False], [1.0, 2.0, 3.0], np.ones((2, 3)), np.ones((0, 2)),
                                 np.ones((2, 2, 2)), [[1.0, 2.0], [3.0]]])  # fmt: skip
def test_lam_must_be_numbers_of_a_known_shape(lam: object) -> None:
    with pytest.raises(SosmcError, match="lam"):
        check_lam(lam)


def test_lam_shapes() -> None:
    assert check_lam(10).tolist() == [10.0, 10.0]
    assert check_lam([5.0, 20.0]).tolist() == [5.0, 20.0]
    assert check_lam(np.array([[1.0], [2.0]])).tolist() == [[1.0, 1.0], [2.0, 2.0]]
    assert check_lam(np.full((3, 2), 7.0)).shape == (3, 2)


# ---------------------------------------------------------------------------------------------------------------
# the filter of observations


def _offset_context(**features: float) -> Context:
    return Context().replace(**{"dq0.r": 0.004, "dq0.phi": -0.008, "q_dot0.r": 0.1, "q_dot0.phi": -0.3, **features})


def test_first_filtered_observation_has_no_error() -> None:
    env = RTRobotEnv(context=_offset_context())
    obs, _ = env.reset(seed=0)
    filt = SoftStartFilter(10.0, Ts=env.Ts)
    f = filt(obs)
    assert f.dtype == obs.dtype
    assert np.all(f[O_QBAR : O_QBAR + 2] == 0.0)
    assert np.all(f[O_QBAR_DOT : O_QBAR_DOT + 2] == 0.0)
    np.testing.assert_allclose(f[O_Q_D : O_Q_D + 2], obs[O_Q : O_Q + 2], rtol=1e-6)
    np.testing.assert_allclose(f[O_Q_DOT_D : O_Q_DOT_D + 2], obs[O_Q_DOT : O_Q_DOT + 2], rtol=1e-6)
    assert np.array_equal(f[:4], obs[:4])  # the measurement is never changed
    dq, dv = filt.offsets
    np.testing.assert_allclose(dq, [0.004, -0.008], rtol=1e-6)
    np.testing.assert_allclose(dv, np.array([0.1, -0.3]) - env.reference_table[0, 2:4], rtol=1e-6)


def test_later_observations_follow_the_formula() -> None:
    env = RTRobotEnv(context=_offset_context())
    obs, _ = env.reset(seed=0)
    filt = SoftStartFilter([8.0, 12.0], Ts=env.Ts)
    first = filt(obs)
    dq, dv = initial_offsets(obs)
    assert np.array_equal(first, filtered_observation(obs, 0.0, dq, dv, [8.0, 12.0]))
    for k in range(1, 6):
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
        f = filt(obs)
        e, e_dot, e_ddot = start_error(k * env.Ts, dq, dv, np.array([8.0, 12.0]))
        o = obs.astype(np.float64)
        for col, d in ((O_Q_D, e), (O_Q_DOT_D, e_dot), (O_Q_DDOT_D, e_ddot), (O_QBAR, e), (O_QBAR_DOT, e_dot)):
            assert np.array_equal(f[col : col + 2], (o[col : col + 2] + d).astype(np.float32))


def test_filter_refuses_bad_input() -> None:
    with pytest.raises(SosmcError, match="sample time"):
        SoftStartFilter(10.0)(np.zeros(14, dtype=np.float32))
    with pytest.raises(SosmcError, match="shape"):
        SoftStartFilter(10.0, Ts=0.01)(np.zeros(13))
    with pytest.raises(SosmcError, match="finite"):
        SoftStartFilter(10.0, Ts=0.01)(np.full(14, np.nan))
    with pytest.raises(SosmcError, match="rows"):
        SoftStartFilter(np.ones((3, 2)), Ts=0.01)(np.zeros((2, 14)))
    with pytest.raises(SosmcError, match="Ts"):
        SoftStartFilter(10.0, Ts=0.0)


# ---------------------------------------------------------------------------------------------------------------
# the policy wrapper: identity at zero offsets, the metric untouched


def _on_reference_context(**features: float) -> Context:
    """A context whose robot starts on the reference at the reference's velocity (dq = dv = 0 exactly)."""
    ctx = Context().replace(**features)
    table = RTRobotEnv(context=ctx).reference_table
    return ctx.replace(**{"q_dot0.r": float(table[0, 2]), "q_dot0.phi": float(table[0, 3])})


def _same_run(a, b) -> None:
    """Two TrackingResults of the same run, bit for bit."""
    assert a.rms_r == b.rms_r
    assert a.rms_phi == b.rms_phi
    assert a.diverged == b.diverged
    for key in ("q", "q_dot", "u", "q_d", "err"):
        assert np.array_equal(a.series[key], b.series[key]), key


@pytest.mark.parametrize("make", [lambda: AdaptiveSOSMC(gamma=100.0), lambda: AdaptiveSOSMC(modified=True),
                                  lambda: Kelly(), lambda: ComputedTorquePD()])  # fmt: skip
def test_zero_offsets_leave_the_policy_bit_for_bit(make) -> None:
    ctx = _on_reference_context(**{"path.phase": 1.0})
    env = RTRobotEnv(context=ctx)
    obs, _ = env.reset(seed=0)
    dq, dv = initial_offsets(obs)
    assert np.all(dq == 0.0)  # the premise: the robot starts on the reference
    assert np.all(dv == 0.0)
    _same_run(evaluate(SoftStart(make(), lam=10.0), context=ctx), evaluate(make(), context=ctx))


def test_zero_offsets_leave_a_controller_that_follows_the_context_bit_for_bit() -> None:
    # a controller without an estimate of its own starts from the task's under evaluate(); so does the wrapped one
    ctx = _on_reference_context(alpha=2.0)
    soft, plain = evaluate(SoftStart(AdaptiveSOSMC(), lam=10.0), context=ctx), evaluate(AdaptiveSOSMC(), context=ctx)
    _same_run(soft, plain)
    assert plain.rms_r != evaluate(AdaptiveSOSMC(alpha=1.0), context=ctx).rms_r  # the premise: it followed


def test_zero_offsets_leave_a_callable_bit_for_bit() -> None:
    ctx = _on_reference_context()
    ctrl_a, ctrl_b = AdaptiveSOSMC(), AdaptiveSOSMC()
    _same_run(evaluate(SoftStart(lambda o: ctrl_a.act(o), lam=3.0, Ts=0.01), context=ctx),
              evaluate(lambda o: ctrl_b.act(o), context=ctx))  # fmt: skip


def test_the_metric_reference_is_never_touched() -> None:
    ctx = _offset_context(**{"path.phase": math.pi / 2})
    plain = evaluate(AdaptiveSOSMC(), context=ctx)
    soft = evaluate(SoftStart(AdaptiveSOSMC(), lam=10.0), context=ctx)
    table = RTRobotEnv(context=ctx).reference_table
    assert np.array_equal(soft.series["q_d"], plain.series["q_d"])
    assert np.array_equal(soft.series["q_d"], table[:, :2])
    # the metric's error is the true error against q_d
    q, q_d = soft.series["q"], soft.series["q_d"]
    np.testing.assert_allclose(soft.series["err"][:, 0], q_d[:, 0] - q[:, 0], rtol=0, atol=1e-15)
    assert not np.array_equal(soft.series["u"], plain.series["u"])  # and the soft start did change the command


def test_policy_wrapper_passes_state_through() -> None:
    ctrl = AdaptiveSOSMC()
    soft = SoftStart(ctrl, lam=10.0)
    evaluate(soft, context=_offset_context())
    assert np.array_equal(soft.theta_hat, ctrl.theta_hat)  # attributes read from the wrapped controller
    assert soft.params()["soft_start_lam"] == [10.0, 10.0]
    assert soft.params()["controller"] == "sosmc"


def test_policy_wrapper_refuses_bad_input() -> None:
    with pytest.raises(TypeError, match="policy"):
        SoftStart(None, lam=10.0)
    with pytest.raises(SosmcError, match="lam"):
        SoftStart(AdaptiveSOSMC(), lam=0.0)
    with pytest.raises(SosmcError, match="sample time"):
        SoftStart(lambda o: np.zeros(2), lam=10.0).act(np.zeros(14, dtype=np.float32))


def test_soft_start_of_the_ilc() -> None:
    from sosmc_gym.policies.agents import shipped_file
    from sosmc_gym.policies.ilc import ILCPolicy

    path = str(shipped_file("ilc_sosmc.npz"))
    ctx = _on_reference_context()
    _same_run(evaluate(SoftStart(ILCPolicy.load(path), lam=10.0), context=ctx), evaluate(ILCPolicy.load(path),
                                                                                         context=ctx))  # fmt: skip
    soft = SoftStart(ILCPolicy.load(path), lam=10.0)
    assert soft.filter.Ts == 0.01  # from the ILC's controller
    res = evaluate(soft, context=_offset_context())
    assert not res.diverged


# ---------------------------------------------------------------------------------------------------------------
# batches: rows independent


def _batch_contexts() -> list[Context]:
    return [_offset_context(), _on_reference_context(), _offset_context(**{"path.phase": math.pi / 2}),
            Context().replace(**{"path.phase": math.pi})]  # fmt: skip


def _run_batch(soft: SoftStart, contexts: list[Context], reset_row_at: int | None = None) -> np.ndarray:
    """Roll the batch out with ``soft.compute``; the commands applied (after the float32 action), (steps, N, 2)."""
    from sosmc_gym.controllers.base import command_to_action

    env = RTRobotVectorEnv(len(contexts), context=contexts)
    obs, _ = env.reset(seed=list(range(len(contexts))))
    start = np.ones(len(contexts), dtype=bool)
    us = []
    for k in range(60):
        if reset_row_at is not None and k == reset_row_at:
            start[1] = True  # row 1 starts a new episode here, the others go on
        u = soft.compute(obs, episode_start=start)
        start[:] = False
        a = command_to_action(u, contexts[0].u_max)
        us.append(a.astype(np.float64) * np.asarray(contexts[0].u_max))
        obs, *_ = env.step(a)
    env.close()
    return np.stack(us)


def test_batched_rows_equal_their_scalar_runs() -> None:
    contexts = _batch_contexts()
    us = _run_batch(SoftStart(AdaptiveSOSMC(), lam=[10.0, 15.0]), contexts)
    for i, ctx in enumerate(contexts):
        soft = SoftStart(AdaptiveSOSMC(), lam=[10.0, 15.0])
        res = evaluate(soft, context=ctx, seed=i)
        assert np.array_equal(us[:, i], res.series["u"][:60])


def test_per_row_lam_and_independent_restarts() -> None:
    contexts = _batch_contexts()
    lam = np.array([[10.0], [20.0], [5.0], [40.0]])
    base = _run_batch(SoftStart(AdaptiveSOSMC(), lam=lam), contexts)
    restarted = _run_batch(SoftStart(AdaptiveSOSMC(), lam=lam), contexts, reset_row_at=30)
    others = [0, 2, 3]
    assert np.array_equal(base[:, others], restarted[:, others])  # a restart of row 1 leaves the others alone
    assert np.array_equal(base[:30, 1], restarted[:30, 1])
    for i, ctx in enumerate(contexts):  # and each row has its own rate
        res = evaluate(SoftStart(AdaptiveSOSMC(), lam=float(lam[i, 0])), context=ctx, seed=i)
        assert np.array_equal(base[:, i], res.series["u"][:60])
    with pytest.raises(SosmcError, match="rows"):
        SoftStart(AdaptiveSOSMC(), lam=lam).compute(np.zeros((3, 14)))


# ---------------------------------------------------------------------------------------------------------------
# the env-side form (the residual env, agents)


def test_env_wrapper_filters_at_the_env_time() -> None:
    ctx = _offset_context()
    env = SoftStartObservation(RTRobotEnv(context=ctx), lam=12.0)
    raw = RTRobotEnv(context=ctx)
    obs, _ = env.reset(seed=0)
    raw_obs, _ = raw.reset(seed=0)
    assert np.all(obs[O_QBAR:] == 0.0)
    dq, dv = initial_offsets(raw_obs)
    a = np.array([0.1, -0.05], dtype=np.float32)
    for _ in range(5):
        obs, r, *_, info = env.step(a)
        raw_obs, r_raw, *_, info_raw = raw.step(a)
        assert r == r_raw  # reward and info untouched
        assert np.array_equal(info["q_d"], info_raw["q_d"])
        assert np.array_equal(obs, filtered_observation(raw_obs, raw.t, dq, dv, 12.0))


def test_env_wrapper_goes_beneath_the_task_wrappers() -> None:
    with pytest.raises(SosmcError, match="beneath"):
        SoftStartObservation(ResidualAction(RTRobotEnv()), lam=10.0)
    with pytest.raises(SosmcError, match="beneath"):
        SoftStartObservation(ScaledObservation(RTRobotEnv()), lam=10.0)
    with pytest.raises(SosmcError, match="lam"):
        SoftStartObservation(RTRobotEnv(), lam=np.ones((2, 2)))
    with pytest.raises(SosmcError, match="lam"):
        SoftStartObservation(RTRobotEnv(), lam=-3.0)


class _ZeroResidualAgent:
    """An agent of the residual task whose residual is always 0 (its actions are those of the base controller)."""

    def wrap_env(self, env: gym.Env) -> gym.Env:
        return ResidualAction(env, base="sosmc")

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(2, dtype=np.float32), None


def test_residual_env_with_the_soft_start_beneath_equals_the_filtered_base() -> None:
    ctx = _offset_context(**{"path.phase": math.pi / 2})
    agent = evaluate(SoftStart(_ZeroResidualAgent(), lam=10.0), context=ctx)
    base = evaluate(SoftStart(AdaptiveSOSMC(gamma=100.0), lam=10.0), context=ctx)
    _same_run(agent, base)
    assert not np.array_equal(agent.series["u"], evaluate(_ZeroResidualAgent(), context=ctx).series["u"])


def test_agent_soft_start_needs_its_env_wrapped() -> None:
    soft = SoftStart(_ZeroResidualAgent(), lam=10.0)
    with pytest.raises(SosmcError, match="wrap_env"):
        soft.predict(np.zeros(26, dtype=np.float32))
    with pytest.raises(SosmcError, match="beneath"):
        soft.wrap_env(ResidualAction(RTRobotEnv()))
    with pytest.raises(SosmcError, match="lam"):
        SoftStart(_ZeroResidualAgent(), lam=np.ones((4, 2)))


# ---------------------------------------------------------------------------------------------------------------
# what it is for: a high-gain loop on a circle that starts a quarter turn later


def test_tuned_sosmc_survives_a_quarter_turn_later_start_with_the_soft_start() -> None:
    # suite 2.0's unseen_paths "start_phase" stratum: the train circles from another start phase. At phase
    # pi/2 the robot starts at rest where the reference moves radially at 0.79 m/s; the tuned gains then drive
    # r into its 250 N limit (on 299 of the 400 samples) and the run ends 49 mm off (measured), where the soft
    # start touches the limit on one sample and tracks to 3.4 um and 6.9 um per joint (measured, lam = 10 1/s).
    ctx = Context().replace(**{"path.phase": math.pi / 2})
    plain = evaluate(AdaptiveSOSMC(gamma=TUNED_GAMMA, gains=TUNED_GAINS), context=ctx)
    soft = evaluate(SoftStart(AdaptiveSOSMC(gamma=TUNED_GAMMA, gains=TUNED_GAINS), lam=10.0), context=ctx)
    assert plain.diverged or math.hypot(plain.rms_r, plain.rms_phi) > 1e-2
    assert np.sum(np.abs(plain.series["u"][:, 0]) >= 250.0) > 100  # saturated most of the time
    assert not soft.diverged
    assert math.hypot(soft.rms_r, soft.rms_phi) < 5e-5 < 1e-3
    assert np.sum(np.abs(soft.series["u"][:, 0]) >= 250.0) <= 2


def test_soft_start_of_a_shipped_residual_agent() -> None:
    pytest.importorskip("stable_baselines3")
    from sosmc_gym.policies.agents import load_agent

    agent = load_agent("ppo_residual_sosmc_suite2_turning")
    ctx = _on_reference_context()
    _same_run(evaluate(SoftStart(agent, lam=10.0), context=ctx), evaluate(agent, context=ctx))
    # a quarter turn later (measured: 6.5 / 10.0 um without, 11.7 / 12.6 um with lam = 10 1/s): it runs, filtered
    ctx = Context().replace(**{"path.phase": math.pi / 2})
    soft = evaluate(SoftStart(agent, lam=10.0), context=ctx)
    assert not soft.diverged
    assert not np.array_equal(soft.series["u"], evaluate(agent, context=ctx).series["u"])


def test_the_docs_example_runs_as_it_says() -> None:
    from pathlib import Path

    page = Path(__file__).resolve().parent.parent / "docs" / "controllers.md"
    if not page.is_file():
        pytest.skip("no docs/ beside the tests")
    section = page.read_text().split("## Soft start", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    scope: dict = {"print": lambda *a: None}
    exec(compile(code, str(page), "exec"), scope)  # the page's own example, from this checkout
    assert math.isclose(scope["plain"].rms_r, 0.0493, rel_tol=0.01)
    assert math.isclose(scope["soft"].rms_r, 3.4e-6, rel_tol=0.02)
    assert math.isclose(scope["soft"].rms_phi, 6.9e-6, rel_tol=0.02)


@pytest.mark.parametrize("phase", [math.pi / 2, 3 * math.pi / 2])
def test_tuned_modified_sosmc_survives_other_start_phases_with_the_soft_start(phase: float) -> None:
    # measured: without the soft start both runs diverge; with it (lam = 10 1/s) 1.7 / 6.1 um and 1.8 / 6.3 um
    ctx = Context().replace(**{"path.phase": phase})
    plain = evaluate(AdaptiveSOSMC(gamma=MODIFIED_TUNED_GAMMA, gains=MODIFIED_TUNED_GAINS, modified=True),
                     context=ctx)  # fmt: skip
    soft = evaluate(SoftStart(AdaptiveSOSMC(gamma=MODIFIED_TUNED_GAMMA, gains=MODIFIED_TUNED_GAINS, modified=True),
                              lam=10.0), context=ctx)  # fmt: skip
    assert plain.diverged or math.hypot(plain.rms_r, plain.rms_phi) > 1e-3
    assert not soft.diverged
    assert math.hypot(soft.rms_r, soft.rms_phi) < 5e-5
