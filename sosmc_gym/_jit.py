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


def _lock_cache_index(cls: Any) -> bool:
    """Make numba's on-disk cache safe for processes that compile at the same time (``cls.save``/``cls.load``).

    numba's ``IndexDataCacheFile.save`` reads the index, picks the first free data-file name, writes the
    index, then the data, with nothing held across the steps. Two processes compiling *different*
    signatures of one kernel at once (a pool's workers, one running an agent with float32 actions and one
    a controller with float64 ones) can both pick ``<kernel>.1.nbc``: the index then maps one signature to
    the other's machine code, and the next process that loads it crashes (a segmentation fault inside the
    kernel, seen in this project's concurrent test runs). Here every save and load holds an ``fcntl.flock``
    on ``<index>.lock`` (exclusive to save, shared to load), so the read-modify-write is atomic across
    processes. Written here because numba offers no hook; a numba without that class or a platform
    without ``fcntl`` keeps numba's own behaviour. Returns whether the lock was installed.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return False
    save, load = getattr(cls, "save", None), getattr(cls, "load", None)
    if save is None or load is None or getattr(save, "sosmc_cache_lock", False):
        return bool(getattr(save, "sosmc_cache_lock", False))

    def _locked(method: Callable[..., Any], mode: int) -> Callable[..., Any]:
        def wrapper(self: Any, *args: Any) -> Any:
            path = getattr(self, "_index_path", None)
            if path is None:  # pragma: no cover - another numba layout
                return method(self, *args)
            try:
                fd = os.open(path + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
            except OSError:  # a read-only cache directory: numba handles it as before
                return method(self, *args)
            try:
                fcntl.flock(fd, mode)
                return method(self, *args)
            finally:
                os.close(fd)  # releases the lock

        wrapper.sosmc_cache_lock = True  # type: ignore[attr-defined]
        wrapper.__wrapped__ = method  # type: ignore[attr-defined]
        return wrapper

    cls.save = _locked(save, fcntl.LOCK_EX)
    cls.load = _locked(load, fcntl.LOCK_SH)
    return True


#: numba's threading layer for the batched integrator's parallel path (``RTRobotVectorEnv(num_threads > 1)``)
#: unless the user chose one (``NUMBA_THREADING_LAYER``): ``workqueue``, numba's own, has no OpenMP runtime.
#: With numba's default (``omp`` where available) a process that also runs torch had two OpenMP runtimes, and
#: once the first call of a kernel with a parallel path launched numba's, every torch operation got up to 18x
#: slower (measured in training; a shipped agent's suite-2.0 generalization evaluation took 23.5 s against
#: 13.9 s with ``workqueue``, the whole process on this machine). Our parallel regions are coarse row blocks
#: launched from one Python thread, which ``workqueue`` serves as well.
DEFAULT_THREADING_LAYER = "workqueue"

if HAVE_NUMBA and "NUMBA_THREADING_LAYER" not in os.environ:  # pragma: no branch
    try:
        _numba.threading_layer()  # raises ValueError while no layer is launched: then choose ours
    except ValueError:
        _numba.config.THREADING_LAYER = DEFAULT_THREADING_LAYER

if HAVE_NUMBA:  # pragma: no branch
    try:
        from numba.core.caching import IndexDataCacheFile as _IndexDataCacheFile
    except ImportError:  # pragma: no cover - another numba layout
        _IndexDataCacheFile = None
    CACHE_INDEX_LOCKED = _IndexDataCacheFile is not None and _lock_cache_index(_IndexDataCacheFile)
else:  # pragma: no cover
    CACHE_INDEX_LOCKED = False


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
