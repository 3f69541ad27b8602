"""Gymnasium environment of the RT-robot benchmark: a thin stateful shell over the kernels."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from ..errors import SosmcError, check_finite, check_positive, check_real
from ..sim.context import Context, JointMotor
from ..sim.dynamics import N_STATE, X_F, X_PHI, X_PHI_DOT, X_R, X_R_DOT, X_T
from ..sim.integrate import DEFAULT_ATOL, DEFAULT_RTOL
from ..sim.kernel import (
    C_ATOL,
    C_CONTROL_COST_WEIGHT,
    C_DELAY,
    C_DIVERGENCE_COST,
    C_INV_L2,
    C_QUANT,
    C_REWARD_CLIP,
    C_REWARD_LOG,
    C_RTOL,
    C_TS,
    C_U_MAX,
    F_ERR,
    F_H,
    F_NOISE,
    F_U,
    F_VALUES,
    F_X,
    H_ERR,
    H_MEAS,
    H_U,
    H_X,
    I_K,
    I_N_EVALS,
    I_STATUS,
    N_CFG,
    N_FBUF,
    N_HIST,
    N_IBUF,
    N_OBS,
    N_VALUES,
    OBS_BOUND,
    OBS_NAMES,
    OBS_UNITS,
    REWARDS,
    V_F,
    V_Q_D,
    V_QBAR,
    V_U,
    measure_into,
    observe_into,
    step_single,
    worst_tracking_cost,
)
from ..sim.metrics import (
    STATUS_OK,
    TrackingResult,
    divergence_reason,
    effort_stats,
    metric_defined,
    metric_window,
    window_rms,
)
from ..sim.params import PlantParams, check_rigid
from ..sim.trajectories import CartesianPath
from .checks import check_actions, check_options, check_seed, is_fast_action, real_array, short_repr

#: The keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("context", "plant", "q0", "q_dot0")
#: The older keywords of the environments, folded into a :class:`~sosmc_gym.sim.context.Context`.
CONTEXT_KEYWORDS = ("plant", "trajectory", "n_revolutions", "Ts", "u_max", "noise_std", "quantization")
#: Attributes of RTRobotEnv that are views of its packed kernel buffers.
_VIEWS = ("_X", "_h", "_U", "_noise", "_err", "_k", "_nev", "_status", "_hist_x", "_hist_err", "_hist_u")


class RTRobotEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""RT-robot tracking benchmark of "Second order sliding mode control with adaptation".

    ## Description

    A robot with one translational joint ``r`` [m] and one rotational joint ``phi`` [rad]
    (positive counter-clockwise) moves in the horizontal plane. Its end effector must track
    a Cartesian path (by default the paper's circle: centre (0.5, 0) m, radius 0.25 m, one
    revolution per 2 s, counter-clockwise from (0.75, 0)). The plant is eq. 4 of the paper
    driven through first-order DC-motor dynamics (force ``F`` [N], torque ``T`` [N m]) that
    no controller models; ``rigid=True`` removes them (``f = u``). The agent acts at 100 Hz
    with a zero-order hold; between samples the ODE is integrated by an error-controlled
    Bogacki-Shampine 3(2) scheme synchronized with the samples.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the command ``u = a * u_max`` (force, torque). Actions are
    clipped to [-1, 1]: ``u_max`` is the actuator limit.

    | Num | Action        | Min | Max | Unit |
    |-----|---------------|-----|-----|------|
    | 0   | F command / u_max[0] | -1 | 1 | N / u_max[0] |
    | 1   | T command / u_max[1] | -1 | 1 | N m / u_max[1] |

    ## Observation Space

    ``Box(-1e6, 1e6, (14,), float32)`` (entries clipped to that range; a run diverges long before);
    names in ``OBS_NAMES``. ``q``, ``q_dot`` are the
    measurements (noisy and quantized if configured, and those of sample ``max(k - delay, 0)`` with a
    measurement delay); the reference entries are never delayed; the motor states are not observed.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0   | r           | -1e6 | 1e6 | m |
    | 1   | phi         | -1e6 | 1e6 | rad |
    | 2   | r_dot       | -1e6 | 1e6 | m/s |
    | 3   | phi_dot     | -1e6 | 1e6 | rad/s |
    | 4   | r_d         | -1e6 | 1e6 | m |
    | 5   | phi_d       | -1e6 | 1e6 | rad |
    | 6   | r_dot_d     | -1e6 | 1e6 | m/s |
    | 7   | phi_dot_d   | -1e6 | 1e6 | rad/s |
    | 8   | r_ddot_d    | -1e6 | 1e6 | m/s^2 |
    | 9   | phi_ddot_d  | -1e6 | 1e6 | rad/s^2 |
    | 10  | rbar = r_d - r | -1e6 | 1e6 | m |
    | 11  | phibar = phi_d - phi | -1e6 | 1e6 | rad |
    | 12  | rbar_dot    | -1e6 | 1e6 | m/s |
    | 13  | phibar_dot  | -1e6 | 1e6 | rad/s |

    ## Rewards

    With the metric's true errors at the new sample, ``e_r = r_d - r`` and
    ``e_phi = r_d (phi_d - phi)`` [m] (each capped at 1 m), length scale ``l = reward_length_scale``
    and the quadratic cost ``c = (e_r^2 + e_phi^2) / l^2``:

    ``reward = -tracking - control_cost_weight * |a|^2 - divergence``

    - ``reward="log"`` (the default): ``tracking = min(log(1 + c), cap)``, by default capped at the worst
      value ``W = log(1 + (0.25 m / l)^2)`` (15.65 at ``l = 0.1 mm``: one error at the divergence
      threshold), so ``0 <= tracking <= W``; about -0.69 at an error of 0.1 mm, -9.2 at
      1 cm: informative far from the path as well as near it.
    - ``reward="quadratic"``: ``tracking = min(c, cap)``, not capped by default (the reward of v0 before
      the log default, bit for bit with ``divergence_penalty=False``).
    - ``cap`` is ``reward_clip`` when given (for the log reward in its units: a cap of 20 or more never binds
      at ``l = 0.1 mm``, where ``log(1 + c) <= log(1 + 2 / l^2) = 19.1``).
    - ``divergence`` is 0 except on the step that diverges (sample ``k``): there it charges the worst
      per-step cost for every remaining step of the horizon, ``divergence = D (n_steps - k)``, so that an
      early divergence never raises the return. ``divergence_penalty=True`` (default) takes ``D`` = the
      cap (``W`` by default for the log reward; ``(0.25 m / l)^2`` for the uncapped quadratic one), a
      number sets ``D`` itself, ``False`` turns the penalty off.

    A higher return means a lower RMS, but the benchmark metric is the RMS (``info["rms_r"]``,
    ``info["rms_phi"]``), never the reward. The terms are in ``info["reward/tracking_r"]``,
    ``info["reward/tracking_phi"]`` (``-c_r``, ``-c_phi``: the quadratic costs of each error, before any
    cap, whatever ``reward``), ``info["reward/tracking"]`` (``-tracking``), ``info["reward/control"]`` and
    ``info["reward/divergence"]``; ``reward == info["reward/tracking"] + info["reward/control"] +
    info["reward/divergence"]``. The reward is 0 at best.

    ## Starting State

    ``q(0) = q_d(0) + dq0``, ``q_dot(0) = q_dot0``, ``f(0) = 0`` with the context's offsets (0 by
    default: SPEC sections 1 and 7); ``reset(options=...)`` may override ``q0`` and ``q_dot0``.

    ## Episode End

    - Termination: divergence (SPEC section 5): a non-finite state, ``|r_d - r| > 0.25 m`` or
      ``|phi_d - phi| > 1 rad``. Then ``info["diverged"] = True`` and the observation is finite.
    - Truncation: after ``n_revolutions`` revolutions of the path (``n_steps``: 400 by default).
      The environment truncates by itself. The registered ids put it in a :class:`ContextTimeLimit`, a
      ``TimeLimit`` at the context's own ``n_steps`` (it follows a ``reset(options={"context": ...})``), so
      ``gym.make(id, context=ctx)`` runs the whole horizon of any context, and ``env.spec.max_episode_steps``
      is the horizon of the context it was made with (400 by default). An explicit
      ``gym.make(id, max_episode_steps=m)`` adds Gymnasium's own ``TimeLimit`` at ``m`` on top, which cuts a
      longer horizon at ``m``.

    ## Arguments

    | Parameter | Type | Default | Unit | Description |
    |-----------|------|---------|------|-------------|
    | plant | PlantParams | None | - | older form: simulated plant (Table 2 if None); a Context here is ``context`` |
    | rigid | bool or None | None | - | no motor dynamics (default: ``plant.rigid``, else False) |
    | trajectory | CartesianPath or str | None | - | older form: desired path, or a name in ``TRAJECTORIES`` (circle) |
    | n_revolutions | float | None | - | older form: episode length in revolutions of the path (2) |
    | Ts | float | None | s | older form: sample time (0.01) |
    | u_max | tuple of float | None | N, N m | older form: actuator limit and action scale ((250, 1000)) |
    | noise_std | tuple of float | None | m, rad, m/s, rad/s | older form: noise std of r, phi, r_dot, phi_dot (0) |
    | quantization | tuple of float | None | m, rad | older form: encoder resolution of r, phi (0: none) |
    | rtol | float | 5e-05 | - | integrator relative tolerance |
    | atol | float | 1e-08 | SI | integrator absolute tolerance |
    | reward_length_scale | float | 0.0001 | m | length scale of the tracking reward |
    | reward_clip | float or None | None | - | cap of the per-step tracking cost (None: log ``W``, quadratic none) |
    | control_cost_weight | float | 0.0 | - | weight of ``|a|^2`` |
    | render_mode | str or None | None | - | ``"rgb_array"`` (pygame or matplotlib) or ``"human"`` (pygame) |
    | context | Context or None | None | - | the whole task (a :class:`~sosmc_gym.sim.context.Context`) |
    | reward | str | "log" | - | tracking reward: ``"log"`` or ``"quadratic"`` (see Rewards) |
    | divergence_penalty | bool or float | True | - | charge per remaining step on divergence (True: the cap) |

    ``context`` holds every physical and task feature (plant, one motor per joint, friction,
    disturbance, sensor, delay, ``u_max``, ``Ts``, initial offset, path, episode length; see
    :mod:`sosmc_gym.sim.context`); the older keywords build one (giving both is an error). The
    controllers' initial estimate ``context.theta_hat0`` is for the policy: the env has no controller.

    ## Info

    Every step: ``t`` [s], ``k``, ``q_d``, ``qbar`` (true error) [m, rad], ``u`` (applied, after
    the limit) [N, N m], ``f`` (delivered) [N, N m], ``n_rhs_evals``, ``diverged`` and the reward
    terms (``reward/tracking_r``, ``reward/tracking_phi``, ``reward/tracking``, ``reward/control``,
    ``reward/divergence``). At the episode's end also ``rms_r``, ``rms_phi`` [m] (None if diverged),
    ``divergence_time`` [s] and ``reason``. :meth:`result` returns the whole episode as a
    :class:`~sosmc_gym.sim.metrics.TrackingResult` with its time series.

    ## Version History

    - v0: initial release (the benchmark of SPEC sections 1 to 5); contexts (SPEC section 7) added
      without changing any default result. Issue 17: the default reward became the capped log reward with
      the divergence penalty (``reward="quadratic", divergence_penalty=False`` is the former one), the
      registrations set ``max_episode_steps``; observations, dynamics and the metric are unchanged.
      Issue 30: the registered limit follows the context's horizon (:class:`ContextTimeLimit`) instead of
      a fixed 400, which cut longer horizons short without a metric.
    """

    #: every mode the env can render; an instance's ``metadata["render_modes"]`` holds those of this installation
    #: (:func:`~sosmc_gym.envs.rendering.available_render_modes`: ``"human"`` needs pygame, ``"rgb_array"`` pygame
    #: or matplotlib)
    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 100}  # noqa: RUF012

    def __init__(
        self,
        plant: PlantParams | Context | None = None,
        rigid: bool | None = None,
        trajectory: CartesianPath | str | None = None,
        n_revolutions: float | None = None,
        Ts: float | None = None,
        u_max: tuple[float, float] | None = None,
        noise_std: tuple[float, float, float, float] | None = None,
        quantization: tuple[float, float] | None = None,
        rtol: float = DEFAULT_RTOL,
        atol: float = DEFAULT_ATOL,
        reward_length_scale: float = 1e-4,
        reward_clip: float | None = None,
        control_cost_weight: float = 0.0,
        render_mode: str | None = None,
        context: Context | None = None,
        reward: str = "log",
        divergence_penalty: bool | float = True,
    ) -> None:
        if isinstance(plant, Context):  # RTRobotEnv(ctx): the context given positionally
            if context is not None:
                raise SosmcError("give the context once: as the first argument or as context=, not both")
            plant, context = None, plant
        legacy = {"plant": plant, "trajectory": trajectory, "n_revolutions": n_revolutions, "Ts": Ts,
                  "u_max": u_max, "noise_std": noise_std, "quantization": quantization}  # fmt: skip
        ctx = make_context(context, **legacy)
        scalars = (("rtol", rtol, "1"), ("atol", atol, "SI"), ("reward_length_scale", reward_length_scale, "m"),
                   ("control_cost_weight", control_cost_weight, "1"))  # fmt: skip
        for name, value, unit in scalars:
            check_real(name, value, unit)
        if reward_clip is not None:
            check_real("reward_clip", reward_clip, "1")
        # rigid= fixes the motor model for good; otherwise a PlantParams (here or at reset) brings its own flag
        self._rigid_fixed = rigid is not None
        self._rigid = (plant.rigid if plant is not None else False) if rigid is None else check_rigid(rigid)
        check_positive("rtol", rtol, "1")
        check_positive("atol", atol, "SI")
        self.rtol = float(rtol)
        self.atol = float(atol)
        check_positive("reward_length_scale", reward_length_scale, "m")
        self.reward_length_scale = float(reward_length_scale)
        try:  # 1/l^2 must be a finite float64 (else the reward is inf or NaN, or l**2 raises OverflowError)
            inv_l2_finite = math.isfinite(1.0 / self.reward_length_scale**2)
        except (OverflowError, ZeroDivisionError):
            inv_l2_finite = False
        if not inv_l2_finite:
            raise SosmcError(
                "reward_length_scale must keep 1/l^2 a finite float64 (about 1e-154 m < l < 1e154 m), "
                f"got reward_length_scale={reward_length_scale!r} m"
            )
        if reward_clip is not None:
            check_positive("reward_clip", reward_clip, "1")
        self.reward_clip = None if reward_clip is None else float(reward_clip)
        check_finite("control_cost_weight", control_cost_weight, "1")
        if control_cost_weight < 0:
            raise SosmcError(f"control_cost_weight must be >= 0, got {control_cost_weight!r}")
        self.control_cost_weight = float(control_cost_weight)
        self.reward, self.divergence_penalty, self.tracking_cap, self.divergence_cost = reward_settings(
            reward, self.reward_length_scale, self.reward_clip, divergence_penalty
        )
        if render_mode is not None and not isinstance(render_mode, str):
            raise TypeError(f"render_mode must be None or a str, got {render_mode!r}")
        if render_mode is not None and render_mode not in type(self).metadata["render_modes"]:
            raise SosmcError(
                f"Unknown render_mode {render_mode!r}. Available: {type(self).metadata['render_modes']}"
            )
        from .rendering import available_render_modes, missing_render_dependency

        # the modes this installation draws (pygame: both; matplotlib only: rgb_array), so that Gymnasium's
        # check_env, which builds the env in every declared mode, passes on any install
        self.metadata = {**type(self).metadata, "render_modes": available_render_modes()}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise missing_render_dependency(render_mode)
        self.render_mode = render_mode

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(N_OBS,), dtype=np.float32)
        self.obs_names = OBS_NAMES
        self.obs_units = OBS_UNITS
        self._inv_l2 = 1.0 / self.reward_length_scale**2
        # kernel buffers (batch of one), packed so that the compiled step takes few arguments
        # (numba's call overhead grows with their number); _X, _h, ... are views (_bind_views)
        # (layouts: the F_*, I_*, H_* offsets of sosmc_gym.sim.kernel)
        self._fbuf = np.zeros((1, N_FBUF))  # X (6) | h | U (2) | noise (4) | err (2) | info values (8)
        self._ibuf = np.zeros((1, N_IBUF), dtype=np.int64)  # k | n_rhs_evals | status
        self._hist = np.zeros((1, N_HIST))  # per sample: x (6) | err (2) | u (2, of the sample before) | meas (4)
        self._obs = np.zeros((1, N_OBS), dtype=np.float32)
        self._bind_views()
        self._apply_context(ctx)
        self._h[0] = self.Ts / 8.0
        self._needs_reset = True
        self._done = False
        self._warned_done = False
        self._renderer: Any = None

    def _apply_context(self, ctx: Context, table: np.ndarray | None = None) -> None:
        """Make ``ctx`` the task of this and later episodes (every setting derived from it; ``table``: its
        reference table if already built)."""
        self._context = ctx
        self._P = ctx.plant_vector(self._rigid)[None, :]
        self.trajectory = ctx.trajectory()
        self.Ts = ctx.Ts
        self.n_revolutions = ctx.n_revolutions
        self.steps_per_revolution = ctx.window_steps
        self.n_steps = ctx.n_steps
        self.u_max = ctx.u_max
        self.noise_std = ctx.noise_std
        self.quantization = ctx.quantization
        self.delay = ctx.delay
        self._ref_table = reference_table(ctx) if table is None else table
        self._has_noise = any(v > 0 for v in self.noise_std)
        self._noise_std = np.asarray(self.noise_std)
        self._quant = np.asarray(self.quantization)
        self._cfg = self._kernel_config()

    # ------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the current sample [s]."""
        return float(self._k[0]) * self.Ts

    # -- read-only accessors (renderers, runners, reference simulations use these, never the buffers) --
    @property
    def context(self) -> Context:
        """The task of the current episode (and of later ones until ``reset(options={"context": ...})``)."""
        return self._context

    @property
    def rigid(self) -> bool:
        """Whether the plant has no motor dynamics (``f = u``)."""
        return self._rigid

    @property
    def plant(self) -> PlantParams:
        """The context's inertial and motor parameters as a :class:`PlantParams` (with :attr:`rigid`).

        Friction, disturbance and the rest of the context are not plant parameters (see :attr:`context`);
        raises :class:`SosmcError` if the two motors differ (a PlantParams has one motor type).
        """
        return self._context.to_plant_params(rigid=self._rigid)

    @property
    def plant_vector(self) -> np.ndarray:
        """The plant vector the kernels integrate (``P_*`` offsets, :meth:`Context.plant_vector`), a copy."""
        return self._P[0].copy()

    @property
    def k(self) -> int:
        """Index of the current sample (0 after :meth:`reset`, ``n_steps`` at the horizon)."""
        return int(self._k[0])

    @property
    def state(self) -> np.ndarray:
        """True plant state at the current sample, ``[r, phi, r_dot, phi_dot, F, T]`` (a copy).

        Units [m, rad, m/s, rad/s, N, N m]; the ``X_*`` constants of :mod:`sosmc_gym.sim.dynamics`
        index it. On the rigid plant ``F, T`` are the command applied over the last sample.
        """
        return self._X[0].copy()

    @property
    def status(self) -> int:
        """``STATUS_*`` code of the current sample (:mod:`sosmc_gym.sim.metrics`); 0 while not diverged."""
        return int(getattr(self, "_status_code", STATUS_OK))

    @property
    def metric_errors(self) -> np.ndarray:
        """The metric's errors at the current sample, ``[r_d - r, r_d (phi_d - phi)]`` [m] (a copy)."""
        return self._err[0].copy()

    @property
    def reference_table(self) -> np.ndarray:
        """The reference at every sample ``k = 0 .. n_steps``, shape (n_steps + 1, 6), read-only view.

        Columns ``q_d`` [m, rad], ``q_dot_d`` [m/s, rad/s], ``q_ddot_d`` [m/s^2, rad/s^2]
        (:meth:`CartesianPath.reference_table`).
        """
        return _read_only(self._ref_table)

    @property
    def state_history(self) -> np.ndarray:
        """True plant states at the samples ``0 .. k`` of the episode, shape (k + 1, 6), read-only view.

        Columns as :attr:`state` (on the rigid plant ``F, T`` at sample ``k`` are the command
        ``u_{k-1}``, 0 at ``k = 0``).
        """
        return _read_only(self._hist_x[: self.k + 1])

    @property
    def command_history(self) -> np.ndarray:
        """Commands ``u_0 .. u_{k-1}`` applied so far (after the limit), shape (k, 2) [N, N m], read-only view."""
        return _read_only(self._hist_u[: self.k])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode at ``q(0) = q_d(0) + dq0``, ``q_dot(0) = q_dot0``, ``f(0) = 0`` (the context's).

        Parameters
        ----------
        seed : int, optional
            Seeds the measurement-noise generator (an int >= 0).
        options : dict, optional
            ``context`` (a :class:`~sosmc_gym.sim.context.Context`: the task of this and later episodes),
            ``plant`` (PlantParams: replaces the context's inertial and motor parameters and, unless the env
            was built with ``rigid=``, the motor model by ``plant.rigid``; kept for later episodes), ``q0``
            (shape (2,), [m, rad]) and ``q_dot0`` (shape (2,), [m/s, rad/s]) for this episode. Unknown keys
            raise ValueError.

        Raises
        ------
        TypeError, SosmcError
            For a bad seed or option; the env is then exactly as it was before the call.
        """
        # validate everything first: a rejected reset changes nothing (not even the generator)
        seed = check_seed(seed)
        options = check_options(options, RESET_OPTIONS)
        ctx = options.get("context", self._context)
        if not isinstance(ctx, Context):
            raise SosmcError(f"options['context'] must be a Context, got {type(ctx).__name__}")
        if "plant" in options:
            if not isinstance(options["plant"], PlantParams):
                raise SosmcError(f"options['plant'] must be a PlantParams, got {type(options['plant']).__name__}")
            ctx = with_plant(ctx, options["plant"])
        rigid = options["plant"].rigid if "plant" in options and not self._rigid_fixed else self._rigid
        table = self._ref_table if ctx is self._context else reference_table(ctx)
        x0 = initial_state(ctx, table[0])
        if "q0" in options:
            x0[X_R:X_PHI + 1] = _vec2("q0", options["q0"], "m, rad")
        if "q_dot0" in options:
            x0[X_R_DOT:X_R_DOT + 2] = _vec2("q_dot0", options["q_dot0"], "m/s, rad/s")
        super().reset(seed=seed)
        if ctx is not self._context or rigid != self._rigid:
            self._rigid = rigid
            self._apply_context(ctx, table)
        ref0 = self._ref_table[0]
        self._X[0] = x0
        self._h[0] = self.Ts / 8.0
        self._k[0] = 0
        self._kk = 0
        self._U[0] = 0.0
        self._nev[0] = 0  # info["n_rhs_evals"] of the reset sample
        self._draw_noise()
        n = self.n_steps
        self._hist = np.zeros((n + 1, N_HIST))
        self._bind_views()
        measure_into(x0, self._noise[0], self._quant, self._hist[0, H_MEAS : H_MEAS + 4])
        st = observe_into(self._X[0], ref0, self._noise[0], self._quant, self._obs[0], self._err[0])
        self._hist_x[0] = x0
        self._hist_err[0] = self._err[0]
        self._n_rhs_total = 0
        self._needs_reset = False
        self._warned_done = False
        self._status_code = int(st)
        self._done = st != STATUS_OK
        info = self._info_step()
        if self._done:
            info.update(self._info_end())
        if self.render_mode == "human":
            self.render()
        return self._obs[0].copy(), info

    def _draw_noise(self) -> None:
        if self._has_noise:  # no generator call without noise: same-seed rollouts stay equal
            self._noise[0] = self.np_random.normal(0.0, 1.0, 4) * self._noise_std

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._needs_reset:
            raise SosmcError("Call reset() before step()")
        if is_fast_action(action, (2,)):
            a = action  # fast path: finiteness is checked by the kernel, which then changes nothing
            if self._has_noise and not (math.isfinite(a[0]) and math.isfinite(a[1])):
                check_actions(a, (2,))  # raises before the noise draw: a rejected step changes nothing
        else:
            a = check_actions(action, (2,))  # native float64 (float16, >f8, longdouble, ints), or raises
        if self._done:
            if not self._warned_done:
                gym.logger.warn(
                    "step() called after the episode ended (terminated or truncated); call reset(). "
                    "The state is frozen until then."
                )
                self._warned_done = True
            return self._obs[0].copy(), 0.0, self._status_code != STATUS_OK, self._status_code == STATUS_OK, {}
        if self._has_noise:
            self._draw_noise()
        st, c_r, c_phi, tracking, control, divergence, nev = step_single(
            a, self._cfg, self._fbuf, self._ibuf, self._P, self._ref_table, self._obs, self._hist
        )
        v = self._fbuf[0, F_VALUES : F_VALUES + N_VALUES].copy()
        if st < 0:
            check_actions(a, (2,))  # raises, naming the offending values
        self._kk += 1
        k = self._kk
        self._n_rhs_total += nev
        self._status_code = st
        terminated = st != STATUS_OK
        truncated = (not terminated) and k >= self.n_steps
        self._done = terminated or truncated

        info = {
            "t": k * self.Ts,
            "k": k,
            "q_d": v[V_Q_D : V_Q_D + 2],
            "qbar": v[V_QBAR : V_QBAR + 2],
            "u": v[V_U : V_U + 2],
            "f": v[V_F : V_F + 2],
            "n_rhs_evals": nev,
            "diverged": terminated,
            "reward/tracking_r": -c_r,
            "reward/tracking_phi": -c_phi,
            "reward/tracking": -tracking,
            "reward/control": -control,
            "reward/divergence": -divergence,
        }
        if self._done:
            info.update(self._info_end())
        if self.render_mode == "human":
            self.render()
        return self._obs[0].copy(), -tracking - control - divergence, terminated, truncated, info

    # -- rendering (sosmc_gym.envs.rendering; optional dependencies) ----------
    def render(self) -> np.ndarray | None:
        """Render the current frame: an RGB array (``"rgb_array"``) or a window (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        if self._needs_reset:
            raise SosmcError("Call reset() before render()")
        if self._renderer is None:
            from .rendering import RTRobotRenderer

            self._renderer = RTRobotRenderer(self)
        return self._renderer.render(self.render_mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # windows and surfaces do not pickle
        for name in _VIEWS:  # views of the packed buffers, rebuilt by __setstate__
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def _bind_views(self) -> None:
        """Name the parts of the packed kernel buffers (see ``__init__``)."""
        f, i, hist = self._fbuf, self._ibuf, self._hist
        self._X, self._h, self._U = f[:, F_X : F_X + N_STATE], f[:, F_H], f[:, F_U : F_U + 2]
        self._noise, self._err = f[:, F_NOISE : F_NOISE + 4], f[:, F_ERR : F_ERR + 2]
        self._k, self._nev, self._status = i[:, I_K], i[:, I_N_EVALS], i[:, I_STATUS]
        self._hist_x, self._hist_err = hist[:, H_X : H_X + N_STATE], hist[:, H_ERR : H_ERR + 2]
        self._hist_u = hist[:-1, H_U : H_U + 2]

    def _kernel_config(self) -> np.ndarray:
        """The settings :func:`~sosmc_gym.sim.kernel.step_single` reads, as one float64 array (``C_*`` offsets)."""
        cfg = np.empty(N_CFG)
        cfg[C_U_MAX : C_U_MAX + 2] = self.u_max
        cfg[C_TS], cfg[C_RTOL], cfg[C_ATOL] = self.Ts, self.rtol, self.atol
        cfg[C_INV_L2], cfg[C_REWARD_CLIP] = self._inv_l2, self.tracking_cap
        cfg[C_CONTROL_COST_WEIGHT] = self.control_cost_weight
        cfg[C_REWARD_LOG] = 1.0 if self.reward == "log" else 0.0
        cfg[C_DIVERGENCE_COST] = self.divergence_cost
        cfg[C_QUANT : C_QUANT + 2] = self.quantization
        cfg[C_DELAY] = float(self.delay)
        return cfg

    # ------------------------------------------------------------------
    def _info_step(self) -> dict[str, Any]:
        k = int(self._k[0])
        x = self._X[0]
        q_d = self._ref_table[k, 0:2]
        return {
            "t": k * self.Ts,
            "k": k,
            "q_d": q_d.copy(),
            "qbar": q_d - x[X_R : X_PHI + 1],
            "u": self._U[0].copy(),
            "f": (self._U[0] if self._rigid else x[X_F:X_T + 1]).copy(),
            "n_rhs_evals": int(self._nev[0]),
            "diverged": self._status_code != STATUS_OK,
        }

    def _metric(self) -> dict[str, Any]:
        """The episode's metric so far (SPEC section 5, :mod:`sosmc_gym.sim.metrics`).

        ``rms_r``, ``rms_phi`` [m] (None unless the horizon was reached without diverging),
        ``divergence_time`` [s] (None unless diverged) and ``reason``.
        """
        k = int(self._k[0])
        diverged = self._status_code != STATUS_OK
        rms_r = rms_phi = None
        if metric_defined(self._status_code, k, self.n_steps):
            k0, k1 = metric_window(self.n_steps, self.steps_per_revolution)
            rms_r, rms_phi = window_rms(self._hist_err, k0, k1)
        return {
            "rms_r": rms_r,
            "rms_phi": rms_phi,
            "divergence_time": k * self.Ts if diverged else None,
            "reason": divergence_reason(self._status_code, k),
        }

    def _info_end(self) -> dict[str, Any]:
        # the scalars of result(), without building its time series (this runs at every episode end)
        return {**self._metric(), "episode_n_rhs_evals": self._n_rhs_total}

    def result(self) -> TrackingResult:
        """The episode so far as a :class:`TrackingResult` (metric, effort, time series).

        ``rms_r``/``rms_phi`` are defined once the episode has reached its horizon
        without diverging; before that (or when diverged) they are None.
        """
        if self._needs_reset:
            raise SosmcError("Call reset() before result()")
        k = int(self._k[0])
        x = self._hist_x[: k + 1]
        u = self._hist_u[:k]
        err = self._hist_err[: k + 1]
        series = {
            "t": np.arange(k + 1) * self.Ts,
            "q": x[:, X_R : X_PHI + 1].copy(),
            "q_dot": x[:, X_R_DOT : X_PHI_DOT + 1].copy(),
            "f": x[:, X_F : X_T + 1].copy(),
            "q_d": self._ref_table[: k + 1, 0:2].copy(),
            "q_dot_d": self._ref_table[: k + 1, 2:4].copy(),
            "u": u.copy(),
            "err": err.copy(),
        }
        if self._rigid and k > 0:
            series["f"][1:] = u
        rms_u, peak_u, tv = effort_stats(u, self.Ts)
        return TrackingResult(
            **self._metric(),
            diverged=self._status_code != STATUS_OK,
            rms_u=rms_u,
            peak_u=peak_u,
            chattering=tv,
            n_rhs_evals=self._n_rhs_total,
            series=series,
        )


class ContextTimeLimit(TimeLimit):
    """A ``TimeLimit`` at the horizon of the wrapped env's context (``env.unwrapped.n_steps``).

    The entry points of the registered ids wrap their env in it (:func:`make_env`): the env truncates itself
    at its context's ``n_steps``, and this limit is the same number, read again at every reset (a
    ``reset(options={"context": ...})`` may change it), so it ends no episode differently. It is there for
    the spec readers: ``env.spec.max_episode_steps`` is the horizon of the context the env was made with
    (Gymnasium's wrappers keep the spec they first read), and wrappers such as ``TimeAwareObservation`` find
    their limit. The registrations themselves set ``max_episode_steps=None``, so
    that ``gym.make`` adds no fixed ``TimeLimit`` of its own unless the user passes ``max_episode_steps``.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env, int(env.unwrapped.n_steps))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        out = super().reset(seed=seed, options=options)
        self._max_episode_steps = int(self.env.unwrapped.n_steps)  # the horizon of this episode's context
        self._cached_spec = None
        return out


def make_env(**kwargs: Any) -> ContextTimeLimit:
    """The entry point of ``"RTRobot-v0"`` and ``"RTRobotRigid-v0"``: ``RTRobotEnv(**kwargs)`` in a
    :class:`ContextTimeLimit` (the limit follows the context's horizon)."""
    return ContextTimeLimit(RTRobotEnv(**kwargs))


def reward_settings(
    reward: str, reward_length_scale: float, reward_clip: float | None, divergence_penalty: bool | float
) -> tuple[str, bool | float, float, float]:
    """Check the reward options of the environments and resolve their caps (:class:`RTRobotEnv`, Rewards).

    Parameters
    ----------
    reward : str
        ``"log"`` or ``"quadratic"``.
    reward_length_scale : float
        ``l`` [m] (checked by the caller).
    reward_clip : float or None
        The cap of the per-step tracking cost (checked by the caller); None: the default of ``reward``.
    divergence_penalty : bool or float
        True: charge the cap per remaining step on divergence; a number > 0: that charge; False: none.

    Returns
    -------
    reward, divergence_penalty : str, bool or float
        As given (a number as a float).
    tracking_cap : float
        The cap of the tracking cost (``inf``: none).
    divergence_cost : float
        The charge per remaining step on divergence (0: none).

    Raises
    ------
    SosmcError, TypeError
        For an unknown ``reward`` or a ``divergence_penalty`` that is neither a bool nor a number > 0.
    """
    if not isinstance(reward, str) or reward not in REWARDS:
        raise SosmcError(f"Unknown reward {reward!r}. Available: {list(REWARDS)}")
    worst = worst_tracking_cost(reward, reward_length_scale)
    if reward_clip is not None:
        cap = float(reward_clip)
    else:
        cap = worst if reward == "log" else math.inf
    if isinstance(divergence_penalty, (bool, np.bool_)):
        on = bool(divergence_penalty)
        cost = (cap if math.isfinite(cap) else worst) if on else 0.0
        return reward, on, cap, cost
    check_real("divergence_penalty", divergence_penalty, "1 per step")
    check_positive("divergence_penalty", divergence_penalty, "1 per step")
    return reward, float(divergence_penalty), cap, float(divergence_penalty)


def make_context(context: Context | None = None, **legacy: Any) -> Context:
    """The context of the environments' arguments: ``context``, or the older keywords folded into one.

    ``legacy`` holds the keywords of :data:`CONTEXT_KEYWORDS` (None: not given); giving one of them together
    with ``context`` is an error naming it.
    """
    unknown = sorted(set(legacy) - set(CONTEXT_KEYWORDS))
    if unknown:
        raise TypeError(f"unknown context keywords {unknown}; valid: {list(CONTEXT_KEYWORDS)}")
    given = [name for name, value in legacy.items() if value is not None]
    if context is None:
        plant = legacy.get("plant")
        if plant is not None and not isinstance(plant, PlantParams):
            raise SosmcError(f"plant must be a PlantParams, got {type(plant).__name__}")
        return Context.from_env_kwargs(**{name: legacy[name] for name in given})
    if not isinstance(context, Context):
        raise SosmcError(f"context must be a sosmc_gym.sim.context.Context, got {type(context).__name__}")
    if given:
        raise SosmcError(
            f"give either context= or the keywords {given}, not both: a Context already holds them "
            "(use context.replace(...) to change a feature)"
        )
    return context


def reference_table(ctx: Context) -> np.ndarray:
    """The context's reference at its samples ``k = 0 .. n_steps``, shape (n_steps + 1, 6)."""
    return ctx.trajectory().reference_table(ctx.Ts, ctx.n_steps)


def with_plant(ctx: Context, plant: PlantParams) -> Context:
    """``ctx`` with the inertial parameters and the (equal) motors of ``plant``; no payload."""
    m = plant.motor
    return dataclasses.replace(
        ctx, theta1=plant.theta1, payload=0.0, theta2=plant.theta2, theta3=plant.theta3,
        motor_r=JointMotor(i=m.i_r, R=m.R, L=m.L, k_m=m.k_m, J_m=m.J_m),
        motor_phi=JointMotor(i=m.i_phi, R=m.R, L=m.L, k_m=m.k_m, J_m=m.J_m),
    )  # fmt: skip


def initial_state(ctx: Context, ref0: np.ndarray) -> np.ndarray:
    """The context's initial plant state ``[q_d(0) + dq0, q_dot0, 0, 0]`` (SPEC sections 1 and 7), shape (6,).

    ``ref0`` is row 0 of the context's reference table (:meth:`CartesianPath.reference_table`).
    """
    x0 = np.zeros(N_STATE)
    x0[X_R] = ref0[0] + ctx.dq0[0]
    x0[X_PHI] = ref0[1] + ctx.dq0[1]
    x0[X_R_DOT], x0[X_PHI_DOT] = ctx.q_dot0
    return x0


def _read_only(a: np.ndarray) -> np.ndarray:
    """A view of ``a`` that cannot be written to (the env's buffers stay the env's)."""
    v = a.view()
    v.flags.writeable = False
    return v


def _vec2(name: str, v: Any, unit: str) -> np.ndarray:
    a = real_array(name, v, unit)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise SosmcError(f"{name} must be 2 finite numbers [{unit}], got {short_repr(v)}")
    return a

