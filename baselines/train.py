"""Train an RL agent on the RT-robot benchmark with Stable-Baselines3.

Usage (from the repository root)::

    python -m sosmc_gym.baselines.train --algo ppo --residual sosmc --timesteps 500000 --seed 0
    sosmc-gym train --algo ppo --residual sosmc --timesteps 500000 --seed 0      # the same

What a run does:

- builds ``n_envs`` training envs (``RTRobotEnv`` with the table's reward settings), wrapped in
  :class:`sosmc_gym.envs.wrappers.ResidualAction` (``--residual sosmc|kelly|pd``) or
  :class:`sosmc_gym.envs.wrappers.ScaledObservation` (``--residual none``: a direct agent), optionally
  in :class:`sosmc_gym.envs.wrappers.DomainRandomization` (``--randomize``: theta, tau_e, tau_m and the
  base controller's alpha resampled at every reset, ranges in :mod:`sosmc_gym.baselines.hyperparams`);
  by default (``--vec native``) as one batched env, :class:`sosmc_gym.envs.residual_vec.RTRobotResidualVectorEnv`
  or :class:`~sosmc_gym.envs.residual_vec.RTRobotScaledVectorEnv` through the SB3 adapter
  (:mod:`sosmc_gym.envs.sb3_vec`), with the ``n_envs`` of :data:`sosmc_gym.baselines.hyperparams.NATIVE`;
  ``--vec dummy`` (``subproc``) steps the scalar envs in SB3's ``DummyVecEnv`` (``SubprocVecEnv``) as before;
- trains ``--algo`` (SB3's PPO, SAC, TD3, or sb3-contrib's RecurrentPPO with ``MlpLstmPolicy``: an LSTM
  whose state runs over each episode) with the hyperparameters of
  :data:`sosmc_gym.baselines.hyperparams.HYPERPARAMS` (overrides with
  ``--set key=value``), TensorBoard logs in ``<out>/tb``, a progress bar;
- every ``--eval-freq`` steps evaluates the deterministic policy on the benchmark metric
  (rms_r, rms_phi on the nominal plant; with ``--randomize`` also on off-nominal scenarios) and
  keeps the best checkpoint ``<out>/best.zip`` (+ ``best.json``);
- writes periodic checkpoints ``<out>/checkpoints/`` for ``--resume``;
- saves ``<out>/final.zip`` and, with ``--save-to PATH``, copies the best model and its metadata
  to ``PATH.zip``/``PATH.json`` (e.g. ``baselines/pretrained/ppo_residual_sosmc_suite2``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import shlex
import shutil
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from sosmc_gym.baselines.hyperparams import (
    ALGOS,
    DR_ENV_VARIANTS,
    N_ENVS,
    ON_POLICY,
    RANDOMIZATION,
    TIMESTEPS,
    VEC_MODES,
    check_override,
    get_hyperparams,
    learning_rate_value,
    parse_override,
)

from sosmc_gym.argtypes import (
    GAMMA,
    SEED,
    ArgumentParser,
    HelpFormatter,
    checked,
    float_range,
    int_range,
    nonempty_path,
)
from sosmc_gym.envs.wrappers import RESIDUAL_OBSERVATIONS
from sosmc_gym.errors import SosmcError
from sosmc_gym.files import ResultDir, atomic_write, check_dir_path, claim_dir, holds_anything
from sosmc_gym.sim.context import Context
from sosmc_gym.sim.kernel import REWARDS


def eval_scenarios(randomize: bool, context: Any = None) -> list[Any]:
    """The benchmark scenarios of the periodic evaluation: the nominal one, or with ``--randomize``
    every fixed scenario of the leaderboard suite and the draws of its randomized set; with ``--context``
    also the scenario ``"context"`` of the training context."""
    from sosmc_gym.bench.scenarios import SCENARIOS, Scenario, expand

    if not randomize:
        out = list(expand(SCENARIOS["nominal"]))
    else:
        out = [sc for s in SCENARIOS.values() for sc in expand(s)]
    if context is not None:
        out.append(Scenario("context", "the training context (--context)", context=context))
    return out


def _context_file(text: str) -> Any:
    """``--context``: the Context of a JSON file (:func:`sosmc_gym.bench.sweep.spec.read_context_file`)."""
    from sosmc_gym.bench.sweep.spec import read_context_file

    return read_context_file(text)


def resolve_trajectory(spec: Any) -> Any:
    """A trajectory name, or ``"circle_<P>s"`` for the circle with period ``P`` [s]."""
    from sosmc_gym.sim.trajectories import Circle

    if isinstance(spec, str) and spec.startswith("circle_") and spec.endswith("s"):
        return Circle(period=float(spec[len("circle_"):-1]))
    return spec


def wrappers_spec(residual: str, scale: tuple[float, float], gamma: float,
                  observation: str = "full", history: int = 0) -> dict[str, Any]:
    """The metadata ``"wrappers"`` entry of a task (``observation``: the residual observation, ``"full"``,
    ``"invariant"``, ``"turning"`` or ``"turning_wide"``, :class:`sosmc_gym.envs.wrappers.ResidualAction`; recorded
    only when not the full one; ``history``: the samples of memory appended to it, recorded only when not 0)."""
    if residual == "none":
        if observation != "full":
            raise SosmcError(f"--observation {observation} is a residual observation: not with --residual none")
        if history:
            raise SosmcError(f"--history {history} extends the residual observation: not with --residual none")
        return {"residual": None}
    from sosmc_gym.envs.wrappers import BASE_CONTROLLERS

    kw: dict[str, Any] = dict(BASE_CONTROLLERS[residual])
    if "gamma" in kw:
        kw["gamma"] = float(gamma)
    kw["alpha"] = 1.0
    out: dict[str, Any] = {"residual": {"base": residual, "base_kwargs": kw,
                                        "scale": [float(scale[0]), float(scale[1])]}}
    if observation != "full":
        out["observation"] = observation
    if history:
        out["history"] = int(history)
    return out


def make_env_fn(wrappers: dict[str, Any], env_kwargs: dict[str, Any], randomize: bool, seed: int) -> Any:
    """A thunk building one training env (picklable for SubprocVecEnv).

    ``env_kwargs`` holds the training reward among the RTRobotEnv arguments (``reward``, ``reward_clip``,
    ``divergence_penalty``, ...: the env computes it, :class:`sosmc_gym.RTRobotEnv`, Rewards).
    """

    def _thunk() -> Any:
        from sosmc_gym.envs.env import RTRobotEnv
        from sosmc_gym.envs.wrappers import DomainRandomization
        from sosmc_gym.policies.agents import wrap_for_task

        kw = dict(env_kwargs)
        if "trajectory" in kw:
            kw["trajectory"] = resolve_trajectory(kw["trajectory"])
        env = wrap_for_task(RTRobotEnv(**kw), wrappers)
        if randomize:
            ranges = dict(RANDOMIZATION)
            if wrappers.get("residual") is None:
                ranges["alpha"] = None
            env = DomainRandomization(env, **ranges)
        env.reset(seed=seed)
        return env

    return _thunk


def native_train_env(wrappers: dict[str, Any], env_kwargs: dict[str, Any], randomize: bool, n_envs: int,
                     variants: list[dict[str, Any]], suite2: bool = False) -> Any:
    """The training envs of ``--vec native``: one batched residual (or direct) env in SameStep mode.

    Row ``i`` has the task of ``make_env_fn``'s env ``i``: the table's reward settings, ``--context`` or
    the variant ``variants[i]``; with ``randomize`` each row draws its plant and the base controller's
    alpha at each of its resets (:func:`sosmc_gym.envs.wrappers.sample_randomization`, the row's generator
    seeded with ``seed + i`` as DomainRandomization's), its base controller starting from the drawn alpha;
    with ``suite2`` each row draws its context from suite 2.0's ``TRAIN_SPACE`` at each of its resets, its
    base controller starting from that context's ``theta_hat0``.
    """
    from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv, RTRobotScaledVectorEnv
    from sosmc_gym.envs.wrappers import sample_randomization
    from sosmc_gym.sim.context import Context
    from sosmc_gym.sim.params import PlantParams

    kw = dict(env_kwargs)
    context = kw.pop("context", None)
    legacy = ("trajectory", "n_revolutions", "Ts", "u_max", "noise_std", "quantization", "plant")

    def task(variant: dict[str, Any], plant: Any = None) -> Any:
        spec = {k: v for k, v in {**kw, **variant}.items() if k in legacy}
        if "trajectory" in spec:
            spec["trajectory"] = resolve_trajectory(spec["trajectory"])
        for key in ("noise_std", "quantization", "u_max"):
            if key in spec:
                spec[key] = tuple(spec[key])
        if plant is not None:
            spec["plant"] = plant
        return Context.from_env_kwargs(**spec) if spec else Context()

    shared = {k: v for k, v in kw.items() if k not in legacy}
    contexts = [context] * n_envs if context is not None else [task(v) for v in variants]
    space = None
    if randomize:
        ranges = dict(RANDOMIZATION)
        if wrappers.get("residual") is None:
            ranges.pop("alpha")

        def sampler_for(variant: dict[str, Any]) -> Any:
            def draw(rng: np.random.Generator, row: int) -> Any:
                plant, alpha, _ = sample_randomization(rng, ranges, PlantParams())
                ctx = task(variant, plant)
                return ctx if alpha is None else ctx.with_alpha(alpha)

            return draw

        space = [sampler_for(v) for v in variants]
    if suite2:
        from sosmc_gym.bench.suite2 import TRAIN_SPACE

        space = TRAIN_SPACE
    res = wrappers.get("residual")
    if res is None:
        return RTRobotScaledVectorEnv(n_envs, context=contexts, context_space=space, autoreset_mode="SameStep",
                                      **shared)  # fmt: skip
    base_kw = {k: v for k, v in res.get("base_kwargs", {}).items() if k != "alpha"}  # alpha: the rows' contexts
    memory = {"history": int(wrappers["history"])} if wrappers.get("history") else {}
    return RTRobotResidualVectorEnv(n_envs, base=res["base"], scale=tuple(res["scale"]), context=contexts,
                                    context_space=space, autoreset_mode="SameStep",
                                    observation=wrappers.get("observation", "full"), **base_kw, **shared,
                                    **memory)  # fmt: skip


#: The keys of the metadata's ``"versions"`` entry (a subset of :func:`sosmc_gym.provenance.versions`).
VERSION_KEYS = ("python", "numpy", "torch", "stable_baselines3", "gymnasium", "sosmc_gym")


def versions() -> dict[str, str | None]:
    """Versions of the packages that determine a result (:data:`VERSION_KEYS`, from package metadata)."""
    from sosmc_gym.provenance import versions as stack_versions

    v = stack_versions()
    return {k: v[k] for k in VERSION_KEYS}


def _version(dist: str) -> str | None:
    """The installed version of the distribution ``dist`` (package metadata), or None."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def git_commit() -> str | None:
    """HEAD of sosmc-gym's own checkout (with ``+dirty`` if a tracked file differs), or None.

    None also when the package does not run from its own checkout (an installed wheel, even
    inside another repository): see :func:`sosmc_gym.provenance.git_commit`.
    """
    from sosmc_gym.provenance import git_commit as own_commit

    info = own_commit()
    if info is None:
        return None
    return str(info["commit"]) + ("+dirty" if info["dirty"] else "")


def _score(res: Any) -> float:
    return math.inf if res.diverged else float(res.rms_r + res.rms_phi)


class _Evaluator:
    """Benchmark-metric evaluation of a policy on scenarios, relative to SOSMC gamma=100.

    The score is the ratio ``(rms_r + rms_phi) / (same for SOSMC gamma=100)``: on the nominal
    scenario alone, or the worst ratio over the scenarios (inf if any diverged).
    """

    def __init__(self, scenarios: list[Any]) -> None:
        from sosmc_gym.controllers import AdaptiveSOSMC
        from sosmc_gym.envs.evaluation import evaluate

        self.scenarios = scenarios
        self.reference = {sc.name: evaluate(AdaptiveSOSMC(gamma=100.0, alpha=sc.alpha), sc.make_env(), seed=sc.seed)
                          for sc in scenarios}

    def __call__(self, agent: Any) -> dict[str, Any]:
        from sosmc_gym.envs.evaluation import evaluate

        out: dict[str, Any] = {}
        ratios = []
        for sc in self.scenarios:
            if agent.is_residual:
                agent.base_alpha = sc.alpha
            res = evaluate(agent, sc.make_env(), seed=sc.seed)
            ref = self.reference[sc.name]
            out[sc.name] = {"rms_r": res.rms_r, "rms_phi": res.rms_phi, "diverged": res.diverged,
                            "sosmc_g100": {"rms_r": ref.rms_r, "rms_phi": ref.rms_phi, "diverged": ref.diverged}}
            ratios.append(_score(res) / _score(ref) if math.isfinite(_score(ref)) else 0.0)
        if agent.is_residual:
            agent.base_alpha = 1.0
        out["score"] = float(max(ratios))
        return out

    def record(self, logger: Any, ev: dict[str, Any]) -> None:
        """Log one evaluation to TensorBoard (``benchmark/<scenario>/...``)."""
        for label in (sc.name for sc in self.scenarios):
            r = ev[label]
            if not r["diverged"]:
                logger.record(f"benchmark/{label}/rms_r", r["rms_r"])
                logger.record(f"benchmark/{label}/rms_phi", r["rms_phi"])
            logger.record(f"benchmark/{label}/diverged", float(r["diverged"]))
        logger.record("benchmark/score_vs_sosmc", ev["score"] if math.isfinite(ev["score"]) else 1e9)

    def summary(self, ev: dict[str, Any]) -> str:
        """The ``[eval]`` line's text (the nominal scenario)."""
        nom = ev["nominal"]
        return f"nominal rms_r={nom['rms_r']} rms_phi={nom['rms_phi']} diverged={nom['diverged']}"


#: In ``--suite2``'s selection score, one failed validation draw outweighs any IQM.
SUITE2_FAIL_WEIGHT = 1000.0


def _suite2_record() -> dict[str, Any]:
    """What ``--suite2`` trained and selected on, for the metadata (suite version and set names)."""
    from sosmc_gym.bench.suite2 import SUITE2_VERSION

    return {"version": SUITE2_VERSION, "train": "TRAIN_SPACE (a new context per row at each reset)",
            "selection": "validation", "score": f"{SUITE2_FAIL_WEIGHT:g} x failed draws + IQM of rho"}  # fmt: skip


class _Suite2Evaluator:
    """The policy on suite 2.0's ``validation`` set, batched, scored as the leaderboard scores a set.

    Per draw ``rho = RMS / RMS(SOSMC gamma=100 on that draw)`` (:func:`~sosmc_gym.bench.suite2.scoring.draw_ratios`;
    a failed draw, :func:`~sosmc_gym.bench.suite2.scoring.is_failure`, at the cap). The score orders as the
    leaderboard ranks: fewest failures first, then the IQM of rho: ``SUITE2_FAIL_WEIGHT * n_failed + IQM``.
    The nominal task is evaluated too and recorded (as :class:`_Evaluator` records it), not scored. No test
    set is ever run.
    """

    def __init__(self) -> None:
        from sosmc_gym.bench.suite2 import get_set
        from sosmc_gym.bench.suite2.batch import run_controller_batch

        draws = get_set("validation").draws
        self.contexts = [d.context for d in draws]
        self.seeds = [d.seed for d in draws]
        self.reference = run_controller_batch("sosmc", {"gamma": 100.0}, self.contexts, self.seeds)
        self.nominal = _Evaluator(eval_scenarios(False))

    def __call__(self, agent: Any) -> dict[str, Any]:
        from sosmc_gym.bench import stats
        from sosmc_gym.bench.suite2.batch import run_agent_batch
        from sosmc_gym.bench.suite2.scoring import draw_ratios, is_failure

        results = run_agent_batch(agent, self.contexts, self.seeds)
        rho = draw_ratios(results, self.reference)
        failed = [is_failure(r) for r in results]
        ok = [float(r["rms"]) for r, f in zip(results, failed, strict=True) if not f]
        v = {"n_draws": len(results), "n_failed": int(sum(failed)), "iqm_ratio": float(stats.iqm(rho)),
             "rms_median": float(np.median(ok)) if ok else None}  # fmt: skip
        nominal = self.nominal(agent)["nominal"]
        return {"validation": v, "nominal": nominal, "score": SUITE2_FAIL_WEIGHT * v["n_failed"] + v["iqm_ratio"]}

    def record(self, logger: Any, ev: dict[str, Any]) -> None:
        """Log one evaluation to TensorBoard (``benchmark/validation/...``)."""
        v = ev["validation"]
        logger.record("benchmark/validation/n_failed", v["n_failed"])
        logger.record("benchmark/validation/iqm_ratio", v["iqm_ratio"])
        if v["rms_median"] is not None:
            logger.record("benchmark/validation/rms_median", v["rms_median"])

    def summary(self, ev: dict[str, Any]) -> str:
        """The ``[eval]`` line's text (the validation set)."""
        v = ev["validation"]
        return (f"validation failed={v['n_failed']}/{v['n_draws']} iqm_rho={v['iqm_ratio']:.4g} "
                f"rms_median={v['rms_median']}; {_Evaluator.summary(self.nominal, ev)}")


def progress_callback(total: int) -> Any:
    """An SB3 callback drawing a rich progress bar (stderr) over ``total`` training steps.

    SB3's own ``progress_bar=True`` needs tqdm as well as rich; the package draws every bar with rich only.
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from stable_baselines3.common.callbacks import BaseCallback

    class RichProgress(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = Progress(TextColumn("train"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                                TimeRemainingColumn(), console=Console(stderr=True))  # fmt: skip
            self.task = self.bar.add_task("train", total=total)
            self.start = int(self.num_timesteps)
            self.bar.start()

        def _on_step(self) -> bool:
            self.bar.update(self.task, completed=int(self.num_timesteps) - self.start)
            return True

        def _on_training_end(self) -> None:
            self.bar.update(self.task, completed=int(self.num_timesteps) - self.start)
            self.bar.stop()

    return RichProgress()


def build_callbacks(args: argparse.Namespace, out: Path, metadata: dict[str, Any]) -> list[Any]:
    """Checkpointing and periodic benchmark evaluation with best-model selection."""
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    from sosmc_gym.policies.agents import LoadedAgent

    evaluator: Any = (_Suite2Evaluator() if getattr(args, "suite2", False)
                      else _Evaluator(eval_scenarios(args.randomize, getattr(args, "context", None))))  # fmt: skip

    class BenchmarkEval(BaseCallback):
        """Evaluate rms_r, rms_phi every ``eval_freq`` steps; keep the best model."""

        def __init__(self) -> None:
            super().__init__()
            self.best = math.inf
            self.last = -math.inf
            self.history: list[dict[str, Any]] = []

        def _evaluate(self) -> None:
            agent = LoadedAgent(self.model, metadata, name="eval")
            ev = evaluator(agent)
            evaluator.record(self.logger, ev)
            self.history.append({"timesteps": int(self.num_timesteps), **ev})
            if ev["score"] < self.best or not (out / "best.zip").exists():
                self.best = ev["score"]
                self.model.save(str(out / "best.zip"))
                meta = {**metadata, "timesteps": int(self.num_timesteps), "evaluation": ev,
                        "wall_time_s": time.time() - metadata["_t0"]}
                (out / "best.json").write_text(json.dumps(_clean(meta), indent=2))
            print(f"[eval] t={self.num_timesteps}: {evaluator.summary(ev)} score={ev['score']:.4g} "
                  f"(best {self.best:.4g})", flush=True)  # fmt: skip

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= args.eval_freq:
                self.last = self.num_timesteps
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            self._evaluate()

    n_envs = metadata["hyperparams"]["n_envs"]
    ckpt = CheckpointCallback(save_freq=max(1, args.checkpoint_freq // n_envs), save_path=str(out / "checkpoints"),
                              name_prefix="model")
    return [ckpt, BenchmarkEval()]


def _clean(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _clean(v) for k, v in d.items() if not str(k).startswith("_")}
    if isinstance(d, (list, tuple)):
        return [_clean(v) for v in d]
    if isinstance(d, float) and not math.isfinite(d):
        return None
    return d


#: ``--reward-length-scale``: the training reward's length scale ``l`` [m] (the env refuses ``l <= 0``).
REWARD_LENGTH_SCALE = float_range(0.0, 1.0, lo_open=True, unit="m")

#: ``--device``: the torch devices SB3 takes by name.
DEVICE_PATTERN = re.compile(r"cpu|auto|mps|cuda(:\d{1,2})?")

#: The files and folders of a run in ``--out`` (what ``--force`` deletes; nothing else there is touched).
RUN_ARTIFACTS = ("best.zip", "best.json", "final.zip", "final.json", "checkpoints", "tb")

#: The file a training writes into its run folder first (through the claim: the folder is marked incomplete
#: until the training ends); it records the command line.
RUN_FILE = "run.json"


def _device(text: str) -> str:
    if not DEVICE_PATTERN.fullmatch(text):
        raise SosmcError(f"unknown torch device {text!r}; expected cpu, cuda, cuda:N, mps or auto")
    return text


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments shared by ``python -m sosmc_gym.baselines.train`` and ``sosmc-gym train``."""
    p.add_argument("--algo", choices=ALGOS, default="ppo",
                   help="SB3 algorithm (recurrent_ppo: sb3-contrib's RecurrentPPO, an LSTM policy with memory)")
    p.add_argument("--residual", choices=("sosmc", "sosmc_modified", "kelly", "pd", "none"), default="sosmc",
                   help="base controller in the loop ('none': a direct agent)")
    p.add_argument("--scale", type=float_range(0.0, 1e4, lo_open=True), nargs=2, default=(10.0, 20.0),
                   metavar=("F_N", "T_NM"), help="residual bound [N, N m]")
    p.add_argument("--gamma-base", type=GAMMA, default=100.0, help="adaptation gain of the base controller")
    p.add_argument("--timesteps", type=TIMESTEPS, default=500_000, help="training environment steps")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the model, the envs and torch")
    p.add_argument("--n-envs", type=N_ENVS, default=None,
                   help="parallel envs (default: the table's for --vec native, hyperparams.NATIVE, else HYPERPARAMS)")
    p.add_argument("--vec", choices=VEC_MODES, default="native",
                   help="how the training envs are stepped: native (one batched env through the SB3 adapter, "
                        "the fastest), dummy (SB3's DummyVecEnv over scalar envs, as before) or subproc")  # fmt: skip
    p.add_argument("--randomize", action="store_true", help="domain randomization (theta, tau_e, tau_m, alpha)")
    p.add_argument("--observation", choices=RESIDUAL_OBSERVATIONS, default="full",
                   help="the residual agent's observation: full (26 features, with the episode clock), invariant "
                        "(21: no clock, no absolute angle, angular channels signed by sign(phi_dot_d)), turning "
                        "(the same 21 signed by the reference path's turning sense, constant along a circle) or "
                        "turning_wide (turning with the sliding variables s divided by 3e-3 m and 5e-3 rad instead "
                        "of 3e-4 m and 5e-4 rad, 10x wider, so that offsets of s of several mm are not clipped; the "
                        "observation of the shipped ppo_residual_sosmc_suite2_turning_wide)")
    p.add_argument("--history", type=int_range(0, 64), default=0, metavar="K",
                   help="memory: append the last K samples' base command, sliding variables and residual actions to "
                        "the residual observation (0: none)")  # fmt: skip
    p.add_argument("--suite2", action="store_true",
                   help="train on suite 2.0's train distribution (each row draws a new context at each reset) and "
                        "keep the best checkpoint on its validation set (the exposure the agent declares); "
                        "--vec native only, not with --randomize or --context")  # fmt: skip
    p.add_argument("--context", type=checked(_context_file, "context file"), default=None, metavar="FILE.json",
                   help="train on this context (a Context.to_json file) instead of the default task; it is also "
                        "evaluated (scenario 'context'); not with --randomize")  # fmt: skip
    p.add_argument("--set", action="append", type=checked(check_override, "KEY=VALUE"), default=[],
                   metavar="KEY=VALUE",
                   help="override a model hyperparameter (JSON value), e.g. --set learning_rate=1e-4; "
                        "the names and ranges: sosmc_gym.baselines.hyperparams.MODEL_PARAMETERS")  # fmt: skip
    p.add_argument("--reward", choices=REWARDS, default=None,
                   help="the training env's tracking reward (the evaluation never uses it): log, -log(1 + e^2 / l^2), "
                        "or quadratic, -e^2 / l^2 (default: the table's, hyperparams.TRAIN_ENV / TRAIN_ENV_DIRECT)")
    p.add_argument("--reward-length-scale", type=REWARD_LENGTH_SCALE, default=None, metavar="L",
                   help="the reward's length scale l [m]; with --reward log and l far below the errors, every "
                        "halving of the error earns the same, as the benchmark's ratio scores it "
                        "(default: the table's, 1e-4)")  # fmt: skip
    p.add_argument("--eval-freq", type=int_range(1, 10**10), default=50_000,
                   help="benchmark evaluation every N steps")
    p.add_argument("--checkpoint-freq", type=int_range(1, 10**10), default=100_000,
                   help="checkpoint every N steps (rounded down to whole vector-env steps, at least one)")
    p.add_argument("--out", type=nonempty_path, default=None,
                   help="run folder (default runs/<algo>_<task>_s<seed>); must be new or empty unless --resume "
                        "continues the run it holds or --force replaces it")  # fmt: skip
    p.add_argument("--resume", type=nonempty_path, default=None,
                   help="continue from a checkpoint .zip (same settings); --out may then be the run folder "
                        "that holds the checkpoint (default: not set)")  # fmt: skip
    p.add_argument("--force", action="store_true",
                   help=f"replace the run in a non-empty --out (deletes its {', '.join(RUN_ARTIFACTS)}) "
                        "and an existing --save-to PATH.zip / PATH.json")  # fmt: skip
    p.add_argument("--save-to", type=nonempty_path, default=None,
                   help="copy the best model and its metadata to PATH.zip / PATH.json (atomically); an existing "
                        "file there is refused before training unless --force")  # fmt: skip
    p.add_argument("--threads", type=int_range(1, 1024), default=1, help="torch CPU threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--device", type=checked(_device, "device"), default="cpu",
                   help="torch device: cpu, cuda, cuda:N, mps or auto")


def claim_run_dir(out: Path, *, resume: Path | None = None, force: bool = False) -> ResultDir:
    """Claim the run folder ``out`` for one training, exclusively (:func:`sosmc_gym.files.claim_dir`).

    A new or empty folder is claimed; a non-empty one only if ``resume`` lies inside it (the run
    continues) or with ``force``: then, once the claim is held, the previous run's
    :data:`RUN_ARTIFACTS` are deleted (other files stay), so that no checkpoint or best model of
    two runs ever mixes. The partial folder of a training that was killed or failed (it still
    holds the ``.incomplete`` marker) is replaced the same way, without ``force``. The claim's lock
    is held until the training ends (the kernel drops it if the process dies), so a second
    training into the same folder at the same time is refused.

    Returns
    -------
    ResultDir
        The claim; a context manager (``complete()`` on success, ``release()`` on failure).

    Raises
    ------
    SosmcError
        If ``out`` is empty or a file, holds another run (and neither ``resume`` nor ``force``
        allows it), or another training is writing it.
    """
    out = check_dir_path(out, "--out run folder")
    continues = resume is not None and Path(resume).resolve().is_relative_to(out.resolve())
    held: list[str] = []

    def is_other_run(d: Path) -> bool:
        if continues or not holds_anything(d):
            return False
        held.extend(sorted(p.name for p in d.iterdir() if not p.name.startswith(".")))
        return True

    try:
        claim = claim_dir(out, force=force, is_result=is_other_run)
    except SosmcError:
        if not held:
            raise
        shown = ", ".join(held[:5]) + (", ..." if len(held) > 5 else "")
        raise SosmcError(f"--out {str(out)!r} already holds a run ({shown}): pass --resume CHECKPOINT (a checkpoint "
                         "of that run) to continue it, or --force to replace it") from None  # fmt: skip
    try:
        if claim.replaced and not continues:  # force, or the partial folder of a training that died
            for name in RUN_ARTIFACTS:
                target = out / name
                if target.is_dir():
                    shutil.rmtree(target)
                elif target.exists():
                    target.unlink()
    except BaseException:
        claim.release()
        raise
    return claim


def default_out(args: argparse.Namespace) -> Path:
    """The run folder of ``args``: ``--out``, or ``runs/<name>_s<seed>``."""
    return args.out or Path("runs") / f"{run_name(args)}_s{args.seed}"


def run_name(args: argparse.Namespace) -> str:
    """``<algo>_<task>[_<residual>][_dr]``, e.g. ``ppo_residual_sosmc``."""
    task = "direct" if args.residual == "none" else "residual"
    suffix = "_dr" if args.randomize else "_suite2" if getattr(args, "suite2", False) else ""
    if getattr(args, "observation", "full") != "full":
        suffix += "_inv"
    if getattr(args, "history", 0):
        suffix += f"_h{args.history}"
    return f"{args.algo}_{task}{'' if task == 'direct' else '_' + args.residual}{suffix}"


def _command(prog: str, argv: list[str] | None) -> str:
    """The command line that started the run (``argv`` default: ``sys.argv[1:]``)."""
    return prog + " " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))


def save_to_targets(save_to: str | os.PathLike[str], force: bool = False) -> tuple[Path, Path]:
    """The two files ``--save-to PATH`` writes, ``PATH.zip`` and ``PATH.json``, checked before a run.

    A trailing ``.zip`` of ``PATH`` is dropped (``agent.zip`` and ``agent`` name the same pair).

    Parameters
    ----------
    save_to : str or path-like
        The ``--save-to`` value.
    force : bool
        Allow replacing existing files (``--force``).

    Returns
    -------
    tuple of Path
        ``(PATH.zip, PATH.json)``.

    Raises
    ------
    SosmcError
        If either file (or anything by that name) exists and ``force`` is not set: another run's
        model or a shipped agent is never overwritten silently.
    """
    dst = Path(save_to)
    dst = dst.with_suffix("") if dst.suffix == ".zip" else dst
    targets = (dst.with_name(dst.name + ".zip"), dst.with_name(dst.name + ".json"))
    existing = [str(t) for t in targets if t.exists() or t.is_symlink()]
    if existing and not force:
        verb = "exists" if len(existing) == 1 else "exist"
        raise SosmcError(f"argument --save-to: {' and '.join(existing)} already {verb}; "
                         "pass --force to overwrite, or choose another PATH")  # fmt: skip
    return targets


def _check(option: str, value: Any, valid: Any) -> None:
    """The argparse check again, for ``args`` built without the parser (e.g. by hand)."""
    if value not in valid:
        raise SosmcError(f"argument {option}: must be {valid.describe()}, got {value!r}")


def run(
    args: argparse.Namespace, argv: list[str] | None = None, prog: str = "python -m sosmc_gym.baselines.train"
) -> int:
    """Train one agent as configured by ``args``; returns 0.

    ``argv`` and ``prog`` are recorded in the metadata as the command that produced the model.
    Every option is checked and the run folder claimed (:func:`claim_run_dir`) before torch is
    imported, so a mistake costs no start-up time.

    Raises
    ------
    SosmcError
        For an option out of range, a ``--set`` name the algorithm does not take (the message
        lists the valid ones), a missing ``--resume`` checkpoint, an unavailable ``--device``,
        or a run folder that holds another run or is in use.
    """
    task = "direct" if args.residual == "none" else "residual"
    vec = getattr(args, "vec", "native")
    if vec not in VEC_MODES:
        raise SosmcError(f"argument --vec: must be one of {list(VEC_MODES)}, got {vec!r}")
    hp = get_hyperparams(args.algo, task, vec)
    if args.n_envs is not None:
        _check("--n-envs", args.n_envs, N_ENVS)
        hp["n_envs"] = args.n_envs
    for item in args.set:
        try:
            k, v = parse_override(item, args.algo)
        except SosmcError as exc:
            raise SosmcError(f"argument --set: {exc}") from None
        hp["model"][k] = v
    _check_lstm(args.algo, hp["model"])
    reward = getattr(args, "reward", None)  # hp is get_hyperparams' deep copy: the table stays as it is
    if reward is not None:
        if reward not in REWARDS:
            raise SosmcError(f"argument --reward: must be one of {list(REWARDS)}, got {reward!r}")
        hp["env"]["reward"] = reward
    length_scale = getattr(args, "reward_length_scale", None)
    if length_scale is not None:
        _check("--reward-length-scale", length_scale, REWARD_LENGTH_SCALE)
        hp["env"]["reward_length_scale"] = float(length_scale)
    if args.algo == "recurrent_ppo":
        check_sb3_contrib()  # refused before the run folder is claimed
    _check("--timesteps", args.timesteps, TIMESTEPS)
    for option, value in (("--eval-freq", args.eval_freq), ("--checkpoint-freq", args.checkpoint_freq)):
        _check(option, value, int_range(1, 10**10))
    if args.resume is not None:
        check_resume_checkpoint(args.resume)
    context = getattr(args, "context", None)
    wrappers_spec(args.residual, tuple(args.scale), args.gamma_base, getattr(args, "observation", "full"),
                  getattr(args, "history", 0))  # checks
    if getattr(args, "suite2", False):
        vec = getattr(args, "vec", "native")
        given = [o for o, on in (("--randomize", args.randomize), ("--context", context is not None),
                                 (f"--vec {vec}", vec != "native")) if on]  # fmt: skip
        if given:
            raise SosmcError(f"--suite2 draws every training task from suite 2.0's train distribution in the batched "
                             f"env: not with {', '.join(given)}")  # fmt: skip
    if context is not None and args.randomize:
        raise SosmcError("--context and --randomize cannot be combined (domain randomization draws its plants "
                         "around the default task)")  # fmt: skip
    if context is not None and context.alpha is None:
        raise SosmcError(f"--context: the base controller and the evaluation's reference take theta_hat0 = "
                         f"alpha * [15, 5, 25/3]; theta_hat0={context.theta_hat0} is not one")  # fmt: skip
    _check_device(args.device)
    if args.save_to is not None:  # refused now, not after the training
        save_to_targets(args.save_to, force=bool(getattr(args, "force", False)))
    name = run_name(args)
    out = default_out(args)
    with claim_run_dir(out, resume=args.resume, force=bool(getattr(args, "force", False))) as claim:
        claim.write(RUN_FILE, json.dumps({"command": _command(prog, argv), "pid": os.getpid(),
                                          "resume": None if args.resume is None else str(args.resume)}, indent=1))
        return _train(args, argv, prog, hp, task, name, out)


def check_resume_checkpoint(path: str | os.PathLike[str]) -> None:
    """Refuse a ``--resume`` checkpoint that is missing or not a whole Stable-Baselines3 zip (before the run).

    The check of a model a fresh load makes (:func:`sosmc_gym.policies.agents.check_sb3_zip`; nothing is
    unpickled): a truncated checkpoint is one line naming the file, not SB3's ``AssertionError: No data found``.

    Raises
    ------
    SosmcError
        The file does not exist, cannot be read, or is not a whole SB3 model zip.
    """
    from sosmc_gym.policies.agents import check_sb3_zip

    p = Path(path)
    if not p.is_file():
        raise SosmcError(f"--resume checkpoint not found: {str(path)!r}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SosmcError(f"--resume checkpoint {str(path)!r}: cannot read it: {exc.strerror or exc}") from None
    check_sb3_zip(data, f"--resume checkpoint {str(path)!r}")


def _check_device(device: str) -> None:
    """Refuse a torch device this machine does not have (before a run starts)."""
    _device(device)
    if device.startswith("cuda") or device == "mps":
        import torch

        ok = torch.cuda.is_available() if device.startswith("cuda") else torch.backends.mps.is_available()
        if not ok:
            raise SosmcError(f"--device {device}: no such device on this machine (torch {torch.__version__})")


#: What ``--algo recurrent_ppo`` says without sb3-contrib.
SB3_CONTRIB_MISSING = ("--algo recurrent_ppo needs sb3-contrib (RecurrentPPO): pip install 'sb3-contrib>=2.9,<2.10' "
                       "(or pip install 'sosmc-gym[rl]', torch==2.13.0 first)")  # fmt: skip


def check_sb3_contrib() -> None:
    """Refuse ``--algo recurrent_ppo`` without sb3-contrib installed (looked up, not imported: no torch start-up)."""
    import importlib.util

    if importlib.util.find_spec("sb3_contrib") is None:
        raise SosmcError(SB3_CONTRIB_MISSING)


def recurrent_ppo_class() -> Any:
    """sb3-contrib's ``RecurrentPPO`` (``--algo recurrent_ppo``), imported here; a clear error without sb3-contrib."""
    try:
        from sb3_contrib import RecurrentPPO
    except ImportError as exc:
        raise SosmcError(f"{SB3_CONTRIB_MISSING} ({_first_line(exc)})") from None
    return RecurrentPPO


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _check_lstm(algo: str, model_kw: dict[str, Any]) -> None:
    """RecurrentPPO's critic either shares the actor's LSTM or has its own (sb3-contrib asserts it at build time)."""
    pk = model_kw.get("policy_kwargs") or {}
    if algo == "recurrent_ppo" and pk.get("shared_lstm", False) and pk.get("enable_critic_lstm", True):
        raise SosmcError("argument --set: policy_kwargs shared_lstm=true needs enable_critic_lstm=false (the critic "
                         "either shares the actor's LSTM or has its own, not both)")  # fmt: skip


def avoid_openmp_clash() -> None:
    """Use numba's ``workqueue`` threading layer in a training process (if numba has not started one yet).

    Once torch has run, numba's default ``omp`` layer, started by the first call of a kernel that holds a
    parallel path (the batched env's integrator), made every later torch operation up to 18 times slower on
    this machine (two OpenMP runtimes in one process). The training envs integrate on one thread, so the layer
    is never used for work; ``workqueue`` has no OpenMP runtime.
    """
    import numba

    try:
        numba.threading_layer()  # raises ValueError while no layer is launched
    except ValueError:
        numba.config.THREADING_LAYER = "workqueue"


@contextlib.contextmanager
def tensorboard_errors_in_main_thread() -> Iterator[list[BaseException]]:
    """Keep the TensorBoard writer thread's ``OSError`` (a full disk) off stderr while the block runs.

    TensorBoard writes its event file in a thread of its own; when a write fails (``ENOSPC``), the thread
    prints its traceback and stores the error, which the next log call raises in the training thread, so
    the command already ends with its one-line error. The block gets the list of such errors (for a
    failure that no later log call reported: :func:`_train` raises it). Other threads' errors are
    printed as usual.
    """
    caught: list[BaseException] = []
    previous = threading.excepthook

    def hook(info: Any) -> None:
        if isinstance(info.exc_value, OSError) and type(info.thread).__module__.startswith("tensorboard."):
            caught.append(info.exc_value)
            return
        previous(info)

    threading.excepthook = hook
    try:
        yield caught
    finally:
        threading.excepthook = previous


def _train(args: argparse.Namespace, argv: list[str] | None, prog: str, hp: dict[str, Any], task: str, name: str,
           out: Path) -> int:
    """The training of :func:`run`, in the claimed run folder ``out``."""
    avoid_openmp_clash()
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    torch.set_num_threads(args.threads)
    set_random_seed(args.seed)

    wrappers = wrappers_spec(args.residual, tuple(args.scale), args.gamma_base, getattr(args, "observation", "full"),
                  getattr(args, "history", 0))
    context = getattr(args, "context", None)
    if context is not None and wrappers["residual"] is not None:
        wrappers["residual"]["base_kwargs"]["alpha"] = float(context.alpha)  # the context's initial estimate
    env_kwargs = dict(hp["env"]) if context is None else {**hp["env"], "context": context}  # not in the metadata
    n_envs = hp["n_envs"]
    variants = [dict(DR_ENV_VARIANTS[i % len(DR_ENV_VARIANTS)]) if args.randomize else {} for i in range(n_envs)]
    vec = getattr(args, "vec", "native")
    if vec == "native":
        from sosmc_gym.envs.sb3_vec import sb3_vec_env

        # the adapter reports the episodes (of the training reward) itself, as VecMonitor does
        venv = sb3_vec_env(native_train_env(wrappers, env_kwargs, args.randomize, n_envs, variants,
                                            suite2=getattr(args, "suite2", False)), seed=args.seed)  # fmt: skip
    else:
        fns = [make_env_fn(wrappers, {**env_kwargs, **variants[i]}, args.randomize, args.seed * 1000 + i)
               for i in range(n_envs)]
        venv = VecMonitor(SubprocVecEnv(fns) if vec == "subproc" and n_envs > 1 else DummyVecEnv(fns))
        venv.seed(args.seed)

    if args.algo == "recurrent_ppo":  # sb3-contrib: an LSTM before the actor's MLP and another before the critic's
        cls, policy = recurrent_ppo_class(), "MlpLstmPolicy"
    else:
        cls, policy = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[args.algo], "MlpPolicy"
    model_kw = dict(hp["model"])
    pk = dict(model_kw.pop("policy_kwargs", {}))
    if isinstance(pk.get("activation_fn"), str):
        pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk["activation_fn"]]
    if "learning_rate" in model_kw:
        model_kw["learning_rate"] = learning_rate_value(model_kw["learning_rate"])
    noise_std = model_kw.pop("action_noise_std", None)
    if noise_std is not None:
        model_kw["action_noise"] = NormalActionNoise(np.zeros(2), noise_std * np.ones(2))
    command = _command(prog, argv)
    metadata: dict[str, Any] = {
        "metadata_version": 1,
        "name": name,
        "algo": args.algo,
        "task": task,
        "wrappers": wrappers,
        "randomize": {"ranges": dict(RANDOMIZATION), "env_variants": variants} if args.randomize else None,
        "hyperparams": {**hp, "model": {**hp["model"]}},
        "seed": args.seed,
        "timesteps": 0,
        "requested_timesteps": args.timesteps,
        "n_envs": n_envs,
        "vec": vec,  # native: one batched env (n_envs from hyperparams.NATIVE, chosen for throughput)
        # the task trained on, always as a Context (the default one without --context; --randomize varies it, see
        # "randomize"), so that the metadata round-trips to the context it came from
        "train_env": {"id": "RTRobot-v0", **hp["env"], "context": (context or Context()).to_dict()},
        # what this agent trained and was selected on, in the leaderboard's terms (suite 2.0 names or free text):
        # the best checkpoint is chosen on eval_scenarios (the nominal task, or suite 1.0 with --randomize, and
        # the context file), never on a suite-2.0 test set
        "exposure": {"trained_on": ["train"], "selected_on": ["validation"]} if getattr(args, "suite2", False) else {
            "trained_on": ["context file"] if context is not None else (
                ["suite 1.0 randomization"] if args.randomize else ["nominal"]),
            "selected_on": (["suite 1.0"] if args.randomize else ["nominal"])
            + (["context file"] if context is not None else []),
        },
        "suite2": _suite2_record() if getattr(args, "suite2", False) else None,
        "eval_env": {"id": "RTRobot-v0", "kwargs": {}},
        "versions": versions() | ({"sb3_contrib": _version("sb3-contrib")} if args.algo == "recurrent_ppo" else {}),
        "git_commit": git_commit(),
        "command": command,
        "resumed_from": str(args.resume) if args.resume else None,
        "_t0": time.time(),
    }
    if args.resume is not None:
        model = cls.load(str(args.resume), env=venv, device=args.device, tensorboard_log=str(out / "tb"))
        remaining = max(0, args.timesteps - int(model.num_timesteps))
        reset = False
    else:
        model = cls(policy, venv, seed=args.seed, device=args.device, tensorboard_log=str(out / "tb"),
                    policy_kwargs=pk, verbose=0, **model_kw)
        remaining = args.timesteps
        reset = True
    unit = timesteps_per_collection(args.algo, n_envs, model_kw)
    rounded = -(-remaining // unit) * unit  # SB3 collects whole rollouts (PPO) or whole vector steps
    if rounded != remaining:
        print(f"--timesteps {args.timesteps}: {args.algo} collects {unit} steps at a time "
              f"({collection_text(args.algo, n_envs, model_kw)}), so it trains {rounded} steps"
              + ("" if reset else f" more (from {int(model.num_timesteps)})"), flush=True)  # fmt: skip
    start = 0 if reset else int(model.num_timesteps)
    callbacks = build_callbacks(args, out, metadata)
    t0 = time.time()
    if not args.no_progress:
        callbacks = [*callbacks, progress_callback(rounded)]
    with tensorboard_errors_in_main_thread() as tb_errors:
        try:
            model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=reset, tb_log_name=name)
        except BaseException:  # a full disk, an interrupt: stop the TensorBoard thread before the error is shown
            with contextlib.suppress(Exception):
                model.logger.close()
            raise
        model.logger.close()  # writes the last events; a write that fails now raises here
    if tb_errors:
        raise tb_errors[0]
    wall = time.time() - t0
    venv.close()
    metadata["timesteps"] = int(model.num_timesteps)
    metadata["wall_time_s"] = wall
    metadata["throughput_steps_per_s"] = (metadata["timesteps"] - start) / wall if wall > 0 else None
    metadata["eval_history"] = callbacks[1].history
    model.save(str(out / "final.zip"))
    (out / "final.json").write_text(json.dumps(_clean(metadata), indent=2))
    best = json.loads((out / "best.json").read_text())
    best.update({"training_wall_time_s": wall, "training_timesteps": metadata["timesteps"],
                 "throughput_steps_per_s": metadata["throughput_steps_per_s"],
                 "eval_history": _clean(callbacks[1].history)})
    (out / "best.json").write_text(json.dumps(best, indent=2))
    print(f"trained {metadata['timesteps']} steps in {wall:.1f} s "
          f"({metadata['throughput_steps_per_s']:.0f} steps/s); best score {callbacks[1].best:.4g}; run folder {out}")
    if args.save_to is not None:
        try:  # checked again: a file that appeared during the training is not overwritten either
            zip_path, json_path = save_to_targets(args.save_to, force=bool(getattr(args, "force", False)))
        except SosmcError as exc:
            raise SosmcError(f"{exc} (the trained model stays in {out})") from None
        zip_path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(zip_path, (out / "best.zip").read_bytes())
        best["name"] = zip_path.stem
        atomic_write(json_path, json.dumps(best, indent=2))
        print(f"saved {zip_path} and {json_path}")
    return 0


def timesteps_per_collection(algo: str, n_envs: int, model_kw: dict[str, Any]) -> int:
    """The environment steps SB3 collects between two checks of ``total_timesteps``: ``--timesteps`` rounds up to it.

    PPO (and RecurrentPPO) collects whole rollouts of ``n_envs * n_steps`` steps; SAC and TD3 ``train_freq``
    vector steps (``n_envs * train_freq``; an episode-based ``train_freq`` counts as 1 here).
    """
    if algo in ON_POLICY:
        return int(n_envs) * int(model_kw.get("n_steps", 2048))
    freq = model_kw.get("train_freq", 1)
    return int(n_envs) * (int(freq) if isinstance(freq, int) else 1)


def collection_text(algo: str, n_envs: int, model_kw: dict[str, Any]) -> str:
    """``"rollouts of 64 envs x 50 steps"`` or ``"1 env x train_freq 1"``: the unit of
    :func:`timesteps_per_collection`."""
    if algo in ON_POLICY:
        return f"rollouts of {n_envs} envs x n_steps {int(model_kw.get('n_steps', 2048))}"
    return f"{n_envs} envs x train_freq {model_kw.get('train_freq', 1)}"


def main(argv: list[str] | None = None) -> int:
    """``python -m sosmc_gym.baselines.train``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    p = ArgumentParser(prog="python -m sosmc_gym.baselines.train", description=__doc__.splitlines()[0],
                       formatter_class=HelpFormatter)
    add_arguments(p)
    args = p.parse_args(argv)  # a bad option: one line on stderr, exit status 2
    try:
        return run(args, argv)
    except SosmcError as exc:
        p.error(str(exc))
    except OSError as exc:  # a full disk, a folder that cannot be written: one line, as sosmc-gym train says it
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"{p.prog}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
