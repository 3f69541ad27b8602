"""The benchmark leaderboard: every policy on the versioned scenario suite, scored and ranked.

>>> from sosmc_gym.bench.leaderboard import run_leaderboard, reference_specs
>>> from sosmc_gym.bench.scenarios import get_scenario
>>> lb = run_leaderboard(reference_specs()[3:5], [get_scenario("nominal")], jobs=1)  # doctest: +SKIP
>>> lb.report["policies"][0]["label"]  # doctest: +SKIP
'modified SOSMC gamma=100'

Modules: :mod:`.policies` (the ranked set, user policies), :mod:`.run` (episodes, process
pool, what a failing policy becomes), :mod:`.scoring` (score and rank, documented there),
:mod:`.output` (table, files, provenance, the claim of the run directory), :mod:`.plots`
(PNG figures). The command line is
``sosmc-gym leaderboard`` (:mod:`sosmc_gym.commands.leaderboard`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ...errors import SosmcError
from ..scenarios import SCENARIOS, AnyScenario, RandomizedScenario
from .output import build_report, provenance
from .policies import REFERENCE_LABEL, PolicySpec, default_policies, parse_user_policy, reference_specs
from .run import DEFAULT_EPISODE_TIMEOUT, DEFAULT_JOBS, Episode, evaluate_all
from .scoring import PolicyScore, score_episodes


@dataclass
class Leaderboard:
    """The result of :func:`run_leaderboard`.

    Attributes
    ----------
    report : dict
        The JSON document (see :func:`~sosmc_gym.bench.leaderboard.output.build_report`).
    episodes : list of Episode
        Every episode, with the nominal time series.
    scores : list of PolicyScore
        Ranked, best first.
    """

    report: dict[str, Any]
    episodes: list[Episode]
    scores: list[PolicyScore]


def run_leaderboard(
    policies: Sequence[PolicySpec],
    scenarios: Sequence[AnyScenario] | None = None,
    jobs: int = DEFAULT_JOBS,
    skipped: Sequence[dict[str, str]] = (),
    progress: Callable[[int, int], None] | None = None,
    argv: Sequence[str] | None = None,
    reference: str = REFERENCE_LABEL,
    backend: str = "local",
    address: str | None = None,
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT,
) -> Leaderboard:
    """Evaluate, score and rank ``policies`` on ``scenarios`` (the whole suite by default).

    The reference policy (adaptive SOSMC, gamma = 100) is added if missing: every score is
    relative to it. See :func:`~sosmc_gym.bench.leaderboard.run.evaluate_all` for ``jobs``,
    ``progress``, ``backend``, ``address`` and ``episode_timeout`` (a policy that fails, hangs
    or kills its worker is recorded as failed, the run goes on); ``skipped`` (label, reason)
    records go into the report as they are.
    """
    scenarios = list(SCENARIOS.values()) if scenarios is None else list(scenarios)
    if not scenarios:
        raise SosmcError(f"no scenarios to run. Available: {list(SCENARIOS)}")
    names = [e.name for e in scenarios]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise SosmcError(f"scenarios must be unique, got duplicates {dupes}")
    for entry in scenarios:  # a task to rank has a metric window: one full revolution at least
        context = entry.base.context if isinstance(entry, RandomizedScenario) else entry.context
        try:
            context.check_scored()
        except SosmcError as exc:
            raise SosmcError(f"scenario {entry.name!r}: {exc}") from None
    policies = list(policies)
    if reference not in [p.label for p in policies]:
        ref = [p for p in reference_specs() if p.label == reference]
        if not ref:
            raise SosmcError(f"unknown reference policy {reference!r}")
        policies = ref + policies
    t0 = time.perf_counter()
    episodes = evaluate_all(policies, scenarios, jobs=jobs, progress=progress, backend=backend, address=address,
                            episode_timeout=episode_timeout)  # fmt: skip
    scores = score_episodes(episodes, scenarios, reference)
    wall = time.perf_counter() - t0
    seeds = {entry.name: list(entry.seeds) for entry in scenarios}
    prov = provenance(wall, jobs, argv, seeds, episode_timeout)
    report = build_report(episodes, scores, scenarios, policies, skipped, prov, reference)
    return Leaderboard(report, episodes, scores)


__all__ = [
    "DEFAULT_EPISODE_TIMEOUT",
    "REFERENCE_LABEL",
    "Leaderboard",
    "PolicySpec",
    "default_policies",
    "parse_user_policy",
    "reference_specs",
    "run_leaderboard",
]
