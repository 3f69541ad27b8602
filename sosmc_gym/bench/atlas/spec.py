"""What an atlas maps: two context-feature axes and the policies (parsed and validated before anything runs).

Axis features are the dotted names of :meth:`Context.replace <sosmc_gym.sim.context.Context.replace>`
(:data:`~sosmc_gym.sim.context.FEATURES` and the derived ``alpha``, ``motor_r.tau_e``, ``motor_phi.tau_m``,
...), plus the *both-joint* names of :data:`JOINT_GROUPS`: ``motor.X``, ``friction.X``,
``disturbance.X``, ``sensor.X`` set ``<group>_r.X`` and ``<group>_phi.X`` to the same value, and the
shortcuts ``tau_e`` and ``tau_m`` mean ``motor.tau_e`` and ``motor.tau_m``: **both** motors, as the paper's
Fig. 3 and 4 vary them (SPEC section 1: both motors are of one type). To vary one motor, name it
(``motor_r.tau_e``). ``path.kind`` and the path direction are not axes (not numbers on a line); an
integer feature (``delay``) takes the distinct integers of its grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...controllers import CONTROLLERS, make_controller
from ...controllers.base import AdaptiveSOSMC, ComputedTorquePD, Kelly, ReferenceController
from ...errors import SosmcError
from ...sim.context import DERIVED_FEATURES, Context, feature_names

#: Both-joint groups: ``<group>.X`` sets ``<group>_r.X`` and ``<group>_phi.X``.
JOINT_GROUPS = ("motor", "friction", "disturbance", "sensor")

#: Shortcuts: name -> the both-joint name it stands for.
SHORTCUTS = {"tau_e": "motor.tau_e", "tau_m": "motor.tau_m"}

#: Features that are not axes (no numeric line to map).
NOT_AXES = ("path.kind", "path.direction")

#: Axis scales.
SCALES = ("linear", "log")

#: Keyword options of a policy spec ``NAME:key=value,...``.
POLICY_OPTIONS = ("gamma",)


def resolve_feature(name: str, base: Context) -> tuple[str, ...]:
    """The context features (dotted names for :meth:`Context.replace`) that the axis ``name`` sets.

    Raises
    ------
    SosmcError
        For a name that is no feature of ``base`` (the message lists the valid ones) or not an axis.
    """
    if not isinstance(name, str):
        raise TypeError(f"a feature name must be a str, got {type(name).__name__}")
    name = SHORTCUTS.get(name, name)
    kind = base.path.kind
    valid = [*feature_names(kind), *DERIVED_FEATURES] if kind != "custom" else [*base.features(), *DERIVED_FEATURES]
    head, dot, tail = name.partition(".")
    if dot and head in JOINT_GROUPS:
        targets = (f"{head}_r.{tail}", f"{head}_phi.{tail}")
    else:
        targets = (name,)
    for t in targets:
        if t not in valid:
            both = sorted({f"{g}.{n.partition('.')[2]}" for n in valid for g in JOINT_GROUPS
                           if n.startswith(f"{g}_r.")})  # fmt: skip
            raise SosmcError(
                f"unknown atlas feature {name!r}: not a feature of the context (path kind {kind!r}). Valid: the "
                f"context features {list(valid)}, the both-joint names {both} and the shortcuts {sorted(SHORTCUTS)}"
            )
        if t in NOT_AXES:
            raise SosmcError(f"{t!r} cannot be an atlas axis (it is not a number on a line); choose a numeric feature")
    return targets


def _is_int_feature(base: Context, target: str) -> bool:
    return target not in DERIVED_FEATURES and isinstance(base.features().get(target), int)


@dataclass(frozen=True)
class Axis:
    """One axis of the atlas: a feature, its range and grid.

    Parameters
    ----------
    feature : str
        Axis name (see the module docstring).
    lo, hi : float
        Range, ``lo < hi`` (in the feature's unit).
    n : int
        Grid points, >= 2 (an integer feature takes the distinct integers of the grid).
    scale : str
        ``"linear"`` or ``"log"`` (``lo > 0``): spacing of the grid, of the bisection and of the plot.
    """

    feature: str
    lo: float
    hi: float
    n: int = 64
    scale: str = "linear"
    targets: tuple[str, ...] = field(default=(), compare=False)
    integer: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        for nm in ("lo", "hi"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise SosmcError(f"axis {self.feature!r}: {nm} must be a finite number, got {v!r}")
            object.__setattr__(self, nm, float(v))
        if not self.lo < self.hi:
            raise SosmcError(f"axis {self.feature!r}: the range must have lo < hi, got lo={self.lo!r}, hi={self.hi!r}")
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or not 2 <= self.n <= 4096:
            raise SosmcError(f"axis {self.feature!r}: n must be an integer in 2 .. 4096, got {self.n!r}")
        if self.scale not in SCALES:
            raise SosmcError(f"axis {self.feature!r}: unknown scale {self.scale!r}. Available: {list(SCALES)}")
        if self.scale == "log" and not self.lo > 0:
            raise SosmcError(f"axis {self.feature!r}: a log scale needs lo > 0, got lo={self.lo!r}")

    def bind(self, base: Context) -> Axis:
        """This axis with its target features resolved against ``base`` (validates the name)."""
        targets = resolve_feature(self.feature, base)
        integer = all(_is_int_feature(base, t) for t in targets)
        ax = Axis(self.feature, self.lo, self.hi, self.n, self.scale)
        object.__setattr__(ax, "targets", targets)
        object.__setattr__(ax, "integer", integer)
        return ax

    def to_unit(self, v: np.ndarray | float) -> np.ndarray:
        """Grid coordinate in [0, 1] of value(s) ``v`` (log or linear)."""
        v = np.asarray(v, dtype=np.float64)
        if self.scale == "log":
            return (np.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: np.ndarray | float) -> np.ndarray:
        """Value(s) at grid coordinate(s) ``u`` in [0, 1]."""
        u = np.asarray(u, dtype=np.float64)
        if self.scale == "log":
            return np.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)

    def values(self) -> np.ndarray:
        """The grid, ``n`` points from ``lo`` to ``hi`` (distinct integers for an integer feature)."""
        v = self.from_unit(np.linspace(0.0, 1.0, self.n))
        v[0], v[-1] = self.lo, self.hi
        if self.integer:
            v = np.unique(np.round(v))
        return v

    def midpoint(self, a: float, b: float) -> float:
        """The bisection point of ``[a, b]`` in the axis' spacing (geometric mean on a log axis)."""
        m = math.sqrt(a * b) if self.scale == "log" else 0.5 * (a + b)
        return float(round(m)) if self.integer else m

    def setting(self, value: float) -> dict[str, Any]:
        """The :meth:`Context.replace` keywords that put this axis at ``value``."""
        v: Any = round(value) if self.integer else float(value)
        return dict.fromkeys(self.targets, v)

    def to_dict(self) -> dict[str, Any]:
        return {"feature": self.feature, "sets": list(self.targets), "lo": self.lo, "hi": self.hi, "n": self.n,
                "scale": self.scale, "integer": self.integer}  # fmt: skip


@dataclass(frozen=True)
class PolicySpec:
    """A reference controller of the atlas: a :data:`~sosmc_gym.controllers.CONTROLLERS` name and options.

    Written ``NAME`` or ``NAME:gamma=G`` (e.g. ``sosmc:gamma=0``, ``sosmc_modified:gamma=100``, ``kelly``).
    Every row's initial estimate is its context's ``theta_hat0`` (so ``alpha`` is an axis like any other).
    """

    name: str
    options: tuple[tuple[str, float], ...] = ()

    @classmethod
    def parse(cls, text: str) -> PolicySpec:
        """The spec of ``NAME[:key=value,...]``.

        Raises
        ------
        SosmcError
            For an unknown controller (the valid names are listed), an unknown option or a bad value.
        """
        if not isinstance(text, str) or not text.strip():
            raise SosmcError(f"a policy must be NAME or NAME:gamma=G, got {text!r}")
        name, _, rest = text.strip().partition(":")
        if name not in CONTROLLERS:
            raise SosmcError(f"Unknown controller {name!r}. Available: {sorted(CONTROLLERS)}")
        opts: list[tuple[str, float]] = []
        for item in filter(None, (s.strip() for s in rest.split(","))):
            key, eq, value = item.partition("=")
            if key not in POLICY_OPTIONS or not eq:
                valid = [o + "=G" for o in POLICY_OPTIONS]
                raise SosmcError(f"policy {text!r}: unknown option {item!r}; options: {valid}")
            try:
                v = float(value)
            except ValueError:
                raise SosmcError(f"policy {text!r}: {key} must be a number, got {value!r}") from None
            if not (math.isfinite(v) and v >= 0):
                raise SosmcError(f"policy {text!r}: {key} must be a finite number >= 0, got {value!r}")
            opts.append((key, v))
        spec = cls(name, tuple(opts))
        spec.controller()  # e.g. gamma for 'pd' is refused here
        return spec

    @property
    def label(self) -> str:
        """``NAME`` or ``NAME gamma=G``: the panel title and the CSV's ``policy`` column."""
        return " ".join([self.name, *(f"{k}={v:g}" for k, v in self.options)])

    def controller(self) -> ReferenceController:
        """The controller (its gains, gamma and law; the initial estimate comes from each row's context)."""
        kw = dict(self.options)
        if "gamma" in kw and self.name == "pd":
            raise SosmcError("policy 'pd' has no adaptation: gamma does not apply")
        try:
            return make_controller(self.name, **kw)
        except TypeError as exc:
            raise SosmcError(f"policy {self.label!r}: {exc}") from None

    def kernel(self) -> Any:
        """The batched control-law kernel of :mod:`sosmc_gym.controllers.laws` this controller runs."""
        from ...controllers.laws import kelly_step_batch, pd_step_batch, sosmc_step_batch

        ctrl = self.controller()
        if isinstance(ctrl, AdaptiveSOSMC):
            return sosmc_step_batch
        if isinstance(ctrl, Kelly):
            return kelly_step_batch
        if isinstance(ctrl, ComputedTorquePD):
            return pd_step_batch
        raise SosmcError(f"policy {self.label!r}: no batched kernel for {type(ctrl).__name__}")  # pragma: no cover

    def gain_rows(self, contexts: Sequence[Context]) -> np.ndarray:
        """One :meth:`GainParams.as_array` row per context: this controller's gains, each context's ``theta_hat0``."""
        ctrl = self.controller()
        modified = bool(getattr(ctrl, "modified", False))
        cache: dict[tuple[float, ...], np.ndarray] = {}
        rows = []
        for c in contexts:
            row = cache.get(c.theta_hat0)
            if row is None:
                row = cache[c.theta_hat0] = ctrl.gains.as_array(ctrl.gamma, 1.0, modified, c.theta_hat0)
            rows.append(row)
        return np.array(rows)

    def to_dict(self) -> dict[str, Any]:
        ctrl = self.controller()
        return {"label": self.label, "name": self.name, "params": {k: v for k, v in ctrl.params().items()
                                                                   if k not in ("alpha", "Ts")}}  # fmt: skip


__all__ = ["JOINT_GROUPS", "NOT_AXES", "SCALES", "SHORTCUTS", "Axis", "PolicySpec", "resolve_feature"]
