"""Signals and the in-process timeout: :func:`call_with_timeout` (``SIGALRM``), :func:`handle_signals` (``SIGTERM``)."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from .failures import Interrupted, TaskTimeout

R = TypeVar("R")


class _Alarm(BaseException):
    """Raised into an in-process task by the ``SIGALRM`` timer of :func:`call_with_timeout`."""


def must_propagate(exc: BaseException) -> bool:
    """True for exceptions a task must never record as its own failure.

    These are :class:`Interrupted` (the user's Ctrl-C or a ``SIGTERM`` of the run) and the
    in-process timeout of :func:`call_with_timeout`: code that catches ``BaseException`` to
    record a policy's failure (the leaderboard's episodes) re-raises them.
    """
    return isinstance(exc, (Interrupted, _Alarm))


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
