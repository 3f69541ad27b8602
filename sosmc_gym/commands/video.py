"""``sosmc-gym video``: watch a reference controller drive the RT-robot (mp4, GIF or a window)."""

from __future__ import annotations

import argparse
import io
import math
import os
import shutil
import sys
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ..argtypes import SizeType, float_range, nonempty_path
from ..envs.rendering import HEADER, HEIGHT, WIDTH
from ..errors import SosmcError
from ..files import TMP_SUFFIX
from .plot import add_episode_arguments, check_new_output, episode_from_args, write_output

EXAMPLES = """\
examples:
  sosmc-gym video                                  # adaptive SOSMC on the circle -> rtrobot.mp4
  sosmc-gym video --window                         # the same, live in a window
  sosmc-gym video --policy kelly --out kelly.gif --speed 0.5
  sosmc-gym video --out robot.png --at 1.3         # one frame, at t = 1.3 s, as a PNG picture
"""

#: Seconds the last frame is held at the end of a file, so its readouts can be read.
HOLD_LAST = 0.5

#: ``--size``: the renderer's smallest frame (room for the readouts) up to 4K UHD [px].
FRAME_SIZE = SizeType(min_size=(200, HEADER + 100), max_size=(3840, 2160))


class _PNGWriter:
    """Keeps the frame of the scheduled sample and writes it as a PNG picture (whole, at once: :func:`write_output`)."""

    def __init__(self, path: Any, force: bool = False) -> None:
        self.path = Path(path)
        self.force = force
        self.frame: np.ndarray | None = None
        self.n_frames = 0

    def append(self, frame: np.ndarray) -> None:
        self.frame = frame
        self.n_frames = 1

    def close(self) -> Any:
        if self.frame is not None:
            from PIL import Image

            buf = io.BytesIO()
            Image.fromarray(self.frame).save(buf, format="PNG")
            self.frame = None
            write_output(self.path, buf.getvalue(), self.force)
        return self.path


class _FileVideoWriter:
    """A :class:`~sosmc_gym.envs.rendering.VideoWriter` that streams into a hidden folder beside the target.

    :meth:`close` finishes the video there and writes it to the target name whole (:func:`write_output`:
    refused if the name was taken meanwhile, unless ``force``); :meth:`discard` (an error, an interrupt) removes
    the folder, so that a failed run leaves neither a partial file at the target nor a temporary one.
    """

    def __init__(self, path: Path, fps: float, force: bool) -> None:
        from ..envs.rendering import VideoWriter

        path.parent.mkdir(parents=True, exist_ok=True)
        self.force = force
        self.folder = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent))
        try:
            self.writer = VideoWriter(self.folder / path.name, fps=fps)
        except BaseException:
            self.discard()
            raise
        self.fell_back = self.writer.fell_back
        self.path = path.with_name(self.writer.path.name)  # the .gif of a fallback

    @property
    def n_frames(self) -> int:
        return self.writer.n_frames

    def append(self, frame: np.ndarray) -> None:
        self.writer.append(frame)

    def close(self) -> Path:
        try:
            written = self.writer.close()
            return write_output(self.path, Path(written).read_bytes(), self.force)
        finally:
            self.discard()

    def discard(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


class _WindowClosed(Exception):
    """The user closed the window: stop the episode."""


class _FrameGrabber:
    """Policy wrapper that draws the env before each action, then delegates to the controller."""

    def __init__(self, controller: Any, env: Any, counts: Counter[int], sink: Any, progress: Any) -> None:
        self.controller = controller
        self.env = env
        self.counts = counts
        self.sink = sink
        self.progress = progress

    def __getattr__(self, name: str) -> Any:
        if name in ("controller", "env", "counts", "sink", "progress"):
            raise AttributeError(name)
        return getattr(self.controller, name)

    def grab(self) -> None:
        env = self.env.unwrapped
        k = round(env.t / env.Ts)  # the current sample index (public: time over sample time)
        for _ in range(self.counts.get(k, 0)):
            self.sink()

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        self.grab()
        self.progress()
        return self.controller.predict(observation, state, episode_start, deterministic)


def frame_schedule(n_steps: int, Ts: float, fps: float, speed: float) -> Counter[int]:
    """How many video frames show each sample ``k = 0 .. n_steps``.

    Frame ``i`` plays at ``i / fps`` s and shows simulated time ``i speed / fps``, i.e. the
    nearest sample ``k = round(i speed / (fps Ts))``; in slow motion a sample fills several
    frames.

    Parameters
    ----------
    n_steps : int
        Samples in the episode.
    Ts : float
        Sample time [s].
    fps : float
        Frames per second of the video [1/s].
    speed : float
        Playback speed relative to real time [1].
    """
    step = speed / (fps * Ts)
    n_frames = math.floor(n_steps / step + 1e-9) + 1
    ks = np.rint(np.arange(n_frames) * step).astype(int)
    return Counter(int(k) for k in ks if k <= n_steps)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options of ``sosmc-gym video`` on ``p``."""
    p.epilog = EXAMPLES
    add_episode_arguments(p)
    g = p.add_argument_group("video")
    g.add_argument("--out", "-o", type=nonempty_path, default="rtrobot.mp4", metavar="FILE",
                   help="video file: .mp4 or .webm (ffmpeg, from imageio-ffmpeg), or .gif; "
                        "without an ffmpeg encoder a .gif is written instead; .png writes one frame (see --at)")
    g.add_argument("--force", action="store_true", help="replace an existing --out file (default: refuse it)")
    g.add_argument("--at", type=float_range(0.0, 1e6, unit="s"), default=None, metavar="T",
                   help="time of the frame a .png output shows [s] (default: the end of the episode)")
    g.add_argument("--window", "-w", action="store_true",
                   help="show the robot live in a window instead of writing a file")
    g.add_argument("--fps", type=float_range(1.0, 120.0, unit="1/s"), default=50.0,
                   help="frames per second of the video or window [1/s]")
    g.add_argument("--speed", type=float_range(0.01, 100.0), default=1.0,
                   help="playback speed relative to real time (0.25: four times slower)")
    g.add_argument("--error-gain", type=float_range(0.0, 1e6), default=200.0, metavar="G",
                   help="magnification of the tracking error in the orange trace (0 hides it)")
    g.add_argument("--size", type=FRAME_SIZE, default=f"{WIDTH}x{HEIGHT}", metavar="WxH", help="frame size in pixels")


def _parse_size(size: str | tuple[int, int]) -> tuple[int, int]:
    try:
        return FRAME_SIZE(size) if isinstance(size, str) else FRAME_SIZE(f"{size[0]}x{size[1]}")
    except argparse.ArgumentTypeError as exc:
        raise SosmcError(f"--size {exc}") from None


def run(args: argparse.Namespace) -> int:
    """Simulate one episode and write it as a video or a picture, or play it in a window; returns 0."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from ..bench.plotting import policy_label
    from ..envs.env import RTRobotEnv
    from ..envs.evaluation import evaluate
    from ..envs.rendering import VIDEO_FORMATS, RTRobotRenderer, ffmpeg_available

    controller, env_kwargs = episode_from_args(args)
    width, height = _parse_size(args.size)
    if not (math.isfinite(args.fps) and args.fps > 0):
        raise SosmcError(f"--fps must be > 0, got {args.fps!r}")
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise SosmcError(f"--speed must be > 0, got {args.speed!r}")
    if not (math.isfinite(args.error_gain) and args.error_gain >= 0):
        raise SosmcError(f"--error-gain must be >= 0, got {args.error_gain!r}")
    suffix = Path(args.out).suffix.lower()
    if not args.window and suffix not in (*VIDEO_FORMATS, ".png"):
        raise SosmcError(f"Unsupported output file {args.out!r}: the suffix must be one of {[*VIDEO_FORMATS, '.png']}")
    if args.window and args.force:
        raise SosmcError("--force replaces an --out file; --window writes none")
    if not args.window:  # the file written: an .mp4 or .webm without ffmpeg is a .gif beside it
        fallback = suffix in (".mp4", ".webm") and not ffmpeg_available()
        check_new_output(Path(args.out).with_suffix(".gif") if fallback else Path(args.out), args.force)
    env = RTRobotEnv(**env_kwargs)
    label = policy_label(controller)
    renderer = RTRobotRenderer(env, width=width, height=height, error_gain=args.error_gain, label=label,
                               fps=args.fps)
    counts = frame_schedule(env.n_steps, env.Ts, args.fps, args.speed)
    writer = None
    if args.window:
        renderer.warn_invisible = False  # said below, without a Python warning
        told = []

        def sink() -> None:
            renderer.show()
            if renderer.invisible and not told and "SDL_VIDEODRIVER" not in os.environ:
                told.append(True)
                print("no display found: the window is invisible; write a file instead (--out robot.mp4)",
                      file=sys.stderr)
            if renderer.window_closed():
                raise _WindowClosed
    elif suffix == ".png":
        t_end = env.n_steps * env.Ts
        k_at = env.n_steps if args.at is None else round(args.at / env.Ts)
        if not 0 <= k_at <= env.n_steps:
            raise SosmcError(f"--at must lie within the episode, 0 .. {t_end:g} s, got {args.at!r}")
        counts = Counter({k_at: 1})
        writer = _PNGWriter(args.out, args.force)

        def sink() -> None:
            writer.append(renderer.frame())
    else:
        if suffix != ".gif" and not ffmpeg_available():
            print("no ffmpeg encoder found (pip install imageio-ffmpeg): writing an animated GIF instead")
        writer = _FileVideoWriter(Path(args.out), args.fps, args.force)

        def sink() -> None:
            writer.append(renderer.frame())

    columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeRemainingColumn())
    console = Console(stderr=True)  # stdout keeps only the results
    try:
        with Progress(*columns, console=console, transient=True, disable=not console.is_terminal) as progress:
            task = progress.add_task("simulating and drawing" if writer else "playing", total=env.n_steps)
            grabber = _FrameGrabber(controller, env, counts, sink, lambda: progress.advance(task))
            try:
                result = evaluate(grabber, env=env, seed=args.seed)
            except _WindowClosed:
                print("window closed")
                return 0
            grabber.grab()  # the final sample (or the sample where it diverged)
            if isinstance(writer, _PNGWriter):
                if writer.frame is None:  # diverged before --at
                    print(f"the episode ended at t = {env.t:.2f} s, before --at: the picture shows its last sample")
                    sink()
            elif writer is not None:
                for _ in range(round(HOLD_LAST * args.fps)):
                    sink()
                progress.update(task, description="encoding")
            if writer is not None:
                n_frames = writer.n_frames
                path = writer.close()
                writer = None
    finally:
        if isinstance(writer, _FileVideoWriter):  # the episode failed or was interrupted: no file, not a partial one
            writer.discard()
        renderer.close()
    if result.diverged:
        print(f"{label}: diverged at t = {result.divergence_time:.2f} s ({result.reason})")
    elif result.rms_r is not None and result.rms_phi is not None:
        print(f"{label}: rms_r = {result.rms_r:.3e} m, rms_phi = {result.rms_phi:.3e} m")
    if suffix == ".png" and not args.window:
        print(f"wrote {path} (one frame)")
    elif not args.window:
        print(f"wrote {path} ({n_frames} frames, {n_frames / args.fps:.1f} s at {args.fps:g} fps, "
              f"speed {args.speed:g}x)")
    return 0
