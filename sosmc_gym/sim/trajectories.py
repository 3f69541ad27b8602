r"""Desired trajectories: Cartesian paths with exact derivatives, in polar joint space.

A path gives ``p(t) = [x, y]`` [m] and its first two time derivatives; the joint-space
reference ``q_d = [r_d, phi_d]`` and its derivatives follow analytically (SPEC section 2):

.. math::

    r_d = \sqrt{x^2 + y^2},\quad \varphi_d = \operatorname{atan2}(y, x),\quad
    r\dot r = x\dot x + y\dot y,\quad \dot\varphi = (x\dot y - y\dot x)/r^2,

    \ddot r = (\dot x^2 + \dot y^2 + x\ddot x + y\ddot y - \dot r^2)/r,\quad
    \ddot\varphi = (x\ddot y - y\ddot x)/r^2 - 2\dot r\dot\varphi/r.

To add a path, subclass :class:`CartesianPath` and implement :meth:`~CartesianPath.cartesian`
with exact derivatives; register it in :data:`TRAJECTORIES` to make it available by name.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SosmcError, check_finite, check_positive, check_real

#: Longest episode, in samples, that the environments (and :meth:`CartesianPath.reference_table`)
#: accept: 10**6 samples are 10**4 s (2.8 h, 5000 revolutions of the benchmark circle) at 100 Hz.
#: The cap keeps memory sane: an episode of n samples holds its reference table (n + 1) x 6 and
#: the scalar env's history (n + 1) x 10 in float64, 128 MB at the cap (and the table's
#: construction briefly needs about as much again); an uncapped ``n_revolutions=1e7`` (2e9 samples)
#: grew past 24 GB and was killed. Longer studies chain episodes.
MAX_EPISODE_STEPS = 10**6


def check_episode_steps(n_steps: float, what: str) -> None:
    """Raise :class:`SosmcError` if an episode of ``n_steps`` samples exceeds :data:`MAX_EPISODE_STEPS`.

    ``n_steps`` may be a float not yet rounded (so that an absurd request is refused before it
    can overflow or allocate); a float that rounds to at most the cap passes. ``what`` says where
    the number came from (``"n_revolutions=1e7 at Ts=0.01 s"``).
    """
    if not n_steps <= MAX_EPISODE_STEPS + 0.5:  # also refuses NaN
        raise SosmcError(
            f"the episode is too long: {what} gives {n_steps:.6g} samples, more than "
            f"MAX_EPISODE_STEPS={MAX_EPISODE_STEPS} (memory grows with the episode: chain shorter episodes)"
        )


class CartesianPath(ABC):
    """A periodic end-effector path in the horizontal plane with exact derivatives."""

    #: duration of one revolution [s]
    period: float

    @abstractmethod
    def cartesian(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time(s) ``t`` [s].

        Returns
        -------
        p, p_dot, p_ddot : ndarray, shape (2,) + shape(t)
            ``[x, y]`` [m], [m/s], [m/s^2].
        """

    def polar(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint-space reference ``q_d, q_dot_d, q_ddot_d`` at time(s) ``t`` [s].

        Returns
        -------
        q_d, q_dot_d, q_ddot_d : ndarray, shape (2,) + shape(t)
            ``[r_d, phi_d]`` [m, rad], [m/s, rad/s], [m/s^2, rad/s^2].
        """
        (x, y), (xd, yd), (xdd, ydd) = self.cartesian(t)
        r = np.hypot(x, y)
        phi = np.arctan2(y, x)
        r_dot = (x * xd + y * yd) / r
        phi_dot = (x * yd - y * xd) / r**2
        r_ddot = (xd**2 + yd**2 + x * xdd + y * ydd - r_dot**2) / r
        phi_ddot = (x * ydd - y * xdd) / r**2 - 2.0 * r_dot * phi_dot / r
        return np.array([r, phi]), np.array([r_dot, phi_dot]), np.array([r_ddot, phi_ddot])

    def reference_table(self, Ts: float, n_steps: int) -> np.ndarray:
        """The reference at the sample instants ``k Ts``, ``k = 0 .. n_steps``.

        Parameters
        ----------
        Ts : float
            Sample time [s], > 0.
        n_steps : int
            Number of samples, ``0 <= n_steps <= MAX_EPISODE_STEPS``.

        Returns
        -------
        ndarray, shape (n_steps + 1, 6)
            Columns ``r_d, phi_d, r_dot_d, phi_dot_d, r_ddot_d, phi_ddot_d``; ``phi_d`` is unwrapped
            (continuous, also for a path around the rotation axis or across the negative x axis).
        """
        check_real("Ts", Ts, "s")
        check_positive("Ts", Ts, "s")
        if isinstance(n_steps, (bool, np.bool_)) or not isinstance(n_steps, (int, np.integer)):
            raise TypeError(f"n_steps must be an int, got n_steps={n_steps!r} of type {type(n_steps).__name__}")
        if n_steps < 0:
            raise SosmcError(f"n_steps must be >= 0, got n_steps={n_steps}")
        check_episode_steps(n_steps, f"n_steps={n_steps}")
        t = np.arange(n_steps + 1) * Ts
        with np.errstate(over="ignore", invalid="ignore"):  # a path too large or too fast: refused below
            q_d, q_dot_d, q_ddot_d = self.polar(t)
        # phi_d continuous: atan2 jumps by 2 pi where the path crosses the negative x axis (a path around the
        # rotation axis, or in the left half plane); the robot's phi does not, so the reference must not either.
        # np.unwrap adds only multiples of 2 pi, and nothing to a path that never crosses (bit for bit as before).
        q_d[1] = np.unwrap(q_d[1])
        table = np.ascontiguousarray(np.concatenate([q_d, q_dot_d, q_ddot_d]).T)
        if not np.all(np.isfinite(table)):
            raise SosmcError(
                f"the reference of {type(self).__name__} is not finite at Ts={Ts!r} s over {n_steps} samples: "
                "the path (its size or its speed) overflows double precision"
            )
        r_min = float(np.min(table[:, 0]))
        if not r_min > 1e-3:
            raise SosmcError(
                f"the path comes within {r_min:.3g} m of the rotation axis; the polar reference "
                "is singular there (keep r_d > 1e-3 m)"
            )
        return table


@dataclass(frozen=True)
class Lissajous(CartesianPath):
    """``x = x_c + a_x cos(w_x t + p_x)``, ``y = y_c + a_y sin(w_y t + p_y)``.

    Circles, ellipses and figure eights are special cases. ``period`` is one revolution [s].
    """

    x_c: float = 0.5  #: centre x [m]
    y_c: float = 0.0  #: centre y [m]
    a_x: float = 0.25  #: x amplitude [m]
    a_y: float = 0.25  #: y amplitude [m]
    w_x: float = math.pi  #: x angular frequency [rad/s]
    w_y: float = math.pi  #: y angular frequency [rad/s]
    p_x: float = 0.0  #: x phase [rad]
    p_y: float = 0.0  #: y phase [rad]
    period: float = 2.0  #: duration of one revolution [s]

    def __post_init__(self) -> None:
        for name in ("x_c", "y_c", "a_x", "a_y", "w_x", "w_y", "p_x", "p_y"):
            check_real(name, getattr(self, name), "m or rad or rad/s")
            check_finite(name, getattr(self, name), "m or rad or rad/s")
        check_real("period", self.period, "s")
        check_positive("period", self.period, "s")
        for a, w in (("a_x", "w_x"), ("a_y", "w_y")):  # the acceleration a w**2 (w**2 raises OverflowError)
            amp, freq = float(getattr(self, a)), float(getattr(self, w))
            if not (abs(freq) < 1e150 and math.isfinite(amp * freq * freq)):
                raise SosmcError(
                    f"{a}={getattr(self, a)!r}, {w}={getattr(self, w)!r}: the path's acceleration {a} {w}^2 "
                    "overflows double precision (a path of this size or speed has no finite reference)"
                )

    def cartesian(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=np.float64)
        cx = np.cos(self.w_x * t + self.p_x)
        sx = np.sin(self.w_x * t + self.p_x)
        cy = np.cos(self.w_y * t + self.p_y)
        sy = np.sin(self.w_y * t + self.p_y)
        p = np.array([self.x_c + self.a_x * cx, self.y_c + self.a_y * sy])
        p_dot = np.array([-self.a_x * self.w_x * sx, self.a_y * self.w_y * cy])
        p_ddot = np.array([-self.a_x * self.w_x**2 * cx, -self.a_y * self.w_y**2 * sy])
        return p, p_dot, p_ddot


def Circle(center: tuple[float, float] = (0.5, 0.0), radius: float = 0.25, period: float = 2.0) -> Lissajous:
    """Counter-clockwise circle starting at ``center + (radius, 0)``; the benchmark's by default.

    Parameters
    ----------
    center : tuple of float
        Centre ``(x_c, y_c)`` [m].
    radius : float
        Radius [m].
    period : float
        Duration of one revolution [s].
    """
    check_real("radius", radius, "m")
    check_positive("radius", radius, "m")
    check_real("period", period, "s")
    check_positive("period", period, "s")
    w = 2.0 * math.pi / period
    return Lissajous(center[0], center[1], radius, radius, w, w, 0.0, 0.0, period)


def FigureEight(
    center: tuple[float, float] = (0.5, 0.0), width: float = 0.1, height: float = 0.25, period: float = 2.0
) -> Lissajous:
    """Figure eight ``x = x_c + width sin(2 w t)``, ``y = y_c + height sin(w t)``, ``w = 2 pi / period``.

    It starts at the centre, crosses it every half period, and has two lobes along y.

    Parameters
    ----------
    center : tuple of float
        Crossing point ``(x_c, y_c)`` [m].
    width : float
        Half-width of the lobes in x [m].
    height : float
        Half-height in y [m].
    period : float
        Duration of one full figure [s].
    """
    for name, value in (("width", width), ("height", height), ("period", period)):
        check_real(name, value, "s" if name == "period" else "m")
        check_positive(name, value, "s" if name == "period" else "m")
    w = 2.0 * math.pi / period
    return Lissajous(center[0], center[1], width, height, 2.0 * w, w, -0.5 * math.pi, 0.0, period)


#: Named trajectories: name -> factory.
TRAJECTORIES: dict[str, Callable[..., CartesianPath]] = {
    "circle": Circle,
    "fast_circle": lambda: Circle(period=1.0),
    "figure_eight": FigureEight,
}


def make_trajectory(name: str, **kwargs: Any) -> CartesianPath:
    """Build a named trajectory; an unknown name raises a ValueError listing the available ones."""
    if not isinstance(name, str):
        raise TypeError(f"a trajectory name must be a str, got {name!r} of type {type(name).__name__}")
    if name not in TRAJECTORIES:
        raise SosmcError(f"Unknown trajectory {name!r}. Available: {sorted(TRAJECTORIES)}")
    return TRAJECTORIES[name](**kwargs)
