r"""The search space of the classical controllers' gains (SPEC section 4), in log scale around the paper's.

A point of the space is a dict ``name -> value`` over :data:`PARAMETERS`: every diagonal gain of
:class:`~sosmc_gym.sim.params.GainParams` per joint (``K_p.r``, ``K_p.phi``, ``K_d.r``, ... ``Phi.phi``) and
the adaptation gain ``gamma`` (``Gamma = gamma diag(10, 1, 1)``, the paper's shape). Each one is drawn
log-uniformly from a range that spans a factor of 10 on either side of the paper's value (Table 1:
``K_p = Omega = 225``, ``K_d = 30``, ``Lambda = diag(1, 5)``, ``K_s = 10``, ``Phi = 0.47``; ``gamma`` 0.1 to
1000 around the reference's 100), so the paper's gains are the centre of every gain axis.

Constraints
-----------
What the laws need, checked by :func:`check_point`:

- every gain is finite and positive (``GainParams`` refuses the others) and ``gamma >= 0``; ``Phi > 0``
  is the width of the boundary layer of ``sat``.
- **Continuous-time stability holds for every positive gain set**, so the space needs no coupling
  between the gains. With an exact estimate, the SOSMC law makes ``s`` obey
  ``s_ddot + K_s sat(s_dot, Phi) + Omega s = 0`` (the modified law adds ``Lambda s_dot``), which is
  asymptotically stable for ``Omega, K_s, Phi > 0`` (and ``Lambda >= 0``); on ``s = s_dot = 0`` the
  error obeys ``z_ddot + K_d z_dot + K_p z = 0`` (``z_dot = qbar``), Hurwitz for ``K_p, K_d > 0``.
  ``K_d^2 >= 4 K_p`` (the paper's choice is the equality: a double pole at -15 1/s) only rules out
  overshoot of that error, not instability, so it is not imposed.
- What positivity does not guarantee (the sampled loop at ``Ts = 0.01 s``, the motors' lags, the actuator
  limit, a wrong estimate) is left to the objective: a gain set that diverges or fails the suite's
  1 mm rule on a draw is penalized there (:mod:`sosmc_gym.bench.tuning.objective`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ...errors import SosmcError
from ...sim.params import GainParams

#: The paper's gains (Table 1) and the reference adaptation gain.
PAPER_GAINS = GainParams()
PAPER_GAMMA = 100.0

#: The tuned diagonal gains of :class:`~sosmc_gym.sim.params.GainParams` (each a pair (r, phi)) and their units.
GAIN_FIELDS: dict[str, str] = {
    "K_p": "1/s^2",
    "K_d": "1/s",
    "Omega": "1/s^2",
    "Lambda": "1/s",
    "K_s": "m/s^2, rad/s^2",
    "Phi": "m/s, rad/s",
}

#: Joints of a diagonal gain, in the order of GainParams' pairs.
JOINTS = ("r", "phi")

#: Each range spans this factor on either side of the paper's value.
SPAN = 10.0


@dataclass(frozen=True)
class LogRange:
    """A parameter drawn log-uniformly from ``[lo, hi]`` (``0 < lo < hi``) [``unit``]."""

    name: str
    lo: float
    hi: float
    unit: str
    paper: float

    def to_dict(self) -> dict[str, Any]:
        """JSON form (name, lo, hi, unit, paper, scale)."""
        return {"name": self.name, "lo": self.lo, "hi": self.hi, "unit": self.unit, "paper": self.paper,
                "scale": "log"}  # fmt: skip


def _ranges() -> tuple[LogRange, ...]:
    out = []
    for field, unit in GAIN_FIELDS.items():
        for j, joint in enumerate(JOINTS):
            v = float(getattr(PAPER_GAINS, field)[j])
            out.append(LogRange(f"{field}.{joint}", v / SPAN, v * SPAN, unit, v))
    out.append(LogRange("gamma", 0.1, 1000.0, "SI", PAPER_GAMMA))
    return tuple(out)


#: The parameters of the space, in a fixed order.
RANGES: tuple[LogRange, ...] = _ranges()
PARAMETERS: tuple[str, ...] = tuple(r.name for r in RANGES)
_BY_NAME = {r.name: r for r in RANGES}


def paper_point() -> dict[str, float]:
    """The paper's gains and ``gamma = 100`` as a point of the space (the reference's settings)."""
    return {r.name: r.paper for r in RANGES}


def check_point(point: Mapping[str, Any]) -> dict[str, float]:
    """``point`` as floats, checked: exactly :data:`PARAMETERS`, finite, inside their ranges.

    Raises
    ------
    SosmcError
        Naming the missing, unknown or out-of-range parameter.
    """
    if not isinstance(point, Mapping):
        raise SosmcError(f"a point of the gain space is a mapping of {list(PARAMETERS)}, got {type(point).__name__}")
    missing = [n for n in PARAMETERS if n not in point]
    extra = sorted(set(point) - set(PARAMETERS))
    if missing or extra:
        raise SosmcError(f"a point of the gain space needs {list(PARAMETERS)}: missing {missing}, unknown {extra}")
    out = {}
    for name in PARAMETERS:
        v = point[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise SosmcError(f"gain {name} must be a finite number, got {v!r}")
        r = _BY_NAME[name]
        if not r.lo <= float(v) <= r.hi:
            raise SosmcError(f"gain {name}={float(v)!r} [{r.unit}] is outside its range [{r.lo:g}, {r.hi:g}]")
        out[name] = float(v)
    return out


def suggest(trial: Any) -> dict[str, float]:
    """Draw a point with an Optuna ``trial`` (``suggest_float(name, lo, hi, log=True)`` per parameter)."""
    return {r.name: float(trial.suggest_float(r.name, r.lo, r.hi, log=True)) for r in RANGES}


def flat_kwargs(point: Mapping[str, Any]) -> dict[str, Any]:
    """Controller keyword arguments of ``point`` in plain floats (picklable, JSON-friendly):
    ``{"gamma": g, "K_p": (r, phi), ..., "Phi": (r, phi)}``; :func:`controller_kwargs` makes them
    :func:`~sosmc_gym.controllers.make_controller`'s."""
    p = check_point(point)
    out: dict[str, Any] = {"gamma": p["gamma"]}
    for field in GAIN_FIELDS:
        out[field] = tuple(p[f"{field}.{joint}"] for joint in JOINTS)
    return out


def controller_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``make_controller`` keyword arguments from flat ones: the :data:`GAIN_FIELDS` keys (pairs or scalars
    of plain floats) become one ``gains=GainParams(...)`` (the other fields at the paper's values); the
    other keys (``gamma``, ...) are passed on. Without gain keys, ``kwargs`` unchanged."""
    kw = dict(kwargs)
    fields = {k: kw.pop(k) for k in list(kw) if k in GAIN_FIELDS}
    if fields:
        if "gains" in kw:
            raise SosmcError(f"give either gains= or the gain fields {sorted(fields)}, not both")
        kw["gains"] = GainParams(**{k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in fields.items()})
    return kw


def point_of_gains(gains: GainParams, gamma: float) -> dict[str, float]:
    """The point of ``gains`` and ``gamma`` (checked against the ranges)."""
    point = {f"{field}.{joint}": float(getattr(gains, field)[j]) for field in GAIN_FIELDS
             for j, joint in enumerate(JOINTS)}  # fmt: skip
    point["gamma"] = float(gamma)
    return check_point(point)


def describe() -> list[dict[str, Any]]:
    """The space as JSON (one entry per parameter)."""
    return [r.to_dict() for r in RANGES]


__all__ = [
    "GAIN_FIELDS",
    "JOINTS",
    "PAPER_GAINS",
    "PAPER_GAMMA",
    "PARAMETERS",
    "RANGES",
    "SPAN",
    "LogRange",
    "check_point",
    "controller_kwargs",
    "describe",
    "flat_kwargs",
    "paper_point",
    "point_of_gains",
    "suggest",
]
