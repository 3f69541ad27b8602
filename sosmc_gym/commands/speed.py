"""``sosmc-gym speed``: env steps per second, measured in the same run as Gymnasium's own envs.

Scalar (default): ``gym.make("RTRobot-v0")`` against ``Pendulum-v1``, both driven by random
actions. ``--vector``: the native batched env (``gym.make_vec(..., vectorization_mode=
"vector_entry_point")``) at several ``N`` with random actions and with the batched SOSMC in
the loop, next to Gymnasium's batched ``CartPole-v1`` and a ``SyncVectorEnv`` over our scalar
env at the same ``N``, plus the peak memory of the largest batch and the mean right-hand-side
evaluations and Runge-Kutta steps per env-step with random actions and with the batched SOSMC.
"""

from __future__ import annotations

import argparse
import gc
import json
import resource
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.table import Table

from ..argtypes import float_range, int_range
from ..tables import PrintedTable, output_width

#: The clock of every measurement: CPU time of this process, so that the figures are per core
#: and do not depend on what else runs on the machine (everything timed here is single-threaded).
_clock = time.process_time


def steps_per_second(env: gym.Env, n_steps: int, seed: int = 0) -> float:
    """Steps per second of ``env`` driven by random actions (resets included, not timed apart)."""
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(256)]
    env.reset(seed=seed)
    for i in range(200):  # warm-up (compilation, caches)
        _, _, te, tr, _ = env.step(actions[i % 256])
        if te or tr:
            env.reset()
    t0 = _clock()
    for i in range(n_steps):
        _, _, te, tr, _ = env.step(actions[i % 256])
        if te or tr:
            env.reset()
    return n_steps / (_clock() - t0)


# ---------------------------------------------------------------------------
# batched measurements
def _random_policy(env: Any, seed: int) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    env.action_space.seed(seed)
    bank = [env.action_space.sample() for _ in range(16)]  # pre-drawn: the env is timed, not the RNG
    count = [0]

    def act(obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        count[0] += 1
        return bank[count[0] % 16]

    return act


def _sosmc_policy(env: Any, seed: int) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    from ..controllers import AdaptiveSOSMC

    ctrl = AdaptiveSOSMC(gamma=100.0)
    ctrl.bind_env(env)

    def act(obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        return ctrl.predict(obs, episode_start=start)[0]

    return act


Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def vector_steps_per_second(
    env: Any,
    policy: Callable[[Any, int], Policy],
    seconds: float,
    seed: int = 0,
    clock: Callable[[], float] | None = None,
) -> float:
    """Env-steps per second (``num_envs`` x batched steps per second) of a Gymnasium vector env.

    The env autoresets by itself; the policy's time is included (it is part of the loop).
    Runs a short warm-up, then at least ``seconds`` of batched steps, timed by ``clock``
    (default: this process's CPU time).
    """
    clock = _clock if clock is None else clock
    act = policy(env, seed)
    obs, _ = env.reset(seed=seed)
    start = np.ones(env.num_envs, dtype=bool)
    for _ in range(5):
        obs, _, te, tr, _ = env.step(act(obs, start))
        start = te | tr
    n = 0
    t0 = clock()
    while True:
        for _ in range(4):
            obs, _, te, tr, _ = env.step(act(obs, start))
            start = te | tr
        n += 4
        dt = clock() - t0
        if dt >= seconds:
            return n * env.num_envs / dt


def peak_memory_mib(make: Callable[[], Any], n_steps: int = 20) -> float:
    """Peak traced memory [MiB] of building ``make()``, resetting it and stepping it ``n_steps`` times."""
    gc.collect()
    tracemalloc.start()
    env = make()
    env.reset(seed=0)
    act = _random_policy(env, 0)
    start = np.ones(env.num_envs, dtype=bool)
    obs = None
    for _ in range(n_steps):
        obs, *_ = env.step(act(obs, start))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    env.close()
    return peak / 2**20


#: Rows of the ``--vector`` count of right-hand-side evaluations (each runs one episode horizon, seed 0).
EVAL_COUNT_N_ENVS = 64


def rhs_evals_per_env_step(env: Any, policy: Callable[[Any, int], Policy], seed: int = 0) -> tuple[float, float]:
    """Mean right-hand-side evaluations and Runge-Kutta steps per env-step over one episode horizon.

    Steps the native vector env ``env`` ``env.n_steps`` times from ``reset(seed=seed)`` with
    ``policy`` (as :func:`vector_steps_per_second` does, untimed) and averages the info's
    ``n_rhs_evals`` over the rows that integrated a sample (a row being autoreset integrates
    nothing and is left out). Each sample costs one evaluation at its start (the held command
    changed, so FSAL does not carry over) and three per trial step of the Bogacki-Shampine pair,
    accepted or rejected: the Runge-Kutta steps of an env-step are ``(n_rhs_evals - 1) / 3``.
    The count depends on the seed only, not on the machine.

    Returns
    -------
    evals : float
        Mean right-hand-side evaluations per env-step.
    rk_steps : float
        Mean Runge-Kutta trial steps (accepted and rejected) per env-step.
    """
    act = policy(env, seed)
    obs, _ = env.reset(seed=seed)
    start = np.ones(env.num_envs, dtype=bool)
    resetting = np.zeros(env.num_envs, dtype=bool)  # NEXT_STEP autoreset: rows done last step reset now
    total, rows = 0, 0
    for _ in range(env.n_steps):
        obs, _, te, tr, info = env.step(act(obs, start))
        stepped = ~resetting
        total += int(info["n_rhs_evals"][stepped].sum())
        rows += int(stepped.sum())
        start = resetting = te | tr
    evals = total / rows
    return evals, (evals - 1.0) / 3.0


#: Largest batch of ``--n-envs`` and ``--sync-max-n`` (a few kB per row).
MAX_N_ENVS = 2**18


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int_range(1, 10**8), default=50_000, help="scalar: steps per measurement")
    p.add_argument("--repeats", type=int_range(1, 100), default=3, help="measurements per env (the best is kept)")
    p.add_argument("--vector", action="store_true", help="measure the batched envs instead of the scalar ones")
    p.add_argument("--n-envs", type=int_range(1, MAX_N_ENVS), nargs="+", default=[1, 64, 1024, 16384], metavar="N",
                   help="--vector: batch sizes")
    p.add_argument("--seconds", type=float_range(0.0, 600.0, lo_open=True, unit="s"), default=0.5,
                   help="--vector: minimum time per measurement [s]")
    p.add_argument("--threads", type=int_range(0, 256), default=0, metavar="T",
                   help="--vector: also time the native env integrating on T numba threads (wall clock; 0: skip)")
    p.add_argument("--sync-max-n", type=int_range(0, MAX_N_ENVS), default=1024,
                   help="--vector: largest N for SyncVectorEnv over the scalar env (it builds N Python envs)")
    p.add_argument("--json", action="store_true",
                   help="also print the measurements as one JSON object (the last line of the output)")


def run(args: argparse.Namespace) -> int:
    # (the ids are registered: importing this module ran sosmc_gym/__init__)
    if args.vector:
        return run_vector(args)
    envs = {"RTRobot-v0": gym.make("RTRobot-v0"), "Pendulum-v1": gym.make("Pendulum-v1")}
    best = dict.fromkeys(envs, 0.0)
    for _ in range(args.repeats):  # interleaved, so both see the same machine load
        for name, env in envs.items():
            best[name] = max(best[name], steps_per_second(env, args.steps))
    ratio = best["RTRobot-v0"] / best["Pendulum-v1"]
    table = Table(title=f"Scalar env speed (random actions, gym.make wrappers included; per CPU second; "
                        f"best of {args.repeats} x {args.steps} steps)")  # fmt: skip
    table.add_column("env")
    table.add_column("steps/s", justify="right")
    table.add_column("us/step", justify="right")
    for name, sps in best.items():
        table.add_row(name, f"{sps:,.0f}", f"{1e6 / sps:.2f}")
    console = Console()
    console.print(table)
    console.print(f"ratio RTRobot-v0 / Pendulum-v1 = [bold]{ratio:.2f}[/bold] (goal >= 1.5)")
    if getattr(args, "json", False):
        print(json.dumps({"mode": "scalar", "steps": args.steps, "repeats": args.repeats,
                          "steps_per_s": best, "ratio": ratio}))  # fmt: skip
    return 0


def run_vector(args: argparse.Namespace) -> int:
    """The ``--vector`` table: env-steps per second of each batched setup at each N, with ratios."""
    for n in args.n_envs:
        if n < 1:
            raise ValueError(f"--n-envs must be >= 1, got {n}")
    if args.seconds <= 0:
        raise ValueError(f"--seconds must be > 0, got {args.seconds}")

    def native(n: int) -> Any:
        return gym.make_vec("RTRobot-v0", num_envs=n, vectorization_mode="vector_entry_point")

    def cartpole(n: int) -> Any:
        return gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")

    def sync(n: int) -> Any:
        return gym.make_vec("RTRobot-v0", num_envs=n, vectorization_mode="sync")

    setups = [
        ("RTRobot native, random", native, _random_policy),
        ("RTRobot native + batched SOSMC", native, _sosmc_policy),
        ("CartPole-v1 native, random", cartpole, _random_policy),
        ("RTRobot SyncVectorEnv, random", sync, _random_policy),
    ]
    if args.threads < 0:
        raise ValueError(f"--threads must be >= 0, got {args.threads}")
    if args.threads > 1:
        name_t = f"RTRobot native, random, {args.threads} threads (wall clock)"

        def native_threads(n: int) -> Any:
            return gym.make_vec(
                "RTRobot-v0", num_envs=n, vectorization_mode="vector_entry_point", num_threads=args.threads
            )

        setups.insert(1, (name_t, native_threads, _random_policy))
    results: dict[tuple[str, int], float | None] = {}
    for n in args.n_envs:
        built = {}
        for name, make, _ in setups:
            if make is sync and n > args.sync_max_n:
                continue
            built[name] = make(n)
        best = dict.fromkeys(built, 0.0)
        for _ in range(args.repeats):  # interleaved, so all see the same machine load
            for name, _, policy in setups:
                if name in built:
                    clock = time.perf_counter if "wall clock" in name else _clock
                    sps = vector_steps_per_second(built[name], policy, args.seconds, clock=clock)
                    best[name] = max(best[name], sps)
        for name, *_ in setups:
            results[(name, n)] = best.get(name)
        for env in built.values():
            env.close()
        del built
        gc.collect()

    title = (f"Batched env speed: env-steps per CPU second (one process, one core; "
             f"best of {args.repeats} x >= {args.seconds:g} s)")  # fmt: skip
    rows = [[name, *(_fmt(results[(name, n)]) for n in args.n_envs)] for name, *_ in setups]
    ours = "RTRobot native, random"
    others = ("CartPole-v1 native, random", "RTRobot SyncVectorEnv, random")
    ratios: dict[tuple[str, int], float | None] = {}
    for other in others:
        cells = []
        for n in args.n_envs:
            a, b = results[(ours, n)], results[(other, n)]
            ratios[(other, n)] = a / b if a and b else None
            cells.append("-" if ratios[(other, n)] is None else f"{ratios[(other, n)]:.2f}")
        rows.append([f"ratio native / {other.split(',')[0]}", *cells])
    console = Console(width=output_width())  # COLUMNS, the terminal's, or the full table's
    PrintedTable(["setup", *(f"N={n}" for n in args.n_envs)], rows, title=title, key=(0,)).print(console)
    n_max = max(args.n_envs)
    mem = peak_memory_mib(lambda: native(n_max))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    console.print(
        f"peak traced memory of the native env at N={n_max} (build, reset, 20 steps): [bold]{mem:.1f} MiB[/bold]"
        f" (goal < 1024 MiB); process max RSS {rss:.0f} MiB"
    )
    counts = {}
    for label, policy in (("random", _random_policy), ("batched SOSMC", _sosmc_policy)):
        env = native(EVAL_COUNT_N_ENVS)
        counts[label] = rhs_evals_per_env_step(env, policy)
        env.close()
    console.print(
        f"right-hand-side evaluations (Runge-Kutta steps) per env-step, mean over {EVAL_COUNT_N_ENVS} rows x one "
        f"{env.n_steps}-step episode, seed 0: "
        + ", ".join(f"{label} [bold]{ev:.1f}[/bold] ({rk:.1f})" for label, (ev, rk) in counts.items())
    )
    if getattr(args, "json", False):
        print(json.dumps({
            "mode": "vector", "n_envs": list(args.n_envs), "seconds": args.seconds, "repeats": args.repeats,
            "steps_per_s": {name: {str(n): results[(name, n)] for n in args.n_envs} for name, *_ in setups},
            "ratios": {f"native / {other.split(',')[0]}": {str(n): ratios[(other, n)] for n in args.n_envs}
                       for other in others},
            "peak_traced_mib": mem, "n_max": n_max,
            "rhs_evals_per_env_step": {label: ev for label, (ev, _) in counts.items()},
            "rk_steps_per_env_step": {label: rk for label, (_, rk) in counts.items()},
        }))  # fmt: skip
    return 0


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v / 1e6:.2f} M" if v >= 1e6 else f"{v / 1e3:.0f} k"
