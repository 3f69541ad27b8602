"""The suite-2.0 leaderboard: every policy on the sets of its tracks, each set as one batch.

One task is one policy on one whole set (:mod:`sosmc_gym.bench.suite2.batch`: the reference controllers and
the frozen ILC in one vector env, SB3 agents in their task's batched env with one ``predict`` per sample);
the re-learned ILC of the repeat track runs one task per draw (it learns that draw's task over repeated
trials first: :data:`ILC_TRIALS` trials, reported). Tasks run in a process pool (``jobs``) or in this
process, and the results do not depend on which. A task that raises, runs past ``timeout`` seconds or
kills its worker fails every draw it was running (the run goes on), as a suite-1.0 episode does.

Which policies run where: every one-shot policy (reference controllers, the frozen ILC, agents, user
policies) on every set of the selected tracks; the re-learned ILC on the repeat track's sets only.
An agent whose metadata declares that its training or checkpoint selection touched a test set
(:func:`policy_exposure`) still runs there, but is left out of that set's ranking and of the rankings
of the tracks that contain it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass
from typing import Any

from ...errors import SosmcError, error_text, exception_text
from ..suite2 import scoring
from ..suite2.sets import SUITE2_VERSION, TEST_SETS, TRACK_DESCRIPTIONS, TRACKS, distributions, get_set, get_track
from .policies import (
    REFERENCE_LABEL,
    PolicySpec,
    reference_exposure,
    reference_kwargs,
    reference_specs,
    submission_order,
)

#: Default wall-clock limit of one policy on one set (one draw for the re-learned ILC) [s].
DEFAULT_SET_TIMEOUT = 600.0

#: Trials of the re-learned ILC in the repeat track (ILCPolicy.learn's default).
ILC_TRIALS = 10

#: Offset of the ILC's learning seed from the draw's evaluation seed (noise realizations differ).
ILC_SEED_OFFSET = 1000

#: Metadata key of an agent's declared exposure: ``{"trained_on": [...], "selected_on": [...]}``, names of
#: suite-2.0 distributions (``train``, ``validation``, ...) or free text for anything else (``"suite 1.0"``).
EXPOSURE_KEY = "exposure"


@dataclass
class Leaderboard2:
    """The result of :func:`run_suite2`: the report (JSON document) and the raw per-draw results."""

    report: dict[str, Any]
    results: dict[str, dict[str, list[dict[str, Any]]]]


def policy_exposure(spec: PolicySpec) -> dict[str, Any]:
    """What ``spec`` declares it trained and was selected on, and which test sets that touches.

    ``status``: ``"none"`` (a reference controller with fixed gains: nothing learned; a tuned one declares its
    tuning, :func:`~sosmc_gym.bench.leaderboard.policies.reference_exposure`), ``"repeat"`` (the re-learned ILC:
    it learns on the very draw, the repeat track's protocol), ``"declared"`` (the metadata's
    :data:`EXPOSURE_KEY`), or ``"unknown"`` (no declaration: marked "exposure unknown", ranked).
    """
    if spec.kind == "reference":
        tuned = reference_exposure(spec)
        if tuned is None:
            return {"status": "none", "trained_on": [], "selected_on": [], "touches": []}
        touches = sorted({x for x in tuned["trained_on"] + tuned["selected_on"] if x in TEST_SETS})
        return {"status": "declared", **tuned, "touches": touches}
    if spec.kind == "ilc":
        return {"status": "repeat", "trained_on": ["each scored draw (repeated trials)"], "selected_on": [],
                "touches": []}  # fmt: skip
    meta: dict[str, Any] | None = None
    try:
        if spec.kind == "agent":
            from .policies import cached_agent

            meta = cached_agent(spec.target).metadata
        elif spec.kind == "ilc_shipped":
            from ...policies.agents import shipped_file

            name = spec.target.rsplit(".", 1)[0] + ".json"
            meta = json.loads(shipped_file(name).read_text(encoding="utf-8"))
    except Exception:  # no metadata to read: unknown
        meta = None
    decl = meta.get(EXPOSURE_KEY) if isinstance(meta, dict) else None
    if not isinstance(decl, dict):
        return {"status": "unknown", "trained_on": [], "selected_on": [], "touches": []}
    trained = [str(x) for x in decl.get("trained_on", [])]
    selected = [str(x) for x in decl.get("selected_on", [])]
    touches = sorted({x for x in trained + selected if x in TEST_SETS})
    return {"status": "declared", "trained_on": trained, "selected_on": selected, "touches": touches}


def _single_thread() -> None:
    from .policies import single_thread_torch

    single_thread_torch()


def relearned_ilc_result(ctx: Any, seed: int, n_trials: int = ILC_TRIALS) -> tuple[dict[str, Any], list[dict]]:
    """The ILC re-learned on draw ``ctx`` (``n_trials`` trials, env seed ``seed + ILC_SEED_OFFSET``, its SOSMC
    from ``ctx.theta_hat0``), then evaluated with ``seed``: the draw's result and the trials' metrics."""
    from ...envs.env import RTRobotEnv
    from ...envs.evaluation import evaluate
    from ...policies.ilc import ILCPolicy
    from ..suite2.batch import draw_result

    alpha = ctx.alpha
    ilc = ILCPolicy(alpha=1.0 if alpha is None else alpha, theta_hat_start=ctx.theta_hat0)
    history = ilc.learn(env=RTRobotEnv(context=ctx), n_trials=n_trials, seed=seed + ILC_SEED_OFFSET)
    res = evaluate(ilc, context=ctx, seed=seed)
    trials = [{"trial": t.trial, "rms_r": t.rms_r, "rms_phi": t.rms_phi, "diverged": t.diverged} for t in history]
    return draw_result(res.rms_r, res.rms_phi, res.diverged, res.divergence_time, res.reason,
                       effort=(res.rms_u, res.chattering)), trials  # fmt: skip


def run_task(spec: PolicySpec, set_name: str, first: int, contexts: list[Any], seeds: list[int]) -> dict[str, Any]:
    """One policy on draws ``first, first + 1, ...`` of ``set_name`` (module-level: runs in a worker).

    Returns ``{"policy", "set", "first", "results", "trials", "wall_time"}``; a policy that raises while it is
    built or acts fails all of them (``error_kind`` ``"build"`` or ``"episode"``).
    """
    from ..backends import must_propagate
    from ..suite2 import batch

    t0 = time.perf_counter()
    trials: list[list[dict[str, Any]]] = []
    stage = "build"
    try:
        if spec.kind == "reference":
            stage = "episode"
            results = batch.run_controller_batch(spec.target, reference_kwargs(spec), contexts, seeds)
        elif spec.kind == "ilc_shipped":
            from ...policies.agents import shipped_file
            from ...policies.ilc import ILCPolicy

            policy = ILCPolicy.load(str(shipped_file(spec.target)))
            stage = "episode"
            results = batch.run_frozen_ilc_batch(policy, contexts, seeds)
        elif spec.kind in ("agent", "sb3"):  # a plain SB3 / RL Zoo model is an agent of its task too
            from .policies import spec_agent

            _single_thread()
            agent = spec_agent(spec)
            stage = "episode"
            results = batch.run_agent_batch(agent, contexts, seeds)
        elif spec.kind == "ilc":
            results = []
            for ctx, seed in zip(contexts, seeds, strict=True):
                stage = "episode"
                res, tr = relearned_ilc_result(ctx, seed)
                results.append(res)
                trials.append(tr)
        else:  # a user's callable: row by row, built per draw like a suite-1.0 scenario
            from ..scenarios import Scenario

            def build(ctx: Any) -> Any:
                return spec.build(Scenario(f"{set_name}-draw", "suite 2.0 draw", context=ctx, seed=0))

            stage = "episode"
            results = batch.run_scalar(build, contexts, seeds)
    except BaseException as exc:
        if must_propagate(exc):
            raise
        results = batch.failed_results(len(contexts), error_text(exc), stage)
    return {"policy": spec.label, "set": set_name, "first": first, "results": results, "trials": trials,
            "wall_time": time.perf_counter() - t0}  # fmt: skip


def select(tracks: Sequence[str] | None = None, sets: Sequence[str] | None = None) -> tuple[list[str], list[str]]:
    """The tracks and sets to run: ``tracks`` (default all) and their sets, or only ``sets`` (then the tracks
    whose sets are all among them). Unknown names raise :class:`SosmcError` listing the valid ones."""
    track_names = list(TRACKS) if not tracks else list(dict.fromkeys(tracks))
    for t in track_names:
        get_track(t)
    if sets:
        set_names = list(dict.fromkeys(sets))
        for s in set_names:
            get_set(s)
        if not tracks:
            track_names = [t for t in TRACKS if set(TRACKS[t]) <= set(set_names)]
        else:
            missing = {t: [s for s in TRACKS[t] if s not in set_names] for t in track_names}
            missing = {t: m for t, m in missing.items() if m}
            if missing:
                raise SosmcError(f"tracks {sorted(missing)} need the sets {missing}, not selected with --set")
    else:
        set_names = list(dict.fromkeys(s for t in track_names for s in TRACKS[t]))
    return track_names, set_names


def plan(specs: Sequence[PolicySpec], set_names: Sequence[str]) -> list[tuple[PolicySpec, str, int, int]]:
    """Tasks ``(spec, set, first draw, number of draws)``: a whole set per one-shot policy, one draw per task
    of the re-learned ILC (repeat-track sets only)."""
    repeat_sets = set(TRACKS["repeat"])
    out = []
    for spec in specs:
        for name in set_names:
            n = get_set(name).n_draws
            if spec.kind == "ilc":
                if name in repeat_sets:
                    out += [(spec, name, j, 1) for j in range(n)]
            else:
                out.append((spec, name, 0, n))
    return out


def run_suite2(
    policies: Sequence[PolicySpec],
    tracks: Sequence[str] | None = None,
    sets: Sequence[str] | None = None,
    jobs: int = 2,
    skipped: Sequence[dict[str, str]] = (),
    progress: Callable[[int, int], None] | None = None,
    argv: Sequence[str] | None = None,
    reference: str = REFERENCE_LABEL,
    backend: str = "local",
    address: str | None = None,
    timeout: float | None = DEFAULT_SET_TIMEOUT,
) -> Leaderboard2:
    """Evaluate ``policies`` on the sets of ``tracks`` (default all), score and rank them (suite 2.0).

    The reference (SOSMC gamma = 100) is added if missing. ``jobs`` worker processes (1: this process);
    ``backend``/``address`` as for :func:`~sosmc_gym.bench.leaderboard.run_leaderboard`; ``timeout`` is
    the limit of one task [s].
    """
    from .. import backends

    track_names, set_names = select(tracks, sets)
    specs = list(policies)
    labels = [p.label for p in specs]
    dupes = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dupes:
        raise SosmcError(f"policy labels must be unique, got duplicates {dupes}")
    if reference not in labels:
        ref = [p for p in reference_specs() if p.label == reference]
        if not ref:
            raise SosmcError(f"unknown reference policy {reference!r}")
        specs = ref + specs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise SosmcError(f"jobs must be an integer >= 1, got {jobs!r}")
    t0 = time.perf_counter()
    draws = {name: get_set(name).draws for name in set_names}
    tasks = plan(specs, set_names)
    total = len(tasks)
    outputs: list[dict[str, Any] | None] = [None] * total

    def args_of(i: int) -> tuple[Any, ...]:
        spec, name, first, n = tasks[i]
        ds = draws[name][first:first + n]
        return (spec, name, first, [d.context for d in ds], [d.seed for d in ds])

    def failed(i: int, exc: BaseException) -> dict[str, Any]:
        from ..suite2.batch import failed_results

        spec, name, first, n = tasks[i]
        if isinstance(exc, backends.TaskTimeout):
            res = failed_results(n, f"timeout after {exc.timeout:g} s", "timeout")
        else:
            why = exception_text(exc)[:2000]
            res = failed_results(n, f"{why} (e.g. os._exit or a crash in the policy)", "worker")
        return {"policy": spec.label, "set": name, "first": first, "results": res, "trials": [], "wall_time": 0.0}

    order = submission_order([task[0].kind for task in tasks])
    serial = backend == "local" and address is None and jobs == 1
    pool: backends.Backend = (
        backends.LocalBackend(1, timeout) if serial
        else backends.make_backend(backend, workers=min(jobs, total) if address is None else None, address=address,
                                   task_timeout=timeout)
    )  # fmt: skip
    with pool:
        futures = {pool.submit(run_task, *args_of(i)): i for i in order}
        for n_done, fut in enumerate(as_completed(futures), start=1):
            i = futures[fut]
            exc = fut.exception()
            outputs[i] = fut.result() if exc is None else failed(i, exc)
            if progress:
                progress(n_done, total)
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    trials: dict[str, dict[str, list[Any]]] = {}
    walls: dict[str, dict[str, float]] = {}
    for out in outputs:
        assert out is not None
        per = results.setdefault(out["policy"], {}).setdefault(out["set"], [])
        per.extend(out["results"])  # tasks of one (policy, set) are in draw order (plan order)
        if out["trials"]:
            trials.setdefault(out["policy"], {}).setdefault(out["set"], []).extend(out["trials"])
        w = walls.setdefault(out["policy"], {})
        w[out["set"]] = w.get(out["set"], 0.0) + out["wall_time"]
    wall = time.perf_counter() - t0
    report = build_report2(specs, results, trials, walls, track_names, set_names, reference, skipped,
                           _provenance(wall, jobs, argv, set_names, timeout))  # fmt: skip
    return Leaderboard2(report, results)


def _provenance(wall: float, jobs: int, argv: Sequence[str] | None, set_names: Sequence[str],
                timeout: float | None) -> dict[str, Any]:  # fmt: skip
    from .output import provenance

    prov = provenance(wall, jobs, argv, {s: [get_set(s).seed] for s in set_names}, timeout)
    prov["suite_version"] = SUITE2_VERSION
    prov["set_timeout_s"] = prov.pop("episode_timeout_s")
    return prov


def _draw_record(d: Any, r: dict[str, Any], rho: float, fail: bool) -> dict[str, Any]:
    return {"index": d.index, "component": d.component, "seed": d.seed, "ratio": rho, "failed": fail, **r}


def build_report2(
    specs: Sequence[PolicySpec],
    results: dict[str, dict[str, list[dict[str, Any]]]],
    trials: dict[str, dict[str, list[Any]]],
    walls: dict[str, dict[str, float]],
    track_names: Sequence[str],
    set_names: Sequence[str],
    reference: str,
    skipped: Sequence[dict[str, str]],
    prov: dict[str, Any],
) -> dict[str, Any]:
    """The suite-2.0 JSON document (``leaderboard.json``; the source of the table, Markdown and CSV).

    Layout: ``schema_version`` 2, ``suite_version`` "2.0", ``provenance``, ``scoring`` (the rules),
    ``tracks`` {name: {sets, description, ranking [...], excluded [...]}}, ``sets`` {name: {n_draws, seed,
    ranges, components, ... and, for the sets that ran, ranking [...] and excluded [...]}}, ``policies``
    [{label, spec, exposure, sets {name: {wall_time, runs [per draw: index, component, seed, ratio, failed,
    rms_r, rms_phi, rms, diverged, divergence_time, reason, error, error_kind]}}, trials}], ``skipped``.
    A ranking entry: policy, rank, failure_rate (with failure_ci_low/high), iqm_ratio, ci_low, ci_high,
    prob_improvement (with poi_ci_low/high), rms_median [m], n_draws, n_failed, exposure.
    """
    exposures = {s.label: policy_exposure(s) for s in specs}
    strata = {name: [d.component for d in get_set(name).draws] for name in set_names}

    def ranking(names: Sequence[str]) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
        ran = [s.label for s in specs if all(n in results.get(s.label, {}) for n in names)]
        touched = {p: sorted(set(exposures[p]["touches"]) & set(names)) for p in ran}
        excluded = [{"policy": p, "reason": "declared training/selection on " + ", ".join(touched[p])}
                    for p in ran if touched[p]]  # fmt: skip
        keep = [p for p in ran if not touched[p]]
        if reference not in keep:
            keep.insert(0, reference)
        scores = scoring.score_group({p: results[p] for p in {*keep, reference}}, {n: strata[n] for n in names},
                                     reference, keep)  # fmt: skip
        return [{**sc.to_dict(), "exposure": exposures[sc.policy]["status"]} for sc in scores], excluded

    sets_doc = distributions()
    for name in set_names:
        rk, ex = ranking([name])
        sets_doc[name]["ranking"] = rk
        sets_doc[name]["excluded"] = ex
    tracks_doc = {}
    for t in track_names:
        rk, ex = ranking(TRACKS[t])
        tracks_doc[t] = {"sets": list(TRACKS[t]), "description": TRACK_DESCRIPTIONS[t], "ranking": rk,
                         "excluded": ex}  # fmt: skip
    pols = []
    for s in specs:
        per = {}
        for name, res in results.get(s.label, {}).items():
            rho = scoring.draw_ratios(res, results[reference][name])
            per[name] = {"wall_time": round(walls.get(s.label, {}).get(name, 0.0), 3),
                         "runs": [_draw_record(d, r, float(x), scoring.is_failure(r))
                                  for d, r, x in zip(get_set(name).draws, res, rho, strict=True)]}  # fmt: skip
        pols.append({"label": s.label, "spec": s.describe(), "exposure": exposures[s.label], "sets": per,
                     "trials": trials.get(s.label, {})})  # fmt: skip
    return {
        "schema_version": 2,
        "suite_version": SUITE2_VERSION,
        "provenance": prov,
        "scoring": {
            "reference": reference,
            "fail_rms": scoring.FAIL_RMS,
            "failed_ratio": "a failed draw enters at rho = fail_rms / rms(reference) (never better than a success)",
            "bootstrap": {"n_resamples": scoring.stats.N_RESAMPLES, "seed": scoring.stats.BOOTSTRAP_SEED,
                          "confidence": 0.95, "strata": "the components of each set"},
            "rank": "failure rate first, then IQM of rho; overlapping 95 % CIs are ties (rank = 1 + policies that "
                    "beat it)",
            "doc": scoring.__doc__,
        },
        "tracks": tracks_doc,
        "sets": sets_doc,
        "policies": pols,
        "skipped": list(skipped),
    }


__all__ = [
    "DEFAULT_SET_TIMEOUT",
    "EXPOSURE_KEY",
    "ILC_TRIALS",
    "Leaderboard2",
    "build_report2",
    "plan",
    "policy_exposure",
    "relearned_ilc_result",
    "run_suite2",
    "run_task",
    "select",
]
