"""SB3 against sbx (Stable-Baselines3 in JAX) on the native residual env, PPO and SAC, in one run.

sbx is not a dependency: run this in a venv of its own, e.g.::

    python3 -m venv /tmp/sbxvenv && . /tmp/sbxvenv/bin/activate && pip install torch==2.13.0 \\
        && pip install -e ".[rl]" sbx-rl && python benchmarks/sbx_speed.py

PPO: ``benchmarks/train_speed.py``'s setting (the table's PPO residual entry with a rollout of 4096 samples,
batch 512, 4 epochs) on the native batched residual env at 256 and 64 rows, and SB3's DummyVecEnv path at 256.
SAC: batch 256, one gradient step per env step (``gradient_steps = n_envs``), 16 rows, 8192 steps after a warm-up.
One torch thread and one XLA thread; steps per CPU second of the process (and per wall second).
The last line is ``sbx against SB3: PPO R1x, SAC R2x`` (native env, CPU time).
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import train_speed as ts  # this folder's PPO setting


def ppo(lib: str, path: str, n: int, steps: int = 32_768) -> tuple[float, float]:
    import sbx
    import stable_baselines3

    kw = ts._model_kwargs(n)
    if lib == "sbx":
        import flax.linen as nn

        kw["policy_kwargs"] = {**kw["policy_kwargs"], "activation_fn": nn.tanh}
    cls = sbx.PPO if lib == "sbx" else stable_baselines3.PPO
    model = cls("MlpPolicy", ts._venv(path, n, 0), seed=0, device="cpu", **kw)
    model.learn(4096)  # warm-up: compilation
    c0, t0 = time.process_time(), time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.process_time() - c0), steps / (time.perf_counter() - t0)


def sac(lib: str, path: str, n: int, steps: int = 8192) -> tuple[float, float]:
    import sbx
    import stable_baselines3

    kw = {"batch_size": 256, "buffer_size": 100_000, "gamma": 0.98, "learning_rate": 3e-4, "learning_starts": 1024,
          "tau": 0.005, "train_freq": 1, "gradient_steps": n, "policy_kwargs": {"net_arch": [64, 64]}}  # fmt: skip
    cls = sbx.SAC if lib == "sbx" else stable_baselines3.SAC
    model = cls("MlpPolicy", ts._venv(path, n, 0), seed=0, device="cpu", **kw)
    model.learn(2048)
    c0, t0 = time.process_time(), time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.process_time() - c0), steps / (time.perf_counter() - t0)


def main() -> int:
    import jax
    import sbx
    import torch
    from sosmc_gym.baselines.train import avoid_openmp_clash

    avoid_openmp_clash()
    torch.set_num_threads(1)
    print(f"sbx {sbx.__version__}, jax {jax.__version__}, torch {torch.__version__}, 1 torch / 1 XLA thread")
    got = {}
    for algo, fn, cases in (("PPO", ppo, (("native", 256), ("dummy", 256), ("native", 64))),
                            ("SAC", sac, (("native", 16), ("dummy", 16)))):  # fmt: skip
        for lib in ("sb3", "sbx"):
            for path, n in cases:
                cpu, wall = fn(lib, path, n)
                got[(algo, lib, path, n)] = cpu
                print(f"{algo} {lib:3s} {path:6s} n_envs={n:3d}: {cpu:8.0f} steps/s CPU ({wall:8.0f} wall)", flush=True)
    r_ppo = got[("PPO", "sbx", "native", 256)] / got[("PPO", "sb3", "native", 256)]
    r_sac = got[("SAC", "sbx", "native", 16)] / got[("SAC", "sb3", "native", 16)]
    print(f"sbx against SB3: PPO {r_ppo:.2f}x, SAC {r_sac:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
