"""The Ray backend: one Ray task per item on a cluster or a local runtime (:class:`RayBackend`, :func:`init_ray`)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future
from typing import Any, TypeVar

from ...errors import SosmcError
from .base import Backend, Progress, check_timeout, check_workers
from .processes import SINGLE_THREAD_ENV
from .signals import call_with_timeout

R = TypeVar("R")

#: Ray's temporary directory when a local runtime is started (sessions, logs, object spilling).
RAY_TEMP_DIR = "/tmp/ray"

#: Seconds :func:`init_ray` waits for a Ray cluster to answer before it gives up.
RAY_CONNECT_TIMEOUT = 30.0


def _call(fn: Callable[..., R], args: tuple[Any, ...], kwargs: dict[str, Any], timeout: float | None = None) -> R:
    return call_with_timeout(fn, args, kwargs, timeout)


def import_ray() -> Any:
    """Import :mod:`ray`, or raise a ``ModuleNotFoundError`` (``name="ray"``) saying how to install it: the
    command line maps it to exit status 3, one line (a missing optional dependency)."""
    try:
        import ray
    except ImportError as exc:
        raise ModuleNotFoundError(
            "the 'ray' backend needs Ray: pip install 'sosmc-gym[ray]' (or pip install 'ray[tune]')", name="ray"
        ) from exc
    return ray


def check_ray_installed(tune: bool = False) -> None:
    """Refuse the ``ray`` backend without Ray before anything runs or is written (looked up, not imported).

    Parameters
    ----------
    tune : bool
        Also require Ray Tune (the sweeps).

    Raises
    ------
    gymnasium.error.DependencyNotInstalled
        Ray (with Tune if asked) is not installed (the command line's exit status 3, one line).
    """
    import importlib.util

    from gymnasium.error import DependencyNotInstalled

    names = ("ray", "ray.tune") if tune else ("ray",)
    try:
        found = all(importlib.util.find_spec(n) is not None for n in names)
    except (ImportError, ValueError):  # a broken or blocked installation
        found = False
    if not found:
        what = "Ray Tune" if tune else "Ray"
        raise DependencyNotInstalled(f"the 'ray' backend needs {what}: pip install 'sosmc-gym[ray]' (or pip install "
                                     "'ray[tune]'), or run on this machine with --backend local (the default)")


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a Ray address (``host:port``, ``ray://host:port``); None for ``auto``/``local``."""
    if address in ("auto", "local"):
        return None
    rest = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SosmcError(f"a Ray address must be 'auto', 'host:port' or 'ray://host:port', got {address!r}")
    return host, int(port)


def check_reachable(address: str, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """Raise :class:`SosmcError` unless ``host:port`` of ``address`` accepts a TCP connection in ``timeout`` s."""
    hp = _host_port(address)
    if hp is None:
        return
    host, port = hp
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        if isinstance(exc, (TimeoutError, socket.timeout)):
            why = f"no answer within {timeout:g} s"
        else:
            why = " ".join((exc.strerror or str(exc)).split()).lower()
        raise SosmcError(f"cannot connect to the Ray cluster at address={address!r}: {host}:{port}: {why} "
                         "(is the cluster running? 'ray start --head' starts one)") from None


def init_ray(
    address: str | None = None,
    num_cpus: int | None = None,
    temp_dir: str | None = None,
    runtime_env: dict[str, Any] | None = None,
    connect_timeout: float = RAY_CONNECT_TIMEOUT,
) -> bool:
    """Connect to a Ray cluster, or start a local runtime; return True if this call started it.

    Parameters
    ----------
    address : str, optional
        ``"auto"`` (the cluster started on this machine with ``ray start --head``),
        ``"host:6379"`` or ``"ray://host:10001"`` (Ray Client). None: reuse the runtime of
        this process if there is one, else start a local runtime.
    num_cpus : int, optional
        CPUs of a local runtime (default: all). Ignored when joining a cluster.
    temp_dir : str, optional
        Ray's temporary directory for a local runtime (default :data:`RAY_TEMP_DIR`).
    runtime_env : dict, optional
        Ray runtime environment of the job (e.g. ``{"working_dir": "."}`` to ship a
        source checkout to the cluster's nodes). The workers always get
        :data:`SINGLE_THREAD_ENV` in their ``env_vars``.
    connect_timeout : float
        Seconds an ``address`` may take to answer (a TCP connection to its port, then
        ``ray.init``) before :class:`SosmcError` is raised.

    Returns
    -------
    bool
        True if a new local runtime was started (the caller owns it and shuts it down).
    """
    ray = import_ray()
    if ray.is_initialized():
        return False
    check_workers(num_cpus)
    check_timeout("connect_timeout", connect_timeout)
    env = dict(runtime_env or {})
    env["env_vars"] = {**SINGLE_THREAD_ENV, **env.get("env_vars", {})}
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "runtime_env": env,
        "configure_logging": True,
        "logging_level": "warning",
    }
    if address is None:
        # "local" always starts a new runtime (never joins a cluster found on this machine)
        kwargs.update(address="local", num_cpus=num_cpus, _temp_dir=temp_dir or RAY_TEMP_DIR)
        ray.init(**kwargs)
        return True
    t0 = time.monotonic()
    check_reachable(address, connect_timeout)
    kwargs["address"] = address
    _bounded_ray_init(ray, kwargs, address, max(1.0, connect_timeout - (time.monotonic() - t0)))
    return False


def _bounded_ray_init(ray: Any, kwargs: dict[str, Any], address: str, timeout: float) -> None:
    """``ray.init(**kwargs)``, failing with SosmcError if it neither returns nor fails within ``timeout`` s.

    The call runs in a daemon thread (an address that accepts connections but never speaks
    Ray's protocol would otherwise block forever); on timeout the caller gets the error and
    the thread is abandoned (the command exits).
    """
    outcome: dict[str, BaseException | None] = {}

    def target() -> None:
        try:
            ray.init(**kwargs)
            outcome["error"] = None
        except BaseException as exc:  # handed to the caller
            outcome["error"] = exc

    thread = threading.Thread(target=target, name="sosmc-gym-ray-init", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        raise SosmcError(f"cannot connect to the Ray cluster at address={address!r}: ray.init did not finish "
                         f"within {timeout:.0f} s (is it a Ray cluster's address?)")  # fmt: skip
    error = outcome.get("error")
    if isinstance(error, ConnectionError):
        msg = " ".join(str(error).split())
        raise SosmcError(f"cannot connect to the Ray cluster at address={address!r}: {msg}") from error
    if error is not None:
        raise error


class RayBackend(Backend):
    """Ray tasks, one per item, on a cluster or on a local Ray runtime.

    Parameters
    ----------
    address : str, optional
        Cluster to join (see :func:`init_ray`); default: a local runtime (or the one this
        process already runs).
    num_cpus : int, optional
        CPUs of a local runtime (default: all cores).
    num_cpus_per_task : float
        Ray resources each task asks for (1: one simulation per core).
    temp_dir : str, optional
        Ray's temporary directory for a local runtime.
    runtime_env : dict, optional
        Ray runtime environment (see :func:`init_ray`).
    task_timeout : float, optional
        Wall-clock limit of one task [s], enforced inside the task by
        :func:`call_with_timeout` (failing with :class:`TaskTimeout`).
    connect_timeout : float
        Seconds ``address`` may take to answer (see :func:`init_ray`).

    Notes
    -----
    :meth:`shutdown` stops the Ray runtime only if this backend started it; a runtime that
    was already initialized (a test fixture, ``ray.init`` in a notebook) is left running.
    Exceptions raised by a task come back as :class:`ray.exceptions.RayTaskError`, which is
    also an instance of the original exception's class.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        num_cpus: int | None = None,
        num_cpus_per_task: float = 1.0,
        temp_dir: str | None = None,
        runtime_env: dict[str, Any] | None = None,
        task_timeout: float | None = None,
        connect_timeout: float = RAY_CONNECT_TIMEOUT,
    ) -> None:
        if not num_cpus_per_task > 0:
            raise SosmcError(f"num_cpus_per_task must be > 0, got {num_cpus_per_task!r} [CPUs]")
        check_timeout("task_timeout", task_timeout)
        self._ray = import_ray()
        self.address = address
        self.task_timeout = None if task_timeout is None else float(task_timeout)
        self._owns_runtime = init_ray(address, num_cpus, temp_dir, runtime_env, connect_timeout)
        self._remote = self._ray.remote(num_cpus=num_cpus_per_task, max_retries=3)(_call)
        self._closed = False

    @property
    def parallelism(self) -> int:
        """CPUs of the Ray cluster (all nodes)."""
        return max(1, int(self._ray.cluster_resources().get("CPU", 1)))

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("cannot submit to a backend after shutdown()")

    def submit(self, fn: Callable[..., R], /, *args: Any, **kwargs: Any) -> Future[R]:
        """Schedule ``fn(*args, **kwargs)`` as a Ray task; a :class:`concurrent.futures.Future`."""
        self._check_open()
        return self._remote.remote(fn, args, kwargs, self.task_timeout).future()  # type: ignore[no-any-return]

    def map_unordered(
        self, fn: Callable[..., R], items: Iterable[Any], progress: Progress | None = None, star: bool = False
    ) -> Iterator[tuple[int, R]]:
        """See :meth:`Backend.map_unordered`; waits on the object references with :func:`ray.wait`."""
        self._check_open()
        ray = self._ray
        refs = {}
        for i, it in enumerate(items):
            args = tuple(it) if star else (it,)
            refs[self._remote.remote(fn, args, {}, self.task_timeout)] = i
        total = len(refs)
        pending = list(refs)
        done = 0
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    result = ray.get(ref)
                    done += 1
                    if progress is not None:
                        progress(done, total)
                    yield refs[ref], result
        finally:
            for ref in pending:
                ray.cancel(ref)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Release the backend; stops the Ray runtime if this backend started it (idempotent)."""
        del wait, cancel_futures  # Ray tasks finish or are cancelled with the runtime.
        if self._closed:
            return
        self._closed = True
        if self._owns_runtime and self._ray.is_initialized():
            self._ray.shutdown()

    def describe(self) -> dict[str, Any]:
        """Backend name, cluster address, Ray version, CPUs and alive nodes."""
        ray = self._ray
        nodes = [n for n in ray.nodes() if n.get("Alive")] if ray.is_initialized() else []
        return {
            "backend": self.name,
            "address": self.address or "local runtime",
            "ray_version": ray.__version__,
            "cpus": self.parallelism if ray.is_initialized() else None,
            "nodes": len(nodes),
        }
