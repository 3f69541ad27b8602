"""``sosmc-gym train --suite2``: training on suite 2.0's train distribution, selection on its validation set."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from sosmc_gym.baselines import train as bt

from sosmc_gym import RTRobotEnv
from sosmc_gym.bench.suite2 import TRAIN_SPACE, get_set
from sosmc_gym.bench.suite2.batch import run_agent_batch, run_controller_batch
from sosmc_gym.bench.suite2.scoring import draw_ratios
from sosmc_gym.cli import main
from sosmc_gym.policies.agents import load_agent


def _args(tmp_path: Path, *argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    bt.add_arguments(p)
    return p.parse_args([*argv, "--no-progress", "--out", str(tmp_path / "run")])


def test_every_row_draws_its_tasks_from_the_train_space():
    wrappers = bt.wrappers_spec("sosmc", (10.0, 20.0), 100.0)
    env = bt.native_train_env(wrappers, dict(bt.get_hyperparams("ppo", "residual")["env"]), False, 8, [{}] * 8,
                              suite2=True)  # fmt: skip
    env.reset(seed=list(range(8)))
    first = env.contexts
    assert len({c.to_json() for c in first}) == 8  # eight different tasks
    assert all(TRAIN_SPACE.contains(c) for c in first)
    for _ in range(first[0].n_steps):  # one whole episode: every row resets and draws again
        env.step(np.zeros((8, 2), dtype=np.float32))
    assert all(a.to_json() != b.to_json() for a, b in zip(first, env.contexts, strict=True))
    assert all(TRAIN_SPACE.contains(c) for c in env.contexts)
    # each row's base controller starts from its own context's estimate
    np.testing.assert_array_equal(env.theta_hat0, np.array([c.theta_hat0 for c in env.contexts]))


def test_a_tiny_suite2_run_declares_its_exposure_and_selects_on_validation(tmp_path):
    args = _args(tmp_path, "--suite2", "--timesteps", "3200", "--eval-freq", "3200", "--checkpoint-freq", "3200")
    assert bt.run(args, ["--suite2", "--timesteps", "3200"]) == 0
    best = json.loads((tmp_path / "run" / "best.json").read_text())
    assert best["exposure"] == {"trained_on": ["train"], "selected_on": ["validation"]}
    assert best["suite2"]["selection"] == "validation"
    assert set(best["evaluation"]["nominal"]) >= {"rms_r", "rms_phi", "diverged"}  # recorded, not scored
    ev = best["evaluation"]["validation"]
    assert ev["n_draws"] == len(get_set("validation").draws)
    # the recorded score is the validation set's, as the leaderboard computes it, for the saved model
    agent = load_agent(tmp_path / "run" / "best.zip")
    draws = get_set("validation").draws
    ctx, seeds = [d.context for d in draws], [d.seed for d in draws]
    rho = draw_ratios(run_agent_batch(agent, ctx, seeds), run_controller_batch("sosmc", {"gamma": 100.0}, ctx, seeds))
    from sosmc_gym.bench import stats

    assert stats.iqm(rho) == pytest.approx(ev["iqm_ratio"], rel=1e-3)  # torch inference: loose
    score = best["evaluation"]["score"]
    assert score == pytest.approx(bt.SUITE2_FAIL_WEIGHT * ev["n_failed"] + ev["iqm_ratio"])
    scores = [h["score"] for h in json.loads((tmp_path / "run" / "final.json").read_text())["eval_history"]]
    assert score == min(scores)


@pytest.mark.parametrize("extra", [["--randomize"], ["--vec", "dummy"]])
def test_suite2_refuses_other_task_sources(tmp_path, capsys, extra):
    assert main(["train", "--suite2", *extra, "--timesteps", "3200", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--suite2" in err[0]
    assert extra[0] in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("kind", ["invariant", "turning"])
def test_the_invariant_observation_is_trained_recorded_and_loaded(tmp_path, kind):
    args = _args(tmp_path, "--suite2", "--observation", kind, "--timesteps", "3200", "--eval-freq", "3200",
                 "--checkpoint-freq", "3200")  # fmt: skip
    assert bt.run(args, ["--suite2", "--observation", kind]) == 0
    best = json.loads((tmp_path / "run" / "best.json").read_text())
    assert best["wrappers"]["observation"] == kind
    assert f"--observation {kind}" in best["command"]
    agent = load_agent(tmp_path / "run" / "best.zip")
    assert agent.model.observation_space.shape == (21,)
    assert agent.wrap_env(RTRobotEnv()).observation_space.shape == (21,)


def test_the_invariant_observation_needs_a_residual_task(tmp_path, capsys):
    assert main(["train", "--residual", "none", "--observation", "invariant", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--residual none" in err[0]
    assert not (tmp_path / "r").exists()


def test_the_training_reward_is_chosen_recorded_and_used(tmp_path):
    """``--reward log --reward-length-scale 1e-6``: the training env (and only it) pays ``-log(1 + e^2 / l^2)``;
    the metadata records it (so that the command reproduces the agent) and the evaluation stays the benchmark's."""
    argv = ["--suite2", "--reward", "log", "--reward-length-scale", "1e-6", "--timesteps", "3200", "--eval-freq",
            "3200", "--checkpoint-freq", "3200"]  # fmt: skip
    assert bt.run(_args(tmp_path, *argv), argv) == 0
    best = json.loads((tmp_path / "run" / "best.json").read_text())
    table = bt.get_hyperparams("ppo", "residual", "native")["env"]
    assert best["hyperparams"]["env"] == {**table, "reward": "log", "reward_length_scale": 1e-6}
    assert best["train_env"]["reward"] == "log"
    assert best["train_env"]["reward_length_scale"] == 1e-6
    assert "--reward-length-scale 1e-6" in best["command"]
    assert table["reward"] == "quadratic"  # the table itself is untouched
    # the env built from the recorded settings pays the log reward at that scale
    env = bt.native_train_env(bt.wrappers_spec("sosmc", (10.0, 20.0), 100.0), best["hyperparams"]["env"], False, 2,
                              [{}] * 2, suite2=True)  # fmt: skip
    env.reset(seed=[0, 1])
    _, reward, _, _, info = env.step(np.zeros((2, 2), dtype=np.float32))
    c = -(info["reward/tracking_r"] + info["reward/tracking_phi"])
    np.testing.assert_allclose(reward, -np.minimum(np.log1p(c), table["reward_clip"]), rtol=1e-12)
    assert np.all(c > 1.0)  # at l = 1 um the first sample's errors are far above the scale: the log regime
