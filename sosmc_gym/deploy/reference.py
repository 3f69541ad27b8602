r"""The reference control laws in plain numpy, one sample at a time: the port a deployed policy runs.

:class:`ReferenceLaw` is the numpy twin of the batched numba kernels of :mod:`sosmc_gym.controllers.laws`
(``sosmc_step_batch``, ``kelly_step_batch``, ``pd_step_batch``) for one row: the same arithmetic in the same
order, so its command equals the kernel's to rounding (``tests/test_deploy_export.py`` checks 1e-12 on the
reference vectors of an export folder). It is built from the ``controller.json`` of an export folder
(:meth:`ReferenceLaw.from_dict`), whose gains are Table 1's by name:

- ``law``: ``"sosmc"``, ``"sosmc_modified"`` (without ``- Lambda s_dot``), ``"kelly"`` or ``"pd"``;
- ``K_p``, ``K_d``, ``Omega``, ``Lambda``, ``K_s``, ``Phi``: pairs ``(r, phi)``; ``Gamma``: the diagonal of the
  adaptation gain (``gamma * Gamma_shape``, 3 entries); ``tau_clip`` [s]; ``theta_hat0`` [kg, kg m, kg m^2];
  ``Ts`` [s]; ``u_max`` [N, N m].

The measurement it acts on is the RTRobot observation (14 entries, SI units, :data:`OBS_NAMES`); it returns
the command ``u`` [N, N m] (before the actuator limit). This module imports numpy only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: The measurement's entries, in order (the RTRobot observation, :mod:`sosmc_gym.sim.kernel`).
OBS_NAMES = (
    "r", "phi", "r_dot", "phi_dot",
    "r_d", "phi_d", "r_dot_d", "phi_dot_d", "r_ddot_d", "phi_ddot_d",
    "rbar", "phibar", "rbar_dot", "phibar_dot",
)  # fmt: skip
#: Their units.
OBS_UNITS = ("m", "rad", "m/s", "rad/s", "m", "rad", "m/s", "rad/s", "m/s^2", "rad/s^2", "m", "rad", "m/s", "rad/s")
N_OBS = len(OBS_NAMES)
_R, _R_DOT, _PHI_DOT, _Q_DDOT_D, _QBAR, _QBAR_DOT = 0, 2, 3, 8, 10, 12

#: The laws :class:`ReferenceLaw` runs.
LAWS = ("sosmc", "sosmc_modified", "kelly", "pd")

#: The gain entries of ``controller.json`` and their lengths.
GAIN_KEYS = {"K_p": 2, "K_d": 2, "Omega": 2, "Lambda": 2, "K_s": 2, "Phi": 2, "Gamma": 3}


def _sat(x: float, Phi: float) -> float:
    if x > Phi:
        return 1.0
    if x < -Phi:
        return -1.0
    return x / Phi


def _regressor(r: float, r_dot: float, phi_dot: float, vb_r: float, vb_phi: float, h_r: float, h_phi: float,
               Y: np.ndarray) -> None:  # fmt: skip
    Y[0, 0] = h_r - r * phi_dot * vb_phi
    Y[0, 1] = phi_dot * vb_phi
    Y[0, 2] = 0.0
    c = phi_dot * vb_r + r_dot * vb_phi
    Y[1, 0] = r * (r * h_phi + c)
    Y[1, 1] = -2.0 * r * h_phi - c
    Y[1, 2] = h_phi


class ReferenceLaw:
    """One reference controller (SOSMC, modified SOSMC, Kelly or PD) stepping on one measurement at a time.

    Parameters
    ----------
    law : str
        One of :data:`LAWS`.
    K_p, K_d, Omega, Lambda, K_s, Phi : sequence of 2 float
        Table 1 gains ``(r, phi)``.
    Gamma : sequence of 3 float
        Diagonal of the adaptation gain [SI] (0 for ``"pd"``).
    tau_clip : float
        Adaptation clipping time constant [s].
    theta_hat0 : sequence of 3 float
        Initial estimate [kg, kg m, kg m^2].
    Ts : float
        Sample time [s].
    u_max : sequence of 2 float
        Actuator limit [N, N m] (for :meth:`action`).

    Attributes
    ----------
    z, s, theta_hat : ndarray
        The states after the last :meth:`step` (``z`` holds Kelly's ``w``).
    s_dot : ndarray
        ``s_dot`` (SOSMC) or ``v`` (Kelly) at the last sample.
    theta_hat_dot : ndarray
        The clipped adaptation rate of the last sample.
    """

    def __init__(self, law: str, K_p: Any, K_d: Any, Omega: Any, Lambda: Any, K_s: Any, Phi: Any, Gamma: Any,
                 tau_clip: float, theta_hat0: Any, Ts: float, u_max: Any) -> None:  # fmt: skip
        if law not in LAWS:
            raise ValueError(f"unknown law {law!r}: this runtime runs {list(LAWS)}")
        self.law = law
        vals = {"K_p": K_p, "K_d": K_d, "Omega": Omega, "Lambda": Lambda, "K_s": K_s, "Phi": Phi, "Gamma": Gamma}
        for key, n in GAIN_KEYS.items():
            v = np.asarray(vals[key], dtype=np.float64).reshape(-1)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ValueError(f"gain {key} must be {n} finite numbers, got {vals[key]!r}")
            setattr(self, key, v)
        self.tau_clip = float(tau_clip)
        self.Ts = float(Ts)
        self.u_max = np.asarray(u_max, dtype=np.float64).reshape(2)
        th0 = np.asarray(theta_hat0, dtype=np.float64).reshape(-1)
        if th0.shape != (3,) or not np.all(np.isfinite(th0)):
            raise ValueError(f"theta_hat0 must be 3 finite numbers, got {theta_hat0!r}")
        if not (self.tau_clip > 0 and self.Ts > 0 and np.all(self.u_max > 0)):
            raise ValueError("tau_clip, Ts and u_max must be > 0")
        self.theta_hat0 = th0
        self._Y = np.empty((2, 3))
        self.reset()

    # -- construction from an export folder -------------------------------
    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ReferenceLaw:
        """The law of a ``controller.json`` document (the keys of the module docstring)."""
        keys = ("law", *GAIN_KEYS, "tau_clip", "theta_hat0", "Ts", "u_max")
        missing = [k for k in keys if k not in d]
        if missing:
            raise ValueError(f"controller description lacks {missing}")
        return cls(**{k: d[k] for k in keys})

    def to_dict(self) -> dict[str, Any]:
        """The ``controller.json`` document of this law (inverse of :meth:`from_dict`)."""
        out: dict[str, Any] = {"law": self.law}
        out.update({k: getattr(self, k).tolist() for k in GAIN_KEYS})
        out.update({"tau_clip": self.tau_clip, "theta_hat0": self.theta_hat0.tolist(), "Ts": self.Ts,
                    "u_max": self.u_max.tolist()})  # fmt: skip
        return out

    # -- episode -------------------------------------------------------------
    def reset(self, theta_hat0: Any = None) -> None:
        """Start an episode: the states are initialized at the next :meth:`step` (from ``theta_hat0``, if given:
        it replaces the initial estimate from now on)."""
        if theta_hat0 is not None:
            th0 = np.asarray(theta_hat0, dtype=np.float64).reshape(-1)
            if th0.shape != (3,) or not np.all(np.isfinite(th0)):
                raise ValueError(f"theta_hat0 must be 3 finite numbers, got {theta_hat0!r}")
            self.theta_hat0 = th0
        self._fresh = True
        self.z = np.zeros(2)
        self.s = np.zeros(2)
        self.theta_hat = self.theta_hat0.copy()
        self.s_dot = np.zeros(2)
        self.theta_hat_dot = np.zeros(3)
        self.u = np.zeros(2)

    def _theta_hat_dot(self, e0: float, e1: float) -> np.ndarray:
        Y, th = self._Y, self.theta_hat
        out = np.empty(3)
        for i in range(3):
            raw = self.Gamma[i] * (Y[0, i] * e0 + Y[1, i] * e1)
            bound = abs(th[i]) / self.tau_clip
            out[i] = min(bound, max(-bound, raw))
        return out

    def step(self, obs: Any) -> np.ndarray:
        """The command ``u_k`` [N, N m] for the measurement ``obs`` (14 entries, SI); advances the states."""
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        if o.shape != (N_OBS,):
            raise ValueError(f"the measurement must have {N_OBS} entries ({', '.join(OBS_NAMES)}), got {o.size}")
        if not np.all(np.isfinite(o)):
            raise ValueError("the measurement contains NaN or inf")
        Y = self._Y
        r, r_dot, phi_dot = float(o[_R]), float(o[_R_DOT]), float(o[_PHI_DOT])
        if self._fresh:
            self._fresh = False
            self.z[:] = 0.0
            self.s[:] = 0.0
            self.theta_hat[:] = self.theta_hat0
            if self.law == "kelly":
                self.z[:] = [-float(o[_QBAR_DOT]), -float(o[_QBAR_DOT + 1])]
        th = self.theta_hat
        if self.law in ("sosmc", "sosmc_modified"):
            s_dot = np.empty(2)
            h = np.empty(2)
            for j in range(2):
                qbar, qbar_dot = float(o[_QBAR + j]), float(o[_QBAR_DOT + j])
                K_p, K_d, Lam = self.K_p[j], self.K_d[j], self.Lambda[j]
                sd = qbar_dot + K_d * qbar + K_p * self.z[j] - Lam * self.s[j]
                hj = float(o[_Q_DDOT_D + j]) + K_d * qbar_dot + K_p * qbar
                if self.law == "sosmc":
                    hj -= Lam * sd
                hj += self.Omega[j] * self.s[j] + self.K_s[j] * _sat(sd, self.Phi[j])
                s_dot[j] = sd
                h[j] = hj
            _regressor(r, r_dot, phi_dot, r_dot, phi_dot, h[0], h[1], Y)
            u = np.array([Y[j, 0] * th[0] + Y[j, 1] * th[1] + Y[j, 2] * th[2] for j in range(2)])
            th_dot = self._theta_hat_dot(s_dot[0], s_dot[1])
            for j in range(2):
                self.z[j] += self.Ts * float(o[_QBAR + j])
                self.s[j] += self.Ts * s_dot[j]
            self.s_dot = s_dot
        elif self.law == "kelly":
            v = np.empty(2)
            h = np.empty(2)
            for j in range(2):
                qbar_dot = float(o[_QBAR_DOT + j])
                v[j] = self.z[j] + qbar_dot
                h[j] = float(o[_Q_DDOT_D + j]) + self.K_d[j] * qbar_dot + self.K_p[j] * float(o[_QBAR + j])
            _regressor(r, r_dot, phi_dot, r_dot + v[0], phi_dot + v[1], h[0], h[1], Y)
            u = np.array([Y[j, 0] * th[0] + Y[j, 1] * th[1] + Y[j, 2] * th[2] for j in range(2)])
            th_dot = self._theta_hat_dot(v[0], v[1])
            for j in range(2):
                qbar, qbar_dot = float(o[_QBAR + j]), float(o[_QBAR_DOT + j])
                Lam = self.Lambda[j]
                w_dot = (self.K_d[j] - Lam) * qbar_dot + self.K_p[j] * qbar - Lam * self.z[j]
                self.z[j] += self.Ts * w_dot
            self.s_dot = v
        else:  # pd
            h_r = float(o[_Q_DDOT_D]) + self.K_d[0] * float(o[_QBAR_DOT]) + self.K_p[0] * float(o[_QBAR])
            h_phi = float(o[_Q_DDOT_D + 1]) + self.K_d[1] * float(o[_QBAR_DOT + 1]) + self.K_p[1] * float(o[_QBAR + 1])
            _regressor(r, r_dot, phi_dot, r_dot, phi_dot, h_r, h_phi, Y)
            u = np.array([Y[j, 0] * th[0] + Y[j, 1] * th[1] + Y[j, 2] * th[2] for j in range(2)])
            th_dot = np.zeros(3)
            self.s_dot = np.zeros(2)
        for j in range(3):
            th[j] += self.Ts * th_dot[j]
        self.theta_hat_dot = th_dot
        self.u = u
        return u.copy()

    def action(self, u: Any) -> np.ndarray:
        """The RTRobot action of command ``u``: ``clip(u / u_max, -1, 1)`` as float32 (the package's expression)."""
        return np.clip(np.asarray(u, dtype=np.float64) / self.u_max, -1.0, 1.0).astype(np.float32)


def check_finite_json(value: Any) -> bool:
    """True if ``value`` (a JSON document's number, list or dict) holds only finite numbers."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, (list, tuple)):
        return all(check_finite_json(v) for v in value)
    if isinstance(value, dict):
        return all(check_finite_json(v) for v in value.values())
    return True
