"""PPO training throughput on the residual task, native batched path against SB3's DummyVecEnv path.

``python benchmarks/train_speed.py`` (about 3 minutes on one core) trains SB3 PPO on ``RTRobotResidual-v0``
(SOSMC gamma = 100 in the loop, the table's reward settings) in one process, twice per ``n_envs``:

- ``native``: one :class:`sosmc_gym.envs.residual_vec.RTRobotResidualVectorEnv` through the SB3 adapter
  (:func:`sosmc_gym.envs.sb3_vec.sb3_vec_env`), what ``sosmc-gym train`` does by default;
- ``dummy``: ``VecMonitor(DummyVecEnv)`` over scalar ``ResidualAction(RTRobotEnv)`` envs, what
  ``sosmc-gym train --vec dummy`` does (the path before issue 15).

Same hyperparameters for both: the table's PPO residual entry (``sosmc_gym.baselines.hyperparams``) except a
rollout of ``ROLLOUT`` samples (``n_steps = ROLLOUT / n_envs``), ``batch_size`` 512 and ``n_epochs`` 4 (the
issue's measurement), one torch thread, CPU, ``--timesteps`` steps after a short warm-up run (kernels compiled,
torch loaded). Throughput is steps per CPU second of this process during ``learn`` (``time.process_time``: on a
shared machine the wall time measures the other users' load; with one torch thread and no sub-process the two agree
on an idle one; the wall rate is printed too); each path's best ``n_envs`` among ``--n-envs`` is reported, and the
last line is ``train throughput: native N steps/s, dummy M steps/s, ratio R``. Before it, the envs alone are
timed at those ``n_envs`` (random actions, no policy): what PPO's own work per step (policy and update, the same on
both paths) costs follows, and with it the bound of the ratio (Amdahl).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

ROLLOUT = 4096  # samples per PPO rollout, for every n_envs


def _model_kwargs(n_envs: int) -> dict:
    import torch
    from sosmc_gym.baselines.hyperparams import get_hyperparams

    hp = get_hyperparams("ppo", "residual")["model"]
    pk = dict(hp.pop("policy_kwargs"))
    pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk["activation_fn"]]
    hp.update(n_steps=max(1, ROLLOUT // n_envs), batch_size=512, n_epochs=4)
    return {**hp, "policy_kwargs": pk}


def _venv(path: str, n_envs: int, seed: int):
    from sosmc_gym.baselines.hyperparams import TRAIN_ENV

    if path == "native":
        from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv
        from sosmc_gym.envs.sb3_vec import sb3_vec_env

        return sb3_vec_env(RTRobotResidualVectorEnv(n_envs, autoreset_mode="SameStep", **TRAIN_ENV), seed=seed)
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from sosmc_gym import RTRobotEnv
    from sosmc_gym.envs.wrappers import ResidualAction

    venv = VecMonitor(DummyVecEnv([lambda: ResidualAction(RTRobotEnv(**TRAIN_ENV)) for _ in range(n_envs)]))
    venv.seed(seed)
    return venv


def measure(path: str, n_envs: int, timesteps: int, seed: int = 0) -> tuple[float, float, float]:
    """``(steps per CPU second, steps per wall second, mean episode return of the last episodes)`` of one run."""
    from stable_baselines3 import PPO

    venv = _venv(path, n_envs, seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **_model_kwargs(n_envs))
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=timesteps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ret = float(np.mean([ep["r"] for ep in model.ep_info_buffer])) if model.ep_info_buffer else float("nan")
    venv.close()
    return model.num_timesteps / cpu, model.num_timesteps / wall, ret


def measure_env(path: str, n_envs: int, timesteps: int, seed: int = 0) -> float:
    """Steps per CPU second of the envs alone (random actions, no policy, no learning): the bound of ``measure``."""
    venv = _venv(path, n_envs, seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (max(1, timesteps // n_envs), n_envs, 2)).astype(np.float32)
    c0 = time.process_time()
    for a in actions:
        venv.step(a)
    cpu = time.process_time() - c0
    venv.close()
    return len(actions) * n_envs / cpu


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=32_768, help="training steps per measurement")
    p.add_argument("--n-envs", type=int, nargs="+", default=[8, 64, 256], help="numbers of envs to try")
    args = p.parse_args(argv)
    import stable_baselines3
    import torch
    from sosmc_gym.baselines.train import avoid_openmp_clash

    avoid_openmp_clash()  # as sosmc-gym train does: numba's omp layer slows torch down (see its docstring)
    torch.set_num_threads(1)
    print(f"python {platform.python_version()}, torch {torch.__version__}, SB3 {stable_baselines3.__version__}, "
          f"{platform.machine()}, {os.cpu_count()} CPUs (shared), 1 torch thread")  # fmt: skip
    print(f"PPO residual table hyperparameters, rollout {ROLLOUT} samples (n_steps = {ROLLOUT} / n_envs), "
          f"batch 512, 4 epochs, {args.timesteps} steps per run")  # fmt: skip
    for path in ("native", "dummy"):  # warm-up: compile the kernels, load torch's kernels
        measure(path, 8, ROLLOUT)
    best: dict[str, tuple[float, int]] = {}
    for n in args.n_envs:
        for path in ("native", "dummy"):
            sps, wall_sps, ret = measure(path, n, args.timesteps)
            print(f"{path:6s} n_envs={n:4d}: {sps:8.0f} steps/s CPU ({wall_sps:8.0f} wall; "
                  f"mean episode return {ret:.1f})", flush=True)  # fmt: skip
            if path not in best or sps > best[path][0]:
                best[path] = (sps, n)
    (nat, n_nat), (dum, n_dum) = best["native"], best["dummy"]
    print(f"best: native at n_envs={n_nat}, dummy at n_envs={n_dum}")
    env_nat, env_dum = measure_env("native", n_nat, args.timesteps), measure_env("dummy", n_dum, args.timesteps)
    # per sample: 1/throughput = env + policy + update; the update (and the policy) are the same on both paths
    rest = 1.0 / nat - 1.0 / env_nat
    print(f"envs alone (random actions): native {env_nat:.0f} steps/s, dummy {env_dum:.0f} steps/s, "
          f"ratio {env_nat / env_dum:.2f}; PPO's policy and update take {rest * 1e6:.1f} us per step on both "
          f"paths, so the training ratio cannot exceed {(1.0 / env_dum + rest) / rest:.2f}")  # fmt: skip
    print(f"train throughput: native {nat:.0f} steps/s, dummy {dum:.0f} steps/s, ratio {nat / dum:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
