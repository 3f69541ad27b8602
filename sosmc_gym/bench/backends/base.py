"""The common interface of the execution backends (:class:`Backend`) and the checks of their arguments."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, as_completed
from typing import Any, TypeVar

from ...errors import SosmcError

R = TypeVar("R")

#: Names accepted by :func:`make_backend` (and ``--backend``).
BACKENDS = ("local", "ray")

#: ``progress(done, total)``: called after each finished task.
Progress = Callable[[int, int], None]


def check_workers(workers: int | None) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SosmcError(f"workers must be an integer >= 1 or None (all cores), got {workers!r}")


def check_timeout(name: str, value: float | None) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
        raise SosmcError(f"{name} must be a finite number of seconds > 0 or None, got {value!r} [s]")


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
