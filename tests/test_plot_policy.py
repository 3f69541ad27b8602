"""``sosmc-gym plot --policy`` and ``sosmc-gym video --policy`` with a trained agent (issue 17)."""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("matplotlib")

from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sosmc_gym import make_controller
from sosmc_gym.bench.plotting import plot_episode, rollout_with_internals
from sosmc_gym.cli import main
from sosmc_gym.policies import agents


@pytest.fixture(scope="module")
def zoo_model(tmp_path_factory):
    """An untrained PPO on the residual id, saved in the RL Zoo's layout (no VecNormalize)."""
    save_path = tmp_path_factory.mktemp("logs") / "ppo" / "RTRobotResidual-v0_1"
    os.makedirs(save_path)
    venv = make_vec_env("RTRobotResidual-v0", n_envs=1, seed=0)
    PPO("MlpPolicy", venv, n_steps=64, batch_size=32, seed=0, device="cpu").save(save_path / "RTRobotResidual-v0")
    venv.close()
    return save_path / "RTRobotResidual-v0.zip"


def _titles(fig) -> list[str]:
    return [ax.get_title() for ax in fig.axes]


def test_a_residual_agents_rollout_has_its_commands(zoo_model):
    agent = agents.load_sb3_artefact(zoo_model)
    ro = rollout_with_internals(agent, seed=0)
    n = len(ro.result.series["u"])
    assert ro.commands["u_base"].shape == ro.commands["u_residual"].shape == (n, 2)
    # the command applied is the base controller's plus the agent's residual (before the actuator clip)
    assert np.allclose(ro.result.series["u"], np.clip(ro.commands["u_base"] + ro.commands["u_residual"],
                                                      -np.asarray(ro.plant.u_max), np.asarray(ro.plant.u_max)),
                       rtol=1e-5, atol=1e-3)  # the env's action is float32
    assert np.all(np.abs(ro.commands["u_residual"]) <= np.array([10.0, 20.0]) + 1e-12)  # the residual bound
    assert "theta_hat" in ro.internals
    assert len(ro.internals["theta_hat"]) == n + 1
    fig = plot_episode(ro)
    assert sum("residual and base command" in t for t in _titles(fig)) == 2  # one per joint
    controller_fig = plot_episode(rollout_with_internals(make_controller("sosmc"), seed=0))
    assert not any("residual" in t for t in _titles(controller_fig))  # a controller has no such panel


def test_plot_cli_draws_a_trained_agent(zoo_model, tmp_path, capsys):
    out = tmp_path / "agent.png"
    assert main(["plot", "--policy", str(zoo_model), "--out", str(out)]) == 0
    assert out.is_file()
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "agent RTRobotResidual-v0 (residual" in text
    assert f"wrote {out}" in text
    shipped = tmp_path / "shipped.png"
    argv = ["plot", "--policy", "ppo_residual_sosmc_suite2_turning", "--out", str(shipped), "--revolutions", "1"]
    assert main(argv) == 0
    assert shipped.is_file()


def test_video_cli_shows_a_trained_agent(zoo_model, tmp_path):
    out = tmp_path / "agent.gif"
    assert main(["video", "--policy", str(zoo_model), "--out", str(out), "--revolutions", "0.25", "--fps", "10",
                 "--size", "320x240"]) == 0  # fmt: skip
    from PIL import Image

    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames > 1


@pytest.mark.parametrize("command", ["plot", "video"])
def test_missing_or_bad_model_exits_2_with_one_line(command, tmp_path, capsys):
    out = str(tmp_path / ("x.png" if command == "plot" else "x.gif"))
    assert main([command, "--policy", str(tmp_path / "nope.zip"), "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "not found" in err[0]
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"PK\x03\x04 truncated")
    assert main([command, "--policy", str(bad), "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "not a zip file" in err[0]
    assert main([command, "--policy", "no_such_agent", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "ppo_residual_sosmc_suite2_turning" in err[0]
    assert not os.path.exists(out)
