"""The local backend: a pool of worker processes on this machine (:class:`LocalBackend`).

Its reliability (a task never takes the pool down nor hangs it, ...) is described in the package docstring.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import threading
import time
import traceback
import weakref
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, InvalidStateError
from multiprocessing import get_context
from multiprocessing.connection import wait as wait_ready
from multiprocessing.reduction import ForkingPickler
from typing import Any, TypeVar

from .base import Backend, check_timeout, check_workers
from .failures import PoolFailed, RemoteTaskError, RemoteTraceback, TaskAborted, TaskTimeout, WorkerDied
from .processes import (
    default_workers,
    die_with_parent,
    end_group,
    exit_text,
    lead_own_group,
    single_threaded_children,
)
from .signals import alarm_available, call_with_timeout
from .warmup import warm_simulation_kernels

R = TypeVar("R")

#: Seconds a worker may take to exit after it was asked to (then it is killed).
_EXIT_GRACE = 2.0

#: Seconds a worker may take, beyond ``task_timeout``, to start a task it was sent (spawn the
#: process, import the modules of the task's arguments); the task's own clock starts after that.
STARTUP_ALLOWANCE = 120.0

#: The message a worker sends when it starts running a task.
_STARTED = b"started"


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


def _worker_main(conn: Any, warmup: Callable[[], Any] | None = None) -> None:
    """A worker process: run ``warmup()``, then the tasks sent on ``conn``, one at a time, until None or EOF."""
    lead_own_group()  # before any task: the processes the tasks start are in this group, ended with it
    die_with_parent()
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
        check_workers(workers)
        check_timeout("task_timeout", task_timeout)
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
            with single_threaded_children():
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
            end_group(worker.process.pid)
            with contextlib.suppress(OSError, ValueError, AttributeError):
                worker.process.kill()
        with contextlib.suppress(OSError, ValueError):
            wait_ready([worker.process.sentinel], _EXIT_GRACE)  # ended, not reaped yet
        end_group(worker.process.pid)  # what its tasks started and left running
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
                        value.__cause__ = RemoteTraceback(tb)
                    item.future.set_exception(value)
                return
        if worker.process.sentinel in ready or wait_ready([worker.process.sentinel], 0):  # ended (not reaped)
            pid = worker.process.pid
            code = self._retire(worker)
            if item is not None:
                worker.item = None
                item.future.set_exception(WorkerDied(
                    f"the worker process (pid {pid}) died while running the task ({exit_text(code)})", code))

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
            end_group(w.process.pid)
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
