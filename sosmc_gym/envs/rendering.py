"""Top view of the RT-robot for ``render_mode="rgb_array"`` and ``"human"`` (pygame).

The drawing follows Gymnasium's classic-control environments: one off-screen
``pygame.Surface`` is drawn per frame and returned as an ``(H, W, 3)`` uint8 array, or
blitted to a window in ``"human"`` mode. pygame is optional (``pip install
"sosmc-gym[render]"``) and imported only when the first frame is drawn, so the
environment runs without it. Without pygame, ``"rgb_array"`` frames are drawn with
matplotlib's Agg canvas instead (the ``plots`` extra: the same layout, colours and geometry,
other fonts), and ``"human"`` is not offered: :func:`available_render_modes` is what the
environments declare in ``metadata["render_modes"]``, so Gymnasium's ``check_env`` passes on
any install.

A frame shows, in world coordinates (x to the right, y up, metres):

- the base (the rotational joint at the origin), the rotating guide (angle ``phi``), the
  sliding link (radial position ``r``) and the end effector at ``(r cos phi, r sin phi)``;
- the desired path, the trace of the actual end-effector path at true scale, and a second
  trace with the tracking error magnified (``p_d + g(|e|) e``, see :func:`magnify_error`),
  because the benchmark's errors are micrometres and invisible at true scale;
- readouts in a header band: time, sample index, the metric's errors ``r_d - r`` and
  ``r_d (phi_d - phi)``, and the delivered force and torque.

The renderer reads the environment's state only; it never changes it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import SosmcError
from ..sim.dynamics import X_F, X_PHI, X_R, X_T

#: Default frame size [px].
WIDTH, HEIGHT = 640, 480
#: Height of the readout band at the top of the frame [px].
HEADER = 66

#: Colours (RGB) of the drawing; tests look for these pixels.
COLORS: dict[str, tuple[int, int, int]] = {
    "background": (255, 255, 255),
    "header": (244, 245, 247),
    "grid": (232, 234, 238),
    "text": (25, 25, 30),
    "muted": (110, 115, 125),
    "alert": (200, 30, 30),
    "path": (160, 160, 160),  # desired path
    "trace": (31, 119, 180),  # actual path, true scale
    "magnified": (255, 127, 14),  # actual path, error magnified
    "base": (55, 55, 60),
    "guide": (120, 144, 170),  # rotating guide of the sliding link
    "link": (44, 160, 44),  # sliding (radial) link
    "effector": (214, 39, 40),  # end effector
}

#: Default magnification of the tracking error in the orange trace [1].
DEFAULT_ERROR_GAIN = 200.0
#: Largest drawn deviation of the magnified trace from the desired path [m].
DEFAULT_ERROR_CAP = 0.08


def _importable(name: str) -> bool:
    """Whether ``import name`` would find the module (False for a module blocked as ``sys.modules[name] = None``)."""
    import importlib.util
    import sys

    if name in sys.modules:
        return sys.modules[name] is not None
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # pragma: no cover - a broken installation
        return False


def available_render_modes() -> list[str]:
    """The render modes this installation can draw: ``"rgb_array"`` with pygame or matplotlib, ``"human"`` with
    pygame (a window); none without either."""
    pygame = _importable("pygame")
    modes = ["rgb_array"] if pygame or _importable("matplotlib") else []
    return [*modes, "human"] if pygame else modes


def missing_render_dependency(mode: str) -> Any:
    """The :class:`gymnasium.error.DependencyNotInstalled` for a render ``mode`` this installation cannot draw."""
    from gymnasium.error import DependencyNotInstalled

    if mode == "human":
        return DependencyNotInstalled(
            'render_mode="human" needs pygame (a window): run `pip install "sosmc-gym[render]"`, or use '
            'render_mode="rgb_array"'
        )
    return DependencyNotInstalled(
        'rendering needs pygame or matplotlib: run `pip install "sosmc-gym[render]"` (or "sosmc-gym[plots]")'
    )


def _import_pygame() -> Any:
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
        from pygame import gfxdraw  # noqa: F401  (imported for pygame.gfxdraw)
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'pygame is not installed: rendering needs it, run `pip install "sosmc-gym[render]"`'
        ) from exc
    return pygame


def magnify_error(p: np.ndarray, p_d: np.ndarray, gain: float, cap: float) -> np.ndarray:
    r"""Points ``p_d + e * g(|e|)`` with the error ``e = p - p_d`` magnified and saturated.

    ``g(n) = cap * tanh(gain * n / cap) / n``: errors much smaller than ``cap / gain`` are
    magnified ``gain`` times; large ones (the start-up transient, a divergence) are drawn
    at most ``cap`` away from the desired path, in the true direction.

    Parameters
    ----------
    p, p_d : ndarray, shape (..., 2)
        Actual and desired positions [m].
    gain : float
        Magnification of small errors [1], > 0.
    cap : float
        Largest drawn deviation [m], > 0.

    Returns
    -------
    ndarray, shape (..., 2)
        Positions to draw [m].
    """
    e = np.asarray(p, dtype=np.float64) - p_d
    n = np.hypot(e[..., 0], e[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(n > 0, cap * np.tanh(gain * n / cap) / np.where(n > 0, n, 1.0), gain)
    return p_d + e * g[..., None]


def format_length(e: float) -> str:
    """A signed length with a readable unit: ``+12.3 um``, ``-1.45 mm``, ``+0.251 m``."""
    a = abs(e)
    if not math.isfinite(e):
        return str(e)
    if a < 1e-3:
        return f"{e * 1e6:+.1f} \u00b5m"
    if a < 1.0:
        return f"{e * 1e3:+.2f} mm"
    return f"{e:+.3f} m"


class RTRobotRenderer:
    """Draws an :class:`~sosmc_gym.envs.env.RTRobotEnv` from above.

    Parameters
    ----------
    env : RTRobotEnv or gymnasium.Wrapper
        The environment to draw (unwrapped internally); only read, never changed.
    width, height : int
        Frame size [px]; the top ``HEADER`` px hold the readouts.
    error_gain : float
        Magnification of the tracking error in the orange trace [1]; 0 hides that trace.
    error_cap : float
        Largest drawn deviation of the orange trace from the desired path [m].
    link_length : float
        Length of the sliding link drawn through the guide [m] (cosmetic).
    label : str, optional
        Text in the header's first line (e.g. the controller's name).
    fps : float, optional
        Frame rate of ``"human"`` mode [1/s]; default ``env.metadata["render_fps"]``.
    backend : str, optional
        ``"pygame"`` or ``"agg"`` (matplotlib; ``"rgb_array"`` frames only); default pygame where it is
        installed, else Agg.

    Examples
    --------
    >>> from sosmc_gym import RTRobotEnv
    >>> env = RTRobotEnv(render_mode="rgb_array")
    >>> _ = env.reset(seed=0)
    >>> env.render().shape
    (480, 640, 3)
    """

    def __init__(
        self,
        env: Any,
        width: int = WIDTH,
        height: int = HEIGHT,
        error_gain: float = DEFAULT_ERROR_GAIN,
        error_cap: float = DEFAULT_ERROR_CAP,
        link_length: float = 0.5,
        label: str | None = None,
        fps: float | None = None,
        backend: str | None = None,
    ) -> None:
        if backend is None:
            backend = "pygame" if _importable("pygame") or not _importable("matplotlib") else "agg"
        if backend not in ("pygame", "agg"):
            raise SosmcError(f"Unknown render backend {backend!r}. Available: ['pygame', 'agg']")
        self.backend = backend
        self.pygame = _import_pygame() if backend == "pygame" else None
        self._agg: _AggCanvas | None = None
        self.env = getattr(env, "unwrapped", env)
        if int(width) < 200 or int(height) < HEADER + 100:
            raise SosmcError(f"frame too small: width={width} px (>= 200), height={height} px (>= {HEADER + 100})")
        if not (math.isfinite(error_gain) and error_gain >= 0):
            raise SosmcError(f"error_gain must be a finite number >= 0, got {error_gain!r} [1]")
        if not (math.isfinite(error_cap) and error_cap > 0):
            raise SosmcError(f"error_cap must be > 0, got {error_cap!r} [m]")
        self.width, self.height = int(width), int(height)
        self.error_gain = float(error_gain)
        self.error_cap = float(error_cap)
        self.link_length = float(link_length)
        self.label = label
        self.fps = float(fps if fps is not None else self.env.metadata.get("render_fps", 50))
        self.window: Any = None
        self.clock: Any = None
        #: True once a window was opened on a driver that shows nothing (no display)
        self.invisible = False
        #: warn (gymnasium logger) when the window is invisible
        self.warn_invisible = True
        self.surf: Any = None
        self._fonts: dict[int, Any] = {}

        # The desired path over one period, and the world window that holds it, the base
        # and the sliding link's tail at any angle.
        traj = self.env.trajectory
        t = np.linspace(0.0, traj.period, 721)
        self._path_world = np.asarray(traj.cartesian(t)[0]).T  # (721, 2)
        r_path = np.hypot(self._path_world[:, 0], self._path_world[:, 1])
        reach = max(0.08, self.link_length - float(r_path.min()))
        lo = np.minimum(self._path_world.min(axis=0), -reach)
        hi = np.maximum(self._path_world.max(axis=0), reach)
        margin = 0.08 * float(np.max(hi - lo))
        lo, hi = lo - margin, hi + margin
        area_w, area_h = self.width, self.height - HEADER
        self.scale = float(min(area_w / (hi[0] - lo[0]), area_h / (hi[1] - lo[1])))  #: [px/m]
        centre = 0.5 * (lo + hi)
        self._offset = np.array([area_w / 2.0 - self.scale * centre[0], HEADER + area_h / 2.0 + self.scale * centre[1]])
        self._path_px = self.world_to_pixel(self._path_world)

    # -- geometry ----------------------------------------------------------
    def world_to_pixel(self, p: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(column, row)`` of world points ``p`` [m], shape (..., 2)."""
        p = np.asarray(p, dtype=np.float64)
        return np.stack([self._offset[0] + self.scale * p[..., 0], self._offset[1] - self.scale * p[..., 1]], axis=-1)

    def _pixel_to_world(self, c: float, r: float) -> np.ndarray:
        return np.array([(c - self._offset[0]) / self.scale, (self._offset[1] - r) / self.scale])

    def pixel(self, x: float, y: float) -> tuple[int, int]:
        """Integer ``(row, column)`` index into a frame array of the world point ``(x, y)`` [m]."""
        c, r = self.world_to_pixel(np.array([x, y]))
        return int(np.rint(r)), int(np.rint(c))

    # -- state access (read only) -------------------------------------------
    def _state(self) -> dict[str, Any]:
        env = self.env  # the env's public read-only accessors (RTRobotEnv.k, .state, ...)
        k = env.k
        x = env.state
        hist = env.state_history
        q_d = env.reference_table[: k + 1, 0:2]
        p = np.stack([hist[:, X_R] * np.cos(hist[:, X_PHI]), hist[:, X_R] * np.sin(hist[:, X_PHI])], axis=-1)
        p_d = np.stack([q_d[:, 0] * np.cos(q_d[:, 1]), q_d[:, 0] * np.sin(q_d[:, 1])], axis=-1)
        if env.rigid:  # no motor states: the delivered force is the applied command
            f = env.command_history[k - 1] if k > 0 else np.zeros(2)
        else:
            f = x[X_F : X_T + 1]
        return {
            "k": k,
            "t": k * env.Ts,
            "r": float(x[X_R]),
            "phi": float(x[X_PHI]),
            "p": p,
            "p_d": p_d,
            "err": env.metric_errors,
            "f": np.asarray(f, dtype=np.float64),
            "status": env.status,
        }

    # -- drawing -------------------------------------------------------------
    def _font(self, size: int) -> Any:
        if size not in self._fonts:
            if not self.pygame.font.get_init():
                self.pygame.font.init()
            self._fonts[size] = self.pygame.font.Font(None, size)  # pygame's bundled font: same on every machine
        return self._fonts[size]

    def _text(self, s: str, xy: tuple[int, int], color: str = "text", size: int = 20) -> None:
        img = self._font(size).render(s, True, COLORS[color])
        self.surf.blit(img, xy)

    def _polyline(self, pts_px: np.ndarray, color: str, width: int) -> None:
        pts = [(float(a), float(b)) for a, b in pts_px if math.isfinite(a) and math.isfinite(b)]
        if len(pts) >= 2:
            self.pygame.draw.lines(self.surf, COLORS[color], False, pts, width)

    def _bar(self, a: float, b: float, half_width: float, phi: float, color: str) -> None:
        """A filled, antialiased bar from radius ``a`` to ``b`` [m] along angle ``phi``."""
        gfx = self.pygame.gfxdraw
        c, s = math.cos(phi), math.sin(phi)
        n = np.array([-s, c]) * half_width
        d = np.array([c, s])
        corners = self.world_to_pixel(np.array([d * a + n, d * b + n, d * b - n, d * a - n]))
        if np.max(np.abs(corners)) > 1e4:  # far off screen (a diverged run): gfxdraw takes 16-bit coordinates
            self.pygame.draw.polygon(self.surf, COLORS[color], [(float(u), float(v)) for u, v in corners])
            return
        px = [(round(u), round(v)) for u, v in corners]
        gfx.aapolygon(self.surf, px, COLORS[color])
        gfx.filled_polygon(self.surf, px, COLORS[color])

    def _disc(self, p: np.ndarray, radius_px: int, color: str) -> None:
        gfx = self.pygame.gfxdraw
        c, r = self.world_to_pixel(p)
        if not (math.isfinite(c) and math.isfinite(r)) or abs(c) > 1e4 or abs(r) > 1e4:
            return  # off screen
        gfx.aacircle(self.surf, round(c), round(r), radius_px, COLORS[color])
        gfx.filled_circle(self.surf, round(c), round(r), radius_px, COLORS[color])

    def _draw_grid(self) -> None:
        """Light grid every 0.1 m, the axes through the base slightly darker."""
        pg = self.pygame
        lo = self._pixel_to_world(0.0, float(self.height))
        hi = self._pixel_to_world(float(self.width), float(HEADER))
        for gx in np.arange(math.ceil(lo[0] * 10), math.floor(hi[0] * 10) + 1) / 10.0:
            c = self.world_to_pixel(np.array([gx, 0.0]))[0]
            pg.draw.line(self.surf, COLORS["grid"], (c, HEADER), (c, self.height), 1)
        for gy in np.arange(math.ceil(lo[1] * 10), math.floor(hi[1] * 10) + 1) / 10.0:
            r = self.world_to_pixel(np.array([0.0, gy]))[1]
            pg.draw.line(self.surf, COLORS["grid"], (0, r), (self.width, r), 1)

    def _draw_legend(self) -> None:
        pg = self.pygame
        y = self.height - 16
        # scale bar: 10 cm
        x0 = 12
        x1 = x0 + 0.1 * self.scale
        pg.draw.line(self.surf, COLORS["text"], (x0, y), (x1, y), 2)
        for xe in (x0, x1):
            pg.draw.line(self.surf, COLORS["text"], (xe, y - 4), (xe, y + 4), 2)
        self._text("10 cm", (int(x1) + 6, y - 7), size=18)
        entries = [("path", "desired path"), ("trace", "actual path")]
        if self.error_gain > 0:
            entries.append(("magnified", f"error \u00d7{self.error_gain:g}"))
        x = self.width - 12
        for color, text in reversed(entries):
            img = self._font(18).render(text, True, COLORS["text"])
            x -= img.get_width()
            self.surf.blit(img, (x, y - 7))
            x -= 24
            pg.draw.line(self.surf, COLORS[color], (x, y), (x + 18, y), 3)
            x -= 14

    def _draw_header(self, st: dict[str, Any]) -> None:
        pg = self.pygame
        pg.draw.rect(self.surf, COLORS["header"], (0, 0, self.width, HEADER))
        pg.draw.line(self.surf, COLORS["grid"], (0, HEADER - 1), (self.width, HEADER - 1), 1)
        env = self.env
        t_end = env.n_steps * env.Ts
        clock = self._font(20).render(f"t = {st['t']:5.2f} s / {t_end:.2f} s   (k = {st['k']})", True,
                                      COLORS["muted"])
        x_clock = self.width - clock.get_width() - 10
        self.surf.blit(clock, (x_clock, 8))
        room = x_clock - 24
        for title in ("RT-robot, top view" + (f"  \u00b7  {self.label}" if self.label else ""),
                      f"RT-robot  \u00b7  {self.label}" if self.label else "RT-robot", "RT-robot"):
            if self._font(22).size(title)[0] <= room:  # the longest title that fits beside the clock
                break
        self._text(title, (10, 6), size=22)
        e_r, e_phi = (float(v) for v in st["err"])
        self._text(
            f"error   r_d - r = {format_length(e_r)}     r_d (phi_d - phi) = {format_length(e_phi)}", (10, 28), size=20
        )
        if st["status"] != 0:
            from ..sim.metrics import STATUS_REASONS

            self._text(f"DIVERGED: {STATUS_REASONS.get(st['status'], '?')}", (10, 46), "alert", 20)
        else:
            f = st["f"]
            self._text(f"delivered   F = {f[0]:+8.2f} N     T = {f[1]:+8.2f} N m", (10, 46), "muted", 20)

    def draw(self) -> Any:
        """Draw the current state onto the off-screen surface and return it."""
        pg = self.pygame
        if self.surf is None:
            self.surf = pg.Surface((self.width, self.height))
        st = self._state()
        self.surf.fill(COLORS["background"])
        self._draw_grid()
        # paths: desired, magnified error, true-scale trace (on top)
        self._polyline(self._path_px, "path", 2)
        if self.error_gain > 0 and st["k"] > 0:
            mag = magnify_error(st["p"], st["p_d"], self.error_gain, self.error_cap)
            self._polyline(self.world_to_pixel(mag), "magnified", 2)
        self._polyline(self.world_to_pixel(st["p"]), "trace", 2)
        # robot: guide (rotates with phi), sliding link (moves with r), base, effector
        r, phi = st["r"], st["phi"]
        if math.isfinite(r) and math.isfinite(phi):
            self._bar(-0.05, 0.16, 0.028, phi, "guide")
            self._bar(r - self.link_length, r, 0.012, phi, "link")
            self._disc(np.zeros(2), max(4, round(0.035 * self.scale)), "base")
            self._disc(np.array([r * math.cos(phi), r * math.sin(phi)]), max(3, round(0.014 * self.scale)),
                       "effector")
        if self.error_gain > 0 and st["k"] > 0:
            head = magnify_error(st["p"][-1], st["p_d"][-1], self.error_gain, self.error_cap)
            self._disc(head, 3, "magnified")
        self._draw_legend()
        self._draw_header(st)
        return self.surf

    def frame(self) -> np.ndarray:
        """The current frame as an RGB array, shape ``(height, width, 3)``, dtype uint8."""
        if self.backend == "agg":
            if self._agg is None:
                self._agg = _AggCanvas(self)
            return self._agg.frame(self._state())
        surf = self.draw()
        return np.ascontiguousarray(np.transpose(np.array(self.pygame.surfarray.pixels3d(surf)), (1, 0, 2)))

    def render(self, mode: str) -> np.ndarray | None:
        """Render in ``mode``: ``"rgb_array"`` returns the frame, ``"human"`` shows it in a window.

        In ``"human"`` mode the call waits to keep ``fps`` frames per second (as Gymnasium's
        classic-control environments do) and returns None.
        """
        if mode == "rgb_array":
            return self.frame()
        if mode == "human":
            if self.backend != "pygame":
                raise missing_render_dependency("human")
            self.show()
            return None
        raise SosmcError(f"Unknown render mode {mode!r}. Available: ['human', 'rgb_array']")

    def show(self) -> None:
        """Draw the current state into the window (opened on first use), paced at ``fps``."""
        pg = self.pygame
        if self.window is None:
            try:
                pg.display.init()
                pg.display.set_caption("sosmc-gym: RT-robot")
                self.window = pg.display.set_mode((self.width, self.height))
            except pg.error as exc:
                raise SosmcError(
                    f"cannot open a window ({exc}); render to a file instead: render_mode='rgb_array', "
                    "or sosmc-gym video --out robot.mp4"
                ) from exc
            self.clock = pg.time.Clock()
            self.invisible = pg.display.get_driver() in ("offscreen", "dummy")
            if self.invisible and self.warn_invisible and "SDL_VIDEODRIVER" not in os.environ:
                import gymnasium as gym

                gym.logger.warn(
                    f"no display found (SDL video driver {pg.display.get_driver()!r}): the window is invisible; "
                    "render to a file instead (sosmc-gym video --out robot.mp4)"
                )
        surf = self.draw()
        self.window.blit(surf, (0, 0))
        pg.event.pump()
        self.clock.tick(self.fps)
        pg.display.flip()

    def window_closed(self) -> bool:
        """True once the user has closed the window (``"human"`` mode)."""
        if self.window is None:
            return False
        return any(ev.type == self.pygame.QUIT for ev in self.pygame.event.get(self.pygame.QUIT))

    def close(self) -> None:
        """Close the window, if one was opened."""
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None
            self.clock = None
        self.surf = None
        self._agg = None


class _AggCanvas:
    """The frame of :class:`RTRobotRenderer` drawn with matplotlib's Agg canvas (no pygame, no window).

    One figure of exactly ``width x height`` px whose data coordinates are the frame's pixels (column right, row
    down), so the renderer's :meth:`~RTRobotRenderer.world_to_pixel` geometry places every element where the
    pygame frame has it; the same colours (:data:`COLORS`), matplotlib's DejaVu Sans for the text.
    """

    def __init__(self, ren: RTRobotRenderer) -> None:
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError as exc:
            raise missing_render_dependency("rgb_array") from exc
        self.ren = ren
        w, h = ren.width, ren.height
        self.dpi = 100.0
        self.fig = Figure(figsize=(w / self.dpi, h / self.dpi), dpi=self.dpi, facecolor=self._c("background"))
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self._z = 0.0

    @staticmethod
    def _c(name: str) -> tuple[float, float, float]:
        return tuple(v / 255.0 for v in COLORS[name])  # type: ignore[return-value]

    def _next(self) -> float:
        """The z-order of the next element: each one drawn over the ones before (as on a pygame surface)."""
        self._z += 1.0
        return self._z

    def _seg(self, x: Sequence[float], y: Sequence[float], color: str, width: float) -> None:
        self.ax.plot(x, y, color=self._c(color), lw=self._pt(width), solid_capstyle="butt", zorder=self._next())

    def _pt(self, px: float) -> float:
        """A length of ``px`` pixels in points (line widths, font sizes)."""
        return px * 72.0 / self.dpi

    def _lines(self, pts: np.ndarray, color: str, width: float) -> None:
        pts = np.asarray(pts, dtype=np.float64)
        ok = np.all(np.isfinite(pts), axis=-1) & np.all(np.abs(pts) < 1e7, axis=-1)
        if ok.sum() >= 2:
            self.ax.plot(pts[ok, 0], pts[ok, 1], color=self._c(color), lw=self._pt(width), solid_capstyle="round",
                         solid_joinstyle="round", zorder=self._next())  # fmt: skip

    def _text(self, s: str, x: float, y: float, size: int, color: str = "text", ha: str = "left") -> Any:
        # pygame's Font(None, size) is about 0.7 size px high; DejaVu Sans at 0.55 size px matches it
        return self.ax.text(x, y, s, fontsize=self._pt(0.55 * size), color=self._c(color), ha=ha, va="top",
                            zorder=self._next())  # fmt: skip

    def _poly(self, corners_px: np.ndarray, color: str) -> None:
        from matplotlib.patches import Polygon

        if np.all(np.isfinite(corners_px)) and np.max(np.abs(corners_px)) < 1e7:
            self.ax.add_patch(Polygon(corners_px, closed=True, color=self._c(color), lw=0, zorder=self._next()))

    def _disc(self, p: np.ndarray, radius_px: float, color: str) -> None:
        from matplotlib.patches import Circle

        c, r = self.ren.world_to_pixel(p)
        if math.isfinite(c) and math.isfinite(r) and abs(c) < 1e4 and abs(r) < 1e4:
            self.ax.add_patch(Circle((c, r), radius_px, color=self._c(color), lw=0, zorder=self._next()))

    def _bar(self, a: float, b: float, half_width: float, phi: float, color: str) -> None:
        c, s = math.cos(phi), math.sin(phi)
        n = np.array([-s, c]) * half_width
        d = np.array([c, s])
        self._poly(self.ren.world_to_pixel(np.array([d * a + n, d * b + n, d * b - n, d * a - n])), color)

    def frame(self, st: dict[str, Any]) -> np.ndarray:
        from matplotlib.patches import Rectangle

        ren, ax = self.ren, self.ax
        w, h = ren.width, ren.height
        ax.clear()
        self._z = 0.0
        ax.set_axis_off()
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        # grid every 0.1 m
        lo = ren._pixel_to_world(0.0, float(h))
        hi = ren._pixel_to_world(float(w), float(HEADER))
        for gx in np.arange(math.ceil(lo[0] * 10), math.floor(hi[0] * 10) + 1) / 10.0:
            col = ren.world_to_pixel(np.array([gx, 0.0]))[0]
            self._seg([col, col], [HEADER, h], "grid", 1)
        for gy in np.arange(math.ceil(lo[1] * 10), math.floor(hi[1] * 10) + 1) / 10.0:
            row = ren.world_to_pixel(np.array([0.0, gy]))[1]
            self._seg([0, w], [row, row], "grid", 1)
        # paths: desired, magnified error, true-scale trace (on top)
        self._lines(ren._path_px, "path", 2)
        if ren.error_gain > 0 and st["k"] > 0:
            mag = magnify_error(st["p"], st["p_d"], ren.error_gain, ren.error_cap)
            self._lines(ren.world_to_pixel(mag), "magnified", 2)
        self._lines(ren.world_to_pixel(st["p"]), "trace", 2)
        r, phi = st["r"], st["phi"]
        if math.isfinite(r) and math.isfinite(phi):
            self._bar(-0.05, 0.16, 0.028, phi, "guide")
            self._bar(r - ren.link_length, r, 0.012, phi, "link")
            self._disc(np.zeros(2), max(4, round(0.035 * ren.scale)), "base")
            self._disc(np.array([r * math.cos(phi), r * math.sin(phi)]), max(3, round(0.014 * ren.scale)), "effector")
        if ren.error_gain > 0 and st["k"] > 0:
            self._disc(magnify_error(st["p"][-1], st["p_d"][-1], ren.error_gain, ren.error_cap), 3, "magnified")
        # legend: a 10 cm scale bar, the line keys
        y = h - 16
        x0, x1 = 12.0, 12.0 + 0.1 * ren.scale
        self._seg([x0, x1], [y, y], "text", 2)
        for xe in (x0, x1):
            self._seg([xe, xe], [y - 4, y + 4], "text", 2)
        self._text("10 cm", x1 + 6, y - 7, 18)
        entries = [("path", "desired path"), ("trace", "actual path")]
        if ren.error_gain > 0:
            entries.append(("magnified", f"error \u00d7{ren.error_gain:g}"))
        x = w - 12.0
        for color, text in reversed(entries):
            x -= 0.5 * 18 * len(text)  # about DejaVu Sans' advance at that size
            self._text(text, x, y - 7, 18)
            x -= 24
            self._seg([x, x + 18], [y, y], color, 3)
            x -= 14
        # header band with the readouts
        ax.add_patch(Rectangle((0, 0), w, HEADER, color=self._c("header"), lw=0, zorder=self._next()))
        self._seg([0, w], [HEADER - 1, HEADER - 1], "grid", 1)
        env = ren.env
        clock = f"t = {st['t']:5.2f} s / {env.n_steps * env.Ts:.2f} s   (k = {st['k']})"
        self._text(clock, w - 10, 8, 20, "muted", ha="right")
        room = w - 10 - 0.5 * 20 * len(clock) - 24
        titles = ["RT-robot, top view" + (f"  \u00b7  {ren.label}" if ren.label else ""),
                  f"RT-robot  \u00b7  {ren.label}" if ren.label else "RT-robot", "RT-robot"]  # fmt: skip
        title = next((t for t in titles if 0.5 * 22 * len(t) <= room), titles[-1])
        self._text(title, 10, 6, 22)
        e_r, e_phi = (float(v) for v in st["err"])
        self._text(f"error   r_d - r = {format_length(e_r)}     r_d (phi_d - phi) = {format_length(e_phi)}", 10, 28,
                   20)  # fmt: skip
        if st["status"] != 0:
            from ..sim.metrics import STATUS_REASONS

            self._text(f"DIVERGED: {STATUS_REASONS.get(st['status'], '?')}", 10, 46, 20, "alert")
        else:
            f = st["f"]
            self._text(f"delivered   F = {f[0]:+8.2f} N     T = {f[1]:+8.2f} N m", 10, 46, 20, "muted")
        self.canvas.draw()
        rgba = np.asarray(self.canvas.buffer_rgba())
        out = np.empty((h, w, 3), dtype=np.uint8)  # the canvas may round a size by a pixel: pad with the background
        out[:] = COLORS["background"]
        hh, ww = min(h, rgba.shape[0]), min(w, rgba.shape[1])
        out[:hh, :ww] = rgba[:hh, :ww, :3]
        return out


# ---------------------------------------------------------------------------
# Writing videos
# ---------------------------------------------------------------------------
#: Video file types :class:`VideoWriter` writes (mp4 and webm need an ffmpeg encoder).
VIDEO_FORMATS = (".mp4", ".webm", ".gif")


def ffmpeg_available() -> bool:
    """True if imageio with an ffmpeg executable (imageio-ffmpeg's or the system's) is present."""
    try:
        import imageio.v2  # noqa: F401
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError):
        return False
    return True


class VideoWriter:
    """Streams RGB frames to an mp4/webm file (ffmpeg via imageio) or an animated GIF (Pillow).

    Parameters
    ----------
    path : str or Path
        Output file; the suffix picks the format, one of :data:`VIDEO_FORMATS`. Without an
        ffmpeg encoder an ``.mp4``/``.webm`` request is written as ``.gif`` beside it
        (:attr:`path` tells which file was written, :attr:`fell_back` whether that happened).
    fps : float
        Frames per second of the file [1/s]; GIF stores delays in 10 ms steps and players
        slow down delays under 20 ms, so GIF needs ``fps <= 50``.

    Examples
    --------
    >>> with VideoWriter("robot.gif", fps=25) as w:  # doctest: +SKIP
    ...     w.append(frame)
    """

    def __init__(self, path: Any, fps: float) -> None:
        from pathlib import Path

        p = Path(path)
        suffix = p.suffix.lower()
        if suffix not in VIDEO_FORMATS:
            raise SosmcError(f"Unsupported video file {str(p)!r}: the suffix must be one of {list(VIDEO_FORMATS)}")
        if not (math.isfinite(fps) and fps > 0):
            raise SosmcError(f"fps must be > 0, got {fps!r} [1/s]")
        self.fell_back = False
        if suffix != ".gif" and not ffmpeg_available():
            p = p.with_suffix(".gif")
            suffix = ".gif"
            self.fell_back = True
        if suffix == ".gif" and fps > 50:
            raise SosmcError(f"GIF plays at most 50 frames per second (20 ms delays), got fps={fps:g}; lower --fps")
        p.parent.mkdir(parents=True, exist_ok=True)
        self.path = p
        self.fps = float(fps)
        self.n_frames = 0
        self._gif: list[Any] = []
        self._writer: Any = None
        if suffix == ".gif":
            try:
                import PIL.Image  # noqa: F401
            except ImportError as exc:
                from gymnasium.error import DependencyNotInstalled

                raise DependencyNotInstalled(
                    'writing videos needs imageio-ffmpeg (mp4) or Pillow (GIF): run `pip install "sosmc-gym[render]"`'
                ) from exc
        else:
            import imageio.v2 as iio

            codec = "libx264" if suffix == ".mp4" else "libvpx-vp9"
            self._writer = iio.get_writer(str(p), fps=self.fps, codec=codec, quality=8, macro_block_size=16,
                                          pixelformat="yuv420p", ffmpeg_log_level="error")

    def append(self, frame: np.ndarray) -> None:
        """Add one frame, an ``(H, W, 3)`` uint8 array (all frames the same size)."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise SosmcError(f"a frame must be an (H, W, 3) uint8 array, got shape {frame.shape}, dtype {frame.dtype}")
        if self._writer is not None:
            self._writer.append_data(frame)
        else:
            import PIL.Image

            # an adaptive palette per frame keeps the flat colours of the drawing exact enough
            self._gif.append(PIL.Image.fromarray(frame).convert("P", palette=PIL.Image.Palette.ADAPTIVE, colors=128))
        self.n_frames += 1

    def close(self) -> Any:
        """Finish the file and return its path."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        elif self._gif:
            delay = max(20, round(100.0 / self.fps) * 10)  # ms, in GIF's 10 ms steps
            self._gif[0].save(self.path, save_all=True, append_images=self._gif[1:], duration=delay, loop=0)
            self._gif = []
        return self.path

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
