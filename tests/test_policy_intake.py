"""How ``sosmc-gym leaderboard --policy`` takes a user's policy (issue 30).

- ``--policy mymodule:act`` finds ``./mymodule.py`` from the folder that holds it (the console script does not
  put the working directory on the import path), with the example of ``docs/leaderboard.md`` as written;
- a ``vecnormalize.pkl`` the user never named, lying beside a named model zip, is read as data only: a payload
  in it never runs (``leaderboard --policy`` and ``plot --policy``);
- the processes a policy starts end with the command (the caller's pipe closes);
- the same ``--policy`` given twice is ranked once; ``--context`` takes a file whose name has spaces.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from sosmc_gym.cli import main

ROOT = Path(__file__).resolve().parents[1]
TINY = ["-s", "nominal", "--no-agents", "--no-ilc", "--no-plots", "--no-progress"]
SOSMC_GYM = Path(sys.executable).with_name("sosmc-gym")  # the console script of this environment


def _console_script() -> list[str]:
    if not SOSMC_GYM.is_file():
        pytest.skip("the sosmc-gym console script is not installed beside this interpreter")
    return [str(SOSMC_GYM)]


def _clean_env() -> dict[str, str]:
    """The environment without PYTHONPATH: the working directory must come onto the import path by itself."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def _report(out: Path) -> dict:
    return json.loads((out / "leaderboard.json").read_text())


def _labels(out: Path) -> list[str]:
    return [p["label"] for p in _report(out)["policies"]]


# ---------------------------------------------------------------------------
# 1. module:callable from the working directory, the docs' example as written


def docs_example_module() -> str:
    """The ``# mymodule.py`` block of docs/leaderboard.md."""
    text = (ROOT / "docs" / "leaderboard.md").read_text()
    blocks = re.findall(r"```python\n(# mymodule\.py\n.*?)```", text, flags=re.S)
    assert len(blocks) == 1, "docs/leaderboard.md must hold one '# mymodule.py' example"
    return blocks[0]


@pytest.mark.parametrize("jobs", ["1", "2"], ids=["in-process", "workers"])
def test_the_docs_module_policy_runs_from_its_folder(tmp_path, jobs):
    """``sosmc-gym leaderboard --policy mymodule:act`` in the folder of ``mymodule.py`` (the docs' file)."""
    (tmp_path / "mymodule.py").write_text(docs_example_module())
    cmd = [*_console_script(), "leaderboard", "--policy", "mymodule:act", "--policy", "mymodule:make_policy",
           *TINY, "-j", jobs, "--out", "res"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=tmp_path, env=_clean_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = _report(tmp_path / "res")
    mine = {p["label"]: p for p in report["policies"] if p["label"].startswith("mymodule:")}
    assert sorted(mine) == ["mymodule:act", "mymodule:make_policy"]
    for label, p in mine.items():
        runs = [r for entry in p["scenarios"].values() for r in entry["runs"]]
        assert runs, label
        assert [(r["error"], r["diverged"]) for r in runs] == [("", False)] * len(runs), (label, runs)


def test_resolve_callable_leaves_the_import_path_as_it_was(tmp_path, monkeypatch):
    from sosmc_gym.bench.leaderboard.policies import resolve_callable

    name = f"intake_mod_{os.getpid()}"
    (tmp_path / f"{name}.py").write_text("def act(obs):\n    return [0.0, 0.0]\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, name, raising=False)
    before = list(sys.path)
    assert resolve_callable(f"{name}:act")([0.0] * 14) == [0.0, 0.0]
    assert sys.path == before


# ---------------------------------------------------------------------------
# 2. a vecnormalize.pkl nobody named is never unpickled with code


class _Touch:
    """Unpickling this creates the file ``path`` (what a malicious pickle could do, harmlessly)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


@pytest.fixture(scope="module")
def plain_model(tmp_path_factory):
    """An untrained PPO on the residual id (no sosmc-gym metadata), saved as a plain SB3 model zip."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    folder = tmp_path_factory.mktemp("plain")
    venv = make_vec_env("RTRobotResidual-v0", n_envs=1, seed=0)
    PPO("MlpPolicy", venv, n_steps=64, batch_size=32, seed=0, device="cpu").save(folder / "model")
    venv.close()
    return folder / "model.zip"


@pytest.fixture
def model_with_evil_vecnormalize(plain_model, tmp_path):
    """A copy of the plain model with a ``vecnormalize.pkl`` beside it whose payload creates ``PAYLOAD_RAN``."""
    model = tmp_path / "models" / "model.zip"
    model.parent.mkdir()
    model.write_bytes(plain_model.read_bytes())
    marker = tmp_path / "PAYLOAD_RAN"
    (model.parent / "vecnormalize.pkl").write_bytes(pickle.dumps(_Touch(marker)))
    return model, marker


def test_the_planted_vecnormalize_payload_is_live(model_with_evil_vecnormalize):
    """Control: a plain ``pickle.load`` of the planted file runs its payload, so the tests below can fail."""
    model, marker = model_with_evil_vecnormalize
    with (model.parent / "vecnormalize.pkl").open("rb") as fh:
        pickle.load(fh)
    assert marker.exists()


@pytest.mark.parametrize("command", ["leaderboard", "plot"])
def test_an_unnamed_vecnormalize_beside_a_model_never_runs_code(model_with_evil_vecnormalize, tmp_path, capsys,
                                                                  command):  # fmt: skip
    model, marker = model_with_evil_vecnormalize
    out = tmp_path / ("res" if command == "leaderboard" else "agent.png")
    argv = ["--policy", str(model), "--out", str(out)]
    code = main([command, *argv, *TINY, "-j", "1"] if command == "leaderboard" else [command, *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert not marker.exists(), "the vecnormalize.pkl's payload ran"
    assert code == 2
    assert len(err) == 1, err
    assert "vecnormalize.pkl" in err[0]
    assert "refused" in err[0]
    assert not out.exists()


def test_a_real_vecnormalize_is_still_applied(plain_model, tmp_path):
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from sosmc_gym.policies import agents

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("RTRobotResidual-v0")]))
    venv.obs_rms.mean[:] = np.arange(26) * 0.1
    venv.obs_rms.var[:] = 4.0
    venv.reset()
    model = tmp_path / "model.zip"
    model.write_bytes(plain_model.read_bytes())
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    venv.close()
    norm = agents.load_sb3_artefact(model).obs_normalization
    assert norm is not None
    assert np.allclose(norm.mean, venv.obs_rms.mean)
    assert np.allclose(norm.var, venv.obs_rms.var)
    assert (norm.epsilon, norm.clip_obs) == (venv.epsilon, venv.clip_obs)


# ---------------------------------------------------------------------------
# 3. the processes a policy starts end with the command


SPAWNING = """
import os, subprocess, sys

PIDS = os.environ["SOSMC_TEST_PIDS"]


def _spawn(kind):
    p = subprocess.Popen(["sleep", "300"])
    with open(os.path.join(PIDS, f"{kind}-{os.getpid()}-{p.pid}"), "w"):
        pass


def make_policy():
    _spawn("factory")
    return lambda obs: [0.0, 0.0]


_STARTED = []


def act(obs):
    if not _STARTED:
        _STARTED.append(1)
        _spawn("act")
    return [0.0, 0.0]
"""


def _gone(pid: int) -> bool:
    """True if the process ``pid`` has ended (no such process, or a zombie nobody has reaped yet)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat[stat.rindex(")") + 2] == "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("jobs", ["1", "2"], ids=["in-process", "workers"])
def test_a_policys_child_processes_end_with_the_leaderboard(tmp_path, jobs):
    name = f"spawning_policies_{os.getpid()}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(SPAWNING))
    pids = tmp_path / "pids"
    pids.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
           "SOSMC_TEST_PIDS": str(pids)}  # fmt: skip
    cmd = [*_console_script(), "leaderboard", "--policy", f"{name}:make_policy", "--policy", f"{name}:act", *TINY,
           "-j", jobs, "--out", "res"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    started: list[int] = []
    try:
        _, err = proc.communicate(timeout=600)  # a hang guard only: it returns once no process holds the pipes
        started = [int(p.name.rsplit("-", 1)[1]) for p in pids.iterdir()]
        assert proc.returncode == 0, err
        kinds = {p.name.split("-")[0] for p in pids.iterdir()}
        assert kinds == {"factory", "act"}, kinds  # the test really started children, from both callables
        left = [pid for pid in started if not _gone(pid)]
        assert left == [], f"child processes of the policies outlived the leaderboard: {left}"
    finally:
        for p in pids.iterdir():  # whatever the code under test left running (first: they hold the pipes)
            with contextlib.suppress(ProcessLookupError, PermissionError, ValueError):
                os.kill(int(p.name.rsplit("-", 1)[1]), signal.SIGKILL)
        proc.kill()
        proc.communicate()


def test_ending_children_ends_what_the_block_started_and_nothing_else():
    from sosmc_gym.bench.backends import ending_children

    if not Path(f"/proc/{os.getpid()}/task").is_dir():
        pytest.skip("needs /proc (Linux)")
    before = subprocess.Popen(["sleep", "300"])
    try:
        with ending_children():
            inside = subprocess.Popen(["sleep", "300"])
            leader = subprocess.Popen(["sleep", "300"], start_new_session=True)
        assert inside.poll() is not None or _gone(inside.pid)
        assert leader.poll() is not None or _gone(leader.pid)
        assert before.poll() is None  # started before the block: not the block's to end
    finally:
        before.kill()
        before.wait()


# ---------------------------------------------------------------------------
# 4. the same policy twice; a context file whose name has spaces


def test_the_same_module_policy_twice_is_ranked_once(tmp_path, monkeypatch, capsys):
    name = f"twice_mod_{os.getpid()}"
    (tmp_path / f"{name}.py").write_text("def act(obs):\n    return [0.0, 0.0]\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, name, raising=False)
    assert main(["leaderboard", "--policy", f"{name}:act", "--policy", f"{name}:act", *TINY, "-j", "1",
                 "--out", "res"]) == 0  # fmt: skip
    err = " ".join(capsys.readouterr().err.split())
    assert f"--policy '{name}:act' given twice: ranked once" in err
    assert _labels(tmp_path / "res").count(f"{name}:act") == 1


def test_the_same_model_file_twice_is_ranked_once(plain_model, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(plain_model.parent)
    out = tmp_path / "res"
    assert main(["leaderboard", "--policy", str(plain_model), "--policy", "model.zip", *TINY, "-j", "1",
                 "--out", str(out)]) == 0  # fmt: skip
    err = " ".join(capsys.readouterr().err.split())
    assert f"--policy 'model.zip' given twice (the same file as --policy '{plain_model}'): ranked once" in err
    assert [label for label in _labels(out) if "model" in label] == ["SB3 model"]


def test_leaderboard_context_takes_a_file_whose_name_has_spaces(tmp_path, capsys):
    from sosmc_gym.sim.context import Context

    ctx = tmp_path / "my heavy  task.json"
    ctx.write_text(Context.from_alpha(2.0).to_json())
    out = tmp_path / "res"
    assert main(["leaderboard", "--context", str(ctx), *TINY[2:], "-j", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    report = _report(out)
    assert {name for p in report["policies"] for name in p["scenarios"]} == {"my heavy  task"}
