"""``--algo recurrent_ppo``: sb3-contrib's RecurrentPPO trained, saved, loaded and evaluated with its LSTM state.

The state must run over each episode from its start, one per row of a batch: the batched evaluation (one
``predict`` of all rows per sample) then equals the scalar :func:`sosmc_gym.evaluate` of each draw.
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import sys
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from sosmc_gym.baselines import hyperparams as hpm
from sosmc_gym.baselines import train as bt

import sosmc_gym
from sosmc_gym.bench.suite2 import get_set
from sosmc_gym.bench.suite2.batch import run_agent_batch, run_agent_lockstep
from sosmc_gym.cli import main
from sosmc_gym.errors import SosmcError
from sosmc_gym.policies.agents import LoadedAgent, load_agent, load_sb3_artefact, zip_is_recurrent


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny RecurrentPPO run on suite 2.0 (one rollout of 64 rows x 50 samples), saved with --save-to."""
    tmp = tmp_path_factory.mktemp("rppo")
    argv = ["--algo", "recurrent_ppo", "--residual", "sosmc", "--suite2", "--seed", "0", "--timesteps", "3200",
            "--eval-freq", "1600", "--checkpoint-freq", "3200", "--no-progress", "--out", str(tmp / "run"),
            "--save-to", str(tmp / "agent")]  # fmt: skip
    p = argparse.ArgumentParser()
    bt.add_arguments(p)
    assert bt.run(p.parse_args(argv), argv) == 0
    return tmp


def _draws(n: int) -> tuple[list[Any], list[int]]:
    draws = get_set("validation").draws[:n]
    return [d.context for d in draws], [int(d.seed) for d in draws]


def _for_draw(agent: LoadedAgent, ctx: Any) -> LoadedAgent:
    """The agent with its base controller started from the draw's estimate (as the batched env starts each row)."""
    meta = copy.deepcopy(agent.metadata)
    res = meta["wrappers"]["residual"]
    res["base_kwargs"] = {**res.get("base_kwargs", {}), "theta_hat0": tuple(ctx.theta_hat0)}
    return agent.copy_with(meta)


def test_the_run_trains_a_recurrent_ppo_and_records_it(trained):
    best = json.loads((trained / "agent.json").read_text())
    assert best["algo"] == "recurrent_ppo"
    pk = best["hyperparams"]["model"]["policy_kwargs"]
    assert {k: pk[k] for k in hpm.LSTM_POLICY_KWARGS} == hpm.LSTM_POLICY_KWARGS
    assert best["hyperparams"]["n_envs"] == 64
    assert best["hyperparams"]["model"]["n_steps"] == 50
    assert best["versions"]["sb3_contrib"]
    assert best["exposure"] == {"trained_on": ["train"], "selected_on": ["validation"]}
    history = best["eval_history"]
    assert len(history) >= 2  # --eval-freq 1600: the evaluator ran during the training and at its end
    assert all(np.isfinite(h["score"]) for h in history)
    assert best["evaluation"]["score"] == min(h["score"] for h in history)
    for name in ("best.zip", "final.zip"):
        assert zip_is_recurrent((trained / "run" / name).read_bytes())
    assert any((trained / "run" / "checkpoints").iterdir())


def test_the_saved_agent_loads_as_recurrent_and_batched_equals_scalar(trained):
    agent = load_agent(trained / "agent.zip")
    assert agent.is_recurrent
    assert type(agent.model).__name__ == "RecurrentPPO"
    contexts, seeds = _draws(3)
    batched = run_agent_batch(agent, contexts, seeds)
    for ctx, seed, b in zip(contexts, seeds, batched, strict=True):
        s = sosmc_gym.evaluate(_for_draw(agent, ctx), context=ctx, seed=seed)
        assert not b["diverged"]
        assert not s.diverged
        assert np.isfinite([b["rms_r"], b["rms_phi"]]).all()
        # torch inference in a batch of 3 rows or of 1: float32 rounding only (a loose bound, yet a tenth of what
        # dropping the state changes on such an agent: about 1 % of rms_r and 6 % of rms_phi on draw 0)
        assert b["rms_r"] == pytest.approx(s.rms_r, rel=1e-3)
        assert b["rms_phi"] == pytest.approx(s.rms_phi, rel=1e-3)
    # the lockstep path (one scalar env per draw) predicts on every row too: the same per-draw metrics
    lock = run_agent_lockstep(lambda c: _for_draw(agent, c), contexts, seeds)
    for b, lo in zip(batched, lock, strict=True):
        assert lo["rms_r"] == pytest.approx(b["rms_r"], rel=1e-3)
        assert lo["rms_phi"] == pytest.approx(b["rms_phi"], rel=1e-3)


def test_the_lstm_state_is_carried_and_reset_at_episode_start(trained):
    agent = load_agent(trained / "agent.zip")
    env = agent.wrap_env(sosmc_gym.RTRobotEnv())
    obs, _ = env.reset(seed=0)
    a0, s0 = agent.predict(obs, episode_start=np.array([True]))
    _, s1 = agent.predict(obs)  # the same observation, the episode running: the state moved on
    assert s0[0].shape == (1, 1, hpm.LSTM_POLICY_KWARGS["lstm_hidden_size"])
    assert np.max(np.abs(s1[0] - s0[0])) > 1e-6
    a2, s2 = agent.predict(obs, episode_start=np.array([True]))  # a new episode: the first call's output again
    np.testing.assert_allclose(a2, a0, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(s2[0], s0[0], rtol=1e-5, atol=1e-7)
    # the agent's own state is SB3's explicit one: zeros at the start, then what predict returned
    zeros = (np.zeros_like(s0[0]), np.zeros_like(s0[1]))
    a3, s3 = agent.predict(obs, state=zeros, episode_start=np.array([True]))
    np.testing.assert_allclose(a3, a0, rtol=1e-5, atol=1e-7)
    _, s4 = agent.predict(obs, state=s3, episode_start=np.array([False]))
    np.testing.assert_allclose(s4[0], s1[0], rtol=1e-5, atol=1e-7)
    # an explicit state leaves the agent's own untouched: the next carried call continues from s2
    _, s5 = agent.predict(obs)
    np.testing.assert_allclose(s5[0], s1[0], rtol=1e-5, atol=1e-7)


def test_each_row_of_a_batch_has_its_own_state(trained):
    agent = load_agent(trained / "agent.zip")
    env = agent.wrap_env(sosmc_gym.RTRobotEnv())
    o, _ = env.reset(seed=0)
    obs = np.stack([o, o, o])
    agent.predict(obs, episode_start=np.ones(3, dtype=bool))
    _, s = agent.predict(obs, episode_start=np.array([False, True, False]))  # row 1 restarts
    _, fresh = agent.predict(o[None], state=None, episode_start=np.array([True]))
    np.testing.assert_allclose(s[0][:, 1], fresh[0][:, 0], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(s[0][:, 0], s[0][:, 2], rtol=1e-5, atol=1e-7)
    assert np.max(np.abs(s[0][:, 0] - s[0][:, 1])) > 1e-6


def test_a_batch_that_changes_size_mid_episode_is_refused(trained):
    agent = load_agent(trained / "agent.zip")
    obs = np.zeros((3, *agent.model.observation_space.shape), dtype=np.float32)
    agent.predict(obs, episode_start=np.ones(3, dtype=bool))
    with pytest.raises(SosmcError, match="batch changed from 3 to 2 rows"):
        agent.predict(obs[:2], episode_start=np.array([False, True]))
    with pytest.raises(SosmcError, match="episode_start has 2 entries"):
        agent.predict(obs, episode_start=np.array([False, True]))
    actions, _ = agent.predict(obs[:2], episode_start=np.ones(2, dtype=bool))  # all rows start: a new batch
    assert actions.shape == (2, 2)


def test_metadata_and_model_of_different_kinds_are_refused(trained, tmp_path):
    shutil.copy(trained / "agent.zip", tmp_path / "a.zip")
    meta = json.loads((trained / "agent.json").read_text())
    (tmp_path / "a.json").write_text(json.dumps({**meta, "algo": "ppo"}))
    with pytest.raises(SosmcError, match=r"recurrent \(RecurrentPPO\) policy, but its metadata names algo 'ppo'"):
        load_agent(tmp_path / "a.zip")


def test_a_plain_recurrent_ppo_zip_is_recognised(trained, tmp_path):
    shutil.copy(trained / "agent.zip", tmp_path / "plain.zip")  # no metadata beside it
    agent = load_sb3_artefact(tmp_path / "plain.zip")
    assert agent.metadata["algo"] == "recurrent_ppo"
    assert agent.is_recurrent
    assert agent.metadata["task"] == "RTRobotResidual-v0"


def test_without_sb3_contrib_the_errors_say_how_to_install_it(trained, tmp_path, monkeypatch, capsys):
    shutil.copy(trained / "agent.zip", tmp_path / "plain.zip")
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)  # import sb3_contrib now raises ImportError
    with pytest.raises(SosmcError, match=r"RecurrentPPO model: .*pip install 'sb3-contrib"):
        load_sb3_artefact(tmp_path / "plain.zip")
    assert main(["train", "--algo", "recurrent_ppo", "--suite2", "--timesteps", "3200",
                 "--out", str(tmp_path / "r")]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "pip install 'sb3-contrib" in err[0]
    assert not (tmp_path / "r").exists()


def test_a_shared_lstm_with_a_critic_lstm_is_refused_before_the_run(tmp_path, capsys):
    pk = json.dumps({"net_arch": [64, 64], "shared_lstm": True})
    assert main(["train", "--algo", "recurrent_ppo", "--set", f"policy_kwargs={pk}", "--timesteps", "3200",
                 "--out", str(tmp_path / "r")]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "shared_lstm" in err[0]
    assert "enable_critic_lstm" in err[0]
    assert not (tmp_path / "r").exists()


def test_the_hyperparameters_are_ppo_s_plus_the_lstm():
    for task in hpm.TASKS:
        for vec in ("native", "dummy"):
            ppo, rppo = hpm.get_hyperparams("ppo", task, vec), hpm.get_hyperparams("recurrent_ppo", task, vec)
            pk = rppo["model"].pop("policy_kwargs")
            ppo_pk = ppo["model"].pop("policy_kwargs")
            assert rppo == ppo  # the same budget and settings as the memoryless baseline
            assert pk == {**ppo_pk, **hpm.LSTM_POLICY_KWARGS}
    assert bt.timesteps_per_collection("recurrent_ppo", 64, {"n_steps": 50}) == 3200
    assert "rollouts of 64 envs" in bt.collection_text("recurrent_ppo", 64, {"n_steps": 50})
    ok = json.dumps({"net_arch": [32], "lstm_hidden_size": 32, "n_lstm_layers": 2, "enable_critic_lstm": False})
    assert hpm.parse_override(f"policy_kwargs={ok}", "recurrent_ppo")[1]["lstm_hidden_size"] == 32
    assert hpm.parse_override("n_steps=100", "recurrent_ppo") == ("n_steps", 100)
    with pytest.raises(SosmcError, match="policy_kwargs must be"):
        hpm.parse_override(f"policy_kwargs={ok}", "ppo")  # the LSTM keys are RecurrentPPO's only
    with pytest.raises(SosmcError, match="policy_kwargs must be"):
        hpm.parse_override('policy_kwargs={"lstm_hidden_size": 0}', "recurrent_ppo")


class _RowsRecorder:
    """A recurrent stand-in for run_agent_lockstep (on the env's own observations): zero actions, and the
    number of rows and the state of each predict call recorded."""

    is_recurrent = True
    metadata: ClassVar[dict[str, Any]] = {"algo": "recurrent_ppo", "wrappers": {"residual": None, "observation": "raw"}}

    def __init__(self) -> None:
        self.model = object()
        self.rows: list[int] = []
        self.states: list[Any] = []

    def wrap_env(self, env: Any) -> Any:
        return env

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> Any:
        self.rows.append(len(obs))
        self.states.append(state)
        return np.zeros((len(obs), 2), dtype=np.float32), ("state", len(self.rows))


def test_lockstep_predicts_a_recurrent_agent_on_every_row_until_the_last_episode_ends():
    from sosmc_gym.sim.context import Context

    agent = _RowsRecorder()
    contexts = [Context(), Context(n_revolutions=0.1)]  # the short episode is truncated before the zero actions
    out = run_agent_lockstep(lambda c: agent, contexts, [0, 1])  # make the long one diverge
    assert out[0]["diverged"]
    assert not out[1]["diverged"]
    assert len(agent.rows) > contexts[1].n_steps  # the long episode ran on after the short one ended
    assert agent.rows == [2] * len(agent.rows)  # both rows at every sample (a memoryless agent: the live ones)
    assert agent.states[0] is None
    assert agent.states[1] == ("state", 1)  # the state is passed back


class _RecordingModel:
    """A memoryless stand-in: records what predict received."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, Any, Any, bool]] = []

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> Any:
        self.calls.append((obs, state, episode_start, deterministic))
        return np.zeros(2), None


def test_a_memoryless_agent_passes_everything_through():
    model = _RecordingModel()
    agent = LoadedAgent(model, {"algo": "ppo", "wrappers": {"residual": None}})
    assert not agent.is_recurrent
    obs, start = np.ones((5, 3)), np.zeros(4, dtype=bool)  # a size SB3 would not mind: no check here
    agent.predict(obs, episode_start=start)
    agent.predict(obs[:2])
    assert model.calls[0][0] is obs
    assert model.calls[0][1] is None
    assert model.calls[0][2] is start
    assert model.calls[1][2] is None
