r"""The benchmark's statistics, one implementation for the sweeps and the leaderboard.

Following Agarwal et al., "Deep Reinforcement Learning at the Edge of the Statistical Precipice"
(NeurIPS 2021, the ``rliable`` library), results over many runs or draws are reported as

- the **interquartile mean** (IQM): the mean of the middle 50 % of the values,
  ``scipy.stats.trim_mean(x, 0.25)``, which is what ``rliable.metrics.aggregate_iqm`` computes: robust to
  a few outlying values, less noisy than the median;
- **percentile bootstrap confidence intervals**: :func:`bootstrap_ci` of the mean of a sweep's seeds
  (:func:`scipy.stats.bootstrap`, ``method="percentile"``; BCa is unreliable for n < 10) and
  :func:`stratified_bootstrap` of any statistic of a leaderboard set: the draws are resampled with
  replacement *within each stratum* (a set's components; a track's sets and their components), the
  stratified bootstrap of ``rliable.library.StratifiedBootstrap``, here with a seeded
  :class:`numpy.random.Generator` (reproducible to the bit) and strata of unequal sizes;
- the **probability of improvement** over a reference on paired draws, :func:`probability_of_improvement`:
  ``P(rho < 1) + P(rho = 1) / 2`` (ties count half, as in rliable's Mann-Whitney form), so the reference
  itself scores 0.5;
- **failure rates** with the **Wilson score interval** (:func:`wilson_interval`), which, unlike the normal
  approximation, stays inside ``[0, 1]`` and is not empty at 0 or n failures;
- **performance profiles** (:func:`performance_profile`): the fraction of draws with ``rho <= tau``.

``rliable`` itself is not a dependency: version 1.2.0 needs ``arch < 8``, whose 7.2.0 fails to import with
the pinned pandas 3 (``TypeError`` in ``arch.univariate.base``), and its stratified bootstrap draws from
numpy's global generator (not from its ``random_state``), so its intervals are not reproducible. The
functions here compute the same quantities; ``tests/test_suite2_stats.py`` checks them against
closed forms and against the definitions.

With one value there is no interval (``None``); with identical values the interval is the point itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import SosmcError

#: Bootstrap resamples of every confidence interval.
N_RESAMPLES = 10_000

#: Seed of the bootstrap generator (every table is reproducible).
BOOTSTRAP_SEED = 0

#: Two-sided 95 % normal quantile (Wilson interval).
Z_95 = 1.959963984540054


@dataclass(frozen=True)
class Summary:
    """One metric of one configuration over its seeds (the sweep's table).

    Attributes
    ----------
    n : int
        Values summarized (seeds with a value; diverged runs have no RMS).
    mean, iqm, median, std : float or None
        Mean, interquartile mean, median and sample standard deviation (ddof = 1; None for n < 2).
    ci_low, ci_high : float or None
        The ``confidence`` bootstrap interval of the mean (None for n < 2).
    confidence : float
        Confidence level of the interval.
    """

    n: int
    mean: float | None
    ci_low: float | None
    ci_high: float | None
    iqm: float | None
    median: float | None
    std: float | None
    confidence: float = 0.95

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return asdict(self)


def _finite_array(values: Any, what: str) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(x)):
        raise SosmcError(f"{what} must be finite, got {x.ravel().tolist()[:20]}")
    return x


def _check_confidence(confidence: float) -> None:
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not 0 < confidence < 1:
        raise SosmcError(f"confidence must be in (0, 1), got {confidence!r}")


def iqm(values: Sequence[float] | np.ndarray, axis: int | None = None) -> Any:
    """Interquartile mean: ``scipy.stats.trim_mean(values, 0.25)`` (rliable's ``aggregate_iqm``).

    ``axis`` None: over all values (a float); else along that axis (an array).
    """
    from scipy.stats import trim_mean

    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise SosmcError("IQM of no values")
    if axis is None:
        return float(trim_mean(x.ravel(), 0.25))
    return trim_mean(x, 0.25, axis=axis)


def bootstrap_ci(
    values: Sequence[float], confidence: float = 0.95, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean (:func:`scipy.stats.bootstrap`).

    Parameters
    ----------
    values : sequence of float
        At least 2 finite values.
    confidence : float
        Confidence level in (0, 1).
    n_resamples : int
        Bootstrap resamples.
    seed : int
        Seed of the resampling generator.

    Returns
    -------
    (float, float)
        ``(low, high)``; ``(v, v)`` if every value equals ``v``.
    """
    from scipy.stats import bootstrap

    x = np.asarray(values, dtype=float)
    if x.size < 2:
        raise SosmcError(f"a bootstrap interval needs at least 2 values, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise SosmcError(f"bootstrap values must be finite, got {x.tolist()}")
    _check_confidence(confidence)
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    res = bootstrap((x,), np.mean, confidence_level=confidence, n_resamples=n_resamples, method="percentile",
                    rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def summarize(values: Sequence[float | None], confidence: float = 0.95) -> Summary:
    """:class:`Summary` of the values that are not None (None = no value, e.g. a diverged run)."""
    x = [float(v) for v in values if v is not None]
    bad = [v for v in x if not math.isfinite(v)]
    if bad:
        raise SosmcError(f"values must be finite or None, got {bad}")
    n = len(x)
    if n == 0:
        return Summary(0, None, None, None, None, None, None, confidence)
    arr = np.asarray(x)
    lo = hi = std = None
    if n >= 2:
        lo, hi = bootstrap_ci(arr, confidence)
        std = float(np.std(arr, ddof=1))
    return Summary(n, float(arr.mean()), lo, hi, iqm(arr), float(np.median(arr)), std, confidence)


def stratified_resample_indices(strata_sizes: Sequence[int], n_resamples: int = N_RESAMPLES,
                                seed: int = BOOTSTRAP_SEED) -> np.ndarray:  # fmt: skip
    """Indices ``(n_resamples, N)`` of stratified bootstrap resamples of ``N = sum(strata_sizes)`` values.

    The values are laid out stratum after stratum; each resample draws, for every stratum of size ``n_s``,
    ``n_s`` indices of that stratum uniformly with replacement (``numpy.random.Generator(PCG64(seed))``,
    one ``integers`` call per stratum, in order).
    """
    sizes = [int(s) for s in strata_sizes]
    if not sizes or any(s < 1 for s in sizes):
        raise SosmcError(f"strata must be non-empty, got sizes {sizes}")
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, int) or n_resamples < 1:
        raise SosmcError(f"n_resamples must be an int >= 1, got {n_resamples!r}")
    rng = np.random.Generator(np.random.PCG64(seed))
    parts, start = [], 0
    for s in sizes:
        parts.append(start + rng.integers(0, s, size=(n_resamples, s)))
        start += s
    return np.concatenate(parts, axis=1)


def stratified_bootstrap(
    strata: Sequence[Sequence[float]] | Sequence[np.ndarray],
    statistic: Callable[[np.ndarray], np.ndarray],
    confidence: float = 0.95,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float]:
    """Point estimate and percentile stratified-bootstrap interval of ``statistic``.

    Parameters
    ----------
    strata : sequence of 1-D arrays
        The values of each stratum (e.g. the ratios of one component of a set); finite.
    statistic : callable
        ``statistic(X)`` of a ``(B, N)`` array returns the ``(B,)`` values of its rows (e.g.
        ``lambda X: iqm(X, axis=1)``); it is applied to the pooled values too, as a ``(1, N)`` array.
    confidence : float
        Confidence level in (0, 1).
    n_resamples, seed : int
        Resamples and the generator's seed (:func:`stratified_resample_indices`).

    Returns
    -------
    (float, float, float)
        ``(estimate, low, high)``; for a single value ``low = high = estimate``.
    """
    _check_confidence(confidence)
    arrays = [_finite_array(s, "stratum values").ravel() for s in strata]
    x = np.concatenate(arrays) if arrays else np.zeros(0)
    if x.size == 0:
        raise SosmcError("a bootstrap needs at least one value")
    est = float(np.asarray(statistic(x[None, :])).reshape(-1)[0])
    if x.size == 1 or np.all(x == x[0]):
        return est, est, est
    idx = stratified_resample_indices([a.size for a in arrays], n_resamples, seed)
    boot = np.asarray(statistic(x[idx]), dtype=float).reshape(-1)
    a = (1.0 - confidence) / 2.0
    lo, hi = np.percentile(boot, [100.0 * a, 100.0 * (1.0 - a)])
    return est, float(lo), float(hi)


def improvement_rows(rho: np.ndarray) -> np.ndarray:
    """Per row of ``rho`` (B, N): ``mean(rho < 1) + mean(rho == 1) / 2`` (the statistic of
    :func:`probability_of_improvement`)."""
    r = np.asarray(rho, dtype=float)
    return np.mean(r < 1.0, axis=-1) + 0.5 * np.mean(r == 1.0, axis=-1)


def probability_of_improvement(rho: Sequence[float]) -> float:
    """``P(rho < 1) + P(rho = 1) / 2`` over paired draws, ``rho = rms / rms(reference)`` [1]."""
    r = _finite_array(rho, "ratios")
    if r.size == 0:
        raise SosmcError("probability of improvement of no draws")
    return float(improvement_rows(r[None, :])[0])


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (``k`` failures of ``n`` runs).

    ``(p + z^2/2n -+ z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n)`` with ``z`` the two-sided normal
    quantile of ``confidence`` (1.96 for 95 %).
    """
    from scipy.stats import norm

    for name, v in (("k", k), ("n", n)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"{name} must be an int, got {v!r}")
    if n < 1 or not 0 <= k <= n:
        raise SosmcError(f"a proportion needs n >= 1 and 0 <= k <= n, got k={k}, n={n}")
    _check_confidence(confidence)
    z = Z_95 if confidence == 0.95 else float(norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def performance_profile(rho: Sequence[float], taus: Sequence[float]) -> np.ndarray:
    """Fraction of draws with ``rho <= tau`` for each ``tau`` (a performance profile, Dolan and More 2002)."""
    r = np.asarray(rho, dtype=float)
    if r.size == 0:
        raise SosmcError("performance profile of no draws")
    t = np.asarray(taus, dtype=float)
    return np.mean(r[None, :] <= t[:, None], axis=1)


__all__ = [
    "BOOTSTRAP_SEED",
    "N_RESAMPLES",
    "Z_95",
    "Summary",
    "bootstrap_ci",
    "improvement_rows",
    "iqm",
    "performance_profile",
    "probability_of_improvement",
    "stratified_bootstrap",
    "stratified_resample_indices",
    "summarize",
    "wilson_interval",
]
