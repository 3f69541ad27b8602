r"""Model predictive control of the robot with its motors: a linear time-varying MPC by real-time iteration.

The prediction model is the simulator's own right-hand side (:func:`sosmc_gym.sim.dynamics.rhs_any`) with
the coefficients of a model context: by default the nominal model (``theta = [15, 5, 25/3]``, the
Table 1 estimate, with the nominal motors, no friction), or, for the *privileged* ceiling, the task's own
context (plant, motors, friction, disturbance). The state is the plant's ``x = [r, phi, r_dot, phi_dot, F,
T]``, the input the command ``u``; an additive generalized force ``d_hat`` (the constant disturbance slot
``d0`` of the model) makes it offset-free.

Once per sample (:meth:`MPC.compute`):

1. **Estimate.** ``x_pred = Phi(x_hat_{k-1}, u_{k-1})`` (the model over one sample); the motor forces
   ``F, T`` (not measured) are taken from ``x_pred``, ``q, q_dot`` from the measurement. The velocity
   innovation ``e = q_dot - q_dot_pred`` updates the disturbance and its rate (an alpha-beta filter),
   ``d_hat += Ts d_dot_hat + kappa S_d^{-1} e``, ``d_dot_hat += (beta / Ts) S_d^{-1} e``, with
   ``S_d = d q_dot_pred / d d`` (a deadbeat estimate of a constant force for ``kappa = 1, beta = 0``); the
   prediction holds the disturbance as the ramp ``d_hat + (t - t_k) d_dot_hat``.
2. **Linearize.** Roll the model out from ``x_hat_k`` over the horizon with the previous solution shifted by
   one sample, ``x_bar_{i+1} = Phi(x_bar_i, u_bar_i)``, and take ``A_i, B_i`` of ``Phi`` along it (forward
   differences of the discretized map). ``Phi`` is ``substeps`` classical RK4 steps per sample with the
   command held (zero-order hold, as the plant).
3. **Solve.** Condense ``x = x_bar + S du`` into a dense QP in the input moves ``du`` (``2 N`` variables),
   cost ``sum_i |W (y_i - y_d,i)|^2 + rho sum_i |(u_i - u_{i-1}) / u_max|^2`` over ``y = [q, q_dot]`` and
   box constraints ``|u| <= u_max``, solved by proxsuite's dense ProxQP (warm-started).

The kernels are compiled with numba (:mod:`sosmc_gym._jit`); the QP solver is the optional extra ``mpc``
(``pip install "sosmc-gym[mpc]"``).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .._jit import njit
from ..errors import SosmcError
from ..sim.context import Context
from ..sim.dynamics import C_D0, C_EXT, N_COEFFS, N_STATE, rhs_any, rhs_coefficients
from ..sim.kernel import N_OBS, O_Q, O_Q_D, O_Q_DOT
from ..sim.params import DEFAULT_U_MAX, THETA_HAT_NOMINAL, check_u_max
from .base import command_to_action

#: Model of the default (non-privileged) MPC: the Table 1 estimate with the nominal motors, no friction.
NOMINAL_MODEL = "nominal"

#: Default input-move weight of the nominal-model MPC: with less, a model inertia well above the plant's
#: (``alpha`` near 1.5) can drive the loop into a limit cycle (docs/controllers.md#model-predictive-control).
RHO_DECLARED = 1e-5

#: Default input-move weight of the privileged MPC, whose model is the plant.
RHO_PRIVILEGED = 1e-9


# --------------------------------------------------------------------------------------------------
# compiled kernels: the model, its discretization and the condensed prediction
# --------------------------------------------------------------------------------------------------


@njit
def model_rhs_into(x: np.ndarray, u: np.ndarray, c: np.ndarray, t: float, out: np.ndarray) -> None:
    """``x_dot = f(t, x, u)`` of the prediction model (the simulator's :func:`rhs_any` with coefficients ``c``)."""
    d = rhs_any(x[0], x[2], x[3], x[4], x[5], u[0], u[1], c, t)
    for j in range(N_STATE):
        out[j] = d[j]


@njit
def discrete_step_into(
    x: np.ndarray, u: np.ndarray, c: np.ndarray, t0: float, Ts: float, substeps: int, out: np.ndarray
) -> None:
    """``out = Phi(x, u)``: the model over one sample ``[t0, t0 + Ts]`` with ``u`` held, ``substeps`` RK4 steps."""
    h = Ts / substeps
    y = x.copy()
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    tmp = np.empty(N_STATE)
    for s in range(substeps):
        t = t0 + s * h
        model_rhs_into(y, u, c, t, k1)
        for j in range(N_STATE):
            tmp[j] = y[j] + 0.5 * h * k1[j]
        model_rhs_into(tmp, u, c, t + 0.5 * h, k2)
        for j in range(N_STATE):
            tmp[j] = y[j] + 0.5 * h * k2[j]
        model_rhs_into(tmp, u, c, t + 0.5 * h, k3)
        for j in range(N_STATE):
            tmp[j] = y[j] + h * k3[j]
        model_rhs_into(tmp, u, c, t + h, k4)
        for j in range(N_STATE):
            y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    for j in range(N_STATE):
        out[j] = y[j]


#: Relative size of the forward-difference perturbations of the linearization.
FD_REL = 1e-6

#: Absolute floor of the perturbations, per state [m, rad, m/s, rad/s, N, N m] and input [N, N m].
_FD_X = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-4, 1e-4])
_FD_U = np.array([1e-4, 1e-4])


@njit
def linearize_rollout(
    x0: np.ndarray,
    U: np.ndarray,
    c: np.ndarray,
    t0: float,
    Ts: float,
    substeps: int,
    fd_x: np.ndarray,
    fd_u: np.ndarray,
    X: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    D: np.ndarray,
) -> None:
    """Roll the model out from ``x0`` under ``U`` (N, 2) into ``X`` (N + 1, 6) and linearize ``Phi`` along it.

    ``A[i] = d Phi / d x`` (6, 6) and ``B[i] = d Phi / d u`` (6, 2) at ``(X[i], U[i])``, sample ``i`` starting at
    ``t0 + i Ts``, by forward differences with steps ``max(FD_REL |v|, floor)``. ``D[i]`` (N, 2) is added to the
    model's constant disturbance over sample ``i`` [N, N m] (the disturbance estimate's ramp).
    """
    n = U.shape[0]
    cc = c.copy()
    xp = np.empty(N_STATE)
    up = np.empty(2)
    fp = np.empty(N_STATE)
    for j in range(N_STATE):
        X[0, j] = x0[j]
    for i in range(n):
        t = t0 + i * Ts
        cc[C_D0] = c[C_D0] + D[i, 0]
        cc[C_D0 + 1] = c[C_D0 + 1] + D[i, 1]
        discrete_step_into(X[i], U[i], cc, t, Ts, substeps, X[i + 1])
        for m in range(N_STATE):
            e = max(FD_REL * abs(X[i, m]), fd_x[m])
            xp[:] = X[i]
            xp[m] += e
            discrete_step_into(xp, U[i], cc, t, Ts, substeps, fp)
            for j in range(N_STATE):
                A[i, j, m] = (fp[j] - X[i + 1, j]) / e
        for m in range(2):
            e = max(FD_REL * abs(U[i, m]), fd_u[m])
            up[:] = U[i]
            up[m] += e
            discrete_step_into(X[i], up, cc, t, Ts, substeps, fp)
            for j in range(N_STATE):
                B[i, j, m] = (fp[j] - X[i + 1, j]) / e


@njit
def condense(A: np.ndarray, B: np.ndarray, S: np.ndarray) -> None:
    """``S[i, :, j] = d x_{i+1} / d u_j`` (N, 6, 2N block lower-triangular): ``A_i ... A_{j+1} B_j`` for ``j <= i``."""
    n = A.shape[0]
    S[:] = 0.0
    P = np.empty((N_STATE, 2))
    Q = np.empty((N_STATE, 2))
    for j in range(n):
        P[:, :] = B[j]
        for i in range(j, n):
            if i > j:
                for a in range(N_STATE):
                    for b in range(2):
                        s = 0.0
                        for m in range(N_STATE):
                            s += A[i, a, m] * P[m, b]
                        Q[a, b] = s
                P[:, :] = Q
            for a in range(N_STATE):
                S[i, a, 2 * j] = P[a, 0]
                S[i, a, 2 * j + 1] = P[a, 1]


# --------------------------------------------------------------------------------------------------
# the controller
# --------------------------------------------------------------------------------------------------


def _check_weight(name: str, value: Any, positive: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SosmcError(f"{name} must be a number, got {name}={value!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise SosmcError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}, got {name}={value!r}")
    return v


def nominal_model_context(theta_hat: tuple[float, float, float] = THETA_HAT_NOMINAL) -> Context:
    """The default MPC's model as a context: ``theta = theta_hat`` with the nominal motors, no friction."""
    return Context(theta1=theta_hat[0], theta2=theta_hat[1], theta3=theta_hat[2])


class MPC:
    """Linear time-varying MPC of the robot with motors, by real-time iteration (see :mod:`sosmc_gym.controllers.mpc`).

    Parameters
    ----------
    model : "nominal" or Context
        The prediction model: ``"nominal"`` (default) is ``theta_hat`` with the nominal motors, no friction and
        no disturbance (what a non-privileged controller knows); a :class:`~sosmc_gym.sim.context.Context` is
        taken as the true plant (its ``theta1 + payload``, ``theta2``, ``theta3``, motors, friction and time-varying
        disturbance): the *privileged* ceiling (:attr:`privileged` is True, :attr:`exposure` ``"privileged"``).
    horizon : int
        Prediction horizon N [samples], >= 1.
    substeps : int
        RK4 steps per sample of the prediction, >= 1.
    w_q : tuple of float
        Weights of the position errors ``(r, r_d phi)`` [1/m^2]; the angle error is scaled by ``r_d`` (the
        metric's length), >= 0.
    w_q_dot : tuple of float
        Weights of the velocity errors ``(r_dot, r_d phi_dot)`` [s^2/m^2], >= 0.
    w_terminal : float
        Factor on the weights of the last stage [1], >= 0.
    rho : float
        Weight of the input moves ``|(u_i - u_{i-1}) / u_max|^2`` [m^2, on the scale of the weighted errors],
        > 0 (it keeps the QP strictly convex). None: :data:`RHO_DECLARED` for the nominal model (robust to its
        inertia error), :data:`RHO_PRIVILEGED` for the privileged one (the model is the plant).
    kappa : float
        Gain of the disturbance estimate in [0, 1] (0: no estimate; 1: deadbeat for a constant force).
    beta : float
        Gain of the estimate's rate ``d_dot_hat`` in [0, 1] (an alpha-beta filter: the disturbance is predicted
        as a ramp over the sample and the horizon; 0: a constant).
    theta_hat : tuple of float
        Inertial parameters of the nominal model [kg, kg m, kg m^2] (only with ``model="nominal"``).
    Ts : float
        Sample time [s]; :meth:`bind_env` copies the environment's.
    u_max : tuple of float
        Actuator limit [N, N m], the box constraint; :meth:`bind_env` copies the environment's.
    reference : Context, optional
        The task whose path the MPC tracks (its reference table over the horizon); :meth:`bind_env` sets it
        from the environment's context. Default: the model context's path (the benchmark circle for the
        nominal model).

    Notes
    -----
    The controller counts samples since :meth:`reset`: at sample ``k`` it reads the reference table's rows
    ``k + 1 .. k + N`` (the path's exact samples, beyond the episode's end too) and checks row ``k`` against
    the observation's ``q_d``. It assumes no measurement delay.
    """

    name = "mpc"

    def __init__(
        self,
        model: str | Context = NOMINAL_MODEL,
        horizon: int = 20,
        substeps: int = 4,
        w_q: tuple[float, float] = (1.0, 1.0),
        w_q_dot: tuple[float, float] = (1e-4, 1e-4),
        w_terminal: float = 1.0,
        rho: float | None = None,
        kappa: float = 0.6,
        beta: float = 0.1,
        theta_hat: tuple[float, float, float] = THETA_HAT_NOMINAL,
        Ts: float = 0.01,
        u_max: tuple[float, float] = DEFAULT_U_MAX,
        reference: Context | None = None,
    ) -> None:
        if isinstance(model, Context):
            self.privileged = True
            self.model_context = model
        elif isinstance(model, str) and model == NOMINAL_MODEL:
            self.privileged = False
            th = np.asarray(theta_hat, dtype=np.float64)
            if th.shape != (3,) or not np.all(np.isfinite(th)):
                raise SosmcError(f"theta_hat must be 3 finite numbers [kg, kg m, kg m^2], got {theta_hat!r}")
            self.model_context = nominal_model_context((float(th[0]), float(th[1]), float(th[2])))
        else:
            raise SosmcError(f"model must be {NOMINAL_MODEL!r} or a Context (the privileged ceiling), got {model!r}")
        for name, v in (("horizon", horizon), ("substeps", substeps)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SosmcError(f"{name} must be an integer >= 1, got {name}={v!r}")
        self.horizon = int(horizon)
        self.substeps = int(substeps)
        self.w_q = tuple(_check_weight(f"w_q[{j}]", v) for j, v in enumerate(self._pair("w_q", w_q)))
        self.w_q_dot = tuple(_check_weight(f"w_q_dot[{j}]", v) for j, v in enumerate(self._pair("w_q_dot", w_q_dot)))
        self.w_terminal = _check_weight("w_terminal", w_terminal)
        if rho is None:
            rho = RHO_PRIVILEGED if self.privileged else RHO_DECLARED
        self.rho = _check_weight("rho", rho, positive=True)
        self.kappa = _check_weight("kappa", kappa)
        if self.kappa > 1:
            raise SosmcError(f"kappa must be in [0, 1], got kappa={kappa!r}")
        self.beta = _check_weight("beta", beta)
        if self.beta > 1:
            raise SosmcError(f"beta must be in [0, 1], got beta={beta!r}")
        if not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and Ts > 0):
            raise SosmcError(f"Ts must be a finite number > 0 [s], got Ts={Ts!r}")
        self.Ts = float(Ts)
        self.u_max = check_u_max(u_max)
        if reference is not None and not isinstance(reference, Context):
            raise SosmcError(f"reference must be a Context, got {type(reference).__name__}")
        self._coeffs = np.empty(N_COEFFS)
        rhs_coefficients(self.model_context.plant_vector(), self._coeffs)
        self._reference_context = reference if reference is not None else self.model_context
        self._table: np.ndarray | None = None
        self._solver: Any = None
        #: wall-clock and CPU (thread) time of each :meth:`compute` since :meth:`reset` [s]
        self.solve_times: list[float] = []
        self.cpu_times: list[float] = []
        self.reset()

    @staticmethod
    def _pair(name: str, v: Any) -> tuple[Any, Any]:
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
            raise SosmcError(f"{name} must be two numbers (r, phi), got {name}={v!r}")
        return v[0], v[1]

    # -- configuration ---------------------------------------------------
    @property
    def exposure(self) -> str:
        """``"privileged"`` with the task's context as model, else ``"declared"``."""
        return "privileged" if self.privileged else "declared"

    def bind_env(self, env: Any) -> None:
        """Copy ``Ts``, ``u_max`` and the task (its path: the reference over the horizon) of an RTRobot env."""
        base = getattr(env, "unwrapped", env)
        self.Ts = float(base.Ts)
        self.u_max = check_u_max(base.u_max)
        ctx = getattr(base, "context", None)
        if isinstance(ctx, Context):
            self.set_reference(ctx)

    def set_reference(self, context: Context) -> None:
        """Track the path of ``context`` (its reference table, sampled at ``Ts``)."""
        if not isinstance(context, Context):
            raise SosmcError(f"the reference must be a Context, got {type(context).__name__}")
        self._reference_context = context
        self._table = None

    def params(self) -> dict[str, Any]:
        """The settings, for result provenance."""
        return {"controller": self.name, "exposure": self.exposure, "horizon": self.horizon,
                "substeps": self.substeps, "w_q": list(self.w_q), "w_q_dot": list(self.w_q_dot),
                "w_terminal": self.w_terminal, "rho": self.rho, "kappa": self.kappa, "beta": self.beta,
                "theta_hat": None if self.privileged else list(self.model_context.theta), "Ts": self.Ts}  # fmt: skip

    # -- the model (for tests and plots) ------------------------------------
    def coefficients(self, d_hat: Any = (0.0, 0.0)) -> np.ndarray:
        """The model's coefficient vector (:func:`rhs_coefficients`) with the disturbance estimate ``d_hat`` added."""
        c = self._coeffs.copy()
        d = np.asarray(d_hat, dtype=np.float64)
        if d.shape != (2,) or not np.all(np.isfinite(d)):
            raise SosmcError(f"d_hat must be 2 finite numbers [N, N m], got {d_hat!r}")
        c[C_D0 : C_D0 + 2] += d
        if np.any(d != 0.0):
            c[C_EXT] = 1.0
        return c

    def model_rhs(self, x: Any, u: Any, t: float = 0.0, d_hat: Any = (0.0, 0.0)) -> np.ndarray:
        """``x_dot = f(t, x, u)`` of the prediction model with disturbance estimate ``d_hat`` [SI], shape (6,)."""
        out = np.empty(N_STATE)
        model_rhs_into(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64),
                       self.coefficients(d_hat), float(t), out)  # fmt: skip
        return out

    def predict_step(self, x: Any, u: Any, t0: float = 0.0, d_hat: Any = (0.0, 0.0)) -> np.ndarray:
        """``Phi(x, u)``: the state one sample after ``x`` under the held ``u`` (RK4, ``substeps`` steps)."""
        out = np.empty(N_STATE)
        discrete_step_into(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64),
                           self.coefficients(d_hat), float(t0), self.Ts, self.substeps, out)  # fmt: skip
        return out

    # -- episode state ---------------------------------------------------
    def reset(self) -> None:
        """Start an episode: the sample count, the estimate and the warm start return to their initial values."""
        self._k = 0
        self._x_hat: np.ndarray | None = None
        self._u_prev = np.zeros(2)
        self._d_hat = np.zeros(2)
        self._d_dot = np.zeros(2)
        self._U = np.zeros((self.horizon, 2))
        self._solver = None
        self.solve_times = []
        self.cpu_times = []

    @property
    def d_hat(self) -> np.ndarray:
        """The disturbance estimate [N, N m] (a copy)."""
        return self._d_hat.copy()

    @property
    def d_dot_hat(self) -> np.ndarray:
        """The rate of the disturbance estimate [N/s, N m/s] (a copy)."""
        return self._d_dot.copy()

    @property
    def x_hat(self) -> np.ndarray:
        """The state estimate of the last sample [SI] (a copy)."""
        if self._x_hat is None:
            raise SosmcError("the MPC has not acted since reset()")
        return self._x_hat.copy()

    @property
    def predicted(self) -> np.ndarray:
        """The inputs the last solve planned over the horizon, shape (N, 2) [N, N m] (a copy)."""
        return self._U.copy()

    def _reference_rows(self, k: int) -> np.ndarray:
        n = self.horizon
        if self._table is None or self._table.shape[0] < k + n + 1:
            ctx = self._reference_context
            steps = max(ctx.n_steps, k) + 2 * n + 1
            self._table = ctx.trajectory().reference_table(self.Ts, steps)
        return self._table

    # -- acting ------------------------------------------------------------
    def _estimate(self, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
        x = np.empty(N_STATE)
        x[0:2], x[2:4] = q, q_dot
        if self._x_hat is None:  # the episode starts with the motors at rest: f(0) = 0 (SPEC section 1)
            x[4:6] = 0.0
            return x
        t_prev = (self._k - 1) * self.Ts
        c = self.coefficients(self._d_hat + 0.5 * self.Ts * self._d_dot)
        pred = np.empty(N_STATE)
        discrete_step_into(self._x_hat, self._u_prev, c, t_prev, self.Ts, self.substeps, pred)
        if self.kappa > 0:
            S = np.empty((2, 2))  # d q_dot_pred / d d_hat, central differences
            tmp = np.empty(N_STATE)
            for m in range(2):
                e = max(FD_REL * abs(self._d_hat[m]), 1e-3)
                cp = c.copy()
                cp[C_EXT] = 1.0
                cp[C_D0 + m] += e
                discrete_step_into(self._x_hat, self._u_prev, cp, t_prev, self.Ts, self.substeps, tmp)
                S[:, m] = tmp[2:4]
                cp[C_D0 + m] -= 2.0 * e
                discrete_step_into(self._x_hat, self._u_prev, cp, t_prev, self.Ts, self.substeps, tmp)
                S[:, m] = (S[:, m] - tmp[2:4]) / (2.0 * e)
            delta = np.linalg.solve(S, q_dot - pred[2:4])
            self._d_hat = self._d_hat + self.Ts * self._d_dot + self.kappa * delta
            self._d_dot = self._d_dot + (self.beta / self.Ts) * delta
        x[4:6] = pred[4:6]
        return x

    def _qp_solver(self, n: int) -> Any:
        try:
            import proxsuite
        except ImportError as e:  # pragma: no cover - depends on the install
            raise SosmcError('the MPC needs the QP solver proxsuite: pip install "sosmc-gym[mpc]"') from e
        qp = proxsuite.proxqp.dense.QP(n, 0, 0, True)
        qp.settings.eps_abs = 1e-9
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        return qp

    def compute(self, obs: np.ndarray) -> np.ndarray:
        """The command ``u_k`` [N, N m] for one observation (the first move of the solved plan); advances ``k``."""
        o = np.asarray(obs, dtype=np.float64)
        if o.shape != (N_OBS,):
            raise SosmcError(f"MPC acts on one observation of shape ({N_OBS},), got shape {np.shape(obs)}")
        if not np.all(np.isfinite(o)):
            raise SosmcError("observation contains NaN or inf")
        t_start, c_start = time.perf_counter(), time.thread_time()
        k, n = self._k, self.horizon
        table = self._reference_rows(k)
        if not np.allclose(o[O_Q_D : O_Q_D + 2], table[k, 0:2], rtol=1e-5, atol=1e-6):
            raise SosmcError(
                f"the observation's reference q_d={o[O_Q_D : O_Q_D + 2].tolist()} differs from the MPC's reference "
                f"at sample {k} ({table[k, 0:2].tolist()}): bind the env (bind_env) or give set_reference() its task"
            )
        x_hat = self._estimate(o[O_Q : O_Q + 2], o[O_Q_DOT : O_Q_DOT + 2])
        c = self.coefficients(self._d_hat)
        D = np.outer((np.arange(n) + 0.5) * self.Ts, self._d_dot)
        if self.beta > 0:
            c[C_EXT] = 1.0
        U_bar = np.empty((n, 2))
        U_bar[:-1] = self._U[1:]
        U_bar[-1] = self._U[-1]
        X = np.empty((n + 1, N_STATE))
        A = np.empty((n, N_STATE, N_STATE))
        B = np.empty((n, N_STATE, 2))
        linearize_rollout(x_hat, U_bar, c, k * self.Ts, self.Ts, self.substeps, _FD_X, _FD_U, X, A, B, D)
        S = np.empty((n, N_STATE, 2 * n))
        condense(A, B, S)
        u_max = np.asarray(self.u_max)
        # outputs y = [r, phi, r_dot, phi_dot] in metric units (the angle scaled by r_d), weighted
        ref = table[k + 1 : k + n + 1]
        r_d = ref[:, 0]
        w = np.empty((n, 4))
        w[:, 0] = math.sqrt(self.w_q[0])
        w[:, 1] = math.sqrt(self.w_q[1]) * r_d
        w[:, 2] = math.sqrt(self.w_q_dot[0])
        w[:, 3] = math.sqrt(self.w_q_dot[1]) * r_d
        w[-1] *= math.sqrt(self.w_terminal)
        Sy = (S[:, 0:4, :] * w[:, :, None]).reshape(4 * n, 2 * n) * np.tile(u_max, n)[None, :]  # in v = du / u_max
        ey = ((X[1:, 0:4] - ref[:, 0:4]) * w).reshape(4 * n)
        # input moves: D v + (U_bar - [u_prev, U_bar[:-1]]) / u_max
        D = np.eye(2 * n) - np.eye(2 * n, k=-2)
        prev = np.vstack([self._u_prev[None, :], U_bar[:-1]])
        em = ((U_bar - prev) / u_max).reshape(2 * n)
        H = Sy.T @ Sy + self.rho * (D.T @ D)
        g = Sy.T @ ey + self.rho * (D.T @ em)
        scale = 1.0 / max(float(np.trace(H)) / (2 * n), 1e-300)
        lb = (-u_max[None, :] - U_bar) / u_max
        ub = (u_max[None, :] - U_bar) / u_max
        lb, ub = np.minimum(lb, 0.0).reshape(2 * n), np.maximum(ub, 0.0).reshape(2 * n)
        H, g = H * scale, g * scale
        if self._solver is None:
            self._solver = self._qp_solver(2 * n)
            self._solver.init(H, g, None, None, None, None, None, lb, ub)
        else:
            self._solver.update(H, g, None, None, None, None, None, lb, ub)
        self._solver.solve()
        v = np.clip(np.asarray(self._solver.results.x), lb, ub)
        U = np.clip(U_bar + v.reshape(n, 2) * u_max, -u_max, u_max)
        self._U = U
        self._x_hat = x_hat
        self._u_prev = U[0].copy()
        self._k += 1
        self.solve_times.append(time.perf_counter() - t_start)
        self.cpu_times.append(time.thread_time() - c_start)
        return U[0].copy()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``clip(u / u_max, -1, 1)`` as float32 for one observation."""
        return command_to_action(self.compute(obs), self.u_max)

    __call__ = act

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Stable-Baselines3-style ``predict``: ``(action, None)``; ``episode_start`` resets."""
        del state, deterministic  # Unused: the controller keeps its own state.
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        return self.act(observation), None
