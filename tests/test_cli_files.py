"""Issue 30, files and failures of ``sweep``, ``train``, ``plot`` and ``video``: one line, the right exit status,
nothing written in the wrong place.

- ``sweep``: the local backend is the default; ``--backend ray`` without Ray stops before anything is written;
  an empty ``--grid`` value is refused, not dropped.
- ``train``: a truncated ``--resume`` checkpoint is named in one line; a full disk ends with the one-line error
  (no TensorBoard thread traceback).
- ``plot --out`` / ``video --out``: an existing file is refused unless ``--force``; a failed write leaves no file
  at the target and no temporary file.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sosmc_gym.cli import build_parsers, main

ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy", "MPLBACKEND": "Agg", "COLUMNS": "120"}


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def _run_python(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, cwd=str(cwd),
                          timeout=600, check=False)  # fmt: skip


# -- sweep ---------------------------------------------------------------------------------------------------
def test_sweep_runs_on_the_local_backend_by_default():
    _, parsers = build_parsers(["sweep"])
    assert parsers["sweep"].parse_args([]).backend == "local"
    import inspect

    from sosmc_gym.bench.sweep import run_sweep

    assert inspect.signature(run_sweep).parameters["backend"].default == "local"


def test_sweep_on_ray_without_ray_is_one_line_and_writes_nothing(tmp_path):
    """Ray blocked (as on a README install): exit 3 (a missing optional dependency), no spec.json, and a rerun
    (with or without --resume) says the same, not 'already holds a sweep'."""
    out = tmp_path / "sw"
    code = ("import sys; sys.modules['ray'] = None\n"  # import ray fails, as without the extra
            "from sosmc_gym.cli import main\n"
            f"sys.exit(main(['sweep', '--backend', 'ray', '--seeds', '0', '--timesteps', '1000', '--out', {str(out)!r}"
            "] + sys.argv[1:]))\n")  # fmt: skip
    for extra in ([], ["--resume"]):
        res = subprocess.run([sys.executable, "-c", code, *extra], capture_output=True, text=True, env=ENV,
                             cwd=str(tmp_path), timeout=300, check=False)  # fmt: skip
        assert res.returncode == 3, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1, res.stderr
        assert "needs Ray" in lines[0]
        assert "sosmc-gym[ray]" in lines[0]
        assert "Traceback" not in res.stderr
        assert res.stdout == ""
        assert not out.exists()


@pytest.mark.parametrize("command", ["leaderboard", "reproduce"])
def test_the_ray_backend_without_ray_is_one_line_before_anything_runs(tmp_path, command):
    """``leaderboard`` and ``reproduce`` with ``--backend ray`` and Ray blocked: exit 3, one line naming the extra,
    nothing written, no policy built and no episode run first (before: a traceback, exit 1, after the policies
    were built)."""
    out = tmp_path / "out"
    code = ("import sys; sys.modules['ray'] = None\n"
            "from sosmc_gym.cli import main\n"
            f"sys.exit(main([{command!r}, '--backend', 'ray', '--no-progress', '--out', {str(out)!r}]))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, cwd=str(tmp_path),
                         timeout=300, check=False)  # fmt: skip
    assert res.returncode == 3, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "needs Ray" in lines[0] and "sosmc-gym[ray]" in lines[0]
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_run_sweep_on_ray_without_ray_writes_nothing(tmp_path, monkeypatch):
    from gymnasium.error import DependencyNotInstalled

    from sosmc_gym.bench.sweep import SweepSpec, run_sweep

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(DependencyNotInstalled, match="needs Ray"):
        run_sweep(SweepSpec(seeds=(0,), timesteps=1000), tmp_path / "sw", backend="ray")
    assert not (tmp_path / "sw").exists()


@pytest.mark.parametrize(("axis", "which"), [("learning_rate=1e-4,", "value 2 of 2"), ("lr=1e-4,", "value 2 of 2"),
                                             ("learning_rate=1e-4,,3e-4", "value 2 of 3"),
                                             ("delay=,1", "value 1 of 2")])  # fmt: skip
def test_sweep_grid_refuses_an_empty_value(axis, which, capsys):
    _, parsers = build_parsers(["sweep"])  # the option's parse (the sweep is never started)
    with pytest.raises(SystemExit) as exc:
        parsers["sweep"].parse_args(["--grid", axis])
    assert exc.value.code == 2
    err = _one_line(capsys)
    assert "argument --grid" in err
    assert f"grid axis {axis!r}: {which} is empty" in err


def test_parse_grid_axis_keeps_every_value_or_refuses():
    from sosmc_gym.bench.sweep.spec import parse_grid_axis
    from sosmc_gym.errors import SosmcError

    assert parse_grid_axis("learning_rate=1e-4, 3e-4") == ("learning_rate", (1e-4, 3e-4))
    with pytest.raises(SosmcError, match="value 3 of 3 is empty"):
        parse_grid_axis("n_epochs=5,10, ")


# -- train ---------------------------------------------------------------------------------------------------
TINY_PPO = ["--algo", "ppo", "--n-envs", "2", "--set", "n_steps=64", "--set", "batch_size=64", "--set", "n_epochs=1",
            "--eval-freq", "10000", "--checkpoint-freq", "10000", "--no-progress"]  # fmt: skip


def test_train_resume_from_a_truncated_zip_names_the_file(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    import io

    import gymnasium as gym
    from stable_baselines3 import PPO

    buf = io.BytesIO()
    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=64, device="cpu").save(buf)  # a whole SB3 zip
    data = buf.getvalue()
    cut = tmp_path / "model_64_steps.zip"
    cut.write_bytes(data[: len(data) // 2])  # a checkpoint cut short (a killed save, a full disk)
    out = tmp_path / "run"
    assert main(["train", *TINY_PPO, "--timesteps", "128", "--resume", str(cut), "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert f"--resume checkpoint {str(cut)!r}: not a zip file" in err
    assert "truncated" in err
    assert not out.exists()  # refused before the run folder is claimed


# a full disk for TensorBoard: the writer thread's record writes fail with ENOSPC after ``K`` writes
ENOSPC_TRAIN = """
import errno, sys
from tensorboard.summary.writer import record_writer

real, calls = record_writer.RecordWriter.write, [0]


def write(self, data):
    calls[0] += 1
    if calls[0] > {k}:
        raise OSError(errno.ENOSPC, "No space left on device")
    return real(self, data)


record_writer.RecordWriter.write = write
{entry}

sys.exit(main([{command}*{argv!r}, "--timesteps", "256", "--out", "run"]))
"""
CLI_TRAIN = ("from sosmc_gym.cli import main", '"train", ', "sosmc-gym train")
MODULE_TRAIN = ("from sosmc_gym.baselines.train import main", "", "python -m sosmc_gym.baselines.train")


@pytest.mark.parametrize(("k", "how"), [(0, CLI_TRAIN), (4, CLI_TRAIN), (0, MODULE_TRAIN)],
                         ids=["full-at-start", "filled-midway", "module-entry"])  # fmt: skip
def test_train_on_a_full_disk_ends_with_the_one_line_error(tmp_path, k, how):
    pytest.importorskip("stable_baselines3")
    entry, command, prog = how
    res = _run_python(ENOSPC_TRAIN.format(k=k, argv=TINY_PPO, entry=entry, command=command), tmp_path)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert "Exception in thread" not in res.stderr
    assert res.stderr.strip().splitlines() == [f"{prog}: error: No space left on device"]


def test_only_the_tensorboard_threads_oserror_is_kept_off_stderr(monkeypatch):
    """Inside the block a TensorBoard writer thread's OSError is collected, not printed; any other thread's
    error reaches the previous hook as before; the hook is restored after the block."""
    import threading

    from sosmc_gym.baselines import train as bt

    printed: list[BaseException] = []
    monkeypatch.setattr(threading, "excepthook", lambda info: printed.append(info.exc_value))
    previous = threading.excepthook

    class Fails(threading.Thread):
        def run(self):
            raise OSError(errno.ENOSPC, "No space left on device")

    class TensorBoardWriter(Fails):  # stands for tensorboard's _AsyncWriterThread
        __module__ = "tensorboard.summary.writer.event_file_writer"

    with bt.tensorboard_errors_in_main_thread() as caught:
        for cls in (TensorBoardWriter, Fails):
            t = cls()
            t.start()
            t.join()
    assert threading.excepthook is previous
    assert [str(e) for e in caught] == ["[Errno 28] No space left on device"]
    assert [str(e) for e in printed] == ["[Errno 28] No space left on device"]  # the other thread's


# -- plot and video --out ------------------------------------------------------------------------------------
PLOT = ["plot", "--revolutions", "0.5", "--dpi", "30"]
VIDEO_GIF = ["video", "--revolutions", "0.25", "--fps", "10", "--size", "320x240"]
VIDEO_PNG = ["video", "--revolutions", "0.25", "--at", "0.1", "--size", "320x240"]
CASES = {"plot": (PLOT, "ep.png"), "video-gif": (VIDEO_GIF, "robot.gif"), "video-png": (VIDEO_PNG, "robot.png")}


def _listing(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


@pytest.mark.parametrize("case", list(CASES))
def test_out_refuses_an_existing_file_unless_forced(case, tmp_path, capsys):
    pytest.importorskip("matplotlib" if case == "plot" else "PIL")
    argv, name = CASES[case]
    target = tmp_path / name
    target.write_bytes(b"keep me")
    assert main([*argv, "--out", str(target)]) == 2
    err = _one_line(capsys)
    assert f"--out {str(target)!r} exists" in err
    assert "--force" in err
    assert target.read_bytes() == b"keep me"
    assert main([*argv, "--out", str(target), "--force"]) == 0
    assert target.read_bytes()[:4] == (b"GIF8" if case == "video-gif" else b"\x89PNG")
    assert _listing(tmp_path) == [name]  # no temporary file left beside it


def test_video_refuses_the_gif_it_would_write_instead_of_an_mp4(tmp_path, capsys, monkeypatch):
    pytest.importorskip("PIL")
    from sosmc_gym.envs import rendering

    monkeypatch.setattr(rendering, "ffmpeg_available", lambda: False)
    (tmp_path / "robot.gif").write_bytes(b"keep me")
    assert main([*VIDEO_GIF, "--out", str(tmp_path / "robot.mp4")]) == 2
    assert f"--out {str(tmp_path / 'robot.gif')!r} exists" in _one_line(capsys)
    assert (tmp_path / "robot.gif").read_bytes() == b"keep me"


def test_video_window_takes_no_force(capsys):
    assert main(["video", "--window", "--force"]) == 2
    assert "--window writes none" in _one_line(capsys)


def _disk_full(*_: object, **__: object) -> None:
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_plot_that_fails_midway_leaves_no_file(tmp_path, capsys, monkeypatch):
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    def savefig(self, fname, *args, **kwargs):  # writes part of the file, then the disk is full
        if hasattr(fname, "write"):
            fname.write(b"\x89PNG\r\n\x1a\n partial")
        else:
            Path(fname).write_bytes(b"\x89PNG\r\n\x1a\n partial")
        _disk_full()

    monkeypatch.setattr(Figure, "savefig", savefig)
    (tmp_path / "figs").mkdir()
    assert main([*PLOT, "--out", str(tmp_path / "figs" / "ep.png")]) == 2
    assert "No space left on device" in _one_line(capsys)
    assert _listing(tmp_path) == ["figs"]


@pytest.mark.parametrize("case", ["video-gif", "video-mp4"])
def test_a_video_that_fails_midway_leaves_no_file(case, tmp_path, capsys, monkeypatch):
    pytest.importorskip("PIL")
    from sosmc_gym.envs import rendering

    if case == "video-mp4" and not rendering.ffmpeg_available():
        pytest.skip("no ffmpeg encoder (imageio-ffmpeg)")
    real, frames = rendering.VideoWriter.append, []

    def append(self, frame):  # five frames reach the file, then the disk is full
        if len(frames) >= 5:
            _disk_full()
        frames.append(1)
        real(self, frame)

    monkeypatch.setattr(rendering.VideoWriter, "append", append)
    name = "robot.gif" if case == "video-gif" else "robot.mp4"
    assert main([*VIDEO_GIF, "--out", str(tmp_path / name)]) == 2
    assert "No space left on device" in _one_line(capsys)
    assert _listing(tmp_path) == []


def test_a_png_frame_that_fails_midway_leaves_no_file(tmp_path, capsys, monkeypatch):
    pytest.importorskip("PIL")
    from PIL import Image

    def save(self, fp, *args, **kwargs):  # writes part of the picture, then the disk is full
        if hasattr(fp, "write"):
            fp.write(b"\x89PNG\r\n\x1a\n partial")
        else:
            Path(fp).write_bytes(b"\x89PNG\r\n\x1a\n partial")
        _disk_full()

    monkeypatch.setattr(Image.Image, "save", save)
    assert main([*VIDEO_PNG, "--out", str(tmp_path / "robot.png")]) == 2
    assert "No space left on device" in _one_line(capsys)
    assert _listing(tmp_path) == []


def test_a_write_that_fails_at_the_end_leaves_no_temporary_file(tmp_path, capsys, monkeypatch):
    """The disk fills while the finished bytes are made durable (fsync of the temporary file beside --out)."""
    pytest.importorskip("PIL")
    from sosmc_gym.files import TMP_SUFFIX

    real = os.fsync

    def fsync(fd):
        if any(p.name.endswith(TMP_SUFFIX) for p in tmp_path.iterdir()):
            _disk_full()
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    assert main([*VIDEO_PNG, "--out", str(tmp_path / "robot.png")]) == 2
    assert "No space left on device" in _one_line(capsys)
    assert _listing(tmp_path) == []
