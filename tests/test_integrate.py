"""The sampled-data integrator (SPEC section 3)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sosmc_gym as sg
from sosmc_gym.bench.reference_sim import simulate_dop853
from sosmc_gym.sim.dynamics import N_COEFFS, plant_rhs
from sosmc_gym.sim.integrate import DEFAULT_RTOL, bs32_zoh_into, integrate_sample


@pytest.mark.parametrize(
    ("make", "plant"),
    [
        (lambda: sg.AdaptiveSOSMC(gamma=100), sg.PlantParams()),
        (lambda: sg.AdaptiveSOSMC(gamma=0), sg.PlantParams()),
        (lambda: sg.Kelly(gamma=100), sg.PlantParams()),
        (lambda: sg.AdaptiveSOSMC(gamma=100, alpha=0.5), sg.PlantParams().with_tau_e(0.01)),
    ],
    ids=["sosmc_g100", "sosmc_g0", "kelly_g100", "sosmc_alpha0.5_tau_e_x4"],
)
def test_metric_matches_dop853_reference(make, plant):
    ref_r, ref_phi = simulate_dop853(make(), plant=plant)
    res = sg.evaluate(make(), plant=plant)
    assert res.rms_r == pytest.approx(ref_r, rel=1e-3)
    assert res.rms_phi == pytest.approx(ref_phi, rel=1e-3)
    # and it is not trivially so: a loose tolerance misses the bound
    loose = sg.evaluate(make(), plant=plant, rtol=1e-2)
    assert max(abs(loose.rms_r / ref_r - 1), abs(loose.rms_phi / ref_phi - 1)) > 1e-4


def test_default_tolerance_documented():
    assert sg.RTRobotEnv().rtol == DEFAULT_RTOL


def test_lands_exactly_on_the_sample():
    # rigid, from rest, phi_dot = 0: r(t) = r0 + F t^2 / (2 theta1), a quadratic, which RK3 integrates exactly;
    # any under- or overshoot of the sample instant would show.
    p = sg.PlantParams(rigid=True)
    x0 = np.array([0.5, 0.3, 0.0, 0.0, 0.0, 0.0])
    u = np.array([31.0, 0.0])
    for Ts in (0.01, 0.0137, 0.1):
        x, _, n_eval, ok = integrate_sample(x0, u, p.as_array(), Ts=Ts, h=Ts / 7.3)
        assert ok
        assert n_eval >= 4
        assert x[0] == pytest.approx(0.5 + u[0] * Ts**2 / (2 * p.theta1), rel=1e-14, abs=1e-15)
        assert x[2] == pytest.approx(u[0] * Ts / p.theta1, rel=1e-13)


def _one_step_error(h):
    p = sg.PlantParams().as_array()
    x0 = np.array([0.6, 0.2, 0.3, 1.2, 20.0, 80.0])
    u = np.array([50.0, 200.0])
    x = x0.copy()
    work = np.empty((7, N_COEFFS))
    # huge tolerances: the first trial step of length h is accepted, so this is one RK3 step
    _, n_eval, ok = bs32_zoh_into(x, u, p, h, 1e6, 1e6, h, work, 0.0)
    assert ok
    assert n_eval == 4
    ref = solve_ivp(lambda t, y: plant_rhs(t, y, u, p), (0, h), x0, method="DOP853", rtol=1e-13, atol=1e-14)
    return np.max(np.abs(x - ref.y[:, -1]) / np.array([1, 1, 1, 1, 100, 100]))


def test_empirical_order_is_three():
    # local error O(h^4) <=> global order 3: halving h divides the one-step error by about 16
    e = [_one_step_error(h) for h in (2e-3, 1e-3, 5e-4)]
    orders = np.log2(np.array(e[:-1]) / np.array(e[1:])) - 1
    assert np.all(orders > 2.6)
    assert np.all(orders < 3.4)


def test_step_size_control_reacts_to_tolerance():
    p = sg.PlantParams().as_array()
    x0 = np.array([0.6, 0.2, 0.3, 1.2, 20.0, 80.0])
    u = np.array([50.0, 200.0])
    evals = [integrate_sample(x0, u, p, rtol=rtol)[2] for rtol in (1e-3, 1e-5, 1e-7)]
    assert evals[0] < evals[1] < evals[2]


def test_nonfinite_state_reports_failure():
    p = sg.PlantParams().as_array()
    x0 = np.array([0.6, 0.2, np.nan, 1.2, 0.0, 0.0])
    _, _, _, ok = integrate_sample(x0, np.zeros(2), p)
    assert not ok


def test_nan_in_any_component_is_never_accepted():
    # a NaN force on the rigid plant (f = u is used, the F/T states are carried along): the error norm
    # must see it, so the sample fails instead of returning a NaN state with ok=True
    p = sg.PlantParams(rigid=True).as_array()
    x0 = np.array([0.6, 0.2, 0.0, 0.0, np.nan, 0.0])
    _, _, _, ok = integrate_sample(x0, np.array([1.0, 1.0]), p)
    assert not ok
    env = sg.RTRobotEnv(rigid=True, u_max=(1e12, 1e12))  # the top of the u_max range (issue 30: 1e300 is no limit)
    env.reset()
    obs, reward, *_ = env.step(np.array([1.0, 1.0]))
    assert np.all(np.isfinite(obs))
    assert np.isfinite(reward)
