"""The environment kernel shared by the scalar and the batched environments.

One sample of the sampled-data loop for a batch of ``N`` robots: integrate each plant
over ``[t_k, t_k + Ts]`` with its command held (:mod:`sosmc_gym.sim.integrate`), then form
the measurement at ``t_{k+1}``, the tracking errors of the metric (SPEC section 5) and
the divergence status. :class:`sosmc_gym.RTRobotEnv` calls it with ``N = 1``.

Observation layout (float32, shape (14,)); the ``O_*`` constants index it:

==== ============== ==========
Num  name           unit
==== ============== ==========
0    r              m
1    phi            rad
2    r_dot          m/s
3    phi_dot        rad/s
4    r_d            m
5    phi_d          rad
6    r_dot_d        m/s
7    phi_dot_d      rad/s
8    r_ddot_d       m/s^2
9    phi_ddot_d     rad/s^2
10   rbar           m        (r_d - r)
11   phibar         rad      (phi_d - phi)
12   rbar_dot       m/s
13   phibar_dot     rad/s
==== ============== ==========

The measured ``q, q_dot`` (optionally noisy and quantized) enter the observation; the
tracking errors of the metric always use the true state (:func:`~sosmc_gym.sim.metrics.tracking_errors_into`).

Packed buffers: this module is the one place that names their offsets (``O_*`` observation,
``F_*`` float buffer, ``I_*`` integer buffer, ``H_*`` history, ``C_*`` configuration, ``V_*``
info values, ``OUT_*`` output of :func:`vector_step`; the plant vector's ``P_*`` live in
:mod:`sosmc_gym.sim.params`). :data:`LAYOUTS` lists every field with its offset and width.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .dynamics import (
    C_BEMF_PHI,
    C_BEMF_R,
    C_D0,
    C_D1,
    C_EXT,
    C_F_C,
    C_F_V,
    C_INV_THETA1,
    C_P_D,
    C_R_OVER_L,
    C_R_OVER_L_PHI,
    C_RIGID,
    C_THETA1,
    C_THETA2,
    C_THETA3,
    C_V_S,
    C_W_D,
    N_COEFFS,
    N_STATE,
    X_F,
    X_PHI,
    X_PHI_DOT,
    X_R,
    X_R_DOT,
    X_T,
    rhs_coefficients,
)
from .integrate import bs32_zoh_coeffs, bs32_zoh_into, bs32_zoh_rows, bs32_zoh_rows_parallel
from .metrics import MAX_ERR_R, STATUS_NONFINITE, STATUS_OK, accumulate_window, tracking_errors_into
from .params import (
    N_PLANT_PARAMS,
    P_D0,
    P_D1,
    P_F_C,
    P_F_D,
    P_F_V,
    P_I_PHI,
    P_I_R,
    P_K_M,
    P_K_M_PHI,
    P_L,
    P_L_PHI,
    P_P_D,
    P_R,
    P_R_PHI,
    P_RIGID,
    P_THETA1,
    P_THETA2,
    P_THETA3,
    P_V_S,
)

OBS_NAMES = (
    "r", "phi", "r_dot", "phi_dot",
    "r_d", "phi_d", "r_dot_d", "phi_dot_d", "r_ddot_d", "phi_ddot_d",
    "rbar", "phibar", "rbar_dot", "phibar_dot",
)  # fmt: skip
OBS_UNITS = ("m", "rad", "m/s", "rad/s", "m", "rad", "m/s", "rad/s", "m/s^2", "rad/s^2", "m", "rad", "m/s", "rad/s")
N_OBS = len(OBS_NAMES)
O_R, O_PHI, O_R_DOT, O_PHI_DOT = 0, 1, 2, 3
O_Q, O_Q_DOT, O_Q_D, O_Q_DOT_D, O_Q_DDOT_D, O_QBAR, O_QBAR_DOT = 0, 2, 4, 6, 8, 10, 12

# fbuf, shape (1, N_FBUF): the float arrays of step_batch for row 0, then the info values.
F_X, F_H, F_U, F_NOISE, F_ERR, F_VALUES = 0, 6, 7, 9, 13, 15
N_FBUF = 23
# ibuf, int64, shape (1, N_IBUF): the integer arrays of step_batch for row 0.
I_K, I_N_EVALS, I_STATUS = 0, 1, 2
N_IBUF = 3
# hist, shape (K + 1, N_HIST): per sample k, the state and the metric's errors at k, the command of sample k and
# the measurement taken at k (what a delayed observation reads back).
H_X, H_ERR, H_U, H_MEAS = 0, 6, 8, 10
N_HIST = 14
# cfg, shape (N_CFG,): the settings step_single reads.
C_U_MAX, C_TS, C_RTOL, C_ATOL, C_INV_L2, C_REWARD_CLIP, C_CONTROL_COST_WEIGHT, C_QUANT = 0, 2, 3, 4, 5, 6, 7, 8
C_DELAY, C_REWARD_LOG, C_DIVERGENCE_COST = 10, 11, 12
N_CFG = 13
# rowf, shape (N, N_ROWF): the batched env's per-row float settings (its context).
RF_U_MAX, RF_QUANT, RF_X0 = 0, 2, 4
N_ROWF = 10
# rowi, int64, shape (N, N_ROWI): the batched env's per-row integer settings (its context): the horizon, the
# metric window [k0, k1), the measurement delay and the row's offset into the stacked reference tables.
RI_N_STEPS, RI_K0, RI_K1, RI_DELAY, RI_REF_OFF = 0, 1, 2, 3, 4
N_ROWI = 5
# info values, shape (N_VALUES,): fbuf[0, F_VALUES:] and the OUT_VALUES columns of vector_step's out.
V_Q_D, V_QBAR, V_U, V_F = 0, 2, 4, 6
N_VALUES = 8
# Columns of vector_step's out, shape (N, N_OUT): reward, its 5 terms, info values, t, terminated, truncated.
OUT_REWARD, OUT_TERMS, OUT_VALUES, OUT_T, OUT_TERMINATED, OUT_TRUNCATED = 0, 1, 6, 14, 15, 16
N_OUT = 17
#: Reward terms in the OUT_TERMS columns, as negated costs (the ``info["reward/..."]`` values):
#: tracking_r, tracking_phi, tracking, control, divergence.
N_TERMS = 5
# reward settings of vector_step, shape (N_REW,)
RW_INV_L2, RW_CLIP, RW_CONTROL_COST_WEIGHT, RW_LOG, RW_DIVERGENCE_COST = 0, 1, 2, 3, 4
N_REW = 5

#: The per-step tracking rewards (``RTRobotEnv(reward=...)``): ``"log"``, ``-log(1 + c)``, and ``"quadratic"``,
#: ``-c``, with ``c = (e_r^2 + e_phi^2) / l^2``.
REWARDS = ("log", "quadratic")

#: Every packed layout: name -> (length, ((field, offset, width), ...)), fields in order;
#: ``tests/test_kernel_layouts.py`` checks that they are distinct, contiguous and cover the length.
LAYOUTS: dict[str, tuple[int, tuple[tuple[str, int, int], ...]]] = {
    "obs": (N_OBS, (
        ("q", O_Q, 2), ("q_dot", O_Q_DOT, 2), ("q_d", O_Q_D, 2), ("q_dot_d", O_Q_DOT_D, 2),
        ("q_ddot_d", O_Q_DDOT_D, 2), ("qbar", O_QBAR, 2), ("qbar_dot", O_QBAR_DOT, 2),
    )),
    "fbuf": (N_FBUF, (
        ("X", F_X, N_STATE), ("h", F_H, 1), ("U", F_U, 2), ("noise", F_NOISE, 4), ("err", F_ERR, 2),
        ("values", F_VALUES, N_VALUES),
    )),
    "ibuf": (N_IBUF, (("k", I_K, 1), ("n_evals", I_N_EVALS, 1), ("status", I_STATUS, 1))),
    "hist": (N_HIST, (("x", H_X, N_STATE), ("err", H_ERR, 2), ("u", H_U, 2), ("meas", H_MEAS, 4))),
    "cfg": (N_CFG, (
        ("u_max", C_U_MAX, 2), ("Ts", C_TS, 1), ("rtol", C_RTOL, 1), ("atol", C_ATOL, 1), ("inv_l2", C_INV_L2, 1),
        ("reward_clip", C_REWARD_CLIP, 1), ("control_cost_weight", C_CONTROL_COST_WEIGHT, 1),
        ("quantization", C_QUANT, 2), ("delay", C_DELAY, 1), ("reward_log", C_REWARD_LOG, 1),
        ("divergence_cost", C_DIVERGENCE_COST, 1),
    )),
    "rowf": (N_ROWF, (("u_max", RF_U_MAX, 2), ("quantization", RF_QUANT, 2), ("x0", RF_X0, N_STATE))),
    "rowi": (N_ROWI, (
        ("n_steps", RI_N_STEPS, 1), ("k0", RI_K0, 1), ("k1", RI_K1, 1), ("delay", RI_DELAY, 1),
        ("ref_off", RI_REF_OFF, 1),
    )),
    "rew": (N_REW, (("inv_l2", RW_INV_L2, 1), ("reward_clip", RW_CLIP, 1),
                    ("control_cost_weight", RW_CONTROL_COST_WEIGHT, 1), ("reward_log", RW_LOG, 1),
                    ("divergence_cost", RW_DIVERGENCE_COST, 1))),
    "values": (N_VALUES, (("q_d", V_Q_D, 2), ("qbar", V_QBAR, 2), ("u", V_U, 2), ("f", V_F, 2))),
    "out": (N_OUT, (
        ("reward", OUT_REWARD, 1), ("terms", OUT_TERMS, N_TERMS), ("values", OUT_VALUES, N_VALUES),
        ("t", OUT_T, 1), ("terminated", OUT_TERMINATED, 1), ("truncated", OUT_TRUNCATED, 1),
    )),
    "plant": (N_PLANT_PARAMS, (
        ("theta1", P_THETA1, 1), ("theta2", P_THETA2, 1), ("theta3", P_THETA3, 1), ("k_m", P_K_M, 1),
        ("R", P_R, 1), ("L", P_L, 1), ("i_r", P_I_R, 1), ("i_phi", P_I_PHI, 1), ("rigid", P_RIGID, 1),
        ("k_m_phi", P_K_M_PHI, 1), ("R_phi", P_R_PHI, 1), ("L_phi", P_L_PHI, 1), ("F_v", P_F_V, 2),
        ("F_c", P_F_C, 2), ("v_s", P_V_S, 2), ("d0", P_D0, 2), ("d1", P_D1, 2), ("f_d", P_F_D, 2), ("p_d", P_P_D, 2),
    )),
    "coeffs": (N_COEFFS, (
        ("theta1", C_THETA1, 1), ("theta2", C_THETA2, 1), ("theta3", C_THETA3, 1), ("inv_theta1", C_INV_THETA1, 1),
        ("R_over_L", C_R_OVER_L, 1), ("bemf_r", C_BEMF_R, 1), ("bemf_phi", C_BEMF_PHI, 1), ("rigid", C_RIGID, 1),
        ("R_over_L_phi", C_R_OVER_L_PHI, 1), ("F_v", C_F_V, 2), ("F_c", C_F_C, 2), ("v_s", C_V_S, 2),
        ("d0", C_D0, 2), ("d1", C_D1, 2), ("w_d", C_W_D, 2), ("p_d", C_P_D, 2), ("ext", C_EXT, 1),
    )),
    "state": (N_STATE, (
        ("r", X_R, 1), ("phi", X_PHI, 1), ("r_dot", X_R_DOT, 1), ("phi_dot", X_PHI_DOT, 1), ("F", X_F, 1),
        ("T", X_T, 1),
    )),
}  # fmt: skip

#: Bound of every observation entry (the observation space is [-OBS_BOUND, OBS_BOUND]^14); a run
#: diverges (|r_d - r| > 0.25 m) long before a physical quantity gets near it.
OBS_BOUND = 1.0e6


@njit
def _clip32(v: float) -> float:
    return min(OBS_BOUND, max(-OBS_BOUND, v))



@njit
def measure(x: np.ndarray, noise: np.ndarray, quant: np.ndarray) -> tuple[float, float, float, float]:
    """The measurement ``r, phi, r_dot, phi_dot`` of the state ``x`` when it is taken (SPEC section 7).

    Noise is added to all four, then the positions are rounded to the encoder resolution ``quant``
    (0: none). Float64: a delayed observation reads back exactly what was measured.
    """
    m0 = x[X_R] + noise[0]
    m1 = x[X_PHI] + noise[1]
    if quant[0] > 0.0:
        m0 = np.round(m0 / quant[0]) * quant[0]
    if quant[1] > 0.0:
        m1 = np.round(m1 / quant[1]) * quant[1]
    return m0, m1, x[X_R_DOT] + noise[2], x[X_PHI_DOT] + noise[3]


@njit
def measure_into(x: np.ndarray, noise: np.ndarray, quant: np.ndarray, m: np.ndarray) -> None:
    """:func:`measure` written into ``m`` (4,)."""
    m[0], m[1], m[2], m[3] = measure(x, noise, quant)


@njit
def observation_into(m: np.ndarray, ref: np.ndarray, obs: np.ndarray) -> None:
    """The observation (``O_*`` layout) from a measurement ``m`` (4,) and the reference row ``ref`` (6,).

    ``q, q_dot`` and the errors ``qbar = q_d - q``, ``qbar_dot`` use the measurement; ``q_d, q_dot_d,
    q_ddot_d`` are the reference of the current sample (known in advance: never delayed).
    """
    obs[O_R] = _clip32(m[0])
    obs[O_PHI] = _clip32(m[1])
    obs[O_R_DOT] = _clip32(m[2])
    obs[O_PHI_DOT] = _clip32(m[3])
    for j in range(6):  # q_d, q_dot_d, q_ddot_d: the reference-table row
        obs[O_Q_D + j] = ref[j]
    obs[O_QBAR] = _clip32(ref[0] - m[0])
    obs[O_QBAR + 1] = _clip32(ref[1] - m[1])
    obs[O_QBAR_DOT] = _clip32(ref[2] - m[2])
    obs[O_QBAR_DOT + 1] = _clip32(ref[3] - m[3])


@njit
def observe_into(
    x: np.ndarray, ref: np.ndarray, noise: np.ndarray, quant: np.ndarray, obs: np.ndarray, err: np.ndarray
) -> int:
    """Measurement (undelayed), metric errors and divergence status at one sample.

    Parameters
    ----------
    x : ndarray, shape (6,)
        True plant state [SI].
    ref : ndarray, shape (6,)
        ``q_d, q_dot_d, q_ddot_d`` at this sample.
    noise : ndarray, shape (4,)
        Additive measurement noise on ``r, phi, r_dot, phi_dot`` [m, rad, m/s, rad/s].
    quant : ndarray, shape (2,)
        Encoder resolution of ``r, phi`` [m, rad]; 0 disables quantization.
    obs : ndarray, shape (14,)
        Receives the observation (any float dtype; values clipped to +-OBS_BOUND).
    err : ndarray, shape (2,)
        Receives the metric's errors ``r_d - r`` [m] and ``r_d (phi_d - phi)`` [m].

    Returns
    -------
    int
        A ``STATUS_*`` code (:func:`~sosmc_gym.sim.metrics.tracking_errors_into`).
    """
    m = np.empty(4)
    measure_into(x, noise, quant, m)
    observation_into(m, ref, obs)
    return tracking_errors_into(x, ref, err)


@njit
def _observe_delayed(
    x: np.ndarray, ref: np.ndarray, noise: np.ndarray, quant: np.ndarray, obs: np.ndarray, err: np.ndarray,
    mbuf: np.ndarray, kk: int, delay: int,
) -> int:  # fmt: skip
    """:func:`observe_into` at sample ``kk`` with a measurement delay of ``delay`` samples.

    The measurement of sample ``kk`` is stored in ``mbuf[kk % R]`` (``R = mbuf.shape[0] > delay``: a ring of the
    last ``R`` measurements, or the whole history) and the observation uses that of sample
    ``max(kk - delay, 0)``, ``mbuf[max(kk - delay, 0) % R]`` (SPEC section 7).
    """
    R = mbuf.shape[0]
    measure_into(x, noise, quant, mbuf[kk % R])
    kd = kk - delay
    if kd < 0:
        kd = 0
    observation_into(mbuf[kd % R], ref, obs)
    return tracking_errors_into(x, ref, err)


@njit
def _integrate_row(
    i: int, X: np.ndarray, h: np.ndarray, U: np.ndarray, Cf: np.ndarray, Ts: float, rtol: float, atol: float,
    t0: float,
) -> tuple[float, int, bool]:  # fmt: skip
    """One sample of row ``i`` with the scalar integrator (its coefficients ``Cf[i]``, from time ``t0``)."""
    return bs32_zoh_coeffs(X[i], U[i, 0], U[i, 1], Cf[i], Ts, rtol, atol, h[i], t0)


@njit
def _finish_row(
    i: int,
    X: np.ndarray,
    h: np.ndarray,
    U: np.ndarray,
    rigid: float,
    ref: np.ndarray,
    k: np.ndarray,
    noise: np.ndarray,
    quant: np.ndarray,
    obs: np.ndarray,
    err: np.ndarray,
    n_evals: np.ndarray,
    status: np.ndarray,
    h_next: float,
    ne: int,
    ok: bool,
    mbuf: np.ndarray,
    delay: int,
) -> None:
    """After the integration of row ``i``: rigid ``f = u``, counters, observation, status.

    ``ref`` is the row's reference table (sample ``k`` at ``ref[k]``); ``mbuf``/``delay`` as in
    :func:`_observe_delayed`.
    """
    if rigid != 0.0:  # rigid: the delivered force/torque is the command
        X[i, X_F] = U[i, 0]
        X[i, X_T] = U[i, 1]
    h[i] = h_next
    n_evals[i] = ne
    k[i] += 1
    kk = k[i]
    st = _observe_delayed(X[i], ref[kk], noise[i], quant, obs[i], err[i], mbuf, kk, delay)
    if not ok:
        st = STATUS_NONFINITE
    status[i] = st


@njit
def step_batch(
    X: np.ndarray,
    h: np.ndarray,
    U: np.ndarray,
    P: np.ndarray,
    ref_table: np.ndarray,
    k: np.ndarray,
    noise: np.ndarray,
    quant: np.ndarray,
    Ts: float,
    rtol: float,
    atol: float,
    obs: np.ndarray,
    err: np.ndarray,
    n_evals: np.ndarray,
    status: np.ndarray,
) -> None:
    """Advance ``N`` robots on one path and sample time by one sample, in place (no measurement delay).

    Parameters
    ----------
    X : ndarray, shape (N, 6)
        Plant states at ``t_k``; overwritten with the states at ``t_{k+1}``.
    h : ndarray, shape (N,)
        Integrator step proposals [s]; updated.
    U : ndarray, shape (N, 2)
        Commands held over the sample (already limited) [N, N m].
    P : ndarray, shape (N, N_PLANT_PARAMS)
        Plant parameter vectors (:meth:`PlantParams.as_array`, :meth:`Context.plant_vector`).
    ref_table : ndarray, shape (K + 1, 6)
        Reference at the sample instants (:meth:`CartesianPath.reference_table`).
    k : ndarray of int64, shape (N,)
        Sample index of each robot before the step; incremented.
    noise : ndarray, shape (N, 4)
        Measurement noise at ``t_{k+1}``.
    quant : ndarray, shape (2,)
        Encoder resolution [m, rad].
    Ts, rtol, atol : float
        Sample time [s] and integrator tolerances.
    obs : ndarray, shape (N, 14)
        Receives the observations at ``t_{k+1}``.
    err : ndarray, shape (N, 2)
        Receives the metric's tracking errors at ``t_{k+1}`` [m].
    n_evals : ndarray of int64, shape (N,)
        Receives the right-hand-side evaluations of this step.
    status : ndarray of int64, shape (N,)
        Receives the ``STATUS_*`` code at ``t_{k+1}``.
    """
    work = np.empty((7, N_COEFFS))
    mbuf = np.empty((1, 4))
    for i in range(X.shape[0]):
        h_next, ne, ok = bs32_zoh_into(X[i], U[i], P[i], Ts, rtol, atol, h[i], work, k[i] * Ts)
        _finish_row(i, X, h, U, P[i, P_RIGID], ref_table, k, noise, quant, obs, err, n_evals, status,
                    h_next, ne, ok, mbuf, 0)  # fmt: skip


@njit
def limit_action_into(a: np.ndarray, u_max: np.ndarray, u: np.ndarray) -> float:
    """The actuator limit: ``u = clip(a, -1, 1) * u_max``; returns ``|clip(a, -1, 1)|^2``.

    Parameters
    ----------
    a : ndarray, shape (2,)
        Action in the env's action space (finite).
    u_max : ndarray, shape (2,)
        Actuator limit [N, N m].
    u : ndarray, shape (2,)
        Receives the command [N, N m].
    """
    a2 = 0.0
    for j in range(2):
        aj = min(1.0, max(-1.0, float(a[j])))
        a2 += aj * aj
        u[j] = aj * u_max[j]
    return a2


def worst_tracking_cost(reward: str, reward_length_scale: float) -> float:
    """The per-step tracking cost at the divergence threshold: one error of ``MAX_ERR_R = 0.25 m``.

    ``c* = (0.25 m / l)^2``; ``log(1 + c*)`` for the log reward (15.65 at ``l = 0.1 mm``), ``c*`` for the
    quadratic one (6.25e6 at ``l = 0.1 mm``). The log reward's default cap and the default per-step charge of
    the divergence penalty (:class:`~sosmc_gym.RTRobotEnv`, Rewards).

    Parameters
    ----------
    reward : str
        ``"log"`` or ``"quadratic"`` (:data:`REWARDS`).
    reward_length_scale : float
        ``l`` [m].

    Returns
    -------
    float
        The cost (dimensionless).
    """
    if reward not in REWARDS:
        raise ValueError(f"Unknown reward {reward!r}. Available: {list(REWARDS)}")
    c = (MAX_ERR_R / reward_length_scale) ** 2
    return math.log1p(c) if reward == "log" else c


@njit
def reward_terms(
    err: np.ndarray, a2: float, inv_l2: float, reward_clip: float, control_cost_weight: float, log_reward: float
) -> tuple[float, float, float, float]:
    """The reward's terms (:class:`~sosmc_gym.RTRobotEnv`, Rewards) from the metric's errors.

    ``c_r = e_r^2 / l^2``, ``c_phi = e_phi^2 / l^2`` with each error capped at 1 m (finite
    even when diverged), ``c = c_r + c_phi``; ``tracking = min(log(1 + c), reward_clip)`` for the
    log reward, ``min(c, reward_clip)`` for the quadratic one; ``control = control_cost_weight * |a|^2``.
    The reward is ``-tracking - control`` (minus :func:`divergence_cost` when the step diverged).

    Parameters
    ----------
    err : ndarray, shape (2,)
        ``e_r``, ``e_phi`` [m] at the new sample.
    a2 : float
        ``|clip(a)|^2``.
    inv_l2 : float
        ``1 / reward_length_scale^2`` [1/m^2].
    reward_clip : float
        Cap of the tracking cost (``inf`` for none).
    control_cost_weight : float
        Weight of ``|a|^2``.
    log_reward : float
        1.0: the log reward ``log(1 + c)``; 0.0: the quadratic ``c``.

    Returns
    -------
    c_r, c_phi, tracking, control : float
    """
    e_r = err[0]
    e_phi = err[1]
    if not abs(e_r) <= 1.0:
        e_r = 1.0
    if not abs(e_phi) <= 1.0:
        e_phi = 1.0
    c_r = e_r * e_r * inv_l2
    c_phi = e_phi * e_phi * inv_l2
    tracking = c_r + c_phi
    if log_reward != 0.0:
        tracking = math.log1p(tracking)
    if tracking > reward_clip:
        tracking = reward_clip
    return c_r, c_phi, tracking, control_cost_weight * a2


@njit
def divergence_cost(status: int, k: int, n_steps: int, cost_per_step: float) -> float:
    """The divergence penalty of a step: ``cost_per_step * (n_steps - k)`` if it diverged, else 0.

    A run that diverges at sample ``k`` pays the worst per-step cost for every step of the horizon it
    will not run, so that diverging early never raises the return (:class:`~sosmc_gym.RTRobotEnv`, Rewards).

    Parameters
    ----------
    status : int
        The step's ``STATUS_*`` code (``STATUS_OK``: no penalty).
    k : int
        The new sample index.
    n_steps : int
        The horizon [samples].
    cost_per_step : float
        Charge per remaining step (0: no penalty).

    Returns
    -------
    float
        The penalty (>= 0), subtracted from the reward.
    """
    if status == STATUS_OK or cost_per_step == 0.0:
        return 0.0
    remaining = n_steps - k
    if remaining < 0:
        remaining = 0
    return cost_per_step * remaining


@njit
def step_single(
    a: np.ndarray,
    cfg: np.ndarray,
    fbuf: np.ndarray,
    ibuf: np.ndarray,
    P: np.ndarray,
    ref_table: np.ndarray,
    obs: np.ndarray,
    hist: np.ndarray,
) -> tuple[int, float, float, float, float, float, int]:
    """The scalar environment's step: limit the action, advance row 0 by one sample, record.

    ``a`` (2,) is clipped to [-1, 1] and scaled by ``u_max`` into ``U[0]``
    (:func:`limit_action_into`); the plant is integrated from ``t_k = k Ts`` (:func:`bs32_zoh_into`);
    the new state, errors, command and measurement are written into row ``k`` of the history, and
    the observation uses the measurement of sample ``max(k - delay, 0)``; the reward terms come from
    :func:`reward_terms` and :func:`divergence_cost`. The arrays come packed (few arguments: numba's call
    overhead grows with them).

    Parameters
    ----------
    a : ndarray, shape (2,)
        Action.
    cfg : ndarray, shape (N_CFG,)
        ``u_max (2), Ts, rtol, atol, inv_l2, reward_clip, control_cost_weight, quantization (2), delay,
        reward_log, divergence_cost`` at the ``C_*`` offsets.
    fbuf : ndarray, shape (1, N_FBUF)
        ``X (6) | h | U (2) | noise (4) | err (2)``, and ``values (8)``, which receives
        ``[q_d (2), qbar (2), u (2), f (2)]`` (``V_*`` offsets) for ``info``; ``F_*`` offsets.
    ibuf : ndarray of int64, shape (1, N_IBUF)
        ``k | n_evals | status`` at the ``I_*`` offsets.
    P : ndarray, shape (1, N_PLANT_PARAMS)
        The plant vector.
    ref_table : ndarray, shape (K + 1, 6)
        The reference at the samples (``K``: the horizon ``n_steps``).
    obs : ndarray, shape (1, 14)
        Receives the observation.
    hist : ndarray, shape (K + 1, N_HIST)
        History per sample (``H_*`` offsets): state (6), errors (2), in row ``k - 1`` the command
        of sample ``k - 1`` (2), and the measurement (4).

    Returns
    -------
    status : int
        A ``STATUS_*`` code, or -1 (nothing done) if ``a`` is not finite.
    c_r, c_phi, tracking, control : float
        Reward terms (:func:`reward_terms`).
    divergence : float
        The divergence penalty (:func:`divergence_cost`); the reward is ``-tracking - control - divergence``.
    n_rhs_evals : int
        Right-hand-side evaluations of this step.
    """
    u_max = cfg[C_U_MAX : C_U_MAX + 2]
    Ts, rtol, atol = cfg[C_TS], cfg[C_RTOL], cfg[C_ATOL]
    inv_l2, reward_clip, control_cost_weight = cfg[C_INV_L2], cfg[C_REWARD_CLIP], cfg[C_CONTROL_COST_WEIGHT]
    log_reward, cost_per_step = cfg[C_REWARD_LOG], cfg[C_DIVERGENCE_COST]
    quant = cfg[C_QUANT : C_QUANT + 2]
    delay = int(cfg[C_DELAY])
    X, h, U = fbuf[:, F_X : F_X + N_STATE], fbuf[:, F_H], fbuf[:, F_U : F_U + 2]
    noise, err = fbuf[:, F_NOISE : F_NOISE + 4], fbuf[:, F_ERR : F_ERR + 2]
    k, n_evals, status = ibuf[:, I_K], ibuf[:, I_N_EVALS], ibuf[:, I_STATUS]
    hist_x, hist_err, hist_u = hist[:, H_X : H_X + N_STATE], hist[:, H_ERR : H_ERR + 2], hist[:, H_U : H_U + 2]
    hist_m = hist[:, H_MEAS : H_MEAS + 4]
    values = fbuf[0, F_VALUES : F_VALUES + N_VALUES]
    if not (np.isfinite(a[0]) and np.isfinite(a[1])):
        return -1, 0.0, 0.0, 0.0, 0.0, 0.0, 0
    a2 = limit_action_into(a, u_max, U[0])
    work = np.empty((7, N_COEFFS))
    h_next, ne, ok = bs32_zoh_into(X[0], U[0], P[0], Ts, rtol, atol, h[0], work, k[0] * Ts)
    _finish_row(0, X, h, U, P[0, P_RIGID], ref_table, k, noise, quant, obs, err, n_evals, status, h_next, ne, ok,
                hist_m, delay)  # fmt: skip
    kk = k[0]
    for j in range(N_STATE):
        hist_x[kk, j] = X[0, j]
    hist_err[kk, 0] = err[0, 0]
    hist_err[kk, 1] = err[0, 1]
    hist_u[kk - 1, 0] = U[0, 0]
    hist_u[kk - 1, 1] = U[0, 1]
    c_r, c_phi, tracking, control = reward_terms(err[0], a2, inv_l2, reward_clip, control_cost_weight, log_reward)
    divergence = divergence_cost(status[0], kk, ref_table.shape[0] - 1, cost_per_step)
    _info_values(0, X, U, ref_table[kk], values)
    return status[0], c_r, c_phi, tracking, control, divergence, n_evals[0]


@njit
def coefficients_rows(P: np.ndarray) -> np.ndarray:
    """:func:`~sosmc_gym.sim.dynamics.rhs_coefficients` of every row of ``P`` (N, N_PLANT_PARAMS): (N, N_COEFFS)."""
    Cf = np.empty((P.shape[0], N_COEFFS))
    for i in range(P.shape[0]):
        rhs_coefficients(P[i], Cf[i])
    return Cf


@njit
def _info_values(i: int, X: np.ndarray, U: np.ndarray, ref: np.ndarray, values: np.ndarray) -> None:
    """Info values (``V_*`` offsets): ``q_d``, true ``qbar = q_d - q``, ``u``, ``f`` of row ``i`` (``ref``: its row)."""
    values[V_Q_D] = ref[0]
    values[V_Q_D + 1] = ref[1]
    values[V_QBAR] = ref[0] - X[i, X_R]
    values[V_QBAR + 1] = ref[1] - X[i, X_PHI]
    values[V_U] = U[i, 0]
    values[V_U + 1] = U[i, 1]
    values[V_F] = X[i, X_F]
    values[V_F + 1] = X[i, X_T]


@njit
def _reset_row(
    i: int,
    X: np.ndarray,
    h: np.ndarray,
    U: np.ndarray,
    Ts: np.ndarray,
    rowf: np.ndarray,
    rowi: np.ndarray,
    ref: np.ndarray,
    k: np.ndarray,
    noise: np.ndarray,
    meas: np.ndarray,
    obs: np.ndarray,
    err: np.ndarray,
    n_evals: np.ndarray,
    status: np.ndarray,
    win: np.ndarray,
    ep_evals: np.ndarray,
) -> None:
    """Row ``i`` at its initial state ``rowf[i, RF_X0:]`` (``q_d(0) + dq0``, ``q_dot0``, ``f = 0``), observed."""
    for j in range(N_STATE):
        X[i, j] = rowf[i, RF_X0 + j]
    h[i] = Ts[i] / 8.0
    U[i, 0] = 0.0
    U[i, 1] = 0.0
    k[i] = 0
    n_evals[i] = 0
    off = rowi[i, RI_REF_OFF]
    status[i] = _observe_delayed(X[i], ref[off], noise[i], rowf[i, RF_QUANT : RF_QUANT + 2], obs[i], err[i],
                                 meas[i], 0, 0)  # fmt: skip
    ep_evals[i] = 0
    win[i, 0] = 0.0
    win[i, 1] = 0.0
    accumulate_window(win[i], err[i], 0, rowi[i, RI_K0], rowi[i, RI_K1])


@njit
def vector_reset(
    mask: np.ndarray,
    X: np.ndarray,
    h: np.ndarray,
    U: np.ndarray,
    Ts: np.ndarray,
    rowf: np.ndarray,
    rowi: np.ndarray,
    ref: np.ndarray,
    k: np.ndarray,
    noise: np.ndarray,
    meas: np.ndarray,
    obs: np.ndarray,
    err: np.ndarray,
    n_evals: np.ndarray,
    status: np.ndarray,
    win: np.ndarray,
    ep_evals: np.ndarray,
) -> None:
    """Put the rows with ``mask[i]`` at their initial state, observe them, restart their episode statistics.

    Arguments as in :func:`vector_step`.
    """
    for i in range(X.shape[0]):
        if mask[i]:
            _reset_row(i, X, h, U, Ts, rowf, rowi, ref, k, noise, meas, obs, err, n_evals, status, win, ep_evals)


@njit
def vector_step(
    actions: np.ndarray,
    autoreset: np.ndarray,
    X: np.ndarray,
    h: np.ndarray,
    U: np.ndarray,
    Cf: np.ndarray,
    Ts: np.ndarray,
    rowf: np.ndarray,
    rowi: np.ndarray,
    ref: np.ndarray,
    k: np.ndarray,
    noise: np.ndarray,
    meas: np.ndarray,
    obs: np.ndarray,
    err: np.ndarray,
    n_evals: np.ndarray,
    status: np.ndarray,
    win: np.ndarray,
    ep_evals: np.ndarray,
    rtol: float,
    atol: float,
    rew: np.ndarray,
    out: np.ndarray,
    n_threads: int,
) -> None:
    """One step of the batched environment: :func:`step_single`'s work for ``N`` rows, each with its own context.

    Rows with ``autoreset[i]`` are reset (Gymnasium's next-step autoreset: their action is
    ignored, their reward is 0); the others get ``u = clip(a, -1, 1) u_max`` (their own ``u_max``,
    :func:`limit_action_into`), one sample of the integrator and the reward terms of
    :func:`reward_terms` and :func:`divergence_cost` (with the row's horizon). Rows without friction and
    disturbance are integrated ``LANES`` at a time
    (:func:`~sosmc_gym.sim.integrate.bs32_zoh_rows`), the others one by one
    (:func:`~sosmc_gym.sim.integrate.bs32_zoh_coeffs`); both run the scalar env's arithmetic.

    Parameters
    ----------
    actions : ndarray, shape (N, 2)
        Actions in [-1, 1] (finite; checked by the caller).
    autoreset : ndarray of bool, shape (N,)
        Rows to reset instead of stepping.
    X, h, U : ndarray, shapes (N, 6), (N,), (N, 2)
        Plant states, step proposals [s] and held commands [N, N m]; updated.
    Cf : ndarray, shape (N, N_COEFFS)
        ODE coefficients (:func:`coefficients_rows` of the rows' plant vectors).
    Ts : ndarray, shape (N,)
        Sample time of each row [s].
    rowf, rowi : ndarray, shapes (N, N_ROWF), (N, N_ROWI)
        Per-row settings (``RF_*``: ``u_max``, quantization, initial state; ``RI_*``: horizon, metric window
        ``[k0, k1)``, delay, offset of the row's reference table in ``ref``).
    ref : ndarray, shape (M, 6)
        The rows' reference tables stacked: row ``i`` at sample ``k`` reads ``ref[rowi[i, RI_REF_OFF] + k]``.
    k : ndarray of int64, shape (N,)
        Sample index of each row; incremented.
    noise : ndarray, shape (N, 4)
        Measurement noise at the new sample.
    meas : ndarray, shape (N, R, 4)
        Ring of each row's last ``R > max delay`` measurements.
    obs, err, n_evals, status : ndarray
        Receive the observations (N, 14), metric errors (N, 2) [m], evaluations and ``STATUS_*`` codes.
    win : ndarray, shape (N, 2)
        Running sums of ``e_r^2``, ``e_phi^2`` over the metric window [m^2]; updated.
    ep_evals : ndarray of int64, shape (N,)
        Right-hand-side evaluations of the episode so far; updated.
    rtol, atol : float
        Integrator tolerances.
    rew : ndarray, shape (N_REW,)
        ``inv_l2, reward_clip, control_cost_weight, reward_log, divergence_cost`` (``RW_*``; ``reward_clip = inf``
        for none, ``reward_log`` 1.0 for the log reward, ``divergence_cost`` 0 for no divergence penalty).
    out : ndarray, shape (N, N_OUT)
        Receives, per row (the ``OUT_*`` columns): the reward, the info's reward terms
        ``-c_r, -c_phi, -tracking, -control, -divergence`` (zeros for reset rows), ``[q_d, qbar, u, f]`` at the
        new sample (as :func:`step_single`), ``t`` [s], and ``terminated``, ``truncated`` as 0/1.
    n_threads : int
        1: integrate on this thread; more: the lanes in that many blocks on numba's threads.
    """
    n = X.shape[0]
    rows = np.empty(n, dtype=np.int64)
    a2 = np.empty(n)
    ok = np.ones(n, dtype=np.bool_)
    m = 0
    for i in range(n):
        if autoreset[i]:
            _reset_row(i, X, h, U, Ts, rowf, rowi, ref, k, noise, meas, obs, err, n_evals, status, win, ep_evals)
            out[i, OUT_REWARD] = 0.0
            for j in range(N_TERMS):
                out[i, OUT_TERMS + j] = 0.0
            out[i, OUT_TERMINATED] = 0.0
            out[i, OUT_TRUNCATED] = 0.0
        else:
            a2[i] = limit_action_into(actions[i], rowf[i, RF_U_MAX : RF_U_MAX + 2], U[i])
            if Cf[i, C_EXT] == 0.0:
                rows[m] = i
                m += 1
    # the integration: the scalar integrator's arithmetic, LANES robots at a time
    if n_threads > 1:
        bs32_zoh_rows_parallel(rows[:m], n_threads, X, U, Cf, Ts, rtol, atol, h, n_evals, ok)
    else:
        bs32_zoh_rows(rows[:m], X, U, Cf, Ts, rtol, atol, h, n_evals, ok)
    for i in range(n):  # friction or disturbance: the scalar integrator (time-dependent, not vectorized)
        if not autoreset[i] and Cf[i, C_EXT] != 0.0:
            h_next, ne, oki = _integrate_row(i, X, h, U, Cf, Ts[i], rtol, atol, k[i] * Ts[i])
            h[i] = h_next
            n_evals[i] = ne
            ok[i] = oki
    for i in range(n):
        off = rowi[i, RI_REF_OFF]
        if not autoreset[i]:
            _finish_row(i, X, h, U, Cf[i, C_RIGID], ref[off:], k, noise, rowf[i, RF_QUANT : RF_QUANT + 2], obs, err,
                        n_evals, status, h[i], n_evals[i], ok[i], meas[i], rowi[i, RI_DELAY])  # fmt: skip
            ep_evals[i] += n_evals[i]
            kk = k[i]
            accumulate_window(win[i], err[i], kk, rowi[i, RI_K0], rowi[i, RI_K1])
            c_r, c_phi, tracking, control = reward_terms(
                err[i], a2[i], rew[RW_INV_L2], rew[RW_CLIP], rew[RW_CONTROL_COST_WEIGHT], rew[RW_LOG]
            )
            divergence = divergence_cost(status[i], kk, rowi[i, RI_N_STEPS], rew[RW_DIVERGENCE_COST])
            out[i, OUT_REWARD] = -tracking - control - divergence
            out[i, OUT_TERMS] = -c_r
            out[i, OUT_TERMS + 1] = -c_phi
            out[i, OUT_TERMS + 2] = -tracking
            out[i, OUT_TERMS + 3] = -control
            out[i, OUT_TERMS + 4] = -divergence
            terminated = status[i] != STATUS_OK
            out[i, OUT_TERMINATED] = 1.0 if terminated else 0.0
            out[i, OUT_TRUNCATED] = 1.0 if (not terminated and kk >= rowi[i, RI_N_STEPS]) else 0.0
        _info_values(i, X, U, ref[off + k[i]], out[i, OUT_VALUES : OUT_VALUES + N_VALUES])
        out[i, OUT_T] = k[i] * Ts[i]
