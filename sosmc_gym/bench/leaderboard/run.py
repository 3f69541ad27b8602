"""Evaluate policies over the scenario suite: one episode per (policy, fixed scenario).

Each episode builds a fresh environment from the scenario and a fresh policy from its
:class:`~sosmc_gym.bench.leaderboard.policies.PolicySpec`, resets the env with the scenario's seed
and runs :func:`sosmc_gym.evaluate`. Episodes are independent, so they run in a process pool
(``spawn`` start method, the same on every platform) and give the same numbers to the digit
whatever the number of workers.

One broken policy never stops the run: an episode whose policy fails is recorded as diverged,
with the error as its reason (:attr:`Episode.error`, :attr:`Episode.error_kind`), and every
other episode still runs. That holds for a policy that

- raises while it is built (``error_kind="build"``: e.g. a model file that cannot be loaded) or
  while it acts (``"episode"``), including ``SystemExit`` and ``KeyboardInterrupt``;
- runs longer than ``episode_timeout`` seconds of wall-clock time (``"timeout"``, reason
  ``"timeout after N s"``): in a worker process the worker is killed and replaced; in this
  process (``jobs=1``) a ``SIGALRM`` timer interrupts the policy (main thread of a POSIX
  process; where no timer can be set, the episodes run in one worker process instead, see
  :func:`sosmc_gym.bench.backends.call_with_timeout`);
- kills its worker process (``os._exit``, a crash: ``"worker"``): the worker is replaced.

A real interruption of the run (Ctrl-C, ``SIGTERM`` under
:func:`~sosmc_gym.bench.backends.handle_signals`) is never mistaken for a policy's
``KeyboardInterrupt``: it stops the run.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from typing import Any

from ...errors import SosmcError, error_text, exception_text
from ...sim.context import Context
from ..scenarios import DEFAULT_SEED, SCENARIOS, AnyScenario, RandomizedScenario, Scenario, expand
from .policies import PolicySpec, submission_order

#: Scenarios whose time series are kept (for the xy tracking plot).
SERIES_SCENARIOS = ("nominal",)

#: Default number of worker processes (this machine has 2 cores).
DEFAULT_JOBS = 2

#: Default wall-clock limit of one episode [s] (policy construction included); generous: the
#: slowest shipped policy (the ILC re-learned per scenario) takes a few seconds.
DEFAULT_EPISODE_TIMEOUT = 600.0

#: Values of :attr:`Episode.error_kind`.
ERROR_KINDS = ("build", "episode", "timeout", "worker")


@dataclass
class Episode:
    """The outcome of one (policy, fixed scenario) episode.

    Attributes
    ----------
    policy : str
        Policy label.
    scenario : str
        Fixed scenario name (``"randomized/3"`` for a draw).
    group : str
        Top-level suite entry (``"randomized"`` for a draw, else the scenario name).
    metrics : dict
        :meth:`sosmc_gym.TrackingResult.summary` (``rms_r``, ``rms_phi``, ``rms`` [m] or None,
        ``diverged``, ``divergence_time`` [s], ``reason``, ``rms_u``, ``peak_u`` [N, N m],
        ``chattering`` [N/s, N m/s], ``n_rhs_evals``).
    error : str
        The exception if the policy failed ("" otherwise); a failed episode counts as diverged.
    error_kind : str
        Where it failed ("" if it did not): one of :data:`ERROR_KINDS`, ``"build"`` (the policy
        could not be built or loaded), ``"episode"`` (it raised while acting), ``"timeout"``
        (it ran out of time), ``"worker"`` (its worker process died).
    wall_time : float
        Seconds spent on the episode, policy construction included.
    series : dict or None
        ``t``, ``q``, ``q_d`` arrays for the scenarios in :data:`SERIES_SCENARIOS`.
    """

    policy: str
    scenario: str
    group: str
    metrics: dict[str, Any]
    error: str = ""
    wall_time: float = 0.0
    series: dict[str, Any] | None = field(default=None, repr=False)
    error_kind: str = ""

    @property
    def diverged(self) -> bool:
        """True if the run diverged or the policy failed."""
        return bool(self.metrics.get("diverged", True)) or bool(self.error)

    @property
    def rms(self) -> float | None:
        """Root-sum-square of ``rms_r`` and ``rms_phi`` [m]; None if diverged."""
        return None if self.diverged else self.metrics.get("rms")


def _failed_metrics(reason: str) -> dict[str, Any]:
    return {
        "rms_r": None, "rms_phi": None, "rms": None, "diverged": True, "divergence_time": None,
        "reason": reason, "rms_u": None, "peak_u": None, "chattering": None, "n_rhs_evals": 0,
    }  # fmt: skip


def failed_episode(task: Task, error: str, kind: str, wall_time: float = 0.0) -> Episode:
    """The record of an episode whose policy failed (counted as diverged), e.g. after a timeout."""
    spec, scenario, group, _ = task
    if kind not in ERROR_KINDS:
        raise SosmcError(f"Unknown error kind {kind!r}. Available: {list(ERROR_KINDS)}")
    reason = error if kind == "timeout" else f"policy error: {error}"
    return Episode(spec.label, scenario.name, group, _failed_metrics(reason), error, wall_time, error_kind=kind)


#: Name of the scenario :func:`run_episode` wraps a bare Context into when no ``group`` names it.
CONTEXT_NAME = "context"


def as_scenario(scenario: Scenario | Context, name: str | None = None) -> Scenario:
    """``scenario`` itself, or a bare :class:`~sosmc_gym.sim.context.Context` wrapped into a :class:`Scenario`
    named ``name`` (default :data:`CONTEXT_NAME`), with the suite's seed (``DEFAULT_SEED``), as
    :func:`~sosmc_gym.bench.scenarios.scenario_from_file` wraps a context file's.

    Raises
    ------
    TypeError
        Neither a Scenario nor a Context (a RandomizedScenario: expand it into its draws first).
    """
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, Context):
        return Scenario(CONTEXT_NAME if name is None else name, "a user context", context=scenario, seed=DEFAULT_SEED)
    extra = " (expand a RandomizedScenario into its draws: sosmc_gym.bench.scenarios.expand)" \
        if isinstance(scenario, RandomizedScenario) else ""  # fmt: skip
    raise TypeError(f"scenario must be a Scenario or a Context, got {type(scenario).__name__}{extra}")


def run_episode(
    spec: PolicySpec, scenario: Scenario | Context, group: str | None = None, keep_series: bool = False
) -> Episode:
    """One episode of ``spec`` on the fixed ``scenario`` (fresh env, fresh policy, fixed seed).

    A policy that raises anything (``SystemExit`` and ``KeyboardInterrupt`` included) while it
    is built or while it acts gives a failed :class:`Episode`; only a real interruption of the
    run (:func:`~sosmc_gym.bench.backends.must_propagate`) is re-raised.

    Parameters
    ----------
    spec : PolicySpec
        The policy.
    scenario : Scenario or Context
        The task; a bare Context runs as a scenario named ``group`` (:func:`as_scenario`: default
        ``"context"``, seed 0), so ``run_episode(spec, ctx, "my task")`` is the episode of ``Scenario("my task",
        ..., context=ctx)``. Names may hold spaces.
    group : str, optional
        The top-level suite entry the episode belongs to (default: the scenario's name).
    keep_series : bool
        Keep the ``t``, ``q``, ``q_d`` time series in :attr:`Episode.series`.

    Returns
    -------
    Episode
    """
    from ...envs.evaluation import evaluate
    from ..backends import must_propagate

    scenario = as_scenario(scenario, group)
    if group is None:
        group = scenario.name
    elif not isinstance(group, str) or not group.strip():
        raise SosmcError(f"group must be a non-empty string, got {group!r}")
    t0 = time.perf_counter()
    task = (spec, scenario, group, keep_series)
    try:
        policy = spec.build(scenario)
    except BaseException as exc:  # a policy that cannot be built is a result, not a crash
        if must_propagate(exc):
            raise
        return failed_episode(task, error_text(exc), "build", time.perf_counter() - t0)
    try:
        env = scenario.make_env()
        result = evaluate(policy, env, seed=scenario.seed)
    except BaseException as exc:  # a broken policy is a result, not a crash
        if must_propagate(exc):
            raise
        return failed_episode(task, error_text(exc), "episode", time.perf_counter() - t0)
    series = None
    if keep_series:
        s = result.series
        series = {k: s[k].tolist() for k in ("t", "q", "q_d") if k in s}
    return Episode(spec.label, scenario.name, group, result.summary(), "", time.perf_counter() - t0, series)


def _run_task(task: Task) -> Episode:
    return run_episode(*task)


Task = tuple[PolicySpec, Scenario, str, bool]


def plan(policies: Sequence[PolicySpec], scenarios: Sequence[AnyScenario]) -> list[Task]:
    """Every (policy, fixed scenario) episode to run, in table order."""
    tasks = []
    for spec in policies:
        for entry in scenarios:
            for fixed in expand(entry):
                tasks.append((spec, fixed, entry.name, entry.name in SERIES_SCENARIOS))
    return tasks


def _pool_failure(task: Task, exc: BaseException, timeout: float | None) -> Episode:
    """The failed episode for a task whose worker could not return an Episode."""
    from ..backends import TaskTimeout, WorkerDied

    if isinstance(exc, TaskTimeout):
        return failed_episode(task, f"timeout after {exc.timeout:g} s", "timeout", exc.timeout)
    if isinstance(exc, WorkerDied):
        return failed_episode(task, f"{exc} (e.g. os._exit or a crash in the policy)", "worker")
    return failed_episode(task, exception_text(exc)[:2000], "worker")


def evaluate_all(
    policies: Sequence[PolicySpec],
    scenarios: Sequence[AnyScenario] | None = None,
    jobs: int = DEFAULT_JOBS,
    progress: Callable[[int, int], None] | None = None,
    backend: str = "local",
    address: str | None = None,
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT,
) -> list[Episode]:
    """Run every (policy, fixed scenario) episode.

    Parameters
    ----------
    policies : sequence of PolicySpec
        The policies (labels must be unique).
    scenarios : sequence of Scenario or RandomizedScenario, optional
        The suite entries; all of :data:`~sosmc_gym.bench.scenarios.SCENARIOS` by default.
    jobs : int
        Worker processes; 1 runs everything in this process. The results do not depend on it.
    progress : callable, optional
        Called as ``progress(done, total)`` after each episode.
    backend : str
        ``"local"`` (a process pool of ``jobs`` workers) or ``"ray"`` (Ray tasks; a local Ray
        runtime with ``jobs`` CPUs, or the cluster at ``address``), see :mod:`sosmc_gym.bench.backends`.
        The results do not depend on it.
    address : str, optional
        Ray cluster to join (``backend="ray"`` only).
    episode_timeout : float, optional
        Wall-clock limit of one episode [s] (default :data:`DEFAULT_EPISODE_TIMEOUT`); an
        episode over it is recorded as its policy's failure, reason ``"timeout after N s"``
        (see the module docstring). None: no limit.

    Returns
    -------
    list of Episode
        In :func:`plan` order (policy-major), whatever order the workers finished in. A
        policy's failure (an exception, a timeout, a dead worker) is an Episode too: only a
        real interruption of the run (Ctrl-C, ``SIGTERM``) ends it early.
    """
    from .. import backends

    labels = [p.label for p in policies]
    dupes = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dupes:
        raise SosmcError(f"policy labels must be unique, got duplicates {dupes}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise SosmcError(f"jobs must be an integer >= 1, got {jobs!r}")
    t = episode_timeout
    if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t < float("inf")):
        raise SosmcError(f"episode_timeout must be a finite number of seconds > 0 or None, got {episode_timeout!r}")
    scenarios = list(SCENARIOS.values()) if scenarios is None else list(scenarios)
    tasks = plan(policies, scenarios)
    total = len(tasks)
    results: list[Episode | None] = [None] * total
    serial = backend == "local" and address is None and (jobs == 1 or total <= 1)
    if serial and (episode_timeout is None or backends.alarm_available()):
        # in this process; Ctrl-C raises Interrupted (a policy's own KeyboardInterrupt does not)
        with backends.handle_signals((signal.SIGINT,)):
            for i, task in enumerate(tasks):
                try:
                    results[i] = backends.call_with_timeout(_run_task, (task,), {}, episode_timeout)
                except backends.TaskTimeout as exc:
                    results[i] = _pool_failure(task, exc, episode_timeout)
                if progress:
                    progress(i + 1, total)
        return [r for r in results if r is not None]
    if serial:  # a timeout without a timer here: one killable worker process
        pool: backends.Backend = backends.LocalBackend(1, episode_timeout, in_process=False)
    else:  # spawned, single-threaded workers (LocalBackend), or Ray tasks
        pool = backends.make_backend(backend, workers=min(jobs, total) if address is None else None, address=address,
                                     task_timeout=episode_timeout)  # fmt: skip
    with pool:
        # Longest first (learning and network policies), so that no worker is left with a
        # long job at the end; the results go back to plan order.
        order = submission_order([task[0].kind for task in tasks])
        futures = {pool.submit(_run_task, tasks[i]): i for i in order}
        for n_done, fut in enumerate(as_completed(futures), start=1):
            i = futures[fut]
            exc = fut.exception()
            results[i] = fut.result() if exc is None else _pool_failure(tasks[i], exc, episode_timeout)
            if progress:
                progress(n_done, total)
    return [r for r in results if r is not None]


__all__ = [
    "CONTEXT_NAME",
    "DEFAULT_EPISODE_TIMEOUT",
    "DEFAULT_JOBS",
    "ERROR_KINDS",
    "SERIES_SCENARIOS",
    "Episode",
    "as_scenario",
    "evaluate_all",
    "failed_episode",
    "plan",
    "run_episode",
]
