"""How often does a residual agent push against its bound? ``python benchmarks/residual_saturation.py [AGENT ...]``.

Runs each residual agent (a shipped agent's name, default: every shipped residual agent, or a model file of
``sosmc-gym train`` with its ``.json`` beside it) on the nominal task (env seed 0, deterministic actions) and on
the same circle started at ``--phases`` other start phases, and prints per agent its residual bound
(``--scale``, [N, N m]) and, over the metric window (the last revolution), the fraction of samples at which
each action component is at its bound (``|a| >= 0.99``) and the mean ``|a|``. An agent that sits at its bound
for a good part of the window wants more authority than the bound gives it (docs/rl.md#turning).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from sosmc_gym import Context, RTRobotEnv

#: ``|a|`` at or above this counts as at the bound.
AT_BOUND = 0.99


def window_actions(agent, ctx: Context) -> np.ndarray:
    """The agent's deterministic actions over the metric window of one episode on ``ctx``, shape (n, 2)."""
    env = agent.wrap_env(RTRobotEnv(context=ctx))
    obs, _ = env.reset(seed=0)
    acts = []
    while True:
        a, _ = agent.predict(obs, deterministic=True)
        acts.append(np.clip(np.asarray(a, dtype=np.float64).reshape(2), -1.0, 1.0))
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    return np.array(acts)[-ctx.window_steps :]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agents", nargs="*", help="shipped agent names or model files (default: every shipped agent)")
    p.add_argument("--phases", type=int, choices=range(1, 17), default=4, metavar="N",
                   help="start phases k 2 pi / N, k = 0 .. N-1 (1: the nominal task only; default 4)")  # fmt: skip
    args = p.parse_args(argv)
    from sosmc_gym.policies.agents import load_agent, shipped_agent_names

    print(f"| agent | scale [N, N m] | at bound a_r / a_phi (phases 0 .. {args.phases - 1} of {args.phases}) "
          "| mean abs a_r / a_phi |")  # fmt: skip
    print("|---|---|---|---|")
    for name in args.agents or shipped_agent_names():
        agent = load_agent(name)
        if not agent.is_residual:
            continue
        scale = agent.wrappers["residual"]["scale"]
        at, mean = [], []
        for k in range(args.phases):
            ctx = Context().replace(**{"path.phase": 2.0 * math.pi * k / args.phases})
            a = np.abs(window_actions(agent, ctx))
            at.append(f"{(a[:, 0] >= AT_BOUND).mean():.0%} / {(a[:, 1] >= AT_BOUND).mean():.0%}")
            mean.append(a.mean(axis=0))
        m = np.mean(mean, axis=0)
        print(f"| {name} | {scale[0]:g}, {scale[1]:g} | {', '.join(at)} | {m[0]:.2f} / {m[1]:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
