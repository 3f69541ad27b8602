"""SIMD lanes against the scalar loop, per Runge-Kutta step: ``python benchmarks/rk_lanes.py``.

Integrates the same robots over the same samples twice in one process: with
:func:`sosmc_gym.sim.integrate.bs32_zoh_rows` (``LANES`` robots at a time in lockstep, what the
vector env runs) and with :func:`sosmc_gym.sim.integrate.bs32_zoh_into` row by row in a compiled
loop (what the vector env ran before the lanes). Both do exactly the same Runge-Kutta steps
(the results are checked bit for bit), so the ratio of the times is the ratio per step.

Workload: ``--n`` robots of the nominal plant start from the benchmark's initial state
(``q = q_d(0) = (0.75 m, 0 rad)``, at rest, no force) and each integrates ``--samples``
consecutive samples of ``Ts = 0.01 s`` with held commands drawn uniformly in ``+-u_max`` (the
random-action regime of ``sosmc-gym speed --vector``, whose episodes end after about 35 samples).
Times are CPU seconds of this process, the best of ``--repeats``, the two methods interleaved.
"""

from __future__ import annotations

import argparse
import sys
import time

import numba
import numpy as np

from sosmc_gym.argtypes import int_range
from sosmc_gym.sim.dynamics import N_COEFFS, N_STATE, X_PHI, X_R, rhs_coefficients
from sosmc_gym.sim.integrate import DEFAULT_ATOL, DEFAULT_RTOL, LANES, bs32_zoh_into, bs32_zoh_rows
from sosmc_gym.sim.params import DEFAULT_U_MAX, PlantParams

TS = 0.01  # sample time [s]


@numba.njit
def _rows_one_by_one(X, U, P, Ts, rtol, atol, h, n_evals, ok, work):
    for i in range(X.shape[0]):
        h[i], n_evals[i], ok[i] = bs32_zoh_into(X[i], U[i], P[i], Ts, rtol, atol, h[i], work, 0.0)


def _integrate(method: str, X0: np.ndarray, commands: np.ndarray, P: np.ndarray, Cf: np.ndarray) -> tuple:
    """Run ``method`` over all samples from ``X0``; returns (CPU seconds, final X, total evaluations, all ok)."""
    n = X0.shape[0]
    X, h = X0.copy(), np.full(n, TS / 8.0)
    n_evals, ok = np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.bool_)
    rows, work = np.arange(n, dtype=np.int64), np.empty((7, N_COEFFS))
    Ts = np.full(n, TS)
    total, all_ok = 0, True
    t0 = time.process_time()
    for U in commands:
        if method == "lanes":
            bs32_zoh_rows(rows, X, U, Cf, Ts, DEFAULT_RTOL, DEFAULT_ATOL, h, n_evals, ok)
        else:
            _rows_one_by_one(X, U, P, TS, DEFAULT_RTOL, DEFAULT_ATOL, h, n_evals, ok, work)
        total += int(n_evals.sum())
        all_ok &= bool(ok.all())
    return time.process_time() - t0, X, total, all_ok


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int_range(1, 2**20), default=1024, help="robots")
    p.add_argument("--samples", type=int_range(1, 10_000), default=30, help="samples per robot")
    p.add_argument("--repeats", type=int_range(1, 100), default=5, help="measurements per method (the best is kept)")
    p.add_argument("--seed", type=int_range(0, 2**32 - 1), default=0, help="seed of the commands")
    args = p.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    n = args.n
    P = np.tile(PlantParams().as_array(), (n, 1))
    Cf = np.empty((n, N_COEFFS))
    for i in range(n):
        rhs_coefficients(P[i], Cf[i])
    X0 = np.zeros((n, N_STATE))
    X0[:, X_R], X0[:, X_PHI] = 0.75, 0.0
    commands = rng.uniform(-1.0, 1.0, (args.samples, n, 2)) * np.asarray(DEFAULT_U_MAX)

    _integrate("lanes", X0, commands[:1], P, Cf)  # compile both outside the timing
    _integrate("rows", X0, commands[:1], P, Cf)
    best = {"lanes": np.inf, "rows": np.inf}
    result = {}
    for _ in range(args.repeats):
        for method in best:
            dt, X, total, all_ok = _integrate(method, X0, commands, P, Cf)
            best[method] = min(best[method], dt)
            result[method] = (X, total, all_ok)
    (X_l, ev_l, ok_l), (X_r, ev_r, ok_r) = result["lanes"], result["rows"]
    if not (np.array_equal(X_l, X_r, equal_nan=True) and ev_l == ev_r and ok_l == ok_r):
        print("the two methods disagree: the lanes are not the scalar integrator's arithmetic", file=sys.stderr)
        return 1
    n_samples = n * args.samples
    rk_steps = (ev_l - n_samples) / 3  # one evaluation per sample, three per trial step (accepted or rejected)
    print(f"{n} robots x {args.samples} samples (random commands, seed {args.seed}), {LANES} lanes: "
          f"{rk_steps / n_samples:.1f} Runge-Kutta steps per sample, results bitwise equal, "
          f"all ok: {ok_l}")  # fmt: skip
    for method, label in (("rows", "bs32_zoh_into row by row"), ("lanes", "bs32_zoh_rows (lanes)")):
        print(f"  {label:26s} {1e9 * best[method] / rk_steps:7.1f} ns per Runge-Kutta step "
              f"(best of {args.repeats})")  # fmt: skip
    print(f"speed-up of the lanes per Runge-Kutta step: {best['rows'] / best['lanes']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
