r"""Diagnostic plots of one episode (matplotlib, object-oriented API, no pyplot state).

:func:`rollout_with_internals` runs one episode of a reference controller through
:func:`sosmc_gym.envs.evaluation.evaluate` and records the controller's internal signals at
every sample (the sliding variables ``s``, ``s_dot`` or Kelly's filtered error ``v``, and
the estimate ``theta_hat``). :func:`plot_episode` draws a
:class:`~sosmc_gym.sim.metrics.TrackingResult`, with those signals if given:

- the end-effector path in the plane against the desired one, with the error magnified
  (the benchmark's errors are micrometres);
- the metric's errors ``e_r = r_d - r`` and ``e_phi = r_d (phi_d - phi)`` over time, on a
  linear scale zoomed to the last revolution and as magnitudes on a log scale;
- the commands ``u`` (zero-order hold, as applied) and the motor forces ``f``;
- ``s`` and ``s_dot`` (SOSMC), or ``v`` and ``theta_hat_dot`` (Kelly);
- ``theta_hat`` against the plant's true ``theta``;
- for a residual agent (a trained policy with ``wrap_env``), its base controller's command ``u_base``
  and its own residual ``u_residual`` per joint (the residual env's ``info``), with the base
  controller's ``s``, ``s_dot`` and ``theta_hat``.

matplotlib is an optional dependency (``pip install "sosmc-gym[plots]"``); figures are
built with :class:`matplotlib.figure.Figure` and saved through the Agg canvas, so no GUI
backend is involved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SosmcError
from ..sim.context import Context
from ..sim.metrics import TrackingResult
from ..sim.params import PlantParams

#: File types :func:`save_episode_plot` writes.
PLOT_FORMATS = (".png", ".pdf", ".svg")

#: Internal signals read from a controller after each sample, when it has them.
#: name -> True if it is a state held after the sample (value at k + 1), False if it is
#: the value used at the sample k.
INTERNALS: dict[str, bool] = {"s": True, "theta_hat": True, "s_dot": False, "v": False, "theta_hat_dot": False}

_UM = 1e6  # m -> um


def _import_matplotlib() -> Any:
    try:
        import matplotlib
        from matplotlib.figure import Figure
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'matplotlib is not installed: plots need it, run `pip install "sosmc-gym[plots]"`'
        ) from exc
    del matplotlib
    return Figure


# ---------------------------------------------------------------------------
# Recording a controller's internals
# ---------------------------------------------------------------------------
class _InternalsRecorder:
    """A policy that delegates to a reference controller and records its internals.

    ``evaluate`` sees the wrapped controller's ``bind_env``/``wrap_env`` through
    ``__getattr__``; ``predict`` reads the controller's properties after each sample.
    """

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.names = [n for n in INTERNALS if _has_property(controller, n)]
        self.samples: dict[str, list[np.ndarray]] = {n: [] for n in self.names}

    def __getattr__(self, name: str) -> Any:
        if name in ("controller", "names", "samples"):  # not set yet (e.g. during unpickling)
            raise AttributeError(name)
        return getattr(self.controller, name)

    def reset(self) -> None:
        self.samples = {n: [] for n in self.names}
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        out = self.controller.predict(observation, state, episode_start, deterministic)
        for n in self.names:
            self.samples[n].append(np.array(getattr(self.controller, n), dtype=np.float64))
        return out


def _has_property(obj: Any, name: str) -> bool:
    return isinstance(getattr(type(obj), name, None), property)


@dataclass
class Rollout:
    """One episode of a controller with its internal signals.

    Attributes
    ----------
    result : TrackingResult
        The episode (metric and time series ``t``, ``q``, ``q_d``, ``u``, ``f``, ``err``).
    internals : dict of str to ndarray
        Controller signals on the sample grid ``t_k = k Ts``: states ``s`` [m, rad] and
        ``theta_hat`` [kg, kg m, kg m^2] with K + 1 rows (``k = 0 .. K``, the value held at
        ``t_k``), and values used at the sample, ``s_dot`` [m/s, rad/s], ``v`` [m/s, rad/s],
        ``theta_hat_dot`` [kg/s, kg m/s, kg m^2/s] with K rows (``k = 0 .. K - 1``). Only
        the signals the controller has are present.
    plant : PlantParams or Context
        The simulated plant or task (its ``theta`` is the truth ``theta_hat`` is compared with).
    label : str
        Name of the policy for titles.
    Ts : float
        Sample time [s].
    window : tuple of int
        Metric window ``[k0, k1)`` (the last revolution).
    """

    result: TrackingResult
    internals: dict[str, np.ndarray] = field(default_factory=dict)
    #: A residual agent's commands per sample (K rows): ``u_base`` of its base controller and the agent's
    #: ``u_residual`` [N, N m] (from the residual env's ``info``); empty for other policies.
    commands: dict[str, np.ndarray] = field(default_factory=dict)
    plant: PlantParams | Context = field(default_factory=PlantParams)
    label: str = ""
    Ts: float = 0.01
    window: tuple[int, int] = (200, 400)


def rollout_with_internals(
    controller: Any, env: Any = None, seed: int | None = 0, label: str | None = None, **env_kwargs: Any
) -> Rollout:
    """Run one episode of ``controller`` and record its internals at every sample.

    Parameters
    ----------
    controller : ReferenceController or policy
        A reference controller (its ``s``, ``s_dot``, ``v``, ``theta_hat``,
        ``theta_hat_dot`` properties are recorded when it has them), or any policy
        :func:`~sosmc_gym.envs.evaluation.evaluate` accepts (then no internals are recorded).
    env : gymnasium.Env, optional
        An RTRobot environment; built from ``env_kwargs`` if None.
    seed : int or None
        Seed of ``env.reset``.
    label : str, optional
        Name for plot titles; default the controller's ``name`` and gains.
    **env_kwargs
        Arguments of :class:`~sosmc_gym.envs.env.RTRobotEnv` when ``env`` is None.

    Returns
    -------
    Rollout
        The result, the internals on the sample grid (see :class:`Rollout`), the plant.

    Notes
    -----
    The controllers expose their states *after* the last sample (``s_{k+1}``,
    ``theta_hat_{k+1}``). The value held at ``t_0`` is recovered from the forward-Euler
    update the laws use, ``x_0 = x_1 - Ts x_dot_0`` (``s_dot`` for ``s``,
    ``theta_hat_dot`` for ``theta_hat``), so every state series starts at ``t = 0``.
    """
    from ..envs.env import RTRobotEnv
    from ..envs.evaluation import evaluate
    from ..sim.metrics import metric_window

    if env is None:
        env = RTRobotEnv(**env_kwargs)
    elif env_kwargs:
        raise TypeError(f"env_kwargs given together with env: {sorted(env_kwargs)}")
    base = env.unwrapped
    if hasattr(controller, "wrap_env"):  # a trained agent: its own loop, the residual env's info recorded
        return _rollout_agent(controller, env, seed, label)
    has_predict = hasattr(controller, "predict")
    policy = _InternalsRecorder(controller) if has_predict else controller
    result = evaluate(policy, env=env, seed=seed)
    internals: dict[str, np.ndarray] = {}
    if has_predict:
        raw = {n: np.asarray(v) for n, v in policy.samples.items() if len(v)}
        Ts = float(getattr(controller, "Ts", base.Ts))
        rates = {"s": "s_dot", "theta_hat": "theta_hat_dot"}
        for n, arr in raw.items():
            if INTERNALS[n]:  # state after each sample: prepend the value held at t_0
                rate = rates.get(n)
                if rate in raw:
                    first = arr[0] - Ts * raw[rate][0]
                    internals[n] = np.concatenate([first[None, :], arr])
            else:
                internals[n] = arr
    if label is None:
        label = policy_label(controller)
    return Rollout(
        result=result,
        internals=internals,
        plant=base.context,  # its theta (theta1 + payload, theta2, theta3) is the truth
        label=label,
        Ts=base.Ts,
        window=metric_window(base.n_steps, base.steps_per_revolution),
    )


def _rollout_agent(agent: Any, env: Any, seed: int | None, label: str | None) -> Rollout:
    """One episode of a trained agent (``wrap_env`` + ``predict``); for a residual agent also ``u_base`` and
    ``u_residual`` from ``info`` and its base controller's internals (``s``, ``s_dot``, ``theta_hat``)."""
    import gymnasium as gym

    from ..envs.wrappers import ResidualAction
    from ..sim.metrics import metric_window

    base = env.unwrapped
    wrapped = agent.wrap_env(env)
    residual = None
    e: Any = wrapped
    while isinstance(e, gym.Wrapper):
        if isinstance(e, ResidualAction):
            residual = e
            break
        e = e.env
    obs, _ = wrapped.reset(seed=seed)
    commands: dict[str, list[np.ndarray]] = {"u_base": [], "u_residual": []}
    names = [] if residual is None else [n for n in INTERNALS if _has_property(residual.base_controller, n)]
    raw: dict[str, list[np.ndarray]] = {n: [] for n in names}

    def record() -> None:
        for n in names:
            raw[n].append(np.array(getattr(residual.base_controller, n), dtype=np.float64))

    record()  # the base controller ran for sample 0 at reset
    start = True
    while True:
        action, _ = agent.predict(obs, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, _, terminated, truncated, info = wrapped.step(np.asarray(action).reshape(-1))
        if "u_residual" in info:
            commands["u_base"].append(np.asarray(info["u_base"], dtype=np.float64))
            commands["u_residual"].append(np.asarray(info["u_residual"], dtype=np.float64))
        if terminated or truncated:
            break
        record()
    internals: dict[str, np.ndarray] = {}
    rates = {"s": "s_dot", "theta_hat": "theta_hat_dot"}
    arrays = {n: np.asarray(v) for n, v in raw.items() if len(v)}
    for n, arr in arrays.items():
        if INTERNALS[n]:
            rate = rates.get(n)
            if rate in arrays:
                internals[n] = np.concatenate([(arr[0] - base.Ts * arrays[rate][0])[None, :], arr])
        else:
            internals[n] = arr
    return Rollout(
        result=base.result(),
        internals=internals,
        commands={k: np.asarray(v) for k, v in commands.items() if v},
        plant=base.context,
        label=policy_label(agent) if label is None else label,
        Ts=base.Ts,
        window=metric_window(base.n_steps, base.steps_per_revolution),
    )


def policy_label(controller: Any) -> str:
    """A short title for a policy: its ``name`` with ``gamma`` and ``alpha``, e.g. ``"sosmc, gamma=100, alpha=1"``."""
    name = getattr(controller, "name", type(controller).__name__)
    if hasattr(controller, "wrap_env"):  # a trained agent: its name, task and base alpha
        task = "residual" if getattr(controller, "is_residual", False) else "direct"
        alpha = getattr(controller, "base_alpha", None)
        return f"agent {name} ({task}{'' if alpha is None else f', base alpha={alpha:g}'})"
    parts = [str(name)]
    if getattr(controller, "gamma", None) is not None and name != "pd":
        parts.append(f"gamma={controller.gamma:g}")
    if getattr(controller, "alpha", None) is not None:
        parts.append(f"alpha={controller.alpha:g}")
    return ", ".join(parts)


# ---------------------------------------------------------------------------
# Plots
# ---------------------------------------------------------------------------
def auto_error_gain(max_error: float, path_size: float, fraction: float = 0.15) -> float:
    """A round magnification (1, 2 or 5 times a power of ten) for the xy panel.

    The largest error, magnified, stays within ``fraction * path_size``.

    Parameters
    ----------
    max_error : float
        Largest tracking error to show [m].
    path_size : float
        Size of the path (largest extent of its bounding box) [m].
    fraction : float
        Target size of the largest magnified error relative to the path [1].

    Returns
    -------
    float
        The gain [1], at least 1.
    """
    if not (math.isfinite(max_error) and max_error > 0):
        return 1.0
    g = fraction * path_size / max_error
    if g <= 1.0:
        return 1.0
    e = math.floor(math.log10(g))
    for m in (5.0, 2.0, 1.0):
        if m * 10**e <= g:
            return m * 10**e
    return 10.0**e  # pragma: no cover - m = 1 always fits


def _fmt_len(e: float) -> str:
    a = abs(e)
    return f"{e * _UM:.1f} \u00b5m" if a < 1e-3 else f"{e * 1e3:.2f} mm" if a < 1 else f"{e:.3f} m"


def _polar_to_xy(q: np.ndarray) -> np.ndarray:
    return np.stack([q[:, 0] * np.cos(q[:, 1]), q[:, 0] * np.sin(q[:, 1])], axis=-1)


def plot_episode(
    result: TrackingResult | Rollout,
    internals: dict[str, np.ndarray] | None = None,
    plant: PlantParams | Context | None = None,
    title: str | None = None,
    error_gain: float | None = None,
    window: tuple[int, int] | None = None,
) -> Any:
    """Diagnostic figure of one episode.

    Parameters
    ----------
    result : TrackingResult or Rollout
        The episode; a :class:`Rollout` also provides ``internals``, ``plant``, ``window``
        and the title unless they are given.
    internals : dict of str to ndarray, optional
        Controller signals as in :attr:`Rollout.internals`; without them the figure has no
        sliding-variable and no estimate panels.
    plant : PlantParams or Context, optional
        The simulated plant or task: its ``theta`` is drawn against ``theta_hat``. Default Table 2.
    title : str, optional
        Figure title (the policy); the metric is appended.
    error_gain : float, optional
        Magnification of the error in the xy panel [1]; default :func:`auto_error_gain`
        from the largest error in the metric window.
    window : tuple of int, optional
        Metric window ``[k0, k1)``; default the last half of the episode.

    Returns
    -------
    matplotlib.figure.Figure
    """
    Figure = _import_matplotlib()
    commands: dict[str, np.ndarray] = {}
    if isinstance(result, Rollout):
        commands = result.commands
        internals = result.internals if internals is None else internals
        plant = result.plant if plant is None else plant
        window = result.window if window is None else window
        title = result.label if title is None else title
        result = result.result
    if not isinstance(result, TrackingResult):
        raise TypeError(f"result must be a TrackingResult or a Rollout, got {type(result).__name__}")
    ser = result.series
    missing = [k for k in ("t", "q", "q_d", "u", "f", "err") if k not in ser]
    if missing:
        raise SosmcError(f"result.series lacks {missing}; pass the TrackingResult of env.result()")
    internals = internals or {}
    plant = PlantParams() if plant is None else plant
    t = ser["t"]
    n = len(t)
    if n < 2:
        raise SosmcError(f"the episode has {n} sample(s); at least 2 are needed to plot")
    if window is None:
        window = (n // 2, n - 1)
    k0, k1 = max(0, int(window[0])), min(n, int(window[1]))
    in_window = k1 > k0  # False when the run ended (diverged) before the metric window
    if not in_window:
        k0, k1 = 0, n

    has_sliding = "s" in internals or "v" in internals
    has_theta = "theta_hat" in internals
    has_residual = "u_base" in commands and "u_residual" in commands
    rows = 3 + int(has_sliding) + int(has_residual)
    fig = Figure(figsize=(12.0, 3.4 * rows + 0.6), layout="constrained")
    gs = fig.add_gridspec(rows, 2)

    _panel_xy(fig.add_subplot(gs[0, 0]), ser, k0, k1, error_gain, in_window)
    _panel_errors(fig.add_subplot(gs[0, 1]), ser, k0, k1, result, in_window)
    ax_ur = fig.add_subplot(gs[1, 0])
    _panel_effort(ax_ur, ser, 0, "radial", "N")
    _panel_effort(fig.add_subplot(gs[1, 1], sharex=ax_ur), ser, 1, "rotational", "N m")
    row = 2
    if has_residual:
        for j, (what, unit) in enumerate((("radial", "N"), ("rotational", "N m"))):
            _panel_residual(fig.add_subplot(gs[row, j], sharex=ax_ur), t, commands, j, what, unit)
        row += 1
    if has_sliding:
        _panel_sliding(fig.add_subplot(gs[row, 0], sharex=ax_ur), fig.add_subplot(gs[row, 1], sharex=ax_ur), t,
                       internals)  # fmt: skip
    if has_theta:
        _panel_theta(fig.add_subplot(gs[rows - 1, 0], sharex=ax_ur), t, internals["theta_hat"], plant)
        ax_log = fig.add_subplot(gs[rows - 1, 1], sharex=ax_ur)
    else:
        ax_log = fig.add_subplot(gs[rows - 1, :], sharex=ax_ur)
    _panel_log_errors(ax_log, ser, k0, k1, in_window)

    if result.diverged:
        metric = f"DIVERGED at t = {result.divergence_time:.2f} s ({result.reason})"
    elif result.rms_r is not None and result.rms_phi is not None:
        metric = f"rms_r = {result.rms_r:.3e} m, rms_phi = {result.rms_phi:.3e} m"
    else:
        metric = "episode not finished"
    fig.suptitle(f"{title + ':  ' if title else ''}{metric}", fontsize=13)
    return fig


def _panel_xy(
    ax: Any, ser: dict[str, np.ndarray], k0: int, k1: int, error_gain: float | None, in_window: bool
) -> None:
    p = _polar_to_xy(ser["q"])
    p_d = _polar_to_xy(ser["q_d"])
    e = p[k0:k1] - p_d[k0:k1]
    finite = np.all(np.isfinite(e), axis=1)
    e_max = float(np.max(np.hypot(e[finite, 0], e[finite, 1]))) if finite.any() else 0.0
    size = float(np.max(np.ptp(p_d, axis=0)))
    gain = auto_error_gain(e_max, size) if error_gain is None else float(error_gain)
    if not (math.isfinite(gain) and gain > 0):
        raise SosmcError(f"error_gain must be > 0, got {error_gain!r} [1]")
    ax.plot(p_d[:, 0], p_d[:, 1], color="0.55", lw=1.2, ls="--", label="desired $p_d$")
    ax.plot(p[:, 0], p[:, 1], color="C0", lw=0.9, alpha=0.7, label="actual $p$ (true scale)")
    mag = p_d[k0:k1] + gain * e
    span = "metric window" if in_window else "whole episode"
    ax.plot(mag[:, 0], mag[:, 1], color="C1", lw=1.4, label=f"$p_d + {gain:g}\\,(p - p_d)$, {span}")
    ax.plot([0.0], [0.0], marker="o", color="0.2", ms=6, ls="none", label="base (rotational joint)")
    lo = np.minimum(p_d.min(axis=0), 0.0)  # the base at the origin stays in view
    hi = np.maximum(p_d.max(axis=0), 0.0)
    pad = 0.12 * size + 1e-3
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - 2.5 * pad, hi[1] + 2.5 * pad)  # room for the legend
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"end-effector path, error magnified {gain:g}\u00d7 (max {_fmt_len(e_max)})")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)


def _shade_window(ax: Any, t: np.ndarray, k0: int, k1: int, in_window: bool) -> None:
    if in_window:
        ax.axvspan(t[k0], t[min(k1, len(t) - 1)], color="0.5", alpha=0.08, lw=0, label="metric window")


def _panel_errors(
    ax: Any, ser: dict[str, np.ndarray], k0: int, k1: int, result: TrackingResult, in_window: bool
) -> None:
    raw = ser["err"]
    fin = raw[k0:k1][np.all(np.isfinite(raw[k0:k1]), axis=1)]
    shown = float(np.max(np.abs(fin))) if len(fin) else 0.0
    scale, unit = (_UM, "\u00b5m") if shown < 5e-3 else (1e3, "mm")  # unit of the range on display
    t, err = ser["t"], raw * scale
    lab_r = "$e_r = r_d - r$"
    lab_p = r"$e_\varphi = r_d(\varphi_d - \varphi)$"
    if result.rms_r is not None and result.rms_phi is not None:
        lab_r += f" (rms {result.rms_r * scale:.1f} {unit})"
        lab_p += f" (rms {result.rms_phi * scale:.1f} {unit})"
    ax.plot(t, err[:, 0], color="C0", lw=1.0, label=lab_r)
    ax.plot(t, err[:, 1], color="C3", lw=1.0, label=lab_p)
    _shade_window(ax, t, k0, k1, in_window)
    win = err[k0:k1]
    win = win[np.all(np.isfinite(win), axis=1)]
    if in_window and len(win):
        lim = 1.3 * float(np.max(np.abs(win))) + 1e-9
        full = np.abs(err[np.all(np.isfinite(err), axis=1)])
        peak = float(full.max()) if len(full) else 0.0
        if peak > lim:
            ax.set_ylim(-lim, lim)
            kp = int(np.nanargmax(np.max(np.abs(np.nan_to_num(err, nan=0.0)), axis=1)))
            ax.text(0.99, 0.03, f"zoomed to the metric window; peak {_fmt_len(peak / scale)} at t = {t[kp]:.2f} s",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=8, color="0.3")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"tracking error [{unit}]")
    ax.set_title("tracking errors (radial and tangential)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)


def _panel_log_errors(ax: Any, ser: dict[str, np.ndarray], k0: int, k1: int, in_window: bool) -> None:
    t, err = ser["t"], np.abs(ser["err"]) * _UM
    floor = 1e-3  # 1 nm: keeps exact zeros (the first sample) on the log axis
    ax.semilogy(t, np.maximum(err[:, 0], floor), color="C0", lw=0.9, label="$|e_r|$")
    ax.semilogy(t, np.maximum(err[:, 1], floor), color="C3", lw=0.9, label=r"$|e_\varphi|$")
    _shade_window(ax, t, k0, k1, in_window)
    pos = err[1:][np.isfinite(err[1:]) & (err[1:] > 0)]
    if len(pos):
        ax.set_ylim(max(floor, 0.3 * float(np.min(pos))), 3.0 * float(np.max(pos)))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|tracking error| [\u00b5m]")
    ax.set_title("error magnitudes, log scale (start-up transient included)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)


def _panel_effort(ax: Any, ser: dict[str, np.ndarray], j: int, what: str, unit: str) -> None:
    t, u, f = ser["t"], ser["u"], ser["f"]
    sym = "F" if j == 0 else "T"
    if len(u):
        ax.step(t[: len(u)], u[:, j], where="post", color="C2", lw=1.0, label=f"command $u_{{{sym}}}$ (ZOH)")
    ax.plot(t, f[:, j], color="C4", lw=1.0, ls="--", label=f"delivered ${sym}$ (motor output)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{'force' if j == 0 else 'torque'} [{unit}]")
    ax.set_title(f"{what} joint: command and motor {'force' if j == 0 else 'torque'}")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)


def _panel_residual(ax: Any, t: np.ndarray, commands: dict[str, np.ndarray], j: int, what: str, unit: str) -> None:
    """A residual agent's command split: the base controller's ``u_base`` and the agent's ``u_residual``."""
    ub, ur = commands["u_base"], commands["u_residual"]
    sym = "F" if j == 0 else "T"
    tk = t[: len(ub)]
    ax.step(tk, ub[:, j], where="post", color="C2", lw=1.0, label=f"base controller $u_{{base,{sym}}}$")
    ax.step(tk, ur[:, j], where="post", color="C1", lw=1.0, label=f"agent's residual $u_{{res,{sym}}}$")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{'force' if j == 0 else 'torque'} [{unit}]")
    ax.set_title(f"{what} joint: residual and base command ($u = u_{{base}} + u_{{res}}$)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)


def _panel_sliding(ax_a: Any, ax_b: Any, t: np.ndarray, internals: dict[str, np.ndarray]) -> None:
    if "s" in internals:
        s = internals["s"]
        ts = t[: len(s)]
        ax_a.plot(ts, s[:, 0], color="C0", lw=1.0, label="$s_r$ [m]")
        ax_a.plot(ts, s[:, 1], color="C3", lw=1.0, label=r"$s_\varphi$ [rad]")
        ax_a.set_ylabel("s [m, rad]")
        ax_a.set_title("sliding variable s")
    else:
        v = internals["v"]
        ax_a.plot(t[: len(v)], v[:, 0], color="C0", lw=1.0, label="$v_r$ [m/s]")
        ax_a.plot(t[: len(v)], v[:, 1], color="C3", lw=1.0, label=r"$v_\varphi$ [rad/s]")
        ax_a.set_ylabel("v [m/s, rad/s]")
        ax_a.set_title("filtered error v (Kelly, eq. 3)")
    if "s_dot" in internals:
        sd = internals["s_dot"]
        ax_b.plot(t[: len(sd)], sd[:, 0], color="C0", lw=1.0, label=r"$\dot s_r$ [m/s]")
        ax_b.plot(t[: len(sd)], sd[:, 1], color="C3", lw=1.0, label=r"$\dot s_\varphi$ [rad/s]")
        ax_b.set_ylabel(r"$\dot s$ [m/s, rad/s]")
        ax_b.set_title(r"$\dot s$ (eq. 2), drives the adaptation")
    elif "theta_hat_dot" in internals:
        td = internals["theta_hat_dot"]
        units = ("kg/s", "kg m/s", "kg m$^2$/s")
        for i in range(3):
            lab = rf"$\dot{{\hat\theta}}_{i + 1}$ [{units[i]}]"
            ax_b.plot(t[: len(td)], td[:, i], color=f"C{i}", lw=1.0, label=lab)
        ax_b.set_ylabel(r"$\dot{\hat\theta}$ [kg/s, kg m/s, kg m$^2$/s]")
        ax_b.set_title("adaptation rate (clipped)")
    for ax in (ax_a, ax_b):
        ax.axhline(0.0, color="0.3", lw=0.6)
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)


def _panel_theta(ax: Any, t: np.ndarray, theta_hat: np.ndarray, plant: PlantParams | Context) -> None:
    units = ("kg", "kg m", "kg m$^2$")
    truth = plant.theta
    th = t[: len(theta_hat)]
    for i in range(3):
        ax.plot(th, theta_hat[:, i], color=f"C{i}", lw=1.3,
                label=rf"$\hat\theta_{i + 1}$ [{units[i]}]")
        ax.axhline(truth[i], color=f"C{i}", lw=1.0, ls="--",
                   label=rf"true $\theta_{i + 1}$ = {truth[i]:.4g} {units[i]}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\hat\theta$, $\theta$ [kg, kg m, kg m$^2$]")
    ax.set_title(r"parameter estimate $\hat\theta$ against the plant's $\theta$")
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.3 * (hi - lo))  # room for the legend
    ax.legend(loc="upper right", fontsize=7.5, ncol=3)
    ax.grid(alpha=0.3)


def save_episode_plot(rollout: TrackingResult | Rollout, path: str | Path, dpi: int = 110, **kwargs: Any) -> Path:
    """Draw :func:`plot_episode` and write it to ``path`` (PNG, PDF or SVG by its suffix).

    Parameters
    ----------
    rollout : TrackingResult or Rollout
        The episode.
    path : str or Path
        Output file; its folder is created if needed. Suffix one of :data:`PLOT_FORMATS`.
    dpi : int
        Resolution of raster output [dots per inch].
    **kwargs
        Passed to :func:`plot_episode`.

    Returns
    -------
    Path
        The written file.
    """
    path = check_output_path(path, PLOT_FORMATS)
    if not (isinstance(dpi, int) and dpi > 0):
        raise SosmcError(f"dpi must be a positive integer, got {dpi!r}")
    fig = plot_episode(rollout, **kwargs)
    fig.savefig(path, dpi=dpi)
    return path


def check_output_path(path: str | Path, formats: tuple[str, ...]) -> Path:
    """Validate an output file name by its suffix and create its folder.

    Raises
    ------
    ValueError
        If the suffix is not one of ``formats`` (the message lists them).
    """
    p = Path(path)
    if p.suffix.lower() not in formats:
        raise SosmcError(f"Unsupported output file {str(p)!r}: the suffix must be one of {list(formats)}")
    if p.exists() and p.is_dir():
        raise SosmcError(f"output {str(p)!r} is a directory; give a file name ending in one of {list(formats)}")
    p.parent.mkdir(parents=True, exist_ok=True)
    return p
