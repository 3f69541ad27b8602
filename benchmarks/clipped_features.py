"""Which observation features does a residual agent see clipped? The fraction of samples at the clip, per feature.

``python benchmarks/clipped_features.py [--draws N] [AGENT ...]`` runs each residual agent (a shipped agent's name,
default: all shipped residual agents, or a model file of ``sosmc-gym train`` with its ``.json`` beside it) on the
first N draws of suite 2.0's validation set (default 16; each draw's own env seed) and prints, per feature of its
observation (memory excluded) that is clipped in more than 1 % of the samples, the fraction of samples where the
feature sits at ``+-OBS_CLIP`` (:data:`sosmc_gym.envs.wrappers.OBS_CLIP`): there the agent does not see the
feature's value, only its sign. The validation set is the one an agent may be selected on, so measuring it
touches no test set.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from sosmc_gym.argtypes import int_range
from sosmc_gym.bench.suite2 import get_set
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.envs.wrappers import OBS_CLIP, residual_obs_names

DRAWS = int_range(1, 64)


def clipped_fractions(agent: Any, n_draws: int) -> dict[str, float]:
    """Feature name -> fraction of the samples (every observation of ``n_draws`` validation episodes) at the clip."""
    names = residual_obs_names(agent.wrappers.get("observation", "full"))
    rows = []
    for draw in get_set("validation").draws[:n_draws]:
        env = agent.wrap_env(RTRobotEnv(context=draw.context))
        obs, _ = env.reset(seed=draw.seed)
        start, done = True, False
        while not done:
            rows.append(np.abs(obs[: len(names)]) >= OBS_CLIP)
            action, _ = agent.predict(obs, episode_start=np.array([start]), deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            start, done = False, terminated or truncated
    frac = np.mean(rows, axis=0)
    return {n: float(f) for n, f in zip(names, frac, strict=True)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agents", nargs="*", help="residual agents: shipped names or model files (default: every shipped "
                                             "residual agent)")  # fmt: skip
    p.add_argument("--draws", type=DRAWS, default=16, help=f"validation draws ({DRAWS.describe()})")
    args = p.parse_args(argv)
    from sosmc_gym.policies.agents import load_agent, shipped_agent_names

    names = args.agents or shipped_agent_names()
    print(f"| policy | features at the clip (+-{OBS_CLIP:g}) in more than 1 % of the samples, {args.draws} "
          "validation draws |")  # fmt: skip
    print("|---|---|")
    for name in names:
        agent = load_agent(name)
        if not agent.is_residual:
            if args.agents:
                p.error(f"{name} is not a residual agent")
            continue
        frac = clipped_fractions(agent, args.draws)
        cells = ", ".join(f"{n} {f:.0%}" for n, f in frac.items() if f > 0.01)
        print(f"| {name} | {cells or 'none'} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
