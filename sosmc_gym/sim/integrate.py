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

from .._jit import njit, prange
from .dynamics import (
    C_BEMF_PHI,
    C_BEMF_R,
    C_EXT,
    C_INV_THETA1,
    C_R_OVER_L,
    C_R_OVER_L_PHI,
    C_RIGID,
    C_THETA1,
    C_THETA2,
    C_THETA3,
    N_BASE_COEFFS,
    N_COEFFS,
    N_STATE,
    X_F,
    X_PHI,
    X_PHI_DOT,
    X_R,
    X_R_DOT,
    X_T,
    rhs_coefficients,
    rhs_values,
    rhs_values_ext,
)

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


@njit(error_model="numpy", inline="always")
def _step_factor_accept(err: float) -> float:
    if err <= 0.0058:  # 0.9 * 0.0058**(-1/3) = 5.0097 > _MAX_FACTOR: the cap decides (also err == 0)
        return _MAX_FACTOR
    return min(_MAX_FACTOR, max(_MIN_FACTOR, _SAFETY * err ** (-1.0 / 3.0)))


@njit(error_model="numpy", inline="always")
def _step_factor_reject(err: float) -> float:
    if err != err or err >= 92.0:  # NaN (non-finite stages), or 0.9 * 92**(-1/3) = 0.1993 < _MIN_FACTOR
        return _MIN_FACTOR
    return max(_MIN_FACTOR, _SAFETY * err ** (-1.0 / 3.0))


@njit(error_model="numpy", inline="always")
def _step_factor(err: float) -> float:
    """Step-size factor after a trial with error norm ``err`` (accepted iff ``err <= 1``)."""
    return _step_factor_accept(err) if err <= 1.0 else _step_factor_reject(err)


@njit(error_model="numpy", inline="always")
def _err_comp(m: float, xi: float, yi: float, ei: float, rtol: float, atol: float) -> float:
    sc = atol + rtol * max(abs(xi), abs(yi))
    v = abs(ei) / sc
    # a NaN anywhere (or an infinite trial state, which makes sc infinite) poisons the norm: the
    # trial is rejected instead of accepting a non-finite state
    if m != m or v != v or sc == np.inf:
        return np.nan
    return m if v <= m else v


@njit(error_model="numpy", inline="always")
def _stage(
    x0: float, x2: float, x3: float, x4: float, x5: float, u0: float, u1: float,
    c0: float, c1: float, c2: float, c3: float, c4: float, c5: float, c6: float, c7: float, c8: float,
    ext: bool, ce: np.ndarray, t: float,
) -> tuple[float, float, float, float, float, float]:  # fmt: skip
    """One right-hand-side evaluation: :func:`rhs_values_ext` at time ``t`` if ``ext``, else :func:`rhs_values`."""
    if ext:
        return rhs_values_ext(x0, x2, x3, x4, x5, u0, u1, ce, t)
    return rhs_values(x0, x2, x3, x4, x5, u0, u1, c0, c1, c2, c3, c4, c5, c6, c7, c8)


@njit(error_model="numpy", inline="always")
def _bs3_trial(
    x0: float,
    x1: float,
    x2: float,
    x3: float,
    x4: float,
    x5: float,
    k0: float,
    k1: float,
    k2: float,
    k3: float,
    k4: float,
    k5: float,
    u0: float,
    u1: float,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    c6: float,
    c7: float,
    c8: float,
    ext: bool,
    ce: np.ndarray,
    t: float,
    h: float,
    rtol: float,
    atol: float,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float, float]:
    """One trial step of Bogacki-Shampine 3(2) from ``x`` at time ``t`` with first stage ``k`` (FSAL).

    Returns the 3rd-order solution ``y`` (6 values), its stage ``f(y)`` (6 values, the next
    first stage) and the error norm. Scalars only, so that the same arithmetic runs in the
    scalar integrator and, lane by lane, in the batched one. ``c0 .. c8`` are the base
    coefficients; with ``ext`` the stages are :func:`rhs_values_ext` of the whole coefficient
    vector ``ce`` at their times (``t``, ``t + h/2``, ``t + 3h/4``, ``t + h``), else ``ce`` and ``t``
    are unused (the batched lanes pass ``ext = False``: the branch folds away and the loop vectorizes).
    """
    # stage 2 (phi, x1, does not enter the ODE: its stage values are not formed)
    a = _stage(
        x0 + 0.5 * h * k0, x2 + 0.5 * h * k2, x3 + 0.5 * h * k3, x4 + 0.5 * h * k4, x5 + 0.5 * h * k5, u0, u1,
        c0, c1, c2, c3, c4, c5, c6, c7, c8, ext, ce, t + 0.5 * h,
    )  # fmt: skip
    # stage 3
    b = _stage(
        x0 + 0.75 * h * a[0], x2 + 0.75 * h * a[2], x3 + 0.75 * h * a[3], x4 + 0.75 * h * a[4], x5 + 0.75 * h * a[5],
        u0, u1, c0, c1, c2, c3, c4, c5, c6, c7, c8, ext, ce, t + 0.75 * h,
    )  # fmt: skip
    y0 = x0 + h * (2.0 / 9.0 * k0 + 1.0 / 3.0 * a[0] + 4.0 / 9.0 * b[0])
    y1 = x1 + h * (2.0 / 9.0 * k1 + 1.0 / 3.0 * a[1] + 4.0 / 9.0 * b[1])
    y2 = x2 + h * (2.0 / 9.0 * k2 + 1.0 / 3.0 * a[2] + 4.0 / 9.0 * b[2])
    y3 = x3 + h * (2.0 / 9.0 * k3 + 1.0 / 3.0 * a[3] + 4.0 / 9.0 * b[3])
    y4 = x4 + h * (2.0 / 9.0 * k4 + 1.0 / 3.0 * a[4] + 4.0 / 9.0 * b[4])
    y5 = x5 + h * (2.0 / 9.0 * k5 + 1.0 / 3.0 * a[5] + 4.0 / 9.0 * b[5])
    d = _stage(y0, y2, y3, y4, y5, u0, u1, c0, c1, c2, c3, c4, c5, c6, c7, c8, ext, ce, t + h)
    m = 0.0
    m = _err_comp(m, x0, y0, h * (-5.0 / 72.0 * k0 + 1.0 / 12.0 * a[0] + 1.0 / 9.0 * b[0] - 0.125 * d[0]), rtol, atol)
    m = _err_comp(m, x1, y1, h * (-5.0 / 72.0 * k1 + 1.0 / 12.0 * a[1] + 1.0 / 9.0 * b[1] - 0.125 * d[1]), rtol, atol)
    m = _err_comp(m, x2, y2, h * (-5.0 / 72.0 * k2 + 1.0 / 12.0 * a[2] + 1.0 / 9.0 * b[2] - 0.125 * d[2]), rtol, atol)
    m = _err_comp(m, x3, y3, h * (-5.0 / 72.0 * k3 + 1.0 / 12.0 * a[3] + 1.0 / 9.0 * b[3] - 0.125 * d[3]), rtol, atol)
    m = _err_comp(m, x4, y4, h * (-5.0 / 72.0 * k4 + 1.0 / 12.0 * a[4] + 1.0 / 9.0 * b[4] - 0.125 * d[4]), rtol, atol)
    m = _err_comp(m, x5, y5, h * (-5.0 / 72.0 * k5 + 1.0 / 12.0 * a[5] + 1.0 / 9.0 * b[5] - 0.125 * d[5]), rtol, atol)
    return y0, y1, y2, y3, y4, y5, d[0], d[1], d[2], d[3], d[4], d[5], m


@njit(error_model="numpy", inline="always")
def _control(err: float, h_try: float, h: float, last: bool, Ts: float) -> tuple[bool, float]:
    """Accept/reject a trial step and propose the next step size (the proposal carries over samples)."""
    accepted = err <= 1.0
    return accepted, _next_h(accepted, _step_factor(err), h_try, h, last, Ts)


@njit(error_model="numpy", inline="always")
def _next_h(accepted: bool, fac: float, h_try: float, h: float, last: bool, Ts: float) -> float:
    if accepted and last:
        # a step shortened to land on the sample keeps the longer proposal
        h_new = h_try * fac if h_try >= h else max(h, h_try * fac)
        return min(h_new, Ts)
    return h_try * fac


@njit(error_model="numpy")
def bs32_zoh_into(
    x: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    Ts: float,
    rtol: float,
    atol: float,
    h: float,
    work: np.ndarray,
    t0: float,
) -> tuple[float, int, bool]:
    """Advance ``x`` in place over one sample of length ``Ts`` with ``u`` held.

    Parameters
    ----------
    x : ndarray, shape (6,)
        Plant state at ``t_k``; overwritten with the state at ``t_k + Ts``.
    u : ndarray, shape (2,)
        Command held over the sample [N, N m].
    p : ndarray, shape (N_PLANT_PARAMS,)
        :meth:`PlantParams.as_array` or :meth:`~sosmc_gym.sim.context.Context.plant_vector`.
    Ts : float
        Sample time [s].
    rtol, atol : float
        Tolerances of the error control.
    h : float
        Proposed first step size [s] (the previous call's ``h_next``).
    work : ndarray, shape (7, N_COEFFS)
        Scratch space (row 6 receives the ODE coefficients).
    t0 : float
        Time of the sample ``t_k`` [s] (the disturbance ``d(t)`` depends on it).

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
    c = work[6]
    rhs_coefficients(p, c)
    return bs32_zoh_coeffs(x, u[0], u[1], c, Ts, rtol, atol, h, t0)


@njit(error_model="numpy")
def bs32_zoh_coeffs(
    x: np.ndarray, u0: float, u1: float, c: np.ndarray, Ts: float, rtol: float, atol: float, h: float, t0: float
) -> tuple[float, int, bool]:
    """:func:`bs32_zoh_into` with the coefficients ``c`` of :func:`~sosmc_gym.sim.dynamics.rhs_coefficients`."""
    c0, c1, c2, c3 = c[C_THETA1], c[C_THETA2], c[C_THETA3], c[C_INV_THETA1]
    c4, c5, c6, c7, c8 = c[C_R_OVER_L], c[C_BEMF_R], c[C_BEMF_PHI], c[C_RIGID], c[C_R_OVER_L_PHI]
    ext = c[C_EXT] != 0.0
    x0, x1, x2, x3, x4, x5 = x[X_R], x[X_PHI], x[X_R_DOT], x[X_PHI_DOT], x[X_F], x[X_T]
    k = _stage(x0, x2, x3, x4, x5, u0, u1, c0, c1, c2, c3, c4, c5, c6, c7, c8, ext, c, t0)
    k0, k1, k2, k3, k4, k5 = k
    t = 0.0
    n_eval = 1
    h = min(h, Ts)
    h_min = 1e-10 * Ts
    h_next = Ts / 8.0
    ok = False
    for _ in range(MAX_STEPS_PER_SAMPLE):
        last = False
        h_try = h
        if t + h_try >= Ts * (1.0 - 1e-12):
            h_try = Ts - t
            last = True
        r = _bs3_trial(x0, x1, x2, x3, x4, x5, k0, k1, k2, k3, k4, k5, u0, u1, c0, c1, c2, c3, c4, c5, c6, c7, c8,
                       ext, c, t0 + t, h_try, rtol, atol)  # fmt: skip
        n_eval += 3
        accepted, h = _control(r[12], h_try, h, last, Ts)
        if accepted:
            x0, x1, x2, x3, x4, x5 = r[0], r[1], r[2], r[3], r[4], r[5]
            k0, k1, k2, k3, k4, k5 = r[6], r[7], r[8], r[9], r[10], r[11]
            t += h_try
            if last:
                h_next = h
                ok = True
                break
        elif h < h_min:
            break
    x[X_R], x[X_PHI], x[X_R_DOT], x[X_PHI_DOT], x[X_F], x[X_T] = x0, x1, x2, x3, x4, x5
    return h_next, n_eval, ok


#: Robots integrated in lockstep by :func:`bs32_zoh_rows` (SIMD lanes).
LANES = 16


@njit(error_model="numpy")
def bs32_zoh_rows(
    rows: np.ndarray,
    X: np.ndarray,
    U: np.ndarray,
    Cf: np.ndarray,
    Ts: np.ndarray,
    rtol: float,
    atol: float,
    h: np.ndarray,
    n_evals: np.ndarray,
    ok: np.ndarray,
) -> None:
    """:func:`bs32_zoh_into` for many robots, ``LANES`` at a time in lockstep (vectorized).

    Every robot runs exactly the scalar integrator's arithmetic (:func:`_bs3_trial`,
    :func:`_control`, same order), so the results are bitwise those of
    :func:`bs32_zoh_into`; only the scheduling differs: a lane that lands on the sample (or
    fails) hands its robot back and takes the next one, so lanes stay busy whatever the
    spread of step counts.

    Parameters
    ----------
    rows : ndarray of int64, shape (M,)
        Robots to advance (indices into the arrays below).
    X : ndarray, shape (N, 6)
        Plant states; rows ``rows`` are advanced over one sample in place.
    U : ndarray, shape (N, 2)
        Held commands [N, N m].
    Cf : ndarray, shape (N, N_COEFFS)
        ODE coefficients per robot (:func:`~sosmc_gym.sim.dynamics.rhs_coefficients`); the robots of
        ``rows`` must have no friction and no disturbance (``Cf[i, C_EXT] == 0``: the lanes run
        :func:`~sosmc_gym.sim.dynamics.rhs_values`; the others go through :func:`bs32_zoh_coeffs`).
    Ts : ndarray, shape (N,)
        Sample time of each robot [s].
    rtol, atol : float
        Tolerances.
    h : ndarray, shape (N,)
        Step proposals [s]; replaced by ``h_next``.
    n_evals : ndarray of int64, shape (N,)
        Receive the right-hand-side evaluations.
    ok : ndarray of bool, shape (N,)
        Receive the success flags.
    """
    L = LANES
    # all lane state in one flat buffer S[field * L + lane]: one base pointer and constant
    # strides, so that the compiler proves the lanes independent and vectorizes the loop
    S = np.zeros(_NF * L)
    for ln in range(L):  # idle lanes hold a harmless finite state
        S[(_FC + C_THETA1) * L + ln] = 1.0
        S[(_FC + C_THETA3) * L + ln] = 1.0
        S[(_FC + C_INV_THETA1) * L + ln] = 1.0
        S[_FH * L + ln] = 1.0
        S[_FTS * L + ln] = 1.0
    no_ext = np.zeros(N_COEFFS)  # the lanes' (unused) whole-coefficient argument of _bs3_trial
    lrow = np.full(L, -1, dtype=np.int64)
    n_lanes = lrow.shape[0]  # = L, but a run-time trip count (a constant one is unrolled, not vectorized)
    oX0 = np.uint64((_FX + X_R) * L)
    oX1 = np.uint64((_FX + X_PHI) * L)
    oX2 = np.uint64((_FX + X_R_DOT) * L)
    oX3 = np.uint64((_FX + X_PHI_DOT) * L)
    oX4 = np.uint64((_FX + X_F) * L)
    oX5 = np.uint64((_FX + X_T) * L)
    oK0 = np.uint64((_FK + X_R) * L)
    oK1 = np.uint64((_FK + X_PHI) * L)
    oK2 = np.uint64((_FK + X_R_DOT) * L)
    oK3 = np.uint64((_FK + X_PHI_DOT) * L)
    oK4 = np.uint64((_FK + X_F) * L)
    oK5 = np.uint64((_FK + X_T) * L)
    oU0 = np.uint64((_FU + 0) * L)
    oU1 = np.uint64((_FU + 1) * L)
    oC0 = np.uint64((_FC + C_THETA1) * L)
    oC1 = np.uint64((_FC + C_THETA2) * L)
    oC2 = np.uint64((_FC + C_THETA3) * L)
    oC3 = np.uint64((_FC + C_INV_THETA1) * L)
    oC4 = np.uint64((_FC + C_R_OVER_L) * L)
    oC5 = np.uint64((_FC + C_BEMF_R) * L)
    oC6 = np.uint64((_FC + C_BEMF_PHI) * L)
    oC7 = np.uint64((_FC + C_RIGID) * L)
    oC8 = np.uint64((_FC + C_R_OVER_L_PHI) * L)
    oTS = np.uint64(_FTS * L)
    oT = np.uint64(_FT * L)
    oH = np.uint64(_FH * L)
    oY0 = np.uint64((_FY + X_R) * L)
    oY1 = np.uint64((_FY + X_PHI) * L)
    oY2 = np.uint64((_FY + X_R_DOT) * L)
    oY3 = np.uint64((_FY + X_PHI_DOT) * L)
    oY4 = np.uint64((_FY + X_F) * L)
    oY5 = np.uint64((_FY + X_T) * L)
    oD0 = np.uint64((_FD + X_R) * L)
    oD1 = np.uint64((_FD + X_PHI) * L)
    oD2 = np.uint64((_FD + X_R_DOT) * L)
    oD3 = np.uint64((_FD + X_PHI_DOT) * L)
    oD4 = np.uint64((_FD + X_F) * L)
    oD5 = np.uint64((_FD + X_T) * L)
    oERR = np.uint64(_FERR * L)
    oHT = np.uint64(_FHT * L)
    oLAST = np.uint64(_FLAST * L)
    oFAC = np.uint64(_FFAC * L)
    oEV = np.uint64(_FEV * L)
    oNE = np.uint64(_FNE * L)
    oIT = np.uint64(_FIT * L)
    max_it = float(MAX_STEPS_PER_SAMPLE)
    M = rows.shape[0]
    nxt = 0
    n_active = 0
    for ln in range(L):
        if nxt < M:
            _load_lane(ln, rows[nxt], X, U, Cf, h, Ts[rows[nxt]], S, lrow)
            nxt += 1
            n_active += 1
    while n_active > 0:
        for ln in range(n_lanes):  # vectorized: one trial step in every lane
            # unsigned indices: no negative-index wrap-around, so LLVM sees constant strides
            v = np.uint64(ln)
            tl = S[oT + v]
            hl = S[oH + v]
            ts = S[oTS + v]
            last = tl + hl >= ts * (1.0 - 1e-12)
            h_try = ts - tl if last else hl
            r = _bs3_trial(
                S[oX0 + v], S[oX1 + v], S[oX2 + v], S[oX3 + v], S[oX4 + v], S[oX5 + v],
                S[oK0 + v], S[oK1 + v], S[oK2 + v], S[oK3 + v], S[oK4 + v], S[oK5 + v],
                S[oU0 + v], S[oU1 + v],
                S[oC0 + v], S[oC1 + v], S[oC2 + v], S[oC3 + v], S[oC4 + v], S[oC5 + v], S[oC6 + v], S[oC7 + v],
                S[oC8 + v], False, no_ext, 0.0, h_try, rtol, atol,
            )  # fmt: skip
            S[oY0 + v] = r[0]
            S[oY1 + v] = r[1]
            S[oY2 + v] = r[2]
            S[oY3 + v] = r[3]
            S[oY4 + v] = r[4]
            S[oY5 + v] = r[5]
            S[oD0 + v] = r[6]
            S[oD1 + v] = r[7]
            S[oD2 + v] = r[8]
            S[oD3 + v] = r[9]
            S[oD4 + v] = r[10]
            S[oD5 + v] = r[11]
            S[oERR + v] = r[12]
            S[oHT + v] = h_try
            S[oLAST + v] = 1.0 if last else 0.0
        for ln in range(L):  # per lane: the step-size factor (pow does not vectorize)
            S[_FFAC * L + ln] = _step_factor(S[_FERR * L + ln])
        n_ev = 0
        for ln in range(n_lanes):  # vectorized: accept or reject, next step size, events
            v = np.uint64(ln)
            accepted = S[oERR + v] <= 1.0
            last = S[oLAST + v] != 0.0
            h_try = S[oHT + v]
            ts = S[oTS + v]
            h_new = _next_h(accepted, S[oFAC + v], h_try, S[oH + v], last, ts)
            S[oX0 + v] = S[oY0 + v] if accepted else S[oX0 + v]
            S[oX1 + v] = S[oY1 + v] if accepted else S[oX1 + v]
            S[oX2 + v] = S[oY2 + v] if accepted else S[oX2 + v]
            S[oX3 + v] = S[oY3 + v] if accepted else S[oX3 + v]
            S[oX4 + v] = S[oY4 + v] if accepted else S[oX4 + v]
            S[oX5 + v] = S[oY5 + v] if accepted else S[oX5 + v]
            S[oK0 + v] = S[oD0 + v] if accepted else S[oK0 + v]
            S[oK1 + v] = S[oD1 + v] if accepted else S[oK1 + v]
            S[oK2 + v] = S[oD2 + v] if accepted else S[oK2 + v]
            S[oK3 + v] = S[oD3 + v] if accepted else S[oK3 + v]
            S[oK4 + v] = S[oD4 + v] if accepted else S[oK4 + v]
            S[oK5 + v] = S[oD5 + v] if accepted else S[oK5 + v]
            tl = S[oT + v]
            S[oT + v] = tl + h_try if accepted else tl
            S[oH + v] = h_new
            S[oNE + v] += 3.0
            it = S[oIT + v] + 1.0
            S[oIT + v] = it
            finished = accepted and last
            failed = (not accepted and h_new < 1e-10 * ts) or it >= max_it
            S[oEV + v] = 1.0 if finished else (2.0 if failed else 0.0)
            n_ev += 1 if (finished or failed) else 0
        if n_ev == 0:
            continue
        for ln in range(L):  # hand finished robots back, take the next ones
            i = lrow[ln]
            ev = S[_FEV * L + ln]
            if i < 0 or ev == 0.0:
                continue
            for j in range(N_STATE):
                X[i, j] = S[(_FX + j) * L + ln]
            n_evals[i] = int(S[_FNE * L + ln])
            if ev == 1.0:
                h[i] = S[_FH * L + ln]
                ok[i] = True
            else:
                h[i] = S[_FTS * L + ln] / 8.0
                ok[i] = False
            if nxt < M:
                _load_lane(ln, rows[nxt], X, U, Cf, h, Ts[rows[nxt]], S, lrow)
                nxt += 1
            else:
                lrow[ln] = -1
                n_active -= 1


@njit(error_model="numpy", parallel=True)
def bs32_zoh_rows_parallel(
    rows: np.ndarray,
    n_blocks: int,
    X: np.ndarray,
    U: np.ndarray,
    Cf: np.ndarray,
    Ts: np.ndarray,
    rtol: float,
    atol: float,
    h: np.ndarray,
    n_evals: np.ndarray,
    ok: np.ndarray,
) -> None:
    """:func:`bs32_zoh_rows` on ``n_blocks`` contiguous blocks of ``rows`` in parallel (numba threads).

    The robots are independent, so the results are those of :func:`bs32_zoh_rows`, bit for bit.
    """
    m = rows.shape[0]
    for b in prange(n_blocks):
        lo = b * m // n_blocks
        hi = (b + 1) * m // n_blocks
        bs32_zoh_rows(rows[lo:hi], X, U, Cf, Ts, rtol, atol, h, n_evals, ok)


# fields of the lane buffer of bs32_zoh_rows, S[field * LANES + lane]; each follows the previous one
# the state of the lane's robot: x, first stage k = f(x), held u, base ODE coefficients, t, h, n_evals,
# iterations, sample time
_FX = 0
_FK = _FX + N_STATE
_FU = _FK + N_STATE
_FC = _FU + 2
_FT = _FC + N_BASE_COEFFS
_FH, _FNE, _FIT, _FTS = _FT + 1, _FT + 2, _FT + 3, _FT + 4
# the lane's trial step: y, its stage f(y), error norm, h tried, last-step flag, step factor, event
_FY = _FTS + 1
_FD = _FY + N_STATE
_FERR = _FD + N_STATE
_FHT, _FLAST, _FFAC, _FEV = _FERR + 1, _FERR + 2, _FERR + 3, _FERR + 4
_NF = _FEV + 1


@njit(error_model="numpy")
def _load_lane(
    ln: int, i: int, X: np.ndarray, U: np.ndarray, Cf: np.ndarray, h: np.ndarray, Ts: float,
    S: np.ndarray, lrow: np.ndarray,
) -> None:  # fmt: skip
    L = LANES
    for j in range(N_STATE):
        S[(_FX + j) * L + ln] = X[i, j]
    S[_FU * L + ln] = U[i, 0]
    S[(_FU + 1) * L + ln] = U[i, 1]
    for j in range(N_BASE_COEFFS):
        S[(_FC + j) * L + ln] = Cf[i, j]
    k = rhs_values(X[i, X_R], X[i, X_R_DOT], X[i, X_PHI_DOT], X[i, X_F], X[i, X_T], U[i, 0], U[i, 1],
                   Cf[i, C_THETA1], Cf[i, C_THETA2], Cf[i, C_THETA3], Cf[i, C_INV_THETA1], Cf[i, C_R_OVER_L],
                   Cf[i, C_BEMF_R], Cf[i, C_BEMF_PHI], Cf[i, C_RIGID], Cf[i, C_R_OVER_L_PHI])  # fmt: skip
    for j in range(N_STATE):
        S[(_FK + j) * L + ln] = k[j]
    S[_FT * L + ln] = 0.0
    S[_FH * L + ln] = min(h[i], Ts)
    S[_FNE * L + ln] = 1.0
    S[_FIT * L + ln] = 0.0
    S[_FTS * L + ln] = Ts
    lrow[ln] = i


def integrate_sample(
    x: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    Ts: float = 0.01,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    h: float | None = None,
    t0: float = 0.0,
) -> tuple[np.ndarray, float, int, bool]:
    """Pure wrapper of :func:`bs32_zoh_into`: returns ``(x_next, h_next, n_rhs_evals, ok)``.

    Parameters
    ----------
    x : ndarray, shape (6,)
        Plant state at the sample [SI].
    u : ndarray, shape (2,)
        Held command [N, N m].
    p : ndarray, shape (N_PLANT_PARAMS,)
        :meth:`PlantParams.as_array` or :meth:`~sosmc_gym.sim.context.Context.plant_vector`.
    Ts : float
        Sample time [s].
    rtol, atol : float
        Tolerances.
    h : float or None
        First step proposal [s]; ``Ts / 8`` if None.
    t0 : float
        Time of the sample [s] (for the disturbance ``d(t)``).
    """
    x_next = np.array(x, dtype=np.float64)
    work = np.empty((7, N_COEFFS))
    h_next, n_eval, ok = bs32_zoh_into(
        x_next, np.asarray(u, dtype=np.float64), p, Ts, rtol, atol, Ts / 8.0 if h is None else h, work, t0
    )
    return x_next, h_next, n_eval, ok
