r"""An independent high-accuracy implementation of the sampled-data loop, for verification.

It runs a policy against the plant of a :class:`~sosmc_gym.sim.context.Context` with scipy's DOP853
between the samples (tight tolerances) instead of the benchmark's Bogacki-Shampine 3(2) kernel. Nothing of
the simulation kernel is reused: the right-hand side (:func:`reference_rhs`) is plain Python written from
SPEC sections 1 and 7, and the loop (:func:`simulate_dop853`) forms the measurement, the observation, the
delay, the actuator limit and the metric from their definitions. Only the observation layout (the ``O_*``
offsets of :mod:`sosmc_gym.sim.kernel`), the divergence thresholds of :mod:`sosmc_gym.sim.metrics` and the
path's :meth:`~sosmc_gym.sim.trajectories.CartesianPath.polar` are shared. Tests use it to bound the
benchmark integrator's error (SPEC section 3: the metric within 1e-3 relative of a DOP853 rtol=1e-10
integration) on a grid of contexts, and to check the environment's new terms (friction, disturbance,
per-joint motors, delay, offsets, actuator limit, paths) against an implementation that shares no code
with it.

The plant (SPEC sections 1 and 7), per joint ``j`` in ``(r, phi)``:

.. math::

    H(q)\,\ddot q + C(q, \dot q)\,\dot q + g(\dot q) = f + d(t), \qquad
    g_j = F_{v,j}\dot q_j + F_{c,j}\tanh(\dot q_j / v_{s,j}), \qquad
    d_j(t) = d_{0,j} + d_{1,j}\sin(2\pi f_{d,j} t + p_{d,j})

.. math::

    \dot f_j = \frac{R_j}{L_j}(u_j - f_j) - \frac{1}{L_j}\left(\frac{k_{m,j}}{i_j}\right)^2 \dot q_j

with ``H = diag(theta1, theta1 r^2 - 2 theta2 r + theta3)`` (``theta1`` including the payload) and ``C`` of
SPEC section 1; ``t`` is the absolute time of the episode. The rigid variant has ``f = u``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import SosmcError
from ..sim.context import Context
from ..sim.kernel import N_OBS, O_Q, O_Q_D, O_Q_DOT, O_QBAR, O_QBAR_DOT, OBS_BOUND
from ..sim.metrics import MAX_ERR_PHI, MAX_ERR_R

#: Keywords of the legacy form ``simulate_dop853(policy, plant=..., ...)`` that define the task
#: (:meth:`Context.from_env_kwargs`); any other keyword goes to the environment built for ``bind_env``.
_CONTEXT_KWARGS = ("plant", "trajectory", "n_revolutions", "Ts", "u_max", "noise_std", "quantization")

Rhs = Callable[[float, np.ndarray, tuple[float, float]], np.ndarray]


def reference_rhs(context: Context, rigid: bool = False) -> Rhs:
    """The plant ODE of ``context`` as ``rhs(t, x, u) -> x_dot``, in plain Python (SPEC sections 1 and 7).

    Written from the SPEC's equations, independently of :func:`sosmc_gym.sim.dynamics.plant_rhs`: it reads
    the context's fields, not the kernel's plant vector.

    Parameters
    ----------
    context : Context
        The plant (``theta1 + payload``, ``theta2``, ``theta3``), one motor per joint, joint friction and the
        external disturbance.
    rigid : bool
        No motor dynamics: ``f = u`` acts on the joints and ``F_dot = T_dot = 0``.

    Returns
    -------
    callable
        ``rhs(t, x, u)``: ``t`` the absolute time [s] (the disturbance depends on it), ``x`` the state
        ``[r, phi, r_dot, phi_dot, F, T]`` [m, rad, m/s, rad/s, N, N m], ``u`` the held command ``(F_u, T_u)``
        [N, N m]; returns ``x_dot``, a new ndarray of shape (6,).
    """
    if not isinstance(context, Context):
        raise TypeError(f"context must be a Context, got {type(context).__name__}")
    if not isinstance(rigid, (bool, np.bool_)):
        raise TypeError(f"rigid must be a bool, got rigid={rigid!r} of type {type(rigid).__name__}")
    theta1, theta2, theta3 = context.theta1_total, context.theta2, context.theta3
    mr, mp = context.motor_r, context.motor_phi
    fr, fp = context.friction_r, context.friction_phi
    dr, dp = context.disturbance_r, context.disturbance_phi
    w_r, w_phi = 2.0 * math.pi * dr.f_d, 2.0 * math.pi * dp.f_d
    is_rigid = bool(rigid)

    def rhs(t: float, x: np.ndarray, u: tuple[float, float]) -> np.ndarray:
        r, _phi, r_dot, phi_dot, F, T = x.tolist() if isinstance(x, np.ndarray) else map(float, x)
        u_r, u_phi = float(u[0]), float(u[1])
        f_r, f_phi = (u_r, u_phi) if is_rigid else (F, T)
        # H(q) and C(q, q_dot) of SPEC section 1
        H11 = theta1
        H22 = theta1 * r * r - 2.0 * theta2 * r + theta3
        a = theta1 * r - theta2
        C01, C10, C11 = -a * phi_dot, a * phi_dot, a * r_dot  # C00 = 0
        Cq_r = C01 * phi_dot
        Cq_phi = C10 * r_dot + C11 * phi_dot
        # friction g(q_dot) and disturbance d(t) of SPEC section 7
        g_r = fr.F_v * r_dot + fr.F_c * math.tanh(r_dot / fr.v_s)
        g_phi = fp.F_v * phi_dot + fp.F_c * math.tanh(phi_dot / fp.v_s)
        d_r = dr.d0 + dr.d1 * math.sin(w_r * t + dr.p_d)
        d_phi = dp.d0 + dp.d1 * math.sin(w_phi * t + dp.p_d)
        r_ddot = (f_r + d_r - g_r - Cq_r) / H11
        phi_ddot = (f_phi + d_phi - g_phi - Cq_phi) / H22
        if is_rigid:
            F_dot = T_dot = 0.0
        else:  # one motor per joint
            F_dot = (mr.R / mr.L) * (u_r - F) - (1.0 / mr.L) * (mr.k_m / mr.i) ** 2 * r_dot
            T_dot = (mp.R / mp.L) * (u_phi - T) - (1.0 / mp.L) * (mp.k_m / mp.i) ** 2 * phi_dot
        return np.array([r_dot, phi_dot, r_ddot, phi_ddot, F_dot, T_dot])

    return rhs


def _observation(meas: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The float32 observation (layout of :mod:`sosmc_gym.sim.kernel`) of measurement ``meas`` and reference ``ref``.

    ``meas`` is ``[r, phi, r_dot, phi_dot]``, ``ref`` the reference row ``q_d, q_dot_d, q_ddot_d`` of this
    sample; ``qbar = q_d - q_measured``, ``qbar_dot = q_dot_d - q_dot_measured``; each entry is formed in
    float64, bounded to ``+-OBS_BOUND`` and then rounded to float32, as the environment's observation is.
    """
    o = np.empty(N_OBS)
    o[O_Q : O_Q + 2] = meas[0:2]
    o[O_Q_DOT : O_Q_DOT + 2] = meas[2:4]
    o[O_Q_D : O_Q_D + 6] = ref
    o[O_QBAR : O_QBAR + 2] = ref[0:2] - meas[0:2]
    o[O_QBAR_DOT : O_QBAR_DOT + 2] = ref[2:4] - meas[2:4]
    return np.clip(o, -OBS_BOUND, OBS_BOUND).astype(np.float32)


def _diverged(x: np.ndarray, ref: np.ndarray) -> bool:
    """SPEC section 5: a state not finite, ``|r_d - r| > 0.25 m`` or ``|phi_d - phi| > 1 rad``."""
    return not np.all(np.isfinite(x)) or abs(ref[0] - x[0]) > MAX_ERR_R or abs(ref[1] - x[1]) > MAX_ERR_PHI


def _legacy_context(env_kwargs: dict[str, Any]) -> tuple[Context, bool, dict[str, Any]]:
    """``(context, rigid, other env keywords)`` of the legacy keyword form."""
    task = {k: env_kwargs.pop(k) for k in _CONTEXT_KWARGS if k in env_kwargs}
    plant = task.get("plant")
    rigid = bool(getattr(plant, "rigid", False))
    return Context.from_env_kwargs(**task), rigid, env_kwargs


def simulate_dop853(
    policy: Any,
    context: Context | None = None,
    rigid: bool = False,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    **env_kwargs: Any,
) -> tuple[float | None, float | None]:
    """``(rms_r, rms_phi)`` [m] of ``policy`` on ``context``, DOP853 between the samples; ``(None, None)``: diverged.

    The loop, from the definitions (SPEC sections 3, 5 and 7): the initial state is ``q(0) = q_d(0) + dq0``,
    ``q_dot(0) = q_dot0``, ``f(0) = 0``; at sample ``k`` (time ``t_k = k Ts``) the policy receives the
    observation formed from the noise-free measurement of sample ``max(k - delay, 0)`` and the reference of
    sample ``k``; its command is limited to ``clip(u, -u_max, u_max)`` and held over ``[t_k, t_k + Ts]``
    (zero-order hold) while :func:`reference_rhs` is integrated with DOP853. The metric's errors
    ``e_r = r_d - r``, ``e_phi = r_d (phi_d - phi)`` use the true state at ``k = 0 .. n_steps``; the RMS is
    over the last full revolution, ``k = n_steps - window_steps .. n_steps - 1``.

    Parameters
    ----------
    policy : ReferenceController
        A controller with ``bind_env``, ``reset`` and ``compute(obs) -> u`` [N, N m]. ``bind_env`` gets an
        :class:`~sosmc_gym.RTRobotEnv` built with ``context`` (and ``rigid`` and the other keywords); a reference
        controller without an estimate of its own starts from the context's ``theta_hat0``, as in
        :func:`sosmc_gym.evaluate` (:meth:`~sosmc_gym.controllers.base.ReferenceController.follow_context`).
    context : Context, optional
        The task (default ``Context()``, the benchmark). Sensor noise and quantization are refused: the
        reference is deterministic.
    rigid : bool
        The plant without motor dynamics (``f = u``).
    rtol, atol : float
        DOP853 tolerances.
    **env_kwargs
        The legacy form: :class:`~sosmc_gym.RTRobotEnv` arguments (``plant``, ``trajectory``,
        ``n_revolutions``, ``Ts``, ``u_max``; the rigid flag of ``plant``) folded into a context by
        :meth:`Context.from_env_kwargs`, instead of ``context``. Other keywords (the reward's) only go to the
        environment built for ``bind_env``.

    Returns
    -------
    tuple
        ``(rms_r, rms_phi)`` [m], or ``(None, None)`` if the run diverged (SPEC section 5).

    Raises
    ------
    SosmcError
        If the context has sensor noise or quantization, or is given together with legacy task keywords.
    TypeError
        If ``context`` is not a Context, or ``policy`` has no ``compute``.
    """
    from ..envs.env import RTRobotEnv

    if context is not None and any(k in env_kwargs for k in _CONTEXT_KWARGS):
        raise SosmcError(
            f"give either context= or the keywords {[k for k in _CONTEXT_KWARGS if k in env_kwargs]}, not both: "
            "a Context already holds them (use context.replace(...) to change a feature)"
        )
    if context is None and any(k in env_kwargs for k in _CONTEXT_KWARGS):
        context, rigid, env_kwargs = _legacy_context(dict(env_kwargs))
    context = Context() if context is None else context
    if not isinstance(context, Context):
        raise TypeError(f"context must be a Context, got {type(context).__name__}")
    if any(context.noise_std) or any(context.quantization):
        raise SosmcError(
            "simulate_dop853 supports noise-free, unquantized measurements only, got "
            f"noise_std={context.noise_std}, quantization={context.quantization}"
        )
    if not callable(getattr(policy, "compute", None)):
        raise TypeError(f"policy must have compute(obs) -> u [N, N m], got {type(policy).__name__}")
    rhs = reference_rhs(context, rigid=rigid)

    policy.bind_env(RTRobotEnv(context=context, rigid=rigid, **env_kwargs))
    if callable(getattr(policy, "follow_context", None)):
        policy.follow_context(context)
    policy.reset()

    Ts, n, delay = context.Ts, context.n_steps, context.delay
    u_max = np.asarray(context.u_max, dtype=np.float64)
    q_d, q_dot_d, q_ddot_d = context.trajectory().polar(np.arange(n + 1) * Ts)
    q_d[1] = np.unwrap(q_d[1])  # continuous phi_d, as the env's reference table (a path around the axis)
    ref = np.concatenate([q_d, q_dot_d, q_ddot_d]).T  # (n + 1, 6): q_d, q_dot_d, q_ddot_d per sample
    x = np.zeros(6)
    x[0:2] = ref[0, 0:2] + np.asarray(context.dq0)
    x[2:4] = context.q_dot0
    meas = np.zeros((n + 1, 4))  # the measurement taken at each sample (noise-free)
    err = np.zeros((n + 1, 2))
    for k in range(n + 1):
        err[k] = (ref[k, 0] - x[0], ref[k, 0] * (ref[k, 1] - x[1]))
        if _diverged(x, ref[k]):
            return None, None
        if k == n:
            break
        meas[k] = x[0:4]
        obs = _observation(meas[max(k - delay, 0)], ref[k])
        u = np.clip(np.asarray(policy.compute(obs), dtype=np.float64), -u_max, u_max)
        u_k = (float(u[0]), float(u[1]))
        if rigid:
            x[4:6] = u_k  # f = u: the state's F, T record the applied command
        t_k = k * Ts
        sol = solve_ivp(lambda t, y, u_k=u_k: rhs(t, y, u_k), (t_k, t_k + Ts), x, method="DOP853", rtol=rtol, atol=atol)
        if sol.status != 0:  # the integration failed: the state is not finite
            return None, None
        x = sol.y[:, -1].copy()
    k0 = max(0, n - context.window_steps)
    rms = np.sqrt(np.mean(err[k0:n] ** 2, axis=0))
    return float(rms[0]), float(rms[1])
