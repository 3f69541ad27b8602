"""Wall time until the nominal residual PPO agent reaches the goal, two training commands side by side.

``python benchmarks/time_to_target.py`` runs ``sosmc-gym train --algo ppo --residual sosmc`` once per
(command, seed), one after the other in this machine's conditions, and stops each run at its first
evaluation (every ``--eval-freq`` steps, the nominal benchmark metric, deterministic policy, what
``train`` prints as ``[eval] t=...``) at which the agent is at least 90 % below SOSMC gamma = 100 in both
DOF (``rms_r <= 0.1 rms_r(SOSMC)`` and ``rms_phi <= 0.1 rms_phi(SOSMC)``, SOSMC evaluated here on the nominal
scenario as ``train``'s evaluation does). The time to target is the wall time from the start of the ``train`` process
(interpreter start, kernel loading and evaluations included, the same for both commands) to the moment that
evaluation's line arrived. A run that does not reach the goal within ``--timesteps`` counts as not reached
(the comparison then uses ``--timesteps``' wall time as a lower bound and says so).

The commands (``--commands``, default both):

- ``dummy``: ``--vec dummy``, the path the shipped agent was trained on (8 scalar envs in SB3's
  ``DummyVecEnv``, rollouts of 8 x 400, the table's PPO entry);
- ``native``: the default ``sosmc-gym train`` (the batched residual env through the SB3 adapter, with the
  table's native settings, see ``sosmc_gym.baselines.hyperparams``).

The last line is ``time to target: native N s, dummy M s (medians over seeds), ratio R`` with ``R = M / N``;
the goal of issue 15 is ``R >= 3``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

EVAL_LINE = re.compile(r"^\[eval\] t=(\d+): nominal rms_r=(\S+) rms_phi=(\S+) diverged=(\w+)")

COMMANDS = {
    "dummy": ["--vec", "dummy"],
    "native": [],
}


def sosmc_nominal() -> tuple[float, float]:
    """``(rms_r, rms_phi)`` [m] of SOSMC gamma = 100 on the nominal scenario, as ``train``'s evaluation has it."""
    from sosmc_gym import AdaptiveSOSMC, evaluate
    from sosmc_gym.bench.scenarios import SCENARIOS, expand

    (sc,) = expand(SCENARIOS["nominal"])
    res = evaluate(AdaptiveSOSMC(gamma=100.0, alpha=sc.alpha), sc.make_env(), seed=sc.seed)
    return float(res.rms_r), float(res.rms_phi)


def run(command: str, seed: int, timesteps: int, eval_freq: int, goal: tuple[float, float]) -> dict:
    """One training run, stopped at the goal; its time to target [s] (None if not reached) and its evaluations."""
    out = tempfile.mkdtemp(prefix=f"ttt-{command}-s{seed}-")
    argv = [sys.executable, "-m", "sosmc_gym.cli", "train", "--algo", "ppo", "--residual", "sosmc",
            "--timesteps", str(timesteps), "--seed", str(seed), "--eval-freq", str(eval_freq),
            "--checkpoint-freq", str(10 * timesteps), "--out", os.path.join(out, "run"), "--no-progress",
            *COMMANDS[command]]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    evals, reached = [], None
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            m = EVAL_LINE.match(line)
            if not m:
                continue
            t = time.perf_counter() - t0
            steps, r, phi, div = int(m[1]), float(m[2]), float(m[3]), m[4] == "True"
            evals.append({"timesteps": steps, "wall_s": round(t, 2), "rms_r": r, "rms_phi": phi, "diverged": div})
            if not div and r <= 0.1 * goal[0] and phi <= 0.1 * goal[1]:
                reached = evals[-1]
                break
    finally:
        proc.kill()
        proc.wait()
    end = time.perf_counter() - t0
    return {"command": command, "seed": seed, "argv": argv[1:], "reached": reached is not None,
            "time_to_target_s": reached["wall_s"] if reached else None,
            "steps_to_target": reached["timesteps"] if reached else None, "wall_s": round(end, 2),
            "evaluations": evals}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--commands", nargs="+", choices=sorted(COMMANDS), default=["native", "dummy"])
    p.add_argument("--timesteps", type=int, default=3_000_000, help="cap of each run")
    p.add_argument("--eval-freq", type=int, default=100_000)
    p.add_argument("--json", default=None, help="write every run (evaluations included) to this JSON file")
    args = p.parse_args(argv)
    goal = sosmc_nominal()
    print(f"goal: rms_r <= {0.1 * goal[0]:.3g} m and rms_phi <= {0.1 * goal[1]:.3g} m "
          f"(90 % below SOSMC gamma=100: {goal[0]:.3g} / {goal[1]:.3g} m); cap {args.timesteps} steps, "
          f"evaluation every {args.eval_freq} steps", flush=True)  # fmt: skip
    runs = []
    for seed in args.seeds:  # interleaved, so that a change of the machine's load hits both commands
        for command in args.commands:
            r = run(command, seed, args.timesteps, args.eval_freq, goal)
            runs.append(r)
            got = (f"{r['time_to_target_s']:.0f} s at {r['steps_to_target']} steps" if r["reached"]
                   else f"not reached in {r['wall_s']:.0f} s ({args.timesteps} steps)")  # fmt: skip
            print(f"{command:6s} seed {seed}: {got}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"goal": goal, "runs": runs}, f, indent=1)
    med = {}
    for command in args.commands:
        times = [r["time_to_target_s"] if r["reached"] else r["wall_s"] for r in runs if r["command"] == command]
        missed = sum(not r["reached"] for r in runs if r["command"] == command)
        med[command] = statistics.median(times)
        if missed:
            print(f"{command}: {missed} of {len(times)} seeds did not reach the goal (their cap's time counted)")
    if {"native", "dummy"} <= set(med):
        print(f"time to target: native {med['native']:.0f} s, dummy {med['dummy']:.0f} s (medians over seeds), "
              f"ratio {med['dummy'] / med['native']:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
