"""The runtime of an export folder: a policy that acts with numpy and onnxruntime only.

>>> from sosmc_gym.deploy import load                         # doctest: +SKIP
>>> policy = load("exported/")                               # doctest: +SKIP
>>> policy.reset()                                           # doctest: +SKIP
>>> action = policy.act(measurement)                          # doctest: +SKIP

:func:`load` checks every file against ``MANIFEST.json`` (SHA-256), reads ``policy.json`` and
``controller.json`` and opens ``policy.onnx`` with onnxruntime (imported by :func:`load`, not by this module).
:meth:`DeployedPolicy.act` takes the measurement (the 14 entries of the RTRobot observation, SI units: the
``measurement`` of the observation contract) and returns the RTRobot action (float32, in [-1, 1]: the plant
applies ``action * u_max``; :attr:`DeployedPolicy.last_command` holds that command [N, N m]). It builds the
network's observation from the measurement as :class:`~sosmc_gym.envs.wrappers.ResidualAction` does (the base
controller in plain numpy, :class:`~sosmc_gym.deploy.reference.ReferenceLaw`; the divisors, clipping, sign and
memory of the contract), keeps a recurrent network's state, and combines the residual with the base command.
Nothing here imports torch, Stable-Baselines3, numba or gymnasium.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SosmcError
from .reference import N_OBS, ReferenceLaw

#: Format of the folders this runtime reads (``policy.json``).
FORMAT, FORMAT_VERSION = "sosmc-gym-export", 1
#: Indices of the reference in the measurement (for the sign ``sigma``).
_R_D, _R_DOT_D, _PHI_DOT_D, _R_DDOT_D, _PHI_DDOT_D = 4, 6, 7, 8, 9
#: What installing the runtime takes.
RUNTIME_INSTALL = "pip install onnxruntime (or sosmc-gym[deploy])"


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SosmcError(f"{path}: cannot read it as JSON ({exc})") from exc


def check_folder(folder: str | Path) -> dict[str, Any]:
    """``folder``'s ``MANIFEST.json`` entries after checking every listed file's size and SHA-256.

    Raises
    ------
    SosmcError
        No such folder, no manifest, a missing file, a file whose hash differs (one line naming it).
    """
    d = Path(folder).expanduser()
    if not d.is_dir():
        raise SosmcError(f"no export folder at {str(d)!r}")
    mpath = d / "MANIFEST.json"
    if not mpath.is_file():
        raise SosmcError(f"{d} is not an export folder: it has no MANIFEST.json (write one with sosmc-gym export)")
    doc = _read_json(mpath)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("hash") != "sha256" \
            or not isinstance(doc.get("files"), dict):
        raise SosmcError(f"{mpath}: not the manifest of an export folder ({FORMAT}, sha256)")
    if doc.get("format_version") != FORMAT_VERSION:
        raise SosmcError(f"{mpath}: format_version {doc.get('format_version')!r}; this runtime reads {FORMAT_VERSION}")
    for name, entry in doc["files"].items():
        if not isinstance(name, str) or Path(name).name != name or not isinstance(entry, dict):
            raise SosmcError(f"{mpath}: bad entry {name!r}")
        p = d / name
        if not p.is_file():
            raise SosmcError(f"{d}: {name} is listed in MANIFEST.json but missing")
        data = p.read_bytes()
        if len(data) != entry.get("size") or hashlib.sha256(data).hexdigest() != entry.get("sha256"):
            raise SosmcError(f"{d}: {name} does not match its SHA-256 in MANIFEST.json (changed after the export)")
    return doc["files"]


class DeployedPolicy:
    """An exported policy: ``reset()`` at an episode's start, then ``act(measurement)`` once per sample.

    Parameters
    ----------
    folder : Path
        The export folder (checked by :func:`load`).
    policy : dict
        ``policy.json``.
    law : ReferenceLaw or None
        The base (or reference) controller; None for a direct agent.
    session : onnxruntime.InferenceSession or None
        The actor network; None for a reference controller.

    Attributes
    ----------
    kind : str
        ``"residual"``, ``"direct"`` or ``"reference"``.
    name : str
    n_obs : int
        The network's observation length (0 for a reference controller).
    u_max : ndarray
        The actuator limit [N, N m] the action is scaled by.
    last_obs : ndarray or None
        The network's observation at the last :meth:`act` (float32).
    last_output : ndarray or None
        The network's output at the last :meth:`act`.
    last_command : ndarray
        The command the last action makes the plant apply, ``action * u_max`` [N, N m].
    """

    def __init__(self, folder: Path, policy: dict[str, Any], law: ReferenceLaw | None, session: Any) -> None:
        self.folder = folder
        self.policy = policy
        self.kind = str(policy["kind"])
        self.name = str(policy.get("name", folder.name))
        self.law = law
        self._session = session
        c = policy.get("observation", {})
        self.contract = c
        self.u_max = np.asarray(law.u_max if law is not None else policy["action"]["u_max"], dtype=np.float64)
        self.Ts = float(law.Ts if law is not None else c["clock"]["Ts"])
        if session is not None:
            onnx = policy["onnx"]
            self.n_obs = int(onnx["n_obs"])
            self._recurrent = bool(onnx["recurrent"])
            self._state_shape = (int(onnx.get("num_layers", 1)), 1, int(onnx.get("hidden_size", 0)))
            self._obs_kind = str(c["kind"])
            self._scale = np.asarray(c["full_scale"], dtype=np.float64)
            self._index = np.asarray(c["index"], dtype=np.int64)
            self._signed = np.asarray(c["signed"], dtype=bool)
            self._clip = None if c.get("clip") is None else float(c["clip"])
            self._sigma_rule = str(c["sigma"])
            self._history = int(c.get("history", 0))
            self._hist_index = np.asarray(c.get("history_index", []), dtype=np.int64)
            self._m = int(c.get("history_entries", 8))
            self._theta_nom = np.asarray(c["theta_nominal"], dtype=np.float64)
            clock = c["clock"]
            self.period = float(clock["period_s"])
            self.horizon = float(clock["horizon_s"])
            norm = c.get("normalization")
            self._norm = None if norm is None else (np.asarray(norm["mean"]), np.asarray(norm["var"]),
                                                    float(norm["epsilon"]), float(norm["clip"]))  # fmt: skip
            if self.kind == "residual":
                self._res_scale = np.asarray(policy["action"]["scale"], dtype=np.float64)
        else:
            self.n_obs = 0
        self.reset()

    # -- episode -----------------------------------------------------------
    def reset(self, theta_hat0: Any = None, period: float | None = None, horizon: float | None = None) -> None:
        """Start an episode: the controller's states, the memory and the network's state at zero.

        Parameters
        ----------
        theta_hat0 : sequence of 3 float, optional
            A new initial estimate of the base controller [kg, kg m, kg m^2] (kept for later episodes).
        period, horizon : float, optional
            The path period and the episode length [s] of the ``"full"`` and ``"scaled"`` observations' clock
            (default: the nominal task's, as exported; kept for later episodes).
        """
        if self.law is not None:
            self.law.reset(theta_hat0)
        if period is not None:
            self.period = float(period)
        if horizon is not None:
            self.horizon = float(horizon)
        self.k = 0
        self.sigma = 1.0
        self.last_obs: np.ndarray | None = None
        self.last_output: np.ndarray | None = None
        self.last_command = np.zeros(2)
        if self.n_obs:
            self._memory = np.zeros(self._history * self._m, dtype=np.float32)
            self._last_feat: np.ndarray | None = None
            self._last_action: np.ndarray | None = None
            if self._recurrent:
                self._h = np.zeros(self._state_shape, dtype=np.float32)
                self._c = np.zeros(self._state_shape, dtype=np.float32)

    # -- the observation -----------------------------------------------------
    def _sense(self, o: np.ndarray) -> float:
        if self._sigma_rule == "path_sense":
            return -1.0 if o[_PHI_DOT_D] < 0.0 else 1.0
        if self._sigma_rule == "turning_sense":
            r, r_dot, phi_dot = o[_R_D], o[_R_DOT_D], o[_PHI_DOT_D]
            r_ddot, phi_ddot = o[_R_DDOT_D], o[_PHI_DDOT_D]
            kappa = r_dot * (r * phi_ddot + 2.0 * r_dot * phi_dot) - r * phi_dot * (r_ddot - r * phi_dot * phi_dot)
            return -1.0 if kappa < 0.0 else 1.0
        return 1.0

    def observation(self, o: np.ndarray, u_base: np.ndarray) -> np.ndarray:
        """The network's observation (float32) for measurement ``o`` and base command ``u_base`` at sample
        :attr:`k` (the base controller has just stepped on ``o``); updates :attr:`sigma`. Does not advance."""
        law = self.law
        if law is not None:
            s, s_dot, th = (law.s, law.s_dot, law.theta_hat) if law.law != "kelly" else (np.zeros(2), law.s_dot,
                                                                                          law.theta_hat)  # fmt: skip
            if law.law == "pd":
                s, s_dot = np.zeros(2), np.zeros(2)
        else:
            s, s_dot, th, u_base = np.zeros(2), np.zeros(2), self._theta_nom, np.zeros(2)
        t = self.k * self.Ts
        omega = 2.0 * np.pi / self.period
        raw = np.concatenate([o, u_base, s, s_dot, th / self._theta_nom - 1.0,
                              [np.sin(omega * t), np.cos(omega * t), t / self.horizon]])  # fmt: skip
        if self._obs_kind == "raw":
            feat = o.astype(np.float32)
        else:
            full = raw / self._scale
            if self._obs_kind == "scaled":
                full[:N_OBS] = np.nan_to_num(o, nan=0.0) / self._scale[:N_OBS]
            full = np.clip(full, -self._clip, self._clip).astype(np.float32)
            feat = full[self._index]
            if self._sigma_rule != "none":
                self.sigma = self._sense(o)
                feat[self._signed] = feat[self._signed] * np.float32(self.sigma)
        if self._history:
            if self._last_feat is not None:
                m = self._m
                self._memory[m:] = self._memory[:-m].copy()
                self._memory[: m - 2] = self._last_feat[self._hist_index]
                self._memory[m - 2 : m] = np.clip(self._last_action, -1.0, 1.0)
            self._last_feat = feat
            feat = np.concatenate([feat, self._memory])
        if self._norm is not None:
            mean, var, eps, clip = self._norm
            feat = np.clip((feat.astype(np.float64) - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)
        return feat

    def network(self, obs: np.ndarray) -> np.ndarray:
        """The network's output for one observation (advances a recurrent network's state)."""
        x = np.asarray(obs, dtype=np.float32).reshape(1, -1)
        if self._recurrent:
            a, self._h, self._c = self._session.run(None, {"obs": x, "h": self._h, "c": self._c})
        else:
            (a,) = self._session.run(None, {"obs": x})
        return np.asarray(a, dtype=np.float32).reshape(-1)

    # -- acting ----------------------------------------------------------------
    def act(self, measurement: Any) -> np.ndarray:
        """The RTRobot action (float32, shape (2,), in [-1, 1]) for the measurement of this sample.

        Parameters
        ----------
        measurement : array_like, shape (14,)
            The RTRobot observation (``policy.json``'s ``observation.measurement``: names and SI units).

        Raises
        ------
        SosmcError
            A measurement of another shape or with NaN or inf.
        """
        o = np.asarray(measurement, dtype=np.float64).reshape(-1)
        if o.shape != (N_OBS,):
            raise SosmcError(f"the measurement must have {N_OBS} entries, got {o.size}")
        if not np.all(np.isfinite(o)):
            raise SosmcError("the measurement contains NaN or inf")
        u_base = self.law.step(o) if self.law is not None else np.zeros(2)
        if self._session is None:  # a reference controller
            action = self.law.action(u_base)
        else:
            obs = self.observation(o, u_base)
            a = self.network(obs)
            self.last_obs, self.last_output = obs, a
            self._last_action = a.astype(np.float64)
            if self.kind == "residual":
                u_res = self._res_scale * np.clip(a.astype(np.float64), -1.0, 1.0)
                u_res[1] *= self.sigma
                u = u_base + u_res
                action = np.clip(u / self.u_max, -1.0, 1.0).astype(np.float32)
            else:
                action = np.clip(a, -1.0, 1.0).astype(np.float32)
        self.k += 1
        self.last_command = action.astype(np.float64) * self.u_max
        return action

    __call__ = act

    def __repr__(self) -> str:
        return f"DeployedPolicy({self.name!r}, kind={self.kind!r}, folder={str(self.folder)!r})"


def reference_policy(controller: dict[str, Any], name: str = "reference") -> DeployedPolicy:
    """A reference controller as a :class:`DeployedPolicy` without a folder: ``controller`` is a
    ``controller.json`` document (:func:`sosmc_gym.deploy.export.controller_document` of a package controller)."""
    try:
        law = ReferenceLaw.from_dict(controller)
    except (ValueError, TypeError) as exc:
        raise SosmcError(f"controller {name!r}: {exc}") from exc
    policy = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": "reference", "name": name}
    return DeployedPolicy(Path(name), policy, law, None)


def load(folder: str | Path, threads: int = 1) -> DeployedPolicy:
    """The policy of an export folder (written by ``sosmc-gym export``), checked against its manifest.

    Parameters
    ----------
    folder : str or Path
        The export folder.
    threads : int
        onnxruntime's intra-op threads (1: one sample at a time is fastest so).

    Raises
    ------
    SosmcError
        Not an export folder, a file changed since the export, an unknown format: one line.
    ModuleNotFoundError
        onnxruntime is not installed (a policy with a network needs it).
    """
    d = Path(folder).expanduser()
    files = check_folder(d)
    if "policy.json" not in files:
        raise SosmcError(f"{d}: MANIFEST.json does not list policy.json")
    policy = _read_json(d / "policy.json")
    if not isinstance(policy, dict) or policy.get("format") != FORMAT or policy.get("kind") not in (
            "residual", "direct", "reference"):
        raise SosmcError(f"{d}/policy.json: not a policy of an export folder")
    law = None
    if policy["kind"] in ("residual", "reference"):
        if "controller.json" not in files:
            raise SosmcError(f"{d}: a {policy['kind']} export needs controller.json (not in MANIFEST.json)")
        try:
            law = ReferenceLaw.from_dict(_read_json(d / "controller.json"))
        except (ValueError, TypeError) as exc:
            raise SosmcError(f"{d}/controller.json: {exc}") from exc
    session = None
    if policy["kind"] != "reference":
        onnx_name = str(policy.get("onnx", {}).get("file", "policy.onnx"))
        if onnx_name not in files:
            raise SosmcError(f"{d}: {onnx_name} is not in MANIFEST.json")
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise ModuleNotFoundError(f"running an exported network needs onnxruntime: {RUNTIME_INSTALL}",
                                      name="onnxruntime") from exc  # fmt: skip
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, int(threads))
        opts.inter_op_num_threads = 1
        session = ort.InferenceSession(str(d / onnx_name), sess_options=opts, providers=["CPUExecutionProvider"])
    return DeployedPolicy(d, policy, law, session)

