"""Rendering: frames, colours where the geometry says, human mode, RecordVideo, video files."""

from __future__ import annotations

import os
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # before pygame opens a display
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import itertools

import gymnasium as gym
import numpy as np
import pytest

import sosmc_gym
from sosmc_gym import RTRobotEnv, make_controller
from sosmc_gym.commands.video import frame_schedule
from sosmc_gym.envs.rendering import COLORS, HEADER, RTRobotRenderer, VideoWriter, magnify_error


def _near(frame: np.ndarray, rc: tuple[int, int], color: str, radius: int = 2) -> bool:
    """True if a pixel of ``color`` lies within ``radius`` px of ``rc`` (lines are 2 px wide)."""
    r, c = rc
    patch = frame[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1]
    return bool(np.any(np.all(patch == np.array(COLORS[color], dtype=np.uint8), axis=-1)))


def _run(env: RTRobotEnv, n: int, ctrl: object | None = None) -> np.ndarray:
    ctrl = make_controller("sosmc") if ctrl is None else ctrl
    ctrl.bind_env(env)
    obs, _ = env.reset(seed=0)
    for _ in range(n):
        obs, *_ = env.step(ctrl.act(obs))
    return obs


@pytest.fixture
def env():
    e = RTRobotEnv(render_mode="rgb_array")
    yield e
    e.close()


def test_rgb_array_shape_dtype(env):
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3)
    assert frame.dtype == np.uint8
    assert env.metadata["render_fps"] > 0


def test_frames_change_over_an_episode(env):
    ctrl = make_controller("sosmc")
    ctrl.bind_env(env)
    obs, _ = env.reset(seed=0)
    frames = [env.render()]
    for k in range(1, 151):
        obs, *_ = env.step(ctrl.act(obs))
        if k % 50 == 0:
            frames.append(env.render())
    for a, b in itertools.pairwise(frames):
        changed = np.any(a != b, axis=-1)
        assert changed[HEADER:].sum() > 500  # the robot moved (world area, not only the readouts)
        assert changed[:HEADER].sum() > 20  # the readouts changed


def test_frame_shows_path_and_robot_where_expected(env):
    env.reset(seed=0)  # q(0) = q_d(0) = (0.75 m, 0 rad): the arm lies along +x
    frame = env.render()
    ren = env._renderer
    assert isinstance(ren, RTRobotRenderer)
    assert _near(frame, ren.pixel(0.75, 0.0), "effector")
    assert _near(frame, ren.pixel(0.0, 0.0), "base")
    assert _near(frame, ren.pixel(0.45, 0.0), "link")  # the link spans r - 0.5 m .. r
    assert _near(frame, ren.pixel(0.12, 0.022), "guide")  # wider than the link, beside it
    for x, y in ((0.5, 0.25), (0.5 - 0.25 * 0.6, 0.25 * 0.8), (0.5, -0.25)):  # desired circle, not travelled
        assert _near(frame, ren.pixel(x, y), "path")
        assert not _near(frame, ren.pixel(x, y), "trace", radius=4)
    assert not _near(frame, ren.pixel(0.5, 0.0), "path", radius=4)  # the centre of the circle is empty
    assert np.all(frame[HEADER + 5, 5] == np.array(COLORS["background"]))


def test_trace_follows_the_robot(env):
    _run(env, 100)  # half a revolution: the effector is at (0.25, 0) and has passed the top
    frame = env.render()
    ren = env._renderer
    assert _near(frame, ren.pixel(0.25, 0.0), "effector")
    assert _near(frame, ren.pixel(0.5, 0.25), "trace")  # travelled: the actual path is drawn over it
    assert _near(frame, ren.pixel(0.5, -0.25), "path")  # not travelled yet
    assert not _near(frame, ren.pixel(0.5, -0.25), "trace", radius=4)
    assert not _near(frame, ren.pixel(0.75, 0.0), "effector", radius=4)  # it left the start


def test_geometry_is_isotropic_and_fits(env):
    env.reset(seed=0)
    ren = RTRobotRenderer(env)
    o = ren.world_to_pixel(np.array([0.0, 0.0]))
    dx = ren.world_to_pixel(np.array([0.1, 0.0])) - o
    dy = ren.world_to_pixel(np.array([0.0, 0.1])) - o
    assert dx[0] == pytest.approx(-dy[1])  # same scale in x and y, y up
    assert dx[1] == 0
    assert dy[0] == 0
    px = ren.world_to_pixel(ren._path_world)
    assert px[:, 0].min() > 0
    assert px[:, 0].max() < ren.width
    assert px[:, 1].min() > HEADER
    assert px[:, 1].max() < ren.height
    assert ren.pixel(0.0, 0.0)[0] > HEADER


def test_magnify_error_is_linear_for_small_errors_and_bounded():
    p_d = np.array([[0.5, 0.2], [0.1, -0.3], [0.7, 0.0]])
    e = np.array([[1e-6, -2e-6], [0.0, 0.0], [0.3, -0.4]])  # tiny, zero, huge (0.5 m)
    vis = magnify_error(p_d + e, p_d, gain=200.0, cap=0.08)
    np.testing.assert_allclose(vis[0] - p_d[0], 200.0 * e[0], rtol=1e-4)  # tanh(x) = x (1 - x^2/3 ...)
    np.testing.assert_array_equal(vis[1], p_d[1])
    d = vis[2] - p_d[2]
    assert np.hypot(*d) == pytest.approx(0.08, rel=1e-9)  # saturated at the cap ...
    np.testing.assert_allclose(d / np.hypot(*d), e[2] / 0.5)  # ... in the true direction
    mid = magnify_error(np.array([3e-4, 0.0]), np.zeros(2), gain=200.0, cap=0.08)
    assert mid[0] == pytest.approx(0.08 * np.tanh(200.0 * 3e-4 / 0.08), rel=1e-12)


def test_human_mode_opens_and_closes_a_window():
    env = RTRobotEnv(render_mode="human", n_revolutions=0.05)  # 10 steps, paced at render_fps
    _run(env, 10)
    ren = env._renderer
    assert ren is not None
    assert ren.window is not None
    assert env.render() is None
    env.close()
    assert env._renderer is None


def test_rigid_and_diverged_frames_render():
    env = RTRobotEnv(render_mode="rgb_array", rigid=True)
    env.reset(seed=0)
    terminated = False
    for _ in range(400):  # full positive force and torque: diverges quickly
        _obs, _, terminated, truncated, _info = env.step(np.ones(2, dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated
    frame = env.render()
    assert _near(frame, (HEADER - 12, 40), "alert", radius=12)  # the DIVERGED readout
    env.close()


def test_env_runs_without_pygame(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame now raises ImportError
    env = RTRobotEnv(render_mode="rgb_array")  # drawn with matplotlib's Agg (tests/test_env_edges.py)
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))
    assert env.render().shape == (480, 640, 3)
    assert env.metadata["render_modes"] == ["rgb_array"]  # no window without pygame
    with pytest.raises(gym.error.DependencyNotInstalled, match=r"human.*sosmc-gym\[render\]"):
        RTRobotEnv(render_mode="human")
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # neither: nothing to draw with
    assert RTRobotEnv().metadata["render_modes"] == []
    with pytest.raises(gym.error.DependencyNotInstalled, match=r"sosmc-gym\[render\]"):
        RTRobotEnv(render_mode="rgb_array")
    plain = RTRobotEnv()
    plain.reset(seed=0)
    plain.step(np.zeros(2, dtype=np.float32))  # no render_mode: pygame is never needed


def test_record_video_wrapper(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.make("RTRobot-v0", render_mode="rgb_array", n_revolutions=0.1)
    folder = tmp_path / "videos"  # a new folder: RecordVideo warns when it overwrites
    env = gym.wrappers.RecordVideo(env, str(folder), episode_trigger=lambda ep: True)
    sosmc_gym.evaluate(make_controller("sosmc"), env=env)
    env.close()
    files = list(folder.glob("*.mp4"))
    assert len(files) == 1
    assert files[0].stat().st_size > 1000


def _frames(colors: list[tuple[int, int, int]]) -> list[np.ndarray]:
    return [np.full((64, 80, 3), c, dtype=np.uint8) for c in colors]


COLORS4 = [(255, 0, 0), (0, 200, 0), (0, 0, 255), (250, 250, 250)]


def test_video_writer_gif_round_trip(tmp_path):
    from PIL import Image, ImageSequence

    w = VideoWriter(tmp_path / "v.gif", fps=25)
    for f in _frames(COLORS4):
        w.append(f)
    path = w.close()
    assert not w.fell_back
    assert w.n_frames == 4
    with Image.open(path) as im:
        back = [np.asarray(fr.convert("RGB")) for fr in ImageSequence.Iterator(im)]
        assert im.info["duration"] == 40  # ms per frame at 25 fps
    assert len(back) == 4
    for c, b in zip(COLORS4, back, strict=True):
        assert b.shape == (64, 80, 3)
        np.testing.assert_array_equal(b[0, 0], c)


def test_video_writer_mp4(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    from sosmc_gym.envs.rendering import ffmpeg_available

    if not ffmpeg_available():
        pytest.skip("no ffmpeg executable")
    w = VideoWriter(tmp_path / "v.mp4", fps=25)
    for f in _frames(COLORS4 * 5):
        w.append(f)
    path = w.close()
    assert path.suffix == ".mp4"
    assert not w.fell_back
    assert path.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    n_frames, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert n_frames == 20
    assert secs == pytest.approx(20 / 25, abs=0.05)


def test_video_writer_falls_back_to_gif(tmp_path, monkeypatch):
    import sosmc_gym.envs.rendering as rendering

    monkeypatch.setattr(rendering, "ffmpeg_available", lambda: False)
    w = VideoWriter(tmp_path / "robot.mp4", fps=20)
    assert w.fell_back
    assert w.path.suffix == ".gif"
    w.append(np.zeros((16, 16, 3), dtype=np.uint8))
    assert w.close().exists()


def test_video_writer_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match=r"\.mp4.*\.gif"):
        VideoWriter(tmp_path / "robot.avi", fps=25)
    with pytest.raises(ValueError, match="50 frames per second"):
        VideoWriter(tmp_path / "robot.gif", fps=100)
    w = VideoWriter(tmp_path / "robot.gif", fps=25)
    with pytest.raises(ValueError, match="uint8"):
        w.append(np.zeros((8, 8, 3)))


def test_frame_schedule_real_time_and_slow_motion():
    rt = frame_schedule(400, 0.01, fps=50, speed=1.0)  # every second sample
    assert sum(rt.values()) == 201
    assert set(rt) == set(range(0, 401, 2))
    slow = frame_schedule(400, 0.01, fps=50, speed=0.25)  # each sample on two frames
    assert sum(slow.values()) == 801
    assert set(slow) == set(range(401))
    fast = frame_schedule(400, 0.01, fps=30, speed=1.0)  # non-integer stride: nearest samples
    ks = sorted(fast)
    assert ks[0] == 0
    assert ks[-1] <= 400
    assert sum(fast.values()) == 121
    assert np.all(np.abs(np.diff(ks) - 100 / 30) <= 1)


def test_gymnasium_render_checks_pass():
    """Gymnasium's own checker, render included (it also builds the env in every other render mode)."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make("RTRobot-v0", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_far_off_screen_states_render(env):
    """A diverged run can leave the robot kilometres away: drawing must not overflow."""
    env.reset(seed=0)
    env._X[0, 0:2] = (1e18, 0.3)  # r = 1e18 m (state poked directly: this only tests the drawing)
    env._hist_x[0, 0:2] = (1e18, 0.3)
    frame = env.render()
    assert frame.shape == (480, 640, 3)
    assert not _near(frame, env._renderer.pixel(0.75, 0.0), "effector", radius=4)
