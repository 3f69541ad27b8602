"""RL Baselines3 Zoo: the shipped hyperparameter files (sosmc_gym.zoo) and the Zoo's own PPO on every id.

The default run checks the files without training: they parse, name the registered ids, valid algorithms and
keys, valid values (the ranges of ``--set``, :data:`sosmc_gym.baselines.hyperparams.MODEL_PARAMETERS`), build
their envs, and carry the training table's values. The slow tests run ``python -m rl_zoo3.train`` as a user
would: with the Zoo's default hyperparameters (no ``-conf``) for a small budget on each id (finite losses, a
rising ``rollout/ep_rew_mean``), and with the shipped files (they load and train).
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from sosmc_gym.baselines.hyperparams import MODEL_PARAMETERS, get_hyperparams

import sosmc_gym  # noqa: F401  (registers the ids)
from sosmc_gym.errors import SosmcError
from sosmc_gym.zoo import ALGOS, ENV_IDS, hyperparams_path

yaml = pytest.importorskip("yaml")

#: The Zoo's own keys (rl_zoo3.exp_manager pops them before the algorithm's constructor gets the rest).
ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "env_kwargs", "env_wrapper", "policy_kwargs", "noise_type",
            "noise_std", "normalize"}  # fmt: skip


def _task(env_id: str) -> str:
    return "residual" if env_id == "RTRobotResidual-v0" else "direct"


def _load(algo: str) -> dict:
    return yaml.safe_load(hyperparams_path(algo).read_text())


def _policy_kwargs(text: str) -> dict:
    """The Zoo evaluates policy_kwargs strings with ``nn`` (torch.nn) in scope; here with stand-in names."""
    return eval(text, {"__builtins__": {"dict": dict}, "nn": type("nn", (), {"Tanh": "tanh", "ReLU": "relu"})})


def test_hyperparams_path():
    for algo in ALGOS:
        assert hyperparams_path(algo).is_file()
        assert hyperparams_path(algo.upper()) == hyperparams_path(algo)
    with pytest.raises(SosmcError, match=r"Unknown algorithm 'a2c'. Available: \['ppo', 'sac', 'td3'\]"):
        hyperparams_path("a2c")


@pytest.mark.parametrize("algo", ALGOS)
def test_files_parse_and_name_valid_ids_keys_and_values(algo):
    conf = _load(algo)
    assert set(conf) == set(ENV_IDS)
    for env_id, entry in conf.items():
        assert env_id in gym.registry
        assert entry["policy"] == "MlpPolicy"
        assert isinstance(entry["n_envs"], int)
        assert entry["n_envs"] >= 1
        assert float(entry["n_timesteps"]) >= 1e5
        model = {k: v for k, v in entry.items() if k not in ZOO_KEYS}
        for key, value in model.items():
            assert key in MODEL_PARAMETERS[algo], f"{algo} {env_id}: {key} is not a {algo} argument"
            assert value in MODEL_PARAMETERS[algo][key], f"{algo} {env_id}: {key}={value!r}"
        if "noise_std" in entry:
            assert algo != "ppo"
            assert entry["noise_type"] == "normal"
            assert entry["noise_std"] in MODEL_PARAMETERS[algo]["action_noise_std"]
        assert _policy_kwargs(entry["policy_kwargs"]) in MODEL_PARAMETERS[algo]["policy_kwargs"]
        env = gym.make(env_id, **entry["env_kwargs"])  # the env_kwargs are the env's own arguments
        if "env_wrapper" in entry:
            module, _, name = entry["env_wrapper"].rpartition(".")
            env = getattr(__import__(module, fromlist=[name]), name)(env)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert obs.shape == ((26,) if _task(env_id) == "residual" else (17,))  # the project's agents' inputs


@pytest.mark.parametrize("algo", ALGOS)
def test_values_come_from_the_training_table(algo):
    """Each entry is the table's (the --vec dummy path: n_envs and rollout of the shipped PPO agents)."""
    for env_id, entry in _load(algo).items():
        hp = get_hyperparams(algo, _task(env_id))
        assert entry["n_envs"] == hp["n_envs"]
        assert entry["env_kwargs"] == hp["env"]
        assert ("env_wrapper" in entry) == (_task(env_id) == "direct")
        model = dict(hp["model"])
        pk = model.pop("policy_kwargs")
        assert _policy_kwargs(entry["policy_kwargs"]) == pk
        if "action_noise_std" in model:
            assert entry["noise_std"] == model.pop("action_noise_std")
        got = {k: v for k, v in entry.items() if k not in ZOO_KEYS}
        assert {k: float(v) if isinstance(v, float) else v for k, v in got.items()} == model


# -- the Zoo itself (slow: it trains) ------------------------------------------------------------------
def _zoo_train(tmp_path: Path, *argv: str, timeout: float = 900.0) -> str:
    pytest.importorskip("rl_zoo3")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--gym-packages", "sosmc_gym", "--seed", "0", "-f",
           str(tmp_path / "logs"), "--eval-freq", "-1", "--log-interval", "1", *argv]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=os.environ.copy(), check=False)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out.stdout


def _logged(stdout: str, key: str) -> list[float]:
    """The values of ``key`` in SB3's printed log tables, in order."""
    return [float(v) for v in re.findall(rf"\|\s+{re.escape(key)}\s+\|\s+(\S+)\s+\|", stdout)]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_zoo_ppo_with_its_default_hyperparameters_learns(tmp_path, env_id):
    """``python -m rl_zoo3.train --algo ppo --env ID --gym-packages sosmc_gym`` (the Zoo's defaults for an id it
    does not list: n_steps 2048, one env) for 5 rollouts: the losses are finite and the return rises."""
    stdout = _zoo_train(tmp_path, "--algo", "ppo", "--env", env_id, "-n", "10240")
    rew = _logged(stdout, "ep_rew_mean")
    losses = [v for key in ("value_loss", "policy_gradient_loss", "loss") for v in _logged(stdout, key)]
    print(env_id, "ep_rew_mean", rew, "ep_len_mean", _logged(stdout, "ep_len_mean"),
          "value_loss", _logged(stdout, "value_loss"))  # fmt: skip
    assert len(rew) == 5
    assert len(losses) >= 12
    assert all(math.isfinite(v) for v in losses)
    assert all(math.isfinite(v) for v in rew)
    assert rew[-1] > rew[0], rew


@pytest.mark.slow
@pytest.mark.parametrize("algo", ALGOS)
def test_zoo_trains_with_the_shipped_files(tmp_path, algo):
    """Each shipped file loads in the Zoo and trains a little on every id (a budget of whole PPO rollouts; SAC and
    TD3 run past learning_starts)."""
    budget = {"ppo": "6400", "sac": "2400", "td3": "2400"}[algo]  # PPO: 2 rollouts (losses logged from the 2nd)
    for env_id in ENV_IDS:
        stdout = _zoo_train(tmp_path / env_id, "--algo", algo, "--env", env_id, "-conf", str(hyperparams_path(algo)),
                            "-n", budget)  # fmt: skip
        losses = [v for key in ("value_loss", "actor_loss", "critic_loss") for v in _logged(stdout, key)]
        assert losses, (env_id, stdout[-2000:])
        assert all(math.isfinite(v) for v in losses), (env_id, losses)
