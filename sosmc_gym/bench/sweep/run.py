"""Run a sweep on a local process pool (``backend="local"``, the default) or on Ray Tune (``backend="ray"``).

Both backends run the same trial function (:func:`sosmc_gym.bench.sweep.trial.run_trial`): for the
same :class:`~sosmc_gym.bench.sweep.spec.SweepSpec` they train the same agents from the same seeds.

Ray Tune (``"ray"``)
    One Tune trial per :class:`~sosmc_gym.bench.sweep.spec.TrialConfig` (a ``grid_search`` over
    the trial list), each asking for ``cpus_per_trial`` CPUs, on the cluster at ``address``
    or on a local runtime. After each chunk a trial reports its metrics with a checkpoint
    that Tune persists under ``<out>/tune/<name>/``. A trial whose worker dies or raises is
    retried from its last checkpoint up to ``max_failures`` times
    (:class:`ray.tune.FailureConfig`); an interrupted sweep continues with ``resume=True``
    (:meth:`ray.tune.Tuner.restore` with ``resume_errored=True``): finished trials are kept,
    the others continue from their last checkpoints. ``scheduler="asha"`` stops poor
    configurations early (:class:`ray.tune.schedulers.ASHAScheduler` on ``score``, one
    rung per chunk); stopped trials are listed as "incomplete" and left out of the
    statistics, so use it to search hyperparameters, not to compare seeds.

Local pool (``"local"``)
    :class:`sosmc_gym.bench.backends.LocalBackend`, one process per trial; checkpoints in
    ``<out>/trials/<trial>/checkpoint/``. A failed trial (or one whose worker was killed) is
    resubmitted up to ``max_failures`` times and continues from its checkpoint; ``resume``
    skips finished trials (``result.json``) and continues unfinished ones.

Either way the trials' working folders are ``<out>/trials/<trial>/`` (the training run of
``sosmc_gym.baselines.train`` in ``train/``, the running process in ``worker.json``) and the results
are gathered by :mod:`sosmc_gym.bench.sweep.results`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from ...errors import SosmcError
from ...files import atomic_write
from ..backends import check_ray_installed
from .results import metrics_for, summarize_groups, trial_record, write_results
from .spec import SweepSpec, TrialConfig
from .trial import local_trial, suite_reference, trial_slug, tune_trainable

#: Trial schedulers of the Ray backend.
SCHEDULERS = ("fifo", "asha")

#: Name of the Tune experiment inside ``<out>/tune/``.
TUNE_NAME = "sweep"


def _check_spec_file(out_dir: Path, spec: SweepSpec, resume: bool) -> bool:
    """Refuse a folder that holds another sweep (or this one, without ``resume``); True if ``spec.json`` is new."""
    path = out_dir / "spec.json"
    if not path.exists():
        return True
    saved = json.loads(path.read_text())
    if not resume:
        raise SosmcError(f"{str(out_dir)!r} already holds a sweep; pass resume=True (--resume) to continue "
                         "it, or choose another output folder")
    if saved != json.loads(json.dumps(spec.to_dict())):
        raise SosmcError(f"cannot resume {str(out_dir)!r} with a different sweep: saved {saved}, "
                         f"requested {spec.to_dict()}")
    return False


def _write_spec_file(out_dir: Path, spec: SweepSpec) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(out_dir / "spec.json", json.dumps(spec.to_dict(), indent=1))


def _trial_name(trial: Any) -> str:
    return trial_slug(TrialConfig.from_dict(trial.config["trial"]))


def _run_local(spec: SweepSpec, out_dir: Path, reference: Any, workers: int | None, max_failures: int,
               progress: Callable[[int, int], None] | None) -> list[dict[str, Any]]:
    from ..backends import LocalBackend, default_workers

    trials = spec.trials()
    args = {t.name: (t.to_dict(), spec.to_dict(), reference.to_dict(), str(out_dir / "trials" / trial_slug(t)))
            for t in trials}  # fmt: skip
    results: dict[str, dict[str, Any]] = {}
    errors: dict[str, str] = {}
    failures = dict.fromkeys(args, 0)
    pending = list(args)
    n_workers = default_workers() if workers is None else workers
    while pending:
        backend = LocalBackend(min(n_workers, len(pending)))
        broken = False
        try:
            futures = {name: backend.submit(local_trial, *args[name]) for name in pending}
            for name, fut in futures.items():
                try:
                    results[name] = fut.result()
                    errors.pop(name, None)
                    if progress:
                        progress(len(results), len(args))
                except BrokenProcessPool as exc:  # a worker died: every unfinished trial is retried
                    broken = True
                    errors[name] = f"worker process lost: {exc}"
                except Exception as exc:  # recorded, then retried
                    errors[name] = f"{type(exc).__name__}: {exc}"
        finally:
            backend.shutdown(wait=not broken, cancel_futures=True)
        pending = []
        for name in args:
            if name in results:
                continue
            failures[name] += 1
            if failures[name] <= max_failures:
                pending.append(name)
    records = []
    for t in trials:
        m = results.get(t.name)
        hist = _local_history(out_dir / "trials" / trial_slug(t))
        records.append(trial_record(t.to_dict(), m, errors.get(t.name, "") if m is None else "", hist))
    return records


def _local_history(d: Path) -> list[dict[str, Any]]:
    p = d / "checkpoint" / "state.json"
    return json.loads(p.read_text())["history"] if p.exists() else []


def _run_ray(spec: SweepSpec, out_dir: Path, reference: Any, cpus_per_trial: float, max_failures: int,
             resume: bool, scheduler: str, max_concurrent: int | None, verbose: int,
             storage_path: str | None) -> list[dict[str, Any]]:
    from ray import tune

    storage = storage_path or str(out_dir / "tune")
    exp_path = f"{storage.rstrip('/')}/{TUNE_NAME}"
    trainable = tune.with_resources(
        tune.with_parameters(tune_trainable, spec=spec.to_dict(), reference=reference.to_dict(),
                             work_root=str(out_dir / "trials")),
        {"cpu": cpus_per_trial},
    )
    if resume and tune.Tuner.can_restore(exp_path):
        tuner = tune.Tuner.restore(exp_path, trainable=trainable, resume_errored=True)
    else:
        sched = None
        if scheduler == "asha":
            from ray.tune.schedulers import ASHAScheduler

            sched = ASHAScheduler(time_attr="training_iteration", max_t=spec.chunks, grace_period=1,
                                  reduction_factor=2)
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search([t.to_dict() for t in spec.trials()])},
            tune_config=tune.TuneConfig(metric="score", mode="min", scheduler=sched,
                                        max_concurrent_trials=max_concurrent, trial_name_creator=_trial_name,
                                        trial_dirname_creator=_trial_name, reuse_actors=True),
            run_config=tune.RunConfig(
                name=TUNE_NAME, storage_path=storage, verbose=verbose,
                failure_config=tune.FailureConfig(max_failures=max_failures),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
            ),
        )  # fmt: skip
    grid = tuner.fit()
    by_name: dict[str, dict[str, Any]] = {}
    for res in grid:
        cfg = res.config["trial"]
        history: list[dict[str, Any]] = []
        if res.checkpoint is not None:
            with res.checkpoint.as_directory() as d:
                p = Path(d) / "state.json"
                if p.exists():
                    history = json.loads(p.read_text())["history"]
        metrics = history[-1] if history else None
        err = "" if res.error is None else f"{type(res.error).__name__}: {res.error}"
        by_name[TrialConfig.from_dict(cfg).name] = trial_record(cfg, metrics, err, history)
    records = []
    for t in spec.trials():
        rec = by_name.get(t.name)
        records.append(rec if rec is not None else trial_record(t.to_dict(), None, "no result from Tune"))
    return records


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    backend: str = "local",
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    cpus_per_trial: float = 1.0,
    max_failures: int = 2,
    resume: bool = False,
    scheduler: str = "fifo",
    max_concurrent: int | None = None,
    storage_path: str | None = None,
    verbose: int = 0,
    plots: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Train every trial of ``spec``, evaluate each on the suite, write the gathered results.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out_dir : str or Path
        Sweep folder (``spec.json``, ``trials/``, ``tune/``, the result files).
    backend : str
        ``"local"`` (a process pool on this machine, the default) or ``"ray"`` (Ray Tune: the ``ray`` extra;
        without it :class:`~gymnasium.error.DependencyNotInstalled` is raised before anything is written).
    address : str, optional
        Ray cluster to join (``"auto"``, ``"host:6379"``, ``"ray://host:10001"``); default: a
        local Ray runtime (or the one this process already runs).
    num_cpus : int, optional
        Ray: CPUs of a local runtime. Local: worker processes (default: all cores).
    cpus_per_trial : float
        Ray: CPUs each trial reserves.
    max_failures : int
        Retries of a failed trial (from its last checkpoint).
    resume : bool
        Continue the sweep already in ``out_dir`` (it must have the same spec).
    scheduler : str
        Ray: ``"fifo"`` (every trial runs its whole budget) or ``"asha"`` (early stopping).
    max_concurrent : int, optional
        Ray: trials running at once (default: as many as the CPUs allow).
    storage_path : str, optional
        Ray: where Tune persists results and checkpoints (default ``<out>/tune``); on a
        multi-node cluster a shared folder or a cloud URI (``s3://...``).
    verbose : int
        Ray Tune's verbosity (0 silent, 1 status table, 2 every report).
    plots : bool
        Write one PNG per metric.
    progress : callable, optional
        Local backend: ``progress(done, total)`` after each finished trial.

    Returns
    -------
    dict
        The report written to ``results.json`` (``spec``, ``context``: the base context the trials' tasks
        are built on, ``Context.to_dict``, ``backend``, ``reference``, ``trials``, ``summary``, ``wall_time_s``).
    """
    from ..backends import BACKENDS, LocalBackend, RayBackend, init_ray

    if backend not in BACKENDS:
        raise SosmcError(f"Unknown backend {backend!r}. Available: {list(BACKENDS)}")
    if scheduler not in SCHEDULERS:
        raise SosmcError(f"Unknown scheduler {scheduler!r}. Available: {list(SCHEDULERS)}")
    if scheduler != "fifo" and backend != "ray":
        raise SosmcError(f"scheduler {scheduler!r} needs the 'ray' backend")
    if isinstance(max_failures, bool) or not isinstance(max_failures, int) or max_failures < 0:
        raise SosmcError(f"max_failures must be an integer >= 0, got {max_failures!r}")
    if not cpus_per_trial > 0:
        raise SosmcError(f"cpus_per_trial must be > 0, got {cpus_per_trial!r} [CPUs]")
    if backend == "ray":
        check_ray_installed(tune=True)
    out = Path(out_dir).resolve()
    new_spec = _check_spec_file(out, spec, resume)
    t0 = time.perf_counter()
    names = spec.scenario_names()
    owns_ray = False
    try:
        if backend == "local":
            if new_spec:
                _write_spec_file(out, spec)
            with LocalBackend(num_cpus) as pool:
                reference = suite_reference(names, pool)
                info = pool.describe()
            records = _run_local(spec, out, reference, num_cpus, max_failures, progress)
        else:
            owns_ray = init_ray(address, num_cpus)
            ray_backend = RayBackend(address)  # reuses the runtime just started or joined
            if new_spec:  # written once Ray runs: a cluster that cannot be reached leaves no sweep folder behind
                _write_spec_file(out, spec)
            info = {**ray_backend.describe(), "cpus_per_trial": cpus_per_trial, "scheduler": scheduler}
            reference = suite_reference(names, ray_backend)
            records = _run_ray(spec, out, reference, cpus_per_trial, max_failures, resume, scheduler,
                               max_concurrent, verbose, storage_path)
    finally:
        if owns_ray:
            import ray

            ray.shutdown()
    wall = time.perf_counter() - t0
    summaries = summarize_groups(records, spec.groups(), metrics_for(spec))
    report = {
        "spec": spec.to_dict(),
        "context": spec.base_context().to_dict(),
        "backend": info,
        "max_failures": max_failures,
        "reference": reference.to_dict(),
        "trials": records,
        "summary": {g: {k: s.to_dict() for k, s in per.items()} for g, per in summaries.items()},
        "wall_time_s": wall,
    }
    write_results(out, report, plots=plots)
    return report


__all__ = ["SCHEDULERS", "TUNE_NAME", "run_sweep"]
