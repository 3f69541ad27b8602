"""Does a policy key on the episode clock? Its RMS on the benchmark circle started a quarter turn later.

``python benchmarks/phase_shift.py [AGENT ...]`` runs SOSMC gamma = 100 and each agent (a shipped agent's name,
default: all shipped agents, or a model file of ``sosmc-gym train`` with its ``.json`` beside it) on the nominal
task, on the same circle started a quarter turn later (``path.phase = pi / 2``) and on the clockwise circle
(``path.direction = -1``), env seed 0, and prints rms_r / rms_phi [um] and each shift's relative change (the
quantity ``tests/test_phase_shift.py`` bounds by 25 % for every shipped agent trained on suite 2.0's train set).
A learned feedforward of the clock changes by several times; a feedback policy by about what its base
controller's start transient changes.
"""

from __future__ import annotations

import argparse
import math
import sys

from sosmc_gym import AdaptiveSOSMC, Context, evaluate

TASKS = {
    "nominal": Context(),
    "quarter turn later": Context().replace(**{"path.phase": math.pi / 2}),
    "clockwise": Context().replace(**{"path.direction": -1}),
}


def rms(policy) -> dict[str, tuple[float, float]]:
    """rms_r, rms_phi [m] per task (inf for a diverged episode)."""
    out = {}
    for name, ctx in TASKS.items():
        r = evaluate(policy, context=ctx, seed=0)
        out[name] = (math.inf, math.inf) if r.diverged else (r.rms_r, r.rms_phi)
    return out


def line(label: str, res: dict[str, tuple[float, float]]) -> str:
    base = res["nominal"]
    cells = [f"{res['nominal'][0] * 1e6:.1f} / {res['nominal'][1] * 1e6:.1f}"]
    for name in list(TASKS)[1:]:
        r = res[name]
        ch = [r[j] / base[j] - 1.0 for j in range(2)]
        cells.append(f"{r[0] * 1e6:.1f} / {r[1] * 1e6:.1f} ({ch[0]:+.0%} / {ch[1]:+.0%})")
    return f"| {label} | " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agents", nargs="*", help="shipped agent names or model files (default: every shipped agent)")
    args = p.parse_args(argv)
    print("| policy | nominal rms_r / rms_phi [um] | " + " | ".join(f"{n} (change)" for n in list(TASKS)[1:]) + " |")
    print("|---|---|" + "---|" * (len(TASKS) - 1))
    print(line("SOSMC gamma=100", rms(AdaptiveSOSMC(gamma=100))), flush=True)
    from sosmc_gym.policies.agents import load_agent, shipped_agent_names

    for name in args.agents or shipped_agent_names():
        print(line(name, rms(load_agent(name))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
