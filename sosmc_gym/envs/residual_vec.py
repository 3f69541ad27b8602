"""Native batched residual and direct environments: the RL tasks at the speed of the batched kernel.

:class:`RTRobotResidualVectorEnv` is ``num_envs`` copies of the residual task
(:class:`~sosmc_gym.envs.wrappers.ResidualAction` around :class:`~sosmc_gym.RTRobotEnv`, the id
``RTRobotResidual-v0``) in one :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv`: the base controllers of
all rows run in one call of their batched control-law kernel (:mod:`sosmc_gym.controllers.laws`), the
residual is scaled and added as the scalar wrapper does it, and the observation features (the 26 of
``observation="full"`` or the 21 of ``"invariant"``) are built in array form. :class:`RTRobotScaledVectorEnv`
is the direct task (:class:`~sosmc_gym.envs.wrappers.ScaledObservation` batched). It is the
``vector_entry_point`` of ``RTRobotResidual-v0``:

>>> import gymnasium as gym, sosmc_gym
>>> envs = gym.make_vec("RTRobotResidual-v0", num_envs=64, vectorization_mode="vector_entry_point")
>>> envs.single_observation_space.shape
(26,)

Each row has its own context (:class:`~sosmc_gym.sim.context.Context`), and with ``context_space`` a new one
is drawn at each of that row's resets (domain randomization inside one batch). Row ``i`` equals a scalar
residual env with the same context (``ResidualAction(RTRobotEnv(context=ctx), base, theta_hat0=ctx.theta_hat0)``,
reset with ``seed + i``) bit for bit: observations, rewards, flags and info, across autoresets
(``tests/test_residual_vec.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly, ReferenceController
from ..controllers.base import command_to_action
from ..controllers.laws import (
    D_E,
    N_CTRL_STATE,
    N_DIAG,
    N_THETA,
    S_S,
    S_THETA_HAT,
    kelly_step_batch,
    pd_step_batch,
    sosmc_step_batch,
)
from ..errors import SosmcError, check_positive
from ..sim.context import Context, ContextSpace
from ..sim.kernel import N_OBS
from ..sim.params import G_THETA_HAT0, THETA_HAT_NOMINAL
from .checks import check_actions, check_options, check_seed, is_fast_action, short_repr
from .vector_env import (
    END_INFO_KEYS,
    RESET_OPTIONS,
    REWARD_INFO_KEYS,
    STEP_INFO_KEYS,
    RTRobotVectorEnv,
    check_episode_limit,
    check_sizes,
    info_subset,
)
from .wrappers import (
    DEFAULT_RESIDUAL_SCALE,
    INVARIANT_OBSERVATIONS,
    N_HISTORY_ENTRIES,
    N_RESIDUAL_OBS,
    OBS_CLIP,
    OBS_SCALE,
    S_DOT_SCALE,
    SCALED_OBS_NAMES,
    THETA_SCALE,
    U_SCALE,
    check_history,
    check_residual_observation,
    history_index,
    history_names,
    invariant_features,
    make_base_controller,
    observation_sense,
    push_history,
    residual_obs_names,
    s_scale,
)

#: A context sampler, ``sampler(rng, row) -> Context`` (``rng``: the row's generator).
ContextSampler = Callable[[np.random.Generator, int], Context]

_THETA_NOM = np.asarray(THETA_HAT_NOMINAL)


def _kernel_of(ctrl: ReferenceController) -> tuple[Callable[..., None], bool]:
    """The batched law kernel of ``ctrl`` and whether it is modified SOSMC."""
    if isinstance(ctrl, AdaptiveSOSMC):
        return sosmc_step_batch, ctrl.modified
    if isinstance(ctrl, Kelly):
        return kelly_step_batch, False
    if isinstance(ctrl, ComputedTorquePD):
        return pd_step_batch, False
    raise SosmcError(
        f"the batched residual env runs AdaptiveSOSMC, Kelly or ComputedTorquePD base controllers, "
        f"got a {type(ctrl).__name__}"
    )


class _TaskVectorEnv(VectorEnv):
    """Common part: the inner batched env, per-row contexts (resampled at resets), autoreset, info."""

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int,
        context: Context | Sequence[Context] | None,
        context_space: Any,
        autoreset_mode: str | AutoresetMode,
        env_kwargs: dict[str, Any],
    ) -> None:
        if "num_envs" in env_kwargs:
            raise TypeError("num_envs given twice")
        check_sizes(num_envs, env_kwargs.get("num_threads", 1))  # before anything is allocated
        # the inner env autoresets nothing by itself in SameStep mode: this class resets the ended rows
        # (with their next contexts) exactly once, as a scalar env's reset does
        try:
            mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise SosmcError(f"Unknown autoreset_mode {autoreset_mode!r}. Available: ['NextStep', 'SameStep']")
        self.venv = RTRobotVectorEnv(num_envs, context=context, autoreset_mode=AutoresetMode.NEXT_STEP, **env_kwargs)
        self.num_envs = n = self.venv.num_envs
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self._samplers = self._check_space(context_space)
        if any(s is not None for s in self._samplers) and mode != AutoresetMode.SAME_STEP:
            raise SosmcError(
                "context_space draws a new context at each row's reset, which the NextStep autoreset cannot do "
                "without stepping the row: pass autoreset_mode='SameStep'"
            )
        self._draw_rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(n)]
        self._row_ctx: list[Context | None] = [None] * n  # the contexts the row settings were built for
        self._Ts = np.zeros(n)
        self._n_steps = np.zeros(n, dtype=np.int64)
        self._omega = np.zeros(n)
        self._u_max = np.zeros((n, 2))
        self._pending = np.zeros(n, dtype=np.bool_)  # NextStep: rows the next step resets
        self._needs_reset = True
        self._obs = np.zeros((n, self.single_observation_space.shape[0]), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)

    # -- contexts ----------------------------------------------------------
    def _check_space(self, space: Any) -> list[ContextSampler | None]:
        n = self.venv.num_envs
        if space is None:
            return [None] * n
        if isinstance(space, ContextSpace) or callable(space):
            return [_sampler(space)] * n
        if isinstance(space, Sequence) and not isinstance(space, (str, bytes)):
            rows = list(space)
            if len(rows) != n:
                raise SosmcError(f"context_space as a list must have num_envs={n} entries, got {len(rows)}")
            return [None if s is None else _sampler(s, f"context_space[{i}]") for i, s in enumerate(rows)]
        raise TypeError(
            f"context_space must be a ContextSpace, a sampler(rng, row) -> Context, or a list of num_envs of those "
            f"(None: keep the row's context), got {short_repr(space)}"
        )

    @property
    def contexts(self) -> tuple[Context, ...]:
        """The rows' contexts (the tasks of their current episodes), one per row."""
        return self.venv.contexts

    @property
    def t(self) -> np.ndarray:
        """Time of each row's current sample [s]."""
        return self.venv.t

    def _draw(self, rows: np.ndarray) -> list[Context] | None:
        """The next contexts: the current ones with a fresh draw on ``rows`` that have a sampler (None: no draw)."""
        todo = [int(i) for i in np.flatnonzero(rows) if self._samplers[i] is not None]
        if not todo:
            return None
        out = list(self.venv.contexts)
        for i in todo:
            ctx = self._samplers[i](self._draw_rngs[i], i)  # type: ignore[misc]
            if not isinstance(ctx, Context):
                raise SosmcError(f"the context sampler of row {i} returned a {type(ctx).__name__}, not a Context")
            out[i] = ctx
        return out

    def _sync_rows(self, rows: np.ndarray) -> None:
        """Refresh the per-row settings of ``rows`` whose context changed."""
        ctxs = self.venv.contexts
        for i in np.flatnonzero(rows):
            ctx = ctxs[i]
            if ctx is self._row_ctx[i]:
                continue
            self._row_ctx[i] = ctx
            self._Ts[i] = ctx.Ts
            self._n_steps[i] = ctx.n_steps
            self._omega[i] = 2.0 * np.pi / ctx.trajectory().period
            self._u_max[i] = ctx.u_max
            self._context_changed(int(i), ctx)

    def _context_changed(self, i: int, ctx: Context) -> None:
        """Hook: row ``i`` starts an episode with a new context."""

    # -- hooks of the task ------------------------------------------------
    def _features(self, obs: np.ndarray, rows: np.ndarray, fresh: bool, frozen: bool) -> np.ndarray:
        """The task's observation of ``rows`` (int indices) from the RTRobot observations ``obs`` (float32)."""
        raise NotImplementedError

    def _inner_actions(self, actions: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The RTRobot actions for the task's ``actions`` and the extra per-step info."""
        raise NotImplementedError

    def _reset_info(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Extra info keys of reset rows."""
        return {}

    # -- Gymnasium ---------------------------------------------------------
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all rows (or those of ``options["reset_mask"]``); the options of :class:`RTRobotVectorEnv`.

        A row with a context sampler draws its context first (unless ``options["context"]`` is given);
        ``seed`` also seeds the rows' drawing generators (``seed + i``, as the noise generators).
        """
        n = self.num_envs
        options = check_options(options, RESET_OPTIONS)
        mask = options.get("reset_mask")
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        elif not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
            raise SosmcError(f"options['reset_mask'] must be a bool ndarray of shape ({n},), got {short_repr(mask)}")
        if seed is not None:
            for i, s in _row_seeds(seed, n):
                if mask[i]:
                    self._draw_rngs[i] = seeding.np_random(s)[0]
        if "context" not in options:
            drawn = self._draw(mask)
            if drawn is not None:
                options = {**options, "context": drawn}
        raw, info = self.venv.reset(seed=seed, options=options)
        self._sync_rows(mask)
        rows = np.flatnonzero(mask)
        self._obs[rows] = self._features(raw[rows], rows, fresh=True, frozen=False)
        self._pending[mask] = False
        self._needs_reset = False
        for key, value in self._reset_info(mask).items():
            info[key], info["_" + key] = value, mask.copy()
        return self._obs.copy(), info

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every row by one sample (NextStep: the rows that ended at the last step are reset instead)."""
        if self._needs_reset:
            raise SosmcError("Call reset() before step()")
        n = self.num_envs
        inner, extra = self._inner_actions(actions)
        resetting = self._pending
        raw, reward, terminated, truncated, info = self.venv.step(inner)
        done = terminated | truncated
        every = np.ones(n, dtype=np.bool_)
        for key, value in extra.items():
            info[key], info["_" + key] = value, (every & ~resetting)
        if resetting.any():  # NextStep: these rows were reset by the inner env with their (kept) contexts
            stepped = np.flatnonzero(~resetting)
            reset_rows = np.flatnonzero(resetting)
            self._obs[reset_rows] = self._features(raw[reset_rows], reset_rows, fresh=True, frozen=False)
            for key, value in self._reset_info(resetting).items():
                info[key][reset_rows] = value[reset_rows]
                info["_" + key] = info["_" + key] | resetting
        else:
            stepped = None
        live = ~done & ~resetting
        if live.all():
            self._obs[:] = self._features(raw, None, fresh=False, frozen=False)  # type: ignore[arg-type]
        else:
            if stepped is None:
                stepped = np.arange(n)
            idx = stepped[live[stepped]]
            if idx.size:
                self._obs[idx] = self._features(raw[idx], idx, fresh=False, frozen=False)
            end = np.flatnonzero(done)
            if end.size:
                self._obs[end] = self._features(raw[end], end, fresh=False, frozen=True)
        obs = self._obs.copy()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            info["final_obs"] = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done):
                info["final_obs"][i] = obs[i].copy()
            info["_final_obs"] = done.copy()
            info["final_info"] = info_subset(info, done)
            info["_final_info"] = done.copy()
            options: dict[str, Any] = {"reset_mask": done}
            drawn = self._draw(done)
            if drawn is not None:
                options["context"] = drawn
            raw_reset, reset_info = self.venv.reset(options=options)
            self._sync_rows(done)
            end = np.flatnonzero(done)
            self._obs[end] = self._features(raw_reset[end], end, fresh=True, frozen=False)
            obs[end] = self._obs[end]
            for key in STEP_INFO_KEYS:
                info[key][done] = reset_info[key][done]
            reset_extra = self._reset_info(done)
            for key, value in reset_extra.items():
                info[key][done] = value[done]
                info["_" + key] = info["_" + key] | done
            for key in (*REWARD_INFO_KEYS, *(k for k in extra if k not in reset_extra)):
                info["_" + key] = info["_" + key] & ~done
            for key in END_INFO_KEYS:
                del info[key], info["_" + key]
            self._pending = np.zeros(n, dtype=np.bool_)
        else:
            self._pending = done
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no sub-processes, no renderer)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(num_envs={self.num_envs}, autoreset_mode={self.autoreset_mode.value})"


def _sampler(space: Any, name: str = "context_space") -> ContextSampler:
    if isinstance(space, ContextSpace):

        def draw(rng: np.random.Generator, row: int) -> Context:
            del row
            return space.sample(1, int(rng.integers(0, 2**63 - 1)))[0]

        return draw
    if callable(space):
        return space  # type: ignore[no-any-return]
    raise TypeError(f"{name} must be a ContextSpace or a sampler(rng, row) -> Context, got {short_repr(space)}")


def _row_seeds(seed: Any, n: int) -> list[tuple[int, int | None]]:
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        s0 = check_seed(seed)
        return [(i, s0 + i) for i in range(n)]  # type: ignore[operator]
    if isinstance(seed, (Sequence, np.ndarray)) and not isinstance(seed, (str, bytes)) and len(seed) == n:
        return [(i, check_seed(s, f"seed[{i}]")) for i, s in enumerate(seed)]
    return []  # the inner env raises the error


class RTRobotResidualVectorEnv(_TaskVectorEnv):
    r"""The batched residual task: ``num_envs`` rows of ``RTRobotResidual-v0`` in one batched env.

    Row ``i`` is :class:`~sosmc_gym.envs.wrappers.ResidualAction` around ``RTRobotEnv(context=contexts[i])``
    with the base controller started from ``theta_hat0`` (see below): at sample ``k`` the row's base
    controller computes ``u_base`` from the row's observation, the command is
    ``u = u_base + scale * clip(a, -1, 1)`` and the batched env receives ``clip(u / u_max, -1, 1)`` (float32,
    the row's ``u_max``). Observation (26 features, :data:`~sosmc_gym.envs.wrappers.RESIDUAL_OBS_NAMES`; with
    ``observation="invariant"``, ``"turning"`` or ``"turning_wide"`` the 21 of
    :func:`~sosmc_gym.envs.wrappers.residual_obs_names`
    and the angular residual signed by the row's ``sigma``, as the scalar wrapper does it), reward, flags and
    info per row are the scalar residual env's bit for bit.

    ## Arguments

    | Parameter | Type | Default | Unit | Description |
    |-----------|------|---------|------|-------------|
    | num_envs | int | 1 | - | number of rows, at most ``MAX_NUM_ENVS`` (2**20, :mod:`~sosmc_gym.envs.vector_env`) |
    | base | str or ReferenceController | "sosmc" | - | a name of ``BASE_CONTROLLERS`` or an instance of those laws |
    | scale | tuple of float | (10.0, 20.0) | N, N m | residual bound per joint |
    | gamma | float or None | None | SI | adaptation gain of a named adaptive base (default 100) |
    | alpha | float or None | None | 1 | initial-estimate scale of every row; None: each row's ``context.theta_hat0`` |
    | observation | str | "full" | - | ``"full"`` (26) or ``INVARIANT_OBSERVATIONS`` (21, no clock, sigma-signed) |
    | history | int | 0 | samples | memory of the last ``history`` samples, as ResidualAction's (its "Memory") |
    | context | Context or list | Context() | - | one task for every row, or one per row |
    | context_space | ContextSpace, sampler or list | None | - | draw each row's context at each of its resets |
    | autoreset_mode | str | "NextStep" | - | ``"NextStep"`` or ``"SameStep"`` (needed with ``context_space``) |
    | **env_kwargs | | | | other keywords of :class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv` |

    **Initial estimate.** With a named base and ``alpha=None`` (and no ``theta_hat0`` keyword), each row's
    base controller starts from its context's ``theta_hat0`` (:class:`Context`'s default is the nominal
    estimate, so the default task is ``make_residual_env()``'s); a given ``alpha``, a ``theta_hat0`` keyword,
    or a controller instance fixes it for every row.

    **Context resampling.** ``context_space`` is a :class:`~sosmc_gym.sim.context.ContextSpace` (each reset
    of row ``i`` draws ``space.sample(1, s)[0]`` with ``s`` from the row's generator), a callable
    ``sampler(rng, row) -> Context``, or a list of ``num_envs`` of those (None keeps that row's context). The
    row's generator is ``gymnasium.utils.seeding.np_random(seed + i)`` after ``reset(seed=seed)``
    (fresh entropy before). The drawn context is that row's for its whole episode (``env.contexts``); it
    needs ``autoreset_mode="SameStep"``: the ended rows are reset within the step, with their new contexts.

    ## Info

    The batched env's info (:class:`~sosmc_gym.envs.vector_env.RTRobotVectorEnv`) plus ``u_base`` (every row:
    the base command applied at this step; on reset rows the next one) and ``u_residual`` (rows that stepped)
    [N, N m]. SameStep: ``final_obs`` holds the features of the last observation, ``final_info`` the step's
    info of the ended rows.
    """

    def __init__(
        self,
        num_envs: int = 1,
        base: str | ReferenceController = "sosmc",
        scale: Sequence[float] = DEFAULT_RESIDUAL_SCALE,
        gamma: float | None = None,
        alpha: float | None = None,
        observation: str = "full",
        history: int = 0,
        context: Context | Sequence[Context] | None = None,
        context_space: Any = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        self.observation_kind = check_residual_observation(observation)
        self.history = check_history(history)
        self._invariant = observation in INVARIANT_OBSERVATIONS
        sc = np.broadcast_to(np.asarray(scale, dtype=np.float64), (2,))
        for j, v in enumerate(sc):
            check_positive(f"scale[{j}]", float(v), "N" if j == 0 else "N m")
        self.scale = (float(sc[0]), float(sc[1]))
        self._scale = np.asarray(self.scale)
        base_kw = {k: v for k, v in env_kwargs.items() if k == "theta_hat0"}
        env_kwargs = {k: v for k, v in env_kwargs.items() if k != "theta_hat0"}
        if gamma is not None:
            base_kw["gamma"] = gamma
        if alpha is not None:
            base_kw["alpha"] = alpha
        ctrl = make_base_controller(base, **base_kw)
        self.base_controller = ctrl
        fixed = isinstance(base, ReferenceController) or bool({"alpha", "theta_hat0"} & set(base_kw))
        self._follow_context = not fixed
        self._kernel, self._modified = _kernel_of(ctrl)
        self._is_sosmc = isinstance(ctrl, AdaptiveSOSMC)
        self._has_e = isinstance(ctrl, (AdaptiveSOSMC, Kelly))
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        names = residual_obs_names(observation)
        self._s_scale = s_scale(observation)
        self._n_base = len(names)
        self._hist_index = history_index(names)
        self.obs_names = names + history_names(names, self.history)
        n_feat = len(self.obs_names)
        self.single_observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, shape=(n_feat,), dtype=np.float32)
        super().__init__(num_envs, context, context_space, autoreset_mode, env_kwargs)
        n = self.num_envs
        self._memory = np.zeros((n, self.history * N_HISTORY_ENTRIES), dtype=np.float32)
        self._last = np.zeros((n, self._n_base), dtype=np.float32)  # each row's last observation without memory
        self._taken = np.zeros((n, 2))  # the actions of the step being taken, clipped to [-1, 1]
        self._sigma = np.ones(n)  # each row's sigma of its current observation (1 for "full")
        self._state = np.zeros((n, N_CTRL_STATE))
        self._gains = np.repeat(ctrl.gains.as_array(ctrl.gamma, ctrl.alpha, self._modified, ctrl.theta_hat0)[None],
                                n, axis=0)  # fmt: skip
        self._diag = np.zeros((n, N_DIAG))
        self._u_base = np.zeros((n, 2))
        self._sync_rows(np.ones(n, dtype=np.bool_))

    @property
    def theta_hat0(self) -> np.ndarray:
        """Each row's base-controller initial estimate [kg, kg m, kg m^2], shape (num_envs, 3) (a copy)."""
        return self._gains[:, G_THETA_HAT0 : G_THETA_HAT0 + N_THETA].copy()

    @property
    def theta_hat(self) -> np.ndarray:
        """Each row's base-controller estimate after the last sample [kg, kg m, kg m^2], shape (num_envs, 3)."""
        return self._state[:, S_THETA_HAT : S_THETA_HAT + N_THETA].copy()

    @property
    def u_base(self) -> np.ndarray:
        """Each row's base command for its current observation [N, N m], shape (num_envs, 2) (a copy)."""
        return self._u_base.copy()

    @property
    def sigma(self) -> np.ndarray:
        """Each row's ``sigma`` of its current observation (:func:`~sosmc_gym.envs.wrappers.observation_sense`; 1
        for ``"full"``) [1], shape (num_envs,) (a copy)."""
        return self._sigma.copy()

    def _context_changed(self, i: int, ctx: Context) -> None:
        if self._follow_context:
            c = self.base_controller
            self._gains[i] = c.gains.as_array(c.gamma, 1.0, self._modified, ctx.theta_hat0)

    def _control(self, obs64: np.ndarray, rows: np.ndarray | None, fresh: bool) -> None:
        """Run the law kernel on ``rows`` (None: all) for the float64 observations ``obs64`` of those rows."""
        Ts = self._Ts if rows is None else self._Ts[rows]
        groups = [(float(Ts[0]), None)] if (Ts == Ts[0]).all() else [(float(v), Ts == v) for v in np.unique(Ts)]
        for ts, sel in groups:
            idx = rows if sel is None else (np.flatnonzero(sel) if rows is None else rows[sel])
            o = obs64 if sel is None else obs64[sel]
            if idx is None:
                fr = np.full(self.num_envs, fresh)
                self._kernel(o, self._state, self._gains, fr, ts, self._u_base, self._diag)
                continue
            st, u, dg = self._state[idx], self._u_base[idx], self._diag[idx]
            self._kernel(o, st, self._gains[idx], np.full(idx.size, fresh), ts, u, dg)
            self._state[idx], self._u_base[idx], self._diag[idx] = st, u, dg

    def _features(self, obs: np.ndarray, rows: np.ndarray | None, fresh: bool, frozen: bool) -> np.ndarray:
        own = self._own_features(obs, rows, fresh, frozen)
        if not self.history:
            return own
        # as ResidualAction: the memory takes in each row's last sample (its features and the action taken
        # there) unless the row starts an episode, where it is emptied
        sl = slice(None) if rows is None else rows
        mem = np.zeros((own.shape[0], self._memory.shape[1]), dtype=np.float32) if fresh else self._memory[sl]
        if not fresh:
            push_history(mem, self._last[sl], self._taken[sl], self._hist_index)
        self._memory[sl] = mem
        self._last[sl] = own
        return np.concatenate([own, mem], axis=1)

    def _own_features(self, obs: np.ndarray, rows: np.ndarray | None, fresh: bool, frozen: bool) -> np.ndarray:
        """The observation of ``rows`` without the memory (advancing their base controllers)."""
        o = np.asarray(obs, dtype=np.float64)
        if frozen:  # as the scalar wrapper at the episode's end: the measurement may be huge after a divergence
            o = np.nan_to_num(o, nan=0.0, posinf=0.0, neginf=0.0)
        self._control(o, rows, fresh)
        sl = slice(None) if rows is None else rows
        m = o.shape[0]
        feat = np.empty((m, N_RESIDUAL_OBS))
        feat[:, :N_OBS] = o[:, :N_OBS] / OBS_SCALE
        feat[:, N_OBS : N_OBS + 2] = self._u_base[sl] / U_SCALE
        st, dg = self._state[sl], self._diag[sl]
        feat[:, N_OBS + 2 : N_OBS + 4] = st[:, S_S : S_S + 2] / self._s_scale if self._is_sosmc else 0.0
        feat[:, N_OBS + 4 : N_OBS + 6] = dg[:, D_E : D_E + 2] / S_DOT_SCALE if self._has_e else 0.0
        feat[:, N_OBS + 6 : N_OBS + 9] = (st[:, S_THETA_HAT : S_THETA_HAT + N_THETA] / _THETA_NOM - 1.0) / THETA_SCALE
        _phase_into(feat[:, N_OBS + 9 :], self.venv.t[sl], self._omega[sl], self._n_steps[sl], self._Ts[sl])
        full = np.clip(feat, -OBS_CLIP, OBS_CLIP).astype(np.float32)
        if not self._invariant:
            return full
        sigma = observation_sense(self.observation_kind, o)
        self._sigma[sl] = sigma
        return invariant_features(full, sigma)

    def _inner_actions(self, actions: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        shape = (self.num_envs, 2)
        if is_fast_action(actions, shape) and np.isfinite(actions).all():
            a = np.asarray(actions, dtype=np.float64)
        else:
            a = check_actions(actions, shape, "actions")
        self._taken = np.clip(a, -1.0, 1.0)
        u_res = self._scale * self._taken
        if self._invariant:
            u_res[:, 1] *= self._sigma  # exact: each row acts in its path's turning sense
        u_base = self._u_base.copy()
        return command_to_action(u_base + u_res, self._u_max), {"u_base": u_base, "u_residual": u_res}

    def _reset_info(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        return {"u_base": self._u_base.copy()}


class RTRobotScaledVectorEnv(_TaskVectorEnv):
    """The batched direct task: ``num_envs`` rows of :class:`~sosmc_gym.envs.wrappers.ScaledObservation`.

    The action is the batched env's own (``u = a * u_max``); the observation is the 17 features of
    :data:`~sosmc_gym.envs.wrappers.SCALED_OBS_NAMES`, bit for bit the scalar wrapper's. Arguments ``num_envs``,
    ``context``, ``context_space``, ``autoreset_mode`` and ``**env_kwargs`` as in :class:`RTRobotResidualVectorEnv`.
    """

    def __init__(
        self,
        num_envs: int = 1,
        context: Context | Sequence[Context] | None = None,
        context_space: Any = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        n_feat = len(SCALED_OBS_NAMES)
        self.single_observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, shape=(n_feat,), dtype=np.float32)
        self.obs_names = SCALED_OBS_NAMES
        super().__init__(num_envs, context, context_space, autoreset_mode, env_kwargs)
        self._sync_rows(np.ones(self.num_envs, dtype=np.bool_))

    def _features(self, obs: np.ndarray, rows: np.ndarray | None, fresh: bool, frozen: bool) -> np.ndarray:
        sl = slice(None) if rows is None else rows
        o = np.nan_to_num(np.asarray(obs, dtype=np.float64)[:, :N_OBS], nan=0.0)
        feat = np.empty((o.shape[0], len(SCALED_OBS_NAMES)))
        feat[:, :N_OBS] = o / OBS_SCALE
        _phase_into(feat[:, N_OBS:], self.venv.t[sl], self._omega[sl], self._n_steps[sl], self._Ts[sl])
        return np.clip(feat, -OBS_CLIP, OBS_CLIP).astype(np.float32)

    def _inner_actions(self, actions: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        return actions, {}


def _phase_into(out: np.ndarray, t: np.ndarray, omega: np.ndarray, n_steps: np.ndarray, Ts: np.ndarray) -> None:
    """``sin``, ``cos`` of the path phase ``omega t`` and the progress ``t / (n_steps Ts)`` into ``out`` (m, 3)."""
    wt = omega * t
    out[:, 0] = np.sin(wt)
    out[:, 1] = np.cos(wt)
    out[:, 2] = t / (n_steps * Ts)


def make_residual_vector_env(num_envs: int = 1, **kwargs: Any) -> RTRobotResidualVectorEnv:
    """``vector_entry_point`` of ``RTRobotResidual-v0``: ``RTRobotResidualVectorEnv(num_envs, **kwargs)``.

    ``max_episode_steps`` (given to :func:`gymnasium.make_vec`; the registrations set none) must not
    be shorter than a row's horizon (:func:`~sosmc_gym.envs.vector_env.check_episode_limit`): the env truncates
    by itself.
    """
    mes = kwargs.pop("max_episode_steps", None)
    env = RTRobotResidualVectorEnv(num_envs=num_envs, **kwargs)
    check_episode_limit(mes, env.contexts)
    return env


__all__ = ["RTRobotResidualVectorEnv", "RTRobotScaledVectorEnv", "make_residual_vector_env"]
