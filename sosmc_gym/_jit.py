"""Optional numba acceleration.

Every kernel in :mod:`sosmc_gym` is written in plain Python/NumPy that numba can
compile. When numba is importable (the default install), :func:`njit` compiles the
kernels with ``cache=True``; otherwise the plain Python versions run unchanged,
only slower. The undecorated function is always reachable as ``kernel.py_func``
so that tests can compare both paths.

Set the environment variable ``SOSMC_GYM_DISABLE_JIT=1`` to force the pure-Python path.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

try:  # pragma: no cover - exercised implicitly
    if os.environ.get("SOSMC_GYM_DISABLE_JIT", "0") == "1":
        raise ImportError("disabled by SOSMC_GYM_DISABLE_JIT")
    import numba as _numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - the fallback is tested via py_func
    _numba = None
    HAVE_NUMBA = False


def njit(
    func: F | None = None, *, error_model: str = "python", inline: str = "never", parallel: bool = False
) -> Any:
    """Compile ``func`` with ``numba.njit(cache=True)`` if numba is available.

    The returned object always has a ``py_func`` attribute holding the original
    Python function. ``@njit(error_model="numpy")`` compiles float division without
    Python's zero-division check (IEEE results instead of ``ZeroDivisionError``), which lets
    loops vectorize; use it only where no divisor can be zero. ``inline="always"`` inlines
    the function into its callers at numba's IR level (for kernels that must vectorize).
    ``parallel=True`` lets :func:`prange` loops run on numba's threads.
    """
    if func is None:
        return lambda f: njit(f, error_model=error_model, inline=inline, parallel=parallel)
    if HAVE_NUMBA:
        return _numba.njit(cache=True, error_model=error_model, inline=inline, parallel=parallel)(func)
    func.py_func = func  # type: ignore[attr-defined]
    return func


if HAVE_NUMBA:
    prange = _numba.prange
else:  # pragma: no cover
    prange = range
