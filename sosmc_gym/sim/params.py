"""Parameters of the RT-robot, its motors and the reference controllers.

All parameter sets are frozen dataclasses with SI units in their field comments.
Values follow Tables 1 and 2 of the paper (SPEC sections 1 and 4). Derived quantities
(``tau_e``, ``tau_m``) are properties, never stored twice; sweeps use
:func:`dataclasses.replace` or the named constructors ``with_tau_e``/``with_tau_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..errors import SosmcError, check_finite, check_positive, check_real

# Index constants of the flat plant vector (PlantParams.as_array(), Context.plant_vector()).
# 0..8: the paper's plant (P_K_M, P_R, P_L are the radial joint's motor, and both motors' for PlantParams);
# 9..11: the rotational joint's motor (SPEC section 7, one motor per joint);
# pairs (r, phi) from 12: friction F_v, F_c, v_s and the disturbance d0, d1, f_d, p_d (SPEC section 7).
P_THETA1, P_THETA2, P_THETA3, P_K_M, P_R, P_L, P_I_R, P_I_PHI, P_RIGID = range(9)
P_K_M_PHI, P_R_PHI, P_L_PHI = 9, 10, 11
P_F_V, P_F_C, P_V_S, P_D0, P_D1, P_F_D, P_P_D = 12, 14, 16, 18, 20, 22, 24
N_PLANT_PARAMS = 26
#: Default smoothing velocity of the Coulomb friction term [m/s, rad/s] (SPEC section 7).
DEFAULT_V_S = 1e-3

#: The controllers' nominal model theta_hat(0) for alpha = 1 (Table 1) [kg, kg m, kg m^2].
THETA_HAT_NOMINAL = (15.0, 5.0, 25.0 / 3.0)

#: Default actuator limit of the environment, ``(F, T)`` [N, N m]; controllers scale their actions by it.
DEFAULT_U_MAX = (250.0, 1000.0)


def check_u_max(u_max: object) -> tuple[float, float]:
    """The actuator limit ``u_max`` as a validated pair ``(F_max [N], T_max [N m])``.

    Parameters
    ----------
    u_max : float or array_like, shape (2,)
        One limit for both joints, or the pair ``(F_max, T_max)`` [N, N m]; each entry finite and > 0.

    Returns
    -------
    tuple of float
        ``(F_max, T_max)`` [N, N m].

    Raises
    ------
    TypeError
        If ``u_max`` is not numeric.
    SosmcError
        If it has another shape, or an entry is not finite and > 0.
    """
    try:
        a = np.asarray(u_max)
    except (TypeError, ValueError):  # e.g. ragged nesting
        a = np.asarray(None)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"u_max must be a number or a pair of numbers [N, N m], got u_max={u_max!r}")
    a = a.astype(np.float64)
    if a.shape not in ((), (1,), (2,)):
        raise SosmcError(f"u_max must be a number or a pair (F [N], T [N m]), got shape {a.shape}: {u_max!r}")
    vals = np.broadcast_to(a, (2,))
    for j, v in enumerate(vals):
        check_positive(f"u_max[{j}]", float(v), "N" if j == 0 else "N m")
    return (float(vals[0]), float(vals[1]))


def check_rigid(rigid: object) -> bool:
    """``rigid`` (no motor dynamics) as a bool; anything but a bool or ``numpy.bool_`` is a TypeError.

    Truthiness is not enough: ``rigid="no"`` would mean rigid.
    """
    if not isinstance(rigid, (bool, np.bool_)):
        raise TypeError(
            f"rigid must be a bool (True: no motor dynamics), got rigid={rigid!r} of type {type(rigid).__name__}"
        )
    return bool(rigid)


@dataclass(frozen=True)
class MotorParams:
    """DC motor plus transmission, identical type for both joints (Table 2).

    The motor law per joint j (SPEC section 1) is
    ``f_dot_j = (R/L) (u_j - f_j) - (1/L) (k_m / i_j)**2 q_dot_j``.
    """

    k_m: float = 70e-3  #: torque constant [N m/A]
    R: float = 1.6  #: armature resistance [Ohm]
    L: float = 4e-3  #: armature inductance [H]
    J_m: float = 27e-6  #: rotor inertia [kg m^2]
    i_r: float = 0.05  #: transmission ratio of the radial joint [m]
    i_phi: float = 0.04  #: transmission ratio of the rotational joint [1]

    def __post_init__(self) -> None:
        units = {"k_m": "N m/A", "R": "Ohm", "L": "H", "J_m": "kg m^2", "i_r": "m", "i_phi": "1"}
        for f in fields(self):
            check_real(f.name, getattr(self, f.name), units[f.name])
            check_positive(f.name, getattr(self, f.name), units[f.name])

    @property
    def tau_e(self) -> float:
        """Electrical time constant ``L / R`` [s]."""
        return self.L / self.R

    @property
    def tau_m(self) -> float:
        """Mechanical time constant ``J_m R / k_m**2`` [s]."""
        return self.J_m * self.R / self.k_m**2

    def with_tau_e(self, tau_e: float) -> MotorParams:
        """A copy with electrical time constant ``tau_e`` [s], obtained by changing ``L`` only."""
        check_real("tau_e", tau_e, "s")
        check_positive("tau_e", tau_e, "s")
        return replace(self, L=tau_e * self.R)

    def with_tau_m(self, tau_m: float) -> MotorParams:
        """A copy with mechanical time constant ``tau_m`` [s], obtained by changing ``k_m`` only."""
        check_real("tau_m", tau_m, "s")
        check_positive("tau_m", tau_m, "s")
        return replace(self, k_m=math.sqrt(self.J_m * self.R / tau_m))


@dataclass(frozen=True)
class PlantParams:
    """The simulated RT-robot: mechanics (eq. 4) and, unless ``rigid``, the motors.

    ``theta1 = m + m_l + J_m/i_r^2 + m_r``, ``theta2 = m l / 2``,
    ``theta3 = J + m l^2 / 3 + J_m/i_phi^2 + m_phi`` (Table 2). The inertia matrix
    ``H = diag(theta1, theta1 r^2 - 2 theta2 r + theta3)`` is positive definite for
    every ``r`` only if ``theta1 * theta3 > theta2**2``; that is checked.

    With ``rigid=True`` the motors are ideal (``f = u``) and the motor parameters
    are ignored by the dynamics.
    """

    theta1: float = 15.51  #: effective radial mass [kg]
    theta2: float = 5.00  #: first mass moment of the arm [kg m]
    theta3: float = 8.85  #: effective rotational inertia [kg m^2]
    motor: MotorParams = field(default_factory=MotorParams)  #: motor and transmission data
    rigid: bool = False  #: no motor dynamics (f = u)

    def __post_init__(self) -> None:
        for name, unit in (("theta1", "kg"), ("theta2", "kg m"), ("theta3", "kg m^2")):
            check_real(name, getattr(self, name), unit)
        check_positive("theta1", self.theta1, "kg")
        check_finite("theta2", self.theta2, "kg m")
        check_positive("theta3", self.theta3, "kg m^2")
        if not self.theta1 * self.theta3 > self.theta2 * self.theta2:  # (no OverflowError for huge theta2)
            raise SosmcError(
                "non-physical inertia: theta1 * theta3 must exceed theta2**2 so that H(q) is "
                f"positive definite, got theta1={self.theta1} kg, theta2={self.theta2} kg m, "
                f"theta3={self.theta3} kg m^2"
            )
        if not isinstance(self.motor, MotorParams):
            raise SosmcError(f"motor must be a MotorParams, got {type(self.motor).__name__}")
        object.__setattr__(self, "rigid", check_rigid(self.rigid))

    @classmethod
    def from_array(cls, p: np.ndarray) -> PlantParams:
        """The plant of a flat vector built by :meth:`as_array` (``P_*`` indices), validated alike.

        The vector has no ``J_m`` (the dynamics do not use it): the result has the default
        ``J_m``, so its ``tau_m`` is that of the default rotor inertia. ``p[P_RIGID]`` must be
        0.0 or 1.0. A PlantParams has one motor type and no friction or disturbance, so the
        rotational motor's entries must equal the radial one's and the friction and disturbance
        entries must be those of :meth:`as_array` (a richer plant is a
        :class:`~sosmc_gym.sim.context.Context`). Raises :class:`SosmcError` otherwise.
        """
        a = np.asarray(p)
        if a.dtype.kind not in "fiu":
            raise TypeError(f"a plant vector must be real numbers, got dtype {a.dtype}")
        if a.shape != (N_PLANT_PARAMS,):
            raise SosmcError(
                f"a plant vector must have shape ({N_PLANT_PARAMS},) (PlantParams.as_array()), got shape {a.shape}"
            )
        v = [float(x) for x in a]
        if v[P_RIGID] not in (0.0, 1.0):
            raise SosmcError(
                f"the rigid entry (index {P_RIGID}) of a plant vector must be 0.0 or 1.0, got {v[P_RIGID]!r}"
            )
        motor = MotorParams(k_m=v[P_K_M], R=v[P_R], L=v[P_L], i_r=v[P_I_R], i_phi=v[P_I_PHI])
        out = cls(theta1=v[P_THETA1], theta2=v[P_THETA2], theta3=v[P_THETA3], motor=motor, rigid=v[P_RIGID] == 1.0)
        expected = out.as_array()
        bad = [j for j in range(P_K_M_PHI, N_PLANT_PARAMS) if v[j] != expected[j]]
        if bad:
            raise SosmcError(
                f"plant vector entries {bad} (per-joint motor, friction or disturbance) are not those of a PlantParams "
                f"(equal motors, no friction, no disturbance): got {[v[j] for j in bad]}, expected "
                f"{[float(expected[j]) for j in bad]}; use a Context for such a plant"
            )
        return out

    @property
    def theta(self) -> np.ndarray:
        """``[theta1, theta2, theta3]`` [kg, kg m, kg m^2]."""
        return np.array([self.theta1, self.theta2, self.theta3])

    @property
    def tau_e(self) -> float:
        """Electrical time constant of the motors ``L / R`` [s]."""
        return self.motor.tau_e

    @property
    def tau_m(self) -> float:
        """Mechanical time constant of the motors ``J_m R / k_m**2`` [s]."""
        return self.motor.tau_m

    def with_tau_e(self, tau_e: float) -> PlantParams:
        """A copy whose motors have electrical time constant ``tau_e`` [s] (``L`` changed only)."""
        return replace(self, motor=self.motor.with_tau_e(tau_e))

    def with_tau_m(self, tau_m: float) -> PlantParams:
        """A copy whose motors have mechanical time constant ``tau_m`` [s] (``k_m`` changed only)."""
        return replace(self, motor=self.motor.with_tau_m(tau_m))

    def as_rigid(self) -> PlantParams:
        """The same mechanics without motor dynamics (``f = u``)."""
        return replace(self, rigid=True)

    def as_array(self) -> np.ndarray:
        """Flat float64 vector for the kernels; indices are the ``P_*`` constants."""
        m = self.motor
        p = np.zeros(N_PLANT_PARAMS)
        p[:P_K_M_PHI] = (self.theta1, self.theta2, self.theta3, m.k_m, m.R, m.L, m.i_r, m.i_phi, float(self.rigid))
        p[P_K_M_PHI], p[P_R_PHI], p[P_L_PHI] = m.k_m, m.R, m.L
        p[P_V_S : P_V_S + 2] = DEFAULT_V_S
        return p

    def to_dict(self) -> dict[str, float | bool]:
        """Flat dictionary of every parameter (for result provenance)."""
        d: dict[str, float | bool] = {"theta1": self.theta1, "theta2": self.theta2, "theta3": self.theta3}
        d.update({f.name: getattr(self.motor, f.name) for f in fields(self.motor)})
        d.update({"tau_e": self.tau_e, "tau_m": self.tau_m, "rigid": self.rigid})
        return d


# Layout of the flat controller-gain vector built by GainParams.as_array().
G_K_P, G_K_D, G_OMEGA, G_LAMBDA, G_K_S, G_PHI = 0, 2, 4, 6, 8, 10
G_GAMMA, G_TAU_CLIP, G_MODIFIED, G_THETA_HAT0 = 12, 15, 16, 17
N_GAINS = 20


def _pair(name: str, value: float | tuple[float, float], unit: str) -> tuple[float, float]:
    if np.isscalar(value) or getattr(value, "shape", None) == ():
        value = (value, value)  # type: ignore[assignment]
    if not isinstance(value, (tuple, list, np.ndarray)):
        raise TypeError(
            f"{name} must be a number or a pair (r, phi) [{unit}], got {value!r} of type {type(value).__name__}"
        )
    for j, v in enumerate(value):
        check_real(f"{name}[{j}]", v, unit)
    vals = tuple(float(v) for v in value)
    if len(vals) != 2:
        raise SosmcError(f"{name} must be a scalar or a pair (r, phi), got {value!r} [{unit}]")
    for j, v in enumerate(vals):
        check_positive(f"{name}[{j}]", v, unit)
    return vals  # type: ignore[return-value]


@dataclass(frozen=True)
class GainParams:
    """Controller gains of Table 1: diagonal matrices given by their diagonals ``(r, phi)``.

    A scalar is broadcast to both joints. ``Gamma = gamma * diag(Gamma_shape)``.
    """

    K_p: tuple[float, float] = (225.0, 225.0)  #: position gain [1/s^2]
    K_d: tuple[float, float] = (30.0, 30.0)  #: velocity gain [1/s]
    Omega: tuple[float, float] = (225.0, 225.0)  #: sliding-variable gain [1/s^2]
    Lambda: tuple[float, float] = (1.0, 5.0)  #: filter pole of s (eq. 2) [1/s]
    K_s: tuple[float, float] = (10.0, 10.0)  #: switching gain [m/s^2, rad/s^2]
    Phi: tuple[float, float] = (0.47, 0.47)  #: boundary-layer width of sat [m/s, rad/s]
    Gamma_shape: tuple[float, float, float] = (10.0, 1.0, 1.0)  #: structure of Gamma [SI]
    tau_clip: float = 1.0  #: adaptation clipping time constant [s]

    def __post_init__(self) -> None:
        units = {"K_p": "1/s^2", "K_d": "1/s", "Omega": "1/s^2", "Lambda": "1/s", "K_s": "m/s^2", "Phi": "m/s"}
        for name, unit in units.items():
            object.__setattr__(self, name, _pair(name, getattr(self, name), unit))
        if not isinstance(self.Gamma_shape, (tuple, list, np.ndarray)):
            raise TypeError(f"Gamma_shape must be 3 numbers, got {self.Gamma_shape!r}")
        for j, v in enumerate(self.Gamma_shape):
            check_real(f"Gamma_shape[{j}]", v, "SI")
        shape = tuple(float(v) for v in self.Gamma_shape)
        if len(shape) != 3:
            raise SosmcError(f"Gamma_shape must have 3 entries, got {self.Gamma_shape!r}")
        for j, v in enumerate(shape):
            check_positive(f"Gamma_shape[{j}]", v, "SI")
        object.__setattr__(self, "Gamma_shape", shape)
        check_real("tau_clip", self.tau_clip, "s")
        check_positive("tau_clip", self.tau_clip, "s")

    def as_array(
        self, gamma: float, alpha: float, modified: bool = False, theta_hat0: tuple[float, float, float] | None = None
    ) -> np.ndarray:
        """Flat float64 gain vector for the controller kernels (``G_*`` indices).

        Parameters
        ----------
        gamma : float
            Scalar adaptation gain, ``Gamma = gamma * diag(Gamma_shape)`` [SI], >= 0.
        alpha : float
            Scale of the initial estimate, ``theta_hat(0) = alpha * [15, 5, 25/3]``, > 0.
        modified : bool
            Drop the ``- Lambda s_dot`` term of SOSMC (the paper's modified law).
        theta_hat0 : tuple of float, optional
            Explicit initial estimate [kg, kg m, kg m^2]; overrides ``alpha * [15, 5, 25/3]``.
        """
        check_real("gamma", gamma, "SI")
        check_real("alpha", alpha, "1")
        check_finite("gamma", gamma, "SI")
        if gamma < 0:
            raise SosmcError(f"gamma must be >= 0, got gamma={gamma!r} [SI]")
        check_positive("alpha", alpha, "1")
        g = np.empty(N_GAINS)
        g[G_K_P : G_K_P + 2] = self.K_p
        g[G_K_D : G_K_D + 2] = self.K_d
        g[G_OMEGA : G_OMEGA + 2] = self.Omega
        g[G_LAMBDA : G_LAMBDA + 2] = self.Lambda
        g[G_K_S : G_K_S + 2] = self.K_s
        g[G_PHI : G_PHI + 2] = self.Phi
        g[G_GAMMA : G_GAMMA + 3] = gamma * np.asarray(self.Gamma_shape)
        g[G_TAU_CLIP] = self.tau_clip
        g[G_MODIFIED] = float(modified)
        if theta_hat0 is None:
            g[G_THETA_HAT0 : G_THETA_HAT0 + 3] = alpha * np.asarray(THETA_HAT_NOMINAL)
        else:
            th0 = np.asarray(theta_hat0, dtype=np.float64)
            if th0.shape != (3,) or not np.all(np.isfinite(th0)):
                raise SosmcError(f"theta_hat0 must be 3 finite numbers [kg, kg m, kg m^2], got {theta_hat0!r}")
            g[G_THETA_HAT0 : G_THETA_HAT0 + 3] = th0
        return g
