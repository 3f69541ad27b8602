"""RL training smoke tests (tiny budgets), the agent loading contract, resume, shipped agents."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

pytest.importorskip("stable_baselines3")

from sosmc_gym.baselines import train as bt
from sosmc_gym.baselines.hyperparams import HYPERPARAMS, get_hyperparams

from sosmc_gym import AdaptiveSOSMC, RTRobotEnv, evaluate
from sosmc_gym.envs.wrappers import ResidualAction, ScaledObservation
from sosmc_gym.policies.agents import LoadedAgent, list_shipped_agents, load_agent

#: Relative tolerance for numbers of torch inference recomputed here and stored on another machine.
#: Torch's CPU inference is not bit-reproducible across CPUs: benchmarks/torch_reproducibility.py
#: (every shipped agent on every leaderboard scenario, with torch's kernels forced to each ATen
#: capability, MKL instruction set, MKL_CBWR path and oneDNN ISA of this CPU: 15 configurations)
#: measured the spread of the nominal rms_r at 2.4e-4, 3.0e-5 and 8.0e-6 for the agents shipped before suite 2.0's
#: (of rms_phi at most 1.1e-4); only MKL's kernel choice changed a digit. 5e-3 leaves a factor of 20 for CPUs and
#: BLAS builds that could not be emulated. Other scenarios amplify the difference in closed loop (up to 50 %):
#: no test compares those across machines.
TORCH_CROSS_CPU_RTOL = 5e-3
#: Agents whose nominal loop amplifies the kernels' differences more (a tolerance that keeps the factor of 20 over
#: the measured spread); none now. benchmarks/torch_reproducibility.out.txt measured the nominal spread of
#: ppo_residual_sosmc_suite2_turning at 1.3e-5 (rms_r) / 4.6e-6 (rms_phi), of
#: ppo_residual_sosmc_suite2_turning_wide at 6.6e-7 / 1.9e-5 and of recurrent_ppo_residual_sosmc_suite2_inv at
#: 2.2e-6 / 2.4e-6: the default tolerance for all three.
AGENT_NOMINAL_RTOL: dict[str, float] = {}


def nominal_rtol(name: str) -> float:
    """The cross-CPU tolerance of a shipped agent's nominal rms_r and rms_phi."""
    return AGENT_NOMINAL_RTOL.get(name, TORCH_CROSS_CPU_RTOL)

TINY = {
    "ppo": ["--n-envs", "2", "--set", "n_steps=64", "--set", "batch_size=64", "--set", "n_epochs=1"],
    "sac": ["--set", "learning_starts=64", "--set", "batch_size=32"],
    "td3": ["--set", "learning_starts=64", "--set", "batch_size=32"],
}


def _train(tmp_path: Path, *argv: str) -> Path:
    p = argparse.ArgumentParser()
    bt.add_arguments(p)
    args = p.parse_args([*argv, "--no-progress", "--out", str(tmp_path / "run")])
    assert bt.run(args, list(argv)) == 0
    return tmp_path / "run"


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_tiny_training_saves_loads_and_evaluates(tmp_path, algo):
    out = _train(tmp_path, "--algo", algo, "--residual", "sosmc", "--timesteps", "256", "--seed", "1",
                 "--eval-freq", "10000", "--checkpoint-freq", "128", "--save-to", str(tmp_path / "agent"),
                 *TINY[algo])
    for f in ("final.zip", "final.json", "best.zip", "best.json"):
        assert (out / f).exists(), f
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert list((out / "tb").iterdir())  # TensorBoard event files
    meta = json.loads((tmp_path / "agent.json").read_text())
    for key in ("algo", "task", "wrappers", "hyperparams", "seed", "timesteps", "training_wall_time_s",
                "versions", "git_commit", "train_env", "command", "evaluation"):
        assert key in meta, key
    assert meta["algo"] == algo
    assert meta["seed"] == 1
    assert meta["training_timesteps"] >= 256
    assert meta["versions"]["stable_baselines3"]
    assert "--algo " + algo in meta["command"]
    assert Context.from_dict(meta["train_env"]["context"]) == Context()  # the task trained on, as a Context
    assert meta["exposure"] == {"trained_on": ["nominal"], "selected_on": ["nominal"]}  # the leaderboard reads it
    nominal = meta["evaluation"]["nominal"]
    assert nominal["sosmc_g100"]["rms_r"] == pytest.approx(4.0826e-5, rel=1e-3)

    agent = load_agent(tmp_path / "agent.zip")
    assert isinstance(agent, LoadedAgent)
    assert agent.name == "agent"
    assert agent.metadata == meta
    res = evaluate(agent)
    assert not res.diverged
    # the evaluation stored in the metadata is the one of this model: same numbers again. Both are
    # torch inference, but computed in this process on this CPU (training's evaluation and this one),
    # so no cross-CPU rounding enters: a determinism check, tight on purpose.
    assert res.rms_r == pytest.approx(nominal["rms_r"], rel=1e-12)


def test_round_trip_predictions_equal(tmp_path):
    _train(tmp_path, "--algo", "ppo", "--timesteps", "128", "--eval-freq", "100000", *TINY["ppo"])
    from stable_baselines3 import PPO

    model = PPO.load(str(tmp_path / "run" / "final.zip"))
    agent = load_agent(tmp_path / "run" / "final.zip")
    env = agent.wrap_env(RTRobotEnv())
    assert isinstance(env, ResidualAction)
    obs, _ = env.reset(seed=0)
    for _ in range(20):  # torch inference, both in this process on this CPU: bit-equal whatever the CPU
        a1, _ = model.predict(obs, deterministic=True)
        a2, _ = agent.predict(obs)
        np.testing.assert_array_equal(a1, a2)
        obs, *_ = env.step(a1)


def test_resume_from_checkpoint_continues_the_count(tmp_path):
    out = _train(tmp_path, "--algo", "ppo", "--timesteps", "256", "--checkpoint-freq", "128",
                 "--eval-freq", "100000", *TINY["ppo"])
    ckpt = out / "checkpoints" / "model_128_steps.zip"
    assert ckpt.exists()
    p = argparse.ArgumentParser()
    bt.add_arguments(p)
    args = p.parse_args(["--algo", "ppo", "--timesteps", "384", "--resume", str(ckpt), "--eval-freq", "100000",
                         "--no-progress", "--out", str(tmp_path / "resumed"), *TINY["ppo"]])
    assert bt.run(args, []) == 0
    meta = json.loads((tmp_path / "resumed" / "final.json").read_text())
    assert meta["timesteps"] >= 384
    assert meta["resumed_from"] == str(ckpt)
    from stable_baselines3 import PPO

    assert PPO.load(str(tmp_path / "resumed" / "final.zip")).num_timesteps == meta["timesteps"]


def test_direct_agent_uses_scaled_observation(tmp_path):
    _train(tmp_path, "--algo", "ppo", "--residual", "none", "--timesteps", "128", "--eval-freq", "100000",
           *TINY["ppo"])
    agent = load_agent(tmp_path / "run" / "final.zip")
    assert agent.base_alpha is None
    assert not agent.is_residual
    assert isinstance(agent.wrap_env(RTRobotEnv()), ScaledObservation)
    with pytest.raises(ValueError, match="already wrapped with a ResidualAction"):
        agent.wrap_env(ResidualAction(RTRobotEnv()))
    evaluate(agent)  # runs (a barely trained direct agent may well diverge)


def test_base_alpha_reaches_the_residual_base_controller(tmp_path):
    _train(tmp_path, "--algo", "ppo", "--timesteps", "128", "--eval-freq", "100000", *TINY["ppo"])
    agent = load_agent(tmp_path / "run" / "final.zip", base_alpha=0.5)
    assert agent.base_alpha == 0.5
    env = agent.wrap_env(RTRobotEnv())
    assert env.base_controller.alpha == 0.5
    agent.base_alpha = 2.0
    assert agent.wrap_env(RTRobotEnv()).base_controller.alpha == 2.0
    # an already wrapped env is kept, with its base alpha updated
    assert agent.wrap_env(env) is env
    assert env.base_controller.alpha == 2.0


def test_contract_errors(tmp_path):
    with pytest.raises(ValueError, match="Shipped agents"):
        load_agent(tmp_path / "nope")
    (tmp_path / "m.zip").write_bytes(b"")
    with pytest.raises(ValueError, match="No metadata beside the model"):
        load_agent(tmp_path / "m.zip")
    with pytest.raises(ValueError, match="Unknown algorithm"):
        get_hyperparams("dqn", "residual")
    with pytest.raises(ValueError, match="Unknown task"):
        get_hyperparams("ppo", "other")
    assert list_shipped_agents(tmp_path) == []


def test_linear_learning_rate_falls_to_zero_over_the_run(tmp_path):
    """``--set learning_rate="lin_X"`` is the RL Zoo's linear schedule: X at the start, X/2 halfway, 0 at the end,
    and the optimizer's rate at the last update is the schedule's at the progress left then."""
    from sosmc_gym.baselines.hyperparams import learning_rate_value, parse_override

    assert parse_override('learning_rate="lin_3e-4"', "ppo") == ("learning_rate", "lin_3e-4")
    for bad in ('"lin_2"', '"lin_0"', '"lin_nan"', '"lin_"', '"exp_1e-3"'):
        with pytest.raises(SosmcError, match=r'learning_rate must be "lin_<a number > 0 and <= 1>" or a number'):
            parse_override(f"learning_rate={bad}", "ppo")
    schedule = learning_rate_value("lin_3e-4")
    assert [schedule(p) for p in (1.0, 0.5, 0.0)] == pytest.approx([3e-4, 1.5e-4, 0.0], abs=1e-18)
    assert learning_rate_value(1e-3) == 1e-3
    # two rollouts of 2 envs x 64 steps: the updates run at progress left 1/2 and 0
    out = _train(tmp_path, "--algo", "ppo", "--timesteps", "256", "--eval-freq", "100000",
                 "--set", 'learning_rate="lin_1e-3"', *TINY["ppo"])
    meta = json.loads((out / "final.json").read_text())
    assert meta["hyperparams"]["model"]["learning_rate"] == "lin_1e-3"  # recorded as given: the command's value
    from stable_baselines3 import PPO

    model = PPO.load(str(out / "final.zip"))
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4, rel=1e-12)
    assert model.policy.optimizer.param_groups[0]["lr"] == 0.0


def test_hyperparameter_table_is_complete():
    for algo in ("ppo", "sac", "td3"):
        for task in ("residual", "direct"):
            hp = HYPERPARAMS[(algo, task)]
            assert hp["n_envs"] >= 1
            assert "net_arch" in hp["model"]["policy_kwargs"]
    assert HYPERPARAMS[("ppo", "residual")]["n_envs"] > 1  # on-policy: parallel envs


def test_shipped_agents_load_and_evaluate():
    paths = list_shipped_agents()
    if not paths:
        pytest.skip("no shipped agents in sosmc_gym/policies/pretrained/")
    ref = evaluate(AdaptiveSOSMC(gamma=100))
    for path in paths:
        assert path.stat().st_size < 2_000_000, path  # MLP policies: 256 x 256 with its Adam state is 1.8 MB
        agent = load_agent(path.stem)  # by its bare name: the shipped, hash-checked file
        meta = agent.metadata
        # "python -m baselines.train" is the same module before the package layout of commit "layout by
        # role"; the metadata is the agents' provenance and stays as it was written
        assert meta["command"].startswith(("python -m sosmc_gym.baselines.train", "sosmc-gym train",
                                           "python -m baselines.train")), meta["command"]
        res = evaluate(agent)
        stored = meta["evaluation"]["nominal"]
        # torch inference, stored on the training machine and recomputed on this CPU: cross-CPU tolerance
        assert res.diverged == stored["diverged"]
        if not res.diverged:
            assert res.rms_r == pytest.approx(stored["rms_r"], rel=nominal_rtol(path.stem)), path.name
            assert res.rms_phi == pytest.approx(stored["rms_phi"], rel=nominal_rtol(path.stem)), path.name
        if meta["task"] == "residual" and meta["randomize"] is None:
            # torch inference against the reference controller: the margin (11x) dwarfs the 2.4e-4 spread
            assert res.rms_r < ref.rms_r
            assert res.rms_phi < ref.rms_phi


_NOMINAL_IN_CHILD = """
import json
from sosmc_gym import evaluate
from sosmc_gym.policies.agents import list_shipped_agents, load_agent
out = {}
for p in list_shipped_agents():
    res = evaluate(load_agent(p.stem))
    out[p.stem] = [res.rms_r, res.rms_phi]
print(json.dumps(out))
"""


@pytest.mark.slow
@pytest.mark.parametrize(("var", "value"), [("MKL_ENABLE_INSTRUCTIONS", "AVX2"), ("MKL_CBWR", "COMPATIBLE")])
def test_shipped_agents_within_tolerance_on_other_cpu_kernels(var, value):
    """Torch inference on MKL's kernels of another CPU stays within TORCH_CROSS_CPU_RTOL of the stored values."""
    import os
    import subprocess
    import sys

    torch = pytest.importorskip("torch")
    if not torch.backends.mkl.is_available():
        pytest.skip("torch is not built with MKL")
    if not list_shipped_agents():
        pytest.skip("no shipped agents in sosmc_gym/policies/pretrained/")
    env = {k: v for k, v in os.environ.items() if k not in ("MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS")}
    env[var] = value  # the two kernel paths farthest from the training machine's in the benchmark
    out = subprocess.run([sys.executable, "-c", _NOMINAL_IN_CHILD], env=env, capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stderr
    for name, (rms_r, rms_phi) in json.loads(out.stdout.splitlines()[-1]).items():
        stored = load_agent(name).metadata["evaluation"]["nominal"]
        # torch inference on emulated other-CPU kernels against the training machine's numbers
        assert rms_r == pytest.approx(stored["rms_r"], rel=nominal_rtol(name)), name
        assert rms_phi == pytest.approx(stored["rms_phi"], rel=nominal_rtol(name)), name


@pytest.mark.slow
def test_tiny_domain_randomized_training(tmp_path):
    _train(tmp_path, "--algo", "ppo", "--randomize", "--timesteps", "128", "--eval-freq", "100000", *TINY["ppo"])
    meta = json.loads((tmp_path / "run" / "best.json").read_text())
    assert "alpha_0.5" in meta["evaluation"]
    assert meta["randomize"]["ranges"]["alpha"] == [0.4, 2.2]


def _old_direct_training_reward(info: dict, n_steps: int, terminated: bool) -> float:
    """The training reward of the shipped direct agents as the training script's wrappers computed it (before the
    reward became an env option): ``-log1p(c) + control``, minus 16 per remaining step on divergence."""
    import math

    r = -math.log1p(-(info["reward/tracking_r"] + info["reward/tracking_phi"])) + info["reward/control"]
    if terminated:
        r = r - 16.0 * max(0, n_steps - int(info["k"]))
    return r


def test_direct_training_envs_reproduce_the_recorded_training_reward():
    """The table's direct entries pass their reward settings explicitly: the scalar (``--vec dummy``) and native
    training envs give the reward the shipped direct agents trained on, the divergence step included."""
    from sosmc_gym.baselines.hyperparams import TRAIN_ENV_DIRECT

    for algo in ("ppo", "sac", "td3"):
        assert get_hyperparams(algo, "direct")["env"] == TRAIN_ENV_DIRECT
        assert "reward" not in get_hyperparams(algo, "direct")  # the options live in the env kwargs now
    wrappers = bt.wrappers_spec("none", (10.0, 20.0), 100.0)
    env = bt.make_env_fn(wrappers, dict(TRAIN_ENV_DIRECT), False, 0)()
    venv = bt.native_train_env(wrappers, dict(TRAIN_ENV_DIRECT), False, 2, [{}, {}])
    venv.reset(seed=0)
    env.reset(seed=0)
    a = np.array([[1.0, 1.0], [0.0, 0.0]], dtype=np.float32)  # row 0 diverges
    for _ in range(60):
        _, r, _te, _, _info = venv.step(a)
        _, rr, tte, _, ii = env.step(a[0])
        assert r[0] == rr
        assert rr == _old_direct_training_reward(ii, 400, tte)
        if tte:
            break
    assert tte
    assert ii["reward/divergence"] == -16.0 * (400 - ii["k"])


def test_residual_training_envs_keep_the_quadratic_clipped_reward():
    from sosmc_gym.baselines.hyperparams import TRAIN_ENV

    for algo in ("ppo", "sac", "td3"):
        assert get_hyperparams(algo, "residual")["env"] == TRAIN_ENV
    env = bt.make_env_fn(bt.wrappers_spec("sosmc", (10.0, 20.0), 100.0), dict(TRAIN_ENV), False, 0)()
    env.reset(seed=0)
    for _ in range(30):
        _, r, _, _, info = env.step(np.array([0.5, -0.5], dtype=np.float32))
        assert r == -min(-(info["reward/tracking_r"] + info["reward/tracking_phi"]), 20.0)
        assert info["reward/divergence"] == 0.0


@pytest.mark.slow
def test_native_path_is_the_default_and_dummy_keeps_the_old_one(tmp_path):
    """``--vec native`` (default) and ``--vec dummy`` both train; the metadata records the path and n_envs."""
    for vec in ("native", "dummy"):
        argv = ["--algo", "ppo", "--timesteps", "128", "--eval-freq", "100000", *TINY["ppo"]]
        if vec == "dummy":
            argv += ["--vec", "dummy"]
        _train(tmp_path / vec, *argv)
        meta = json.loads((tmp_path / vec / "run" / "final.json").read_text())
        assert meta["vec"] == vec
        assert meta["n_envs"] == meta["hyperparams"]["n_envs"] == 2


def test_native_is_the_default_path_with_its_own_n_envs():
    p = argparse.ArgumentParser()
    bt.add_arguments(p)
    assert p.parse_args([]).vec == "native"
    # the native table: PPO gets more rows, with the table's rollout size (the same update schedule per sample)
    for task in ("residual", "direct"):
        nat, old = get_hyperparams("ppo", task, "native"), get_hyperparams("ppo", task)
        assert nat["n_envs"] >= 64
        assert nat["n_envs"] * nat["model"]["n_steps"] == old["n_envs"] * old["model"]["n_steps"]
        assert get_hyperparams("sac", task, "native")["n_envs"] == get_hyperparams("sac", task)["n_envs"]
    with pytest.raises(ValueError, match="Unknown vec"):
        get_hyperparams("ppo", "residual", "ray")


def test_native_randomized_rows_equal_the_domain_randomization_envs():
    """``--randomize`` on the native path: row i draws what DomainRandomization in env i draws (same seeds),
    so its observations equal the scalar path's bit for bit, the next episode's draw included."""
    from sosmc_gym.baselines.hyperparams import DR_ENV_VARIANTS, TRAIN_ENV

    wrappers = bt.wrappers_spec("sosmc", (10.0, 20.0), 100.0)
    rows = [0, 2]  # the default task and the noisy one
    variants = [dict(DR_ENV_VARIANTS[i]) for i in rows]
    venv = bt.native_train_env(wrappers, dict(TRAIN_ENV), True, len(rows), variants)
    scalars = [bt.make_env_fn(wrappers, {**TRAIN_ENV, **v}, True, 0)() for v in variants]
    obs, _ = venv.reset(seed=5)
    for i, e in enumerate(scalars):
        np.testing.assert_array_equal(obs[i], e.reset(seed=5 + i)[0])
    first = venv.contexts
    a = np.full((len(rows), 2), 0.05, dtype=np.float32)
    for t in range(405):
        obs, r, _, _, info = venv.step(a)
        for i, e in enumerate(scalars):
            o, rr, te, tr, _ = e.step(a[i])
            if te or tr:
                np.testing.assert_array_equal(info["final_obs"][i], o)
                o, _ = e.reset()
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {t}, row {i}")
            assert r[i] == rr
    assert all(c is not f for c, f in zip(venv.contexts, first, strict=True))  # a new draw at the autoreset


def test_timesteps_round_up_to_whole_rollouts_with_a_notice(tmp_path, capsys):
    """``--timesteps 200`` with rollouts of 2 envs x 64 steps trains 256 steps and says so in one line."""
    _train(tmp_path / "a", "--algo", "ppo", "--timesteps", "200", "--eval-freq", "100000", *TINY["ppo"])
    notice = [line for line in capsys.readouterr().out.splitlines() if line.startswith("--timesteps")]
    assert notice == ["--timesteps 200: ppo collects 128 steps at a time (rollouts of 2 envs x n_steps 64), "
                      "so it trains 256 steps"]  # fmt: skip
    meta = json.loads((tmp_path / "a" / "run" / "final.json").read_text())
    assert (meta["timesteps"], meta["requested_timesteps"]) == (256, 200)
    _train(tmp_path / "b", "--algo", "ppo", "--timesteps", "128", "--eval-freq", "100000", *TINY["ppo"])
    assert "--timesteps" not in capsys.readouterr().out  # a whole number of rollouts: no notice
    assert json.loads((tmp_path / "b" / "run" / "final.json").read_text())["timesteps"] == 128
    assert bt.timesteps_per_collection("sac", 1, {"train_freq": 1}) == 1  # off-policy: exact with one env


def test_training_process_uses_numbas_workqueue_layer():
    """A training process keeps numba off OpenMP (its omp layer next to torch's slowed torch down 5-18x)."""
    import subprocess
    import sys

    code = ("import numba; from sosmc_gym.baselines.train import avoid_openmp_clash; avoid_openmp_clash(); "
            "from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv; import numpy as np; "
            "e = RTRobotResidualVectorEnv(2); e.reset(seed=0); e.step(np.zeros((2, 2), dtype=np.float32)); "
            "from sosmc_gym.sim.integrate import bs32_zoh_rows_parallel; "
            "assert numba.config.THREADING_LAYER == 'workqueue', numba.config.THREADING_LAYER")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
