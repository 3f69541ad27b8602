"""Plain SB3 and RL Zoo artefacts in the leaderboard (issue 17).

A model saved the Zoo's way (``rl_zoo3/exp_manager.py``: ``model.save(f"{save_path}/{env_name}")`` and
``model.get_vec_normalize_env().save(f"{save_path}/{env_name}/vecnormalize.pkl")`` with
``save_path = <log>/<algo>/<env>_<N>``) is ranked in the task its observation space names, and its
VecNormalize statistics are applied to the observations the network sees.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sosmc_gym.bench.leaderboard import policies as P
from sosmc_gym.bench.leaderboard.suite2 import run_suite2
from sosmc_gym.bench.suite2.sets import get_set
from sosmc_gym.cli import main
from sosmc_gym.errors import SosmcError
from sosmc_gym.policies import agents

MEAN, VAR = 0.5, 4.0  # the statistics written into the saved VecNormalize: o' = (o - 0.5) / 2


def save_zoo_way(log: os.PathLike, env_id: str, normalize: bool = True, wrapper_class=None, run: int = 1) -> str:
    """An untrained PPO on ``env_id`` saved in the RL Zoo's layout; returns the model's path."""
    save_path = os.path.join(log, "ppo", f"{env_id}_{run}")
    params_path = os.path.join(save_path, env_id)
    os.makedirs(params_path, exist_ok=True)
    venv = make_vec_env(env_id, n_envs=1, seed=0, wrapper_class=wrapper_class)
    if normalize:
        venv = VecNormalize(venv, gamma=0.99)
        venv.obs_rms.mean[:] = MEAN
        venv.obs_rms.var[:] = VAR
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, seed=0, device="cpu")
    model.save(f"{save_path}/{env_id}")
    if normalize:
        model.get_vec_normalize_env().save(os.path.join(params_path, "vecnormalize.pkl"))
    venv.close()
    return f"{save_path}/{env_id}.zip"


@pytest.fixture(scope="module")
def zoo(tmp_path_factory):
    log = tmp_path_factory.mktemp("logs")
    return {"residual": save_zoo_way(log, "RTRobotResidual-v0"), "direct": save_zoo_way(log, "RTRobot-v0"),
            "log": log}  # fmt: skip


def test_the_task_comes_from_the_observation_space(zoo):
    said = []
    res = agents.load_sb3_artefact(zoo["residual"], announce=said.append)
    assert res.metadata["task"] == "RTRobotResidual-v0"
    assert res.wrappers["residual"]["base"] == "sosmc"
    assert res.wrappers["residual"]["base_kwargs"] == {"alpha": 1.0, "gamma": 100.0}
    assert said == [f"applying VecNormalize statistics from {agents.vecnormalize_beside(zoo['residual'])}"]
    assert agents.vecnormalize_beside(zoo["residual"]).parent.name == "RTRobotResidual-v0"  # the Zoo's place
    direct = agents.load_sb3_artefact(zoo["direct"])
    assert direct.metadata["task"] in ("RTRobot-v0", "RTRobotRigid-v0")  # one task: the env's own observations
    assert direct.wrappers == {"residual": None, "observation": "raw"}
    env = direct.wrap_env(gym.make("RTRobot-v0").unwrapped)
    assert env.observation_space.shape == direct.model.observation_space.shape  # no wrapper added


def test_the_statistics_normalize_what_the_network_sees(zoo):
    agent = agents.load_sb3_artefact(zoo["residual"])
    norm = agent.obs_normalization
    assert norm is not None
    assert np.allclose(norm.mean, MEAN)
    assert np.allclose(norm.var, VAR)
    obs = np.linspace(-9.0, 9.0, 26, dtype=np.float32)
    assert np.allclose(norm(obs), (obs - MEAN) / np.sqrt(VAR + norm.epsilon), atol=1e-6)
    assert np.all(norm(np.full(26, 1e3)) == norm.clip_obs)  # clipped as VecNormalize clips


def test_a_zoo_model_is_ranked_with_its_statistics_applied(zoo, monkeypatch):
    said = []
    spec = P.parse_user_policy(zoo["residual"], announce=said.append)
    assert spec.kind == "sb3"
    assert dict(spec.kwargs) == {"env_id": "RTRobotResidual-v0"}
    assert len(said) == 1
    assert said[0].startswith("applying VecNormalize statistics from ")
    agent = P.spec_agent(spec)  # the object the in-process run uses
    seen = []
    predict = agent.model.predict

    def recording(obs, *a, **kw):
        seen.append(np.array(obs, dtype=np.float64))
        return predict(obs, *a, **kw)

    monkeypatch.setattr(agent.model, "predict", recording)
    ref = [s for s in P.reference_specs() if s.label == P.REFERENCE_LABEL]
    lb = run_suite2([*ref, spec], sets=["nominal"], jobs=1)
    rank = {r["policy"]: r for r in lb.report["tracks"]["nominal"]["ranking"]}
    assert spec.label in rank
    assert rank[spec.label]["n_failed"] == 0
    runs = next(p for p in lb.report["policies"] if p["label"] == spec.label)["sets"]["nominal"]["runs"]
    assert all(not r["error"] and not r["diverged"] for r in runs)
    # the first observation the network saw is the residual env's, normalized by the saved statistics
    from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv

    d = get_set("nominal").draws[0]
    raw, _ = RTRobotResidualVectorEnv(1, context=[d.context]).reset(seed=[d.seed])
    assert np.allclose(seen[0], (raw - MEAN) / np.sqrt(VAR + 1e-8), atol=1e-5)
    assert not np.allclose(seen[0], raw, atol=1e-3)


def test_a_direct_zoo_model_runs_on_the_envs_own_observations(zoo):
    spec = P.parse_user_policy(zoo["direct"])
    assert spec.kind == "sb3"
    assert dict(spec.kwargs)["env_id"] in ("RTRobot-v0", "RTRobotRigid-v0")
    ref = [s for s in P.reference_specs() if s.label == P.REFERENCE_LABEL]
    lb = run_suite2([*ref, spec], sets=["nominal"], jobs=1)
    assert spec.label in [r["policy"] for r in lb.report["tracks"]["nominal"]["ranking"]]
    runs = next(p for p in lb.report["policies"] if p["label"] == spec.label)["sets"]["nominal"]["runs"]
    assert all(not r["error"] for r in runs)  # it ran (an untrained direct policy may well diverge)


def test_a_direct_zoo_model_on_scaled_observations_gets_them(zoo):
    """The Zoo's files train the direct ids through ``env_wrapper: ScaledObservation`` (17 features)."""
    from sosmc_gym.envs.wrappers import ScaledObservation

    path = save_zoo_way(zoo["log"], "RTRobot-v0", normalize=False, wrapper_class=ScaledObservation, run=2)
    agent = agents.load_sb3_artefact(path)
    assert agent.wrappers == {"residual": None, "observation": "scaled"}
    assert agent.model.observation_space.shape == (17,)
    spec = P.parse_user_policy(path, env_id="RTRobot-v0")  # --env of the bare id accepts its scaled variant
    lb = run_suite2([*[s for s in P.reference_specs() if s.label == P.REFERENCE_LABEL], spec], sets=["nominal"],
                    jobs=1)  # fmt: skip
    runs = next(p for p in lb.report["policies"] if p["label"] == spec.label)["sets"]["nominal"]["runs"]
    assert all(not r["error"] for r in runs)


def test_env_option_must_fit_the_model(zoo):
    with pytest.raises(SosmcError, match=r"not those of RTRobot-v0 \(observation \(14,\)"):
        P.parse_user_policy(zoo["residual"], env_id="RTRobot-v0")
    spec = P.parse_user_policy(zoo["residual"], env_id="RTRobotResidual-v0")
    assert dict(spec.kwargs) == {"env_id": "RTRobotResidual-v0"}


def test_ambiguous_spaces_ask_for_env(zoo):
    env_id = "RTRobotResidualKellyTest-v0"
    gym.register(env_id, entry_point="sosmc_gym.envs.wrappers:make_residual_env", kwargs={"base": "kelly"})
    try:
        with pytest.raises(SosmcError, match=r"fits envs of different tasks .*--env ID"):
            agents.load_sb3_artefact(zoo["residual"])
        agent = agents.load_sb3_artefact(zoo["residual"], env_id=env_id)
        assert agent.wrappers["residual"]["base"] == "kelly"
    finally:
        del gym.registry[env_id]


def test_cli_refuses_bad_env_and_foreign_models_up_front(zoo, tmp_path, capsys):
    out = str(tmp_path / "lb")
    base = ["leaderboard", "--set", "nominal", "--no-agents", "--no-ilc", "--no-plots", "--no-progress", "-j", "1",
            "--out", out]  # fmt: skip
    assert main([*base, "--policy", zoo["residual"], "--env", "CartPole-v1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "'CartPole-v1'" in err[0]
    assert "RTRobotResidual-v0" in err[0]
    venv = make_vec_env(lambda: gym.make("Pendulum-v1"), n_envs=1)
    foreign = tmp_path / "pendulum.zip"
    PPO("MlpPolicy", venv, n_steps=64, batch_size=32, device="cpu").save(foreign)
    venv.close()
    assert main([*base, "--policy", str(foreign)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "fit no env of this package" in err[0]
    assert not (tmp_path / "lb").exists()


def test_vecnormalize_is_read_only_from_beside_the_model(zoo, tmp_path):
    import shutil

    lone = tmp_path / "elsewhere" / "model.zip"
    lone.parent.mkdir()
    shutil.copy(zoo["residual"], lone)
    assert agents.vecnormalize_beside(lone) is None
    assert agents.load_sb3_artefact(lone).obs_normalization is None
    shutil.copy(agents.vecnormalize_beside(zoo["residual"]), lone.parent / "vecnormalize.pkl")  # beside the zip
    assert agents.vecnormalize_beside(lone) == lone.parent / "vecnormalize.pkl"
    (lone.parent / "vecnormalize.pkl").write_bytes(b"not a pickle")
    with pytest.raises(SosmcError, match="cannot load the VecNormalize statistics"):
        agents.load_sb3_artefact(lone)
