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

Modules (every public name is importable from this package): ``base`` (:class:`Backend`), ``pool``
(:class:`LocalBackend`), ``ray`` (:class:`RayBackend`, :func:`init_ray`), ``failures`` (the exceptions of a task
that are not its own), ``signals`` (:func:`call_with_timeout`, :func:`handle_signals`), ``processes`` (the
workers' environment and their end with the parent) and ``warmup`` (:func:`warm_simulation_kernels`). The
``--backend``/``--address`` options are :func:`sosmc_gym.commands._options.add_backend_arguments`.
"""

from __future__ import annotations

from typing import Any

from ...errors import SosmcError
from .base import BACKENDS, Backend, Progress
from .failures import Interrupted, PoolFailed, RemoteTaskError, TaskAborted, TaskTimeout, WorkerDied
from .pool import STARTUP_ALLOWANCE, LocalBackend
from .processes import SINGLE_THREAD_ENV, default_workers, ending_children
from .ray import (
    RAY_CONNECT_TIMEOUT,
    RAY_TEMP_DIR,
    RayBackend,
    check_ray_installed,
    check_reachable,
    import_ray,
    init_ray,
)
from .signals import alarm_available, call_with_timeout, handle_signals, must_propagate
from .warmup import warm_simulation_kernels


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
    "alarm_available",
    "call_with_timeout",
    "check_ray_installed",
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
