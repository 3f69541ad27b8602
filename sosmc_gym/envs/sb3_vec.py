"""Stable-Baselines3 ``VecEnv`` over the native batched env (SB3 is an optional dependency).

SB3 does not accept Gymnasium's ``VectorEnv``: it wants its own
:class:`stable_baselines3.common.vec_env.VecEnv` interface, with the autoreset within the
step that ended an episode, ``dones = terminated | truncated``, and per-env info dicts
holding ``"terminal_observation"`` and ``"TimeLimit.truncated"``. :func:`make_sb3_vec_env`
builds that on :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` in ``SameStep`` mode, so
``N`` training environments are one compiled kernel call per step; :func:`make_sb3_residual_vec_env`
does the same for the residual task (:class:`~sosmc_gym.envs.residual_vec.RTRobotResidualVectorEnv`) and
:func:`sb3_vec_env` for any of the batched envs:

>>> from stable_baselines3 import PPO                    # doctest: +SKIP
>>> from sosmc_gym.envs.sb3_vec import make_sb3_residual_vec_env
>>> venv = make_sb3_residual_vec_env(64, seed=0)         # doctest: +SKIP
>>> PPO("MlpPolicy", venv).learn(10_000)                 # doctest: +SKIP

The adapter reports finished episodes as :class:`~stable_baselines3.common.vec_env.VecMonitor` does
(``infos[i]["episode"] = {"r": return, "l": length, "t": seconds since the start}``), so SB3 logs
``rollout/ep_rew_mean`` without a ``VecMonitor`` (``monitor=False`` turns it off, e.g. to wrap one yourself).

Staggered starts (``stagger=True``, the default): every row of a batched env starts its episode at the same
time, so without care all ``N`` rows stay in phase forever, and a PPO rollout of ``N x k`` samples holds the
same ``k``-step stretch of the episode ``N`` times (the next rollout the next stretch). PPO then fits one
stretch per update and forgets the others. The adapter therefore cuts the first episode of row ``i`` after
reset short, after ``H - floor(i H / N)`` steps (``H``: the row's horizon), as a time limit would (SB3
bootstraps it from ``terminal_observation``); from then on the rows run evenly spread over the episode and
every rollout covers all of it. Measured with ``sosmc-gym train`` (PPO, residual task, 64 rows x 50 steps,
seed 0, evaluations every 100 k steps; ``benchmarks/time_to_target.py``): synchronized rows never got better
than 0.23 of SOSMC gamma = 100 within 2 M steps, staggered ones reached the goal (90 % below it in both
DOF) at 1.5 M. A cut episode is not reported as an episode (its ``infos[i]`` has ``terminal_observation``,
``TimeLimit.truncated`` and ``staggered``, no ``episode`` or end-of-episode metrics).

Install SB3 with ``pip install torch==2.13.0 && pip install stable-baselines3`` (the ``rl``
extra). Importing this module does not import SB3; building an adapter does.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import cache
from typing import Any

import numpy as np

from .vector_env import END_INFO_KEYS, RTRobotVectorEnv


@cache
def _adapter_class() -> type:
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError(
            "the SB3 adapter needs stable-baselines3: pip install torch==2.13.0 && pip install stable-baselines3"
        ) from exc

    class SB3VecEnvAdapter(VecEnv):
        """SB3 ``VecEnv`` view of an :class:`RTRobotVectorEnv` (built by :func:`make_sb3_vec_env`).

        Parameters
        ----------
        venv : RTRobotVectorEnv, RTRobotResidualVectorEnv or RTRobotScaledVectorEnv
            The batched env; must use ``autoreset_mode="SameStep"``.
        monitor : bool
            Report finished episodes in ``infos[i]["episode"]`` as ``VecMonitor`` does.
        reward_fn : callable, optional
            ``reward_fn(venv, reward, terminated, truncated, info) -> reward``: a training reward computed
            from the batched env's step (``info`` is its vector info, ``final_info`` on ended rows); the
            episode returns are sums of these rewards.
        stagger : bool
            Cut each row's first episode after :meth:`reset` short so that the rows run at evenly spread
            phases of the episode (see the module docstring).

        Notes
        -----
        ``infos[i]`` is empty except on the step that ends row ``i``'s episode, where it
        holds ``terminal_observation`` (the row's last observation), ``TimeLimit.truncated``,
        ``diverged``, the scalar env's end-of-episode keys (``rms_r``, ``rms_phi`` [m], None if
        diverged; ``divergence_time`` [s]; ``reason``; ``episode_n_rhs_evals``) and, with
        ``monitor``, ``episode``: ``r`` (return), ``l`` (length [steps]), ``t`` (wall time since the
        adapter was built [s], rounded to 1e-6).
        """

        def __init__(
            self,
            venv: Any,
            monitor: bool = True,
            reward_fn: Callable[..., np.ndarray] | None = None,
            stagger: bool = True,
        ) -> None:
            mode = getattr(getattr(venv, "autoreset_mode", None), "value", None)
            if mode != "SameStep":
                raise ValueError(f"the SB3 adapter needs autoreset_mode='SameStep', got {mode!r}")
            if reward_fn is not None and not callable(reward_fn):
                raise TypeError(f"reward_fn must be callable, got {type(reward_fn).__name__}")
            self.venv = venv
            super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
            self._actions: np.ndarray | None = None
            self.monitor = bool(monitor)
            self.reward_fn = reward_fn
            self._t_start = time.time()
            self._returns = np.zeros(venv.num_envs)
            self._lengths = np.zeros(venv.num_envs, dtype=np.int64)
            self.stagger = bool(stagger)
            self._steps = np.zeros(venv.num_envs, dtype=np.int64)  # steps of the current episode, per row
            self._cut_at = np.full(venv.num_envs, -1, dtype=np.int64)  # length of a row's cut first episode

        # -- the SB3 protocol ------------------------------------------------
        def reset(self) -> np.ndarray:
            seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
            options = self._options[0] if self._options and self._options[0] else None
            obs, _ = self.venv.reset(seed=seeds, options=options)
            self._returns[:] = 0.0
            self._lengths[:] = 0
            self._steps[:] = 0
            self._cut_at[:] = -1
            if self.stagger and self.num_envs > 1:
                horizon = np.array([ctx.n_steps for ctx in self.venv.contexts], dtype=np.int64)
                self._cut_at = horizon - (np.arange(self.num_envs) * horizon) // self.num_envs
                self._cut_at[0] = -1  # row 0 runs its whole first episode
            self.reset_infos = [{} for _ in range(self.num_envs)]
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
            if self._actions is None:
                raise ValueError("step_async() must be called before step_wait()")
            obs, reward, terminated, truncated, info = self.venv.step(self._actions)
            self._actions = None
            if self.reward_fn is not None:
                reward = np.asarray(self.reward_fn(self.venv, reward, terminated, truncated, info), dtype=np.float64)
            dones = terminated | truncated
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            if self.monitor:
                self._returns += reward
                self._lengths += 1
            if dones.any():
                final = info["final_info"]
                for i in np.flatnonzero(dones):
                    d: dict[str, Any] = {
                        "terminal_observation": info["final_obs"][i],
                        "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                        "diverged": bool(terminated[i]),
                    }
                    for key in END_INFO_KEYS:
                        v = final[key][i]
                        if isinstance(v, float | np.floating):
                            v = None if np.isnan(v) else float(v)
                        elif isinstance(v, np.integer):
                            v = int(v)
                        d[key] = v
                    if self.monitor:
                        d["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i]),
                                        "t": round(time.time() - self._t_start, 6)}  # fmt: skip
                        self._returns[i] = 0.0
                        self._lengths[i] = 0
                    infos[i] = d
            self._steps += 1
            self._steps[dones] = 0
            self._cut_at[dones] = -1
            cut = self._steps == self._cut_at
            if cut.any():
                obs = self._cut(obs, cut, dones, infos)
            return obs, reward.astype(np.float32), dones, infos

        def _cut(self, obs: np.ndarray, cut: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
            """End the (first) episodes of the rows ``cut`` as a time limit does, and start their next one."""
            fresh, _ = self.venv.reset(options={"reset_mask": cut})
            obs = np.array(obs, copy=True)
            for i in np.flatnonzero(cut):
                infos[i] = {"terminal_observation": obs[i].copy(), "TimeLimit.truncated": True, "staggered": True}
                obs[i] = fresh[i]
            dones[cut] = True
            self._returns[cut] = 0.0
            self._lengths[cut] = 0
            self._steps[cut] = 0
            self._cut_at[cut] = -1
            return obs

        def close(self) -> None:
            self.venv.close()

        # -- attribute access: every row shares the batched env's settings ---
        def _indices(self, indices: Any) -> list[int]:
            return list(self._get_indices(indices))

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            value = getattr(self.venv, attr_name)
            return [value for _ in self._indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            idx = self._indices(indices)
            if len(idx) != self.num_envs:
                raise ValueError(f"set_attr({attr_name!r}) applies to all rows of the batched env, got indices {idx}")
            setattr(self.venv, attr_name, value)

        def env_method(
            self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
        ) -> list[Any]:
            result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
            return [result for _ in self._indices(indices)]

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            del wrapper_class
            return [False for _ in self._indices(indices)]

        def get_images(self) -> Sequence[np.ndarray | None]:
            return [None for _ in range(self.num_envs)]

    return SB3VecEnvAdapter


def sb3_vec_env(
    venv: Any,
    seed: int | None = None,
    monitor: bool = True,
    reward_fn: Callable[..., np.ndarray] | None = None,
    stagger: bool = True,
) -> Any:
    """An SB3 ``VecEnv`` view of a batched env built in ``autoreset_mode="SameStep"``.

    Parameters
    ----------
    venv : RTRobotVectorEnv, RTRobotResidualVectorEnv or RTRobotScaledVectorEnv
        The batched env.
    seed : int, optional
        Row ``i`` is seeded with ``seed + i`` at the first reset (SB3's ``VecEnv.seed``).
    monitor : bool
        Report finished episodes in ``infos[i]["episode"]`` (as ``VecMonitor``).
    reward_fn : callable, optional
        A training reward, see :class:`SB3VecEnvAdapter`.
    stagger : bool
        Staggered starts of the rows (the module docstring).

    Returns
    -------
    stable_baselines3.common.vec_env.VecEnv
    """
    adapter = _adapter_class()(venv, monitor=monitor, reward_fn=reward_fn, stagger=stagger)
    if seed is not None:
        adapter.seed(seed)
    return adapter


def make_sb3_vec_env(
    num_envs: int, seed: int | None = None, monitor: bool = True, stagger: bool = True, **env_kwargs: Any
) -> Any:
    """An SB3 ``VecEnv`` of ``num_envs`` RT-robot benchmarks on the native batched kernel.

    Parameters
    ----------
    num_envs : int
        Number of parallel environments.
    seed : int, optional
        Row ``i`` is seeded with ``seed + i`` at the first reset (SB3's ``VecEnv.seed``).
    monitor : bool
        Report finished episodes in ``infos[i]["episode"]`` (as ``VecMonitor``).
    stagger : bool
        Staggered starts of the rows (the module docstring).
    **env_kwargs
        Keywords of :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` (``context``, ``plant``, ``rigid``,
        ``reward_clip``, ...); ``autoreset_mode`` is fixed to ``"SameStep"``.

    Returns
    -------
    stable_baselines3.common.vec_env.VecEnv
    """
    if "autoreset_mode" in env_kwargs:
        raise TypeError("make_sb3_vec_env fixes autoreset_mode='SameStep' (what SB3 expects)")
    venv = RTRobotVectorEnv(num_envs=num_envs, autoreset_mode="SameStep", **env_kwargs)
    return sb3_vec_env(venv, seed=seed, monitor=monitor, stagger=stagger)


def make_sb3_residual_vec_env(
    num_envs: int, seed: int | None = None, monitor: bool = True, stagger: bool = True, **kwargs: Any
) -> Any:
    """An SB3 ``VecEnv`` of ``num_envs`` residual tasks (``RTRobotResidual-v0``) on the native batched kernel.

    Parameters
    ----------
    num_envs : int
        Number of parallel environments.
    seed : int, optional
        Row ``i`` is seeded with ``seed + i`` at the first reset.
    monitor : bool
        Report finished episodes in ``infos[i]["episode"]`` (as ``VecMonitor``).
    stagger : bool
        Staggered starts of the rows (the module docstring).
    **kwargs
        Keywords of :class:`~sosmc_gym.envs.residual_vec.RTRobotResidualVectorEnv` (``base``, ``scale``,
        ``context``, ``context_space``, ``reward_clip``, ...); ``autoreset_mode`` is fixed to ``"SameStep"``.
    """
    from .residual_vec import RTRobotResidualVectorEnv

    if "autoreset_mode" in kwargs:
        raise TypeError("make_sb3_residual_vec_env fixes autoreset_mode='SameStep' (what SB3 expects)")
    venv = RTRobotResidualVectorEnv(num_envs=num_envs, autoreset_mode="SameStep", **kwargs)
    return sb3_vec_env(venv, seed=seed, monitor=monitor, stagger=stagger)


def __getattr__(name: str) -> Any:
    if name == "SB3VecEnvAdapter":  # the class, built on first access (imports SB3)
        return _adapter_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["SB3VecEnvAdapter", "make_sb3_residual_vec_env", "make_sb3_vec_env", "sb3_vec_env"]  # noqa: F822  (SB3VecEnvAdapter: lazy)
