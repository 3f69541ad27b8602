"""The physics of the context terms (SPEC section 7), checked as mathematics, and the env against DOP853.

- friction dissipates energy at ``-sum_j (F_v,j q_dot_j^2 + F_c,j q_dot_j tanh(q_dot_j / v_s,j))`` (rigid plant,
  zero command, no disturbance), pointwise and along an integrated trajectory;
- the disturbance enters ``f``: the accelerations with ``d(t)`` minus those without are ``H^{-1} d(t)`` at the
  absolute time ``t``, the motor states' derivatives unchanged;
- each joint's motor law uses that joint's ``R, L, k_m``; two equal motors give the plant_rhs values of the
  code before issue 13 bit for bit (``tests/data/plant_rhs_201ed3d.json``);
- the environment agrees with the independent DOP853 reference (:mod:`sosmc_gym.bench.reference_sim`) within
  SPEC section 3's 1e-3 relative on a grid of contexts (the full grid is ``slow``);
- SPEC section 8's measured facts hold for the reference: about 70 um nominal, about 5.5 mm in both DOF with a
  delay of one sample; the clockwise circle gives exactly the counter-clockwise RMS.

Each physics check runs on the kernel's ``plant_rhs`` and on the reference's own right-hand side.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sosmc_gym as sg
from sosmc_gym.bench.reference_sim import reference_rhs, simulate_dop853
from sosmc_gym.controllers import AdaptiveSOSMC
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context, Disturbance, Friction, JointMotor
from sosmc_gym.sim.dynamics import plant_rhs

DATA = Path(__file__).parent / "data"


def kernel_rhs(context: Context, rigid: bool = False):
    """The kernel's ``plant_rhs`` with the context's plant vector, as ``rhs(t, x, u)``."""
    p = context.plant_vector(rigid=rigid)
    return lambda t, x, u: plant_rhs(float(t), np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64), p)


RHS = {"kernel": kernel_rhs, "reference": reference_rhs}
rhs_kinds = pytest.mark.parametrize("make_rhs", list(RHS.values()), ids=list(RHS))

FRICTION = {
    "friction_r": Friction(F_v=20.0, F_c=5.0, v_s=1e-3),
    "friction_phi": Friction(F_v=5.0, F_c=2.0, v_s=3e-2),
}


def _H_terms(ctx: Context, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``diag(H)`` and ``diag(H_dot)`` at state ``x`` (SPEC section 1)."""
    th1, th2, th3 = ctx.theta
    r, r_dot = x[0], x[2]
    H = np.array([th1, th1 * r * r - 2.0 * th2 * r + th3])
    H_dot = np.array([0.0, (2.0 * th1 * r - 2.0 * th2) * r_dot])
    return H, H_dot


def _dissipation(ctx: Context, q_dot: np.ndarray) -> float:
    """``sum_j (F_v,j q_dot_j^2 + F_c,j q_dot_j tanh(q_dot_j / v_s,j))`` [W] (SPEC section 7)."""
    out = 0.0
    for j, fr in enumerate((ctx.friction_r, ctx.friction_phi)):
        out += fr.F_v * q_dot[j] ** 2 + fr.F_c * q_dot[j] * math.tanh(q_dot[j] / fr.v_s)
    return out


def _random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """States with velocities from well inside the Coulomb smoothing band to well outside it."""
    x = np.zeros((n, 6))
    x[:, 0] = rng.uniform(0.2, 0.9, n)
    x[:, 1] = rng.uniform(-np.pi, np.pi, n)
    scale = 10.0 ** rng.uniform(-4, 0.5, (n, 2))
    x[:, 2:4] = scale * rng.choice([-1.0, 1.0], (n, 2))
    x[:, 4:6] = rng.normal(0.0, [50.0, 200.0], (n, 2))  # ignored by the rigid plant
    return x


# ----------------------------------------------------------------------------------------------------------
# friction
# ----------------------------------------------------------------------------------------------------------


@rhs_kinds
def test_friction_dissipates_energy_at_the_documented_rate(make_rhs):
    rng = np.random.default_rng(20261216)
    for trial in range(4):
        ctx = Context(
            theta1=float(rng.uniform(10, 20)), theta2=float(rng.uniform(2, 6)), theta3=float(rng.uniform(8, 12)),
            friction_r=Friction(*rng.uniform([0, 0, 1e-4], [30, 8, 1e-1])),
            friction_phi=Friction(*rng.uniform([0, 0, 1e-4], [10, 3, 1e-1])),
        )  # fmt: skip
        rhs = make_rhs(ctx, rigid=True)
        for x in _random_states(rng, 100):
            t = float(rng.uniform(0, 5))
            x_dot = rhs(t, x, (0.0, 0.0))
            q_dot, q_ddot = x[2:4], x_dot[2:4]
            H, H_dot = _H_terms(ctx, x)
            power = q_dot * H * q_ddot
            dE = power.sum() + 0.5 * (q_dot * H_dot * q_dot).sum()
            expected = -_dissipation(ctx, q_dot)
            scale = np.abs(power).sum() + abs(expected) + 1e-300
            assert dE == pytest.approx(expected, rel=1e-12, abs=1e-13 * scale), (trial, x)
            assert dE <= 1e-13 * scale  # never gains energy


@rhs_kinds
def test_friction_energy_along_a_trajectory(make_rhs):
    # E(t) + integral of the dissipation rate stays E(0); most of the energy is dissipated
    ctx = Context(**FRICTION)
    rhs = make_rhs(ctx, rigid=True)

    def augmented(t, y):
        x = np.concatenate([y[:4], [0.0, 0.0]])
        return np.concatenate([rhs(t, x, (0.0, 0.0))[:4], [_dissipation(ctx, y[2:4])]])

    y0 = np.array([0.5, 0.3, 0.4, -2.0, 0.0])
    sol = solve_ivp(augmented, (0.0, 1.5), y0, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True)
    assert sol.status == 0

    def energy(y):
        H, _ = _H_terms(ctx, np.concatenate([y[:4], [0.0, 0.0]]))
        return 0.5 * float((H * y[2:4] ** 2).sum())

    E0 = energy(y0)
    for t in (0.1, 0.5, 1.5):
        y = sol.sol(t)
        assert energy(y) + y[4] == pytest.approx(E0, rel=1e-8)
    assert energy(sol.y[:, -1]) < 0.1 * E0


# ----------------------------------------------------------------------------------------------------------
# disturbance
# ----------------------------------------------------------------------------------------------------------

DISTURBANCE = {
    "disturbance_r": Disturbance(d0=3.0, d1=7.0, f_d=1.3, p_d=0.4),
    "disturbance_phi": Disturbance(d0=-2.0, d1=5.0, f_d=0.7, p_d=-1.1),
}


def _d(ctx: Context, t: float) -> np.ndarray:
    """``d_j(t) = d0_j + d1_j sin(2 pi f_d,j t + p_d,j)`` [N, N m]."""
    ds = (ctx.disturbance_r, ctx.disturbance_phi)
    return np.array([d.d0 + d.d1 * math.sin(2 * math.pi * d.f_d * t + d.p_d) for d in ds])


@rhs_kinds
@pytest.mark.parametrize("rigid", [False, True], ids=["motors", "rigid"])
@pytest.mark.parametrize("friction", [False, True], ids=["no_friction", "friction"])
def test_disturbance_enters_f_as_documented(make_rhs, rigid, friction):
    base = Context(**FRICTION) if friction else Context()
    disturbed = base.replace(**{f"{g}.{k}": v for g, d in DISTURBANCE.items() for k, v in vars(d).items()})
    rhs0, rhs_d = make_rhs(base, rigid=rigid), make_rhs(disturbed, rigid=rigid)
    rng = np.random.default_rng(7)
    seen = set()
    for t in (0.0, 0.37, 1.0, 2.9, 10.3, 123.456):
        x = np.array([0.6, 0.2, 0.3, -1.1, 40.0, -150.0])
        u = rng.normal(0.0, [50.0, 200.0])
        a, b = rhs0(t, x, u), rhs_d(t, x, u)
        H, _ = _H_terms(base, x)
        d = _d(disturbed, t)
        np.testing.assert_allclose(b[2:4] - a[2:4], d / H, rtol=1e-9, atol=1e-12 * np.abs(a[2:4]).max())
        assert b[[0, 1, 4, 5]].tolist() == a[[0, 1, 4, 5]].tolist()  # motors and kinematics untouched
        seen.add(round(float(b[2] - a[2]), 9))
    assert len(seen) == 6  # absolute time and phase matter


@rhs_kinds
def test_a_constant_disturbance_is_time_invariant(make_rhs):
    ctx = Context(disturbance_r=Disturbance(d0=4.0), disturbance_phi=Disturbance(d0=-9.0, d1=0.0, f_d=3.0))
    rhs = make_rhs(ctx)
    x, u = np.array([0.55, 1.0, 0.2, 0.7, 10.0, 30.0]), np.array([12.0, -40.0])
    values = {tuple(rhs(t, x, u).tolist()) for t in (0.0, 0.5, 7.25)}
    assert len(values) == 1


# ----------------------------------------------------------------------------------------------------------
# per-joint motors
# ----------------------------------------------------------------------------------------------------------


@rhs_kinds
def test_each_joint_uses_its_own_motor(make_rhs):
    mr = JointMotor(i=0.05, R=1.2, L=3e-3, k_m=0.06, J_m=2e-5)
    mp = JointMotor(i=0.04, R=2.2, L=7e-3, k_m=0.09, J_m=4e-5)
    rng = np.random.default_rng(3)
    for motors in ((mr, mp), (mp, mr)):
        ctx = Context(motor_r=motors[0], motor_phi=motors[1])
        rhs = make_rhs(ctx)
        for x in _random_states(rng, 20):
            u = rng.normal(0.0, [50.0, 200.0])
            x_dot = rhs(0.0, x, u)
            for j, m in enumerate(motors):
                expected = (m.R / m.L) * (u[j] - x[4 + j]) - (1.0 / m.L) * (m.k_m / m.i) ** 2 * x[2 + j]
                assert x_dot[4 + j] == pytest.approx(expected, rel=1e-12, abs=1e-12 * abs(m.R / m.L * u[j]))


def _today_cases():
    doc = json.loads((DATA / "plant_rhs_201ed3d.json").read_text())
    m, plant = doc["motor"], doc["plant"]
    common = {"R": m["R"], "L": m["L"], "k_m": m["k_m"], "J_m": m["J_m"]}
    ctx = Context(**plant, motor_r=JointMotor(i=m["i_r"], **common), motor_phi=JointMotor(i=m["i_phi"], **common))
    for case in doc["cases"]:
        x, u, x_dot = (np.array([float.fromhex(v) for v in case[k]]) for k in ("x", "u", "x_dot"))
        yield ctx, case["rigid"], x, u, x_dot


def test_equal_motors_give_todays_plant_rhs_bit_for_bit():
    cases = list(_today_cases())
    assert len(cases) == 8
    for ctx, rigid, x, u, x_dot in cases:
        p = ctx.plant_vector(rigid=rigid)
        for t in (0.0, 1.7):  # no disturbance: time does not enter
            assert plant_rhs(t, x, u, p).tolist() == x_dot.tolist()


def test_reference_rhs_equals_todays_plant_rhs_to_rounding():
    for ctx, rigid, x, u, x_dot in _today_cases():
        np.testing.assert_allclose(reference_rhs(ctx, rigid=rigid)(0.0, x, u), x_dot, rtol=1e-13, atol=1e-12)


# ----------------------------------------------------------------------------------------------------------
# the environment against the independent DOP853 reference
# ----------------------------------------------------------------------------------------------------------

GRID: dict[str, dict] = {
    "nominal": {},
    "viscous_friction": {"friction_r.F_v": 20.0, "friction_phi.F_v": 5.0},
    "coulomb_friction": {"friction_r.F_c": 5.0, "friction_phi.F_c": 2.0},
    "disturbance": {
        "disturbance_r.d0": 4.0, "disturbance_r.d1": 6.0, "disturbance_r.f_d": 1.5, "disturbance_r.p_d": 0.3,
        "disturbance_phi.d0": -3.0, "disturbance_phi.d1": 10.0, "disturbance_phi.f_d": 0.8,
    },
    "unequal_motors": {"motor_r.L": 2e-3, "motor_r.k_m": 0.06, "motor_phi.R": 2.4, "motor_phi.L": 6e-3},
    "delay_1": {"delay": 1},
    "offset": {"dq0.r": 0.02, "dq0.phi": -0.05, "q_dot0.r": 0.1, "q_dot0.phi": 0.3},
    "u_max_binds": {"u_max.r": 85.0, "u_max.phi": 250.0},  # nominal peaks: 87 N, 335 N m
    "Ts_0.005": {"Ts": 0.005},
    "clockwise_phase": {"path.direction": -1, "path.phase": 0.7},
    "period_not_whole_samples": {"path.period": 2.005},
    "figure_eight": {"path.kind": "figure_eight"},
    "mixed": {
        "friction_r.F_v": 10.0, "friction_r.F_c": 2.0, "friction_phi.F_v": 2.0, "friction_phi.F_c": 1.0,
        "disturbance_r.d0": 3.0, "disturbance_phi.d1": 8.0, "disturbance_phi.f_d": 1.1, "disturbance_phi.p_d": 0.5,
        "motor_phi.L": 6e-3, "motor_phi.k_m": 0.08, "dq0.r": 0.01, "q_dot0.phi": -0.2, "payload": 1.5,
    },
}  # fmt: skip
DEFAULT_RUN = ("nominal", "delay_1", "mixed")  # the rest are slow (a reference run takes about 2 s)


def _ctx(name: str) -> Context:
    return Context().replace(**GRID[name])


def _policy(ctx: Context) -> AdaptiveSOSMC:
    return AdaptiveSOSMC(gamma=100.0, theta_hat0=ctx.theta_hat0)


@functools.cache
def reference(name: str) -> tuple[float | None, float | None]:
    """The DOP853 reference of grid context ``name`` (cached: the facts below reuse the grid's runs)."""
    ctx = _ctx(name)
    return simulate_dop853(_policy(ctx), context=ctx)


def env_result(ctx: Context):
    return sg.evaluate(_policy(ctx), sg.RTRobotEnv(context=ctx))


GRID_PARAMS = [pytest.param(n, marks=() if n in DEFAULT_RUN else pytest.mark.slow, id=n) for n in GRID]


@pytest.mark.parametrize("name", GRID_PARAMS)
def test_env_agrees_with_the_dop853_reference(name):
    ctx = _ctx(name)
    ref_r, ref_phi = reference(name)
    assert ref_r is not None, f"the reference diverged on {name}: choose a context SOSMC tracks"
    res = env_result(ctx)
    assert not res.diverged
    assert res.rms_r == pytest.approx(ref_r, rel=1e-3)
    assert res.rms_phi == pytest.approx(ref_phi, rel=1e-3)


def test_grid_contexts_are_distinct_and_what_they_claim():
    ctxs = {n: _ctx(n) for n in GRID}
    assert len({c.to_json() for c in ctxs.values()}) == len(GRID)
    assert ctxs["period_not_whole_samples"].window_steps == 200  # floor(2.005 / 0.01)
    assert ctxs["period_not_whole_samples"].n_steps == 401  # round(2 * 200.5)
    assert ctxs["Ts_0.005"].n_steps == 800
    peak = sg.evaluate(AdaptiveSOSMC(gamma=100.0)).peak_u  # of the nominal run, [N, N m]
    assert np.all(peak > np.asarray(ctxs["u_max_binds"].u_max))  # the lower limit binds in both joints


@pytest.mark.slow
def test_every_grid_context_changes_the_reference_result():
    nominal = reference("nominal")
    for name in GRID:
        if name != "nominal":
            assert reference(name) != nominal, name


def test_reference_rejects_noise_and_mixed_forms():
    noisy = Context().replace(**{"sensor_r.noise_q": 1e-5})
    with pytest.raises(SosmcError, match="noise-free"):
        simulate_dop853(_policy(noisy), context=noisy)
    quantized = Context().replace(**{"sensor_phi.quantization": 1e-4})
    with pytest.raises(SosmcError, match="unquantized"):
        simulate_dop853(_policy(quantized), context=quantized)
    with pytest.raises(SosmcError, match="not both"):
        simulate_dop853(_policy(Context()), context=Context(), Ts=0.01)


def test_legacy_keywords_equal_the_context_form():
    plant = sg.PlantParams().with_tau_e(0.005)
    ctx = Context.from_plant_params(plant)
    legacy = simulate_dop853(AdaptiveSOSMC(gamma=10.0), plant=plant, rtol=1e-7, atol=1e-9)
    assert legacy == simulate_dop853(AdaptiveSOSMC(gamma=10.0), context=ctx, rtol=1e-7, atol=1e-9)


# ----------------------------------------------------------------------------------------------------------
# SPEC section 8's measured facts
# ----------------------------------------------------------------------------------------------------------


def test_spec8_nominal_circle_about_70_um():
    rms_r, rms_phi = reference("nominal")
    assert math.hypot(rms_r, rms_phi) == pytest.approx(70e-6, rel=0.05)


def test_spec8_one_sample_delay_about_5_5_mm_in_both_dof():
    rms_r, rms_phi = reference("delay_1")
    assert rms_r == pytest.approx(5.5e-3, rel=0.1)
    assert rms_phi == pytest.approx(5.5e-3, rel=0.1)


@pytest.mark.slow
def test_spec8_two_sample_delay_diverges():
    ctx = Context(delay=2)
    assert simulate_dop853(_policy(ctx), context=ctx) == (None, None)
    res = env_result(ctx)
    assert res.diverged
    assert 1.0 < res.divergence_time < 2.0  # "near t = 1.5 s"


@pytest.mark.slow
def test_spec8_friction_costs():
    nominal = math.hypot(*reference("nominal"))
    assert math.hypot(*reference("viscous_friction")) / nominal == pytest.approx(8.0, rel=0.15)
    assert math.hypot(*reference("coulomb_friction")) / nominal == pytest.approx(2.5, rel=0.15)


@pytest.mark.slow
def test_spec8_mirror_symmetry_of_the_reference():
    ccw = Context().replace(**{"path.phase": -0.7})
    assert simulate_dop853(_policy(ccw), context=ccw) == reference("clockwise_phase")


@pytest.mark.parametrize("phase", [0.0, 0.7])
def test_clockwise_circle_gives_exactly_the_counter_clockwise_rms(phase):
    # mirror symmetry phi -> -phi of the plant and the laws: the clockwise circle of start phase -p0 is the
    # mirror image of the counter-clockwise one of start phase p0
    ccw = Context().replace(**{"path.phase": phase})
    cw = Context().replace(**{"path.direction": -1, "path.phase": -phase})
    a, b = env_result(ccw), env_result(cw)
    assert not a.diverged
    assert (b.rms_r, b.rms_phi) == (a.rms_r, a.rms_phi)
