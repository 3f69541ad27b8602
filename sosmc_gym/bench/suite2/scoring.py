r"""Suite-2.0 scoring (SPEC section 8): per-draw ratios, failures, per-set and per-track statistics, ranks.

Definitions
-----------
For a policy ``p`` on draw ``j``, ``rms = hypot(rms_r, rms_phi)`` [m] over the last revolution and

.. math:: \rho_j(p) = \mathrm{rms}_j(p) / \mathrm{rms}_j(\text{SOSMC}, \gamma = 100).

A run **fails** when it diverges (SPEC section 5), the policy raises or runs out of time, or
``rms > 1 mm`` (:data:`FAIL_RMS`). A failed draw enters the statistics at the cap
``rho = FAIL_RMS / rms_j(ref)``, the largest ratio a run that did not fail can have on that draw: a failure
is never better than a success. (The held-out sets are sized so that the reference never fails,
:mod:`sosmc_gym.bench.suite2.sets`; if it does, that draw's ratios use ``rms(ref) = FAIL_RMS``.)

Per set, and per track (the draws of its sets pooled):

- ``failure_rate`` = failed / draws, with its 95 % Wilson interval;
- ``iqm_ratio``: the interquartile mean of ``rho`` over the draws, with a 95 % percentile **stratified
  bootstrap** interval ``[ci_low, ci_high]`` (10 000 resamples, seed 0): the draws are resampled within
  each stratum (a set's components; for a track, every component of every set), as rliable does across
  tasks;
- ``prob_improvement``: ``P(rho < 1) + P(rho = 1) / 2`` over the draws (the reference scores 0.5), with its
  interval from the same resamples;
- the median RMS [m] over the draws that did not fail (the errors themselves, not only ratios).

**Rank** within a set or track: fewest failures first, then IQM, with overlapping intervals shown as ties:
policy ``B`` is beaten by ``A`` when ``A`` failed on a smaller fraction of the draws, or on the same fraction
with ``ci_high(A) < ci_low(B)``; ``rank(B) = 1 + (number of policies that beat B)``. Policies left out of a
set (their declared training or selection touched it) are listed there without a rank.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ...errors import SosmcError
from .. import stats

#: A run whose last-revolution RMS exceeds this fails [m] (SPEC section 8).
FAIL_RMS = 1e-3


def is_failure(result: Mapping[str, Any]) -> bool:
    """Whether a draw's result fails: diverged, raised, timed out, or ``rms > FAIL_RMS``."""
    rms = result.get("rms")
    return bool(result.get("diverged")) or bool(result.get("error")) or rms is None or not rms <= FAIL_RMS


def draw_ratios(results: Sequence[Mapping[str, Any]], reference: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """``rho`` per draw (failed draws at the cap ``FAIL_RMS / rms(ref)``), shape (n,)."""
    if len(results) != len(reference):
        raise SosmcError(f"{len(results)} results against {len(reference)} reference results")
    out = np.empty(len(results))
    for j, (r, ref) in enumerate(zip(results, reference, strict=True)):
        base = FAIL_RMS if is_failure(ref) else max(float(ref["rms"]), 1e-15)
        out[j] = (FAIL_RMS if is_failure(r) else max(float(r["rms"]), 1e-15)) / base
    return out


@dataclass
class Score:
    """A policy's statistics on a set or a track (see the module docstring)."""

    policy: str
    n_draws: int
    n_failed: int
    failure_rate: float
    failure_ci_low: float
    failure_ci_high: float
    iqm_ratio: float
    ci_low: float
    ci_high: float
    prob_improvement: float
    poi_ci_low: float
    poi_ci_high: float
    rms_median: float | None
    rank: int = 0
    strata: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (every field)."""
        d = asdict(self)
        d.pop("strata")
        return d


def score(policy: str, rho: np.ndarray, failed: np.ndarray, rms: Sequence[float | None],
          strata: Sequence[str]) -> Score:  # fmt: skip
    """The :class:`Score` of one policy from its draws' ratios, failure flags, RMS and strata labels."""
    rho = np.asarray(rho, dtype=float)
    failed = np.asarray(failed, dtype=bool)
    n = rho.size
    if n == 0:
        raise SosmcError(f"policy {policy!r}: no draws to score")
    labels = list(strata)
    order = sorted(range(n), key=lambda j: labels.index(labels[j]))  # stratum by stratum, stable
    groups: dict[str, list[int]] = {}
    for j in order:
        groups.setdefault(labels[j], []).append(j)
    parts = [rho[idx] for idx in groups.values()]
    iqm, lo, hi = stats.stratified_bootstrap(parts, lambda X: stats.iqm(X, axis=1))
    poi, plo, phi = stats.stratified_bootstrap(parts, stats.improvement_rows)
    k = int(failed.sum())
    flo, fhi = stats.wilson_interval(k, n)
    ok = [float(v) for v, f in zip(rms, failed, strict=True) if not f and v is not None]
    return Score(policy, n, k, k / n, flo, fhi, iqm, lo, hi, poi, plo, phi,
                 float(np.median(ok)) if ok else None, 0, list(groups))  # fmt: skip


def beats(a: Score, b: Score) -> bool:
    """Whether ``a`` ranks strictly above ``b``: a smaller failure rate, or the same with disjoint IQM intervals."""
    if a.failure_rate != b.failure_rate:
        return a.failure_rate < b.failure_rate
    return a.ci_high < b.ci_low


def rank(scores: Sequence[Score]) -> list[Score]:
    """Set each ``rank`` (1 + the number of policies that beat it) and sort by (rank, failure rate, IQM, name)."""
    for s in scores:
        s.rank = 1 + sum(1 for o in scores if o is not s and beats(o, s))
    return sorted(scores, key=lambda s: (s.rank, s.failure_rate, s.iqm_ratio, s.policy))


def score_group(
    results: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]],
    set_strata: Mapping[str, Sequence[str]],
    reference: str,
    policies: Sequence[str] | None = None,
) -> list[Score]:
    """Rank ``policies`` (default: all of ``results``) over the pooled draws of the sets in ``set_strata``.

    Parameters
    ----------
    results : mapping
        ``results[policy][set]``: the per-draw results of :mod:`sosmc_gym.bench.suite2.batch`, in draw order.
    set_strata : mapping of str to sequence of str
        Set name -> the stratum (component) of each of its draws.
    reference : str
        The policy of every ratio's denominator (SOSMC gamma = 100).
    """
    if reference not in results:
        raise SosmcError(f"the reference policy {reference!r} has no results")
    out = []
    for p in results if policies is None else policies:
        rho, failed, rms, strata = [], [], [], []
        for name, labels in set_strata.items():
            res, ref = results[p][name], results[reference][name]
            if len(res) != len(labels):
                raise SosmcError(f"policy {p!r} has {len(res)} results on set {name!r} of {len(labels)} draws")
            rho.append(draw_ratios(res, ref))
            failed += [is_failure(r) for r in res]
            rms += [r.get("rms") for r in res]
            strata += [f"{name}/{c}" for c in labels]
        out.append(score(p, np.concatenate(rho), np.asarray(failed), rms, strata))
    return rank(out)


def profile_taus(n: int = 121) -> np.ndarray:
    """The ``tau`` grid of the performance profiles: log-spaced from 0.01 to 100 (and the cap beyond)."""
    return np.logspace(-2.0, 2.0, n)


__all__ = [
    "FAIL_RMS",
    "Score",
    "beats",
    "draw_ratios",
    "is_failure",
    "profile_taus",
    "rank",
    "score",
    "score_group",
]
