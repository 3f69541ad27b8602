r"""Dynamics of the RT-robot (SPEC section 1; the paper's eq. 4 and Appendix).

Generalized coordinates ``q = [r, phi]`` (radial position [m], angle [rad]) in the
horizontal plane (no gravity; friction and an external disturbance only in a context that
sets them, :func:`rhs_values_ext`, SPEC section 7). The plant state is
``x = [r, phi, r_dot, phi_dot, F, T]``, where ``F`` [N] and ``T`` [N m] are what the
motors actually deliver. Mechanics (eq. 4):

.. math::

    \theta_1 \ddot r - (\theta_1 r - \theta_2)\dot\varphi^2 = F, \qquad
    (\theta_1 r^2 - 2\theta_2 r + \theta_3)\ddot\varphi + 2(\theta_1 r - \theta_2)\dot r\dot\varphi = T

i.e. ``H(q) q_ddot + C(q, q_dot) q_dot = f``. Motors (unmodeled by the controllers):

.. math::

    \dot f_j = \frac{R}{L}(u_j - f_j) - \frac{1}{L}\left(\frac{k_m}{i_j}\right)^2 \dot q_j

Every function here is pure (returns new arrays) except the ``*_into`` kernels, which
write into a caller-provided ``out`` and are what the integrator uses. All are
numba-compilable; see :mod:`sosmc_gym._jit`.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from .params import (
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

# Indices into the plant state x.
X_R, X_PHI, X_R_DOT, X_PHI_DOT, X_F, X_T = range(6)
N_STATE = 6


@njit
def H(q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Inertia matrix ``H(q) = diag(theta1, theta1 r^2 - 2 theta2 r + theta3)``.

    Parameters
    ----------
    q : ndarray, shape (2,)
        ``[r, phi]`` [m, rad].
    theta : ndarray, shape (3,)
        ``[theta1, theta2, theta3]`` [kg, kg m, kg m^2].

    Returns
    -------
    ndarray, shape (2, 2)
        [kg, kg m^2].
    """
    r = q[0]
    out = np.zeros((2, 2))
    out[0, 0] = theta[0]
    out[1, 1] = theta[0] * r * r - 2.0 * theta[1] * r + theta[2]
    return out


@njit
def C(q: np.ndarray, q_dot: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Coriolis/centrifugal matrix with ``H_dot - 2 C`` skew symmetric.

    ``C = [[0, -(theta1 r - theta2) phi_dot], [(theta1 r - theta2) phi_dot, (theta1 r - theta2) r_dot]]``.

    Parameters
    ----------
    q : ndarray, shape (2,)
        ``[r, phi]`` [m, rad].
    q_dot : ndarray, shape (2,)
        ``[r_dot, phi_dot]`` [m/s, rad/s].
    theta : ndarray, shape (3,)
        ``[theta1, theta2, theta3]`` [kg, kg m, kg m^2].

    Returns
    -------
    ndarray, shape (2, 2)
    """
    a = theta[0] * q[0] - theta[1]
    out = np.zeros((2, 2))
    out[0, 1] = -a * q_dot[1]
    out[1, 0] = a * q_dot[1]
    out[1, 1] = a * q_dot[0]
    return out


# Layout of the coefficient vector of rhs_coefficients(): the parameters as they enter the ODE.
# 0..8: the paper's plant with one motor per joint (the base coefficients, all the SIMD lanes of the batched
# integrator carry); 9..22: friction and disturbance pairs (r, phi); C_EXT: 1.0 if any of those is non-zero.
C_THETA1, C_THETA2, C_THETA3, C_INV_THETA1, C_R_OVER_L, C_BEMF_R, C_BEMF_PHI, C_RIGID, C_R_OVER_L_PHI = range(9)
N_BASE_COEFFS = 9
C_F_V, C_F_C, C_V_S, C_D0, C_D1, C_W_D, C_P_D = 9, 11, 13, 15, 17, 19, 21
C_EXT = 23
N_COEFFS = 24


@njit
def rhs_coefficients(p: np.ndarray, c: np.ndarray) -> None:
    """Fill ``c`` (N_COEFFS,) with the plant coefficients as they enter the ODE (computed once per episode).

    ``c = [theta1, theta2, theta3, 1/theta1, R_r/L_r, (k_m,r/i_r)^2/L_r, (k_m,phi/i_phi)^2/L_phi, rigid,
    R_phi/L_phi, F_v (2), F_c (2), v_s (2), d0 (2), d1 (2), 2 pi f_d (2), p_d (2), ext]`` with
    ``ext = 1`` when a friction or disturbance coefficient is non-zero (the ``C_*`` offsets).
    """
    c[C_THETA1] = p[P_THETA1]
    c[C_THETA2] = p[P_THETA2]
    c[C_THETA3] = p[P_THETA3]
    c[C_INV_THETA1] = 1.0 / p[P_THETA1]
    L = p[P_L]
    L_phi = p[P_L_PHI]
    b_r = p[P_K_M] / p[P_I_R]
    b_phi = p[P_K_M_PHI] / p[P_I_PHI]
    c[C_R_OVER_L] = p[P_R] / L
    c[C_BEMF_R] = b_r * b_r / L
    c[C_BEMF_PHI] = b_phi * b_phi / L_phi
    c[C_RIGID] = p[P_RIGID]
    c[C_R_OVER_L_PHI] = p[P_R_PHI] / L_phi
    ext = False
    for j in range(2):
        c[C_F_V + j] = p[P_F_V + j]
        c[C_F_C + j] = p[P_F_C + j]
        c[C_V_S + j] = p[P_V_S + j]
        c[C_D0 + j] = p[P_D0 + j]
        c[C_D1 + j] = p[P_D1 + j]
        c[C_W_D + j] = 2.0 * np.pi * p[P_F_D + j]
        c[C_P_D + j] = p[P_P_D + j]
        if p[P_F_V + j] != 0.0 or p[P_F_C + j] != 0.0 or p[P_D0 + j] != 0.0 or p[P_D1 + j] != 0.0:
            ext = True
    c[C_EXT] = 1.0 if ext else 0.0


@njit(error_model="numpy", inline="always")  # divisors theta1 and H22 > 0 (PlantParams checks)
def rhs_values(
    x0: float,
    x2: float,
    x3: float,
    x4: float,
    x5: float,
    u0: float,
    u1: float,
    theta1: float,
    theta2: float,
    theta3: float,
    inv_theta1: float,
    r_over_L: float,
    bemf_r: float,
    bemf_phi: float,
    rigid: float,
    r_over_L_phi: float,
) -> tuple[float, float, float, float, float, float]:
    """The plant ODE (eq. 4 and the motor law) on scalars: ``x_dot`` as a 6-tuple.

    ``x0, x2, x3, x4, x5`` are ``r, r_dot, phi_dot, F, T`` (``phi`` does not enter), ``u0, u1``
    the held command, and the remaining arguments the base coefficients of
    :func:`rhs_coefficients` in order (``C_THETA1 .. C_R_OVER_L_PHI``). Branch-free (the rigid case
    selects ``f = u`` and ``f_dot = 0``), so that loops over many robots vectorize. The one
    implementation of the paper's equations; :func:`rhs_values_ext` adds friction and disturbance.
    """
    is_rigid = rigid != 0.0
    F = u0 if is_rigid else x4
    T = u1 if is_rigid else x5
    r = x0
    a = theta1 * r - theta2
    d2 = (F + a * x3 * x3) * inv_theta1
    d3 = (T - 2.0 * a * x2 * x3) / (theta1 * r * r - 2.0 * theta2 * r + theta3)
    d4 = 0.0 if is_rigid else r_over_L * (u0 - x4) - bemf_r * x2
    d5 = 0.0 if is_rigid else r_over_L_phi * (u1 - x5) - bemf_phi * x3
    return x2, x3, d2, d3, d4, d5


@njit(error_model="numpy", inline="always")
def rhs_values_ext(
    x0: float, x2: float, x3: float, x4: float, x5: float, u0: float, u1: float, c: np.ndarray, t: float
) -> tuple[float, float, float, float, float, float]:
    """:func:`rhs_values` with joint friction and the external disturbance (SPEC section 7), at time ``t`` [s].

    ``H q_ddot + C q_dot + g(q_dot) = f + d(t)`` with ``g_j = F_v,j q_dot_j + F_c,j tanh(q_dot_j / v_s,j)`` and
    ``d_j(t) = d0_j + d1_j sin(2 pi f_d,j t + p_d,j)``; ``c`` is the whole coefficient vector of
    :func:`rhs_coefficients`. The motor law is that of :func:`rhs_values` (friction acts on the joint).
    """
    is_rigid = c[C_RIGID] != 0.0
    F = u0 if is_rigid else x4
    T = u1 if is_rigid else x5
    r = x0
    theta1, theta2 = c[C_THETA1], c[C_THETA2]
    a = theta1 * r - theta2
    g_r = c[C_F_V] * x2 + c[C_F_C] * np.tanh(x2 / c[C_V_S])
    g_phi = c[C_F_V + 1] * x3 + c[C_F_C + 1] * np.tanh(x3 / c[C_V_S + 1])
    d_r = c[C_D0] + c[C_D1] * np.sin(c[C_W_D] * t + c[C_P_D])
    d_phi = c[C_D0 + 1] + c[C_D1 + 1] * np.sin(c[C_W_D + 1] * t + c[C_P_D + 1])
    d2 = (F + a * x3 * x3 - g_r + d_r) * c[C_INV_THETA1]
    d3 = (T - 2.0 * a * x2 * x3 - g_phi + d_phi) / (theta1 * r * r - 2.0 * theta2 * r + c[C_THETA3])
    d4 = 0.0 if is_rigid else c[C_R_OVER_L] * (u0 - x4) - c[C_BEMF_R] * x2
    d5 = 0.0 if is_rigid else c[C_R_OVER_L_PHI] * (u1 - x5) - c[C_BEMF_PHI] * x3
    return x2, x3, d2, d3, d4, d5


@njit(error_model="numpy", inline="always")
def rhs_any(
    x0: float, x2: float, x3: float, x4: float, x5: float, u0: float, u1: float, c: np.ndarray, t: float
) -> tuple[float, float, float, float, float, float]:
    """:func:`rhs_values_ext` if ``c[C_EXT]`` else :func:`rhs_values` (the base arithmetic, bit for bit)."""
    if c[C_EXT] != 0.0:
        return rhs_values_ext(x0, x2, x3, x4, x5, u0, u1, c, t)
    return rhs_values(
        x0, x2, x3, x4, x5, u0, u1, c[C_THETA1], c[C_THETA2], c[C_THETA3], c[C_INV_THETA1], c[C_R_OVER_L],
        c[C_BEMF_R], c[C_BEMF_PHI], c[C_RIGID], c[C_R_OVER_L_PHI],
    )  # fmt: skip


@njit
def rhs_from_coefficients(x: np.ndarray, u: np.ndarray, c: np.ndarray, out: np.ndarray, t: float = 0.0) -> None:
    """The plant ODE at time ``t`` [s] with coefficients from :func:`rhs_coefficients` (:func:`rhs_any`)."""
    d = rhs_any(x[X_R], x[X_R_DOT], x[X_PHI_DOT], x[X_F], x[X_T], u[0], u[1], c, t)
    for j in range(N_STATE):
        out[j] = d[j]


@njit
def plant_rhs_into(x: np.ndarray, u: np.ndarray, p: np.ndarray, out: np.ndarray, t: float = 0.0) -> None:
    """Write ``x_dot = f(t, x, u; p)`` into ``out``.

    Parameters
    ----------
    x : ndarray, shape (6,)
        ``[r, phi, r_dot, phi_dot, F, T]`` [m, rad, m/s, rad/s, N, N m].
    u : ndarray, shape (2,)
        Commanded force and torque, held constant over the sample [N, N m].
    p : ndarray, shape (N_PLANT_PARAMS,)
        :meth:`PlantParams.as_array` or :meth:`~sosmc_gym.sim.context.Context.plant_vector`. With
        ``p[P_RIGID] == 1`` the motors are ideal: ``f = u`` acts on the joints and ``F_dot = T_dot = 0``.
    out : ndarray, shape (6,)
        Receives ``x_dot``.
    t : float
        Time [s]; only the disturbance ``d(t)`` depends on it (without one the plant is autonomous).
    """
    c = np.empty(N_COEFFS)
    rhs_coefficients(p, c)
    rhs_from_coefficients(x, u, c, out, t)


@njit
def plant_rhs(t: float, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``x_dot = f(t, x, u; p)`` for the robot with motors (or rigid, per ``p``).

    The signature follows python-control's ``updfcn(t, x, u, params)``; ``t`` [s] enters only
    through the disturbance ``d(t)`` (SPEC section 7). Returns a new array of shape (6,).
    """
    out = np.empty(N_STATE)
    plant_rhs_into(x, u, p, out, t)
    return out


@njit
def mechanical_rhs(q: np.ndarray, q_dot: np.ndarray, f: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Joint accelerations ``q_ddot = H^{-1} (f - C q_dot)`` of eq. 4.

    Parameters
    ----------
    q, q_dot : ndarray, shape (2,)
        [m, rad] and [m/s, rad/s].
    f : ndarray, shape (2,)
        Force and torque at the joints [N, N m].
    theta : ndarray, shape (3,)
        [kg, kg m, kg m^2].

    Returns
    -------
    ndarray, shape (2,)
        ``[r_ddot, phi_ddot]`` [m/s^2, rad/s^2].
    """
    Hq = H(q, theta)
    Cq = C(q, q_dot, theta)
    out = np.empty(2)
    out[0] = (f[0] - Cq[0, 0] * q_dot[0] - Cq[0, 1] * q_dot[1]) / Hq[0, 0]
    out[1] = (f[1] - Cq[1, 0] * q_dot[0] - Cq[1, 1] * q_dot[1]) / Hq[1, 1]
    return out


@njit
def kinetic_energy(x: np.ndarray, p: np.ndarray) -> float:
    """Kinetic energy ``0.5 q_dot^T H(q) q_dot`` of the mechanism [J]."""
    r = x[X_R]
    h22 = p[P_THETA1] * r * r - 2.0 * p[P_THETA2] * r + p[P_THETA3]
    return 0.5 * (p[P_THETA1] * x[X_R_DOT] ** 2 + h22 * x[X_PHI_DOT] ** 2)


def motor_rhs(f: np.ndarray, u: np.ndarray, q_dot: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``f_dot`` of the motor law for both joints, each with its own motor, vectorized over leading axes.

    Parameters
    ----------
    f, u, q_dot : ndarray, shape (..., 2)
        Delivered force/torque [N, N m], command [N, N m], joint velocity [m/s, rad/s].
    p : ndarray, shape (N_PLANT_PARAMS,)
        :meth:`PlantParams.as_array` or :meth:`~sosmc_gym.sim.context.Context.plant_vector`.
    """
    k_m = np.array([p[P_K_M], p[P_K_M_PHI]])
    R = np.array([p[P_R], p[P_R_PHI]])
    L = np.array([p[P_L], p[P_L_PHI]])
    b = k_m / np.array([p[P_I_R], p[P_I_PHI]])
    return (R / L) * (np.asarray(u) - f) - (b * b / L) * np.asarray(q_dot)
