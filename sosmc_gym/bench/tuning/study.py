"""The tuning study: Optuna's seeded TPE sampler on ``train``, the top trials re-evaluated on ``validation``.

:func:`tune` runs ``n_trials`` trials of one controller's gain space (:mod:`~sosmc_gym.bench.tuning.space`)
with :class:`optuna.samplers.TPESampler` seeded by ``seed``; trial 0 is the paper's gains (enqueued, so the
study starts from, and can only improve on, the reference settings). Each trial is ``J`` on the same
``n_draws`` draws of ``train`` (:func:`~sosmc_gym.bench.suite2.sets.sample_train` with ``seed``), batched
(:mod:`~sosmc_gym.bench.tuning.objective`). Selection: the ``top_k`` trials of lowest train ``J`` are
re-evaluated on the ``validation`` set and the lowest validation ``J`` is chosen (ties: the lower train
``J``, then the earlier trial). The test sets are never touched. The record
(:mod:`~sosmc_gym.bench.tuning.record`) holds every trial, the validation scores and the choice.

The evaluations are deterministic and the sampler is seeded, so the same arguments give the same record
(up to its wall times and provenance). Optuna is an optional dependency (``pip install 'sosmc-gym[tune]'``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import Any

from ...errors import SosmcError
from ..suite2.sets import RESERVED_SEED_BASE, SUITE2_VERSION
from . import space
from .objective import FAIL_PENALTY, TUNABLE, DrawObjective

#: Schema of the tuning record.
RECORD_SCHEMA = "sosmc-gym tuning record"
RECORD_VERSION = 1

#: Trials re-evaluated on validation by default.
DEFAULT_TOP_K = 5

#: The leaderboard label of each tunable controller once tuned.
TUNED_LABELS = {"sosmc": "SOSMC tuned", "sosmc_modified": "modified SOSMC tuned"}

#: The declared exposure of a tuned controller (:func:`sosmc_gym.bench.leaderboard.suite2.policy_exposure`).
EXPOSURE = {"trained_on": ["train"], "selected_on": ["validation"]}


def _check_int(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo or (hi is not None and value > hi):
        rng = f">= {lo}" if hi is None else f"in {lo} .. {hi}"
        raise SosmcError(f"{name} must be an integer {rng}, got {value!r}")
    return value


def import_optuna() -> Any:
    """Optuna, quiet (warnings only); ``ModuleNotFoundError`` naming the extra when it is missing."""
    try:
        import optuna
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"tuning needs Optuna (pip install 'sosmc-gym[tune]' or pip install optuna): {exc}",
                                  name="optuna") from exc  # fmt: skip
    optuna.logging.set_verbosity(logging.WARNING)
    return optuna


def tune(
    controller: str,
    n_trials: int,
    seed: int = 0,
    n_draws: int = 64,
    top_k: int = DEFAULT_TOP_K,
    progress: Callable[[int, int, float], None] | None = None,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Tune ``controller``'s gains on ``train``, select on ``validation``; the tuning record.

    Parameters
    ----------
    controller : str
        ``"sosmc"`` or ``"sosmc_modified"`` (:data:`~sosmc_gym.bench.tuning.objective.TUNABLE`).
    n_trials : int
        Trials of the study (>= 1; the first is the paper's gains).
    seed : int
        Seed of the sampler and of the train draws, ``0 .. 2**32 - 1``.
    n_draws : int
        Train draws every trial is evaluated on.
    top_k : int
        Trials re-evaluated on ``validation`` (at most ``n_trials``).
    progress : callable, optional
        ``progress(done, total, best_J)`` after each trial (and after each validation run, with
        ``total = n_trials + top_k``).
    argv : sequence of str, optional
        The command line, for the record.

    Returns
    -------
    dict
        The record (:mod:`sosmc_gym.bench.tuning.record` describes it).
    """
    from ...provenance import git_commit, versions

    if controller not in TUNABLE:
        raise SosmcError(f"cannot tune controller {controller!r}: tunable controllers are {list(TUNABLE)}")
    _check_int("n_trials", n_trials, 1)
    _check_int("seed", seed, 0, RESERVED_SEED_BASE - 1)
    _check_int("n_draws", n_draws, 1)
    _check_int("top_k", top_k, 1)
    optuna = import_optuna()
    t0 = time.perf_counter()
    train = DrawObjective.on_train(controller, n_draws, seed)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))
    study.enqueue_trial(space.paper_point())
    trials: list[dict[str, Any]] = []
    k = min(top_k, n_trials)
    total = n_trials + k
    best = float("inf")
    for i in range(n_trials):
        trial = study.ask()
        point = space.suggest(trial)
        ev = train.evaluate(point)
        study.tell(trial, ev.objective)
        best = min(best, ev.objective)
        trials.append({"number": trial.number, "params": point, "train": ev.to_dict()})
        if progress is not None:
            progress(i + 1, total, best)
    t_train = time.perf_counter() - t0
    order = sorted(range(n_trials), key=lambda i: (trials[i]["train"]["objective"], i))[:k]
    val = DrawObjective.on_set(controller, "validation")
    label = TUNED_LABELS[controller]
    selection = []
    for j, i in enumerate(order):
        ev, sc = val.score(trials[i]["params"], label)
        selection.append({"number": i, "train_objective": trials[i]["train"]["objective"],
                          "validation": ev.to_dict(), "validation_score": sc.to_dict()})  # fmt: skip
        if progress is not None:
            progress(n_trials + j + 1, total, best)
    chosen = min(selection, key=lambda s: (s["validation"]["objective"], s["train_objective"], s["number"]))
    point = trials[chosen["number"]]["params"]
    paper = space.paper_point()
    paper_val = val.evaluate(paper) if controller != "sosmc" else val.evaluation_of(val.reference)
    return {
        "schema": RECORD_SCHEMA,
        "schema_version": RECORD_VERSION,
        "suite_version": SUITE2_VERSION,
        "controller": controller,
        "label": label,
        "command": list(argv) if argv is not None else None,
        "seed": seed,
        "n_trials": n_trials,
        "top_k": k,
        "sampler": {"name": "optuna.samplers.TPESampler", "seed": seed, "optuna": optuna.__version__,
                    "first_trial": "the paper's gains (enqueued)"},
        "objective": {"train": train.name, "validation": val.name, "reference": "SOSMC gamma=100, the paper's gains",
                      "fail_penalty_per_draw": FAIL_PENALTY,
                      "definition": "J = mean_j log(rho_j) + 100 n_failed; rho_j = rms_j / rms_j(reference), "
                                    "a failed draw (diverged or rms > 1 mm) at the cap 1 mm / rms_j(reference)",
                      "train_reference_failed": train.n_reference_failed,
                      "validation_reference_failed": val.n_reference_failed},
        "space": space.describe(),
        "exposure": dict(EXPOSURE),
        "trials": trials,
        "selection": selection,
        "paper": {"params": paper, "train": trials[0]["train"], "validation": paper_val.to_dict()},
        "chosen": {"number": chosen["number"], "params": point, "kwargs": _json_kwargs(space.flat_kwargs(point)),
                   "train": trials[chosen["number"]]["train"], "validation": chosen["validation"],
                   "validation_score": chosen["validation_score"]},
        "versions": versions(),
        "git": git_commit(),
        "wall_time_s": {"train": round(t_train, 3), "total": round(time.perf_counter() - t0, 3)},
    }


def _json_kwargs(kw: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in kw.items()}


__all__ = ["DEFAULT_TOP_K", "EXPOSURE", "RECORD_SCHEMA", "RECORD_VERSION", "TUNED_LABELS", "import_optuna", "tune"]
