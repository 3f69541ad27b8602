"""Worker processes: their environment, their count, and ending them (and what their tasks started) with the parent."""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing.connection import wait as wait_ready
from typing import Any

#: Environment variables set in every worker: single-threaded math (no oversubscription of
#: the cores, results independent of the thread count).
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def default_workers() -> int:
    """The CPUs this process may run on (the local backend's default pool size)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


_ENV_LOCK = threading.Lock()


@contextmanager
def single_threaded_children() -> Iterator[None]:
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


def exit_text(code: int | None) -> str:
    if code is None:
        return "exit code unknown"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def die_with_parent() -> None:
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


def lead_own_group() -> None:
    """In a worker: become the leader of a new process group, which the processes its tasks start inherit."""
    if hasattr(os, "setpgid"):
        with contextlib.suppress(OSError):
            os.setpgid(0, 0)


def end_group(pid: int | None) -> None:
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
