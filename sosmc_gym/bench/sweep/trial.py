"""One sweep trial: train an agent in chunks with ``sosmc_gym.baselines.train``, evaluate it on the suite.

The trial is backend-agnostic: :func:`run_trial` trains ``spec.chunks`` chunks, each by one
call of the RL baselines' entry point ``sosmc_gym.baselines.train.run`` (its command-line contract:
``--algo --residual --seed --timesteps --set --n-envs --randomize --out --resume``), so each
chunk continues from the previous chunk's model (``--resume``). After every chunk the final
model is evaluated on the leaderboard scenarios (:func:`evaluate_agent`) and the trial
*reports* ``(metrics, checkpoint_dir)``; the checkpoint directory holds

- ``model.zip`` / ``model.json``: the SB3 model and its metadata after the chunk,
- ``state.json``: the trial, the chunks done, the timesteps, the attempt number and the
  metrics history.

Given such a directory as ``restore``, :func:`run_trial` continues after its last chunk,
so an interrupted or failed trial loses at most one chunk of training. The Ray Tune
trainable (:func:`tune_trainable`) reports through :func:`ray.tune.report`, the local
backend (:func:`local_trial`) keeps the checkpoints in the trial's folder.

A trial with a context (:meth:`~sosmc_gym.bench.sweep.spec.SweepSpec.trial_context`: the sweep's base
context with the trial's context axes) writes it to ``<trial_dir>/context.json``, trains on it
(``--context``) and is evaluated on it too: :func:`evaluate_agent` adds the ``*_context`` metrics
(the agent's RMS on that task and its ratio to SOSMC gamma=100's on the same task) to the suite's.

The training scripts live in the source checkout (``baselines/``, beside ``sosmc_gym/``):
:func:`import_train` finds them there when they are not importable otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import SosmcError
from ...files import atomic_write
from ...sim.context import Context
from .spec import SweepSpec, TrialConfig

#: Label of the trained agent inside its own scoring (the reference is SOSMC gamma=100).
TRIAL_LABEL = "trial"

#: ``report(metrics, checkpoint_dir)``: called after each chunk.
Report = Callable[[dict[str, Any], Path], None]

#: File of a trial's context in its folder (``Context.to_json``), the ``--context`` of its training.
CONTEXT_FILE = "context.json"

#: Name of the trial's own context among the evaluated scenarios (its episodes: ``rms_context``, ...).
CONTEXT_SCENARIO = "context"


def import_train() -> Any:
    """The :mod:`sosmc_gym.baselines.train` module (imported lazily: it pulls in SB3 and torch)."""
    from ...baselines import train

    return train


def trial_slug(trial: TrialConfig) -> str:
    """A file-name-safe form of :attr:`TrialConfig.name`."""
    keep = "-_.=+"
    return "".join(c if c.isalnum() or c in keep else "_" for c in trial.name.replace("/", "__"))


# ---------------------------------------------------------------------------
# evaluation on the leaderboard suite
@dataclass(frozen=True)
class SuiteReference:
    """The reference policy's results on the evaluated scenarios (computed once per sweep).

    Attributes
    ----------
    scenarios : tuple of str
        Suite entries.
    groups : dict
        Fixed scenario -> suite entry (a randomized draw -> its set).
    bounds : dict
        Fixed scenario -> worst-case RMS ``B(s)`` a diverged run is counted as [m].
    rms : dict
        Fixed scenario -> the reference's root-sum-square RMS [m] (None if it diverged).
    """

    scenarios: tuple[str, ...]
    groups: dict[str, str]
    bounds: dict[str, float]
    rms: dict[str, float | None]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {"scenarios": list(self.scenarios), "groups": self.groups, "bounds": self.bounds, "rms": self.rms}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SuiteReference:
        """Inverse of :meth:`to_dict`."""
        return cls(tuple(d["scenarios"]), dict(d["groups"]), dict(d["bounds"]), dict(d["rms"]))


def _fixed_scenarios(names: Sequence[str]) -> list[tuple[Any, str]]:
    from ..scenarios import SCENARIOS, expand

    return [(fixed, name) for name in names for fixed in expand(SCENARIOS[name])]


def suite_reference(names: Sequence[str], backend: Any = None) -> SuiteReference:
    """Run the leaderboard's reference policy (SOSMC gamma=100) on the scenarios ``names``.

    Parameters
    ----------
    names : sequence of str
        Suite entries (:data:`sosmc_gym.bench.scenarios.SCENARIOS`).
    backend : sosmc_gym.bench.backends.Backend, optional
        Where the episodes run (default: this process).
    """
    from ..leaderboard.policies import REFERENCE_LABEL, reference_specs
    from ..leaderboard.run import run_episode

    ref = next(s for s in reference_specs() if s.label == REFERENCE_LABEL)
    tasks = [(ref, fixed, group) for fixed, group in _fixed_scenarios(names)]
    if backend is None:
        episodes = [run_episode(*t) for t in tasks]
    else:
        episodes = backend.map(run_episode, *zip(*tasks, strict=True))
    return SuiteReference(
        tuple(names),
        {fixed.name: group for fixed, group in _fixed_scenarios(names)},
        {fixed.name: fixed.max_rms() for fixed, _ in _fixed_scenarios(names)},
        {ep.scenario: ep.rms for ep in episodes},
    )


def evaluate_agent(model_zip: Path, reference: SuiteReference, context: Context | None = None) -> dict[str, Any]:
    """Evaluate a trained model (``model.zip`` + ``model.json``) on the reference's scenarios (and ``context``).

    Each fixed scenario is one deterministic episode (:func:`sosmc_gym.bench.leaderboard.run.run_episode`:
    fresh env, the scenario's seed and base-controller initial estimate), scored exactly as the
    leaderboard scores it (:func:`sosmc_gym.bench.leaderboard.scoring.score_policies`, relative to
    SOSMC gamma=100). With ``context`` (the trial's task) the model and the reference also run one
    episode each on the scenario ``"context"`` of that context (seed 0); it does not enter ``score``.

    Returns
    -------
    dict
        ``score`` (leaderboard score, lower is better, 1 = the reference), ``n_diverged``,
        ``rms`` (fixed scenario -> root-sum-square RMS [m], None if diverged), ``ratio``
        (suite entry -> geometric-mean ratio to the reference) and, if ``nominal`` was
        evaluated, ``rms_nominal``, ``rms_r_nominal``, ``rms_phi_nominal`` [m] (None if diverged);
        with ``context``: ``rms_context``, ``rms_r_context``, ``rms_phi_context`` [m] (None if diverged),
        ``diverged_context``, ``rms_reference_context`` [m] (SOSMC gamma=100 there) and ``ratio_context``
        (``rms_context / rms_reference_context``; None if either diverged).
    """
    from ..leaderboard.policies import REFERENCE_LABEL, PolicySpec
    from ..leaderboard.run import run_episode
    from ..leaderboard.scoring import score_policies

    spec = PolicySpec(TRIAL_LABEL, "agent", str(model_zip))
    episodes = [run_episode(spec, fixed, group) for fixed, group in _fixed_scenarios(reference.scenarios)]
    errors = [f"{ep.scenario}: {ep.error}" for ep in episodes if ep.error]
    if errors and len(errors) == len(episodes):
        raise SosmcError(f"the trained model could not be evaluated: {errors[0]}")
    rms = {ep.scenario: ep.rms for ep in episodes}
    scores = score_policies({TRIAL_LABEL: rms, REFERENCE_LABEL: reference.rms}, reference.groups,
                            reference.bounds, REFERENCE_LABEL)
    mine = next(p for p in scores if p.label == TRIAL_LABEL)
    out: dict[str, Any] = {
        "score": mine.score,
        "n_diverged": mine.n_diverged,
        "rms": rms,
        "ratio": {g: gs.ratio for g, gs in mine.groups.items()},
        "eval_errors": errors,
    }
    nominal = next((ep for ep in episodes if ep.scenario == "nominal"), None)
    if nominal is not None:
        ok = not nominal.diverged
        out["rms_nominal"] = nominal.rms
        out["rms_r_nominal"] = nominal.metrics.get("rms_r") if ok else None
        out["rms_phi_nominal"] = nominal.metrics.get("rms_phi") if ok else None
    if context is not None:
        out.update(evaluate_on_context(spec, context))
        if out.get("error_context"):
            errors.append(f"{CONTEXT_SCENARIO}: {out['error_context']}")
    return out


def context_scenario(context: Context) -> Any:
    """The trial's context as the fixed leaderboard scenario :data:`CONTEXT_SCENARIO` (seed 0)."""
    from ..scenarios import Scenario

    return Scenario(CONTEXT_SCENARIO, "the trial's training context", context=context)


def evaluate_on_context(spec: Any, context: Context) -> dict[str, Any]:
    """The ``*_context`` metrics of :func:`evaluate_agent`: the policy ``spec`` (a leaderboard
    :class:`~sosmc_gym.bench.leaderboard.policies.PolicySpec`) and SOSMC gamma=100, one episode each on the
    scenario :func:`context_scenario` of ``context``; ``error_context`` is the policy's failure ("" if none)."""
    from ..leaderboard.policies import REFERENCE_LABEL, reference_specs
    from ..leaderboard.run import run_episode

    scenario = context_scenario(context)
    ref_spec = next(s for s in reference_specs() if s.label == REFERENCE_LABEL)
    ep = run_episode(spec, scenario, CONTEXT_SCENARIO)
    ref = run_episode(ref_spec, scenario, CONTEXT_SCENARIO)
    ok, ref_ok = not ep.diverged, not ref.diverged
    return {
        "rms_context": ep.rms if ok else None,
        "rms_r_context": ep.metrics.get("rms_r") if ok else None,
        "rms_phi_context": ep.metrics.get("rms_phi") if ok else None,
        "diverged_context": not ok,
        "error_context": ep.error,
        "rms_reference_context": ref.rms if ref_ok else None,
        "ratio_context": ep.rms / ref.rms if ok and ref_ok and ref.rms else None,
    }


# ---------------------------------------------------------------------------
# training in chunks
def train_argv(trial: TrialConfig, spec: SweepSpec, target: int, out: Path, resume: Path | None,
               context_file: Path | None = None) -> list[str]:  # fmt: skip
    """The ``sosmc_gym.baselines.train`` command line of one chunk (``target``: cumulative timesteps;
    ``context_file``: the trial's context, ``--context``)."""
    chunk = max(1, spec.chunk_targets()[0])
    argv = ["--algo", trial.algo, "--residual", trial.residual, "--seed", str(trial.seed),
            "--timesteps", str(target), "--out", str(out), "--no-progress",
            "--eval-freq", str(chunk), "--checkpoint-freq", str(10 * spec.timesteps + 1)]  # fmt: skip
    if spec.n_envs is not None:
        argv += ["--n-envs", str(spec.n_envs)]
    if spec.randomize:
        argv.append("--randomize")
    for key, value in trial.overrides:
        argv += ["--set", f"{key}={json.dumps(value)}"]
    if resume is not None:
        argv += ["--resume", str(resume)]
    if context_file is not None:
        argv += ["--context", str(context_file)]
    return argv


def train_chunk(trial: TrialConfig, spec: SweepSpec, target: int, out: Path, resume: Path | None,
                context_file: Path | None = None) -> dict[str, Any]:  # fmt: skip
    """Train up to ``target`` cumulative timesteps (from ``resume`` if given, on the context of
    ``context_file`` if given); the run's ``final.json``."""
    import argparse

    train = import_train()
    argv = train_argv(trial, spec, target, out, resume, context_file)
    parser = argparse.ArgumentParser(prog="sosmc_gym.baselines.train")
    train.add_arguments(parser)
    code = train.run(parser.parse_args(argv), argv)
    if code:
        raise RuntimeError(f"sosmc_gym.baselines.train exited with {code} for {trial.name} (argv {argv})")
    return json.loads((out / "final.json").read_text())


def _write_live(trial_dir: Path, state: dict[str, Any]) -> None:
    info = {"pid": os.getpid(), "host": socket.gethostname(), "attempt": state["attempts"],
            "chunks_done": state["chunk"], "time": time.time()}
    tmp = trial_dir / "worker.json.tmp"
    tmp.write_text(json.dumps(info))
    tmp.replace(trial_dir / "worker.json")


def run_trial(
    trial: TrialConfig,
    spec: SweepSpec,
    reference: SuiteReference,
    trial_dir: Path,
    restore: Path | None = None,
    report: Report | None = None,
) -> dict[str, Any]:
    """Train and evaluate one trial; report after each chunk; return the last metrics.

    Parameters
    ----------
    trial : TrialConfig
        What to train.
    spec : SweepSpec
        Budget (``timesteps``, ``chunks``) and training options.
    reference : SuiteReference
        Scenarios and reference results of the evaluation.
    trial_dir : Path
        The trial's working folder (training output in ``train/``; ``worker.json`` names the
        process running the trial: pid, host, attempt, chunks done).
    restore : Path, optional
        A checkpoint directory written by a previous report: continue after its last chunk.
    report : callable, optional
        ``report(metrics, checkpoint_dir)`` after each chunk; the directory is deleted
        when it returns (copy what you keep).

    Returns
    -------
    dict
        The metrics of the last chunk (see :func:`evaluate_agent`) plus ``timesteps``,
        ``chunk``, ``attempts``, ``train_wall_time_s``, ``trial`` and ``group``.
    """
    trial_dir = Path(trial_dir)
    trial_dir.mkdir(parents=True, exist_ok=True)
    out = trial_dir / "train"
    state: dict[str, Any] = {"trial": trial.to_dict(), "chunk": 0, "timesteps": 0, "attempts": 0,
                             "train_wall_time_s": 0.0, "history": []}  # fmt: skip
    resume: Path | None = None
    if restore is not None:
        saved = json.loads((Path(restore) / "state.json").read_text())
        if saved["trial"] != trial.to_dict():
            raise SosmcError(f"checkpoint {str(restore)!r} belongs to {saved['trial']}, not to {trial.to_dict()}")
        state = saved
        out.mkdir(parents=True, exist_ok=True)
        resume = out / "resume.zip"
        shutil.copyfile(Path(restore) / "model.zip", resume)
        shutil.copyfile(Path(restore) / "model.json", out / "resume.json")
    state["attempts"] += 1
    _write_live(trial_dir, state)
    context = spec.trial_context(trial)
    context_file = None
    if context is not None:
        context_file = atomic_write(trial_dir / CONTEXT_FILE, context.to_json(indent=1) + "\n")
    targets = spec.chunk_targets()
    metrics: dict[str, Any] = dict(state["history"][-1]) if state["history"] else {}
    while state["chunk"] < len(targets):
        target = targets[state["chunk"]]
        final = train_chunk(trial, spec, target, out, resume, context_file)
        state["chunk"] += 1
        state["timesteps"] = int(final.get("timesteps", target))
        state["train_wall_time_s"] += float(final.get("wall_time_s") or 0.0)
        metrics = evaluate_agent(out / "final.zip", reference, context)
        metrics.update(timesteps=state["timesteps"], chunk=state["chunk"], attempts=state["attempts"],
                       train_wall_time_s=state["train_wall_time_s"], trial=trial.name, group=trial.group,
                       done=state["chunk"] == len(targets))  # fmt: skip
        state["history"].append(metrics)
        resume = out / "resume.zip"
        shutil.copyfile(out / "final.zip", resume)
        shutil.copyfile(out / "final.json", out / "resume.json")
        if report is not None:
            with tempfile.TemporaryDirectory(prefix="ckpt_", dir=trial_dir) as tmp:
                d = Path(tmp)
                shutil.copyfile(out / "final.zip", d / "model.zip")
                shutil.copyfile(out / "final.json", d / "model.json")
                (d / "state.json").write_text(json.dumps(state, indent=1))
                report(metrics, d)
        _write_live(trial_dir, state)
    return metrics


# ---------------------------------------------------------------------------
# the two ways of running a trial
def local_trial(trial_d: dict[str, Any], spec_d: dict[str, Any], reference_d: dict[str, Any],
                trial_dir: str) -> dict[str, Any]:
    """A trial for the local process pool: checkpoints in ``<trial_dir>/checkpoint/``.

    A finished trial (``result.json`` present) is not trained again; an unfinished one
    resumes from its last checkpoint. Arguments are plain dicts (picklable, see the
    ``to_dict`` methods).
    """
    trial, spec = TrialConfig.from_dict(trial_d), SweepSpec.from_dict(spec_d)
    d = Path(trial_dir)
    done = d / "result.json"
    if done.exists():
        return json.loads(done.read_text())
    ckpt = d / "checkpoint"

    def keep(metrics: dict[str, Any], src: Path) -> None:
        tmp = d / "checkpoint.new"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(src, tmp)
        shutil.rmtree(ckpt, ignore_errors=True)
        tmp.replace(ckpt)
        with (d / "progress.jsonl").open("a") as f:
            f.write(json.dumps(metrics) + "\n")

    metrics = run_trial(trial, spec, SuiteReference.from_dict(reference_d), d,
                        restore=ckpt if (ckpt / "state.json").exists() else None, report=keep)
    tmp = d / "result.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=1))
    tmp.replace(done)
    return metrics


def tune_trainable(config: dict[str, Any], spec: dict[str, Any] | None = None,
                   reference: dict[str, Any] | None = None, work_root: str | None = None) -> None:
    """The Ray Tune function trainable of a sweep (``config["trial"]``: a :meth:`TrialConfig.to_dict`).

    ``spec``, ``reference`` and ``work_root`` are bound with :func:`ray.tune.with_parameters`.
    The trial works in ``<work_root>/<trial_slug>`` on the node that runs it (default: Tune's
    trial directory). Restores from :func:`ray.tune.get_checkpoint` (a retried or resumed
    trial) and reports every chunk with :func:`ray.tune.report` and its checkpoint, which
    Tune persists in the run's storage.
    """
    from ray import tune

    if spec is None or reference is None:
        raise SosmcError("tune_trainable needs spec= and reference= (bind them with tune.with_parameters)")
    trial = TrialConfig.from_dict(config["trial"])
    ctx = tune.get_context()
    trial_dir = Path(work_root) / trial_slug(trial) if work_root else Path(ctx.get_trial_dir())
    ckpt = tune.get_checkpoint()

    def report(metrics: dict[str, Any], d: Path) -> None:
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(d)))

    with ckpt.as_directory() if ckpt is not None else nullcontext(None) as restore:
        local = None
        if restore is not None:  # copy out of Tune's directory before training
            local = trial_dir / "restored"
            shutil.rmtree(local, ignore_errors=True)
            shutil.copytree(restore, local)
    run_trial(trial, SweepSpec.from_dict(spec), SuiteReference.from_dict(reference), trial_dir,
              restore=local, report=report)


def export_trial_episode(
    model_zip: str | os.PathLike[str], path: str | os.PathLike[str], context: Context | None = None,
    *, force: bool = False,
) -> Path:
    """One episode of a trained trial model on ``context``, every time series written by :mod:`sosmc_gym.bench.export`.

    The episode is the one :func:`evaluate_on_context` scores (the scenario :func:`context_scenario`,
    seed 0, the policy built as the leaderboard builds it); ``context`` defaults to ``Context()`` (the
    nominal task). The format is the suffix of ``path`` (``.mat``, ``.npz``, ``.csv``, ``.parquet``);
    an existing file is refused unless ``force``.
    """
    from ..export import check_export_path, record_episode, save_episode
    from ..leaderboard.policies import PolicySpec

    check_export_path(path, force=force)  # before loading the model
    scenario = context_scenario(Context() if context is None else context)
    policy = PolicySpec(TRIAL_LABEL, "agent", str(model_zip)).build(scenario)
    episode = record_episode(policy, env=scenario.make_env(), seed=scenario.seed)
    return save_episode(episode, path, force=force)


__all__ = [
    "CONTEXT_FILE",
    "CONTEXT_SCENARIO",
    "TRIAL_LABEL",
    "SuiteReference",
    "context_scenario",
    "evaluate_agent",
    "evaluate_on_context",
    "export_trial_episode",
    "import_train",
    "local_trial",
    "run_trial",
    "suite_reference",
    "train_argv",
    "train_chunk",
    "trial_slug",
    "tune_trainable",
]
