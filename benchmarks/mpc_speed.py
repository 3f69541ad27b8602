"""The MPC row (sosmc_gym.controllers.mpc) on the nominal task and the first draws of suite 2.0's validation set.

``python benchmarks/mpc_speed.py`` runs, on the nominal task and on the first ``--draws`` draws (default 5) of
the ``validation`` set, each one episode in :class:`~sosmc_gym.RTRobotEnv` (the benchmark's integrator, the
draw's env seed):

- ``mpc``: the nominal-model MPC with its defaults, its model ``theta_hat`` the draw's ``theta_hat0`` (what the
  reference controllers start from; nominal motors, no friction: the declared knowledge);
- ``mpc privileged``: the same MPC given the draw's true context (the ceiling; not a ranked row);
- ``sosmc gamma=100``: the yardstick, from the draw's ``theta_hat0``.

It prints ``rms_r`` and ``rms_phi`` [m] per draw and policy, then the per-step solve time of the nominal-model
MPC, the whole :meth:`~sosmc_gym.controllers.mpc.MPC.compute` (estimate, linearization, condensing and QP), as
wall-clock time (what real time needs; on a shared machine it includes the waits for a core) and as the
thread's CPU time. One untimed episode first loads the compiled kernels. ``--quick`` runs 2 draws.

The last line is ``mpc solve: p50 X ms, p99 Y ms over N steps`` (wall clock, every step of every timed episode
of the nominal-model MPC); the goal of issue 31 is ``p99 <= 5 ms`` (real time at 100 Hz).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=5, help="first draws of the validation set (default 5)")
    parser.add_argument("--quick", action="store_true", help="2 draws")
    parser.add_argument("--no-privileged", action="store_true", help="skip the privileged MPC")
    args = parser.parse_args(argv)
    n = 2 if args.quick else args.draws
    if not 0 <= n <= 64:
        print("mpc_speed.py: --draws must be in 0..64 (the validation set has 64 draws)", file=sys.stderr)
        return 2

    from sosmc_gym import evaluate
    from sosmc_gym.bench.suite2.sets import get_set
    from sosmc_gym.controllers import AdaptiveSOSMC
    from sosmc_gym.controllers.mpc import MPC
    from sosmc_gym.sim.context import Context

    tasks = [("nominal", Context(), 0)] + [(d.name, d.context, d.seed) for d in get_set("validation").draws[:n]]
    evaluate(MPC(), context=Context())  # untimed: loads (or compiles) the kernels and the solver
    wall, cpu = [], []

    def fmt(res: object) -> str:
        if res.rms_r is None:  # type: ignore[attr-defined]
            return "diverged"
        return f"rms_r {res.rms_r:.3e} rms_phi {res.rms_phi:.3e}"  # type: ignore[attr-defined]

    print(f"{'task':<16} {'policy':<18} metric [m]")
    for name, ctx, seed in tasks:
        mpc = MPC(theta_hat=ctx.theta_hat0)
        res = evaluate(mpc, context=ctx, seed=seed)
        wall += mpc.solve_times
        cpu += mpc.cpu_times
        print(f"{name:<16} {'mpc':<18} {fmt(res)}  (d_hat at the end {np.round(mpc.d_hat, 3).tolist()} N, N m)")
        if not args.no_privileged:
            res = evaluate(MPC(model=ctx), context=ctx, seed=seed)
            print(f"{name:<16} {'mpc privileged':<18} {fmt(res)}")
        res = evaluate(AdaptiveSOSMC(gamma=100.0, theta_hat0=ctx.theta_hat0), context=ctx, seed=seed)
        print(f"{name:<16} {'sosmc gamma=100':<18} {fmt(res)}")
    w, c = np.asarray(wall) * 1e3, np.asarray(cpu) * 1e3
    print(f"mpc cpu time: p50 {np.median(c):.2f} ms, p99 {np.percentile(c, 99):.2f} ms, max {c.max():.2f} ms")
    print(f"mpc wall time: max {w.max():.2f} ms, steps over 5 ms: {int(np.sum(w > 5.0))} of {w.size}")
    print(f"mpc solve: p50 {np.median(w):.2f} ms, p99 {np.percentile(w, 99):.2f} ms over {w.size} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
