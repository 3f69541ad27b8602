"""Does a quarter-turn start-phase change fade? Per-revolution RMS over a long episode, started at 0 and at pi/2.

``python benchmarks/phase_persistence.py [--revolutions N] [AGENT ...]`` runs SOSMC gamma = 100 and each agent (a
shipped agent's name, default: all shipped agents, or a model file of ``sosmc-gym train`` with its ``.json``
beside it) on the benchmark circle for N revolutions (default 6; env seed 0), once from the start phase 0 and
once a quarter turn later (``path.phase = pi / 2``), and prints rms_r / rms_phi [um] of each revolution from the
second on (the benchmark metric is the second's, SPEC section 5) for both starts, with the relative change.
Both starts trace the same circle from the second revolution on; a change that fades is a start transient, one
that stays is a different steady state of the closed loop (of the base controller's adaptation among others).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from sosmc_gym import AdaptiveSOSMC, Context, evaluate
from sosmc_gym.argtypes import int_range

#: Samples per revolution of the benchmark circle (2 s at Ts = 10 ms).
SAMPLES = 200
REVOLUTIONS = int_range(2, 50)


def per_revolution(policy, revolutions: int, phase: float) -> list[tuple[float, float]]:
    """rms_r, rms_phi [m] of each revolution (``err`` at samples ``k * 200 .. k * 200 + 199``; inf if diverged)."""
    ctx = Context().replace(n_revolutions=float(revolutions), **{"path.phase": phase})
    r = evaluate(policy, context=ctx, seed=0)
    if r.diverged:
        return [(math.inf, math.inf)] * revolutions
    err = np.asarray(r.series["err"])
    return [tuple(float(v) for v in np.sqrt(np.mean(err[k * SAMPLES:(k + 1) * SAMPLES] ** 2, axis=0)))
            for k in range(revolutions)]  # fmt: skip


def line(label: str, policy, revolutions: int) -> str:
    a, b = per_revolution(policy, revolutions, 0.0), per_revolution(policy, revolutions, math.pi / 2)
    cells = []
    for k in range(1, revolutions):
        ch = [b[k][j] / a[k][j] - 1.0 for j in range(2)]
        cells.append(f"{a[k][0] * 1e6:.1f} / {a[k][1] * 1e6:.1f} -> {b[k][0] * 1e6:.1f} / {b[k][1] * 1e6:.1f} "
                     f"({ch[0]:+.0%} / {ch[1]:+.0%})")  # fmt: skip
    return f"| {label} | " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agents", nargs="*", help="shipped agent names or model files (default: every shipped agent)")
    p.add_argument("--revolutions", type=REVOLUTIONS, default=6,
                   help=f"episode length in revolutions ({REVOLUTIONS.describe()})")
    args = p.parse_args(argv)
    n = args.revolutions
    print("| policy | " + " | ".join(f"revolution {k + 1}: start 0 -> pi/2 [um] (change)" for k in range(1, n)) + " |")
    print("|---|" + "---|" * (n - 1))
    print(line("SOSMC gamma=100", AdaptiveSOSMC(gamma=100), n), flush=True)
    from sosmc_gym.policies.agents import load_agent, shipped_agent_names

    for name in args.agents or shipped_agent_names():
        print(line(name, load_agent(name), n), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
