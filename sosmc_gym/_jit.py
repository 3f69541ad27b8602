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

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
_FINGERPRINT: list[str] = []


def kernel_sources_fingerprint(root: str | None = None) -> str:
    """SHA-256 (16 hex digits) of the contents of every module of the package that defines numba kernels.

    Parameters
    ----------
    root : str, optional
        The package directory (default: this package's); every ``.py`` file below it whose text
        contains ``njit`` counts, by its relative path and its bytes.
    """
    import hashlib

    root = root or _PACKAGE_DIR
    h = hashlib.sha256()
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if not name.endswith(".py"):
                continue
            path = os.path.join(folder, name)
            with open(path, "rb") as f:
                data = f.read()
            if b"njit" in data:
                h.update(os.path.relpath(path, root).encode() + b"\0" + data + b"\0")
    return h.hexdigest()[:16]


def _stamp_with_fingerprint(classes: list[Any]) -> bool:
    """Make numba's cache of the package's kernels stale whenever any kernel module changes.

    numba keys a cached kernel by the modification time and size of *its own* source file only. A kernel
    that calls (and so inlines) a kernel of another module keeps its cached machine code when only that
    other module changes: after a ``git pull`` or an edit of ``sim/integrate.py``, ``sim/kernel.py``'s
    cached ``vector_step`` would still run the old integrator, with the old array layouts (a segmentation
    fault, seen in this project's development when a packed layout changed under a cached caller). Here the
    source stamp (``get_source_stamp`` of numba's file-backed cache locators ``classes``) of every kernel
    whose source file is in this package also holds :func:`kernel_sources_fingerprint`, so a change of any
    kernel module recompiles all of them once. Other libraries' numba caches are untouched. Written here
    because numba offers no hook for the stamp; a numba without these classes keeps its own behaviour.
    Returns whether the stamp was extended.
    """
    prefix = _PACKAGE_DIR + os.sep
    patched = False
    for cls in classes:
        stamp = cls.__dict__.get("get_source_stamp")
        if stamp is None:
            continue
        if getattr(stamp, "sosmc_fingerprint", False):
            patched = True
            continue

        def get_source_stamp(self: Any, _stamp: Callable[..., Any] = stamp) -> Any:
            own = _stamp(self)
            py_file = getattr(self, "_py_file", None)
            if not isinstance(py_file, str) or not os.path.abspath(py_file).startswith(prefix):
                return own
            if not _FINGERPRINT:
                _FINGERPRINT.append(kernel_sources_fingerprint())
            return (own, _FINGERPRINT[0])

        get_source_stamp.sosmc_fingerprint = True  # type: ignore[attr-defined]
        get_source_stamp.__wrapped__ = stamp  # type: ignore[attr-defined]
        cls.get_source_stamp = get_source_stamp
        patched = True
    return patched


if HAVE_NUMBA:  # pragma: no branch
    try:
        from numba.core.caching import IndexDataCacheFile as _IndexDataCacheFile
    except ImportError:  # pragma: no cover - another numba layout
        _IndexDataCacheFile = None
    CACHE_INDEX_LOCKED = _IndexDataCacheFile is not None and _lock_cache_index(_IndexDataCacheFile)
    try:
        from numba.core import caching as _caching

        _locators = [getattr(_caching, n) for n in ("_SourceFileBackedLocatorMixin", "InTreeCacheLocatorFsAgnostic")
                     if hasattr(_caching, n)]  # fmt: skip
    except ImportError:  # pragma: no cover - another numba layout
        _locators = []
    CACHE_STAMP_FINGERPRINTED = _stamp_with_fingerprint(_locators)
else:  # pragma: no cover
    CACHE_INDEX_LOCKED = CACHE_STAMP_FINGERPRINTED = False


# ---------------------------------------------------------------------------
# the first-run compilation notice

#: Printed on stderr once, before the first kernel compiles, when the kernels are not cached yet; ``{dir}`` is
#: :func:`kernel_cache_dirs` (the folders numba caches them in).
COMPILE_NOTICE = "compiling the simulation kernels once, about 30 s (cached in {dir})"

#: Set (to "1") once the notice was printed, so that the worker processes started after it stay quiet.
NOTICE_ENV = "SOSMC_GYM_COMPILE_NOTICE_SHOWN"

_NOTICE_SHOWN = False


def kernel_folders(root: str | None = None) -> list[str]:
    """The folders of the package that hold numba kernels (``sim``, ``controllers``), the env's kernels first.

    A folder counts when one of its ``.py`` files contains ``njit`` (this module excepted), as in
    :func:`kernel_sources_fingerprint`.
    """
    root = root or _PACKAGE_DIR
    found = set()
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in files:
            path = os.path.join(folder, name)
            if name.endswith(".py") and path != os.path.abspath(__file__):
                with open(path, "rb") as f:
                    if b"njit" in f.read():
                        found.add(folder)
                        break
    sim = os.path.join(root, "sim")
    return sorted(found, key=lambda d: (d != sim, d))


def _numba_cache_path(py_file: str) -> str | None:
    """The folder numba caches the kernels of ``py_file`` in: the first of numba's cache locators that takes it.

    numba tries, in order, ``NUMBA_CACHE_DIR`` (as numba read it: ``numba.config.CACHE_DIR``), the
    ``__pycache__`` beside the source when writable, and a user-wide folder (``~/.cache/numba/...``); each
    locator creates its folder and checks that it can write there, as numba does when a kernel is decorated.
    None without numba or with another numba layout.
    """
    if not HAVE_NUMBA:
        return None
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - another numba layout
        return None
    # numba's search order (numba.core.caching.CacheImpl), by the locators' public names
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator", "IPythonCacheLocator",
             "ZipCacheLocator")  # fmt: skip
    for cls in [getattr(caching, n) for n in names if hasattr(caching, n)]:
        try:
            locator = cls.from_function(_numba_cache_path, py_file)
        except Exception:  # a locator that cannot look (numba's own search would fail there as well)
            continue
        if locator is not None:
            return str(locator.get_cache_path())
    return None  # pragma: no cover - numba finds no locator: it does not cache either


def kernel_cache_dirs() -> list[str]:
    """Where numba caches the package's kernels, one folder per :func:`kernel_folders` entry (the env's first).

    ``NUMBA_CACHE_DIR`` (as numba read it at import) gives ``<it>/sim_<hash>`` and ``<it>/controllers_<hash>``;
    otherwise the ``__pycache__`` beside each kernel module where it is writable, else numba's user-wide folder
    (an installed package in a read-only site-packages). Found by numba's own cache locators.
    """
    out = []
    for folder in kernel_folders():
        path = _numba_cache_path(os.path.join(folder, "__init__.py"))
        if path is not None and path not in out:
            out.append(path)
    if not out:  # pragma: no cover - without numba nothing is cached; name the in-tree folder
        out.append(os.path.join(_PACKAGE_DIR, "sim", "__pycache__"))
    return out


def cache_dir() -> str:
    """Where numba caches the env's kernels (``sim/``: the first of :func:`kernel_cache_dirs`); the compile
    marker (:func:`compile_marker`) lives there too."""
    return kernel_cache_dirs()[0]


def _cpu_key() -> str:
    try:
        import llvmlite.binding as llvm

        return f"{llvm.get_host_cpu_name()}|{llvm.get_host_cpu_features().flatten()}"
    except Exception:  # pragma: no cover - another llvmlite
        import platform

        return platform.machine() + "|" + platform.processor()


def compile_marker() -> str | None:
    """Path of this installation's "kernels compiled" marker in :func:`cache_dir` (None without numba).

    The file name is keyed by the package version, numba's version, Python's and the CPU (name and
    features, as numba targets them): another version or machine compiles again, and is announced again.
    """
    if not HAVE_NUMBA:
        return None
    import hashlib
    import sys
    from importlib.metadata import PackageNotFoundError, version

    try:
        pkg = version("sosmc-gym")
    except PackageNotFoundError:  # pragma: no cover - a source tree without metadata
        pkg = "unknown"
    key = "|".join((pkg, _numba.__version__, sys.version.split()[0], _cpu_key()))
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return os.path.join(cache_dir(), f"sosmc_gym-kernels-{digest}.compiled")


def kernels_cached() -> bool:
    """True if :func:`mark_compiled` ran for this installation and machine (or numba is absent: nothing compiles)."""
    path = compile_marker()
    return path is None or os.path.isfile(path)


def mark_compiled() -> None:
    """Write the marker of :func:`compile_marker` (after a successful warm-up); a read-only cache is ignored."""
    path = compile_marker()
    if path is None or os.path.isfile(path):
        return
    try:
        from .files import atomic_write

        os.makedirs(os.path.dirname(path), exist_ok=True)
        atomic_write(path, "the sosmc-gym kernels of this version, numba and CPU are compiled in this cache\n")
    except OSError:  # pragma: no cover - a read-only cache directory
        pass


def announce_compilation(stream: Any = None) -> bool:
    """Print :data:`COMPILE_NOTICE` on ``stream`` (stderr) once per process tree, unless the kernels are cached.

    Returns whether it printed. Called by the numba compile listener before the first compilation of a
    process (a cache miss), and by commands before a warm-up.
    """
    global _NOTICE_SHOWN
    if _NOTICE_SHOWN or os.environ.get(NOTICE_ENV) == "1" or kernels_cached():
        return False
    _NOTICE_SHOWN = True
    os.environ[NOTICE_ENV] = "1"  # inherited by the pool's workers: they stay quiet
    import sys

    print(COMPILE_NOTICE.format(dir=" and ".join(kernel_cache_dirs())), file=stream or sys.stderr, flush=True)
    return True


def _install_compile_listener() -> bool:
    """Announce at numba's first ``numba:compile`` event of this process (numba's public event API).

    numba raises that event only when a signature is not in the on-disk cache, just before compiling it,
    so the notice comes exactly when a compilation is about to happen and never on a cached run.
    """
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - another numba layout
        return False

    class _Notice(event.Listener):
        def on_start(self, ev: Any) -> None:
            data = ev.data if isinstance(ev.data, dict) else {}
            func = getattr(data.get("dispatcher"), "py_func", None)
            if str(getattr(func, "__module__", "")).startswith("sosmc_gym"):  # our kernels only
                announce_compilation()

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", _Notice())
    return True


COMPILE_LISTENER = HAVE_NUMBA and _install_compile_listener()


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
