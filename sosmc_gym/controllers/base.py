"""Reference policies: thin stateful holders around the batched control-law kernels.

A reference controller acts on observations alone (no plant internals). It works on a
single observation, shape (14,), or on a batch, shape (N, 14); the batch size is fixed
by the first call after :meth:`ReferenceController.reset`. It returns actions in the
environment's action space, ``clip(u / u_max, -1, 1)``, and has Stable-Baselines3's
``predict`` signature, so one evaluation loop runs controllers and SB3 agents alike.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from ..errors import SosmcError, check_positive
from ..sim.kernel import N_OBS
from ..sim.params import DEFAULT_U_MAX, GainParams, check_u_max
from .laws import (
    D_E,
    D_THETA_HAT_DOT,
    N_CTRL_STATE,
    N_DIAG,
    N_THETA,
    S_S,
    S_THETA_HAT,
    S_Z,
    kelly_step_batch,
    pd_step_batch,
    sosmc_step_batch,
)

Kernel = Callable[..., None]


def command_to_action(u: np.ndarray, u_max: Any) -> np.ndarray:
    """The action that makes the env apply command ``u``: ``clip(u / u_max, -1, 1)`` as float32.

    Every policy built on a reference controller (the controllers themselves, the residual
    wrapper's base, ILC, the batched sweeps) goes through this one expression, so that they send
    the environment bit-identical actions.

    Parameters
    ----------
    u : ndarray, shape (..., 2)
        Command [N, N m].
    u_max : array_like, shape (2,)
        Actuator limit [N, N m].
    """
    return np.clip(u / np.asarray(u_max), -1.0, 1.0).astype(np.float32)


class ReferenceController:
    """Base class of the model-based reference policies.

    Parameters
    ----------
    gamma : float
        Scalar adaptation gain, ``Gamma = gamma * diag(10, 1, 1)`` [SI].
    alpha : float, optional
        Initial-estimate scale, ``theta_hat(0) = alpha * [15, 5, 25/3]`` [1] (default 1: the nominal estimate).
    gains : GainParams
        Table 1 gains.
    Ts : float
        Sample time [s]; :meth:`bind_env` copies the environment's.
    u_max : tuple of float
        Actuator limit used to scale actions [N, N m]; :meth:`bind_env` copies the environment's.
    theta_hat0 : tuple of float, optional
        Explicit initial estimate [kg, kg m, kg m^2], overriding ``alpha * nominal``.

    Notes
    -----
    :attr:`estimate_given` records whether ``alpha`` or ``theta_hat0`` was passed. A controller without an
    estimate of its own starts from the task's: :func:`sosmc_gym.evaluate` (and
    :func:`~sosmc_gym.bench.reference_sim.simulate_dop853`) call :meth:`follow_context` with the env's context,
    so ``evaluate(AdaptiveSOSMC(), context=ctx)`` starts from ``ctx.theta_hat0``, as
    ``AdaptiveSOSMC(theta_hat0=ctx.theta_hat0)`` does; a given estimate is kept.
    """

    #: registry name
    name: ClassVar[str] = "reference"
    _kernel: ClassVar[Kernel]
    _modified: bool = False
    _gain_rows: np.ndarray | None = None  # per-row gains of set_row_params(), shape (N, N_GAINS)

    def __init__(
        self,
        gamma: float = 0.0,
        alpha: float | None = None,
        gains: GainParams | None = None,
        Ts: float = 0.01,
        u_max: tuple[float, float] = DEFAULT_U_MAX,
        theta_hat0: tuple[float, float, float] | None = None,
    ) -> None:
        self.gains = GainParams() if gains is None else gains
        if not isinstance(self.gains, GainParams):
            raise SosmcError(f"gains must be a GainParams, got {type(self.gains).__name__}")
        self.gamma = float(gamma)
        #: whether the initial estimate was given (``alpha`` or ``theta_hat0``): then :meth:`follow_context` keeps it
        self.estimate_given = alpha is not None or theta_hat0 is not None
        self.alpha = 1.0 if alpha is None else float(alpha)
        self.theta_hat0 = None if theta_hat0 is None else tuple(float(v) for v in theta_hat0)
        self._gain_row = self.gains.as_array(self.gamma, self.alpha, self._modified, self.theta_hat0)
        check_positive("Ts", Ts, "s")
        self.Ts = float(Ts)
        self.u_max = check_u_max(u_max)
        self._n: int | None = None
        self._batched = False
        self.reset()

    # -- configuration -------------------------------------------------
    def bind_env(self, env: Any) -> None:
        """Copy ``Ts`` and ``u_max`` from an RTRobot environment (unwrapping it)."""
        base = getattr(env, "unwrapped", env)
        self.Ts = float(base.Ts)
        self.u_max = check_u_max(base.u_max)

    def follow_context(self, context: Any) -> bool:
        """Start the next episodes from ``context.theta_hat0`` unless the estimate was given (:attr:`estimate_given`).

        The controller then equals one built with ``theta_hat0=context.theta_hat0`` (and ``alpha=context.alpha``
        where the context's estimate is a multiple of the nominal), bit for bit; it still follows the next
        context it is given. A controller with per-row settings (:meth:`set_row_params`) is left as it is.

        Parameters
        ----------
        context : Context
            The task (:class:`~sosmc_gym.sim.context.Context`).

        Returns
        -------
        bool
            Whether the estimate now is the context's.
        """
        if getattr(self, "estimate_given", True) or self._gain_rows is not None:
            return False
        theta_hat0 = tuple(float(v) for v in context.theta_hat0)
        self._gain_row = self.gains.as_array(self.gamma, self.alpha, self._modified, theta_hat0)
        self.theta_hat0 = theta_hat0
        if context.alpha is not None:
            self.alpha = float(context.alpha)
        self._n = None  # the states (and the estimate) are initialized again at the next call
        return True

    def params(self) -> dict[str, Any]:
        """The controller's settings, for result provenance."""
        return {"controller": self.name, "gamma": self.gamma, "alpha": self.alpha, "Ts": self.Ts}

    def set_row_params(self, gamma: Any = None, alpha: Any = None, theta_hat0: Any = None) -> ReferenceController:
        """Give each row of a batch its own ``gamma``, ``alpha`` and/or ``theta_hat0`` (one batch runs a whole sweep).

        Parameters
        ----------
        gamma, alpha : float or array_like, shape (N,), optional
            Per-row adaptation gain scale [SI] and initial-estimate scale [1]; a scalar (or
            None: the controller's own value) is broadcast. The batch size is then fixed to N.
        theta_hat0 : array_like, shape (N, 3) or (3,), optional
            Per-row explicit initial estimate [kg, kg m, kg m^2], overriding ``alpha * nominal`` row
            by row (a row equals a controller built with that ``theta_hat0``); None: the
            controller's own ``theta_hat0`` (if any) for every row.

        Returns
        -------
        ReferenceController
            ``self``, for chaining.
        """
        g = np.atleast_1d(np.asarray(self.gamma if gamma is None else gamma, dtype=np.float64))
        a = np.atleast_1d(np.asarray(self.alpha if alpha is None else alpha, dtype=np.float64))
        if g.ndim != 1 or a.ndim != 1 or (g.size != a.size and 1 not in (g.size, a.size)):
            raise SosmcError(f"gamma and alpha must be scalars or 1-D arrays of one length, got {g.shape}, {a.shape}")
        g, a = np.broadcast_arrays(g, a)
        if theta_hat0 is None:
            th: list[Any] = [self.theta_hat0] * g.size
        else:
            t = np.asarray(theta_hat0, dtype=np.float64)
            t = t[None, :] if t.ndim == 1 else t
            if t.ndim != 2 or t.shape[1] != 3 or (t.shape[0] not in (1, g.size) and g.size != 1):
                raise SosmcError(f"theta_hat0 must have shape (3,) or (N, 3) [kg, kg m, kg m^2], got {t.shape}")
            if g.size == 1 and t.shape[0] > 1:
                g, a = np.repeat(g, t.shape[0]), np.repeat(a, t.shape[0])
            th = [tuple(row) for row in np.broadcast_to(t, (g.size, 3)).tolist()]
        rows = [self.gains.as_array(gi, ai, self._modified, ti)
                for gi, ai, ti in zip(g.tolist(), a.tolist(), th, strict=True)]  # fmt: skip
        self._gain_rows = np.stack(rows)
        if alpha is not None or theta_hat0 is not None:
            self.estimate_given = True
        self._n = None
        return self

    # -- episode state ---------------------------------------------------
    def reset(self) -> None:
        """Start a new episode: the states are initialized at the next call."""
        self._n = None

    def _ensure(self, n: int) -> None:
        if self._n != n:
            self._n = n
            self._state = np.zeros((n, N_CTRL_STATE))
            if self._gain_rows is None:
                self._gains = np.repeat(self._gain_row[None, :], n, axis=0)
            elif self._gain_rows.shape[0] == n:
                self._gains = self._gain_rows.copy()
            else:
                raise SosmcError(f"set_row_params() gave {self._gain_rows.shape[0]} rows, the batch has {n}")
            self._diag = np.zeros((n, N_DIAG))
            self._fresh = np.ones(n, dtype=np.bool_)
            self._u = np.zeros((n, 2))

    # -- acting ------------------------------------------------------------
    def compute(self, obs: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """The command ``u_k`` [N, N m] for observation(s) ``obs``; advances the states.

        Parameters
        ----------
        obs : ndarray, shape (14,) or (N, 14)
            Observation(s) in the :mod:`sosmc_gym.sim.kernel` layout.
        episode_start : ndarray of bool, shape (N,), optional
            Rows whose episode starts at this observation (states re-initialized).

        Returns
        -------
        ndarray, shape (2,) or (N, 2)
        """
        o = np.asarray(obs)
        batched = o.ndim == 2
        # float64 in the kernels: numba would otherwise do part of the arithmetic in float32
        o2 = np.asarray(o if batched else o[None, :], dtype=np.float64)
        if o2.ndim != 2 or o2.shape[1] != N_OBS:
            raise SosmcError(f"observation must have shape ({N_OBS},) or (N, {N_OBS}), got {o.shape}")
        if not np.all(np.isfinite(o2)):
            raise SosmcError("observation contains NaN or inf")
        self._batched = batched
        self._ensure(o2.shape[0])
        if episode_start is not None:
            self._fresh |= np.asarray(episode_start, dtype=np.bool_).reshape(-1)
        type(self)._kernel(o2, self._state, self._gains, self._fresh, self.Ts, self._u, self._diag)
        self._fresh[:] = False
        return self._u.copy() if batched else self._u[0].copy()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action(s) ``clip(u / u_max, -1, 1)`` as float32 for observation(s) ``obs``."""
        u = self.compute(obs)
        return command_to_action(u, self.u_max)

    __call__ = act

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Stable-Baselines3-style ``predict``: returns ``(action, None)``.

        ``episode_start`` re-initializes the rows whose episode starts (as SB3 passes it).
        """
        del state, deterministic  # Unused: the controller keeps its own state.
        u = self.compute(observation, episode_start=episode_start)
        return command_to_action(u, self.u_max), None

    # -- internals, for plots -------------------------------------------
    def _view(self, a: np.ndarray) -> np.ndarray:
        if self._n is None:
            raise SosmcError("the controller has not acted since reset()")
        return a.copy() if self._batched else a[0].copy()

    @property
    def theta_hat(self) -> np.ndarray:
        """Parameter estimate after the last sample [kg, kg m, kg m^2]."""
        return self._view(self._state[:, S_THETA_HAT : S_THETA_HAT + N_THETA])

    @property
    def theta_hat_dot(self) -> np.ndarray:
        """Clipped adaptation rate used at the last sample."""
        return self._view(self._diag[:, D_THETA_HAT_DOT : D_THETA_HAT_DOT + N_THETA])


class AdaptiveSOSMC(ReferenceController):
    """The paper's adaptive second-order sliding mode controller (SPEC section 4).

    Parameters
    ----------
    gamma : float
        Adaptation gain scale (0 disables adaptation) [SI].
    alpha : float, optional
        Initial-estimate scale [1] (default 1; see :class:`ReferenceController` for a context's estimate).
    modified : bool
        Drop the ``- Lambda s_dot`` term (the paper's modified SOSMC, Fig. 5).
    gains : GainParams
        Table 1 gains.
    Ts : float
        Sample time [s].
    u_max : tuple of float
        Action scale [N, N m].
    theta_hat0 : tuple of float, optional
        Explicit initial estimate [kg, kg m, kg m^2], overriding ``alpha * nominal``.
    """

    name = "sosmc"
    _kernel = staticmethod(sosmc_step_batch)

    def __init__(
        self,
        gamma: float = 100.0,
        alpha: float | None = None,
        modified: bool = False,
        gains: GainParams | None = None,
        Ts: float = 0.01,
        u_max: tuple[float, float] = DEFAULT_U_MAX,
        theta_hat0: tuple[float, float, float] | None = None,
    ) -> None:
        self._modified = bool(modified)
        super().__init__(gamma, alpha, gains, Ts, u_max, theta_hat0)
        if self._modified:
            self.name = "sosmc_modified"

    @property
    def modified(self) -> bool:
        """True for the modified law without ``- Lambda s_dot``."""
        return self._modified

    def params(self) -> dict[str, Any]:
        return {**super().params(), "modified": self._modified}

    @property
    def z(self) -> np.ndarray:
        """Integral of ``qbar`` after the last sample [m s, rad s]."""
        return self._view(self._state[:, S_Z : S_Z + 2])

    @property
    def s(self) -> np.ndarray:
        """Sliding variable ``s`` after the last sample [m, rad]."""
        return self._view(self._state[:, S_S : S_S + 2])

    @property
    def s_dot(self) -> np.ndarray:
        """``s_dot`` at the last sample (eq. 2) [m/s, rad/s]."""
        return self._view(self._diag[:, D_E : D_E + 2])


class Kelly(ReferenceController):
    """Kelly's adaptive computed-torque-like controller (SPEC section 4, eq. 3).

    Parameters
    ----------
    gamma : float
        Adaptation gain scale [SI].
    alpha : float, optional
        Initial-estimate scale [1] (default 1; see :class:`ReferenceController` for a context's estimate).
    gains : GainParams
        Table 1 gains (``K_p``, ``K_d``, ``Lambda`` and ``Gamma`` are used).
    Ts : float
        Sample time [s].
    u_max : tuple of float
        Action scale [N, N m].
    theta_hat0 : tuple of float, optional
        Explicit initial estimate [kg, kg m, kg m^2], overriding ``alpha * nominal``.
    """

    name = "kelly"
    _kernel = staticmethod(kelly_step_batch)

    def __init__(
        self,
        gamma: float = 100.0,
        alpha: float | None = None,
        gains: GainParams | None = None,
        Ts: float = 0.01,
        u_max: tuple[float, float] = DEFAULT_U_MAX,
        theta_hat0: tuple[float, float, float] | None = None,
    ) -> None:
        super().__init__(gamma, alpha, gains, Ts, u_max, theta_hat0)

    @property
    def v(self) -> np.ndarray:
        """Filtered error ``v`` at the last sample (eq. 3) [m/s, rad/s]."""
        return self._view(self._diag[:, D_E : D_E + 2])

    @property
    def w(self) -> np.ndarray:
        """Filter state ``w = v - qbar_dot`` after the last sample [m/s, rad/s]."""
        return self._view(self._state[:, S_Z : S_Z + 2])


class ComputedTorquePD(ReferenceController):
    """Non-adaptive computed-torque PD on the nominal model: the simplest baseline.

    ``u = H_hat (q_ddot_d + K_d qbar_dot + K_p qbar) + C_hat q_dot`` with
    ``theta_hat = alpha * [15, 5, 25/3]`` fixed.

    Parameters
    ----------
    alpha : float, optional
        Model scale [1] (default 1; see :class:`ReferenceController` for a context's estimate).
    gains : GainParams
        Table 1 gains (``K_p`` and ``K_d`` are used).
    Ts : float
        Sample time [s].
    u_max : tuple of float
        Action scale [N, N m].
    theta_hat0 : tuple of float, optional
        Explicit initial estimate [kg, kg m, kg m^2], overriding ``alpha * nominal``.
    """

    name = "pd"
    _kernel = staticmethod(pd_step_batch)

    def __init__(
        self,
        alpha: float | None = None,
        gains: GainParams | None = None,
        Ts: float = 0.01,
        u_max: tuple[float, float] = DEFAULT_U_MAX,
        theta_hat0: tuple[float, float, float] | None = None,
    ) -> None:
        super().__init__(0.0, alpha, gains, Ts, u_max, theta_hat0)
