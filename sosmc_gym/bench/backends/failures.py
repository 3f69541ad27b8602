"""Failures of a task that are not the task's own exception (a dead worker, a broken pool, a timeout, an interrupt)."""

from __future__ import annotations

import signal
from concurrent.futures.process import BrokenProcessPool
from typing import Any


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


class RemoteTraceback(Exception):
    """The traceback of a task's exception in its worker (set as the exception's ``__cause__``)."""

    def __init__(self, tb: str) -> None:
        super().__init__(tb)
        self.tb = tb

    def __str__(self) -> str:
        return f'\n"""\n{self.tb}"""'
