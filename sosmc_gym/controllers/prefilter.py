r"""Soft start: a reference prefilter from the robot's measured initial state (SPEC section 9).

A policy may track, instead of ``q_d(t)``, the filtered reference

.. math::

    q_f(t) = q_d(t) + e_0(t), \qquad e_0(t) = \big(\Delta q + (\Delta v + \lambda \Delta q)\, t\big)\, e^{-\lambda t}

per joint, with the offsets ``dq = q(0) - q_d(0)`` and ``dv = q_dot(0) - q_dot_d(0)`` measured at the
episode's first sample and ``lam > 0`` the policy's setting (a scalar or one per joint, [1/s]). Then
``q_f(0) = q(0)`` and ``q_dot_f(0) = q_dot(0)``: a high-gain loop starts with no error and no velocity step,
and ``e_0`` solves ``e'' + 2 lam e' + lam^2 e = 0`` (critically damped, a double pole at ``-lam``), so the
filtered reference joins ``q_d`` within a few ``1 / lam``. Its derivatives, with ``b = dv + lam dq``:

.. math::

    \dot e_0 = (\Delta v - \lambda b\, t)\, e^{-\lambda t}, \qquad
    \ddot e_0 = \lambda (\lambda b\, t - b - \Delta v)\, e^{-\lambda t}

The task and the metric are unchanged (the RMS is always taken against ``q_d``); only what the policy is
told to track changes. This module holds the math (:func:`start_error`, :func:`filtered_reference`) and the
stateful filter of observations (:class:`SoftStartFilter`, one or a batch of rows) that the policy wrapper
:class:`sosmc_gym.envs.soft_start.SoftStart` and the env wrapper
:class:`sosmc_gym.envs.soft_start.SoftStartObservation` use.

>>> import numpy as np
>>> from sosmc_gym.controllers.prefilter import start_error
>>> e, e_dot, e_ddot = start_error(0.0, dq=[0.01, 0.0], dv=[0.0, -0.5], lam=10.0)
>>> e.tolist(), e_dot.tolist()
([0.01, 0.0], [0.0, -0.5])
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import SosmcError, check_positive
from ..sim.kernel import N_OBS, O_Q_D, O_Q_DDOT_D, O_Q_DOT_D, O_QBAR, O_QBAR_DOT


def check_lam(lam: Any, name: str = "lam") -> np.ndarray:
    """``lam`` as a float64 array of shape (2,) (one rate per joint) or (N, 2) (per row of a batch) [1/s].

    A scalar is used for both joints, a (2,) array per joint, an (N, 1) or (N, 2) array per row of a batch of
    ``N``; every entry must be finite and > 0.

    Raises
    ------
    SosmcError
        Not a number, not finite, not > 0, or of another shape (the message names the value).
    """
    try:
        raw = np.asarray(lam)
    except (TypeError, ValueError):  # a ragged sequence
        raw = np.asarray(None)
    if raw.dtype.kind not in "fiu":  # bool, str, None, objects
        raise SosmcError(f"{name} must be a number or an array of numbers [1/s], got {name}={lam!r}")
    a = raw.astype(np.float64)
    if a.ndim == 0 or (a.ndim == 1 and a.shape[0] == 1):
        a = np.full(2, float(a.reshape(-1)[0]))
    elif a.ndim == 2 and a.shape[1] == 1 and a.shape[0] > 0:
        a = np.repeat(a, 2, axis=1)
    if not ((a.ndim == 1 and a.shape == (2,)) or (a.ndim == 2 and a.shape[1] == 2 and a.shape[0] > 0)):
        raise SosmcError(f"{name} must be a scalar, one value per joint (2,) or per row (N, 1) or (N, 2) [1/s], "
                         f"got shape {np.shape(lam)}")  # fmt: skip
    for v in a.reshape(-1):
        check_positive(name, float(v), "1/s")
    return a


def start_error(t: Any, dq: Any, dv: Any, lam: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The start error ``e_0(t)`` and its first and second time derivative, per joint (broadcast).

    Parameters
    ----------
    t : float or array_like
        Time since the episode's first sample [s] (>= 0 in use; any real value is evaluated).
    dq : array_like
        Initial position offsets ``q(0) - q_d(0)`` [m, rad].
    dv : array_like
        Initial velocity offsets ``q_dot(0) - q_dot_d(0)`` [m/s, rad/s].
    lam : float or array_like
        Rate of the double pole [1/s] (not checked here: :func:`check_lam`).

    Returns
    -------
    e, e_dot, e_ddot : ndarray
        ``e_0`` [m, rad], ``e_0'`` [m/s, rad/s], ``e_0''`` [m/s^2, rad/s^2], of the broadcast shape of the
        inputs. At ``t = 0``, ``e == dq`` and ``e_dot == dv`` exactly.
    """
    t = np.asarray(t, dtype=np.float64)
    dq = np.asarray(dq, dtype=np.float64)
    dv = np.asarray(dv, dtype=np.float64)
    lam = np.asarray(lam, dtype=np.float64)
    b = dv + lam * dq
    decay = np.exp(-lam * t)
    e = (dq + b * t) * decay
    e_dot = (dv - lam * b * t) * decay
    e_ddot = lam * (lam * b * t - b - dv) * decay
    return e, e_dot, e_ddot


def filtered_reference(
    t: Any, q_d: Any, q_dot_d: Any, q_ddot_d: Any, dq: Any, dv: Any, lam: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The filtered reference ``q_f = q_d + e_0`` and its derivatives at time ``t``.

    Parameters
    ----------
    t : float or array_like
        Time since the episode's first sample [s].
    q_d, q_dot_d, q_ddot_d : array_like
        The reference and its derivatives at ``t`` [m, rad], [m/s, rad/s], [m/s^2, rad/s^2].
    dq, dv, lam
        As in :func:`start_error`.

    Returns
    -------
    q_f, q_dot_f, q_ddot_f : ndarray
        ``q_d + e_0``, ``q_dot_d + e_0'``, ``q_ddot_d + e_0''``.
    """
    e, e_dot, e_ddot = start_error(t, dq, dv, lam)
    return (np.asarray(q_d, dtype=np.float64) + e, np.asarray(q_dot_d, dtype=np.float64) + e_dot,
            np.asarray(q_ddot_d, dtype=np.float64) + e_ddot)  # fmt: skip


def initial_offsets(obs: Any) -> tuple[np.ndarray, np.ndarray]:
    """``dq = q - q_d`` and ``dv = q_dot - q_dot_d`` of observation(s) in the :mod:`sosmc_gym.sim.kernel` layout.

    They are read as ``-qbar`` and ``-qbar_dot`` (entries 10 to 13: the env computes them in float64 from the
    measurement before rounding), so that the filtered errors of the first sample are exactly 0.

    Parameters
    ----------
    obs : array_like, shape (14,) or (N, 14)

    Returns
    -------
    dq, dv : ndarray, shape (2,) or (N, 2)
        [m, rad] and [m/s, rad/s], float64.
    """
    o = np.asarray(obs, dtype=np.float64)
    return -o[..., O_QBAR : O_QBAR + 2], -o[..., O_QBAR_DOT : O_QBAR_DOT + 2]


def filtered_observation(obs: Any, t: Any, dq: Any, dv: Any, lam: Any) -> np.ndarray:
    """Observation(s) whose reference entries track the filtered reference instead of ``q_d``.

    ``q_d, q_dot_d, q_ddot_d`` (entries 4 to 9) become ``q_f, q_dot_f, q_ddot_f`` and the errors ``qbar,
    qbar_dot`` (entries 10 to 13) ``q_f - q = qbar + e_0`` and ``qbar_dot + e_0'``; the measurement (entries 0 to
    3) is unchanged. An entry whose correction is exactly 0 is copied bit for bit.

    Parameters
    ----------
    obs : array_like, shape (14,) or (N, 14)
        Observation(s) of the :mod:`sosmc_gym.sim.kernel` layout.
    t : float or array_like, shape (N,)
        Time of each row since its episode's first sample [s].
    dq, dv : array_like, shape (2,) or (N, 2)
        The rows' initial offsets (:func:`initial_offsets` of their first observation).
    lam : array_like, shape (2,) or (N, 2)
        The rows' rates [1/s].

    Returns
    -------
    ndarray
        The shape and floating dtype of ``obs`` (float32 for the env's observations; float64 for an integer
        input); the corrections are added in float64.
    """
    o = np.asarray(obs)
    if o.ndim not in (1, 2) or o.shape[-1] != N_OBS:
        raise SosmcError(f"observation must have shape ({N_OBS},) or (N, {N_OBS}), got {o.shape}")
    dtype = o.dtype if o.dtype.kind == "f" else np.dtype(np.float64)
    tt = np.asarray(t, dtype=np.float64)
    e, e_dot, e_ddot = start_error(tt[..., None] if tt.ndim else tt, dq, dv, lam)
    o64 = o.astype(np.float64)
    shift = np.zeros(o.shape)
    for col, d in ((O_Q_D, e), (O_Q_DOT_D, e_dot), (O_Q_DDOT_D, e_ddot), (O_QBAR, e), (O_QBAR_DOT, e_dot)):
        shift[..., col : col + 2] = d
    return np.where(shift == 0.0, o, (o64 + shift).astype(dtype)).astype(dtype, copy=False)


class SoftStartFilter:
    """The soft start of one policy's observations: records each row's offsets at its episode's first
    observation and shifts every later observation's reference entries (:func:`filtered_observation`).

    Time is counted in calls: the ``k``-th observation of a row's episode (from 0) is taken at ``t = k Ts``, as the
    env gives one observation per sample. A row's episode starts at the first call after :meth:`reset`, at a
    change of the batch size, and where ``episode_start`` is True.

    Parameters
    ----------
    lam : float or array_like
        Rate [1/s], :func:`check_lam`: a scalar, one per joint (2,), or one per row (N, 1) / (N, 2) (the
        batch size is then N).
    Ts : float, optional
        Sample time [s]; may be set later (:attr:`Ts`), must be set before the first call.
    """

    def __init__(self, lam: Any, Ts: float | None = None) -> None:
        self.lam = check_lam(lam)
        self.Ts = Ts
        self._n: int | None = None
        self._batched = False

    @property
    def Ts(self) -> float | None:
        """Sample time [s] (None until set)."""
        return self._Ts

    @Ts.setter
    def Ts(self, value: float | None) -> None:
        if value is not None:
            check_positive("Ts", value, "s")
            value = float(value)
        self._Ts = value

    def reset(self) -> None:
        """Start new episodes: every row records its offsets at the next call."""
        self._n = None

    def _ensure(self, n: int) -> None:
        if self._n == n:
            return
        if self.lam.ndim == 2 and self.lam.shape[0] != n:
            raise SosmcError(f"lam has {self.lam.shape[0]} rows, the batch has {n}")
        self._n = n
        self._dq = np.zeros((n, 2))
        self._dv = np.zeros((n, 2))
        self._k = np.zeros(n, dtype=np.int64)
        self._fresh = np.ones(n, dtype=np.bool_)

    def __call__(self, obs: Any, episode_start: Any = None) -> np.ndarray:
        """The filtered observation(s) of ``obs`` (shape (14,) or (N, 14)); advances each row's clock.

        ``episode_start`` (bool, shape (N,) or one value) marks rows whose episode starts at this observation.
        """
        if self._Ts is None:
            raise SosmcError("the soft start needs the sample time: pass Ts= or bind the policy to its env first")
        o = np.asarray(obs)
        if o.ndim not in (1, 2) or o.shape[-1] != N_OBS:
            raise SosmcError(f"observation must have shape ({N_OBS},) or (N, {N_OBS}), got {o.shape}")
        o2 = o if o.ndim == 2 else o[None, :]
        self._batched = o.ndim == 2
        self._ensure(o2.shape[0])
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=np.bool_).reshape(-1)
            if start.size not in (1, o2.shape[0]):
                raise SosmcError(f"episode_start has {start.size} entries for a batch of {o2.shape[0]} rows")
            self._fresh |= start
        rows = np.flatnonzero(self._fresh)
        if rows.size:
            dq, dv = initial_offsets(o2[rows])
            if not (np.all(np.isfinite(dq)) and np.all(np.isfinite(dv))):
                raise SosmcError("the first observation of an episode must be finite: the soft start records the "
                                 "robot's initial offsets there")  # fmt: skip
            self._dq[rows], self._dv[rows], self._k[rows] = dq, dv, 0
            self._fresh[:] = False
        out = filtered_observation(o2, self._k * self._Ts, self._dq, self._dv, self.lam)
        self._k += 1
        return out if self._batched else out[0]

    @property
    def offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """``(dq, dv)`` recorded at the rows' episode starts (shape (2,) or (N, 2), copies)."""
        if self._n is None:
            raise SosmcError("the soft start has not seen an observation since reset()")
        return (self._dq.copy(), self._dv.copy()) if self._batched else (self._dq[0].copy(), self._dv[0].copy())
