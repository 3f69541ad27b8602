r"""Contexts: every physical and task quantity of the benchmark as a named, validated, sampleable feature.

A :class:`Context` is one complete task in the sense of CARL (contextual RL): the plant's inertial
parameters, one motor per joint, joint friction, an external disturbance, the sensor, a measurement
delay, the actuator limit, the sample time, the initial offset, the controllers' initial estimate,
the path and the episode length. Its defaults are today's benchmark (SPEC sections 1 to 5); the new
terms follow SPEC section 7. A :class:`ContextSpace` gives per-feature ranges over a base context,
samples reproducibly and tells whether a context lies inside it.

This module is the data layer only: it defines, validates, flattens, serialises and samples contexts.
Which features the simulator, the environments and the leaderboard already honour is decided by those
layers, not here.

>>> ctx = Context().replace(**{"motor_r.L": 8e-3, "delay": 1})
>>> ctx.motor_r.tau_e
0.005
>>> Context.from_json(ctx.to_json()) == ctx
True

Flat feature names are dotted: ``"theta1"``, ``"motor_r.L"``, ``"friction_phi.F_v"``, ``"u_max.r"``,
``"theta_hat0.theta2"``, ``"path.radius"``, ``"delay"`` (:meth:`Context.features`, :data:`FEATURES`).
Besides them, :data:`DERIVED_FEATURES` (``"alpha"``, ``"motor_r.tau_e"``, ...) are accepted by
:meth:`Context.replace` and :class:`ContextSpace`; they are computed from the stored features, never stored.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ..errors import SosmcError, check_real
from .metrics import MAX_ERR_PHI, MAX_ERR_R
from .params import (
    DEFAULT_U_MAX,
    DEFAULT_V_S,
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
    THETA_HAT_NOMINAL,
    MotorParams,
    PlantParams,
    check_rigid,
)
from .trajectories import CartesianPath, FigureEight, Lissajous, check_episode_steps

#: Version of the context format (:meth:`Context.to_dict`). Bump it when a feature, a default or a
#: meaning changes: stored contexts of another version are refused, not reinterpreted.
CONTEXT_VERSION = 1

#: Version of the context-space format (:meth:`ContextSpace.to_dict`).
CONTEXT_SPACE_VERSION = 1

#: Smallest radius [m] a path may reach: the polar reference is singular on the rotation axis
#: (the same bound as :meth:`~sosmc_gym.sim.trajectories.CartesianPath.reference_table`).
R_MIN = 1e-3

#: Relative tolerance with which :meth:`ContextSpace.contains` checks a *derived* feature
#: (``alpha``, ``tau_e``, ``tau_m``): they are recomputed from stored features, so a drawn value comes
#: back only to rounding (``L / R`` after ``L = tau_e R``).
DERIVED_RTOL = 1e-12

_MP = MotorParams()

# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------

#: rule -> (predicate on a finite float, text of the valid range)
_RULES: dict[str, tuple[Callable[[float], bool], str]] = {
    "pos": (lambda v: v > 0, "> 0"),
    "nonneg": (lambda v: v >= 0, ">= 0"),
    "real": (lambda v: True, "any finite number"),
}


def _fmt(v: float) -> str:
    return f"{v:g}"


class Bound(NamedTuple):
    """The allowed range of a float feature: ``lo <= v <= hi`` (or ``v == 0`` when ``zero``; SPEC section 7).

    ``sign`` is the coarse rule (``"pos"``, ``"nonneg"``, ``"real"``) whose violation keeps its short message
    (``"theta1 must be > 0"``); the range bounds it physically, so that no feature can make a task degenerate
    (an actuator limit that is no limit, a phase that swamps the angle, a path that overflows).
    """

    sign: str  #: "pos", "nonneg" or "real"
    lo: float  #: smallest allowed value (of a nonzero value when ``zero``)
    hi: float  #: largest allowed value (``math.inf``: bounded by another rule, e.g. the episode length)
    zero: bool = False  #: 0 is allowed too (a term that is off), besides ``[lo, hi]``

    def ok(self, v: float) -> bool:
        """Whether the finite float ``v`` is allowed."""
        return self.lo <= v <= self.hi or (self.zero and v == 0.0)

    def _core(self, word: str) -> str:
        open_lo = self.sign == "pos" and self.lo == 0.0  # (0, hi]: any positive value up to hi
        if self.hi == math.inf:
            return f"{'>' if open_lo else '>='} {_fmt(self.lo)}"
        return f"{word}{'(' if open_lo else '['}{_fmt(self.lo)}, {_fmt(self.hi)}]"

    def text(self) -> str:
        """The range as text: ``"[0.01, 10000]"``, ``"(0, 1]"``, ``"0 or [1e-09, 1]"``, ``"> 0"``."""
        return ("0 or " if self.zero else "") + self._core("")

    def within(self) -> str:
        """The range for a sentence "x must be ...": ``"in [0.01, 10000]"``, ``"0 or in [1e-09, 1]"``."""
        return ("0 or " if self.zero else "") + self._core("in ")


def _bound(sign: str, lo: float, hi: float, zero: bool = False) -> Bound:
    return Bound(sign, lo, hi, zero)


#: The ranges of the float features (SPEC section 7); docs/contexts.md's feature table shows them
#: (``tests/test_context_docs.py`` generates it from :data:`FEATURES`, whose ``valid`` column is these).
#: Generous: about 1e3 times the benchmark's value either way for the plant and the motors, loads up to
#: 1e4 N (N m), paths up to 100 m; angles and phases within 1e3 rad (beyond, ``sin`` of them keeps no digits).
#: ``Ts`` and ``n_revolutions`` are bounded below by the episode instead (``1 <= n_steps <= 10**6``).
BOUNDS: dict[str, Bound] = {
    "theta1": _bound("pos", 1e-2, 1e4), "theta2": _bound("real", -1e4, 1e4), "theta3": _bound("pos", 1e-2, 1e4),
    "payload": _bound("nonneg", 0.0, 1e4),
    "motor.i": _bound("pos", 1e-4, 10.0), "motor.R": _bound("pos", 1e-3, 1e3), "motor.L": _bound("pos", 1e-6, 10.0),
    "motor.k_m": _bound("pos", 1e-4, 100.0), "motor.J_m": _bound("pos", 1e-9, 1.0),
    "motor.tau_e": _bound("pos", 1e-6, 10.0), "motor.tau_m": _bound("pos", 1e-6, 100.0),
    "friction.F_v": _bound("nonneg", 0.0, 1e4), "friction.F_c": _bound("nonneg", 0.0, 1e4),
    "friction.v_s": _bound("pos", 1e-6, 10.0),
    "disturbance.d0": _bound("real", -1e4, 1e4), "disturbance.d1": _bound("real", -1e4, 1e4),
    "disturbance.f_d": _bound("nonneg", 0.0, 1e3), "disturbance.p_d": _bound("real", -1e3, 1e3),
    "sensor.noise_q": _bound("nonneg", 0.0, 1.0), "sensor.noise_q_dot": _bound("nonneg", 0.0, 100.0),
    "sensor.quantization": _bound("nonneg", 1e-9, 1.0, zero=True),
    "u_max": _bound("pos", 1e-3, 1e12), "Ts": _bound("pos", 0.0, 1.0),
    # an initial offset beyond the divergence limits of the metric (|r_d - r| > 0.25 m, |phi_d - phi| > 1 rad)
    # is an episode that ends, diverged, at its first sample
    "dq0.r": _bound("real", -MAX_ERR_R, MAX_ERR_R), "dq0.phi": _bound("real", -MAX_ERR_PHI, MAX_ERR_PHI),
    "q_dot0": _bound("real", -100.0, 100.0),
    "theta_hat0": _bound("real", -1e5, 1e5), "alpha": _bound("pos", 1e-3, 1e3),
    "path.x_c": _bound("real", -100.0, 100.0), "path.y_c": _bound("real", -100.0, 100.0),
    "path.radius": _bound("pos", 1e-3, 100.0), "path.width": _bound("pos", 1e-3, 100.0),
    "path.height": _bound("pos", 1e-3, 100.0), "path.a_x": _bound("real", -100.0, 100.0),
    "path.a_y": _bound("real", -100.0, 100.0), "path.w_x": _bound("real", -1e5, 1e5),
    "path.w_y": _bound("real", -1e5, 1e5), "path.phase": _bound("real", -1e3, 1e3),
    "path.p_x": _bound("real", -1e3, 1e3), "path.p_y": _bound("real", -1e3, 1e3),
    "path.period": _bound("pos", 1e-3, 1e4), "n_revolutions": _bound("pos", 0.0, math.inf),
}  # fmt: skip

#: Fewest samples per revolution of the path (``path.period / Ts``), and per oscillation of each coordinate
#: of a Lissajous path: below it the sampled reference is no longer the path (two or fewer samples per
#: revolution are a line or a point).
MIN_SAMPLES_PER_REVOLUTION = 8

#: Smallest extent [m] of a path (the largest side of its bounding box over the episode): a smaller one is
#: a point, tracked "perfectly" by standing still.
MIN_PATH_SIZE = 1e-3

#: Largest radius [m] a path or the initial state may reach (the path features are bounded well inside it).
R_MAX = 1e3

#: Fewest revolutions of a task to rank: the metric is the last full revolution (SPEC section 7), which a
#: shorter episode does not have (its window would hold the start transient). :func:`read_context_file`
#: (every ``--context`` command) requires it; the API takes shorter episodes (smoke tests, short rollouts).
MIN_SCORED_REVOLUTIONS = 1.0


def _check_float(name: str, value: object, unit: str, rule: str | Bound) -> float:
    """``value`` as a float satisfying ``rule`` (a :data:`_RULES` name or a :class:`Bound`); TypeError for a
    non-number, SosmcError (naming the feature, the value and the allowed range) otherwise."""
    check_real(name, value, unit)
    shown = _show(value)
    bound = rule if isinstance(rule, Bound) else None
    ok, text = _RULES[bound.sign if bound else rule]  # type: ignore[index]
    try:
        v = float(value)  # type: ignore[arg-type]
    except OverflowError:  # an int of hundreds of digits (JSON allows them)
        raise SosmcError(f"{name} must be {bound.within() if bound else text} [{unit}], got {name}={shown}") from None
    if not math.isfinite(v):
        raise SosmcError(f"{name} must be a finite number ({bound.text() if bound else text}) [{unit}], "
                         f"got {name}={shown}")  # fmt: skip
    if bound is None:
        if not ok(v):
            raise SosmcError(f"{name} must be {text} [{unit}], got {name}={shown}")
        return v
    if not ok(v) and not (bound.zero and v == 0.0):
        raise SosmcError(f"{name} must be {text} [{unit}], got {name}={shown} (allowed: {bound.text()})")
    if not bound.ok(v):
        raise SosmcError(f"{name} must be {bound.within()} [{unit}], got {name}={shown}")
    return v


def _show(value: object) -> str:
    """``repr(value)`` for a message; an int too long to print (Python refuses over 4300 digits) by its size."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 1000:
        return f"<an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits>"
    try:
        return repr(value)
    except ValueError:  # e.g. a container holding such an int
        return f"<a {type(value).__name__} too large to print>"


def _check_int(name: str, value: object, what: str) -> int:
    """``value`` as an int (Python or numpy integer, never bool or float); TypeError otherwise."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int ({what}), got {name}={_show(value)} of type {type(value).__name__}")
    return int(value)


def _check_int_feature(name: str, value: object, what: str) -> int:
    """An int feature's ``value`` as an int: a Python or numpy integer, or an integral float (``-1.0`` from JSON
    or ``np.float64(-1.0)`` from numpy); TypeError for a bool, a string or a float that is not a whole number."""
    if isinstance(value, (float, np.floating)) and not isinstance(value, bool):
        if math.isfinite(value) and float(value).is_integer():
            return int(value)
        raise TypeError(f"{name} must be an int, a whole number ({what}), got {name}={value!r}")
    return _check_int(name, value, what)


def _check_direction(name: str, value: object) -> int:
    d = _check_int_feature(name, value, "+1 counter-clockwise or -1 clockwise")
    if d not in (1, -1):
        raise SosmcError(f"{name} must be +1 (counter-clockwise) or -1 (clockwise), got {name}={_show(value)}")
    return d


def _validate_group(obj: Any) -> None:
    """Validate and normalise the fields of a frozen group dataclass from its ``_RULES`` table."""
    for f in fields(obj):
        unit, rule = obj._FIELD_RULES[f.name]
        value = getattr(obj, f.name)
        v = _check_direction(f.name, value) if rule == "sign" else _check_float(f.name, value, unit, rule)
        object.__setattr__(obj, f.name, v)


# --------------------------------------------------------------------------------------------------
# the groups of a context
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointMotor:
    """DC motor plus transmission of one joint (SPEC section 7, "motors, one per joint").

    ``f_dot_j = (R_j / L_j) (u_j - f_j) - (1 / L_j) (k_m,j / i_j)**2 q_dot_j``. The defaults are
    Table 2 (:class:`~sosmc_gym.sim.params.MotorParams`); ``i`` has none, it differs per joint.
    """

    i: float  #: transmission ratio [m] (radial joint) or [1] (rotational joint), > 0
    R: float = _MP.R  #: armature resistance [Ohm], > 0
    L: float = _MP.L  #: armature inductance [H], > 0
    k_m: float = _MP.k_m  #: torque constant [N m/A], > 0
    J_m: float = _MP.J_m  #: rotor inertia [kg m^2], > 0

    _FIELD_RULES: ClassVar[dict[str, tuple[str, str | Bound]]] = {
        "i": ("m or 1", BOUNDS["motor.i"]), "R": ("Ohm", BOUNDS["motor.R"]), "L": ("H", BOUNDS["motor.L"]),
        "k_m": ("N m/A", BOUNDS["motor.k_m"]), "J_m": ("kg m^2", BOUNDS["motor.J_m"]),
    }  # fmt: skip

    def __post_init__(self) -> None:
        _validate_group(self)

    @property
    def tau_e(self) -> float:
        """Electrical time constant ``L / R`` [s]."""
        return self.L / self.R

    @property
    def tau_m(self) -> float:
        """Mechanical time constant ``J_m R / k_m**2`` [s]."""
        return self.J_m * self.R / self.k_m**2

    def with_tau_e(self, tau_e: float) -> JointMotor:
        """A copy with electrical time constant ``tau_e`` [s], by changing ``L`` only (SPEC section 1)."""
        tau_e = _check_float("tau_e", tau_e, "s", BOUNDS["motor.tau_e"])
        return dataclasses.replace(self, L=tau_e * self.R)

    def with_tau_m(self, tau_m: float) -> JointMotor:
        """A copy with mechanical time constant ``tau_m`` [s], by changing ``k_m`` only (SPEC section 1)."""
        tau_m = _check_float("tau_m", tau_m, "s", BOUNDS["motor.tau_m"])
        return dataclasses.replace(self, k_m=math.sqrt(self.J_m * self.R / tau_m))


@dataclass(frozen=True)
class Friction:
    """Joint friction ``g_j = F_v q_dot_j + F_c tanh(q_dot_j / v_s)`` (SPEC section 7, the ``g`` of eq. 1).

    Units are those of the radial joint / the rotational joint.
    """

    F_v: float = 0.0  #: viscous coefficient [N s/m, N m s/rad], >= 0
    F_c: float = 0.0  #: Coulomb level [N, N m], >= 0
    v_s: float = DEFAULT_V_S  #: smoothing velocity of the Coulomb term [m/s, rad/s], > 0

    _FIELD_RULES: ClassVar[dict[str, tuple[str, str | Bound]]] = {
        "F_v": ("N s/m or N m s/rad", BOUNDS["friction.F_v"]), "F_c": ("N or N m", BOUNDS["friction.F_c"]),
        "v_s": ("m/s or rad/s", BOUNDS["friction.v_s"]),
    }  # fmt: skip

    def __post_init__(self) -> None:
        _validate_group(self)


@dataclass(frozen=True)
class Disturbance:
    """External force/torque on one joint ``d_j(t) = d0 + d1 sin(2 pi f_d t + p_d)`` (SPEC section 7)."""

    d0: float = 0.0  #: constant part [N, N m]
    d1: float = 0.0  #: amplitude of the sinusoid [N, N m]
    f_d: float = 0.0  #: frequency of the sinusoid [Hz], >= 0
    p_d: float = 0.0  #: phase of the sinusoid [rad]

    _FIELD_RULES: ClassVar[dict[str, tuple[str, str | Bound]]] = {
        "d0": ("N or N m", BOUNDS["disturbance.d0"]), "d1": ("N or N m", BOUNDS["disturbance.d1"]),
        "f_d": ("Hz", BOUNDS["disturbance.f_d"]), "p_d": ("rad", BOUNDS["disturbance.p_d"]),
    }  # fmt: skip

    def __post_init__(self) -> None:
        _validate_group(self)


@dataclass(frozen=True)
class Sensor:
    """Measurement of one joint: Gaussian noise on ``q_j`` and ``q_dot_j``, then quantization of ``q_j``.

    0 disables each term (the benchmark's noise-free measurement).
    """

    noise_q: float = 0.0  #: noise std on the position [m, rad], >= 0
    noise_q_dot: float = 0.0  #: noise std on the velocity [m/s, rad/s], >= 0
    quantization: float = 0.0  #: encoder resolution of the position [m, rad], >= 0

    _FIELD_RULES: ClassVar[dict[str, tuple[str, str | Bound]]] = {
        "noise_q": ("m or rad", BOUNDS["sensor.noise_q"]),
        "noise_q_dot": ("m/s or rad/s", BOUNDS["sensor.noise_q_dot"]),
        "quantization": ("m or rad", BOUNDS["sensor.quantization"]),
    }  # fmt: skip

    def __post_init__(self) -> None:
        _validate_group(self)


# --------------------------------------------------------------------------------------------------
# paths
# --------------------------------------------------------------------------------------------------


def _lissajous_r_range(path: Lissajous, duration: float) -> tuple[float, float]:
    """A guaranteed enclosure ``[lo, hi]`` [m] of ``r_d(t)`` for ``t`` in ``[0, duration]``.

    The path is sampled at up to 2**16 + 1 instants; between two of them ``r`` moves at most
    ``v_max dt / 2`` from the nearer sample (``|r_dot| <= |p_dot| <= v_max``), so the bound is rigorous.
    """
    n = 2**16 if duration > 0 else 0
    (lo, hi), _ = _lissajous_sampled(path, duration)
    v_max = math.hypot(path.a_x * path.w_x, path.a_y * path.w_y)
    margin = v_max * (duration / n) / 2.0 if n else 0.0
    return lo - margin, hi + margin


@functools.lru_cache(maxsize=256)
def _lissajous_sampled(path: Lissajous, duration: float) -> tuple[tuple[float, float], float]:
    """``((min r, max r), extent)`` of the path at 2**16 + 1 instants of ``[0, duration]`` (one pass for both
    checks; cached: a context is validated again at each ``replace`` and by the environments)."""
    n = 2**16 if duration > 0 else 0
    t = np.linspace(0.0, duration, n + 1)
    (x, y), _, _ = path.cartesian(t)
    r = np.hypot(x, y)
    return (float(np.min(r)), float(np.max(r))), float(max(np.ptp(x), np.ptp(y)))


@dataclass(frozen=True)
class CirclePath:
    """Circle ``x_d = x_c + radius cos(direction 2 pi t / period + phase)``, ``y_d`` with ``sin`` (SPEC 7).

    The defaults are the benchmark's circle (SPEC section 2): :meth:`trajectory` then equals
    :func:`~sosmc_gym.sim.trajectories.Circle` exactly.
    """

    kind: ClassVar[str] = "circle"
    x_c: float = 0.5  #: centre x [m]
    y_c: float = 0.0  #: centre y [m]
    radius: float = 0.25  #: radius rho [m], > 0
    period: float = 2.0  #: duration of one revolution P [s], > 0
    direction: int = 1  #: sigma: +1 counter-clockwise, -1 clockwise
    phase: float = 0.0  #: start phase p0 [rad]

    _FIELD_RULES: ClassVar[dict[str, tuple[str, str | Bound]]] = {
        "x_c": ("m", BOUNDS["path.x_c"]), "y_c": ("m", BOUNDS["path.y_c"]), "radius": ("m", BOUNDS["path.radius"]),
        "period": ("s", BOUNDS["path.period"]), "direction": ("1", "sign"), "phase": ("rad", BOUNDS["path.phase"]),
    }  # fmt: skip

    def __post_init__(self) -> None:
        _validate_group(self)

    def trajectory(self) -> Lissajous:
        """The path object, ``Lissajous(x_c, y_c, rho, rho, sigma w, sigma w, p0, p0, P)``, ``w = 2 pi / P``."""
        w = self.direction * (2.0 * math.pi / self.period)
        return Lissajous(self.x_c, self.y_c, self.radius, self.radius, w, w, self.phase, self.phase, self.period)

    def r_range(self, duration: float) -> tuple[float, float]:
        """``[min r_d, max r_d]`` over the whole circle [m] (exact: ``||c| - rho|``, ``|c| + rho``; a circle around
        the rotation axis is a valid path, its ``phi_d`` grows by ``2 pi`` per revolution); ``duration`` is unused."""
        d = math.hypot(self.x_c, self.y_c)
        return abs(d - self.radius), d + self.radius


@dataclass(frozen=True)
class FigureEightPath:
    """Figure eight of :func:`~sosmc_gym.sim.trajectories.FigureEight` (two lobes along y)."""

    kind: ClassVar[str] = "figure_eight"
    x_c: float = 0.5  #: crossing point x [m]
    y_c: float = 0.0  #: crossing point y [m]
    width: float = 0.1  #: half-width of the lobes in x [m], > 0
    height: float = 0.25  #: half-height in y [m], > 0
    period: float = 2.0  #: duration of one full figure [s], > 0

    _FIELD_RULES: ClassVar[dict[str, tuple[str, str | Bound]]] = {
        "x_c": ("m", BOUNDS["path.x_c"]), "y_c": ("m", BOUNDS["path.y_c"]), "width": ("m", BOUNDS["path.width"]),
        "height": ("m", BOUNDS["path.height"]), "period": ("s", BOUNDS["path.period"]),
    }  # fmt: skip

    def __post_init__(self) -> None:
        _validate_group(self)

    def trajectory(self) -> Lissajous:
        """The path object (exactly ``FigureEight((x_c, y_c), width, height, period)``)."""
        return FigureEight((self.x_c, self.y_c), self.width, self.height, self.period)

    def r_range(self, duration: float) -> tuple[float, float]:
        """A guaranteed enclosure of ``r_d`` over ``[0, duration]`` [m] (dense sampling plus a speed bound)."""
        return _lissajous_r_range(self.trajectory(), duration)


@dataclass(frozen=True)
class LissajousPath:
    """``x = x_c + a_x cos(w_x t + p_x)``, ``y = y_c + a_y sin(w_y t + p_y)``; ``period`` is one revolution.

    ``period`` is what the benchmark counts as one revolution (episode length, metric window); it is not
    checked against ``w_x``, ``w_y``: the figure closes after ``period`` only when both are whole multiples of
    ``2 pi / period`` (the defaults are), else the "last revolution" is the last ``period`` seconds.
    """

    kind: ClassVar[str] = "lissajous"
    x_c: float = 0.5  #: centre x [m]
    y_c: float = 0.0  #: centre y [m]
    a_x: float = 0.25  #: x amplitude [m]
    a_y: float = 0.25  #: y amplitude [m]
    w_x: float = math.pi  #: x angular frequency [rad/s]
    w_y: float = math.pi  #: y angular frequency [rad/s]
    p_x: float = 0.0  #: x phase [rad]
    p_y: float = 0.0  #: y phase [rad]
    period: float = 2.0  #: duration of one revolution [s], > 0

    _FIELD_RULES: ClassVar[dict[str, tuple[str, str | Bound]]] = {
        "x_c": ("m", BOUNDS["path.x_c"]), "y_c": ("m", BOUNDS["path.y_c"]), "a_x": ("m", BOUNDS["path.a_x"]),
        "a_y": ("m", BOUNDS["path.a_y"]), "w_x": ("rad/s", BOUNDS["path.w_x"]), "w_y": ("rad/s", BOUNDS["path.w_y"]),
        "p_x": ("rad", BOUNDS["path.p_x"]), "p_y": ("rad", BOUNDS["path.p_y"]), "period": ("s", BOUNDS["path.period"]),
    }  # fmt: skip

    def __post_init__(self) -> None:
        _validate_group(self)

    def trajectory(self) -> Lissajous:
        """The path object."""
        return Lissajous(self.x_c, self.y_c, self.a_x, self.a_y, self.w_x, self.w_y, self.p_x, self.p_y, self.period)

    def extent(self, duration: float) -> float:
        """The larger side of the path's bounding box over ``[0, duration]`` [m] (2**16 + 1 samples): 0 for a
        path that stands still (both amplitudes 0, or no frequency where the amplitude is not)."""
        return _lissajous_sampled(self.trajectory(), duration)[1]

    def r_range(self, duration: float) -> tuple[float, float]:
        """A guaranteed enclosure of ``r_d`` over ``[0, duration]`` [m] (dense sampling plus a speed bound)."""
        return _lissajous_r_range(self.trajectory(), duration)


PathSpec = CirclePath | FigureEightPath | LissajousPath

#: Path kinds: ``"path.kind"`` value -> class.
PATH_KINDS: dict[str, type[CirclePath] | type[FigureEightPath] | type[LissajousPath]] = {
    c.kind: c for c in (CirclePath, FigureEightPath, LissajousPath)
}


@dataclass(frozen=True, eq=False)
class CustomPath:
    """Any :class:`~sosmc_gym.sim.trajectories.CartesianPath` object as a context's path (kind ``"custom"``).

    For paths the three kinds above cannot express. Such a context simulates like any other, but it has no
    path features (``features()`` gives only ``path.kind = "custom"``), cannot be stored as JSON and cannot be
    the base of a :class:`ContextSpace`. Two custom paths are equal when they wrap equal path objects.
    """

    kind: ClassVar[str] = "custom"
    path: CartesianPath  #: the path object

    def __post_init__(self) -> None:
        if not isinstance(self.path, CartesianPath):
            raise TypeError(f"CustomPath needs a CartesianPath, got {type(self.path).__name__}")
        _check_float("path.period", self.path.period, "s", BOUNDS["path.period"])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, CustomPath) and self.path == other.path

    def __hash__(self) -> int:  # equal wrapped paths hash alike (an unhashable path: one bucket)
        try:
            return hash(("custom", self.path))
        except TypeError:
            return hash("custom")

    @property
    def period(self) -> float:
        """Duration of one revolution of the wrapped path [s]."""
        return float(self.path.period)

    def trajectory(self) -> CartesianPath:
        """The wrapped path object."""
        return self.path

    def r_range(self, duration: float) -> tuple[float, float]:
        """``[min r_d, max r_d]`` over ``[0, duration]`` [m] from 2**16 + 1 samples, widened by the largest
        sampled speed times half the sample spacing (an estimate: a custom path gives no speed bound)."""
        n = 2**16 if duration > 0 else 0
        t = np.linspace(0.0, duration, n + 1)
        with np.errstate(all="ignore"):  # a path that overflows is refused below, not warned about
            out = self.path.cartesian(t)
        name = type(self.path).__name__
        try:
            parts = [np.asarray(a, dtype=np.float64) for a in out]
        except (TypeError, ValueError):
            parts = []
        if len(parts) != 3 or any(a.shape != (2, n + 1) for a in parts):
            got = [getattr(np.asarray(a, dtype=object), "shape", ()) for a in out] if isinstance(out, tuple) else out
            raise SosmcError(
                f"custom path {name}: cartesian(t) must return (p, p_dot, p_ddot), each an array of shape "
                f"(2,) + t.shape = (2, {n + 1}) for t of shape ({n + 1},), got {_short(got)}"
            )
        if not all(np.all(np.isfinite(a)) for a in parts):
            raise SosmcError(f"custom path {name}: cartesian(t) is not finite on [0, {duration:g}] s")
        (x, y), (xd, yd), _ = parts
        with np.errstate(over="ignore"):
            r = np.hypot(x, y)
            margin = float(np.max(np.hypot(xd, yd))) * (duration / n) / 2.0 if n else 0.0
        return float(np.min(r)) - margin, float(np.max(r)) + margin


def _short(value: Any, n: int = 120) -> str:
    """``repr(value)`` cut to ``n`` characters (for messages)."""
    text = _show(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _flipped(path: Lissajous) -> Lissajous:
    """The same path with exact sign flips (``sin`` is odd, ``cos`` even: the samples are equal bit for bit):
    ``(a_y, w_y, p_y) -> -(a_y, w_y, p_y)`` if ``a_y < 0``, then ``(w_x, p_x) -> -(w_x, p_x)`` if that makes
    ``w_x == w_y``. A clockwise circle written ``Lissajous(a_y=-0.25)`` becomes ``CirclePath(direction=-1)``'s."""
    a_y, w_y, p_y, w_x, p_x = path.a_y, path.w_y, path.p_y, path.w_x, path.p_x
    if a_y < 0:  # 0.0 - x is -x exactly, and 0.0 (not -0.0) for x = 0
        a_y, w_y, p_y = 0.0 - a_y, 0.0 - w_y, 0.0 - p_y
    if w_x != w_y and w_x == -w_y:
        w_x, p_x = 0.0 - w_x, 0.0 - p_x
    return dataclasses.replace(path, a_y=a_y, w_y=w_y, p_y=p_y, w_x=w_x, p_x=p_x)


def _spec_of(path: Lissajous) -> PathSpec | None:
    """The circle or figure-eight kind whose ``trajectory()`` equals ``path`` exactly, else None."""
    w_sign = 1 if path.w_x >= 0 else -1
    candidates: list[Callable[[], PathSpec]] = [
        lambda: CirclePath(path.x_c, path.y_c, path.a_x, path.period, w_sign, path.p_x),
        lambda: FigureEightPath(path.x_c, path.y_c, path.a_x, path.a_y, path.period),
    ]
    for make in candidates:
        try:
            spec = make()
        except (SosmcError, TypeError):
            continue
        if spec.trajectory() == path:
            return spec
    return None


def path_spec(path: CartesianPath) -> PathSpec | CustomPath:
    """The context path of a path object: the circle, figure-eight or Lissajous kind whose
    ``trajectory()`` equals ``path`` exactly (so the reference table is the same bit for bit), else a
    :class:`CustomPath`.

    A Lissajous that is a circle or a figure eight up to exact sign flips (``Lissajous(a_y=-0.25)``: the
    clockwise circle) is that kind (``CirclePath(direction=-1)``): its reference table is the same bit for bit.
    """
    if isinstance(path, Lissajous):
        for obj in (path, _flipped(path)):
            spec = _spec_of(obj)
            if spec is not None:
                return spec
        try:
            return LissajousPath(path.x_c, path.y_c, path.a_x, path.a_y, path.w_x, path.w_y, path.p_x, path.p_y,
                                 path.period)  # fmt: skip
        except (SosmcError, TypeError):
            pass
    return CustomPath(path)


def canonical_path(path: PathSpec | CustomPath) -> PathSpec | CustomPath:
    """The one form of all paths equal to ``path`` bit for bit: a Lissajous (or custom Lissajous) that is a circle
    or a figure eight becomes that kind, other Lissajous paths get the sign flips of :func:`path_spec`.

    Context equality and :meth:`ContextSpace.contains` compare paths in this form, so that
    ``LissajousPath(a_y=-0.25)`` equals ``CirclePath(direction=-1)``.
    """
    traj = path.trajectory()
    if isinstance(path, CirclePath) or not isinstance(traj, Lissajous):
        return path
    spec = path_spec(_flipped(traj))
    return path if isinstance(spec, CustomPath) else spec


# --------------------------------------------------------------------------------------------------
# the context
# --------------------------------------------------------------------------------------------------

JOINTS = ("r", "phi")
_GROUPS: dict[str, type] = {
    "motor_r": JointMotor, "motor_phi": JointMotor, "friction_r": Friction, "friction_phi": Friction,
    "disturbance_r": Disturbance, "disturbance_phi": Disturbance, "sensor_r": Sensor, "sensor_phi": Sensor,
}  # fmt: skip
#: vector fields -> (component names, units, rule)
_VECTORS: dict[str, tuple[tuple[str, ...], tuple[str, ...], Bound | tuple[Bound, ...]]] = {
    "u_max": (JOINTS, ("N", "N m"), BOUNDS["u_max"]),
    "dq0": (JOINTS, ("m", "rad"), (BOUNDS["dq0.r"], BOUNDS["dq0.phi"])),
    "q_dot0": (JOINTS, ("m/s", "rad/s"), BOUNDS["q_dot0"]),
    "theta_hat0": (("theta1", "theta2", "theta3"), ("kg", "kg m", "kg m^2"), BOUNDS["theta_hat0"]),
}
_SCALARS: dict[str, tuple[str, Bound]] = {
    "theta1": ("kg", BOUNDS["theta1"]), "theta2": ("kg m", BOUNDS["theta2"]), "theta3": ("kg m^2", BOUNDS["theta3"]),
    "payload": ("kg", BOUNDS["payload"]), "Ts": ("s", BOUNDS["Ts"]),
    "n_revolutions": ("revolutions", BOUNDS["n_revolutions"]),
}  # fmt: skip


@dataclass(frozen=True)
class Context:
    r"""One complete task of the RT-robot benchmark; the defaults are today's benchmark bit for bit.

    Parameters
    ----------
    theta1, theta2, theta3 : float
        Inertial parameters of eq. 4 [kg, kg m, kg m^2] (Table 2: 15.51, 5.00, 8.85); ``theta1, theta3 > 0``.
    payload : float
        Point mass at the end effector [kg], >= 0: it adds to ``theta1`` only (its kinetic energy
        ``m (r_dot^2 + r^2 phi_dot^2) / 2`` has the structure of the ``theta1`` terms), as the
        ``payload`` scenario does. :attr:`theta1_total` is what the plant sees.
    motor_r, motor_phi : JointMotor
        One motor per joint (Table 2; ``i = 0.05 m`` and ``0.04``).
    friction_r, friction_phi : Friction
        ``g_j = F_v q_dot_j + F_c tanh(q_dot_j / v_s)``; default none.
    disturbance_r, disturbance_phi : Disturbance
        ``d_j(t) = d0 + d1 sin(2 pi f_d t + p_d)``; default none.
    sensor_r, sensor_phi : Sensor
        Noise std and quantization of the measurement; default noise-free.
    delay : int
        Measurement delay [samples], ``0 <= delay < n_steps``: at sample k the controller receives the
        measurement of sample ``max(k - delay, 0)``.
    u_max : tuple of float, shape (2,)
        Actuator limit ``(F_max, T_max)`` [N, N m], > 0; default ``(250, 1000)`` as the env has it.
    Ts : float
        Sample time [s], > 0 (0.01).
    dq0 : tuple of float, shape (2,)
        Initial offset ``q(0) - q_d(0)`` [m, rad]; ``r(0)`` must stay > :data:`R_MIN`.
    q_dot0 : tuple of float, shape (2,)
        Initial velocity ``q_dot(0)`` [m/s, rad/s].
    theta_hat0 : tuple of float, shape (3,)
        The controllers' initial estimate [kg, kg m, kg m^2]; default ``THETA_HAT_NOMINAL`` (alpha = 1).
        :meth:`from_alpha` / :meth:`with_alpha` set ``alpha * THETA_HAT_NOMINAL``.
    path : CirclePath, FigureEightPath or LissajousPath
        The desired path (default: the benchmark circle).
    n_revolutions : float
        Episode length in revolutions of the path, > 0 (2).

    Notes
    -----
    Validated on construction (each message names the feature, the value and the valid range):
    every float feature in its physical range (:data:`BOUNDS`, docs/contexts.md's feature table); at least
    :data:`MIN_SAMPLES_PER_REVOLUTION` samples per revolution and per oscillation of a Lissajous coordinate;
    the episode has ``1 <= n_steps <= MAX_EPISODE_STEPS`` samples; a path spans at least
    :data:`MIN_PATH_SIZE` and keeps ``R_MIN < r_d <= R_MAX`` over the episode; the inertia
    ``theta1_total r^2 - 2 theta2 r + theta3 > 0`` over the path's range of ``r`` and at ``r(0)`` (a
    quadratic in ``r``: its minimum over the range is checked exactly, the range itself is exact
    for a circle and a rigorous enclosure for the other paths); ``delay < n_steps``.
    """

    theta1: float = 15.51  #: effective radial mass [kg]
    theta2: float = 5.00  #: first mass moment of the arm [kg m]
    theta3: float = 8.85  #: effective rotational inertia [kg m^2]
    payload: float = 0.0  #: point payload at the end effector, added to theta1 [kg]
    motor_r: JointMotor = field(default_factory=lambda: JointMotor(i=_MP.i_r))  #: radial motor
    motor_phi: JointMotor = field(default_factory=lambda: JointMotor(i=_MP.i_phi))  #: rotational motor
    friction_r: Friction = field(default_factory=Friction)  #: radial joint friction
    friction_phi: Friction = field(default_factory=Friction)  #: rotational joint friction
    disturbance_r: Disturbance = field(default_factory=Disturbance)  #: force on the radial joint
    disturbance_phi: Disturbance = field(default_factory=Disturbance)  #: torque on the rotational joint
    sensor_r: Sensor = field(default_factory=Sensor)  #: measurement of r
    sensor_phi: Sensor = field(default_factory=Sensor)  #: measurement of phi
    delay: int = 0  #: measurement delay [samples]
    u_max: tuple[float, float] = DEFAULT_U_MAX  #: actuator limit [N, N m]
    Ts: float = 0.01  #: sample time [s]
    dq0: tuple[float, float] = (0.0, 0.0)  #: initial offset q(0) - q_d(0) [m, rad]
    q_dot0: tuple[float, float] = (0.0, 0.0)  #: initial velocity [m/s, rad/s]
    theta_hat0: tuple[float, float, float] = THETA_HAT_NOMINAL  #: initial estimate [kg, kg m, kg m^2]
    path: PathSpec | CustomPath = field(default_factory=CirclePath)  #: desired path
    n_revolutions: float = 2.0  #: episode length [revolutions]

    def __post_init__(self) -> None:
        for name, (unit, rule) in _SCALARS.items():
            object.__setattr__(self, name, _check_float(name, getattr(self, name), unit, rule))
        for name, cls in _GROUPS.items():
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        if not isinstance(self.path, (*PATH_KINDS.values(), CustomPath)):
            names = [c.__name__ for c in (*PATH_KINDS.values(), CustomPath)]
            raise TypeError(f"path must be one of {names}, got {type(self.path).__name__}")
        for name, (parts, units, rule) in _VECTORS.items():
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
                raise TypeError(f"{name} must be a sequence of {len(parts)} numbers, got {name}={_short(value)}")
            if len(value) != len(parts):
                raise SosmcError(
                    f"{name} must have {len(parts)} entries ({', '.join(parts)}), got {name}={_short(value)}"
                )
            rules = rule if isinstance(rule, tuple) and not isinstance(rule, Bound) else (rule,) * len(parts)
            vals = tuple(_check_float(f"{name}.{p}", v, u, b)
                         for p, v, u, b in zip(parts, value, units, rules, strict=True))  # fmt: skip
            object.__setattr__(self, name, vals)
        object.__setattr__(self, "delay", _check_int_feature("delay", self.delay, "measurement delay in samples"))
        self._check_sampling()
        self._check_episode()
        self._check_workspace()
        if not 0 <= self.delay < self.n_steps:
            raise SosmcError(
                f"delay must be in 0..{self.n_steps - 1} samples (shorter than the episode of n_steps="
                f"{self.n_steps} samples), got delay={self.delay}"
            )

    # ---- validation parts ----------------------------------------------------------------------

    def _check_sampling(self) -> None:
        """At least :data:`MIN_SAMPLES_PER_REVOLUTION` samples per revolution, and per oscillation of each
        coordinate of a Lissajous or figure-eight path (a figure eight's x runs at twice its frequency)."""
        n_min = MIN_SAMPLES_PER_REVOLUTION
        period = self.path.period
        spr = period / self.Ts
        if not spr >= n_min:
            raise SosmcError(
                f"Ts={self.Ts!r} s gives {spr:.6g} samples per revolution of the path (path.period={period!r} s): "
                f"a task needs at least {n_min}, Ts <= path.period / {n_min} = {period / n_min:.6g} s"
            )
        if isinstance(self.path, LissajousPath):
            w_max = 2.0 * math.pi / (n_min * self.Ts)
            for name in ("w_x", "w_y"):
                w = getattr(self.path, name)
                if not abs(w) <= w_max:
                    raise SosmcError(
                        f"path.{name}={w!r} rad/s is sampled fewer than {n_min} times per oscillation at "
                        f"Ts={self.Ts!r} s: |path.{name}| must be <= 2 pi / ({n_min} Ts) = {w_max:.6g} rad/s"
                    )
        elif isinstance(self.path, FigureEightPath) and not spr >= 2 * n_min:
            raise SosmcError(
                f"path.period={period!r} s of a figure eight gives {spr / 2:.6g} samples per oscillation of x (twice "
                f"the path's frequency) at Ts={self.Ts!r} s: it needs path.period >= {2 * n_min} Ts = "
                f"{2 * n_min * self.Ts:.6g} s"
            )

    def _check_episode(self) -> None:
        what = f"n_revolutions={self.n_revolutions} of a path of period {self.path.period} s at Ts={self.Ts} s"
        check_episode_steps(self.n_revolutions * self.path.period / self.Ts, what)
        if self.n_steps < 1:
            raise SosmcError(f"the episode must have at least one sample: {what} gives n_steps={self.n_steps}")

    def _check_workspace(self) -> None:
        duration = self.n_steps * self.Ts
        if isinstance(self.path, LissajousPath):
            size = self.path.extent(duration)
            if not size >= MIN_PATH_SIZE:
                raise SosmcError(
                    f"the path is a point: it spans {size:.6g} m over the episode for {_path_text(self.path)}; "
                    f"a path must span at least {MIN_PATH_SIZE} m (its amplitudes a_x, a_y with a nonzero frequency)"
                )
        lo, hi = self.path.r_range(duration)
        if not hi <= R_MAX:
            raise SosmcError(
                f"the path leaves the workspace: r_d reaches {hi:.6g} m for {_path_text(self.path)}; "
                f"the path must keep r_d <= R_MAX = {R_MAX:g} m"
            )
        if not lo > R_MIN:
            raise SosmcError(
                f"the path leaves the workspace: r_d reaches {lo:.6g} m for {_path_text(self.path)}; "
                f"the path must keep r_d > {R_MIN} m (the polar reference is singular on the axis)"
            )
        r0 = float(self.path.trajectory().polar(0.0)[0][0]) + self.dq0[0]
        if not r0 <= R_MAX:
            raise SosmcError(
                f"dq0.r={self.dq0[0]!r} m puts the initial radius at r(0)={r0:.6g} m; it must be <= {R_MAX:g} m"
            )
        if not r0 > R_MIN:
            raise SosmcError(
                f"dq0.r={self.dq0[0]!r} m puts the initial radius at r(0)={r0:.6g} m; it must be > {R_MIN} m"
            )
        lo, hi = min(lo, r0), max(hi, r0)
        th1 = self.theta1_total
        r_star = min(max(self.theta2 / th1, lo), hi)  # minimiser of the convex quadratic over [lo, hi]
        inertia = th1 * r_star**2 - 2.0 * self.theta2 * r_star + self.theta3
        if not inertia > 0:
            raise SosmcError(
                f"non-physical inertia: theta1 r^2 - 2 theta2 r + theta3 = {inertia:.6g} kg m^2 at r={r_star:.6g} m "
                f"must be > 0 over the path's range r in [{lo:.6g}, {hi:.6g}] m, got theta1={self.theta1!r} kg "
                f"(+ payload={self.payload!r} kg), theta2={self.theta2!r} kg m, theta3={self.theta3!r} kg m^2"
            )

    # ---- equality: paths in their canonical form ---------------------------------------------------

    def _key(self) -> tuple[Any, ...]:
        return tuple(canonical_path(self.path) if f.name == "path" else getattr(self, f.name) for f in fields(self))

    def __eq__(self, other: object) -> bool:
        """Equal features, the paths compared by :func:`canonical_path` (equal reference tables bit for bit):
        ``LissajousPath(a_y=-0.25)`` is the clockwise ``CirclePath(direction=-1)``."""
        if not isinstance(other, Context):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def check_scored(self) -> None:
        """Raise :class:`SosmcError` unless this task can be ranked (:data:`MIN_SCORED_REVOLUTIONS` or more).

        The metric is the last full revolution (SPEC section 7); an episode shorter than one revolution has
        none, and its metric window would hold the start transient. The constructor takes such episodes (smoke
        tests, short rollouts); :func:`read_context_file` (every ``--context`` command) calls this.
        """
        if not self.n_revolutions >= MIN_SCORED_REVOLUTIONS:
            raise SosmcError(
                f"n_revolutions={self.n_revolutions!r} is shorter than one revolution: the metric is the last full "
                f"revolution, which this episode does not have; a task to rank needs n_revolutions >= "
                f"{MIN_SCORED_REVOLUTIONS:g}"
            )

    # ---- derived quantities ----------------------------------------------------------------------

    @property
    def theta1_total(self) -> float:
        """``theta1 + payload`` [kg]: the radial mass the plant sees."""
        return self.theta1 + self.payload

    @property
    def theta(self) -> np.ndarray:
        """``[theta1 + payload, theta2, theta3]`` [kg, kg m, kg m^2]."""
        return np.array([self.theta1_total, self.theta2, self.theta3])

    @property
    def steps_per_revolution(self) -> float:
        """Samples per revolution of the path, ``period / Ts`` (not necessarily a whole number)."""
        return self.path.period / self.Ts

    @property
    def n_steps(self) -> int:
        """Samples in the episode: ``round(n_revolutions * round(period / Ts))`` when ``Ts`` divides the
        period (as :class:`~sosmc_gym.RTRobotEnv` computes it), else ``round(n_revolutions * period / Ts)``."""
        period = self.path.period
        k = round(period / self.Ts)
        if abs(k * self.Ts - period) <= 1e-9 * period:
            return round(self.n_revolutions * k)
        return round(self.n_revolutions * period / self.Ts)

    @property
    def noise_std(self) -> tuple[float, float, float, float]:
        """Noise std on ``(r, phi, r_dot, phi_dot)`` [m, rad, m/s, rad/s], the env's ``noise_std`` order."""
        r, p = self.sensor_r, self.sensor_phi
        return (r.noise_q, p.noise_q, r.noise_q_dot, p.noise_q_dot)

    @property
    def quantization(self) -> tuple[float, float]:
        """Encoder resolution of ``(r, phi)`` [m, rad], the env's ``quantization`` order."""
        return (self.sensor_r.quantization, self.sensor_phi.quantization)

    @property
    def alpha(self) -> float | None:
        """The scale ``alpha`` if ``theta_hat0 == alpha * THETA_HAT_NOMINAL`` (to :data:`DERIVED_RTOL`), else None."""
        a = self.theta_hat0[0] / THETA_HAT_NOMINAL[0]
        pairs = zip(self.theta_hat0, THETA_HAT_NOMINAL, strict=True)
        ok = all(math.isclose(t, a * n, rel_tol=DERIVED_RTOL) for t, n in pairs)
        return a if ok else None

    def trajectory(self) -> CartesianPath:
        """The desired path as a :class:`~sosmc_gym.sim.trajectories.CartesianPath`."""
        return self.path.trajectory()

    def to_plant_params(self, rigid: bool = False) -> PlantParams:
        """The plant as today's :class:`~sosmc_gym.sim.params.PlantParams` (``theta1 + payload``).

        Raises :class:`SosmcError` if the two motors differ in ``R``, ``L``, ``k_m`` or ``J_m`` (PlantParams
        has one motor type for both joints); friction, disturbance, sensor, delay, offsets and the path are
        not plant parameters and are not part of the result.
        """
        a, b = self.motor_r, self.motor_phi
        diff = [n for n in ("R", "L", "k_m", "J_m") if getattr(a, n) != getattr(b, n)]
        if diff:
            raise SosmcError(
                "PlantParams has one motor type for both joints, but the motors differ in "
                + ", ".join(f"{n} (motor_r.{n}={getattr(a, n)!r}, motor_phi.{n}={getattr(b, n)!r})" for n in diff)
            )
        motor = MotorParams(k_m=a.k_m, R=a.R, L=a.L, J_m=a.J_m, i_r=a.i, i_phi=b.i)
        return PlantParams(theta1=self.theta1_total, theta2=self.theta2, theta3=self.theta3, motor=motor, rigid=rigid)

    def plant_vector(self, rigid: bool = False) -> np.ndarray:
        """The kernels' plant vector (``P_*`` offsets of :mod:`sosmc_gym.sim.params`), shape (N_PLANT_PARAMS,).

        ``theta1 + payload``, both motors, friction and disturbance. With equal motors, no friction and no
        disturbance it equals ``self.to_plant_params(rigid).as_array()`` exactly.
        """
        p = np.zeros(N_PLANT_PARAMS)
        mr, mp = self.motor_r, self.motor_phi
        p[P_THETA1], p[P_THETA2], p[P_THETA3] = self.theta1_total, self.theta2, self.theta3
        p[P_K_M], p[P_R], p[P_L], p[P_I_R], p[P_I_PHI] = mr.k_m, mr.R, mr.L, mr.i, mp.i
        p[P_RIGID] = 1.0 if check_rigid(rigid) else 0.0
        p[P_K_M_PHI], p[P_R_PHI], p[P_L_PHI] = mp.k_m, mp.R, mp.L
        joints = ((self.friction_r, self.disturbance_r), (self.friction_phi, self.disturbance_phi))
        for j, (fr, di) in enumerate(joints):
            p[P_F_V + j], p[P_F_C + j], p[P_V_S + j] = fr.F_v, fr.F_c, fr.v_s
            p[P_D0 + j], p[P_D1 + j], p[P_F_D + j], p[P_P_D + j] = di.d0, di.d1, di.f_d, di.p_d
        return p

    @property
    def window_steps(self) -> int:
        """Samples of the metric window, the last full revolution (SPEC section 7): ``period / Ts`` when ``Ts``
        divides the period, else ``floor(period / Ts)``; at most :attr:`n_steps`."""
        period = self.path.period
        k = round(period / self.Ts)
        if not abs(k * self.Ts - period) <= 1e-9 * period:
            k = math.floor(period / self.Ts)
        return max(1, min(k, self.n_steps))

    @classmethod
    def from_plant_params(cls, plant: PlantParams, **features: Any) -> Context:
        """``Context()`` with the plant of ``plant`` (its ``rigid`` flag is not a context feature) and
        ``features`` replaced."""
        if not isinstance(plant, PlantParams):
            raise TypeError(f"plant must be a PlantParams, got {type(plant).__name__}")
        m = plant.motor
        ctx = cls(
            theta1=plant.theta1, theta2=plant.theta2, theta3=plant.theta3,
            motor_r=JointMotor(i=m.i_r, R=m.R, L=m.L, k_m=m.k_m, J_m=m.J_m),
            motor_phi=JointMotor(i=m.i_phi, R=m.R, L=m.L, k_m=m.k_m, J_m=m.J_m),
        )  # fmt: skip
        return ctx.replace(**features) if features else ctx

    @classmethod
    def from_env_kwargs(
        cls,
        plant: PlantParams | None = None,
        trajectory: CartesianPath | str | None = None,
        n_revolutions: float | None = None,
        Ts: float | None = None,
        u_max: Any = None,
        noise_std: Any = None,
        quantization: Any = None,
    ) -> Context:
        """The context of the environments' older keywords (None: the default), e.g. ``RTRobotEnv(plant=...)``.

        ``trajectory`` is a name of :data:`~sosmc_gym.sim.trajectories.TRAJECTORIES` or a path object
        (:func:`path_spec`); ``noise_std`` is ``(r, phi, r_dot, phi_dot)`` and ``quantization`` ``(r, phi)``.
        """
        from .params import check_u_max
        from .trajectories import make_trajectory

        ctx = cls() if plant is None else cls.from_plant_params(plant)
        kw: dict[str, Any] = {}
        if trajectory is not None:
            obj = make_trajectory(trajectory) if isinstance(trajectory, str) else trajectory
            if not isinstance(obj, CartesianPath):
                raise SosmcError(f"trajectory must be a CartesianPath or a name, got {type(trajectory).__name__}")
            kw["path"] = path_spec(obj)
        if n_revolutions is not None:
            kw["n_revolutions"] = n_revolutions
        if Ts is not None:
            kw["Ts"] = Ts
        if u_max is not None:
            kw["u_max"] = check_u_max(u_max)
        if noise_std is not None:
            ns = _numbers("noise_std", noise_std, 4, "m, rad, m/s, rad/s")
            kw["sensor_r"] = dataclasses.replace(ctx.sensor_r, noise_q=ns[0], noise_q_dot=ns[2])
            kw["sensor_phi"] = dataclasses.replace(ctx.sensor_phi, noise_q=ns[1], noise_q_dot=ns[3])
        if quantization is not None:
            qz = _numbers("quantization", quantization, 2, "m, rad")
            kw["sensor_r"] = dataclasses.replace(kw.get("sensor_r", ctx.sensor_r), quantization=qz[0])
            kw["sensor_phi"] = dataclasses.replace(kw.get("sensor_phi", ctx.sensor_phi), quantization=qz[1])
        return dataclasses.replace(ctx, **kw) if kw else ctx

    # ---- alpha shortcut --------------------------------------------------------------------------

    @classmethod
    def from_alpha(cls, alpha: float, **features: Any) -> Context:
        """``Context()`` with ``theta_hat0 = alpha * THETA_HAT_NOMINAL`` (alpha > 0 [1]) and ``features`` replaced."""
        return cls().replace(alpha=alpha, **features)

    def with_alpha(self, alpha: float) -> Context:
        """A copy with ``theta_hat0 = alpha * THETA_HAT_NOMINAL``, alpha > 0 [1]."""
        return self.replace(alpha=alpha)

    # ---- flat features ---------------------------------------------------------------------------

    def features(self) -> dict[str, float | int | str]:
        """Every feature of this context by dotted name, in field order (``"path.kind"`` included)."""
        out: dict[str, float | int | str] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _GROUPS:
                out.update({f"{f.name}.{g.name}": getattr(value, g.name) for g in fields(value)})
            elif f.name in _VECTORS:
                out.update({f"{f.name}.{p}": v for p, v in zip(_VECTORS[f.name][0], value, strict=True)})
            elif f.name == "path":
                out["path.kind"] = value.kind
                if not isinstance(value, CustomPath):  # a custom path has no features of its own
                    out.update({f"path.{g.name}": getattr(value, g.name) for g in fields(value)})
            else:
                out[f.name] = value
        return out

    def replace(self, **features: Any) -> Context:
        """A copy with the given flat features (dotted names, :data:`FEATURES`, :data:`DERIVED_FEATURES`).

        ``"path.kind"`` switches the path to the default path of that kind before the other ``path.*``
        features apply. Derived features apply after the stored ones (``motor_r.tau_e`` uses the new
        ``motor_r.R``); a derived feature and the stored one it sets (``alpha`` and ``theta_hat0.*``,
        ``tau_e`` and ``L``, ``tau_m`` and ``k_m`` of one motor) cannot be given together.

        Raises
        ------
        SosmcError
            For an unknown name (the valid ones are listed), a conflict, or an invalid value (the message
            names the feature, the value and the valid range).
        TypeError
            For a value of the wrong type.
        """
        kind = features.get("path.kind", self.path.kind)
        if "path.kind" in features and kind not in PATH_KINDS:
            raise SosmcError(f"path.kind must be one of {sorted(PATH_KINDS)}, got path.kind={kind!r}")
        valid = feature_names(kind) if kind in PATH_KINDS else tuple(self.features())
        features = _expand_joint_names(features, valid)
        unknown = [n for n in features if n not in valid and n not in DERIVED_FEATURES]
        if unknown:
            raise SosmcError(_unknown_message(unknown, valid, kind))
        derived = {n: v for n, v in features.items() if n in DERIVED_FEATURES}
        for n in derived:
            clash = [p for p in features if DERIVED_FEATURES[n].sets(p)]
            if clash:
                raise SosmcError(f"{n} and {', '.join(clash)} cannot be given together: {n} sets them")
        updates: dict[str, Any] = {}
        path = self.path if kind == self.path.kind else PATH_KINDS[kind]()
        for name, value in features.items():
            if name in derived or name == "path.kind":
                continue
            head, _, tail = name.partition(".")
            if head == "path":
                path = _replace_group(path, name, tail, value)
            elif head in _GROUPS:
                updates[head] = _replace_group(updates.get(head, getattr(self, head)), name, tail, value)
            elif head in _VECTORS:
                vec = list(updates.get(head, getattr(self, head)))
                vec[_VECTORS[head][0].index(tail)] = value
                updates[head] = tuple(vec)
            else:
                updates[name] = value
        updates["path"] = path
        ctx = dataclasses.replace(self, **updates)
        if derived:
            ctx = dataclasses.replace(ctx, **_apply_derived(ctx, derived))
        return ctx

    def with_features(self, features: Mapping[str, Any]) -> Context:
        """:meth:`replace` with a mapping (for names that are not identifiers)."""
        if not isinstance(features, Mapping):
            raise TypeError(f"features must be a mapping of feature name to value, got {type(features).__name__}")
        return self.replace(**dict(features))

    # ---- JSON --------------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, float | int | str]:
        """``{"context_version": CONTEXT_VERSION, **features()}``: flat, JSON-ready, exact for floats.

        Raises :class:`SosmcError` for a :class:`CustomPath` (a path object has no JSON form).
        """
        if isinstance(self.path, CustomPath):
            raise SosmcError(
                f"a context with a custom path ({type(self.path.path).__name__}) cannot be stored as JSON: "
                f"use a path of kind {sorted(PATH_KINDS)}"
            )
        return {"context_version": CONTEXT_VERSION, **self.features()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Context:
        """The context of :meth:`to_dict`; every feature of the path kind must be present, nothing else.

        Raises :class:`SosmcError` for another ``context_version``, a missing or an unknown key, or an
        invalid value; TypeError for a value of the wrong type.
        """
        if not isinstance(d, Mapping):
            raise TypeError(f"a context dict must be a mapping, got {type(d).__name__}")
        if "context_version" not in d:
            raise SosmcError("a context dict needs a 'context_version' key")
        version = d["context_version"]
        if type(version) is not int or version != CONTEXT_VERSION:  # an identifier: not true, not 1.0
            raise SosmcError(
                f"context_version {_short(version)} is not supported "
                f"(this is version {CONTEXT_VERSION}, the JSON integer)"
            )
        kind = d.get("path.kind")
        if kind not in PATH_KINDS:
            raise SosmcError(f"path.kind must be one of {sorted(PATH_KINDS)}, got path.kind={kind!r}")
        rest = {k: v for k, v in d.items() if k != "context_version"}
        valid = feature_names(kind)
        unknown = [k for k in rest if k not in valid]
        if unknown:
            raise SosmcError(_unknown_message(unknown, valid, kind))
        missing = [k for k in valid if k not in rest]
        if missing:
            raise SosmcError(f"a context dict misses the features {missing}")
        return cls().replace(**rest)

    def to_json(self, indent: int | None = None) -> str:
        """:meth:`to_dict` as JSON (floats by ``repr``: they round-trip exactly)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> Context:
        """The context of :meth:`to_json`."""
        return cls.from_dict(_loads(text, "context"))


def _numbers(name: str, value: Any, n: int, unit: str) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats >= 0 (noise std, quantization), errors naming ``name``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise TypeError(f"{name} must be {n} numbers [{unit}], got {name}={_short(value)}")
    if len(value) != n:
        raise SosmcError(f"{name} must be {n} values >= 0 [{unit}], got {name}={_short(value)}")
    return tuple(_check_float(f"{name}[{j}]", v, unit, "nonneg") for j, v in enumerate(value))


#: Largest context file :func:`read_context_file` reads [bytes] (a context's JSON is about 2 kB).
MAX_CONTEXT_FILE_BYTES = 1_000_000


def read_context_file(path: str | os.PathLike[str]) -> Context:
    """The :class:`Context` in a JSON file (the ``--context FILE.json`` of every command).

    The file is the user's: it is parsed as JSON only (:meth:`Context.from_json`: every feature of its path
    kind and ``context_version``, nothing else), never executed or unpickled, and read up to
    :data:`MAX_CONTEXT_FILE_BYTES` bytes. Its task must be one to rank (:meth:`Context.check_scored`: at
    least one revolution).

    Raises
    ------
    SosmcError
        One line naming the file and the problem: missing, not a regular file, unreadable, too large, not
        UTF-8, not JSON, not a valid context (the feature, the value and the valid range) or shorter than one
        revolution.
    """
    p = Path(path)
    where = f"context file {str(p)!r}"
    if not p.is_file():
        raise SosmcError(f"{where}: {'no such file' if not p.exists() else 'not a regular file'}")
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_CONTEXT_FILE_BYTES + 1)
    except OSError as exc:
        raise SosmcError(f"{where}: cannot read it ({exc.strerror or type(exc).__name__})") from None
    if len(data) > MAX_CONTEXT_FILE_BYTES:
        raise SosmcError(f"{where} is larger than {MAX_CONTEXT_FILE_BYTES} bytes: not a context file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SosmcError(f"{where} is not UTF-8 text (a context file is the JSON of Context.to_json)") from None
    try:
        ctx = Context.from_json(text)
        ctx.check_scored()
    except (SosmcError, TypeError) as exc:
        raise SosmcError(f"{where}: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise SosmcError(f"{where}: JSON nested too deeply") from None
    return ctx


def _path_text(path: PathSpec | CustomPath) -> str:
    if isinstance(path, CustomPath):
        return f"path.kind='custom' ({type(path.path).__name__}, period {path.period} s)"
    items = [f"path.kind={path.kind!r}"] + [f"path.{f.name}={getattr(path, f.name)!r}" for f in fields(path)]
    return ", ".join(items)


def _loads(text: str, what: str) -> Any:
    if not isinstance(text, (str, bytes, bytearray)):
        raise TypeError(f"{what} JSON must be a str, got {type(text).__name__}")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SosmcError(f"not a valid {what} JSON document: {e}") from e
    except RecursionError:
        raise SosmcError(f"not a valid {what} JSON document: nested too deeply") from None
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise SosmcError(f"not a valid {what} JSON document: {e}") from None


def _replace_group(obj: Any, feature: str, field_name: str, value: Any) -> Any:
    """``dataclasses.replace(obj, field=value)`` with errors naming the dotted feature."""
    try:
        return dataclasses.replace(obj, **{field_name: value})
    except SosmcError as e:
        raise SosmcError(f"{feature}={_show(value)} is invalid: {e}") from e
    except TypeError as e:
        raise TypeError(f"{feature}={_show(value)} is invalid: {e}") from e


#: Both-joint groups: ``"<group>.X"`` (``"motor.tau_e"``, ``"friction.F_v"``) in :meth:`Context.replace` sets
#: ``<group>_r.X`` and ``<group>_phi.X`` to the same value (the atlas's axes use the same names).
JOINT_GROUPS = ("motor", "friction", "disturbance", "sensor")


def _joint_names(valid: Sequence[str]) -> dict[str, tuple[str, str]]:
    """Both-joint name -> the two per-joint names it sets (stored or derived features)."""
    out: dict[str, tuple[str, str]] = {}
    for n in (*valid, *DERIVED_FEATURES):
        head, _, tail = n.partition(".")
        for g in JOINT_GROUPS:
            if head == f"{g}_r":
                pair = (n, f"{g}_phi.{tail}")
                if pair[1] in valid or pair[1] in DERIVED_FEATURES:
                    out[f"{g}.{tail}"] = pair
    return out


def _expand_joint_names(features: Mapping[str, Any], valid: Sequence[str]) -> dict[str, Any]:
    """``features`` with each both-joint name (``"motor.tau_e"``) replaced by its two per-joint names."""
    joint = _joint_names(valid)
    out: dict[str, Any] = {}
    for name, value in features.items():
        if name not in joint:
            out[name] = value
            continue
        for t in joint[name]:
            if t in features:
                raise SosmcError(f"{name} and {t} cannot be given together: {name} sets {' and '.join(joint[name])}")
            out[t] = value
    return out


def _suggestions(name: str, names: Sequence[str]) -> list[str]:
    """Up to four names like ``name``: those with its last part (``tau_e`` -> ``motor_r.tau_e``), then close ones."""
    last = name.rpartition(".")[2]
    same = [n for n in names if n != name and n.rpartition(".")[2] == last]
    close = difflib.get_close_matches(name, names, n=4)
    return list(dict.fromkeys([*same, *close]))[:4]


def _groups_text(valid: Sequence[str]) -> str:
    """The features compactly: plain names, then ``group.*`` for dotted ones."""
    out: list[str] = []
    for n in valid:
        head, dot, _ = n.partition(".")
        item = f"{head}.*" if dot else n
        if item not in out:
            out.append(item)
    return ", ".join(out)


def _unknown_message(unknown: list[str], valid: Sequence[str], kind: str) -> str:
    joint = _joint_names(valid)
    names = [*joint, *valid, *DERIVED_FEATURES]
    parts = []
    for n in unknown:
        if n in DERIVED_FEATURES:  # e.g. "alpha" in a stored dict
            parts.append(f"{n!r} (a derived feature: replace() and ContextSpace take it, a context dict stores "
                         f"{DERIVED_FEATURES[n].sets_prefix!r} instead)")  # fmt: skip
            continue
        if n in joint:  # a both-joint name where one feature is needed (a ContextSpace range, a stored dict)
            parts.append(f"{n!r} (a both-joint name: Context.replace takes it; here give {' and '.join(joint[n])})")
            continue
        close = _suggestions(n, names)
        hint = ""
        if close:
            texts = [f"{c!r} (both joints)" if c in joint else repr(c) for c in close]
            hint = f" (did you mean {', '.join(texts[:-1]) + ' or ' if len(texts) > 1 else ''}{texts[-1]}?)"
        other = [k for k in PATH_KINDS if k != kind and n in feature_names(k)]
        if other:
            hint += f" ({n!r} is a feature of path.kind {' or '.join(map(repr, other))}, not of {kind!r})"
        parts.append(f"{n!r}{hint}")
    head = unknown[0].partition(".")[0] if len(unknown) == 1 else ""
    group = [n for n in valid if n.partition(".")[0] == head and "." in n]
    both = ", ".join(f"{g}.*" for g in JOINT_GROUPS)
    listing = (f"the features of {head}: {group}" if group else
               f"the features (path.kind={kind!r}): {_groups_text(valid)}; both joints: {both}")  # fmt: skip
    return f"unknown context feature {', '.join(parts)}; {listing} (all: feature_names(), docs/contexts.md)"


def feature_names(kind: str = "circle") -> tuple[str, ...]:
    """The stored feature names of a context whose path is of ``kind``, in :meth:`Context.features` order."""
    if kind not in PATH_KINDS:
        raise SosmcError(f"path.kind must be one of {sorted(PATH_KINDS)}, got {kind!r}")
    return tuple(Context(path=PATH_KINDS[kind]()).features()) if kind != "circle" else _CIRCLE_NAMES


# --------------------------------------------------------------------------------------------------
# derived features
# --------------------------------------------------------------------------------------------------


class DerivedFeature(NamedTuple):
    """A feature computed from stored ones; setting it changes the stored features it names."""

    symbol: str
    unit: str
    meaning: str
    sets_prefix: str  #: the stored features it sets: a name or a ``"prefix."`` of names
    get: Callable[[Context], float | None]
    apply: Callable[[Context, float], dict[str, Any]]

    def sets(self, name: str) -> bool:
        """Whether setting this feature overwrites the stored feature ``name``."""
        p = self.sets_prefix
        return name.startswith(p) if p.endswith(".") else name == p


def _set_alpha(ctx: Context, alpha: float) -> dict[str, Any]:
    a = _check_float("alpha", alpha, "1", BOUNDS["alpha"])
    return {"theta_hat0": tuple(a * n for n in THETA_HAT_NOMINAL)}


def _motor_derived(joint: str, which: str) -> DerivedFeature:
    name = f"motor_{joint}"
    if which == "tau_e":
        return DerivedFeature(
            "tau_e", "s", f"electrical time constant L / R of the {joint} motor; setting it changes L only",
            f"{name}.L", lambda c: getattr(c, name).tau_e,
            lambda c, v: {name: _derived_motor(c, name, "tau_e", v)},
        )  # fmt: skip
    return DerivedFeature(
        "tau_m", "s", f"mechanical time constant J_m R / k_m^2 of the {joint} motor; setting it changes k_m only",
        f"{name}.k_m", lambda c: getattr(c, name).tau_m,
        lambda c, v: {name: _derived_motor(c, name, "tau_m", v)},
    )  # fmt: skip


def _derived_motor(ctx: Context, name: str, which: str, value: float) -> JointMotor:
    motor = getattr(ctx, name)
    try:
        return motor.with_tau_e(value) if which == "tau_e" else motor.with_tau_m(value)
    except SosmcError as e:
        raise SosmcError(f"{name}.{which}={_show(value)} is invalid: {e}") from e
    except TypeError as e:
        raise TypeError(f"{name}.{which}={_show(value)} is invalid: {e}") from e


def _apply_derived(ctx: Context, derived: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for n in sorted(derived):
        out.update(DERIVED_FEATURES[n].apply(dataclasses.replace(ctx, **out) if out else ctx, derived[n]))
    return out


#: Features computed from the stored ones (accepted by :meth:`Context.replace` and :class:`ContextSpace`).
DERIVED_FEATURES: dict[str, DerivedFeature] = {
    "alpha": DerivedFeature(
        "alpha",
        "1",
        "initial-estimate scale: theta_hat0 = alpha * [15, 5, 25/3] (SPEC section 4)",
        "theta_hat0.",
        lambda c: c.alpha,
        _set_alpha,
    ),
    **{f"motor_{j}.{w}": _motor_derived(j, w) for j in JOINTS for w in ("tau_e", "tau_m")},
}

# --------------------------------------------------------------------------------------------------
# the feature table
# --------------------------------------------------------------------------------------------------


class Feature(NamedTuple):
    """One row of :data:`FEATURES`."""

    symbol: str  #: SPEC symbol
    unit: str  #: SI unit
    default: float | int | str  #: default value (of ``Context()``, or of the path kind's defaults)
    valid: str  #: valid range
    meaning: str  #: physical meaning
    enters: str  #: how it enters the equations (SPEC sections 1 to 7)
    path_kind: str | None = None  #: the path kind this feature belongs to (None: every context)


def bound_of(name: str) -> Bound | None:
    """The :data:`BOUNDS` entry of the stored or derived float feature ``name`` (None for an int or str feature)."""
    head, _, tail = name.partition(".")
    for g in JOINT_GROUPS:
        if head in (f"{g}_r", f"{g}_phi"):
            return BOUNDS.get(f"{g}.{tail}")
    return BOUNDS.get(name, BOUNDS.get(head) if head in _VECTORS else None)


#: What a feature's range does not say: the rules across features (``Context`` Notes).
_VALID_NOTES = {
    "Ts": f", <= path.period / {MIN_SAMPLES_PER_REVOLUTION}",
    "n_revolutions": f", n_steps <= 10**6; >= {MIN_SCORED_REVOLUTIONS:g} to rank (every --context command)",
    "dq0.r": f" (the divergence limit); r(0) > {R_MIN}",
    "dq0.phi": " (the divergence limit)",
    "path.period": f", >= {MIN_SAMPLES_PER_REVOLUTION} Ts",
    "path.period@figure_eight": f", >= {2 * MIN_SAMPLES_PER_REVOLUTION} Ts",
    "path.w_x": f", <= 2 pi / ({MIN_SAMPLES_PER_REVOLUTION} Ts) in size",
    "path.w_y": f", <= 2 pi / ({MIN_SAMPLES_PER_REVOLUTION} Ts) in size",
    "path.a_x": f"; the path spans >= {MIN_PATH_SIZE} m",
    "path.a_y": f"; the path spans >= {MIN_PATH_SIZE} m",
    "path.x_c": f"; {R_MIN} < r_d <= {R_MAX:g}",
    "path.y_c": f"; {R_MIN} < r_d <= {R_MAX:g}",
}


def _valid_text(name: str, given: str, kind: str | None = None) -> str:
    """The feature table's "Valid" cell: the :data:`BOUNDS` range and the cross-feature rule, else ``given``."""
    bound = bound_of(name)
    if bound is None:
        return given
    note = _VALID_NOTES.get(f"{name}@{kind}", _VALID_NOTES.get(name, ""))
    return bound.text() + note


def _build_features() -> dict[str, Feature]:
    ctx = Context()
    d = ctx.features()
    t: dict[str, Feature] = {}

    def add(name: str, symbol: str, unit: str, valid: str, meaning: str, enters: str) -> None:
        t[name] = Feature(symbol, unit, d[name], _valid_text(name, valid), meaning, enters)

    add("theta1", "theta1", "kg", "> 0", "effective radial mass (Table 2)", "H_11 = theta1; H_22, C via theta1 r")
    add("theta2", "theta2", "kg m", "finite", "first mass moment of the arm", "H_22, C via -2 theta2 r, theta2")
    add("theta3", "theta3", "kg m^2", "> 0", "effective rotational inertia", "H_22 = theta1 r^2 - 2 theta2 r + theta3")
    add("payload", "m_p", "kg", ">= 0", "point mass at the end effector", "adds to theta1 in the plant only")
    units_j = {
        "r": {"i": "m", "F_v": "N s/m", "F": "N", "v": "m/s", "q": "m", "u": "N"},
        "phi": {"i": "1", "F_v": "N m s/rad", "F": "N m", "v": "rad/s", "q": "rad", "u": "N m"},
    }
    motor_eq = "f_dot_j = (R_j/L_j)(u_j - f_j) - (1/L_j)(k_m,j/i_j)^2 q_dot_j (SPEC 7)"
    for j in JOINTS:
        u = units_j[j]
        m = f"motor_{j}"
        add(f"{m}.i", f"i_{j}", u["i"], "> 0", f"transmission ratio of the {j} joint", motor_eq)
        add(f"{m}.R", f"R_{j}", "Ohm", "> 0", f"armature resistance of the {j} motor", motor_eq)
        add(f"{m}.L", f"L_{j}", "H", "> 0", f"armature inductance of the {j} motor", motor_eq + "; tau_e = L/R")
        add(f"{m}.k_m", f"k_m,{j}", "N m/A", "> 0", f"torque constant of the {j} motor", motor_eq + " (back EMF)")
        add(f"{m}.J_m", f"J_m,{j}", "kg m^2", "> 0", f"rotor inertia of the {j} motor",
            "tau_m = J_m R / k_m^2 only (the plant's theta already holds the reflected inertia)")  # fmt: skip
        fr = f"friction_{j}"
        g = f"g_{j} = F_v q_dot_{j} + F_c tanh(q_dot_{j} / v_s) in H q_ddot + C q_dot + g = f + d (SPEC 7)"
        add(f"{fr}.F_v", f"F_v,{j}", u["F_v"], ">= 0", f"viscous friction of the {j} joint", g)
        add(f"{fr}.F_c", f"F_c,{j}", u["F"], ">= 0", f"Coulomb friction level of the {j} joint", g)
        add(f"{fr}.v_s", f"v_s,{j}", u["v"], "> 0", f"smoothing velocity of the Coulomb term ({j})", g)
        di = f"disturbance_{j}"
        de = f"d_{j}(t) = d0 + d1 sin(2 pi f_d t + p_d) on the right of H q_ddot + C q_dot + g = f + d (SPEC 7)"
        add(f"{di}.d0", f"d0_{j}", u["F"], "finite", f"constant external load on the {j} joint", de)
        add(f"{di}.d1", f"d1_{j}", u["F"], "finite", f"amplitude of the sinusoidal load on the {j} joint", de)
        add(f"{di}.f_d", f"f_d,{j}", "Hz", ">= 0", f"frequency of the sinusoidal load on the {j} joint", de)
        add(f"{di}.p_d", f"p_d,{j}", "rad", "finite", f"phase of the sinusoidal load on the {j} joint", de)
        se = f"sensor_{j}"
        add(f"{se}.noise_q", f"sigma_q,{j}", u["q"], ">= 0", f"noise std of the measured {j}",
            "Gaussian noise added to the measurement when it is taken")  # fmt: skip
        add(f"{se}.noise_q_dot", f"sigma_q_dot,{j}", u["v"], ">= 0", f"noise std of the measured {j}_dot",
            "Gaussian noise added to the measurement when it is taken")  # fmt: skip
        add(f"{se}.quantization", f"Delta_{j}", u["q"], ">= 0", f"encoder resolution of {j} (0: none)",
            "measured position rounded to a multiple of Delta after the noise")  # fmt: skip
    add("delay", "d", "samples", "whole number, 0 .. n_steps - 1", "measurement delay",
        "at sample k the controller receives the measurement of sample max(k - d, 0) (SPEC 7)")  # fmt: skip
    for j in JOINTS:
        u = units_j[j]
        add(f"u_max.{j}", f"u_max,{j}", u["u"], "> 0", f"actuator limit of the {j} joint",
            "applied command clip(u, -u_max, u_max) (SPEC 7)")  # fmt: skip
    add("Ts", "T_s", "s", "> 0", "sample time of the controller (zero-order hold)", "SPEC section 3")
    for j in JOINTS:
        u = units_j[j]
        add(f"dq0.{j}", f"dq0_{j}", u["q"], "finite", f"initial offset of {j} from the path",
            "q(0) = q_d(0) + dq0 (SPEC 7)")  # fmt: skip
        add(f"q_dot0.{j}", f"q_dot0_{j}", u["v"], "finite", f"initial velocity of {j}", "q_dot(0) = q_dot0 (SPEC 7)")
    for k, unit in zip(("theta1", "theta2", "theta3"), ("kg", "kg m", "kg m^2"), strict=True):
        add(f"theta_hat0.{k}", f"theta_hat_{k[-1]}(0)", unit, "finite", f"controllers' initial estimate of {k}",
            "initial state of the adaptation theta_hat (SPEC 4, 7)")  # fmt: skip
    add("path.kind", "-", "-", f"one of {sorted(PATH_KINDS)}", "shape of the desired path", "q_d(t) (SPEC 2, 7)")
    circle = {
        "x_c": ("x_c", "m", "finite", "centre x"), "y_c": ("y_c", "m", "finite", "centre y"),
        "radius": ("rho", "m", "> 0", "radius"), "period": ("P", "s", "> 0", "duration of one revolution"),
        "direction": ("sigma", "1", "+1 or -1 (whole numbers: 1.0 too)", "+1 counter-clockwise, -1 clockwise"),
        "phase": ("p0", "rad", "finite", "start phase"),
    }  # fmt: skip
    eight = {
        "x_c": ("x_c", "m", "finite", "crossing point x"), "y_c": ("y_c", "m", "finite", "crossing point y"),
        "width": ("a_x", "m", "> 0", "half-width of the lobes in x"), "height": ("a_y", "m", "> 0", "half-height in y"),
        "period": ("P", "s", "> 0", "duration of one full figure"),
    }  # fmt: skip
    liss = {
        "x_c": ("x_c", "m", "finite", "centre x"), "y_c": ("y_c", "m", "finite", "centre y"),
        "a_x": ("a_x", "m", "finite", "x amplitude"), "a_y": ("a_y", "m", "finite", "y amplitude"),
        "w_x": ("w_x", "rad/s", "finite", "x angular frequency"),
        "w_y": ("w_y", "rad/s", "finite", "y angular frequency"),
        "p_x": ("p_x", "rad", "finite", "x phase"), "p_y": ("p_y", "rad", "finite", "y phase"),
        "period": ("P", "s", "> 0", "duration of one revolution"),
    }  # fmt: skip
    enters = {
        "circle": "x_d = x_c + rho cos(sigma 2 pi t / P + p0), y_d = y_c + rho sin(sigma 2 pi t / P + p0) (SPEC 7)",
        "figure_eight": "x_d = x_c + a_x sin(2 w t), y_d = y_c + a_y sin(w t), w = 2 pi / P",
        "lissajous": "x_d = x_c + a_x cos(w_x t + p_x), y_d = y_c + a_y sin(w_y t + p_y)",
    }
    for kind, rows in (("circle", circle), ("figure_eight", eight), ("lissajous", liss)):
        defaults = PATH_KINDS[kind]()
        for f_name, (symbol, unit, valid, meaning) in rows.items():
            default = getattr(defaults, f_name)
            valid = _valid_text(f"path.{f_name}", valid, kind)
            t[f"path.{f_name}@{kind}"] = Feature(symbol, unit, default, valid, meaning, enters[kind], kind)
    add("n_revolutions", "-", "revolutions", "> 0", "episode length",
        "n_steps = round(n_revolutions * period / Ts) samples; the metric is the last revolution")  # fmt: skip
    return t


_CIRCLE_NAMES: tuple[str, ...] = tuple(Context().features())

#: The feature table: name -> :class:`Feature` (symbol, unit, default, valid range, meaning, how it enters).
#: Path features are keyed ``"path.<field>@<kind>"`` (their meaning depends on the path kind);
#: ``"path.kind"`` and every other feature by their plain dotted name.
FEATURES: dict[str, Feature] = _build_features()


def feature_info(name: str, kind: str = "circle") -> Feature:
    """The :data:`FEATURES` row of the stored feature ``name`` for a path of ``kind``."""
    key = f"{name}@{kind}" if name.startswith("path.") and name != "path.kind" else name
    if key not in FEATURES:
        raise SosmcError(_unknown_message([name], feature_names(kind), kind))
    return FEATURES[key]


# --------------------------------------------------------------------------------------------------
# distributions and the context space
# --------------------------------------------------------------------------------------------------


def _feature_type(name: str, kind: str) -> type:
    if name in DERIVED_FEATURES:
        return float
    value = Context(path=PATH_KINDS[kind]()).features()[name] if kind != "circle" else _CIRCLE_DEFAULTS[name]
    return type(value)


@dataclass(frozen=True)
class Uniform:
    """``U(lo, hi)``: a float feature uniform on ``[lo, hi]``, ``lo < hi`` finite."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        lo = _check_float("Uniform.lo", self.lo, "feature unit", "real")
        hi = _check_float("Uniform.hi", self.hi, "feature unit", "real")
        if not lo < hi:
            raise SosmcError(f"Uniform needs lo < hi, got lo={self.lo!r}, hi={self.hi!r} (use a fixed value)")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def draw(self, u: float) -> float:
        """The value at the uniform variate ``u`` in ``[0, 1)``: ``lo + (hi - lo) u``, never above ``hi``."""
        return min(self.lo + (self.hi - self.lo) * u, self.hi)

    def __contains__(self, value: object) -> bool:
        return isinstance(value, float) and self.lo <= value <= self.hi

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"type": "uniform", "lo": self.lo, "hi": self.hi}


@dataclass(frozen=True)
class LogUniform:
    """``log-U(lo, hi)``: ``log(value)`` uniform on ``[log lo, log hi]``, ``0 < lo < hi`` finite."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        lo = _check_float("LogUniform.lo", self.lo, "feature unit", "pos")
        hi = _check_float("LogUniform.hi", self.hi, "feature unit", "pos")
        if not lo < hi:
            raise SosmcError(f"LogUniform needs lo < hi, got lo={self.lo!r}, hi={self.hi!r} (use a fixed value)")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def draw(self, u: float) -> float:
        """``exp(log lo + (log hi - log lo) u)`` (``math``, not numpy SIMD), clipped to ``[lo, hi]``."""
        a, b = math.log(self.lo), math.log(self.hi)
        return min(max(math.exp(a + (b - a) * u), self.lo), self.hi)

    def __contains__(self, value: object) -> bool:
        return isinstance(value, float) and self.lo <= value <= self.hi

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"type": "log_uniform", "lo": self.lo, "hi": self.hi}


@dataclass(frozen=True)
class Choice:
    """One of finitely many values, equally likely (for discrete features: ``delay``, ``path.direction``)."""

    values: tuple[Any, ...]

    def __post_init__(self) -> None:
        vals = self.values
        if isinstance(vals, (str, bytes)) or not isinstance(vals, (Sequence, np.ndarray)):
            raise TypeError(f"Choice needs a sequence of values, got {vals!r}")
        vals = tuple(v.item() if isinstance(v, np.generic) else v for v in vals)
        if not vals:
            raise SosmcError("Choice needs at least one value")
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise TypeError(f"Choice values must be numbers or strings, got {v!r} of type {type(v).__name__}")
        if len(set(vals)) != len(vals):
            raise SosmcError(f"Choice values must be distinct, got {list(vals)}")
        object.__setattr__(self, "values", vals)

    def draw(self, u: float) -> Any:
        """``values[floor(u n)]`` for the uniform variate ``u`` in ``[0, 1)``."""
        return self.values[min(int(u * len(self.values)), len(self.values) - 1)]

    def __contains__(self, value: object) -> bool:
        return any(type(v) is type(value) and v == value for v in self.values)

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"type": "choice", "values": list(self.values)}


Distribution = Uniform | LogUniform | Choice
_DISTRIBUTIONS = {"uniform": Uniform, "log_uniform": LogUniform, "choice": Choice}


def _distribution_from_dict(name: str, d: Any) -> Distribution:
    if not isinstance(d, Mapping) or d.get("type") not in _DISTRIBUTIONS:
        raise SosmcError(f"range of {name!r} must be a dict with 'type' in {sorted(_DISTRIBUTIONS)}, got {d!r}")
    cls = _DISTRIBUTIONS[d["type"]]
    keys = {"values"} if cls is Choice else {"lo", "hi"}
    extra = set(d) - keys - {"type"}
    if extra or not keys <= set(d):
        raise SosmcError(f"range of {name!r} of type {d['type']!r} needs exactly the keys {sorted(keys)}, got {d!r}")
    return Choice(tuple(d["values"])) if cls is Choice else cls(d["lo"], d["hi"])


def _stream(seed: int, name: str) -> np.random.Generator:
    """The generator of feature ``name``: PCG64 seeded by ``SeedSequence([seed, sha256(name)[:8]])``."""
    key = int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "big")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, key])))


#: Most contexts :meth:`ContextSpace.sample` draws in one call (10**5 validated contexts take minutes and
#: some hundred MB; the suites draw at most 64 per set, ``tune --draws`` at most 4096).
MAX_SAMPLES = 10**5


class ContextSpace:
    """Per-feature ranges over a base context: a box of contexts, sampled reproducibly.

    Parameters
    ----------
    ranges : mapping of str to Uniform, LogUniform, Choice or a value
        Feature name (stored, :data:`FEATURES`, or derived, :data:`DERIVED_FEATURES`) -> its range. A plain
        value fixes the feature (it is applied to ``base``). ``Uniform``/``LogUniform`` only for float
        features; ``Choice`` values are converted to the feature's type (int features take only ints).
        ``"path.kind"`` can only be fixed: one space has one path kind, and its ``path.*`` ranges must be
        features of that kind.
    base : Context, optional
        The values of every feature without a range (default ``Context()``).

    Notes
    -----
    **Sampling.** Each ranged feature has its own stream: ``numpy.random.Generator(PCG64(SeedSequence([seed,
    key])))`` with ``key`` the first 8 bytes (big-endian) of the SHA-256 of the feature's name, so adding,
    removing or changing the range of one feature leaves the draws of every other feature unchanged, and the
    j-th sample's value of a feature is the j-th variate of its stream (``sample(n)`` is a prefix of
    ``sample(m)`` for ``n < m``). Only ``Generator.random`` (53-bit doubles from PCG64) and IEEE arithmetic
    or ``math.log``/``math.exp`` are used, so the samples are the same in every process and on every machine
    with the same numpy stream (numpy keeps ``PCG64`` and ``random()`` stable).

    **Invalid draws are not resampled: sampling raises.** Every sample is validated as a :class:`Context`;
    if one is invalid (e.g. a delay longer than a drawn episode, or an inertia that is not positive for a
    drawn payload and path), :meth:`sample` raises :class:`SosmcError` naming the sample, its drawn features
    and the rule. Rejection sampling would silently change the distribution from the product of the stated
    ranges and make :meth:`contains` describe a set the samples do not fill; narrow the ranges instead.

    **Derived features** (``alpha``, ``motor_r.tau_e``, ...) are set after the stored ones; the stored
    features they set are then free (not checked as fixed by :meth:`contains`), and their own value is
    checked to a relative :data:`DERIVED_RTOL`.
    """

    def __init__(self, ranges: Mapping[str, Any], base: Context | None = None) -> None:
        if not isinstance(ranges, Mapping):
            raise TypeError(f"ranges must be a mapping of feature name to range, got {type(ranges).__name__}")
        base = Context() if base is None else base
        if not isinstance(base, Context):
            raise TypeError(f"base must be a Context, got {type(base).__name__}")
        dist_types = (Uniform, LogUniform, Choice)
        fixed = {n: v for n, v in ranges.items() if not isinstance(v, dist_types)}
        if "path.kind" in ranges and "path.kind" not in fixed:
            raise SosmcError("path.kind can only be fixed in a ContextSpace (one space has one path kind)")
        base = base.with_features(fixed) if fixed else base
        kind = base.path.kind
        valid = feature_names(kind)
        out: dict[str, Distribution] = {}
        for name in sorted(n for n in ranges if n not in fixed):
            if name not in valid and name not in DERIVED_FEATURES:
                raise SosmcError(_unknown_message([name], valid, kind))
            dist = ranges[name]
            ftype = _feature_type(name, kind)
            if isinstance(dist, (Uniform, LogUniform)) and ftype is not float:
                raise SosmcError(f"{name} takes {ftype.__name__} values: give it a Choice, not a {type(dist).__name__}")
            if isinstance(dist, Choice):
                dist = Choice(tuple(_convert(name, v, ftype) for v in dist.values))
            out[name] = dist
        for d_name in (n for n in out if n in DERIVED_FEATURES):
            clash = [n for n in [*out, *fixed] if DERIVED_FEATURES[d_name].sets(n)]
            if clash:
                raise SosmcError(f"{d_name} and {', '.join(clash)} cannot both be given: {d_name} sets them")
        self._base = base
        self._ranges = out

    @property
    def base(self) -> Context:
        """The context of every feature without a range (fixed values applied)."""
        return self._base

    @property
    def ranges(self) -> dict[str, Distribution]:
        """The ranged features, sorted by name (a copy)."""
        return dict(self._ranges)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ContextSpace):
            return NotImplemented
        return self._base == other._base and self._ranges == other._ranges

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"ContextSpace(ranges={self._ranges!r}, base=<Context path.kind={self._base.path.kind!r}>)"

    def sample(self, n: int, seed: int) -> list[Context]:
        """``n`` contexts drawn with ``seed`` (see the class Notes for the streams and invalid draws).

        Parameters
        ----------
        n : int
            Number of contexts, ``0 <= n <=`` :data:`MAX_SAMPLES`.
        seed : int
            Seed, >= 0.

        Raises
        ------
        SosmcError
            If a drawn context is invalid (no resampling), naming the sample and the rule; if ``n`` is
            above :data:`MAX_SAMPLES`.
        """
        n = _check_int("n", n, "number of contexts")
        seed = _check_int("seed", seed, "seed of the draw")
        if n < 0 or seed < 0:
            raise SosmcError(f"n and seed must be >= 0, got n={n}, seed={seed}")
        if n > MAX_SAMPLES:
            raise SosmcError(
                f"n={n} contexts is more than MAX_SAMPLES={MAX_SAMPLES} in one call (each is a validated object): "
                "draw in chunks, sample(n, seed) is a prefix of sample(m, seed) for n < m"
            )
        draws = {
            name: [dist.draw(float(u)) for u in _stream(seed, name).random(n)] for name, dist in self._ranges.items()
        }
        out = []
        for j in range(n):
            values = {name: draws[name][j] for name in self._ranges}
            try:
                out.append(self._base.with_features(values))
            except SosmcError as e:
                raise SosmcError(
                    f"sample {j} of seed {seed} is not a valid context ({values}): {e}. ContextSpace does not "
                    "resample invalid draws: narrow the ranges"
                ) from e
        return out

    def violations(self, context: Context) -> list[str]:
        """Why ``context`` is not in the space: one line per feature outside its range or unequal to a fixed one."""
        if not isinstance(context, Context):
            raise TypeError(f"context must be a Context, got {type(context).__name__}")
        if context.path.kind != self._base.path.kind:  # the same path written as another kind counts as that kind
            canon = canonical_path(context.path)
            if canon.kind != self._base.path.kind:
                return [f"path.kind={context.path.kind!r} differs from the space's {self._base.path.kind!r}"]
            context = dataclasses.replace(context, path=canon)
        out = []
        derived = [d for d in self._ranges if d in DERIVED_FEATURES]
        free = {n for n in context.features() for d in derived if DERIVED_FEATURES[d].sets(n)}
        base = self._base.features()
        for name, value in context.features().items():
            if name in self._ranges:
                if value not in self._ranges[name]:
                    out.append(f"{name}={value!r} is outside {self._ranges[name]!r}")
            elif name not in free and value != base[name]:
                out.append(f"{name}={value!r} differs from the space's fixed value {base[name]!r}")
        for name in (n for n in self._ranges if n in DERIVED_FEATURES):
            value = DERIVED_FEATURES[name].get(context)
            dist = self._ranges[name]
            if value is None:
                out.append(f"{name} is undefined for this context (theta_hat0 is not a multiple of the nominal)")
            elif not _derived_inside(value, dist):
                out.append(f"{name}={value!r} is outside {dist!r}")
        return out

    def contains(self, context: Context) -> bool:
        """Whether every feature of ``context`` is inside its range and every fixed feature equals the base's."""
        return not self.violations(context)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``{"context_space_version", "base": Context.to_dict(), "ranges": {name: range}}``."""
        return {
            "context_space_version": CONTEXT_SPACE_VERSION,
            "base": self._base.to_dict(),
            "ranges": {name: dist.to_dict() for name, dist in self._ranges.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ContextSpace:
        """The space of :meth:`to_dict`; unknown keys are refused."""
        if not isinstance(d, Mapping):
            raise TypeError(f"a context-space dict must be a mapping, got {type(d).__name__}")
        keys = {"context_space_version", "base", "ranges"}
        if set(d) != keys:
            raise SosmcError(f"a context-space dict needs exactly the keys {sorted(keys)}, got {sorted(d)}")
        if d["context_space_version"] != CONTEXT_SPACE_VERSION:
            raise SosmcError(
                f"context_space_version {d['context_space_version']!r} is not supported "
                f"(this is version {CONTEXT_SPACE_VERSION})"
            )
        if not isinstance(d["ranges"], Mapping):
            raise SosmcError(f"'ranges' must be a mapping, got {d['ranges']!r}")
        ranges = {name: _distribution_from_dict(name, r) for name, r in d["ranges"].items()}
        return cls(ranges, base=Context.from_dict(d["base"]))

    def to_json(self, indent: int | None = None) -> str:
        """:meth:`to_dict` as JSON."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> ContextSpace:
        """The space of :meth:`to_json`."""
        return cls.from_dict(_loads(text, "context-space"))


def _derived_inside(value: float, dist: Distribution) -> bool:
    if isinstance(dist, Choice):
        return any(math.isclose(value, v, rel_tol=DERIVED_RTOL) for v in dist.values)
    tol = DERIVED_RTOL * max(abs(dist.lo), abs(dist.hi))
    return dist.lo - tol <= value <= dist.hi + tol


def _convert(name: str, value: Any, ftype: type) -> Any:
    if ftype is float:
        check_real(name, value, "feature unit")
        return float(value)
    if ftype is int:
        return _check_int_feature(name, value, "an int feature")
    if not isinstance(value, str):
        raise TypeError(f"{name} takes strings, got {_short(value)}")
    return value


_CIRCLE_DEFAULTS: dict[str, Any] = Context().features()

__all__ = [
    "BOUNDS",
    "CONTEXT_SPACE_VERSION",
    "CONTEXT_VERSION",
    "DERIVED_FEATURES",
    "DERIVED_RTOL",
    "FEATURES",
    "JOINT_GROUPS",
    "MAX_CONTEXT_FILE_BYTES",
    "MAX_SAMPLES",
    "MIN_PATH_SIZE",
    "MIN_SAMPLES_PER_REVOLUTION",
    "MIN_SCORED_REVOLUTIONS",
    "PATH_KINDS",
    "R_MAX",
    "R_MIN",
    "Bound",
    "Choice",
    "CirclePath",
    "Context",
    "ContextSpace",
    "CustomPath",
    "DerivedFeature",
    "Disturbance",
    "Feature",
    "FigureEightPath",
    "Friction",
    "JointMotor",
    "LissajousPath",
    "LogUniform",
    "Sensor",
    "Uniform",
    "bound_of",
    "canonical_path",
    "feature_info",
    "feature_names",
    "path_spec",
    "read_context_file",
]
