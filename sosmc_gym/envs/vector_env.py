"""Native batched Gymnasium environment of the RT-robot benchmark.

:class:`RTRobotVectorEnv` simulates ``num_envs`` independent copies of
:class:`~sosmc_gym.RTRobotEnv` in one array state and one compiled kernel call per step
(:func:`sosmc_gym.sim.kernel.vector_step`, which runs the scalar env's row kernel on every row).
It is the ``vector_entry_point`` of ``RTRobot-v0`` and ``RTRobotRigid-v0``:

>>> import gymnasium as gym, sosmc_gym
>>> envs = gym.make_vec("RTRobot-v0", num_envs=64, vectorization_mode="vector_entry_point")

Each row has its own context (:class:`~sosmc_gym.sim.context.Context`: plant, motors, friction,
disturbance, sensor, delay, actuator limit, sample time, initial state, path and horizon: domain
randomization in one batch), its own adaptive integrator step, its own sample counter and its own
noise generator, so a batch is ``num_envs`` scalar envs with those contexts in a
:class:`gymnasium.vector.SyncVectorEnv`, bit for bit (``tests/test_vector_env.py`` and
``tests/test_vector_contexts.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import SosmcError
from ..sim.context import Context
from ..sim.dynamics import N_STATE, X_F, X_PHI, X_R, X_T
from ..sim.integrate import DEFAULT_ATOL, DEFAULT_RTOL
from ..sim.kernel import (
    N_OBS,
    N_OUT,
    N_REW,
    N_ROWF,
    N_ROWI,
    OUT_REWARD,
    OUT_T,
    OUT_TERMINATED,
    OUT_TERMS,
    OUT_TRUNCATED,
    OUT_VALUES,
    RF_QUANT,
    RF_U_MAX,
    RF_X0,
    RI_DELAY,
    RI_K0,
    RI_K1,
    RI_N_STEPS,
    RI_REF_OFF,
    RW_CLIP,
    RW_CONTROL_COST_WEIGHT,
    RW_DIVERGENCE_COST,
    RW_INV_L2,
    RW_LOG,
    V_F,
    V_Q_D,
    V_QBAR,
    V_U,
    coefficients_rows,
    vector_reset,
    vector_step,
)
from ..sim.metrics import STATUS_OK, divergence_reason, metric_defined, metric_window, rms_from_sums
from ..sim.params import N_PLANT_PARAMS, PlantParams, check_rigid
from ..sim.trajectories import CartesianPath
from .checks import check_actions, check_options, check_seed, is_fast_action, real_array, short_repr
from .env import RTRobotEnv, initial_state, make_context, reference_table, with_plant

#: ``info`` keys present at every step of every row (the scalar env's per-step info).
STEP_INFO_KEYS = ("t", "k", "q_d", "qbar", "u", "f", "n_rhs_evals", "diverged")
#: Reward-term keys (absent on reset rows, as in the scalar env's reset info).
REWARD_INFO_KEYS = ("reward/tracking_r", "reward/tracking_phi", "reward/tracking", "reward/control",
                    "reward/divergence")
#: Settings shared by all rows, taken from a scalar env built with the same arguments.
_SHARED_ATTRS = ("rtol", "atol", "reward_length_scale", "reward_clip", "control_cost_weight", "reward",
                 "divergence_penalty", "tracking_cap", "divergence_cost", "obs_names", "obs_units")
#: Settings of each row's context; the attribute of that name exists while every row agrees (else it raises).
ROW_ATTRS = ("trajectory", "Ts", "n_revolutions", "steps_per_revolution", "n_steps", "u_max", "noise_std",
             "quantization", "delay")  # fmt: skip
#: The keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("context", "plant", "q0", "q_dot0", "reset_mask")
#: Keys present on rows whose episode ended at this step.
END_INFO_KEYS = ("rms_r", "rms_phi", "divergence_time", "reason", "episode_n_rhs_evals")
#: The largest ``num_envs`` of the batched envs (2**20). A row takes about 3 kB (about 5 kB in the residual
#: env; its generator, buffers and metric sums), so the largest batch holds some 3 to 5 GB; a larger one is
#: refused before anything is allocated (a batch of 10**9 rows spent minutes allocating before a MemoryError).
MAX_NUM_ENVS = 2**20


def max_num_threads() -> int:
    """The largest ``num_threads`` of the batched envs: the machine's CPU count (``os.cpu_count()``), or
    numba's thread count (``NUMBA_NUM_THREADS``) when that is larger; more row blocks than threads gain nothing."""
    import os

    n = os.cpu_count() or 1
    try:
        import numba

        n = max(n, int(numba.config.NUMBA_NUM_THREADS))
    except ImportError:  # pragma: no cover - numba is a dependency
        pass
    return n


def check_sizes(num_envs: Any, num_threads: Any = 1) -> tuple[int, int]:
    """``num_envs`` and ``num_threads`` as ints, checked: ``1 <= num_envs <= MAX_NUM_ENVS`` and
    ``1 <= num_threads <=`` :func:`max_num_threads`.

    Raises
    ------
    SosmcError
        Naming the argument, its value and the bound.
    """
    if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise SosmcError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if num_envs > MAX_NUM_ENVS:
        raise SosmcError(
            f"num_envs must be at most {MAX_NUM_ENVS} (2**20; about 3 to 5 kB per row), got {num_envs}: "
            "split the batch into several envs"
        )
    if isinstance(num_threads, (bool, np.bool_)) or not isinstance(num_threads, (int, np.integer)) or num_threads < 1:
        raise SosmcError(f"num_threads must be an integer >= 1, got {num_threads!r}")
    cap = max_num_threads()
    if num_threads > cap:
        raise SosmcError(
            f"num_threads must be at most {cap} (this machine's CPU count, or NUMBA_NUM_THREADS if larger), "
            f"got {num_threads}"
        )
    return int(num_envs), int(num_threads)


class RTRobotVectorEnv(VectorEnv):
    r"""``num_envs`` RT-robot benchmarks stepped together (the batched :class:`~sosmc_gym.RTRobotEnv`).

    Observation, action, reward, termination, truncation and info are those of
    :class:`~sosmc_gym.RTRobotEnv` row by row; see its docstring for the tables and units.
    Batched spaces: ``Box(-1e6, 1e6, (num_envs, 14), float32)`` observations and
    ``Box(-1, 1, (num_envs, 2), float32)`` actions. Rewards are float64 ``(num_envs,)``.

    ## Autoreset

    ``metadata["autoreset_mode"]`` is :attr:`AutoresetMode.NEXT_STEP` by default (Gymnasium
    1.x): after a row terminates or truncates, the next :meth:`step` resets it, ignores its
    action and returns its reset observation with reward 0 and both flags False.
    ``autoreset_mode="SameStep"`` resets it within the step that ended the episode and puts
    the last observation in ``info["final_obs"]`` and its info in ``info["final_info"]``
    (what Stable-Baselines3 needs, see :mod:`sosmc_gym.envs.sb3_vec`).

    ## Info

    Gymnasium's vector convention: ``info[key]`` is an array over rows and ``info["_" + key]``
    the boolean mask of the rows that have it. Every row: ``t`` [s], ``k``, ``q_d``, ``qbar``
    [m, rad], ``u``, ``f`` [N, N m], ``n_rhs_evals``, ``diverged``; rows that stepped (not
    reset): ``reward/tracking_r``, ``reward/tracking_phi``, ``reward/tracking``,
    ``reward/control``, ``reward/divergence`` (the divergence penalty with the row's own horizon); rows whose
    episode ended: ``rms_r``, ``rms_phi`` [m] and
    ``divergence_time`` [s] (NaN where the scalar env reports None: diverged, or not
    diverged respectively), ``reason`` (str) and ``episode_n_rhs_evals``. The scalar env's
    time series (:meth:`RTRobotEnv.result`) are not recorded here.

    ## Arguments

    | Parameter | Type | Default | Unit | Description |
    |-----------|------|---------|------|-------------|
    | num_envs | int | 1 | - | number of rows, at most :data:`MAX_NUM_ENVS` (2**20) |
    | context | Context or list | Context() | - | one task for every row, or one per row (any feature may differ) |
    | plant | PlantParams, list or ndarray | None | - | older form: one plant, one per row, or ``(num_envs, 26)`` rows |
    | rigid | bool or None | None | - | override every row's ``rigid`` |
    | autoreset_mode | str or AutoresetMode | "NextStep" | - | ``"NextStep"`` or ``"SameStep"`` |
    | num_threads | int | 1 | - | row blocks integrated on numba's threads (same results), <= :func:`max_num_threads` |

    (rows of :meth:`PlantParams.as_array` for the array form), and every other keyword of
    :class:`~sosmc_gym.RTRobotEnv`: the older context keywords (``trajectory``, ``n_revolutions``, ``Ts``,
    ``u_max``, ``noise_std``, ``quantization``; not together with ``context``) and ``rtol``, ``atol``,
    ``reward_length_scale``, ``reward_clip``, ``control_cost_weight``, ``reward``, ``divergence_penalty``,
    shared by all rows.
    ``render_mode`` must be None (render a scalar env instead). While every row has the same value,
    :data:`ROW_ATTRS` (``Ts``, ``n_steps``, ``trajectory``, ...) are attributes as on the scalar env;
    when rows differ they raise (read :attr:`contexts`).

    ## Reset

    ``reset(seed=s)`` seeds row ``i`` with ``s + i`` (a list gives one seed per row), as
    :class:`~gymnasium.vector.SyncVectorEnv` does. ``options``: ``context`` (one Context or one per
    row; kept for later resets), ``plant`` (as the constructor's argument, applied to the rows'
    contexts; kept), ``q0`` and ``q_dot0`` (shape (2,) or (num_envs, 2), this reset only) and
    ``reset_mask`` (bool (num_envs,): reset only those rows; the other rows' contexts stay).
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 1,
        plant: PlantParams | Sequence[PlantParams] | np.ndarray | None = None,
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
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        num_threads: int = 1,
        context: Context | Sequence[Context] | None = None,
        reward: str = "log",
        divergence_penalty: bool | float = True,
    ) -> None:
        self.num_envs, self.num_threads = check_sizes(num_envs, num_threads)
        try:
            mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise SosmcError(f"Unknown autoreset_mode {autoreset_mode!r}. Available: ['NextStep', 'SameStep']")
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        if render_mode is not None:
            raise SosmcError(f"render_mode must be None for the vector env (got {render_mode!r}); render an RTRobotEnv")
        self.render_mode = None
        self._rigid_override = None if rigid is None else check_rigid(rigid)
        n = self.num_envs

        # --- the rows' contexts, and the shared settings (validated by the scalar env itself) ---------
        legacy = {"trajectory": trajectory, "n_revolutions": n_revolutions, "Ts": Ts, "u_max": u_max,
                  "noise_std": noise_std, "quantization": quantization}  # fmt: skip
        if isinstance(context, Context) or context is None:
            base = make_context(context, **legacy)
            contexts = [base] * n
        else:
            make_context(Context(), **legacy)  # the older keywords: refused together with a context
            if any(v is not None for v in legacy.values()):
                raise SosmcError(
                    f"give either context= or the keywords {[k for k, v in legacy.items() if v is not None]}, "
                    "not both: a Context already holds them"
                )
            contexts = self._context_rows(context, "context")
        rigid_rows = np.zeros(n, dtype=np.bool_)
        if plant is not None:
            contexts, rigid_rows = self._plant_rows(plant, "plant", contexts)
        proto = RTRobotEnv(
            context=contexts[0], rtol=rtol, atol=atol, reward_length_scale=reward_length_scale,
            reward_clip=reward_clip, control_cost_weight=control_cost_weight, reward=reward,
            divergence_penalty=divergence_penalty,
        )  # fmt: skip
        for name in _SHARED_ATTRS:
            setattr(self, name, getattr(proto, name))
        self.single_action_space = proto.action_space
        self.single_observation_space = proto.observation_space
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._rew = np.empty(N_REW)
        self._rew[RW_INV_L2] = 1.0 / self.reward_length_scale**2
        self._rew[RW_CLIP] = self.tracking_cap
        self._rew[RW_CONTROL_COST_WEIGHT] = self.control_cost_weight
        self._rew[RW_LOG] = 1.0 if self.reward == "log" else 0.0
        self._rew[RW_DIVERGENCE_COST] = self.divergence_cost

        # kernel buffers
        self._X = np.zeros((n, N_STATE))
        self._h = np.zeros(n)
        self._U = np.zeros((n, 2))
        self._k = np.zeros(n, dtype=np.int64)
        self._noise = np.zeros((n, 4))
        self._obs = np.zeros((n, N_OBS), dtype=np.float32)
        self._err = np.zeros((n, 2))
        self._nev = np.zeros(n, dtype=np.int64)
        self._status = np.zeros(n, dtype=np.int64)
        self._win = np.zeros((n, 2))
        self._ep_evals = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=np.bool_)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(n)]
        # the rows' settings (their contexts): _set_rows fills them
        self._contexts: list[Context] = list(contexts)
        self._rigid = np.zeros(n, dtype=np.bool_)
        self._P = np.zeros((n, N_PLANT_PARAMS))
        self._Ts = np.zeros(n)
        self._rowf = np.zeros((n, N_ROWF))
        self._rowi = np.zeros((n, N_ROWI), dtype=np.int64)
        self._noise_std = np.zeros((n, 4))
        self._meas = np.zeros((n, 1, 4))
        self._tables: dict[Any, np.ndarray] = {}
        self._set_rows(np.ones(n, dtype=np.bool_), contexts, rigid_rows)
        self._h[:] = self._Ts / 8.0
        self._needs_reset = True

    # ------------------------------------------------------------------
    @property
    def contexts(self) -> tuple[Context, ...]:
        """The rows' contexts (the tasks of their current episodes), one per row."""
        return tuple(self._contexts)

    @property
    def plant_array(self) -> np.ndarray:
        """The rows' plant vectors, shape (num_envs, N_PLANT_PARAMS) (:meth:`Context.plant_vector`), a copy."""
        return self._P.copy()

    @property
    def t(self) -> np.ndarray:
        """Time of each row's current sample [s]."""
        return self._k * self._Ts

    @property
    def metric_errors(self) -> np.ndarray:
        """Each row's metric errors at its current sample, ``[r_d - r, r_d (phi_d - phi)]`` [m], shape (num_envs, 2).

        A copy; the errors of :func:`~sosmc_gym.sim.metrics.tracking_errors_into` (true state, no noise).
        """
        return self._err.copy()

    def __getattr__(self, name: str) -> Any:
        # the rows' common settings (ROW_ATTRS) as attributes, as on the scalar env
        if name in ROW_ATTRS and "_contexts" in self.__dict__:
            values = [_row_setting(ctx, name) for ctx in self._contexts]
            if any(v != values[0] for v in values[1:]):
                rows = [i for i, v in enumerate(values) if v != values[0]]
                raise AttributeError(  # so that hasattr() and getattr(env, name, default) work
                    f"the rows differ in {name} (row 0: {values[0]!r}, rows {rows[:5]} differ): "
                    "read env.contexts for each row's"
                )
            return values[0]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _context_rows(self, context: Any, name: str) -> list[Context]:
        n = self.num_envs
        if isinstance(context, Context):
            return [context] * n
        if isinstance(context, (Sequence, np.ndarray)) and not isinstance(context, (str, bytes)):
            rows = list(context)
            if len(rows) != n or not all(isinstance(c, Context) for c in rows):
                raise SosmcError(
                    f"{name} must be a Context or a sequence of num_envs={n} Contexts, got {len(rows)} items of types "
                    f"{sorted({type(c).__name__ for c in rows})}"
                )
            return rows
        raise SosmcError(f"{name} must be a Context or a sequence of {n} Contexts, got {type(context).__name__}")

    def _plant_rows(self, plant: Any, name: str, contexts: list[Context]) -> tuple[list[Context], np.ndarray]:
        """The contexts with the plants of ``plant`` applied, and the rows' rigid flags (the older form)."""
        n = self.num_envs
        if isinstance(plant, PlantParams):
            rows = [plant] * n
        elif isinstance(plant, np.ndarray):
            P = real_array(name, plant, "PlantParams.as_array() rows")
            if P.shape == (N_PLANT_PARAMS,):
                P = np.repeat(P[None, :], n, axis=0)
            if P.shape != (n, N_PLANT_PARAMS):
                raise SosmcError(
                    f"{name} as an array must be finite with shape ({n}, {N_PLANT_PARAMS}) "
                    f"(PlantParams.as_array() rows), got shape {P.shape}"
                )
            check_finite_rows(name, P, "PlantParams.as_array() rows")
            unique, inverse = np.unique(P, axis=0, return_inverse=True)
            checked = []
            for j, row in enumerate(unique):  # each distinct row, checked as PlantParams checks it
                try:
                    checked.append(PlantParams.from_array(row))
                except SosmcError as exc:
                    raise SosmcError(f"{name} row {int(np.flatnonzero(inverse.ravel() == j)[0])}: {exc}") from None
            rows = [checked[int(j)] for j in inverse.ravel()]
        elif isinstance(plant, Sequence) and all(isinstance(p, PlantParams) for p in plant):
            rows = list(plant)
            if len(rows) != n:
                raise SosmcError(f"{name} must hold one PlantParams per env: got {len(rows)} for num_envs={n}")
        else:
            raise SosmcError(
                f"{name} must be a PlantParams, a sequence of {n} PlantParams or a ({n}, {N_PLANT_PARAMS}) array, "
                f"got {type(plant).__name__}"
            )
        out = [with_plant(ctx, p) for ctx, p in zip(contexts, rows, strict=True)]
        return out, np.array([p.rigid for p in rows], dtype=np.bool_)

    def _set_rows(self, mask: np.ndarray, contexts: Sequence[Context], rigid_rows: np.ndarray) -> None:
        """Give the rows of ``mask`` the contexts ``contexts[i]`` (their settings, tables and rings)."""
        rigid = rigid_rows if self._rigid_override is None else np.full(self.num_envs, self._rigid_override)
        old_R = self._meas.shape[1]
        for i in np.flatnonzero(mask):
            ctx = contexts[i]
            self._contexts[i] = ctx
            self._rigid[i] = rigid[i]
            self._P[i] = ctx.plant_vector(bool(rigid[i]))
            self._Ts[i] = ctx.Ts
            self._noise_std[i] = ctx.noise_std
            k0, k1 = metric_window(ctx.n_steps, ctx.window_steps)
            self._rowi[i, RI_N_STEPS], self._rowi[i, RI_K0], self._rowi[i, RI_K1] = ctx.n_steps, k0, k1
            self._rowi[i, RI_DELAY] = ctx.delay
        self._Cf = coefficients_rows(self._P)
        self._has_noise = bool(np.any(self._noise_std > 0))
        # stacked reference tables: one per distinct (path, Ts, horizon); a table no row uses is dropped
        keys = [(ctx.path, ctx.Ts, ctx.n_steps) for ctx in self._contexts]
        tables = {key: self._tables.get(key) for key in dict.fromkeys(keys)}
        for key, table in tables.items():
            if table is None:
                i = keys.index(key)
                tables[key] = reference_table(self._contexts[i])
        self._tables = tables
        offsets, off = {}, 0
        for key, table in tables.items():
            offsets[key] = off
            off += table.shape[0]
        self._ref = np.ascontiguousarray(np.concatenate(list(tables.values())))
        for i in range(self.num_envs):
            ctx = self._contexts[i]
            self._rowi[i, RI_REF_OFF] = offsets[keys[i]]
            self._rowf[i, RF_U_MAX : RF_U_MAX + 2] = ctx.u_max
            self._rowf[i, RF_QUANT : RF_QUANT + 2] = ctx.quantization
            self._rowf[i, RF_X0 : RF_X0 + N_STATE] = initial_state(ctx, tables[keys[i]][0])
        # measurement rings: R > every row's delay; rows keep their measurements if R grows
        R = max(old_R, 1 + max(ctx.delay for ctx in self._contexts))
        if old_R != R:
            meas = np.zeros((self.num_envs, R, 4))
            for i in range(self.num_envs):
                kk = int(self._k[i])
                for j in range(max(kk - old_R + 1, 0), kk + 1):
                    meas[i, j % R] = self._meas[i, j % old_R]
            self._meas = meas

    # ------------------------------------------------------------------
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all rows (or those of ``options["reset_mask"]``) to their contexts' initial states.

        Parameters
        ----------
        seed : int, list of int or None
            ``s`` seeds row ``i`` with ``s + i``; a list gives each row's seed; None keeps
            the rows' generators (fresh entropy on the first reset).
        options : dict, optional
            ``context``, ``plant``, ``q0``, ``q_dot0``, ``reset_mask`` (see the class docstring).
            Unknown keys raise ValueError.

        Returns
        -------
        obs : ndarray, shape (num_envs, 14)
        info : dict
            The per-step keys for the reset rows (masked).
        """
        n = self.num_envs
        # validate everything first, then commit: a rejected reset leaves the env exactly as it was
        options = check_options(options, RESET_OPTIONS)
        if "reset_mask" in options:
            mask = options["reset_mask"]
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
                raise SosmcError(f"options['reset_mask'] must be a bool ndarray of shape ({n},), got {mask!r}")
            if not mask.any():
                raise SosmcError("options['reset_mask'] must select at least one env")
        else:
            mask = np.ones(n, dtype=np.bool_)
        rngs = None if seed is None else {int(i): seeding.np_random(s)[0] for i, s in self._row_seeds(seed, mask)}
        contexts = list(self._contexts)
        if "context" in options:
            new = self._context_rows(options["context"], "options['context']")
            contexts = [new[i] if mask[i] else c for i, c in enumerate(contexts)]
        rigid_rows = self._rigid.copy()
        if "plant" in options:
            planted, rigid_new = self._plant_rows(options["plant"], "options['plant']", contexts)
            contexts = [planted[i] if mask[i] else c for i, c in enumerate(contexts)]
            rigid_rows = np.where(mask, rigid_new, rigid_rows)
        q0 = _rows2("q0", options["q0"], n) if "q0" in options else None
        q_dot0 = _rows2("q_dot0", options["q_dot0"], n) if "q_dot0" in options else None
        # --- commit
        if rngs is not None:
            for i, rng in rngs.items():
                self._rngs[i] = rng
        changed = np.array([c is not o for c, o in zip(contexts, self._contexts, strict=True)]) | (
            rigid_rows != self._rigid
        )
        if changed.any():
            self._set_rows(changed, contexts, rigid_rows)
        self._draw_noise(mask)
        x0 = self._rowf[:, RF_X0 : RF_X0 + N_STATE].copy()
        if q0 is not None:  # this reset only: the rows' initial state, then the contexts' again
            self._rowf[mask, RF_X0 : RF_X0 + 2] = q0[mask]
        if q_dot0 is not None:
            self._rowf[mask, RF_X0 + 2 : RF_X0 + 4] = q_dot0[mask]
        self._kernel_reset(mask)
        self._rowf[:, RF_X0 : RF_X0 + N_STATE] = x0
        self._autoreset[mask] = False
        self._needs_reset = False
        info = self._step_info(mask, np.zeros(n, dtype=np.bool_), None)
        return self._obs.copy(), info

    def _kernel_reset(self, mask: np.ndarray) -> None:
        vector_reset(
            mask, self._X, self._h, self._U, self._Ts, self._rowf, self._rowi, self._ref, self._k, self._noise,
            self._meas, self._obs, self._err, self._nev, self._status, self._win, self._ep_evals,
        )  # fmt: skip

    def _row_seeds(self, seed: Any, mask: np.ndarray) -> list[tuple[int, int | None]]:
        """``(row, seed)`` for the rows of ``mask``: ``seed + row`` for an int, else one entry per row."""
        n = self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            s0 = check_seed(seed)
            seeds: list[int | None] = [s0 + i for i in range(n)]  # type: ignore[operator]
        elif isinstance(seed, (Sequence, np.ndarray)) and not isinstance(seed, (str, bytes)):
            if len(seed) != n:
                raise SosmcError(f"seed as a list must have num_envs={n} entries, got {len(seed)}")
            seeds = [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
        else:
            raise TypeError(
                f"seed must be None, an int >= 0 or a sequence of num_envs={n} ints >= 0 (or None), "
                f"got {short_repr(seed)} of type {type(seed).__name__}"
            )
        return [(int(i), seeds[i]) for i in np.flatnonzero(mask)]

    def _draw_noise(self, rows: np.ndarray) -> None:
        if self._has_noise:  # one draw per noisy row and sample, as each scalar env does
            std = self._noise_std
            for i in np.flatnonzero(rows):
                if std[i].any():
                    self._noise[i] = self._rngs[i].normal(0.0, 1.0, 4) * std[i]

    # ------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every row by one sample (rows flagged for autoreset are reset instead).

        Parameters
        ----------
        actions : ndarray, shape (num_envs, 2)
            Actions in [-1, 1] (clipped: the actuator limit); must be finite.

        Returns
        -------
        obs : ndarray of float32, shape (num_envs, 14)
        reward : ndarray of float64, shape (num_envs,)
        terminated, truncated : ndarray of bool, shape (num_envs,)
        info : dict
        """
        if self._needs_reset:
            raise SosmcError("Call reset() before step()")
        a = self._check_actions(actions)
        n = self.num_envs
        resetting = self._autoreset
        if self._has_noise:
            self._draw_noise(np.ones(n, dtype=np.bool_))
        out = np.empty((n, N_OUT))
        vector_step(
            a, resetting, self._X, self._h, self._U, self._Cf, self._Ts, self._rowf, self._rowi, self._ref,
            self._k, self._noise, self._meas, self._obs, self._err, self._nev, self._status, self._win,
            self._ep_evals, self.rtol, self.atol, self._rew, out, self.num_threads,
        )  # fmt: skip
        terminated = out[:, OUT_TERMINATED] != 0.0
        truncated = out[:, OUT_TRUNCATED] != 0.0
        reward = out[:, OUT_REWARD].copy()
        done = terminated | truncated
        info = self._step_info(resetting, done, out)
        obs = self._obs.copy()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            info["final_obs"] = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done):
                info["final_obs"][i] = obs[i].copy()
            info["_final_obs"] = done.copy()
            info["final_info"] = info_subset(info, done)
            info["_final_info"] = done.copy()
            self._draw_noise(done)
            self._kernel_reset(done)
            obs[done] = self._obs[done]
            reset_info = self._step_info(done, np.zeros(n, dtype=np.bool_), None)
            for key in STEP_INFO_KEYS:
                info[key][done] = reset_info[key][done]
            for key in REWARD_INFO_KEYS:
                info["_" + key] = info["_" + key] & ~done
            for key in END_INFO_KEYS:
                del info[key], info["_" + key]
            self._autoreset = np.zeros(n, dtype=np.bool_)
        else:
            self._autoreset = done
        return obs, reward, terminated, truncated, info

    def _check_actions(self, actions: Any) -> np.ndarray:
        shape = (self.num_envs, 2)
        if is_fast_action(actions, shape) and np.isfinite(actions).all():
            return actions  # native float32/float64: the kernel takes it as it is
        return check_actions(actions, shape, "actions")  # native float64 (float16, >f8, longdouble, ints), or raises

    def _step_info(self, reset_rows: np.ndarray, done: np.ndarray, out: np.ndarray | None) -> dict[str, Any]:
        """The vector info: the scalar env's step info per row, reset info on ``reset_rows``.

        ``out`` is :func:`~sosmc_gym.sim.kernel.vector_step`'s output (None after :meth:`reset`, where
        only the reset rows carry info).
        """
        n = self.num_envs
        if out is None:
            out = np.zeros((n, N_OUT))
            q_d = self._ref[self._rowi[:, RI_REF_OFF] + self._k, 0:2]
            v = OUT_VALUES
            out[:, v + V_Q_D : v + V_Q_D + 2] = q_d
            out[:, v + V_QBAR : v + V_QBAR + 2] = q_d - self._X[:, X_R : X_PHI + 1]
            out[:, v + V_U : v + V_U + 2] = self._U
            out[:, v + V_F : v + V_F + 2] = self._X[:, X_F : X_T + 1]
            out[:, OUT_T] = self._k * self._Ts
            every = reset_rows.copy()
            stepped = None
        else:
            every = np.ones(n, dtype=np.bool_)
            stepped = ~reset_rows
        v = OUT_VALUES
        info: dict[str, Any] = {
            "t": out[:, OUT_T],
            "k": self._k.copy(),
            "q_d": out[:, v + V_Q_D : v + V_Q_D + 2],
            "qbar": out[:, v + V_QBAR : v + V_QBAR + 2],
            "u": out[:, v + V_U : v + V_U + 2],
            "f": out[:, v + V_F : v + V_F + 2],
            "n_rhs_evals": self._nev.copy(),
            "diverged": self._status != STATUS_OK,
        }
        for key in STEP_INFO_KEYS:
            info["_" + key] = every
        if stepped is not None:
            for j, key in enumerate(REWARD_INFO_KEYS):
                info[key] = out[:, OUT_TERMS + j]
                info["_" + key] = stepped
        if done.any():
            self._end_info(info, done)
        return info

    def _end_info(self, info: dict[str, Any], done: np.ndarray) -> None:
        n = self.num_envs
        diverged = self._status != STATUS_OK
        complete = done & metric_defined(self._status, self._k, self._rowi[:, RI_N_STEPS])
        count = (self._rowi[:, RI_K1] - self._rowi[:, RI_K0])[:, None]
        rms = rms_from_sums(self._win, count)  # the window sums the kernel accumulated
        info["rms_r"] = np.where(complete, rms[:, 0], np.nan)
        info["rms_phi"] = np.where(complete, rms[:, 1], np.nan)
        info["divergence_time"] = np.where(done & diverged, self._k * self._Ts, np.nan)
        reason = np.full(n, None, dtype=object)
        for i in np.flatnonzero(done):
            reason[i] = divergence_reason(int(self._status[i]), int(self._k[i]))
        info["reason"] = reason
        info["episode_n_rhs_evals"] = self._ep_evals.copy()
        for key in END_INFO_KEYS:
            info["_" + key] = done.copy()

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no sub-processes, no renderer)."""

    def __repr__(self) -> str:
        return f"RTRobotVectorEnv(num_envs={self.num_envs}, autoreset_mode={self.autoreset_mode.value})"


def info_subset(info: dict[str, Any], rows: np.ndarray) -> dict[str, Any]:
    """The vector ``info`` restricted to ``rows`` (masks and'ed with ``rows``), for ``final_info``."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        out[key] = value.copy()
        out["_" + key] = info["_" + key] & rows
    return out


def _row_setting(ctx: Context, name: str) -> Any:
    """The value of the scalar env's attribute ``name`` (:data:`ROW_ATTRS`) for a row with context ``ctx``."""
    if name == "trajectory":
        return ctx.trajectory()
    if name == "steps_per_revolution":
        return ctx.window_steps
    return getattr(ctx, name)


def _rows2(name: str, v: Any, n: int) -> np.ndarray:
    unit = "m, rad" if name == "q0" else "m/s, rad/s"
    a = real_array(name, v, unit)
    if a.shape == (2,):
        if not np.all(np.isfinite(a)):
            raise SosmcError(f"{name} must be 2 finite numbers [{unit}], got {short_repr(v)}")
        a = np.repeat(a[None, :], n, axis=0)
    if a.shape != (n, 2):
        raise SosmcError(f"{name} must be 2 finite numbers or shape ({n}, 2), got shape {a.shape}")
    check_finite_rows(name, a, unit)
    return a


def check_finite_rows(name: str, a: np.ndarray, unit: str) -> None:
    """Raise if a row of the 2-d array ``a`` holds a NaN or an infinity, naming the first such row and its values.

    Raises
    ------
    SosmcError
        ``"{name} row {i} must be finite [{unit}], got ..."``.
    """
    bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
    if bad.size:
        i = int(bad[0])
        more = f" (and {bad.size - 1} more rows)" if bad.size > 1 else ""
        raise SosmcError(f"{name} row {i} must be finite [{unit}], got {short_repr(a[i].tolist())}{more}")


def check_episode_limit(max_episode_steps: Any, contexts: Sequence[Context]) -> None:
    """Refuse a ``max_episode_steps`` (from :func:`gymnasium.make_vec`) shorter than a row's horizon.

    The batched envs truncate every row at its own horizon (its context's ``n_steps``) and have no
    ``TimeLimit``: a limit at least that long never binds, as ``gym.make``'s ``TimeLimit`` never binds on
    a scalar env that truncates first; a shorter one would have to cut episodes, and is refused. None or
    -1 (``gym.make``'s "no TimeLimit") means no limit.

    Raises
    ------
    SosmcError
        If ``max_episode_steps`` is not None, -1 or an integer >= 1, or is shorter than a row's horizon.
    """
    if max_episode_steps is None or (isinstance(max_episode_steps, (int, np.integer)) and max_episode_steps == -1):
        return
    if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) \
            or max_episode_steps < 1:  # fmt: skip
        raise SosmcError(f"max_episode_steps must be an integer >= 1 (or -1: none), got {max_episode_steps!r}")
    longest = max(ctx.n_steps for ctx in contexts)
    if longest > max_episode_steps:
        raise SosmcError(
            f"max_episode_steps={max_episode_steps} is shorter than the env's own "
            f"horizon n_steps={longest}; the env truncates itself: pass max_episode_steps={longest} (or -1)"
        )


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> RTRobotVectorEnv:
    """``vector_entry_point`` of the registered ids: ``RTRobotVectorEnv(num_envs, **kwargs)``.

    ``max_episode_steps`` (given to :func:`gymnasium.make_vec`; the registrations set none) must not
    be shorter than a row's horizon (:func:`check_episode_limit`): the env truncates by itself.
    """
    mes = kwargs.pop("max_episode_steps", None)
    env = RTRobotVectorEnv(num_envs=num_envs, **kwargs)
    check_episode_limit(mes, env.contexts)
    return env
