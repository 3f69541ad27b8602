r"""Iterative learning control (ILC) on top of adaptive SOSMC: the classical yardstick of a periodic task.

The benchmark episode is deterministic and starts from the same state every time, so a
feedforward command ``u_ff[k]`` (one value per sample ``k = 0 .. n-1`` of the episode) can be
learned over repeated trials ``j`` from the recorded tracking errors, with SOSMC in the loop
(by default without adaptation, gamma = 0: see :class:`ILCPolicy`'s Notes):

.. math::

    u_k = u_{SOSMC,k} + u_{ff}[k]

The update is norm-optimal ILC (Amann, Owens and Rogers 1996) on the lifted system. Stack the
measured errors of a trial, ``e = [rbar, r_d * phibar]`` at ``k = 1 .. n`` [m], and the
feedforward, ``u_ff`` [N, N m], into vectors; ``G = d e / d u_ff`` (lower block triangular,
``2n x 2n``) is identified once, by finite differences of impulse-perturbed rollouts of the
closed loop around ``u_ff = 0`` on the training plant. Each trial then applies

.. math::

    u_{ff}^{j+1} = Q\big(u_{ff}^j - \beta\, (G^T G + \lambda I)^{-1} G^T e^j\big),
    \qquad \lambda = \rho\, \overline{\operatorname{diag}(G^T G)}

For the linearized loop without ``Q`` the error evolves as ``e^{j+1} = (I - \beta G (G^T G +
\lambda I)^{-1} G^T) e^j``, whose eigenvalues lie in ``[1 - beta, 1]``: the error norm cannot grow
for ``0 < beta <= 1`` (monotone convergence), and ``lambda`` (``rho``) limits the effort spent on
the components that ``G`` barely excites (the first samples, where no command can act yet).
``Q`` is a zero-phase low-pass (forward-backward Butterworth, cutoff ``q_cutoff`` [Hz]) that keeps
high-frequency content, where the linear model is least reliable, from accumulating.

The errors are the *measured* ``qbar`` of the observation (what a real ILC records), not the
metric's true errors. After ``n_trials`` the feedforward is frozen: :class:`ILCPolicy` is then a
reference policy (``predict``, ``reset``, ``bind_env``) like the controllers.

>>> from sosmc_gym.policies.ilc import ILCPolicy                 # doctest: +SKIP
>>> ilc = ILCPolicy(); history = ilc.learn(n_trials=10)  # doctest: +SKIP
>>> sosmc_gym.evaluate(ilc).rms_r                        # doctest: +SKIP

References
----------
N. Amann, D. H. Owens, E. Rogers, "Iterative learning control for discrete-time systems with
exponential rate of convergence", IEE Proc. Control Theory Appl. 143(2), 1996.
D. A. Bristow, M. Tharayil, A. G. Alleyne, "A survey of iterative learning control",
IEEE Control Systems Magazine 26(3), 2006.
"""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers import AdaptiveSOSMC
from ..controllers.base import command_to_action
from ..envs.vector_env import RTRobotVectorEnv
from ..errors import SosmcError, check_positive
from ..sim.kernel import N_OBS, O_Q_D, O_QBAR

#: The entries of a policy file written by :meth:`ILCPolicy.save`.
ILC_FILE_ENTRIES = ("u_ff", "gamma", "alpha", "learning_gain", "rho", "q_cutoff", "delta", "id_rtol", "skip",
                    "warm_start_gamma", "theta_hat0")  # fmt: skip


@dataclass
class ILCTrial:
    """One learning trial: the episode's metric and the update size.

    Attributes
    ----------
    trial : int
        Trial index ``j`` (0: SOSMC alone, no feedforward yet).
    rms_r, rms_phi : float or None
        The benchmark metric of the trial [m] (None if diverged or shorter than the horizon).
    diverged : bool
    error_norm : float
        RMS of the measured error vector ``e`` over the learned samples (after ``skip``) [m].
    rms_du : tuple of float
        RMS of the feedforward change made after this trial [N, N m].
    """

    trial: int
    rms_r: float | None
    rms_phi: float | None
    diverged: bool
    error_norm: float
    rms_du: tuple[float, float] = field(default=(0.0, 0.0))


class _SOSMCWithEstimate(AdaptiveSOSMC):
    """Adaptive SOSMC started from an explicit estimate ``theta_hat(0)`` instead of ``alpha * nominal``."""

    def __init__(self, theta_hat0: tuple[float, float, float], gamma: float, alpha: float = 1.0, **kwargs: Any) -> None:
        super().__init__(gamma=gamma, alpha=alpha, **kwargs)
        self.theta_hat0 = tuple(float(v) for v in theta_hat0)
        self._gain_row = self.gains.as_array(self.gamma, self.alpha, self.modified, theta_hat0=self.theta_hat0)
        self.reset()


def q_filter(x: np.ndarray, cutoff: float | None, Ts: float, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth low-pass of each column of ``x`` (the ILC's Q-filter).

    Parameters
    ----------
    x : ndarray, shape (n, m)
        Signal sampled at ``Ts``.
    cutoff : float or None
        Cutoff frequency [Hz]; None returns ``x`` unchanged.
    Ts : float
        Sample time [s].
    order : int
        Butterworth order (applied twice, forward and backward).
    """
    if cutoff is None:
        return x
    from scipy.signal import butter, filtfilt

    nyq = 0.5 / Ts
    if not 0 < cutoff < nyq:
        raise SosmcError(f"q_cutoff must be in (0, {nyq}) Hz for Ts={Ts} s, got {cutoff!r} Hz")
    b, a = butter(order, cutoff / nyq)
    return filtfilt(b, a, x, axis=0, padtype="even", padlen=min(3 * max(len(a), len(b)), len(x) - 1))


def trial_errors(observations: np.ndarray) -> np.ndarray:
    """The ILC error ``[rbar, r_d * phibar]`` [m] at ``k = 1 .. n`` from a trial's observations (n+1, 14)."""
    o = np.asarray(observations, dtype=np.float64)
    return np.stack([o[1:, O_QBAR], o[1:, O_Q_D] * o[1:, O_QBAR + 1]], axis=1)


class ILCPolicy:
    """Adaptive SOSMC plus a learned, then frozen, feedforward ``u_ff[k]`` (see :mod:`sosmc_gym.policies.ilc`).

    Parameters
    ----------
    gamma : float
        Adaptation gain of the SOSMC in the loop [SI]. The default 0 keeps the feedback fixed
        from trial to trial (see Notes).
    alpha : float
        Initial-estimate scale ``theta_hat(0) = alpha * [15, 5, 25/3]`` [1] of the warm-start run
        (or, without warm start, of the SOSMC in the trials); settable as ``base_alpha``.
    warm_start_gamma : float
        If > 0, :meth:`learn` first runs one episode of adaptive SOSMC with this gain from
        ``alpha``, and the trials' SOSMC then starts from (and, with ``gamma = 0``, keeps) the
        estimate ``theta_hat`` reached at its end: the adaptation identifies the model, ILC learns
        what remains. 0 uses ``alpha * nominal`` directly (non-adaptive SOSMC is unstable for
        ``alpha`` below about 0.5) [SI].
    learning_gain : float
        ``beta`` in (0, 1]: the fraction of the (regularized) inverse step taken per trial [1].
    rho : float
        Relative regularization ``lambda / mean(diag(G^T G))`` [1], > 0.
    q_cutoff : float or None
        Q-filter cutoff [Hz] (None: no filter).
    delta : tuple of float
        Impulse size of the finite-difference identification of ``G`` [N, N m].
    id_rtol : float
        Integrator tolerance of the identification rollouts (tighter than the env's, so that
        the differences are not integration noise) [1].
    skip : int
        Samples at the start whose errors are not learned (weight 0 in the update): the start-up
        transient from ``q_dot(0) = 0``, which only a feedforward far beyond the actuator limit
        could remove [samples].
    theta_hat_start : tuple of float, optional
        Explicit initial estimate [kg, kg m, kg m^2] of the warm-start run (or, without warm start,
        of the SOSMC in the trials), overriding ``alpha * [15, 5, 25/3]`` (e.g. a context's
        ``theta_hat0`` wrong in one component only). Not saved; setting ``base_alpha`` clears it.

    Notes
    -----
    ILC assumes that a trial's error responds (nearly) linearly to the feedforward. With the
    adaptation on, it does not: ``theta_hat`` integrates ``Y_s^T s_dot``, so a feedforward that
    changes ``s_dot`` changes the adaptation, which partly undoes it. Measured on the nominal
    benchmark, the first-order prediction ``G du`` misses the true error change by 8 % (du of
    0.01 N) to 45 % (du of 10 N) with gamma = 100, against 0.002 % to 0.02 % with gamma = 0; with
    gamma = 100 the learning stalls near rms 8e-6 / 3.5e-5 m after 8 trials, while with gamma = 0
    it converges geometrically (factor ``1 - learning_gain`` per trial) to about 1e-8 m. Hence the
    default: ILC feedforward on top of the non-adaptive SOSMC, the classical ILC set-up.

    Attributes
    ----------
    u_ff : ndarray, shape (n_steps, 2)
        The feedforward [N, N m]; zeros before learning.
    G : ndarray, shape (2 n, 2 n) or None
        The identified lifted model [m/N, m/(N m)].
    history : list of ILCTrial
        The trials of the last :meth:`learn`.
    """

    name = "ilc"

    def __init__(
        self,
        gamma: float = 0.0,
        alpha: float = 1.0,
        warm_start_gamma: float = 100.0,
        learning_gain: float = 0.9,
        rho: float = 1e-3,
        q_cutoff: float | None = 20.0,
        delta: tuple[float, float] = (2.0, 2.0),
        id_rtol: float = 1e-8,
        skip: int = 25,
        theta_hat_start: tuple[float, float, float] | None = None,
    ) -> None:
        check_positive("learning_gain", learning_gain, "1")
        if learning_gain > 1:
            raise SosmcError(f"learning_gain must be in (0, 1], got {learning_gain!r}")
        check_positive("rho", rho, "1")
        for j, d in enumerate(delta):
            check_positive(f"delta[{j}]", d, "N" if j == 0 else "N m")
        check_positive("id_rtol", id_rtol, "1")
        if int(skip) != skip or skip < 0:
            raise SosmcError(f"skip must be an integer >= 0 [samples], got {skip!r}")
        self.skip = int(skip)
        self.gamma = float(gamma)
        if not warm_start_gamma >= 0:
            raise SosmcError(f"warm_start_gamma must be >= 0, got {warm_start_gamma!r}")
        self.warm_start_gamma = float(warm_start_gamma)
        self.alpha = float(alpha)
        if theta_hat_start is not None:
            th = np.asarray(theta_hat_start, dtype=np.float64)
            if th.shape != (3,) or not np.all(np.isfinite(th)):
                raise SosmcError(
                    f"theta_hat_start must be 3 finite numbers [kg, kg m, kg m^2], got {theta_hat_start!r}"
                )
            theta_hat_start = (float(th[0]), float(th[1]), float(th[2]))
        #: explicit start of the warm start (without one: of the trials' SOSMC) [kg, kg m, kg m^2], or None:
        #: alpha * nominal. Not saved (a saved policy keeps theta_hat0); setting base_alpha clears it.
        self.theta_hat_start: tuple[float, float, float] | None = theta_hat_start
        #: estimate the trials' SOSMC starts from (learned by the warm start), or None: alpha * nominal
        self.theta_hat0: tuple[float, float, float] | None = theta_hat_start
        self.learning_gain = float(learning_gain)
        self.rho = float(rho)
        self.q_cutoff = None if q_cutoff is None else float(q_cutoff)
        self.delta = (float(delta[0]), float(delta[1]))
        self.id_rtol = float(id_rtol)
        self.controller = self._new_controller()
        self.u_ff = np.zeros((0, 2))
        self.G: np.ndarray | None = None
        self._L: np.ndarray | None = None
        self.history: list[ILCTrial] = []
        self.frozen = False
        self._k = 0

    # -- configuration ---------------------------------------------------
    def _new_controller(self, Ts: float = 0.01, u_max: tuple[float, float] | None = None) -> AdaptiveSOSMC:
        kw: dict[str, Any] = {"Ts": Ts} if u_max is None else {"Ts": Ts, "u_max": u_max}
        if self.theta_hat0 is None:
            return AdaptiveSOSMC(gamma=self.gamma, alpha=self.alpha, **kw)
        return _SOSMCWithEstimate(self.theta_hat0, gamma=self.gamma, alpha=self.alpha, **kw)

    @property
    def base_alpha(self) -> float:
        """Initial-estimate scale ``alpha`` [1]; settable (the feedforward is kept).

        It sets the starting estimate of the next :meth:`learn`'s warm start; the SOSMC of a
        policy that has learned its estimate (``theta_hat0`` not None) keeps that estimate.
        """
        return self.alpha

    @base_alpha.setter
    def base_alpha(self, alpha: float) -> None:
        check_positive("alpha", alpha, "1")
        self.alpha = float(alpha)
        if self.theta_hat_start is not None and self.theta_hat0 == self.theta_hat_start:
            self.theta_hat0 = None  # an explicit start, not a learned estimate: alpha * nominal from now on
        self.theta_hat_start = None
        self.controller = self._new_controller(self.controller.Ts, self.controller.u_max)

    def bind_env(self, env: Any) -> None:
        """Copy ``Ts`` and ``u_max`` of the env to the SOSMC."""
        self.controller.bind_env(env)

    def params(self) -> dict[str, Any]:
        """Settings, for result provenance."""
        return {"controller": "ilc", "gamma": self.gamma, "alpha": self.base_alpha,
                "warm_start_gamma": self.warm_start_gamma,
                "theta_hat0": None if self.theta_hat0 is None else list(self.theta_hat0),
                "learning_gain": self.learning_gain, "rho": self.rho, "q_cutoff": self.q_cutoff, "skip": self.skip,
                "n_trials": max(0, len(self.history) - 1)}

    # -- acting --------------------------------------------------------------
    def reset(self) -> None:
        """Start an episode: the feedforward index returns to 0."""
        self.controller.reset()
        self._k = 0

    def compute(self, obs: np.ndarray) -> np.ndarray:
        """The command ``u_SOSMC + u_ff[k]`` [N, N m] for one observation; advances ``k``.

        Past the end of the table (a longer episode) only SOSMC acts.
        """
        o = np.asarray(obs)
        if o.ndim != 1:
            raise SosmcError(f"ILCPolicy acts on one observation of shape ({N_OBS},), got shape {o.shape}")
        u = self.controller.compute(o)
        if self._k < len(self.u_ff):
            u = u + self.u_ff[self._k]
        self._k += 1
        return u

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """SB3-style ``predict``: ``(clip(u / u_max, -1, 1), None)``; ``episode_start`` resets."""
        del state, deterministic  # Unused: the policy keeps its own state.
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        u = self.compute(observation)
        return command_to_action(u, self.controller.u_max), None

    # -- learning --------------------------------------------------------------
    def run_trial(self, env: Any, seed: int | None = 0) -> tuple[Any, np.ndarray]:
        """One episode with the current feedforward; returns ``(TrackingResult, observations (n+1, 14))``."""
        base = env.unwrapped
        self.bind_env(base)
        self.reset()
        obs, _ = env.reset(seed=seed)
        observations = [obs]
        while True:
            action, _ = self.predict(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            if terminated or truncated:
                break
        return base.result(), np.asarray(observations, dtype=np.float64)

    def rollout_batch(self, env: Any, u_ff: np.ndarray, rtol: float | None = None) -> np.ndarray:
        """Noise-free closed-loop rollouts of several feedforwards at once (batched kernels).

        Parameters
        ----------
        env : gymnasium.Env
            The RTRobot env whose context (plant, motors, friction, disturbance, delay, initial state, path,
            ``Ts``, limits; not its sensor noise) is simulated, in the native batched env.
        u_ff : ndarray, shape (N, n, 2)
            ``N`` feedforward tables [N, N m].
        rtol : float, optional
            Integrator tolerance (default: the env's).

        Returns
        -------
        ndarray, shape (N, n, 2)
            The ILC errors ``[rbar, r_d * phibar]`` at ``k = 1 .. n`` [m] (NaN after a divergence).
        """
        rt = env.unwrapped
        N, n = u_ff.shape[0], u_ff.shape[1]
        ctx = rt.context
        if n > ctx.n_steps:
            raise SosmcError(f"u_ff has {n} samples, more than the episode's n_steps={ctx.n_steps}")
        # the env's whole task (plant, motors, friction, disturbance, delay, offsets, path, u_max), noise-free
        quiet = ctx.replace(**{f"sensor_{j}.{f}": 0.0 for j in ("r", "phi") for f in ("noise_q", "noise_q_dot",
                                                                                         "quantization")})  # fmt: skip
        rows = RTRobotVectorEnv(num_envs=N, context=quiet, rigid=rt.rigid, rtol=rt.rtol if rtol is None else rtol,
                                atol=rt.atol)  # fmt: skip
        obs, _ = rows.reset(seed=0)
        u_max = np.asarray(ctx.u_max)
        ctrl = self._new_controller(ctx.Ts, ctx.u_max)
        E = np.full((N, n, 2), np.nan)
        alive = np.ones(N, dtype=bool)
        for m in range(n):
            o = np.where(alive[:, None], obs, obs[0]) if not alive.all() else obs
            u = ctrl.compute(o) + u_ff[:, m]
            obs, _, terminated, _, _ = rows.step(command_to_action(u, u_max))
            alive &= ~terminated
            o64 = obs.astype(np.float64)
            E[alive, m, 0] = o64[alive, O_QBAR]
            E[alive, m, 1] = o64[alive, O_Q_D] * o64[alive, O_QBAR + 1]
            if not alive.any():
                break
        return E

    def _warm_start(self, env: Any, seed: int | None) -> tuple[float, float, float]:
        """One episode of adaptive SOSMC (``warm_start_gamma``, from ``theta_hat_start`` or ``alpha``): its final
        ``theta_hat``."""
        base = env.unwrapped
        ctrl = AdaptiveSOSMC(gamma=self.warm_start_gamma, alpha=self.alpha, theta_hat0=self.theta_hat_start,
                             Ts=base.Ts, u_max=base.u_max)  # fmt: skip
        obs, _ = env.reset(seed=seed)
        while True:
            action, _ = ctrl.predict(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        if terminated:
            raise SosmcError(f"the warm-start SOSMC run diverged ({base.result().reason})")
        return tuple(float(v) for v in ctrl.theta_hat)  # type: ignore[return-value]

    def identify(self, env: Any) -> np.ndarray:
        """Identify the lifted model ``G = d e / d u_ff`` around the current feedforward.

        ``2 n + 1`` batched rollouts: the current feedforward, and the same with an impulse of
        ``delta`` on one input at one sample. Column ``2 m + j`` of ``G`` is the error response
        (stacked ``e[k, i]`` at row ``2 k + i``) to input ``j`` at sample ``m``, per unit input.
        """
        rt = env.unwrapped
        n = rt.n_steps
        if self.u_ff.shape != (n, 2):
            self.u_ff = np.zeros((n, 2))
        U = np.repeat(self.u_ff[None], 2 * n + 1, axis=0)
        for m in range(n):
            for j in range(2):
                U[1 + 2 * m + j, m, j] += self.delta[j]
        E = self.rollout_batch(env, U, rtol=self.id_rtol)
        if not np.all(np.isfinite(E)):
            raise SosmcError("an identification rollout diverged; lower delta")
        base = E[0].reshape(-1)
        G = (E[1:].reshape(2 * n, -1) - base[None, :]).T / np.tile(np.asarray(self.delta), n)[None, :]
        self.G = G
        w = np.ones(2 * n)
        w[: 2 * min(self.skip, n)] = 0.0  # the start-up transient is not learned
        GtWG = G.T @ (w[:, None] * G)
        lam = self.rho * float(np.mean(np.diag(GtWG)))
        self._L = self.learning_gain * np.linalg.solve(GtWG + lam * np.eye(2 * n), G.T * w[None, :])  # u_ff -= L e
        return G

    def update(self, observations: np.ndarray, Ts: float) -> np.ndarray:
        """Apply one ILC update from a trial's observations; returns the change of ``u_ff`` [N, N m]."""
        if self._L is None:
            raise SosmcError("identify(env) before update(): the learning matrix needs the lifted model G")
        n = len(self.u_ff)
        if len(observations) != n + 1:
            raise SosmcError(f"a trial must cover the whole table: {n + 1} observations expected, "
                             f"got {len(observations)}")
        e = trial_errors(observations).reshape(-1)
        new = q_filter(self.u_ff - (self._L @ e).reshape(n, 2), self.q_cutoff, Ts)
        du = new - self.u_ff
        self.u_ff = new
        return du

    def learn(self, env: Any = None, n_trials: int = 10, seed: int | None = 0, verbose: bool = False,
              **env_kwargs: Any) -> list[ILCTrial]:
        """Identify ``G``, learn the feedforward over ``n_trials`` trials on ``env``, then freeze it.

        Parameters
        ----------
        env : gymnasium.Env, optional
            An RTRobot env, the training plant (built from ``env_kwargs`` if None: the nominal benchmark).
        n_trials : int
            Learning updates; ``n_trials + 1`` episodes are run (the last one measures the result).
        seed : int or None
            Seed of ``env.reset`` (only matters with measurement noise).
        verbose : bool
            Print the metric of each trial.
        **env_kwargs
            Arguments of :class:`~sosmc_gym.RTRobotEnv` when ``env`` is None.

        Returns
        -------
        list of ILCTrial
            Trial 0 is SOSMC alone (after the warm start, if any); trial ``n_trials`` runs the
            frozen feedforward.
        """
        from ..envs.env import RTRobotEnv

        if int(n_trials) != n_trials or n_trials < 0:
            raise SosmcError(f"n_trials must be an integer >= 0, got {n_trials!r}")
        if env is None:
            env = RTRobotEnv(**env_kwargs)
        elif env_kwargs:
            raise TypeError(f"env_kwargs given together with env: {sorted(env_kwargs)}")
        base = env.unwrapped
        if not isinstance(base, RTRobotEnv):
            raise SosmcError(f"env must be an RTRobot environment, got {type(base).__name__}")
        self.u_ff = np.zeros((base.n_steps, 2))
        self.frozen = False
        self.history = []
        self.theta_hat0 = self.theta_hat_start
        self.controller = self._new_controller(base.Ts, base.u_max)
        if self.warm_start_gamma > 0:
            self.theta_hat0 = self._warm_start(env, seed)
            self.controller = self._new_controller(base.Ts, base.u_max)
        self.identify(env)
        for j in range(int(n_trials) + 1):
            res, observations = self.run_trial(env, seed=seed)
            if res.diverged:
                raise SosmcError(f"ILC trial {j} diverged ({res.reason}); lower learning_gain or raise rho")
            e = trial_errors(observations)[self.skip:]
            rms_du = (0.0, 0.0)
            if j < n_trials:
                du = self.update(observations, base.Ts)
                rms_du = (float(np.sqrt(np.mean(du[:, 0] ** 2))), float(np.sqrt(np.mean(du[:, 1] ** 2))))
            self.history.append(ILCTrial(j, res.rms_r, res.rms_phi, res.diverged,
                                         float(np.sqrt(np.mean(e**2))), rms_du))
            if verbose:
                print(f"trial {j:3d}: rms_r={res.rms_r} rms_phi={res.rms_phi} |e|={self.history[-1].error_norm:.3e} "
                      f"|du|={rms_du}")
        self.frozen = True
        return self.history

    # -- persistence -------------------------------------------------------------
    def save(self, path: str) -> None:
        """Save the settings and the feedforward to an ``.npz`` file (``G`` is not stored)."""
        np.savez(path, u_ff=self.u_ff, gamma=self.gamma, alpha=self.base_alpha, learning_gain=self.learning_gain,
                 rho=self.rho, q_cutoff=np.nan if self.q_cutoff is None else self.q_cutoff,
                 delta=np.asarray(self.delta), id_rtol=self.id_rtol, skip=self.skip,
                 warm_start_gamma=self.warm_start_gamma,
                 theta_hat0=np.full(3, np.nan) if self.theta_hat0 is None else np.asarray(self.theta_hat0))

    @classmethod
    def load(cls, path: str) -> ILCPolicy:
        """Load a policy saved by :meth:`save` (frozen).

        Raises
        ------
        OSError
            If the file cannot be opened (``FileNotFoundError`` for a missing one).
        SosmcError
            If the file is not a policy saved by :meth:`save`: not an ``.npz`` archive, a missing
            entry, an entry of the wrong shape or type, or settings :class:`ILCPolicy` refuses. The
            message names the file and what is wrong.
        """
        # the file is opened here (OSError: FileNotFoundError, IsADirectoryError, ... name it), not by np.load,
        # which leaks its handle when the zip archive is corrupt
        with open(path, "rb") as f:
            try:
                z = np.load(f, allow_pickle=False)  # a policy file never holds objects: nothing is unpickled
            except (ValueError, EOFError, OSError, zipfile.BadZipFile) as exc:
                raise SosmcError(
                    f"{path}: not an ILC policy file (an .npz archive written by ILCPolicy.save): {exc}"
                ) from None
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise SosmcError(f"{path}: not an ILC policy file: it holds one array, not an .npz archive of entries")
            with z:
                missing = [k for k in ILC_FILE_ENTRIES if k not in z.files]
                if missing:
                    raise SosmcError(f"{path}: not an ILC policy file: entries {missing} are missing "
                                     f"(ILCPolicy.save writes {list(ILC_FILE_ENTRIES)})")
                try:
                    pol = cls._from_entries(z)
                except (TypeError, ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error) as exc:
                    raise SosmcError(f"{path}: malformed ILC policy file: {exc}") from None
        pol.frozen = True
        return pol

    @classmethod
    def _from_entries(cls, z: Any) -> ILCPolicy:
        def scalar(key: str) -> float:
            a = z[key]
            if a.shape != () or a.dtype.kind not in "fiu":
                raise SosmcError(f"entry {key!r} must be a number, got dtype {a.dtype}, shape {a.shape}")
            return float(a)

        def vector(key: str, shape: tuple[int, ...] | None) -> np.ndarray:
            a = z[key]
            if a.dtype.kind not in "fiu" or (a.shape != shape if shape else (a.ndim != 2 or a.shape[1] != 2)):
                want = shape if shape else "(n_steps, 2)"
                raise SosmcError(f"entry {key!r} must be numbers of shape {want}, got dtype {a.dtype}, shape {a.shape}")
            return np.array(a, dtype=np.float64)

        qc = scalar("q_cutoff")
        skip = scalar("skip")
        if skip != int(skip):
            raise SosmcError(f"entry 'skip' must be an integer, got {skip!r}")
        pol = cls(gamma=scalar("gamma"), alpha=scalar("alpha"), learning_gain=scalar("learning_gain"),
                  rho=scalar("rho"), q_cutoff=None if np.isnan(qc) else qc,
                  delta=tuple(float(v) for v in vector("delta", (2,))), id_rtol=scalar("id_rtol"), skip=int(skip),
                  warm_start_gamma=scalar("warm_start_gamma"))  # fmt: skip
        th = vector("theta_hat0", (3,))
        pol.theta_hat0 = None if np.any(np.isnan(th)) else (float(th[0]), float(th[1]), float(th[2]))
        pol.controller = pol._new_controller()
        u_ff = vector("u_ff", None)
        if not np.all(np.isfinite(u_ff)):
            raise SosmcError("entry 'u_ff' (the feedforward [N, N m]) must be finite")
        pol.u_ff = u_ff
        return pol
