"""``sosmc-gym speed`` (scalar and --vector): runs, prints its table and ratios; memory linear in N."""

from __future__ import annotations

import pytest

from sosmc_gym.cli import main
from sosmc_gym.commands.speed import _random_policy, peak_memory_mib, vector_steps_per_second


def test_speed_scalar_prints_ratio(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["speed", "--steps", "300", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "RTRobot-v0" in out
    assert "Pendulum-v1" in out
    assert "ratio RTRobot-v0 / Pendulum-v1 =" in out


def test_speed_vector_table(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["speed", "--vector", "--n-envs", "1", "8", "--seconds", "0.01", "--repeats", "1", "--sync-max-n", "1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    for row in ("RTRobot native, random", "batched SOSMC", "CartPole-v1 native", "SyncVectorEnv", "ratio native"):
        assert row in out
    assert "N=8" in out
    assert "peak traced memory" in out


def test_speed_vector_rejects_bad_n(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["speed", "--vector", "--n-envs", "0"]) == 2
    assert "--n-envs must be >= 1" in capsys.readouterr().err


def test_vector_memory_is_linear_in_n() -> None:
    import gymnasium as gym

    import sosmc_gym  # noqa: F401

    def make(n: int):
        return lambda: gym.make_vec("RTRobot-v0", num_envs=n, vectorization_mode="vector_entry_point")

    small, big = peak_memory_mib(make(1024), n_steps=2), peak_memory_mib(make(4096), n_steps=2)
    assert 2.5 < big / small < 5.0  # four times the rows, about four times the memory
    assert big < 16.0  # MiB: a few kB per row


def test_vector_steps_per_second_is_positive() -> None:
    import gymnasium as gym

    env = gym.make_vec("CartPole-v1", num_envs=4, vectorization_mode="vector_entry_point")
    assert vector_steps_per_second(env, _random_policy, seconds=0.01) > 0
