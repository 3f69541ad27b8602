"""Exceptions raised by sosmc-gym."""

from __future__ import annotations

import math
import numbers
import os
import traceback


class SosmcError(ValueError):
    """Base class of sosmc-gym's input errors (a :class:`ValueError`)."""


def exception_text(exc: BaseException) -> str:
    """``Type: message`` of an exception on one line (every run of whitespace, newlines included, one space).

    The one text of an exception in a result (a skipped policy's reason, a failed run's ``error``) and on the
    command line's one line of stderr.
    """
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def error_text(exc: BaseException) -> str:
    """``Type: message (file:line)``: :func:`exception_text` and where the exception was raised (the last
    frame of its traceback, the file's base name; nothing when it has no traceback), on one line."""
    last = traceback.extract_tb(exc.__traceback__)[-1:]
    return exception_text(exc) + (f" ({os.path.basename(last[0].filename)}:{last[0].lineno})" if last else "")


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


def check_real(name: str, value: object, unit: str) -> None:
    """Raise :class:`TypeError` unless ``value`` is a real number (int or float, Python or numpy).

    ``bool`` (and ``numpy.bool_``) are refused, and so are strings: ``"0.01"`` is not a number
    of seconds. A 0-d numpy array of a real dtype counts as a number. The message names the
    parameter, the value, its type and the unit expected.
    """
    if isinstance(value, numbers.Real):
        ok = not isinstance(value, bool)
    else:  # a 0-d numpy array of an int or float dtype
        kind = getattr(getattr(value, "dtype", None), "kind", None)
        ok = getattr(value, "shape", None) == () and kind is not None and kind in "fiu"
    if not ok:
        raise TypeError(f"{name} must be a real number [{unit}], got {name}={value!r} of type {type(value).__name__}")
