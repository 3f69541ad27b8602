"""``sosmc-gym speed``: env steps per second against Gymnasium's Pendulum-v1, measured in the same run."""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
from rich.console import Console
from rich.table import Table


def steps_per_second(env: gym.Env, n_steps: int, seed: int = 0) -> float:
    """Steps per second of ``env`` driven by random actions (resets included, not timed apart)."""
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(256)]
    env.reset(seed=seed)
    for i in range(200):  # warm-up (compilation, caches)
        _, _, te, tr, _ = env.step(actions[i % 256])
        if te or tr:
            env.reset()
    t0 = time.perf_counter()
    for i in range(n_steps):
        _, _, te, tr, _ = env.step(actions[i % 256])
        if te or tr:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, default=50_000, help="steps per measurement")
    p.add_argument("--repeats", type=int, default=3, help="measurements per env (the best is kept)")


def run(args: argparse.Namespace) -> int:
    import sosmc_gym  # noqa: F401  (registers the ids)

    envs = {"RTRobot-v0": gym.make("RTRobot-v0"), "Pendulum-v1": gym.make("Pendulum-v1")}
    best = {name: 0.0 for name in envs}
    for _ in range(args.repeats):  # interleaved, so both see the same machine load
        for name, env in envs.items():
            best[name] = max(best[name], steps_per_second(env, args.steps))
    ratio = best["RTRobot-v0"] / best["Pendulum-v1"]
    table = Table(title="Scalar env speed (random actions, gym.make wrappers included)")
    table.add_column("env")
    table.add_column("steps/s", justify="right")
    table.add_column("us/step", justify="right")
    for name, sps in best.items():
        table.add_row(name, f"{sps:,.0f}", f"{1e6 / sps:.2f}")
    Console().print(table)
    Console().print(f"ratio RTRobot-v0 / Pendulum-v1 = [bold]{ratio:.2f}[/bold] (goal >= 1.5)")
    return 0
