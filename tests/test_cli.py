"""The ``sosmc-gym`` command line, run as a user runs it (subprocesses), plus parser introspection."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sosmc_gym.cli import COMMANDS, HelpFormatter, build_parsers, main
from sosmc_gym.controllers import CONTROLLERS
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.trajectories import TRAJECTORIES

ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy", "MPLBACKEND": "Agg", "COLUMNS": "120"}


def cli(*args: str, cwd: str | None = None) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("sosmc-gym")
    cmd = [exe] if exe else [sys.executable, "-m", "sosmc_gym.cli"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, env=ENV, cwd=cwd, timeout=300, check=False)


# -- help ---------------------------------------------------------------------
def test_top_level_help_lists_every_command():
    out = cli("--help")
    assert out.returncode == 0, out.stderr
    for name, (_, help_text) in COMMANDS.items():
        assert f"    {name}" in out.stdout
        assert " ".join(help_text.split()[:4]) in " ".join(out.stdout.split())
    assert "quick start" in out.stdout


def test_no_arguments_prints_the_help():
    out = cli()
    assert out.returncode == 0
    assert "usage: sosmc-gym" in out.stdout
    assert all(name in out.stdout for name in COMMANDS)


def test_version():
    out = cli("--version")
    assert out.returncode == 0
    assert out.stdout.startswith("sosmc-gym ")


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if a.option_strings and a.default is not argparse.SUPPRESS]


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_has_help_and_a_default_shown(name):
    sub = build_parsers()[1][name]
    fmt = HelpFormatter(f"sosmc-gym {name}")
    for action in _options(sub):
        assert (action.help or "").strip(), f"{name} {action.option_strings} has no help"
        shown = fmt._get_help_string(action) or ""
        assert "default" in shown.lower(), f"{name} {action.option_strings}: no default in {shown!r}"


def test_subcommand_help_shows_defaults_and_examples():
    out = cli("plot", "--help")
    assert out.returncode == 0, out.stderr
    text = " ".join(out.stdout.split())
    assert "--policy NAME" in text
    assert "(default: sosmc)" in text
    assert "(default: episode.png)" in text
    assert "(default: off)" in text  # --rigid
    assert "examples:" in out.stdout
    for name in CONTROLLERS:
        assert name in text  # the valid controllers are listed
    assert "(an integer in 10 .. 400; default: 110)" in text  # --dpi: the checked range is the documented one
    assert "(an integer in 0 .. 4294967295; default: 0)" in text  # --seed


# -- errors ---------------------------------------------------------------------
def test_unknown_command_lists_the_commands():
    out = cli("plott")
    assert out.returncode == 2
    assert "invalid choice: 'plott'" in out.stderr
    assert all(name in out.stderr for name in COMMANDS)


@pytest.mark.parametrize("command", ["plot", "video"])
def test_unknown_controller_lists_the_controllers(command):
    out = cli(command, "--policy", "sosmcc")
    assert out.returncode == 2
    assert f"sosmc-gym {command}: error: Unknown controller 'sosmcc'" in out.stderr
    assert str(sorted(CONTROLLERS)) in out.stderr
    assert "Traceback" not in out.stderr


def test_unknown_trajectory_lists_the_trajectories():
    out = cli("video", "--trajectory", "square")
    assert out.returncode == 2
    assert "Unknown trajectory 'square'" in out.stderr
    assert str(sorted(TRAJECTORIES)) in out.stderr


@pytest.mark.parametrize(
    ("command", "out_file", "valid"),
    [("plot", "fig.txt", "['.png', '.pdf', '.svg']"), ("video", "robot.avi", "['.mp4', '.webm', '.gif', '.png']")],
)
def test_unsupported_output_file_lists_the_formats(tmp_path, command, out_file, valid):
    out = cli(command, "--out", str(tmp_path / out_file))
    assert out.returncode == 2
    assert "Unsupported" in out.stderr
    assert valid in out.stderr
    assert not (tmp_path / out_file).exists()


def test_bad_number_is_an_argparse_error():
    out = cli("video", "--fps", "fast")
    assert out.returncode == 2
    assert "invalid float value: 'fast'" in out.stderr
    assert out.stderr.count("\n") == 1  # one line, no usage block
    assert "expected a number in 1 .. 120 [1/s]" in out.stderr


def test_out_of_range_number_is_one_line_naming_option_and_range():
    out = cli("plot", "--dpi", "100000")
    assert out.returncode == 2
    assert out.stderr == ("sosmc-gym plot: error: argument --dpi: must be an integer in 10 .. 400, got '100000' "
                          "(see 'sosmc-gym plot --help')\n")  # fmt: skip
    assert "Traceback" not in out.stderr


def _usage_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run ``sosmc-gym ARGV`` in this process; assert exit status 2 and one line on stderr; return it."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"sosmc-gym {argv[0]}: error: "), err
    return err


#: Tiny training settings: should a check be missing, the command fails fast instead of training for long.
TINY_TRAIN = ["--timesteps", "64", "--n-envs", "1", "--set", "n_steps=64", "--set", "batch_size=64",
              "--set", "n_epochs=1", "--no-progress"]  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "must_contain"),
    [
        (["plot", "--seed", "-1"], ["argument --seed", "an integer in 0 .. 4294967295", "'-1'"]),
        (["video", "--seed", "-1"], ["argument --seed", "an integer in 0 .. 4294967295"]),
        (["speed", "--steps", "0"], ["argument --steps", "an integer in 1 .. 100000000"]),
        (["speed", "--repeats", "0"], ["argument --repeats", "an integer in 1 .. 100"]),
        (["plot", "--dpi", "100000"], ["argument --dpi", "an integer in 10 .. 400"]),
        (["video", "--size", "100000x100000"], ["argument --size", "W in 200 .. 3840 and H in 166 .. 2160 [px]"]),
        (["video", "--size", "big"], ["argument --size", "e.g. 640x480, got 'big'"]),
        (["video", "--at", "nan"], ["argument --at", "a number in 0 .. 1e6 [s]", "'nan'"]),
        (["video", "--fps", "inf"], ["argument --fps", "a number in 1 .. 120 [1/s]"]),
        (["evaluate", "--gamma", "-5"], ["argument --gamma", "a number in 0 .. 1e6"]),
        (["evaluate", "--alpha", "0"], ["argument --alpha", "a number > 0 and <= 100"]),
        (["plot", "--tau-e", "-0.001"], ["argument --tau-e", "a number > 0 and <= 1 [s]"]),
        (["reproduce", "--out", "x", "--revolutions", "1"], ["argument --revolutions", "0 (skip), or an integer in 2"]),
        (["leaderboard", "--jobs", "0"], ["argument --jobs/-j", "an integer in 1 .. 1024"]),
        (["sweep", "--seeds", "0", "-3"], ["argument --seeds", "an integer in 0 .. 4294967295"]),
        (["sweep", "--grid", "learning_rate=1e-4,-1"],
         ["argument --grid", "learning_rate must be", "or a number > 0 and <= 1, got -1"]),
        (["train", "--set", "no_such_param=1", *TINY_TRAIN],
         ["argument --set", "unknown hyperparameter 'no_such_param'", "Available: [", "'learning_rate'"]),
        (["train", "--set", 'learning_rate="abc"', *TINY_TRAIN],
         ["argument --set", 'learning_rate must be "lin_<a number > 0 and <= 1>" or a number > 0 and <= 1',
          "got 'abc'"]),
        (["train", "--algo", "sac", "--set", "n_epochs=2", "--timesteps", "64", "--no-progress"],
         ["argument --set", "unknown hyperparameter 'n_epochs' for sac", "'learning_starts'"]),
        (["train", "--threads", "0", *TINY_TRAIN], ["argument --threads", "an integer in 1 .. 1024"]),
        (["train", "--device", "bogus", *TINY_TRAIN], ["argument --device", "'bogus'", "cpu, cuda, cuda:N, mps"]),
        (["train", "--eval-freq", "0", *TINY_TRAIN], ["argument --eval-freq", "an integer in 1 .."]),
        (["train", "--checkpoint-freq", "0", *TINY_TRAIN], ["argument --checkpoint-freq", "an integer in 1 .."]),
        (["train", "--scale", "10", "nan", *TINY_TRAIN], ["argument --scale", "a number > 0 and <= 10000"]),
        (["train", "--reward", "cubic", *TINY_TRAIN], ["argument --reward", "'cubic'", "'log', 'quadratic'"]),
        (["train", "--reward-length-scale", "0", *TINY_TRAIN],
         ["argument --reward-length-scale", "a number > 0 and <= 1 [m]", "'0'"]),
        (["train", "--reward-length-scale", "nan", *TINY_TRAIN], ["argument --reward-length-scale", "'nan'"]),
    ],
    ids=lambda v: " ".join(v[:3]) if isinstance(v, list) and v and v[0] in COMMANDS else "",
)
def test_bad_values_are_one_line_usage_errors(tmp_path, monkeypatch, capsys, argv, must_contain):
    monkeypatch.chdir(tmp_path)  # nothing may be written; if it were, not into the checkout
    err = _usage_error(capsys, argv)
    for text in must_contain:
        assert text in err, (text, err)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "argv",
    [["leaderboard", "--out", ""], ["leaderboard", "-o", " "], ["reproduce", "--out", ""], ["plot", "--out", ""],
     ["video", "-o", ""], ["train", "--out", "", *TINY_TRAIN], ["train", "--save-to", "", *TINY_TRAIN],
     ["sweep", "--out", ""]],
    ids=lambda v: " ".join(v[:3]),
)  # fmt: skip
def test_empty_out_is_refused(tmp_path, monkeypatch, capsys, argv):
    """``--out ''`` (an unset shell variable) would write into the current directory."""
    monkeypatch.chdir(tmp_path)
    err = _usage_error(capsys, argv)
    assert "must not be empty" in err
    assert not list(tmp_path.iterdir())


def test_main_returns_the_exit_status_of_help_and_usage_errors(capsys):
    assert main(["plot", "--help"]) == 0
    assert "usage: sosmc-gym plot" in capsys.readouterr().out
    assert main(["plot", "--no-such-option"]) == 2
    assert "unrecognized arguments: --no-such-option" in capsys.readouterr().err


# -- evaluate --gamma -------------------------------------------------------------------------
def test_evaluate_gamma_is_honoured_without_controllers():
    out = cli("evaluate", "--gamma", "5", "--revolutions", "0.5", "--json")
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    adaptive = [r for r in rows if r["policy"] != "computed-torque PD"]
    assert [r["policy"] for r in adaptive] == ["SOSMC gamma=5", "modified SOSMC gamma=5", "Kelly gamma=5"]
    assert all(r["gamma"] == 5.0 for r in adaptive)  # the controllers ran with it, not with 0 or 100


def test_evaluate_gamma_selection_and_refusal():
    from sosmc_gym.commands.evaluate import DEFAULT_SET, jobs_from_args

    def jobs(**kw):
        return jobs_from_args(argparse.Namespace(**{"controller": None, "gamma": None, **kw}))

    assert jobs() == [(label, name, kw) for label, name, kw in DEFAULT_SET]
    assert jobs(gamma=0.5)[0] == ("SOSMC gamma=0.5", "sosmc", {"gamma": 0.5})
    assert len(jobs(gamma=0.5)) == len(DEFAULT_SET) - 1  # SOSMC gamma=0 and gamma=100 become one row
    assert jobs(controller=["kelly", "pd"], gamma=2.0) == [("kelly gamma=2", "kelly", {"gamma": 2.0}), ("pd", "pd", {})]
    with pytest.raises(SosmcError, match=r"--gamma does not apply to \['pd'\]"):
        jobs(controller=["pd"], gamma=2.0)


# -- exit status 3 is the missing optional dependency, and nothing else -------------------------
@pytest.mark.parametrize(
    ("exc", "status", "text"),
    [
        (ModuleNotFoundError("No module named 'matplotlib'", name="matplotlib"), 3, "pip install 'sosmc-gym[plots]'"),
        (ModuleNotFoundError("No module named 'ray.tune'", name="ray.tune"), 3, "pip install 'sosmc-gym[ray]'"),
        (ModuleNotFoundError("No module named 'my_policy_dep'", name="my_policy_dep"), 2, "not a dependency of"),
        (ModuleNotFoundError("No module named 'x'"), 2, "not a dependency of"),  # no name
    ],
)
def test_only_a_missing_optional_dependency_exits_with_3(monkeypatch, capsys, exc, status, text):
    import sosmc_gym.commands.evaluate as ev

    def boom(args):
        raise exc

    monkeypatch.setattr(ev, "run", boom)
    assert main(["evaluate"]) == status
    err = capsys.readouterr().err
    assert text in err
    assert err.count("\n") == 1


def test_dependency_not_installed_exits_with_3_and_a_bug_is_not_hidden(monkeypatch, capsys):
    from gymnasium.error import DependencyNotInstalled

    import sosmc_gym.commands.evaluate as ev

    def missing(args):
        raise DependencyNotInstalled("pygame is not installed, run `pip install \"sosmc-gym[render]\"`")

    monkeypatch.setattr(ev, "run", missing)
    assert main(["evaluate"]) == 3
    assert "sosmc-gym[render]" in capsys.readouterr().err

    def bug(args):
        raise ModuleNotFoundError("No module named 'sosmc_gym.nope'", name="sosmc_gym.nope")

    monkeypatch.setattr(ev, "run", bug)
    with pytest.raises(ModuleNotFoundError):
        main(["evaluate"])


# -- --policy module with a syntax error ----------------------------------------------------------
def test_policy_module_with_a_syntax_error_is_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "broken_policy_mod.py").write_text("def act(obs:\n    return obs\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    err = _usage_error(capsys, ["leaderboard", "--policy", "broken_policy_mod:act", "--no-progress", "--no-agents",
                                "--no-ilc", "-s", "nominal"])
    assert "cannot import module 'broken_policy_mod' of policy 'broken_policy_mod:act'" in err
    assert "broken_policy_mod.py, line 1" in err
    for command in ("plot", "video"):  # they take controller names only
        err = _usage_error(capsys, [command, "--policy", "broken_policy_mod:act"])
        assert "Unknown controller 'broken_policy_mod:act'" in err


# -- end to end -------------------------------------------------------------------
def test_plot_end_to_end(tmp_path):
    out = cli("plot", "--policy", "sosmc_modified", "--revolutions", "0.5", "--dpi", "40", "--out", "figs/ep.png",
              cwd=str(tmp_path))
    assert out.returncode == 0, out.stderr
    png = tmp_path / "figs" / "ep.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "rms_r = " in out.stdout
    assert f"wrote {os.path.join('figs', 'ep.png')}" in out.stdout


def test_video_snapshot_png(tmp_path):
    out = cli("video", "--revolutions", "0.5", "--at", "0.5", "--out", "robot.png", cwd=str(tmp_path))
    assert out.returncode == 0, out.stderr
    import numpy as np
    from PIL import Image

    from sosmc_gym import RTRobotEnv
    from sosmc_gym.envs.rendering import COLORS, RTRobotRenderer

    with Image.open(tmp_path / "robot.png") as im:
        frame = np.asarray(im.convert("RGB"))
    assert frame.shape == (480, 640, 3)
    ren = RTRobotRenderer(RTRobotEnv(n_revolutions=0.5))  # same geometry as the command's
    r, c = ren.pixel(0.5, 0.25)  # at t = 0.5 s the effector is at the top of the circle
    patch = frame[r - 3 : r + 4, c - 3 : c + 4]
    assert np.any(np.all(patch == np.array(COLORS["effector"]), axis=-1))
    bad = cli("video", "--revolutions", "0.5", "--at", "9", "--out", "late.png", cwd=str(tmp_path))
    assert bad.returncode == 2
    assert "--at must lie within the episode, 0 .. 1 s" in bad.stderr


def test_video_end_to_end_gif(tmp_path):
    out = cli("video", "--revolutions", "0.25", "--fps", "20", "--size", "320x240", "--out", "robot.gif",
              cwd=str(tmp_path))
    assert out.returncode == 0, out.stderr
    from PIL import Image

    with Image.open(tmp_path / "robot.gif") as im:
        assert im.size == (320, 240)
        # 0.5 s at 20 fps: 11 frames (k = 0, 5, ..., 50, the last sample included), then the last
        # one held 0.5 s (Pillow merges the repeated frames into one longer frame)
        durations = []
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(im.info["duration"])
    assert len(durations) == 11
    assert sum(durations) == 21 * 50  # ms
    assert "21 frames" in out.stdout


# -- train: one run per --out ------------------------------------------------------------------
def _fake_run(folder: Path) -> dict[str, bytes]:
    """A run folder as a finished training leaves it (the file contents do not matter here)."""
    files = {"best.zip": b"best", "best.json": b"{}", "final.zip": b"final", "final.json": b"{}",
             "checkpoints/model_64_steps.zip": b"ckpt", "tb/events": b"tb"}  # fmt: skip
    for name, data in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    return files


def _contents(folder: Path) -> dict[str, bytes]:
    """The files in ``folder``, without the claim's bookkeeping (``.lock``, ``.incomplete``)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file() and not p.name.startswith(".")}  # fmt: skip


def test_train_refuses_an_out_that_holds_a_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    files = _fake_run(run)
    err = _usage_error(capsys, ["train", "--out", str(run), *TINY_TRAIN])
    assert f"--out {str(run)!r} already holds a run (best.json, best.zip, checkpoints, final.json, final.zip" in err
    assert "--resume CHECKPOINT" in err
    assert "--force" in err
    assert _contents(run) == files  # untouched
    (tmp_path / "file").write_text("x")
    assert "is not a directory" in _usage_error(capsys, ["train", "--out", "file", *TINY_TRAIN])


def test_train_refuses_an_out_another_training_is_writing(tmp_path, monkeypatch, capsys):
    from sosmc_gym.baselines.train import claim_run_dir

    monkeypatch.chdir(tmp_path)
    with claim_run_dir(tmp_path / "run"):  # a training is running there
        for extra in ([], ["--force"]):
            err = _usage_error(capsys, ["train", "--out", "run", *extra, *TINY_TRAIN])
            assert "is being written by another run" in err
        assert _contents(tmp_path / "run") == {}  # nothing written
    with claim_run_dir(tmp_path / "run") as claim:  # free again once the claim ends
        assert claim.path == tmp_path / "run"


def test_claim_run_dir_force_replaces_only_the_run(tmp_path):
    from sosmc_gym.baselines.train import claim_run_dir

    run = tmp_path / "run"
    run.mkdir()
    _fake_run(run)
    (run / "notes.txt").write_text("mine")
    with claim_run_dir(run, force=True) as claim:
        assert claim.replaced == "result"
        assert _contents(run) == {"notes.txt": b"mine"}  # no checkpoint or best model of the old run is left


def test_claim_run_dir_resume_continues_only_its_own_run(tmp_path):
    from sosmc_gym.baselines.train import claim_run_dir

    run, other = tmp_path / "run", tmp_path / "other"
    run.mkdir()
    files = _fake_run(run)
    with claim_run_dir(run, resume=run / "checkpoints" / "model_64_steps.zip"):
        assert _contents(run) == files  # continued: nothing deleted
    other.mkdir()
    (other / "best.zip").write_bytes(b"x")
    with pytest.raises(SosmcError, match="already holds a run"):
        claim_run_dir(other, resume=run / "checkpoints" / "model_64_steps.zip")  # a checkpoint of another run
    with claim_run_dir(tmp_path / "new", resume=run / "checkpoints" / "model_64_steps.zip") as claim:
        assert claim.replaced == ""  # a new folder for the continued run


def test_claim_run_dir_replaces_the_partial_folder_of_a_dead_training(tmp_path):
    """A training killed mid-run (a sweep worker, SIGKILL) leaves its ``.incomplete`` marker: a retry
    into the same folder needs no --force and starts clean."""
    from sosmc_gym.baselines.train import claim_run_dir

    from sosmc_gym.files import INCOMPLETE_NAME

    run = tmp_path / "run"
    run.mkdir()
    _fake_run(run)
    (run / INCOMPLETE_NAME).write_text('{"pid": 1, "files": ["run.json"]}')  # its lock died with it
    (run / "run.json").write_text("{}")
    with claim_run_dir(run) as claim:
        assert claim.replaced == "incomplete"
        assert _contents(run) == {}


@pytest.mark.slow
def test_train_twice_into_one_out_end_to_end(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    monkeypatch.chdir(tmp_path)
    argv = ["train", "--out", "run", "--eval-freq", "100000", "--checkpoint-freq", "64", *TINY_TRAIN]
    assert main(argv) == 0
    first = _contents(tmp_path / "run")
    assert "checkpoints/model_64_steps.zip" in first
    assert main(argv) == 2
    assert _contents(tmp_path / "run") == first
    assert main([*argv, "--timesteps", "128", "--resume", "run/checkpoints/model_64_steps.zip"]) == 0
    assert "checkpoints/model_128_steps.zip" in _contents(tmp_path / "run")
    assert main([*argv, "--force", "--seed", "3"]) == 0
    after = _contents(tmp_path / "run")
    assert sorted(k for k in after if k.startswith("checkpoints/")) == ["checkpoints/model_64_steps.zip"]
    assert json.loads(after["best.json"])["seed"] == 3
