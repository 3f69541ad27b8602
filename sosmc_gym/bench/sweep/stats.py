"""Statistics over seeds: mean with a 95 % bootstrap confidence interval, and the IQM.

RL results vary a lot between seeds, and sweeps have few of them (3 to 10), so a table of
means alone misleads. Every configuration's metric is reported with its mean, the mean's
percentile bootstrap confidence interval (10 000 resamples, a fixed generator seed) and the
interquartile mean, as ``rliable`` recommends.

The implementation is the benchmark's one statistics module, :mod:`sosmc_gym.bench.stats`, which
the suite-2.0 leaderboard uses too (IQM, stratified bootstrap, probability of improvement, Wilson
intervals, performance profiles); this module re-exports the sweep's part of it.
With one seed there is no interval (``ci_low = ci_high = None``); with identical values the
interval is the point itself.
"""

from __future__ import annotations

from ..stats import BOOTSTRAP_SEED, N_RESAMPLES, Summary, bootstrap_ci, iqm, summarize

__all__ = ["BOOTSTRAP_SEED", "N_RESAMPLES", "Summary", "bootstrap_ci", "iqm", "summarize"]
