"""The MPC (sosmc_gym.controllers.mpc): its model against the simulator, its discretization against DOP853, its
linearization, and the closed loop (privileged tracking, offset-free estimate, actuator limits, bad options)."""

import dataclasses
import itertools

import numpy as np
import pytest

from sosmc_gym import RTRobotEnv, evaluate
from sosmc_gym.bench.reference_sim import reference_rhs
from sosmc_gym.controllers.base import command_to_action
from sosmc_gym.controllers.mpc import (
    _FD_U,
    _FD_X,
    MPC,
    condense,
    linearize_rollout,
    nominal_model_context,
)
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context, Disturbance, Friction, JointMotor
from sosmc_gym.sim.dynamics import plant_rhs

pytest.importorskip("proxsuite")  # the extra "mpc": the closed-loop tests solve QPs

PERTURBED = Context(
    theta1=16.2, theta2=4.7, theta3=9.1, payload=1.5,
    motor_r=JointMotor(i=0.05, L=6e-3, k_m=0.08), motor_phi=JointMotor(i=0.04, R=1.3),
    friction_r=Friction(F_v=2.0, F_c=1.5, v_s=0.02), friction_phi=Friction(F_v=0.5, F_c=0.4),
    disturbance_r=Disturbance(d0=3.0, d1=2.0, f_d=1.3, p_d=0.4), disturbance_phi=Disturbance(d0=-1.0, d1=0.5, f_d=0.7),
)  # fmt: skip


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = np.column_stack([
        rng.uniform(0.2, 0.8, n), rng.uniform(-3, 3, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n),
        rng.uniform(-200, 200, n), rng.uniform(-500, 500, n),
    ])  # fmt: skip
    u = np.column_stack([rng.uniform(-250, 250, n), rng.uniform(-1000, 1000, n)])
    t = rng.uniform(0, 4, n)
    return x, u, t


def _close(a, b, rtol=1e-12):
    scale = np.maximum(np.abs(b), 1e-300)
    return np.all(np.abs(a - b) <= rtol * np.maximum(scale, np.max(np.abs(b)) * 1e-3))


def test_nominal_model_is_the_table1_estimate_with_nominal_motors():
    ctx = MPC().model_context
    assert tuple(ctx.theta) == (15.0, 5.0, 25 / 3)
    assert ctx.motor_r == Context().motor_r
    assert ctx.motor_phi == Context().motor_phi
    assert ctx.friction_r == Friction()
    assert ctx.disturbance_r == Disturbance()


@pytest.mark.parametrize("privileged", [False, True])
def test_model_rhs_equals_simulator_rhs(privileged):
    """f(x, u) of the MPC equals sosmc_gym.sim's plant_rhs and the independent reference_rhs of the model's context."""
    ctx = PERTURBED if privileged else nominal_model_context()
    mpc = MPC(model=PERTURBED) if privileged else MPC()
    assert mpc.privileged is privileged
    assert mpc.exposure == ("privileged" if privileged else "declared")
    p, ref = ctx.plant_vector(), reference_rhs(ctx)
    for x, u, t in zip(*_random_states(50), strict=True):
        got = mpc.model_rhs(x, u, t)
        assert _close(got, plant_rhs(t, x, u, p))
        assert _close(got, ref(t, x, u))


def test_model_rhs_disturbance_estimate_is_an_additive_generalized_force():
    """d_hat enters as the context's constant disturbance d0: H q_ddot = f + d_hat - C q_dot."""
    d = (7.5, -2.25)
    ctx = dataclasses.replace(nominal_model_context(), disturbance_r=Disturbance(d0=d[0]),
                              disturbance_phi=Disturbance(d0=d[1]))  # fmt: skip
    mpc = MPC()
    for x, u, t in zip(*_random_states(20, seed=1), strict=True):
        assert _close(mpc.model_rhs(x, u, t, d_hat=d), reference_rhs(ctx)(t, x, u))
        diff = mpc.model_rhs(x, u, t, d_hat=d) - mpc.model_rhs(x, u, t)
        h22 = 15.0 * x[0] ** 2 - 10.0 * x[0] + 25 / 3
        np.testing.assert_allclose(diff, [0, 0, d[0] / 15.0, d[1] / h22, 0, 0], rtol=1e-9, atol=1e-12)


def _dop853(ctx, x, u, t0, Ts):
    from scipy.integrate import solve_ivp

    rhs = reference_rhs(ctx)
    sol = solve_ivp(lambda t, y: rhs(t, y, u), (t0, t0 + Ts), x, method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[:, -1]


@pytest.mark.parametrize("privileged", [False, True])
def test_one_step_prediction_against_dop853(privileged):
    """Phi(x, u) over one sample equals DOP853 to RK4's error, which falls as substeps**-4."""
    ctx = PERTURBED if privileged else nominal_model_context()
    x, u, t = _random_states(4, seed=2)
    for xi, ui, ti in zip(x, u, t, strict=True):
        ref = _dop853(ctx, xi, ui, ti, 0.01)
        errs = []
        for m in (4, 8, 16, 32):
            mpc = MPC(model=ctx if privileged else "nominal", substeps=m)
            errs.append(np.max(np.abs(mpc.predict_step(xi, ui, ti) - ref) / np.maximum(np.abs(ref), 1.0)))
        # the default 4 substeps: 2.5 ms RK4 steps on the electrical pole tau_e = 2.5 ms (h lambda = 1), here
        # for command steps u - F of up to 1000 N (measured: 1e-3 to 5e-3)
        assert errs[0] < 1e-2
        ratios = [a / b for a, b in itertools.pairwise(errs)]
        assert all(14 < r < 30 for r in ratios)
        assert 15 < ratios[-1] < 20


def test_condensed_prediction_is_the_first_order_rollout():
    """x(U + dU) = x_bar + S dU + O(|dU|^2): the condensed sensitivities of the linearization along the rollout."""
    mpc = MPC(horizon=8)
    c, n = mpc.coefficients(), 8
    rng = np.random.default_rng(3)
    x0 = np.array([0.6, 0.2, 0.1, 0.5, 10.0, 40.0])
    U = rng.uniform(-50, 50, (n, 2))
    X, A, B = np.empty((n + 1, 6)), np.empty((n, 6, 6)), np.empty((n, 6, 2))
    linearize_rollout(x0, U, c, 0.0, 0.01, 4, _FD_X, _FD_U, X, A, B, np.zeros((n, 2)))
    S = np.empty((n, 6, 2 * n))
    condense(A, B, S)
    dU = rng.normal(size=(n, 2))
    errs = []
    for eps in (1e-1, 1e-2):
        X2 = np.empty((n + 1, 6))
        linearize_rollout(x0, U + eps * dU, c, 0.0, 0.01, 4, _FD_X, _FD_U, X2, A.copy(), B.copy(), np.zeros((n, 2)))
        errs.append(np.max(np.abs(X2[1:] - X[1:] - eps * S @ dU.reshape(-1))))
    assert errs[1] < errs[0] / 50  # second order in the move
    assert np.allclose(S[0, :, 2:], 0.0)  # causal: x_1 does not depend on u_1 .. u_{N-1}


def test_privileged_mpc_tracks_nominal_circle_below_1um():
    ctx = Context()
    res = evaluate(MPC(model=ctx), context=ctx)
    assert res.rms_r < 1e-6
    assert res.rms_phi < 1e-6


def test_offset_free_under_a_constant_unknown_force():
    """The plant is the model plus a constant force: the estimate finds it and the tracking is that of the exact model
    (the error the input-move weight leaves on the curve), while without the estimate the force leaves an offset."""
    d0 = (20.0, -8.0)
    plant = dataclasses.replace(nominal_model_context(), disturbance_r=Disturbance(d0=d0[0]),
                                disturbance_phi=Disturbance(d0=d0[1]))  # fmt: skip
    with_est, without = MPC(), MPC(kappa=0.0)
    r1 = evaluate(with_est, context=plant)
    r0 = evaluate(without, context=plant)
    exact = evaluate(MPC(), context=nominal_model_context())
    np.testing.assert_allclose(with_est.d_hat, d0, rtol=1e-4)
    e1, e0, e_exact = (np.hypot(r.rms_r, r.rms_phi) for r in (r1, r0, exact))
    assert e1 < 1.05 * e_exact
    assert e0 > 100 * e1


def test_rate_estimate_follows_a_varying_force():
    """A sinusoidal force on the exact model: the ramp (beta > 0) lags it less than the constant estimate."""
    plant = dataclasses.replace(nominal_model_context(), disturbance_r=Disturbance(d1=30.0, f_d=0.5),
                                disturbance_phi=Disturbance(d1=10.0, f_d=0.7, p_d=1.0))  # fmt: skip
    ramp, const = (evaluate(MPC(beta=b), context=plant) for b in (0.1, 0.0))
    assert np.hypot(ramp.rms_r, ramp.rms_phi) < 0.5 * np.hypot(const.rms_r, const.rms_phi)


def test_actuator_limits_are_respected():
    ctx = Context(dq0=(0.03, 0.2), u_max=(60.0, 150.0), n_revolutions=0.5)
    env = RTRobotEnv(context=ctx)
    mpc = MPC()
    mpc.bind_env(env)
    obs, _ = env.reset(seed=0)
    us = []
    for _ in range(ctx.n_steps):
        u = mpc.compute(obs)
        us.append(u)
        obs, _, term, trunc, _ = env.step(command_to_action(u, ctx.u_max))
        if term or trunc:
            break
    us = np.array(us)
    assert np.all(np.abs(us) <= np.array(ctx.u_max))
    assert np.any(np.isclose(np.abs(us), np.array(ctx.u_max), rtol=1e-9))  # the limit was active


def test_reference_comes_from_the_bound_env():
    ctx = Context().replace(**{"path.radius": 0.2, "path.phase": 1.0})
    mpc = MPC()
    mpc.bind_env(RTRobotEnv(context=ctx))
    obs, _ = RTRobotEnv(context=ctx).reset(seed=0)
    mpc.compute(obs)
    other = MPC()  # tracks the benchmark circle: refuses the observation of another path
    with pytest.raises(SosmcError, match="reference"):
        other.compute(obs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"horizon": 0}, "horizon must be an integer >= 1"),
        ({"horizon": 2.5}, "horizon"),
        ({"horizon": True}, "horizon"),
        ({"substeps": 0}, "substeps"),
        ({"w_q": (-1.0, 1.0)}, r"w_q\[0\] must be a finite number >= 0"),
        ({"w_q_dot": (1.0, float("nan"))}, r"w_q_dot\[1\]"),
        ({"w_q": 1.0}, "w_q must be two numbers"),
        ({"w_terminal": -1}, "w_terminal"),
        ({"rho": 0.0}, "rho must be a finite number > 0"),
        ({"kappa": 1.5}, r"kappa must be in \[0, 1\]"),
        ({"kappa": -0.1}, "kappa"),
        ({"beta": 2.0}, r"beta must be in \[0, 1\]"),
        ({"beta": -1.0}, "beta"),
        ({"model": "true"}, "model must be 'nominal' or a Context"),
        ({"model": 3}, "model must be"),
        ({"theta_hat": (15.0, 5.0)}, "theta_hat must be 3 finite numbers"),
        ({"Ts": 0.0}, "Ts must be"),
        ({"reference": "circle"}, "reference must be a Context"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(SosmcError, match=match):
        MPC(**kwargs)


def test_bad_observation():
    mpc = MPC()
    with pytest.raises(SosmcError, match="shape"):
        mpc.compute(np.zeros((2, 14)))
    with pytest.raises(SosmcError, match="NaN"):
        mpc.compute(np.full(14, np.nan))
