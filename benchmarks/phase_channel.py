"""Through which channel does a quarter-turn start-phase shift reach a residual agent? Three counterfactuals.

``python benchmarks/phase_channel.py [AGENT ...]`` runs each residual agent (a shipped agent's name, default: all
shipped agents, or a model file of ``sosmc-gym train`` with its ``.json`` beside it) on the benchmark circle from
the start phase 0 and a quarter turn later (``path.phase = pi / 2``), env seed 0, and prints
rms_r / rms_phi [um] of both starts with the relative change (the quantity ``tests/test_phase_shift.py`` bounds),
four ways (SOSMC gamma = 100 first, as the reference: its estimate is not an input, and not adapting is gamma = 0):

- ``as trained``: the agent as it is, with the base controller's estimate at the episode's end (the
  ``theta_hat*_rel`` features of the last observation, relative to the nominal parameters) from both starts;
- ``estimate inputs held``: the three ``theta_hat*_rel`` features of the agent's observation replaced by 0 (the
  nominal estimate) before the network sees them; the base controller still adapts. If the agent used the
  estimate as a cue of which start it is in, this removes the change;
- ``base not adapting``: the base controller's adaptation gain ``gamma`` set to 0, so that its estimate stays at
  ``theta_hat0`` whatever the start; the agent's inputs are the true ones. If the change came from the base's
  estimate landing elsewhere after another start transient (a different closed loop), this removes it;
- ``started at the reference's velocity``: the agent as it is, but the robot starts at ``q_dot0 = q_dot_d(0)``
  (context features ``q_dot0.r``, ``q_dot0.phi``) instead of at rest, so that neither start has a velocity step
  (the robot at rest while the reference moves: at phase 0 in phi only, a quarter turn later in r as well). If
  the change came from the two starts' different velocity steps, this removes it.

The counterfactuals put the agent off its training distribution, so their absolute RMS is not a design's; only
which one removes the change is the finding.
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
from typing import Any

import numpy as np

from sosmc_gym import AdaptiveSOSMC, Context, evaluate
from sosmc_gym.envs.env import OBS_NAMES, RTRobotEnv
from sosmc_gym.envs.wrappers import THETA_SCALE, residual_obs_names

STARTS = (0.0, math.pi / 2)


class EstimateInputs:
    """A residual agent that records the ``theta_hat*_rel`` features of its last observation (the base
    controller's estimate relative to nominal, :attr:`last` [1]) and, with ``hold``, replaces them by 0 before the
    network sees them (the rest of the observation as is)."""

    def __init__(self, agent: Any, hold: bool) -> None:
        self.agent, self.hold = agent, hold
        names = residual_obs_names(agent.wrappers.get("observation", "full"))
        self.index = [i for i, n in enumerate(names) if n.startswith("theta_hat")]
        self.last = np.zeros(len(self.index))

    def wrap_env(self, env: Any) -> Any:
        return self.agent.wrap_env(env)

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:  # fmt: skip
        seen = np.array(obs, copy=True)
        self.last = seen[..., self.index] * THETA_SCALE  # the features are the relative deviation / THETA_SCALE
        if self.hold:
            seen[..., self.index] = 0.0
        return self.agent.predict(seen, state=state, episode_start=episode_start, deterministic=deterministic)


def base_not_adapting(agent: Any) -> Any:
    """The agent with its base controller's ``gamma`` set to 0."""
    metadata = copy.deepcopy(agent.metadata)
    metadata["wrappers"]["residual"].setdefault("base_kwargs", {})["gamma"] = 0.0
    return agent.copy_with(metadata)


def matched(ctx: Context) -> Context:
    """``ctx`` with the robot started at the reference's velocity (``q_dot0 = q_dot_d(0)``) instead of at rest."""
    obs, _ = RTRobotEnv(context=ctx).reset(seed=0)
    v = [float(obs[OBS_NAMES.index(n)]) for n in ("r_dot_d", "phi_dot_d")]
    return ctx.replace(**{"q_dot0.r": v[0], "q_dot0.phi": v[1]})


def run(policy: Any, started_matched: bool = False) -> tuple[str, list[np.ndarray]]:
    """rms at both starts [um] with the change (inf for a diverged episode), and the estimate the policy saw last
    at each start (an :class:`EstimateInputs`; else empty)."""
    res, ends = [], []
    for phase in STARTS:
        ctx = Context().replace(**{"path.phase": phase})
        r = evaluate(policy, context=matched(ctx) if started_matched else ctx, seed=0)
        res.append((math.inf, math.inf) if r.diverged else (r.rms_r, r.rms_phi))
        if isinstance(policy, EstimateInputs):
            ends.append(policy.last)
    (a_r, a_p), (b_r, b_p) = res
    return (f"{a_r * 1e6:.1f} / {a_p * 1e6:.1f} -> {b_r * 1e6:.1f} / {b_p * 1e6:.1f} "
            f"({b_r / a_r - 1:+.0%} / {b_p / a_p - 1:+.0%})"), ends  # fmt: skip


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
    print("| policy | as trained: start 0 -> pi/2 [um] (change) | base estimate at the end, rel. to nominal: start 0 "
          "-> pi/2 | estimate inputs held | base not adapting | started at the reference's velocity |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    sosmc = [run(AdaptiveSOSMC(gamma=100))[0], "-", "-", run(AdaptiveSOSMC(gamma=0))[0],
             run(AdaptiveSOSMC(gamma=100), started_matched=True)[0]]  # fmt: skip
    print("| SOSMC gamma=100 | " + " | ".join(sosmc) + " |", flush=True)
    for name, agent in zip(names, agents, strict=True):
        if not agent.is_residual:
            continue
        trained, ends = run(EstimateInputs(agent, hold=False))
        estimate = " -> ".join("[" + ", ".join(f"{v:+.0%}" for v in e) + "]" for e in ends)
        cells = [trained, estimate, run(EstimateInputs(agent, hold=True))[0], run(base_not_adapting(agent))[0],
                 run(agent, started_matched=True)[0]]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
