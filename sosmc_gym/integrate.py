"""Sampled-data integration: Bogacki-Shampine 3(2) with zero-order hold (SPEC section 3).

Between two controller samples ``t_k`` and ``t_k + Ts`` the command ``u_k`` is held
constant and the plant ODE is integrated with the embedded Runge-Kutta pair of
Bogacki and Shampine (third order, second-order error estimate, FSAL), with the
step size controlled by the local error. The last step of each sample is shortened so
that the integration lands exactly on ``t_k + Ts``; the proposed step size carries
over to the next sample. Because ``u`` jumps at every sample, the first stage is
re-evaluated at the start of each sample (FSAL only within a sample).

Error norm: ``max_i |e_i| / (atol + rtol * max(|x_i|, |x_new_i|))``; a step is
accepted when it is <= 1.

References
----------
P. Bogacki, L. F. Shampine, "A 3(2) pair of Runge-Kutta formulas",
Appl. Math. Lett. 2 (1989) 321-325.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from .dynamics import N_COEFFS, rhs_coefficients, rhs_from_coefficients

#: Default relative tolerance of the step-size control. With it, the benchmark metric is
#: within 1e-3 (relative) of a DOP853 rtol=1e-10 reference (tests/test_integrate.py).
DEFAULT_RTOL = 5e-5
#: Default absolute tolerance (applied to every state component, SI units).
DEFAULT_ATOL = 1e-8
#: Upper bound on integrator steps per sample before the sample is declared failed.
MAX_STEPS_PER_SAMPLE = 5000

_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 5.0


@njit
def _err_norm(x: np.ndarray, x_new: np.ndarray, e: np.ndarray, rtol: float, atol: float) -> float:
    m = 0.0
    for i in range(x.shape[0]):
        sc = atol + rtol * max(abs(x[i]), abs(x_new[i]))
        v = abs(e[i]) / sc
        if not v <= m:  # also propagates NaN
            m = v
    return m


@njit
def bs32_zoh_into(
    x: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    Ts: float,
    rtol: float,
    atol: float,
    h: float,
    work: np.ndarray,
) -> tuple[float, int, bool]:
    """Advance ``x`` in place over one sample of length ``Ts`` with ``u`` held.

    Parameters
    ----------
    x : ndarray, shape (6,)
        Plant state at ``t_k``; overwritten with the state at ``t_k + Ts``.
    u : ndarray, shape (2,)
        Command held over the sample [N, N m].
    p : ndarray, shape (9,)
        :meth:`PlantParams.as_array`.
    Ts : float
        Sample time [s].
    rtol, atol : float
        Tolerances of the error control.
    h : float
        Proposed first step size [s] (the previous call's ``h_next``).
    work : ndarray, shape (7, 8)
        Scratch space.

    Returns
    -------
    h_next : float
        Proposed step size for the next sample [s].
    n_rhs_evals : int
        Right-hand-side evaluations spent.
    ok : bool
        False if the state became non-finite or the step size collapsed; ``x`` then
        holds the last accepted (finite) state.
    """
    k1 = work[0, :6]
    k2 = work[1, :6]
    k3 = work[2, :6]
    k4 = work[3, :6]
    y = work[4, :6]
    y_new = work[5, :6]
    c = work[6]
    rhs_coefficients(p, c)
    n = x.shape[0]
    t = 0.0
    n_eval = 0
    h = min(h, Ts)
    h_min = 1e-10 * Ts
    rhs_from_coefficients(x, u, c, k1)
    n_eval += 1
    for _ in range(MAX_STEPS_PER_SAMPLE):
        last = False
        h_try = h
        if t + h_try >= Ts * (1.0 - 1e-12):
            h_try = Ts - t
            last = True
        for i in range(n):
            y[i] = x[i] + 0.5 * h_try * k1[i]
        rhs_from_coefficients(y, u, c, k2)
        for i in range(n):
            y[i] = x[i] + 0.75 * h_try * k2[i]
        rhs_from_coefficients(y, u, c, k3)
        for i in range(n):
            y_new[i] = x[i] + h_try * (2.0 / 9.0 * k1[i] + 1.0 / 3.0 * k2[i] + 4.0 / 9.0 * k3[i])
        rhs_from_coefficients(y_new, u, c, k4)
        n_eval += 3
        for i in range(n):
            y[i] = h_try * (-5.0 / 72.0 * k1[i] + 1.0 / 12.0 * k2[i] + 1.0 / 9.0 * k3[i] - 0.125 * k4[i])
        err = _err_norm(x, y_new, y, rtol, atol)
        if err <= 1.0:
            for i in range(n):
                x[i] = y_new[i]
                k1[i] = k4[i]
            t += h_try
            if err == 0.0:
                fac = _MAX_FACTOR
            else:
                fac = min(_MAX_FACTOR, max(_MIN_FACTOR, _SAFETY * err ** (-1.0 / 3.0)))
            if not last:
                h = h_try * fac
            else:
                # a step shortened to land on the sample keeps the longer proposal
                h = h_try * fac if h_try >= h else max(h, h_try * fac)
                return min(h, Ts), n_eval, True
        else:
            if err != err:  # NaN: non-finite stage values
                fac = _MIN_FACTOR
            else:
                fac = max(_MIN_FACTOR, _SAFETY * err ** (-1.0 / 3.0))
            h = h_try * fac
            if h < h_min:
                return Ts / 8.0, n_eval, False
    return Ts / 8.0, n_eval, False


def integrate_sample(
    x: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    Ts: float = 0.01,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    h: float | None = None,
) -> tuple[np.ndarray, float, int, bool]:
    """Pure wrapper of :func:`bs32_zoh_into`: returns ``(x_next, h_next, n_rhs_evals, ok)``.

    Parameters
    ----------
    x : ndarray, shape (6,)
        Plant state at the sample [SI].
    u : ndarray, shape (2,)
        Held command [N, N m].
    p : ndarray, shape (9,)
        :meth:`PlantParams.as_array`.
    Ts : float
        Sample time [s].
    rtol, atol : float
        Tolerances.
    h : float or None
        First step proposal [s]; ``Ts / 8`` if None.
    """
    x_next = np.array(x, dtype=np.float64)
    work = np.empty((7, N_COEFFS))
    h_next, n_eval, ok = bs32_zoh_into(
        x_next, np.asarray(u, dtype=np.float64), p, Ts, rtol, atol, Ts / 8.0 if h is None else h, work
    )
    return x_next, h_next, n_eval, ok
