r"""The tuning objective: a gain set on a fixed set of draws, batched, against SOSMC gamma = 100.

For a point ``x`` of the gain space (:mod:`sosmc_gym.bench.tuning.space`) and draws ``j = 1 .. n``,
``rho_j(x) = rms_j(x) / rms_j(SOSMC gamma = 100, the paper's gains)``, with a failed draw (diverged, or
``rms > 1 mm``: :func:`sosmc_gym.bench.suite2.scoring.is_failure`) at the suite's cap
``FAIL_RMS / rms_j(ref)`` (:func:`~sosmc_gym.bench.suite2.scoring.draw_ratios`), and

.. math:: J(x) = \frac{1}{n} \sum_j \log \rho_j(x) + P \, n_\mathrm{failed}(x), \qquad P = 100

(:data:`FAIL_PENALTY`): the mean log ratio (the log of the geometric mean ratio; 0 for the paper's gains
by construction, negative when better) plus 100 per failed draw, far more than the mean log ratio of two
gain sets that do not fail can differ (a ratio of e^100), so fewer failures always win, as in the
leaderboard's ranking (failure rate first). The leaderboard's IQM of ``rho`` is reported beside ``J``.

The draws run as one batch (:func:`sosmc_gym.bench.suite2.batch.run_controller_batch`: one vector-env row
per draw, row ``j`` started from its draw's ``theta_hat0``); the reference's results are computed once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ...errors import SosmcError
from ...sim.context import Context
from .. import stats
from ..suite2 import scoring
from ..suite2.batch import run_controller_batch
from ..suite2.sets import get_set, sample_train
from .space import controller_kwargs, flat_kwargs

#: Penalty per failed draw added to the mean log ratio.
FAIL_PENALTY = 100.0

#: Controllers whose gains can be tuned (names of :data:`sosmc_gym.controllers.CONTROLLERS`).
TUNABLE = ("sosmc", "sosmc_modified")

#: The reference of every ratio: adaptive SOSMC, the paper's gains, gamma = 100.
REFERENCE = ("sosmc", {"gamma": 100.0})


@dataclass(frozen=True)
class Evaluation:
    """A gain set's statistics on a set of draws.

    Attributes
    ----------
    objective : float
        ``J`` (module docstring); lower is better.
    mean_log_ratio : float
        Mean of ``log rho`` over the draws (failed draws at the cap).
    n_failed, n_draws : int
    iqm_ratio : float
        Interquartile mean of ``rho`` (the leaderboard's statistic).
    rms_median : float or None
        Median RMS over the draws that did not fail [m].
    """

    objective: float
    mean_log_ratio: float
    n_failed: int
    n_draws: int
    iqm_ratio: float
    rms_median: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return asdict(self)


class DrawObjective:
    """``J`` of a controller's gain sets on fixed draws (the reference run once, up front).

    Parameters
    ----------
    controller : str
        One of :data:`TUNABLE`.
    contexts : sequence of Context
        The draws (sharing ``Ts`` and ``u_max``).
    seeds : sequence of int
        One env seed per draw.
    name : str
        What the draws are (for the record), e.g. ``"train (64 draws, seed 0)"``.
    strata : sequence of str, optional
        The component of each draw (for the stratified bootstrap of :meth:`score`); default one stratum.
    """

    def __init__(self, controller: str, contexts: Sequence[Context], seeds: Sequence[int], name: str = "",
                 strata: Sequence[str] | None = None) -> None:  # fmt: skip
        if controller not in TUNABLE:
            raise SosmcError(f"cannot tune controller {controller!r}: tunable controllers are {list(TUNABLE)}")
        if not contexts:
            raise SosmcError("the objective needs at least one draw")
        self.controller = controller
        self.contexts = list(contexts)
        self.seeds = [int(s) for s in seeds]
        self.name = name
        self.strata = list(strata) if strata is not None else ["all"] * len(self.contexts)
        if len(self.strata) != len(self.contexts):
            raise SosmcError(f"one stratum per draw: {len(self.contexts)} draws, {len(self.strata)} strata")
        self.reference = run_controller_batch(REFERENCE[0], dict(REFERENCE[1]), self.contexts, self.seeds)
        self.n_reference_failed = sum(scoring.is_failure(r) for r in self.reference)

    @classmethod
    def on_train(cls, controller: str, n_draws: int, seed: int) -> DrawObjective:
        """On ``n_draws`` draws of ``train`` (:func:`~sosmc_gym.bench.suite2.sets.sample_train` with ``seed``;
        env seed ``j`` for draw ``j``, as the held-out sets have it)."""
        if isinstance(n_draws, bool) or not isinstance(n_draws, int) or n_draws < 1:
            raise SosmcError(f"the number of train draws must be an integer >= 1, got {n_draws!r}")
        return cls(controller, sample_train(n_draws, seed), list(range(n_draws)),
                   f"train ({n_draws} draws, sample_train seed {seed})")  # fmt: skip

    @classmethod
    def on_set(cls, controller: str, set_name: str) -> DrawObjective:
        """On the draws of a suite-2.0 set (``"validation"`` for selection)."""
        s = get_set(set_name)
        return cls(controller, [d.context for d in s.draws], [d.seed for d in s.draws],
                   f"{set_name} ({s.n_draws} draws)", [d.component for d in s.draws])  # fmt: skip

    def results(self, point: Mapping[str, Any]) -> list[dict[str, Any]]:
        """The per-draw results of the gain set ``point`` (:mod:`sosmc_gym.bench.suite2.batch`)."""
        kw = controller_kwargs(flat_kwargs(point))
        return run_controller_batch(self.controller, kw, self.contexts, self.seeds)

    def evaluate(self, point: Mapping[str, Any]) -> Evaluation:
        """``J`` and the statistics of ``point`` on the draws."""
        return self.evaluation_of(self.results(point))

    def evaluation_of(self, results: Sequence[Mapping[str, Any]]) -> Evaluation:
        """The :class:`Evaluation` of per-draw ``results`` (in draw order)."""
        rho = scoring.draw_ratios(results, self.reference)
        failed = [scoring.is_failure(r) for r in results]
        n_failed = int(sum(failed))
        mlr = float(np.mean(np.log(rho)))
        ok = [float(r["rms"]) for r, f in zip(results, failed, strict=True) if not f]
        return Evaluation(mlr + FAIL_PENALTY * n_failed, mlr, n_failed, len(results), float(stats.iqm(rho)),
                          float(np.median(ok)) if ok else None)  # fmt: skip

    def score(self, point: Mapping[str, Any], label: str) -> tuple[Evaluation, scoring.Score]:
        """The :class:`Evaluation` of ``point`` and its leaderboard :class:`~sosmc_gym.bench.suite2.scoring.Score`
        (IQM with its stratified bootstrap CI, failure rate, probability of improvement) on the draws."""
        res = self.results(point)
        rho = scoring.draw_ratios(res, self.reference)
        sc = scoring.score(label, rho, np.array([scoring.is_failure(r) for r in res]), [r.get("rms") for r in res],
                           self.strata)  # fmt: skip
        return self.evaluation_of(res), sc


__all__ = ["FAIL_PENALTY", "REFERENCE", "TUNABLE", "DrawObjective", "Evaluation"]
