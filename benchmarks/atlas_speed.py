"""Time of a 64 x 64 robustness atlas of one controller against the 60 s target: ``python benchmarks/atlas_speed.py``.

Runs :func:`sosmc_gym.bench.atlas.run_atlas` on the default plane (``alpha`` 0.2 .. 2 by ``tau_e`` of both
motors 1 .. 10 ms, log grids, the paper's model with the actuator limit off) for one policy (default
``sosmc:gamma=100``): the 4096 grid episodes and the bisection of the stability boundary (``--bisect``
steps per edge), after a warm-up that compiles the kernels (numba caches them; the warm-up is not
timed). Prints the wall time split into contexts, grid and boundary, the episodes per second, the
load average before and after (the machine is shared: a busy machine is slower), and the ratio of the
wall time to the 60 s target (below 1 meets it). Nothing is written.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from sosmc_gym.argtypes import int_range
from sosmc_gym.bench.atlas import Axis, default_base
from sosmc_gym.bench.atlas.run import bisect_boundary, grid_contexts, simulate_contexts
from sosmc_gym.bench.atlas.spec import PolicySpec

#: The target of issue 18: a 64 x 64 map of one controller [s], on 2 cores.
TARGET_S = 60.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int_range(2, 512), default=64, help="grid points per axis (default 64)")
    p.add_argument("--policy", default="sosmc:gamma=100", help="policy spec (default sosmc:gamma=100)")
    p.add_argument("--bisect", type=int_range(0, 30), default=8, help="bisection steps per edge (default 8)")
    p.add_argument("--threads", type=int_range(1, 64), default=1, help="numba threads of the vector env")
    args = p.parse_args(argv)
    base = default_base()
    x = Axis("alpha", 0.2, 2.0, args.n, "log").bind(base)
    y = Axis("tau_e", 1e-3, 1e-2, args.n, "log").bind(base)
    policy = PolicySpec.parse(args.policy)
    simulate_contexts(policy, [base, base.replace(alpha=0.1)])  # warm-up: compile / load the kernels
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    contexts = grid_contexts(base, x, y, x.values(), y.values())
    t1 = time.perf_counter()
    out = simulate_contexts(policy, contexts, num_threads=args.threads)
    t2 = time.perf_counter()
    div = out.diverged.reshape(len(y.values()), len(x.values()))
    edges = bisect_boundary(policy, base, x, y, x.values(), y.values(), div, args.bisect, num_threads=args.threads)
    t3 = time.perf_counter()
    n_bis = sum(e.n_bisections for e in edges)
    total = t3 - t0
    print(f"atlas {args.n} x {args.n} of {policy.label}: {len(contexts)} grid episodes, {len(edges)} edges, "
          f"{n_bis} bisection episodes, {os.cpu_count()} CPUs, threads={args.threads}")  # fmt: skip
    print(f"  contexts {t1 - t0:6.2f} s")
    print(f"  grid     {t2 - t1:6.2f} s  ({len(contexts) / (t2 - t1):.0f} episodes/s)")
    print(f"  boundary {t3 - t2:6.2f} s")
    print(f"  total    {total:6.2f} s; load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    verdict = "meets" if total <= TARGET_S else "misses"
    print(f"ratio to the {TARGET_S:.0f} s target: {total / TARGET_S:.2f} ({verdict} it)")
    return 0 if total <= TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
