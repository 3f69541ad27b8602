"""Sweeps: spec expansion, statistics over seeds, result tables, and tiny sweeps on Ray Tune.

The Ray tests share one local Ray runtime (``num_cpus=2``, no dashboard, temp dir under
/tmp) started once for the module and shut down at its end; they skip when Ray or
Stable-Baselines3 is not installed. Budgets are tiny (a few hundred PPO steps): the tests
check the machinery (every trial trained to its budget, evaluated, checkpointed, gathered,
retried after a killed worker), not learning.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import local_ray_runtime

from sosmc_gym.bench.sweep import SweepSpec, TrialConfig, bootstrap_ci, iqm, summarize
from sosmc_gym.bench.sweep.results import render_markdown, summarize_groups, trial_record, write_results
from sosmc_gym.bench.sweep.trial import train_argv
from sosmc_gym.errors import SosmcError

#: PPO settings that make a chunk take well under a second.
TINY = (("n_steps", 100), ("batch_size", 50), ("n_epochs", 1))


def tiny_spec(seeds=(0, 1), timesteps=400, chunks=2, **kw) -> SweepSpec:
    return SweepSpec(algos=("ppo",), residuals=("sosmc",), seeds=seeds, timesteps=timesteps, chunks=chunks,
                     n_envs=1, fixed=TINY, scenarios=("nominal",), **kw)


# ---------------------------------------------------------------------------
# statistics
def test_iqm_is_the_mean_of_the_middle_half():
    x = [10.0, 1.0, 3.0, 2.0, 100.0, 4.0, 5.0, 6.0]  # sorted: 1 2 3 4 5 6 10 100
    assert iqm(x) == pytest.approx(np.mean([3.0, 4.0, 5.0, 6.0]))
    assert iqm([1.0, 2.0, 3.0, 4.0, 1000.0]) == pytest.approx(3.0)  # trims one value per side


def test_bootstrap_ci_brackets_the_mean_and_shrinks_with_more_seeds():
    rng = np.random.default_rng(1)
    small = rng.normal(1.0, 0.2, size=5)
    big = rng.normal(1.0, 0.2, size=80)
    lo, hi = bootstrap_ci(small)
    assert small.min() <= lo < small.mean() < hi <= small.max()
    lo2, hi2 = bootstrap_ci(big)
    assert hi2 - lo2 < hi - lo
    # roughly the normal-theory width 2 * 1.96 * sigma / sqrt(n) for large n
    assert hi2 - lo2 == pytest.approx(2 * 1.96 * big.std(ddof=1) / math.sqrt(big.size), rel=0.2)
    assert bootstrap_ci(small) == (lo, hi), "the interval must be reproducible"


def test_summary_edge_cases():
    one = summarize([0.5, None])
    assert (one.n, one.mean, one.ci_low, one.ci_high, one.std) == (1, 0.5, None, None, None)
    same = summarize([2.0, 2.0, 2.0])
    assert (same.ci_low, same.ci_high, same.iqm) == (2.0, 2.0, 2.0)
    empty = summarize([None, None])
    assert (empty.n, empty.mean) == (0, None)
    with pytest.raises(SosmcError, match="finite or None"):
        summarize([1.0, math.inf])
    with pytest.raises(SosmcError, match="at least 2 values"):
        bootstrap_ci([1.0])


# ---------------------------------------------------------------------------
# the spec
def test_spec_expands_the_cross_product_with_seeds_innermost():
    spec = SweepSpec(algos=("ppo", "sac"), residuals=("sosmc", "none"), seeds=(0, 1, 2), timesteps=1000,
                     chunks=3, grid=(("learning_rate", (1e-4, 3e-4)),), fixed=(("gamma", 0.99),))
    trials = spec.trials()
    assert len(trials) == 2 * 2 * 2 * 3
    assert len({t.name for t in trials}) == len(trials)
    assert [t.seed for t in trials[:3]] == [0, 1, 2]
    assert len(spec.groups()) == 8
    assert trials[0].overrides == (("gamma", 0.99), ("learning_rate", 0.0001))
    assert trials[0].group == "ppo/sosmc/gamma=0.99/learning_rate=0.0001"
    assert spec.chunk_targets() == [334, 667, 1000]
    assert SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert TrialConfig.from_dict(json.loads(json.dumps(trials[5].to_dict()))) == trials[5]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"algos": ("dqn",)}, r"Unknown algo 'dqn'\. Available: \['ppo', 'sac', 'td3', 'recurrent_ppo'\]"),
        ({"residuals": ("lqr",)}, r"Unknown residual 'lqr'\. Available"),
        ({"seeds": (1, 1)}, "seeds must be distinct"),
        ({"seeds": ()}, "at least one seed"),
        ({"timesteps": 0}, "timesteps must be an integer >= 1"),
        ({"chunks": 5, "timesteps": 3}, r"chunks \(5\) cannot exceed timesteps \(3\)"),
        ({"grid": (("lr", (1, 2)),), "fixed": (("lr", 3),)}, r"set twice.*\['lr'\]"),
        ({"scenarios": ("moon",)}, r"Unknown scenario 'moon'\. Available: \['nominal'"),
    ],
)
def test_spec_validation(kwargs, message):
    with pytest.raises(SosmcError, match=message):
        SweepSpec(**kwargs)


def test_train_argv_is_the_baselines_command_line(tmp_path):
    spec = tiny_spec(timesteps=1000, chunks=4, randomize=True)
    argv = train_argv(spec.trials()[1], spec, 500, tmp_path, tmp_path / "r.zip")
    train = pytest.importorskip("sosmc_gym.baselines.train")
    import argparse

    p = argparse.ArgumentParser()
    train.add_arguments(p)
    a = p.parse_args(argv)
    assert (a.algo, a.residual, a.seed, a.timesteps, a.n_envs, a.randomize) == ("ppo", "sosmc", 1, 500, 1, True)
    assert a.resume == tmp_path / "r.zip"
    assert sorted(a.set) == ["batch_size=50", "n_epochs=1", "n_steps=100"]


# ---------------------------------------------------------------------------
# the result tables
def _fake_records():
    spec = SweepSpec(seeds=(0, 1, 2), grid=(("learning_rate", (1e-4, 3e-4)),), timesteps=10, chunks=1)
    recs = []
    for t, score in zip(spec.trials(), [0.9, 1.0, 1.1, 0.5, 0.6, None], strict=True):
        m = None if score is None else {"score": score, "rms_nominal": score * 1e-4, "n_diverged": 0, "done": True}
        recs.append(trial_record(t.to_dict(), m, "" if m else "RuntimeError: boom"))
    return spec, recs


def test_summaries_average_the_finished_seeds_only(tmp_path):
    spec, recs = _fake_records()
    s = summarize_groups(recs, spec.groups())
    g1, g2 = spec.groups()
    assert s[g1]["score"].n == 3
    assert s[g1]["score"].mean == pytest.approx(1.0)
    assert s[g2]["score"].n == 2  # the failed seed is not averaged in
    assert s[g2]["score"].mean == pytest.approx(0.55)
    assert [r["status"] for r in recs].count("error") == 1
    md = render_markdown(s)
    assert md.count("\n") == 4  # header, rule, two configurations
    assert "1 [" in md.splitlines()[2]
    report = {"trials": recs, "summary": {g: {k: v.to_dict() for k, v in per.items()} for g, per in s.items()}}
    files = write_results(tmp_path, report, plots=True)
    names = {f.name for f in files}
    assert {"results.json", "trials.csv", "summary.csv", "summary.md", "score.png", "rms_nominal.png"} <= names
    rows = (tmp_path / "summary.csv").read_text().splitlines()
    assert rows[0] == "group,metric,n,mean,ci_low,ci_high,iqm,median,std"
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 1 + 6


# ---------------------------------------------------------------------------
# sweeps on Ray Tune
@pytest.fixture(scope="module")
def ray_runtime():
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    pytest.importorskip("stable_baselines3")
    with local_ray_runtime(ray):
        yield ray


def _check_complete(report, spec):
    targets = spec.chunk_targets()
    assert len(report["trials"]) == len(spec.trials())
    for r in report["trials"]:
        assert r["status"] == "ok", r["error"]
        assert r["timesteps"] == spec.timesteps
        assert [h["chunk"] for h in r["history"]] == list(range(1, spec.chunks + 1))
        assert [h["timesteps"] for h in r["history"]] == targets
        m = r["metrics"]
        assert math.isfinite(m["score"])
        assert m["score"] > 0
        assert m["rms_nominal"] == pytest.approx(math.hypot(m["rms_r_nominal"], m["rms_phi_nominal"]))


def _check_outputs(report, spec, out: Path) -> None:
    """The gathered table and the files of a finished sweep."""
    (group,) = spec.groups()
    scores = [r["metrics"]["score"] for r in report["trials"]]
    s = report["summary"][group]["score"]
    assert s["n"] == len(spec.seeds)
    assert s["mean"] == pytest.approx(np.mean(scores))
    assert s["ci_low"] <= s["mean"] <= s["ci_high"]
    # a residual agent after a few hundred steps stays close to its base controller (score 1)
    assert all(0.5 < v < 2.0 for v in scores)
    # the reference result is the leaderboard's SOSMC gamma=100 on the nominal scenario
    assert 1e-5 < report["reference"]["rms"]["nominal"] < 2e-4
    for name in ("results.json", "summary.md", "summary.csv", "trials.csv", "plots/score.png", "spec.json"):
        assert (out / name).exists(), name
    assert (out / "tune" / "sweep").is_dir()
    assert json.loads((out / "results.json").read_text())["backend"]["backend"] == "ray"
    assert group in (out / "summary.md").read_text()


@pytest.mark.slow
def test_tiny_sweep_end_to_end_on_ray(ray_runtime, tmp_path):
    from sosmc_gym.bench.sweep import run_sweep

    spec = tiny_spec()
    report = run_sweep(spec, tmp_path / "sw", backend="ray", verbose=0)
    assert ray_runtime.is_initialized(), "run_sweep must not stop a runtime it did not start"
    _check_complete(report, spec)
    _check_outputs(report, spec, tmp_path / "sw")
    assert all(r["attempts"] == 1 for r in report["trials"])


def _kill_first_running_trial(root: Path, chunks: int, stop: threading.Event, killed: list) -> None:
    """Wait until a trial has reported a chunk but not its last one, then SIGKILL its worker."""
    while not stop.is_set():
        for f in root.glob("trials/*/worker.json"):
            try:
                info = json.loads(f.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if info["attempt"] == 1 and 1 <= info["chunks_done"] < chunks:
                os.kill(info["pid"], signal.SIGKILL)
                killed.append(f.parent.name)
                return
        time.sleep(0.02)


@pytest.mark.slow  # 60 to 90 s (Ray Tune trains 3 trials); a worker dying in the pool: test_reliability.py
def test_tiny_sweep_survives_a_killed_worker(ray_runtime, tmp_path):
    """A tiny sweep end to end on Ray Tune, with one trial's worker process killed mid-trial."""
    from sosmc_gym.bench.sweep import run_sweep

    spec = tiny_spec(timesteps=600, chunks=3)
    out = tmp_path / "sw"
    stop, killed = threading.Event(), []
    killer = threading.Thread(target=_kill_first_running_trial, args=(out, spec.chunks, stop, killed), daemon=True)
    killer.start()
    try:
        report = run_sweep(spec, out, backend="ray", max_failures=2, verbose=0)
    finally:
        stop.set()
        killer.join(5)
    assert len(killed) == 1, "the test did not manage to kill a worker mid-trial"
    assert ray_runtime.is_initialized(), "run_sweep must not stop a runtime it did not start"
    _check_complete(report, spec)  # every trial reported, trained to its budget, no chunk lost
    _check_outputs(report, spec, out)
    by_slug = {r["trial"].replace("/", "__"): r for r in report["trials"]}
    victim = by_slug[killed[0]]
    assert victim["attempts"] == 2, "the killed trial must have been restarted once, from its checkpoint"
    others = [r for r in report["trials"] if r is not victim]
    assert all(r["attempts"] == 1 for r in others)
    # the restart continued from the checkpoint: the first chunks were reported by attempt 1
    assert victim["history"][0]["attempts"] == 1
    assert victim["history"][-1]["attempts"] == 2


@pytest.mark.slow
def test_resume_keeps_finished_trials_and_local_equals_ray(ray_runtime, tmp_path):
    from sosmc_gym.bench.sweep import run_sweep

    spec = tiny_spec()
    first = run_sweep(spec, tmp_path / "ray", backend="ray", verbose=0)
    with pytest.raises(SosmcError, match="already holds a sweep"):
        run_sweep(spec, tmp_path / "ray", backend="ray", verbose=0)
    with pytest.raises(SosmcError, match="different sweep"):
        run_sweep(tiny_spec(seeds=(0, 5)), tmp_path / "ray", backend="ray", resume=True, verbose=0)
    again = run_sweep(spec, tmp_path / "ray", backend="ray", resume=True, verbose=0)
    assert [r["metrics"] for r in again["trials"]] == [r["metrics"] for r in first["trials"]]
    local = run_sweep(spec, tmp_path / "local", backend="local", num_cpus=2)
    _check_complete(local, spec)
    # training is a pure function of the seed: same agents, same evaluation, either backend
    assert [r["metrics"]["score"] for r in local["trials"]] == [r["metrics"]["score"] for r in first["trials"]]
    again_local = run_sweep(spec, tmp_path / "local", backend="local", num_cpus=2, resume=True)
    assert [r["metrics"] for r in again_local["trials"]] == [r["metrics"] for r in local["trials"]]


@pytest.mark.slow
def test_interrupted_sweep_resumes_where_it_stopped(ray_runtime, tmp_path):
    """Ctrl-C (SIGINT) a ``sosmc-gym sweep`` run mid-trial, then ``--resume`` it."""
    import subprocess
    import sys

    from sosmc_gym.bench.sweep import run_sweep

    spec = tiny_spec(seeds=(0,), timesteps=600, chunks=3)
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "sosmc_gym.cli", "sweep", "--seeds", "0", "--timesteps", "600", "--chunks", "3",
           "--n-envs", "1", "--scenarios", "nominal", "--out", str(out), "--verbose", "0", "--num-cpus", "1",
           *(a for k, v in TINY for a in ("--set", f"{k}={v}"))]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        worker = out / "trials" / "ppo__sosmc__batch_size=50__n_epochs=1__n_steps=100__seed=0" / "worker.json"
        while time.monotonic() < deadline and proc.poll() is None:
            if worker.exists() and json.loads(worker.read_text() or "{}").get("chunks_done", 0) >= 1:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        proc.wait(120)
    finally:
        if proc.poll() is None:  # pragma: no cover - the sweep did not stop on SIGINT
            proc.kill()
            proc.wait()
    done_before = json.loads(worker.read_text())["chunks_done"]
    assert done_before < spec.chunks
    report = run_sweep(spec, out, backend="ray", resume=True, verbose=0)
    _check_complete(report, spec)
    (rec,) = report["trials"]
    assert rec["attempts"] == 2
    assert [h["attempts"] for h in rec["history"]][:done_before] == [1] * done_before


@pytest.mark.slow
def test_local_backend_retries_after_a_killed_pool_worker(tmp_path):
    pytest.importorskip("stable_baselines3")
    from sosmc_gym.bench.sweep import run_sweep

    spec = tiny_spec(timesteps=600, chunks=3)
    out = tmp_path / "sw"
    stop, killed = threading.Event(), []
    killer = threading.Thread(target=_kill_first_running_trial, args=(out, spec.chunks, stop, killed), daemon=True)
    killer.start()
    try:
        report = run_sweep(spec, out, backend="local", num_cpus=2, max_failures=2)
    finally:
        stop.set()
        killer.join(5)
    assert len(killed) == 1
    _check_complete(report, spec)
    victim = next(r for r in report["trials"] if r["trial"].replace("/", "__") == killed[0])
    assert victim["attempts"] == 2
    assert victim["history"][0]["attempts"] == 1


