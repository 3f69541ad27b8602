"""Exceptions raised by sosmc-gym."""

from __future__ import annotations

import math


class SosmcError(ValueError):
    """Base class of sosmc-gym's input errors (a :class:`ValueError`)."""


def check_positive(name: str, value: float, unit: str) -> None:
    """Raise :class:`SosmcError` unless ``value`` is a finite number > 0.

    The message names the field, the value and the unit.
    """
    check_finite(name, value, unit)
    if not value > 0:
        raise SosmcError(f"{name} must be > 0, got {name}={value!r} [{unit}]")


def check_finite(name: str, value: float, unit: str) -> None:
    """Raise :class:`SosmcError` unless ``value`` is a finite real number."""
    try:
        ok = math.isfinite(float(value))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise SosmcError(f"{name} must be a finite number, got {name}={value!r} [{unit}]")
