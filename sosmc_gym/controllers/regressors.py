r"""Regressors and the small nonlinearities shared by the reference controllers (SPEC section 4).

Both laws are linear in the parameters, ``u = Y theta_hat``. With ``vb = q_dot + v``,

.. math::

    Y(q, \dot q, h, v) = \begin{bmatrix}
        h_r - r\dot\varphi\, \bar v_\varphi & \dot\varphi\, \bar v_\varphi & 0 \\
        r(r h_\varphi + \dot\varphi \bar v_r + \dot r \bar v_\varphi) &
        -2 r h_\varphi - \dot\varphi \bar v_r - \dot r \bar v_\varphi & h_\varphi
    \end{bmatrix}

is Kelly's ``Y_k``; ``v = 0`` gives the SOSMC regressor ``Y_s``. They satisfy
``Y_s theta = H h + C q_dot`` and ``Y_k theta = H h + C (q_dot + v)``.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit


@njit
def sat(x: float, Phi: float) -> float:
    """Boundary-layer saturation ``sign(x)`` if ``|x| > Phi`` else ``x / Phi``.

    Parameters
    ----------
    x : float
        Argument (a component of ``s_dot``) [m/s or rad/s].
    Phi : float
        Boundary-layer width, > 0 [m/s or rad/s] (not the angle ``phi``).
    """
    if x > Phi:
        return 1.0
    if x < -Phi:
        return -1.0
    return x / Phi


@njit
def regressor_into(
    r: float, r_dot: float, phi_dot: float, vb_r: float, vb_phi: float, h_r: float, h_phi: float, Y: np.ndarray
) -> None:
    """Write Kelly's regressor ``Y_k`` (or ``Y_s`` when ``vb = q_dot``) into ``Y`` (2, 3)."""
    Y[0, 0] = h_r - r * phi_dot * vb_phi
    Y[0, 1] = phi_dot * vb_phi
    Y[0, 2] = 0.0
    c = phi_dot * vb_r + r_dot * vb_phi
    Y[1, 0] = r * (r * h_phi + c)
    Y[1, 1] = -2.0 * r * h_phi - c
    Y[1, 2] = h_phi


@njit
def Y_s(q: np.ndarray, q_dot: np.ndarray, h: np.ndarray) -> np.ndarray:
    """SOSMC regressor ``Y_s(q, q_dot, h)``, shape (2, 3), with ``Y_s theta = H h + C q_dot``.

    Parameters
    ----------
    q : ndarray, shape (2,)
        ``[r, phi]`` [m, rad].
    q_dot : ndarray, shape (2,)
        ``[r_dot, phi_dot]`` [m/s, rad/s].
    h : ndarray, shape (2,)
        Desired acceleration ``[h_r, h_phi]`` [m/s^2, rad/s^2].
    """
    Y = np.empty((2, 3))
    regressor_into(q[0], q_dot[0], q_dot[1], q_dot[0], q_dot[1], h[0], h[1], Y)
    return Y


@njit
def Y_k(q: np.ndarray, q_dot: np.ndarray, h: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Kelly's regressor ``Y_k(q, q_dot, h, v)``, shape (2, 3), with ``Y_k theta = H h + C (q_dot + v)``.

    Parameters
    ----------
    q : ndarray, shape (2,)
        ``[r, phi]`` [m, rad].
    q_dot : ndarray, shape (2,)
        ``[r_dot, phi_dot]`` [m/s, rad/s].
    h : ndarray, shape (2,)
        ``q_ddot_d + K_d qbar_dot + K_p qbar`` [m/s^2, rad/s^2].
    v : ndarray, shape (2,)
        Filtered tracking error of eq. 3 [m/s, rad/s].
    """
    Y = np.empty((2, 3))
    regressor_into(q[0], q_dot[0], q_dot[1], q_dot[0] + v[0], q_dot[1] + v[1], h[0], h[1], Y)
    return Y


@njit
def clip_rate(theta_hat_dot: float, theta_hat: float, tau_clip: float) -> float:
    """Clip one adaptation rate to ``|theta_hat_dot| <= |theta_hat| / tau_clip`` (SPEC section 4)."""
    bound = abs(theta_hat) / tau_clip
    return min(bound, max(-bound, theta_hat_dot))
