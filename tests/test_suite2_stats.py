"""sosmc_gym.bench.stats: the one statistics module of the sweeps and the suite-2.0 leaderboard."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sosmc_gym.bench import stats
from sosmc_gym.bench.sweep import stats as sweep_stats
from sosmc_gym.errors import SosmcError


def test_the_sweep_uses_the_shared_implementation() -> None:
    for name in ("iqm", "bootstrap_ci", "summarize", "Summary", "N_RESAMPLES", "BOOTSTRAP_SEED"):
        assert getattr(sweep_stats, name) is getattr(stats, name)


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    x = np.array([100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -50.0])  # middle half of the sorted values: 2, 3, 4, 5
    assert stats.iqm(x) == pytest.approx(3.5)
    rows = np.stack([x, x + 1.0])
    np.testing.assert_allclose(stats.iqm(rows, axis=1), [3.5, 4.5])
    with pytest.raises(SosmcError, match="no values"):
        stats.iqm([])


def test_wilson_interval_known_values() -> None:
    lo, hi = stats.wilson_interval(0, 64)
    assert lo == 0.0
    z = stats.Z_95
    assert hi == pytest.approx(z * z / 64 / (1 + z * z / 64))  # the closed form at k = 0
    lo, hi = stats.wilson_interval(64, 64)
    assert hi == 1.0
    assert lo == pytest.approx(1 - z * z / 64 / (1 + z * z / 64))
    lo, hi = stats.wilson_interval(10, 20)
    assert lo + hi == pytest.approx(1.0)
    assert lo == pytest.approx(0.299298, abs=1e-6)
    assert stats.wilson_interval(3, 10, confidence=0.9)[1] < stats.wilson_interval(3, 10)[1]
    with pytest.raises(SosmcError, match="0 <= k <= n"):
        stats.wilson_interval(5, 4)
    with pytest.raises(TypeError, match="k must be an int"):
        stats.wilson_interval(1.0, 4)  # type: ignore[arg-type]


def test_probability_of_improvement_counts_ties_half() -> None:
    assert stats.probability_of_improvement([1.0, 1.0, 1.0]) == 0.5
    assert stats.probability_of_improvement([0.5, 2.0, 1.0, 0.9]) == pytest.approx((2 + 0.5) / 4)
    with pytest.raises(SosmcError, match="finite"):
        stats.probability_of_improvement([0.5, math.inf])


def test_performance_profile() -> None:
    np.testing.assert_allclose(stats.performance_profile([0.5, 1.0, 2.0, 4.0], [0.1, 0.5, 1.0, 3.0, 10.0]),
                               [0.0, 0.25, 0.5, 0.75, 1.0])  # fmt: skip


def test_stratified_resamples_stay_in_their_strata_and_are_reproducible() -> None:
    idx = stats.stratified_resample_indices([3, 5, 2], n_resamples=200, seed=7)
    assert idx.shape == (200, 10)
    assert np.all((idx[:, :3] >= 0) & (idx[:, :3] < 3))
    assert np.all((idx[:, 3:8] >= 3) & (idx[:, 3:8] < 8))
    assert np.all((idx[:, 8:] >= 8) & (idx[:, 8:] < 10))
    assert set(np.unique(idx[:, 3:8])) == set(range(3, 8))  # every member is drawn
    np.testing.assert_array_equal(idx, stats.stratified_resample_indices([3, 5, 2], n_resamples=200, seed=7))
    assert not np.array_equal(idx, stats.stratified_resample_indices([3, 5, 2], n_resamples=200, seed=8))


def test_stratified_bootstrap_keeps_each_stratum_size() -> None:
    """A constant stratum stays constant, so the mean's interval is that of the other stratum alone."""
    rng = np.random.default_rng(0)
    varying = rng.normal(10.0, 1.0, 40)
    est, lo, hi = stats.stratified_bootstrap([np.full(40, 5.0), varying], lambda X: X.mean(axis=1))
    assert est == pytest.approx((5.0 + varying.mean()) / 2)
    _, lo1, hi1 = stats.stratified_bootstrap([varying], lambda X: X.mean(axis=1))
    assert hi - lo == pytest.approx((hi1 - lo1) / 2, rel=0.1)  # the constant half adds no spread
    se = varying.std(ddof=1) / math.sqrt(40)  # the percentile interval is close to mean -+ 1.96 se
    assert hi1 - lo1 == pytest.approx(2 * 1.96 * se, rel=0.1)
    assert stats.stratified_bootstrap([[3.0]], lambda X: X.mean(axis=1)) == (3.0, 3.0, 3.0)
    with pytest.raises(SosmcError, match="finite"):
        stats.stratified_bootstrap([[1.0, math.nan]], lambda X: X.mean(axis=1))
    with pytest.raises(SosmcError, match="confidence"):
        stats.stratified_bootstrap([[1.0, 2.0]], lambda X: X.mean(axis=1), confidence=1.0)


def test_summarize_as_before() -> None:
    s = stats.summarize([1.0, None, 3.0, 2.0])
    assert (s.n, s.mean, s.median) == (3, 2.0, 2.0)
    assert s.ci_low is not None
    assert s.ci_low <= 2.0 <= s.ci_high
    assert stats.summarize([None]).mean is None
