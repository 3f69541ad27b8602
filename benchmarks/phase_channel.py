"""Through which channel does a quarter-turn start-phase shift reach a residual agent? Two counterfactuals.

``python benchmarks/phase_channel.py [AGENT ...]`` runs each residual agent (a shipped agent's name, default: all
shipped agents, or a model file of ``sosmc-gym train`` with its ``.json`` beside it) on the benchmark circle from
the start phase 0 and a quarter turn later (``path.phase = pi / 2``), env seed 0, three ways, and prints
rms_r / rms_phi [um] of both starts with the relative change (the quantity ``tests/test_phase_shift.py`` bounds):

- ``as trained``: the agent as it is;
- ``estimate inputs held``: the three ``theta_hat*_rel`` features of the agent's observation replaced by 0 (the
  nominal estimate) before the network sees them; the base controller still adapts. If the agent used the
  estimate as a cue of which start it is in, this removes the change;
- ``base not adapting``: the base controller's adaptation gain ``gamma`` set to 0, so that its estimate stays at
  ``theta_hat0`` whatever the start; the agent's inputs are the true ones. If the change came from the base's
  estimate landing elsewhere after another start transient (a different closed loop), this removes it.

Both counterfactuals put the agent off its training distribution, so their absolute RMS is not a design's; only
which one removes the change is the finding.
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
from typing import Any

import numpy as np

from sosmc_gym import Context, evaluate
from sosmc_gym.envs.wrappers import INVARIANT_OBS_NAMES, RESIDUAL_OBS_NAMES

STARTS = (0.0, math.pi / 2)


class EstimateInputsHeld:
    """A residual agent whose ``theta_hat*_rel`` observation features read 0 (the rest as is)."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        names = RESIDUAL_OBS_NAMES if agent.wrappers.get("observation", "full") == "full" else INVARIANT_OBS_NAMES
        self.index = [i for i, n in enumerate(names) if n.startswith("theta_hat")]

    def wrap_env(self, env: Any) -> Any:
        return self.agent.wrap_env(env)

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:  # fmt: skip
        held = np.array(obs, copy=True)
        held[..., self.index] = 0.0
        return self.agent.predict(held, state=state, episode_start=episode_start, deterministic=deterministic)


def base_not_adapting(agent: Any) -> Any:
    """The agent with its base controller's ``gamma`` set to 0."""
    metadata = copy.deepcopy(agent.metadata)
    metadata["wrappers"]["residual"].setdefault("base_kwargs", {})["gamma"] = 0.0
    return agent.copy_with(metadata)


def cell(policy: Any) -> str:
    """rms at both starts [um] and the change (inf for a diverged episode)."""
    res = []
    for phase in STARTS:
        r = evaluate(policy, context=Context().replace(**{"path.phase": phase}), seed=0)
        res.append((math.inf, math.inf) if r.diverged else (r.rms_r, r.rms_phi))
    (a_r, a_p), (b_r, b_p) = res
    return (f"{a_r * 1e6:.1f} / {a_p * 1e6:.1f} -> {b_r * 1e6:.1f} / {b_p * 1e6:.1f} "
            f"({b_r / a_r - 1:+.0%} / {b_p / a_p - 1:+.0%})")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agents", nargs="*", help="residual agents: shipped names or model files (default: every shipped "
                                             "residual agent)")  # fmt: skip
    args = p.parse_args(argv)
    from sosmc_gym.policies.agents import load_agent, shipped_agent_names

    names = args.agents or shipped_agent_names()
    agents = [load_agent(n) for n in names]
    if args.agents and any(not a.is_residual for a in agents):
        p.error("every agent must be a residual agent (a direct agent has no base controller)")
    print("| policy | as trained: start 0 -> pi/2 [um] (change) | estimate inputs held | base not adapting |")
    print("|---|---|---|---|")
    for name, agent in zip(names, agents, strict=True):
        if not agent.is_residual:
            continue
        cells = [cell(agent), cell(EstimateInputsHeld(agent)), cell(base_not_adapting(agent))]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
