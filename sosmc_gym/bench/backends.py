"""Execution backends: run many independent tasks on this machine's cores or on a Ray cluster.

Every long job of sosmc-gym (the paper reproduction, the leaderboard, robustness maps) is a
batch of independent tasks, each a pure function of its arguments and seeds (a simulation
with a fixed plant, controller and ``env.reset`` seed). A :class:`Backend` runs such a batch:

- ``"local"`` (:class:`LocalBackend`, the default, needs no Ray): a pool of worker processes
  over the machine's cores (``spawn`` start method, one BLAS/OpenMP thread per worker, set in
  the environment the workers inherit); ``workers=1`` runs every task in the calling process,
  which is the easiest to debug;
- ``"ray"`` (:class:`RayBackend`, ``pip install 'sosmc-gym[ray]'``): one Ray task per item on
  an existing cluster (``address="auto"`` or ``"ray://host:10001"``) or, by default, on a
  local Ray runtime started for the job and shut down by :meth:`Backend.shutdown`.

Both are :class:`concurrent.futures.Executor`\\ s, so code written against ``submit`` and
:func:`concurrent.futures.as_completed` runs on either unchanged, and both add

- :meth:`Backend.map_unordered`: ``(index, result)`` pairs as the tasks finish, and
- :meth:`Backend.map`: the results in input order (a list),

each with an optional ``progress(done, total)`` callback. Because a task is a pure function
of its arguments, the results do not depend on the backend, the number of workers or the
completion order (``tests/test_backends.py`` checks local == ray to the bit).

>>> from sosmc_gym.bench.backends import make_backend
>>> with make_backend("local", workers=1) as backend:
...     backend.map(abs, [-1, 2, -3])
[1, 2, 3]

Tasks must be picklable: module-level functions and arguments made of plain data or
dataclasses (lambdas work on Ray, which uses cloudpickle, but not on the local pool). On a
multi-node Ray cluster every node needs sosmc-gym installed (the same version); see
``docs/ray.md`` ("Starting a cluster").

Reliability of the local pool (``tests/test_reliability.py``)
--------------------------------------------------------------
- **A task never takes the pool down.** Each worker runs one task at a time. A task that
  raises (even ``SystemExit`` or ``KeyboardInterrupt``, delivered as :class:`TaskAborted`)
  fails its own future; a worker that dies (``os._exit``, a segfault, a signal) fails the
  one task it was running with :class:`WorkerDied` (a
  :class:`~concurrent.futures.process.BrokenProcessPool`) and is replaced; the other tasks
  carry on.
- **A task never hangs the pool.** With ``task_timeout`` (seconds of wall-clock time from
  the moment a worker starts the task), a task that is still running is ended by killing its
  worker (so even code stuck outside the interpreter stops), its future fails with
  :class:`TaskTimeout` (``"timeout after N s"``) and a new worker takes the next task (the
  clock starts when the worker reports that it started the task; spawning the worker and
  loading the task's modules may take another :data:`STARTUP_ALLOWANCE` seconds). A new
  worker of a pool with a ``task_timeout`` first loads the compiled simulation kernels
  (:func:`warm_simulation_kernels`, about a second in a fresh process), also before that
  clock starts, so a fresh worker's first episode is timed like any other. In the
  calling process (``workers=1``) the timeout is a ``SIGALRM`` timer that raises into the
  task (main thread of a POSIX process); where no such timer can be set, the task runs in one
  worker process instead, so that it can be killed. On Ray the timer runs inside the task.
- **A broken pool fails fast.** If the pool itself fails (a worker process cannot be
  started: ``EAGAIN``, ``ENOMEM``, the ``spawn`` start method run from a script without
  ``if __name__ == "__main__":``), every queued and running task fails with
  :class:`PoolFailed` (``"the worker pool failed: <cause>"``) and so does every later
  ``submit``; nothing waits forever.
- **Workers never outlive the caller.** A worker dies with its parent: on Linux through
  ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, everywhere through a thread that waits on
  :func:`multiprocessing.parent_process`'s sentinel (it wakes when the parent is gone, even
  after ``SIGKILL``). Workers ignore ``SIGINT`` (a Ctrl-C in the terminal reaches the whole
  process group; the parent handles it and ends the pool). Leaving a ``with`` block on an
  exception, :meth:`Backend.terminate`, and the interpreter's exit kill the workers at once
  instead of waiting for their tasks. :func:`handle_signals` turns ``SIGTERM`` (and
  ``SIGINT``) into :class:`Interrupted` in the main thread, so that a terminated command
  unwinds through those ``with`` blocks.
- **Nor do the processes their tasks start.** On POSIX every worker leads its own process
  group, and whenever the pool ends a worker (its tasks done, a timeout, a kill, the pool's
  end) it kills that whole group with ``SIGKILL``: a policy's ``subprocess.Popen`` children die
  with the worker instead of holding the caller's pipes open (one that makes itself a session
  leader, ``start_new_session=True``, leaves the group and is not followed). In the calling
  process (``workers=1``, or a command that builds a policy before the run),
  :func:`ending_children` ends the children a block started.
- **A Ray address that does not answer fails in bounded time**: :func:`init_ray` first opens
  a TCP connection to ``host:port`` (at most ``connect_timeout`` seconds, default
  :data:`RAY_CONNECT_TIMEOUT`), then gives ``ray.init`` the rest of that time.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
import weakref
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, InvalidStateError, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from multiprocessing import get_context
from multiprocessing.connection import wait as wait_ready
from multiprocessing.reduction import ForkingPickler
from typing import Any, TypeVar

from ..errors import SosmcError

R = TypeVar("R")

#: Names accepted by :func:`make_backend` (and ``--backend``).
BACKENDS = ("local", "ray")

#: Ray's temporary directory when a local runtime is started (sessions, logs, object spilling).
RAY_TEMP_DIR = "/tmp/ray"

#: Seconds :func:`init_ray` waits for a Ray cluster to answer before it gives up.
RAY_CONNECT_TIMEOUT = 30.0

#: Environment variables set in every worker: single-threaded math (no oversubscription of
#: the cores, results independent of the thread count).
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}

#: ``progress(done, total)``: called after each finished task.
Progress = Callable[[int, int], None]

#: Seconds a worker may take to exit after it was asked to (then it is killed).
_EXIT_GRACE = 2.0

#: Seconds a worker may take, beyond ``task_timeout``, to start a task it was sent (spawn the
#: process, import the modules of the task's arguments); the task's own clock starts after that.
STARTUP_ALLOWANCE = 120.0

#: The message a worker sends when it starts running a task.
_STARTED = b"started"


# ---------------------------------------------------------------------------
# failures of a task that are not the task's own exception


class WorkerDied(BrokenProcessPool):
    """The worker process running a task ended (``os._exit``, a crash, a signal); it was replaced.

    Attributes
    ----------
    exitcode : int or None
        The worker's exit code (negative: killed by that signal).
    """

    def __init__(self, message: str, exitcode: int | None = None) -> None:
        super().__init__(message)
        self.exitcode = exitcode

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.exitcode))


class PoolFailed(BrokenProcessPool):
    """The local pool itself failed (e.g. a worker process could not be started); it accepts no more tasks.

    Every task that was queued or running then fails with it (its ``__cause__`` is the
    original exception), and so does every later :meth:`LocalBackend.submit`.
    """


class TaskTimeout(TimeoutError):
    """A task ran longer than its backend's ``task_timeout``; it was stopped.

    Attributes
    ----------
    timeout : float
        The limit [s].
    """

    def __init__(self, timeout: float) -> None:
        super().__init__(f"timeout after {timeout:g} s")
        self.timeout = timeout

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.timeout,))


class TaskAborted(RuntimeError):
    """A task in a worker raised ``SystemExit``, ``KeyboardInterrupt`` or another non-``Exception``."""


class RemoteTaskError(RuntimeError):
    """A task's outcome could not be sent between the processes (e.g. an unpicklable result)."""


class Interrupted(KeyboardInterrupt):
    """``SIGINT`` or ``SIGTERM`` received while :func:`handle_signals` was active.

    Attributes
    ----------
    signum : int
        The signal.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


class _Alarm(BaseException):
    """Raised into an in-process task by the ``SIGALRM`` timer of :func:`call_with_timeout`."""


class _RemoteTraceback(Exception):
    """The traceback of a task's exception in its worker (set as the exception's ``__cause__``)."""

    def __init__(self, tb: str) -> None:
        super().__init__(tb)
        self.tb = tb

    def __str__(self) -> str:
        return f'\n"""\n{self.tb}"""'


def must_propagate(exc: BaseException) -> bool:
    """True for exceptions a task must never record as its own failure.

    These are :class:`Interrupted` (the user's Ctrl-C or a ``SIGTERM`` of the run) and the
    in-process timeout of :func:`call_with_timeout`: code that catches ``BaseException`` to
    record a policy's failure (the leaderboard's episodes) re-raises them.
    """
    return isinstance(exc, (Interrupted, _Alarm))


# ---------------------------------------------------------------------------
# signals and the in-process timeout


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def alarm_available() -> bool:
    """True if :func:`call_with_timeout` can time a task here (main thread, POSIX, no timer set)."""
    if not (_in_main_thread() and hasattr(signal, "setitimer") and hasattr(signal, "SIGALRM")):
        return False
    return signal.getitimer(signal.ITIMER_REAL)[0] == 0.0


def _on_alarm(signum: int, frame: Any) -> None:
    raise _Alarm()


def call_with_timeout(fn: Callable[..., R], args: tuple[Any, ...], kwargs: dict[str, Any], timeout: float | None) -> R:
    """``fn(*args, **kwargs)``, stopped after ``timeout`` seconds with :class:`TaskTimeout`.

    The limit is a ``SIGALRM`` timer that raises into ``fn`` (as a ``BaseException``, so that
    ``except Exception`` in ``fn`` does not swallow it); it works in the main thread of a
    POSIX process, for code that returns to the interpreter (``time.sleep`` and Python loops
    do; a C extension that never does cannot be stopped this way: use a worker process).
    Where no timer can be set (:func:`alarm_available` is False) or ``timeout`` is None,
    ``fn`` runs without a limit.
    """
    if timeout is None or not alarm_available():
        return fn(*args, **kwargs)
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    try:
        try:
            signal.setitimer(signal.ITIMER_REAL, timeout)
            return fn(*args, **kwargs)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
    except _Alarm:
        raise TaskTimeout(timeout) from None
    finally:
        signal.signal(signal.SIGALRM, previous)


@contextmanager
def handle_signals(signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """Raise :class:`Interrupted` in the main thread on each of ``signals`` (then restore the handlers).

    A command wraps its run in it, so that ``SIGTERM`` unwinds like Ctrl-C: the pools'
    ``with`` blocks kill their workers, claimed result directories are released. Outside the
    main thread it does nothing (signals are delivered to the main thread only).
    """
    if not _in_main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Interrupted(signum)

    previous = {}
    try:
        for sig in signals:
            previous[sig] = signal.signal(sig, handler)
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


# ---------------------------------------------------------------------------
# the local pool


def default_workers() -> int:
    """The CPUs this process may run on (the local backend's default pool size)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


_ENV_LOCK = threading.Lock()


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Set :data:`SINGLE_THREAD_ENV` (where unset) while worker processes are spawned.

    A spawned worker imports numpy before any code of ours runs in it, so the variables must
    be in the environment it inherits; the parent's environment is restored afterwards.
    """
    with _ENV_LOCK:
        saved = {var: os.environ.get(var) for var in SINGLE_THREAD_ENV}
        try:
            for var, value in SINGLE_THREAD_ENV.items():
                os.environ.setdefault(var, value)
            yield
        finally:
            for var, value in saved.items():
                if value is None:
                    os.environ.pop(var, None)
                else:
                    os.environ[var] = value


def _call(fn: Callable[..., R], args: tuple[Any, ...], kwargs: dict[str, Any], timeout: float | None = None) -> R:
    return call_with_timeout(fn, args, kwargs, timeout)


def _check_workers(workers: int | None) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SosmcError(f"workers must be an integer >= 1 or None (all cores), got {workers!r}")


def _check_timeout(name: str, value: float | None) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
        raise SosmcError(f"{name} must be a finite number of seconds > 0 or None, got {value!r} [s]")


def _exit_text(code: int | None) -> str:
    if code is None:
        return "exit code unknown"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _die_with_parent() -> None:
    """In a worker: end this process as soon as its parent is gone (see the module docstring)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover - no usable libc
            pass
    parent = multiprocessing.parent_process()
    if parent is None:  # pragma: no cover - not started by multiprocessing
        return
    if parent.pid is not None and os.name == "posix" and os.getppid() != parent.pid:
        os._exit(1)  # the parent died before the death signal was armed

    def watch(sentinel: Any) -> None:
        with contextlib.suppress(OSError, ValueError):
            wait_ready([sentinel])  # readable (EOF) once the parent is gone
        os._exit(1)

    threading.Thread(target=watch, args=(parent.sentinel,), name="sosmc-gym-parent-watch", daemon=True).start()


def _lead_own_group() -> None:
    """In a worker: become the leader of a new process group, which the processes its tasks start inherit."""
    if hasattr(os, "setpgid"):
        with contextlib.suppress(OSError):
            os.setpgid(0, 0)


def _end_group(pid: int | None) -> None:
    """Kill (``SIGKILL``) the process group led by the worker ``pid``, if it leads one: it and its tasks' children.

    Only while ``pid`` is this process's child and not yet reaped (a live process or a zombie), so that the
    number cannot belong to another process by then.
    """
    if pid is None or not hasattr(os, "killpg"):
        return
    try:
        os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)  # ChildProcessError once reaped
        if os.getpgid(pid) == pid:
            os.killpg(pid, signal.SIGKILL)
    except (ChildProcessError, ProcessLookupError, PermissionError):
        pass


def _child_pids() -> set[int]:
    """Process ids of this process's children (from ``/proc``; empty where there is none)."""
    out: set[int] = set()
    with contextlib.suppress(OSError):
        for task in os.scandir(f"/proc/{os.getpid()}/task"):
            with contextlib.suppress(OSError, ValueError), open(os.path.join(task.path, "children")) as fh:
                out.update(int(pid) for pid in fh.read().split())
    return out


@contextmanager
def ending_children() -> Iterator[None]:
    """End (``SIGKILL``, and reap) the child processes started in the block that are still running at its end.

    For code that runs a policy in the calling process (a command's check that a ``--policy`` builds, or a
    pool with ``workers=1``): a child process the policy started, and the process group it leads if it was
    started in one of its own, does not outlive the command. The multiprocessing resource tracker and live
    :mod:`multiprocessing` children (another pool's workers) are left alone. Linux only (the children are
    read from ``/proc``); elsewhere nothing is done.
    """
    before = _child_pids()
    try:
        yield
    finally:
        from multiprocessing import resource_tracker

        keep = before | {p.pid for p in multiprocessing.active_children()}
        keep.add(getattr(getattr(resource_tracker, "_resource_tracker", None), "_pid", None) or -1)
        for pid in sorted(_child_pids() - keep):
            try:
                if os.getpgid(pid) == pid:  # it leads its own group (start_new_session, process_group=0)
                    os.killpg(pid, signal.SIGKILL)
                os.kill(pid, signal.SIGKILL)
            except OSError:  # gone already, or not ours to end
                continue
            with contextlib.suppress(ChildProcessError, OSError):
                os.waitpid(pid, 0)  # SIGKILL ends it at once; reaped, it leaves no zombie behind


def _reply(conn: Any, ok: bool, value: Any, tb: str | None) -> None:
    try:
        data = ForkingPickler.dumps((ok, value, tb))
    except Exception as exc:  # an unpicklable result or exception
        what = "result" if ok else f"exception {type(value).__name__}: {value}"
        err = RemoteTaskError(f"the task's {what} could not be sent back: {type(exc).__name__}: {exc}")
        data = ForkingPickler.dumps((False, err, tb))
    try:
        conn.send_bytes(data)
    except OSError:  # the parent is gone
        os._exit(1)


def warm_simulation_kernels() -> None:
    """Load the compiled simulation kernels in this process: one episode of each reference controller.

    numba loads a kernel's cached machine code on its first call (about a second in a fresh
    process, against a few hundredths of a second for a warm episode); a worker of a pool with
    a ``task_timeout`` calls this before its first task, so that the load is not counted
    against that task's clock (:attr:`LocalBackend.warmup`).
    """
    from ..controllers.base import AdaptiveSOSMC, Kelly
    from ..envs.evaluation import evaluate

    for controller in (AdaptiveSOSMC(), Kelly()):
        evaluate(controller, seed=0)


def _worker_main(conn: Any, warmup: Callable[[], Any] | None = None) -> None:
    """A worker process: run ``warmup()``, then the tasks sent on ``conn``, one at a time, until None or EOF."""
    _lead_own_group()  # before any task: the processes the tasks start are in this group, ended with it
    _die_with_parent()
    with contextlib.suppress(ValueError, OSError):
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if warmup is not None:
        # before the first task's clock starts; a warm-up that fails only costs its time (the
        # task then meets the same problem and reports it as its own)
        with contextlib.suppress(Exception):
            warmup()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        except BaseException as exc:  # the task could not be unpickled here (e.g. its module is missing)
            _reply(conn, False, RemoteTaskError(f"the task could not be loaded in the worker: "
                                                f"{type(exc).__name__}: {exc}"), traceback.format_exc())  # fmt: skip
            continue
        if msg is None:
            return
        fn, args, kwargs = msg
        try:
            conn.send_bytes(_STARTED)  # the task's clock starts now
        except OSError:
            os._exit(1)
        try:
            value, ok, tb = fn(*args, **kwargs), True, None
        except BaseException as exc:  # every outcome goes back to the parent
            tb = traceback.format_exc()
            ok = False
            value = exc if isinstance(exc, Exception) else TaskAborted(f"the task raised {type(exc).__name__}: {exc}")
        _reply(conn, ok, value, tb)
        del msg, fn, args, kwargs, value


class _Item:
    """A submitted task of the pool."""

    __slots__ = ("args", "fn", "future", "kwargs", "started")

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
        self.fn, self.args, self.kwargs = fn, args, kwargs
        self.future: Future[Any] = Future()
        self.started = False  # future set running


class _Worker:
    """A worker process, the parent's end of its pipe, and the task it runs (if any)."""

    __slots__ = ("conn", "item", "process", "running", "since")

    def __init__(self, process: Any, conn: Any) -> None:
        self.process, self.conn = process, conn
        self.item: _Item | None = None
        self.since = 0.0  # time.monotonic() when the task was sent, then when it started
        self.running = False  # the worker said it started the task


#: Live pools, terminated at interpreter exit (before multiprocessing joins its children).
_LIVE_POOLS: weakref.WeakSet[LocalBackend] = weakref.WeakSet()


@atexit.register
def _terminate_live_pools() -> None:  # pragma: no cover - runs at interpreter exit
    for pool in list(_LIVE_POOLS):
        pool.terminate()


class Backend(Executor):
    """Common interface of the execution backends (a :class:`concurrent.futures.Executor`).

    Subclasses implement :meth:`submit`, :meth:`shutdown`, :attr:`parallelism` and
    :meth:`describe`; :meth:`map_unordered` and :meth:`map` are built on ``submit``
    (:class:`RayBackend` overrides ``map_unordered`` with :func:`ray.wait`).
    Use it as a context manager so that the pool or the Ray runtime is released: leaving
    the block normally waits for the submitted tasks, leaving it on an exception (an error,
    Ctrl-C, :class:`Interrupted`) calls :meth:`terminate`.
    """

    #: Backend name (an entry of :data:`BACKENDS`).
    name: str = ""

    @property
    def parallelism(self) -> int:
        """How many tasks run at once (worker processes, or CPUs of the Ray cluster)."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """JSON-friendly provenance: backend name, parallelism and (Ray) the cluster."""
        raise NotImplementedError

    def terminate(self) -> None:
        """Stop now: cancel the queued tasks and stop the running ones (idempotent)."""
        self.shutdown(wait=False, cancel_futures=True)

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool:
        if exc_type is None:
            self.shutdown(wait=True)
        else:
            self.terminate()
        return False

    def map_unordered(
        self, fn: Callable[..., R], items: Iterable[Any], progress: Progress | None = None, star: bool = False
    ) -> Iterator[tuple[int, R]]:
        """Run ``fn(item)`` for every item; yield ``(index, result)`` as the tasks finish.

        Parameters
        ----------
        fn : callable
            A picklable, pure function (module level for the local backend).
        items : iterable
            Its arguments, one task per item (all submitted at once).
        progress : callable, optional
            ``progress(done, total)`` after each finished task.
        star : bool
            Call ``fn(*item)`` instead of ``fn(item)``.

        Yields
        ------
        (int, object)
            The item's position in ``items`` and ``fn``'s result. An exception raised by a
            task is re-raised here (the other tasks are cancelled where possible).
        """
        work = list(items)
        total = len(work)
        futures = {(self.submit(fn, *it) if star else self.submit(fn, it)): i for i, it in enumerate(work)}
        done = 0
        try:
            for fut in as_completed(futures):
                result = fut.result()
                done += 1
                if progress is not None:
                    progress(done, total)
                yield futures[fut], result
        finally:
            for fut in futures:
                fut.cancel()

    def map(  # type: ignore[override]
        self,
        fn: Callable[..., R],
        *iterables: Iterable[Any],
        timeout: float | None = None,
        chunksize: int = 1,
        progress: Progress | None = None,
    ) -> list[R]:
        """``[fn(*args) for args in zip(*iterables)]``, computed on the backend, in input order.

        Like :meth:`concurrent.futures.Executor.map` (several iterables are zipped), but it
        returns a list once every task has finished and takes a ``progress(done, total)``
        callback. ``timeout`` and ``chunksize`` are accepted for compatibility and ignored
        (the per-task limit is the backend's ``task_timeout``).
        """
        del timeout, chunksize  # Unused: every task is submitted at once.
        if not iterables:
            raise SosmcError("map needs at least one iterable of arguments")
        args = list(zip(*iterables, strict=False))  # Executor.map: the shortest iterable ends it
        out: list[Any] = [None] * len(args)
        for i, result in self.map_unordered(fn, args, progress=progress, star=True):
            out[i] = result
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(parallelism={self.parallelism})"


class LocalBackend(Backend):
    """A pool of worker processes on this machine (``spawn``; single-threaded workers).

    Parameters
    ----------
    workers : int, optional
        Worker processes (default: every core this process may use). ``1`` runs each task
        in the calling process, when it is submitted (see ``in_process``).
    task_timeout : float, optional
        Wall-clock limit of one task [s], from the moment a worker starts it; a task still
        running then is stopped (its worker killed and replaced) and its future fails with
        :class:`TaskTimeout`. None: no limit.
    in_process : bool, optional
        Run the tasks in the calling process (default: ``workers == 1``). With a
        ``task_timeout`` where :func:`alarm_available` is False, tasks run in a worker
        process anyway.
    warmup : bool or callable, optional
        Run in each new worker process before it takes its first task, outside that task's
        clock (within :data:`STARTUP_ALLOWANCE`): a picklable module-level callable, True for
        :func:`warm_simulation_kernels`, False for nothing. Default: the kernels are warmed
        when ``task_timeout`` is set (a fresh worker's first episode would otherwise spend
        about a second loading them), not otherwise.

    Notes
    -----
    See the module docstring for what happens when a task raises, hangs or kills its
    worker, and how the workers die with their parent.

    Why not :class:`concurrent.futures.ProcessPoolExecutor`: it cannot tell which task killed a
    worker (a dead worker breaks the whole executor and fails every pending future), cannot end
    one task that runs past its time limit, and can only be terminated at once by reading its
    private attributes. The benchmark needs all three (a stuck or crashing policy is that
    policy's recorded failure, and workers must die with the command), so this pool keeps one
    task per worker, over plain :mod:`multiprocessing` pipes with the ``spawn`` start method.
    """

    name = "local"

    def __init__(self, workers: int | None = None, task_timeout: float | None = None, *,
                 in_process: bool | None = None, warmup: bool | Callable[[], Any] | None = None) -> None:  # fmt: skip
        _check_workers(workers)
        _check_timeout("task_timeout", task_timeout)
        if warmup is None:
            warmup = task_timeout is not None
        if not (isinstance(warmup, bool) or callable(warmup)):
            raise TypeError(f"warmup must be a bool, a callable or None, got {type(warmup).__name__}")
        self.workers = default_workers() if workers is None else workers
        self.task_timeout = None if task_timeout is None else float(task_timeout)
        self.in_process = self.workers == 1 if in_process is None else bool(in_process)
        self._lock = threading.Lock()
        self._closed = False
        self._queue: deque[_Item] = deque()
        self._pool: list[_Worker] = []
        self._thread: threading.Thread | None = None
        self._wake_r: Any = None
        self._wake_w: Any = None
        self._ctx = get_context("spawn")
        self._spawned = 0
        #: what each new worker runs before its first task (None: nothing)
        self.warmup: Callable[[], Any] | None = (warm_simulation_kernels if warmup is True else warmup) or None
        self._failure: BaseException | None = None  # why the manager thread stopped (the pool is broken)

    @property
    def parallelism(self) -> int:
        """Worker processes."""
        return self.workers

    def worker_pids(self) -> list[int]:
        """Process ids of the live worker processes (empty when running in-process)."""
        with self._lock:
            return [w.process.pid for w in self._pool if w.process.pid is not None]

    # -- submitting --------------------------------------------------------

    def submit(self, fn: Callable[..., R], /, *args: Any, **kwargs: Any) -> Future[R]:
        """Schedule ``fn(*args, **kwargs)``; in-process (already done) when :attr:`in_process`."""
        if self.in_process and (self.task_timeout is None or alarm_available()):
            if self._closed:
                raise RuntimeError("cannot submit to a backend after shutdown()")
            fut: Future[R] = Future()
            fut.set_running_or_notify_cancel()
            try:
                result = call_with_timeout(fn, args, kwargs, self.task_timeout)
            except Exception as exc:  # delivered through the future, like a pool
                fut.set_exception(exc)
            else:
                fut.set_result(result)
            return fut
        item = _Item(fn, args, kwargs)
        with self._lock:
            if self._failure is not None:
                raise self._failed_error()
            if self._closed:
                raise RuntimeError("cannot submit to a backend after shutdown()")
            self._queue.append(item)
            if self._thread is None:
                self._wake_r, self._wake_w = self._ctx.Pipe(duplex=False)
                self._thread = threading.Thread(target=self._manage, name="sosmc-gym-pool", daemon=True)
                self._thread.start()
                _LIVE_POOLS.add(self)
        self._wake()
        return item.future

    def _wake(self) -> None:
        w = self._wake_w
        if w is not None:
            with contextlib.suppress(OSError):
                w.send_bytes(b"")

    # -- the manager thread ------------------------------------------------

    def _spawn(self) -> _Worker:
        parent_end, child_end = self._ctx.Pipe(duplex=True)
        self._spawned += 1
        proc = self._ctx.Process(target=_worker_main, args=(child_end, self.warmup),
                                 name=f"sosmc-gym-worker-{self._spawned}")  # fmt: skip
        try:
            with _single_threaded_children():
                proc.start()
        except BaseException:
            parent_end.close()
            child_end.close()
            raise
        child_end.close()
        worker = _Worker(proc, parent_end)
        self._pool.append(worker)
        return worker

    def _retire(self, worker: _Worker, kill: bool = False) -> int | None:
        """Remove ``worker`` from the pool (killing it first if asked); its exit code. Its task is not touched."""
        if worker in self._pool:
            self._pool.remove(worker)
        if kill:
            _end_group(worker.process.pid)
            with contextlib.suppress(OSError, ValueError, AttributeError):
                worker.process.kill()
        with contextlib.suppress(OSError, ValueError):
            wait_ready([worker.process.sentinel], _EXIT_GRACE)  # ended, not reaped yet
        _end_group(worker.process.pid)  # what its tasks started and left running
        worker.process.join(_EXIT_GRACE)
        if worker.process.is_alive():  # pragma: no cover - a worker that ignores its end
            with contextlib.suppress(OSError, ValueError):
                worker.process.kill()
            worker.process.join(_EXIT_GRACE)
        code = worker.process.exitcode
        with contextlib.suppress(OSError):
            worker.conn.close()
        with contextlib.suppress(ValueError):
            worker.process.close()
        return code

    def _dispatch(self) -> None:
        """Hand queued tasks to idle workers (spawning up to :attr:`workers`). Lock held."""
        while self._queue:
            worker = next((w for w in self._pool if w.item is None), None)
            if worker is None:
                if len(self._pool) >= self.workers:
                    return
                worker = self._spawn()
            item = self._queue.popleft()
            if not item.started:
                if not item.future.set_running_or_notify_cancel():
                    continue  # cancelled while queued
                item.started = True
            try:
                data = ForkingPickler.dumps((item.fn, item.args, item.kwargs))
            except Exception as exc:  # the task cannot be pickled: its own failure
                item.future.set_exception(exc)
                continue
            try:
                worker.conn.send_bytes(data)
            except OSError:  # the idle worker died: retire it, the task goes first again
                self._queue.appendleft(item)
                self._retire(worker, kill=True)
                continue
            worker.item, worker.since, worker.running = item, time.monotonic(), False

    def _collect(self, worker: _Worker, ready: list[Any]) -> None:
        """Read a finished task's outcome, or notice that ``worker`` died. Lock held."""
        item = worker.item
        if item is not None and worker.conn in ready:
            try:
                data = worker.conn.recv_bytes()
                if data == _STARTED:
                    worker.since, worker.running = time.monotonic(), True
                    if not worker.conn.poll():
                        return
                    data = worker.conn.recv_bytes()
                ok, value, tb = ForkingPickler.loads(data)
            except (EOFError, OSError):
                pass  # the worker died: handled below
            except Exception as exc:  # the outcome could not be unpickled here
                worker.item = None
                item.future.set_exception(RemoteTaskError(
                    f"the task's outcome could not be read back: {type(exc).__name__}: {exc}"))  # fmt: skip
                return
            else:
                worker.item = None
                if ok:
                    item.future.set_result(value)
                else:
                    if tb and isinstance(value, BaseException):
                        value.__cause__ = _RemoteTraceback(tb)
                    item.future.set_exception(value)
                return
        if worker.process.sentinel in ready or wait_ready([worker.process.sentinel], 0):  # ended (not reaped)
            pid = worker.process.pid
            code = self._retire(worker)
            if item is not None:
                worker.item = None
                item.future.set_exception(WorkerDied(
                    f"the worker process (pid {pid}) died while running the task ({_exit_text(code)})", code))

    def _enforce_timeouts(self) -> float | None:
        """Stop tasks over :attr:`task_timeout`; return seconds until the next deadline. Lock held."""
        if self.task_timeout is None:
            return None
        now = time.monotonic()
        nearest = None
        for worker in list(self._pool):
            item = worker.item
            if item is None:
                continue
            limit = self.task_timeout if worker.running else self.task_timeout + STARTUP_ALLOWANCE
            left = worker.since + limit - now
            if left > 0:
                nearest = left if nearest is None else min(nearest, left)
                continue
            worker.item = None
            self._retire(worker, kill=True)
            item.future.set_exception(TaskTimeout(self.task_timeout))
        return nearest

    def _manage(self) -> None:
        """The manager thread: dispatch, collect, time out, replace workers; stop them at the end."""
        try:
            while True:
                with self._lock:
                    self._dispatch()
                    timeout = self._enforce_timeouts()
                    busy = [w for w in self._pool if w.item is not None]
                    if self._closed and not self._queue and not busy:
                        return
                    waitables = [self._wake_r, *[w.conn for w in busy], *[w.process.sentinel for w in self._pool]]
                ready = wait_ready(waitables, timeout)
                with self._lock:
                    if self._wake_r in ready:
                        while self._wake_r.poll():
                            self._wake_r.recv_bytes()
                    for worker in list(self._pool):
                        self._collect(worker, ready)
        except BaseException as exc:  # the pool cannot go on (e.g. no worker could be started)
            self._fail(exc)
        finally:
            self._stop_workers()

    def _failed_error(self) -> PoolFailed:
        cause = self._failure
        err = PoolFailed(f"the worker pool failed: {type(cause).__name__}: {cause}")
        err.__cause__ = cause
        return err

    def _fail(self, exc: BaseException) -> None:
        """The manager thread raised ``exc``: fail every queued and running task with :class:`PoolFailed`."""
        with self._lock:
            self._failure = exc
            self._closed = True
            items = [*self._queue, *(w.item for w in self._pool if w.item is not None)]
            self._queue.clear()
        for item in items:
            if not item.started and not item.future.set_running_or_notify_cancel():
                continue  # cancelled while queued
            item.started = True
            with contextlib.suppress(InvalidStateError):
                item.future.set_exception(self._failed_error())

    def _stop_workers(self) -> None:
        with self._lock:
            workers, self._pool = list(self._pool), []
            items = [w.item for w in workers if w.item is not None]
            queued, self._queue = list(self._queue), deque()
        for w in workers:
            with contextlib.suppress(OSError):
                w.conn.send_bytes(ForkingPickler.dumps(None))
        deadline = time.monotonic() + _EXIT_GRACE
        for w in workers:
            ended = False
            with contextlib.suppress(OSError, ValueError):
                ended = bool(wait_ready([w.process.sentinel], max(0.0, deadline - time.monotonic())))
            self._retire(w, kill=not ended)
        for item in items:
            if not item.future.done():
                item.future.set_exception(WorkerDied("the pool was terminated while the task ran"))
        for item in queued:
            item.future.cancel()
        _LIVE_POOLS.discard(self)

    # -- ending ------------------------------------------------------------

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """No more submissions; the queued tasks still run (unless ``cancel_futures``); idempotent.

        ``wait``: return once every task has finished and the workers have exited.
        """
        with self._lock:
            self._closed = True
            if cancel_futures:
                for item in self._queue:
                    item.future.cancel()
                self._queue.clear()
            thread = self._thread
        self._wake()
        if wait and thread is not None and thread is not threading.current_thread():
            thread.join()

    def terminate(self) -> None:
        """Stop at once: cancel the queued tasks, kill the workers (their tasks fail with WorkerDied)."""
        with self._lock:
            self._closed = True
            for item in self._queue:
                item.future.cancel()
            self._queue.clear()
            workers = list(self._pool)
            thread = self._thread
        for w in workers:
            _end_group(w.process.pid)
            with contextlib.suppress(OSError, ValueError, AttributeError):
                w.process.kill()
        self._wake()
        if thread is not None and thread is not threading.current_thread():
            thread.join(2 * _EXIT_GRACE + 1.0)

    def describe(self) -> dict[str, Any]:
        """``{"backend": "local", "workers": n}`` (and ``task_timeout`` [s] if set)."""
        out: dict[str, Any] = {"backend": self.name, "workers": self.workers}
        if self.task_timeout is not None:
            out["task_timeout"] = self.task_timeout
        return out


# ---------------------------------------------------------------------------
# Ray


def import_ray() -> Any:
    """Import :mod:`ray`, or raise an ImportError saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "the 'ray' backend needs Ray: pip install 'sosmc-gym[ray]' (or pip install 'ray[tune]')"
        ) from exc
    return ray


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
    _check_workers(num_cpus)
    _check_timeout("connect_timeout", connect_timeout)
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
        _check_timeout("task_timeout", task_timeout)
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


def make_backend(
    name: str = "local",
    *,
    workers: int | None = None,
    address: str | None = None,
    task_timeout: float | None = None,
    **ray_kwargs: Any,
) -> Backend:
    """The backend called ``name`` (an entry of :data:`BACKENDS`).

    Parameters
    ----------
    name : str
        ``"local"`` or ``"ray"``.
    workers : int, optional
        Local backend: worker processes (default all cores; 1 = in-process). Ray backend
        without ``address``: CPUs of the local runtime.
    address : str, optional
        Ray backend only: the cluster to join (``"auto"``, ``"host:6379"``, ``"ray://host:10001"``).
    task_timeout : float, optional
        Wall-clock limit of one task [s] (see :class:`LocalBackend` and :class:`RayBackend`).
    **ray_kwargs
        Further :class:`RayBackend` arguments (``num_cpus_per_task``, ``temp_dir``,
        ``runtime_env``, ``connect_timeout``).

    Returns
    -------
    Backend
    """
    if name == "local":
        if address is not None:
            raise SosmcError(f"address={address!r} needs the 'ray' backend (got backend 'local')")
        if ray_kwargs:
            raise TypeError(f"unrecognized keywords for the local backend: {sorted(ray_kwargs)}")
        return LocalBackend(workers, task_timeout)
    if name == "ray":
        return RayBackend(address=address, num_cpus=workers if address is None else None, task_timeout=task_timeout,
                          **ray_kwargs)  # fmt: skip
    raise SosmcError(f"Unknown backend {name!r}. Available: {list(BACKENDS)}")


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--backend`` and ``--address`` to a command's parser."""
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="where the tasks run: a process pool on this machine, or Ray")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join ('auto', 'host:6379', 'ray://host:10001'); "
                             "default: start a local Ray runtime (with --backend ray)")


def backend_from_args(args: argparse.Namespace, workers: int | None = None) -> Backend:
    """The backend chosen by :func:`add_backend_arguments`'s options (``workers`` as in :func:`make_backend`)."""
    return make_backend(getattr(args, "backend", "local"), workers=workers, address=getattr(args, "address", None))


__all__ = [
    "BACKENDS",
    "RAY_CONNECT_TIMEOUT",
    "RAY_TEMP_DIR",
    "SINGLE_THREAD_ENV",
    "STARTUP_ALLOWANCE",
    "Backend",
    "Interrupted",
    "LocalBackend",
    "PoolFailed",
    "Progress",
    "RayBackend",
    "RemoteTaskError",
    "TaskAborted",
    "TaskTimeout",
    "WorkerDied",
    "add_backend_arguments",
    "alarm_available",
    "backend_from_args",
    "call_with_timeout",
    "check_reachable",
    "default_workers",
    "ending_children",
    "handle_signals",
    "import_ray",
    "init_ray",
    "make_backend",
    "must_propagate",
    "warm_simulation_kernels",
]
