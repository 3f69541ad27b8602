r"""Episode export: one episode's full time series for MATLAB/Octave, numpy and pandas users.

:func:`record_episode` runs one episode of a policy on a :class:`~sosmc_gym.sim.context.Context` and
records, at every sample ``k = 0 .. K`` (``t_k = k Ts``), the plant's ``q``, ``q_dot``, the reference
``q_d``, ``q_dot_d``, ``q_ddot_d``, the applied command ``u``, the motor output ``f``, the metric's
errors, and the controller's internal signals when it has them (``theta_hat``, ``s``, ``s_dot`` of SOSMC;
``theta_hat``, ``v`` of Kelly; ``theta_hat_dot``). :func:`save_episode` writes it, with the context (JSON),
the policy's settings, the metric summary and the provenance (:mod:`sosmc_gym.provenance`), in the format
the file's suffix names (:data:`EXPORT_FORMATS`):

============  ====================================================================================
``.mat``      :func:`scipy.io.savemat` (MATLAB 5 format, loadable in MATLAB and Octave): one named
              variable per series (``t`` and ``k`` columns, ``q`` ``(K+1) x 2``, ``theta_hat``
              ``(K+1) x 3``, ...), ``columns`` (the flat column names), and the text variables
              ``context_json``, ``controller_json``, ``summary_json``, ``provenance_json``, ``units_json``.
``.npz``      :func:`numpy.savez_compressed`: the same named arrays; the text entries as 0-d str arrays.
``.csv``      one column per component (:data:`COLUMNS`: ``t, k, r, phi, r_dot, ...``), floats written by
              ``repr`` (they read back bit for bit), ``NaN`` where a value does not exist; the metadata
              as leading ``# key: JSON`` lines (``pandas.read_csv(path, comment="#")``, MATLAB
              ``readtable(path, "CommentStyle", "#")``).
``.parquet``  the CSV's columns as float64/int64 (pyarrow, the ``parquet`` extra); the metadata in the
              schema's key-value metadata (``context``, ``controller``, ``summary``, ``provenance``,
              ``units``).
============  ====================================================================================

Alignment. Every series has ``K + 1`` rows, one per sample. States are the value held at ``t_k``
(``theta_hat``, ``s``: the controllers' forward-Euler states, the value at ``t_0`` included). Values
*computed at* sample ``k`` from the measurement there (``u``, ``s_dot``, ``v``, ``theta_hat_dot``) exist
for ``k = 0 .. K - 1`` only: no command is computed at the final sample, whose row holds ``NaN`` for them.
``f`` at ``k`` is the motor output at ``t_k`` (on the rigid plant, the command of the sample before).

Files. A result file is claimed exclusively and written atomically: the content goes to a temporary
file in the same directory, which is then *linked* to the target name (:func:`os.link` fails if the name
exists, so two writers never overwrite each other and a reader never sees half a file); an existing
file is refused unless ``force=True`` (then it is replaced atomically, :func:`sosmc_gym.files.atomic_write`).
An unknown suffix is a :class:`~sosmc_gym.errors.SosmcError` listing the formats.

>>> from sosmc_gym.controllers import AdaptiveSOSMC
>>> ep = record_episode(AdaptiveSOSMC(gamma=100.0))  # doctest: +SKIP
>>> save_episode(ep, "sosmc.mat")  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SosmcError
from ..files import TMP_SUFFIX, atomic_write
from ..sim.context import Context
from ..sim.metrics import TrackingResult

#: File suffixes :func:`save_episode` writes, and what they are.
EXPORT_FORMATS: dict[str, str] = {
    ".mat": "MATLAB/Octave (scipy.io.savemat)",
    ".npz": "numpy (numpy.savez_compressed)",
    ".csv": "CSV with '# key: JSON' metadata lines",
    ".parquet": "Apache Parquet (pyarrow, the 'parquet' extra)",
}

#: Version of the export layout (stored in every file as ``export_version``).
EXPORT_VERSION = 1

#: The series an episode can hold: name -> (component names of its flat columns, unit per component, meaning).
#: ``t`` and ``k`` are single columns. Controller signals are present only for controllers that have them.
SERIES: dict[str, tuple[tuple[str, ...], tuple[str, ...], str]] = {
    "t": (("t",), ("s",), "sample time t_k = k Ts"),
    "k": (("k",), ("1",), "sample index"),
    "q": (("r", "phi"), ("m", "rad"), "joint positions (true plant state)"),
    "q_dot": (("r_dot", "phi_dot"), ("m/s", "rad/s"), "joint velocities (true plant state)"),
    "q_d": (("r_d", "phi_d"), ("m", "rad"), "desired joint positions"),
    "q_dot_d": (("r_dot_d", "phi_dot_d"), ("m/s", "rad/s"), "desired joint velocities"),
    "q_ddot_d": (("r_ddot_d", "phi_ddot_d"), ("m/s^2", "rad/s^2"), "desired joint accelerations"),
    "u": (("u_r", "u_phi"), ("N", "N m"), "applied command (after the actuator limit); NaN at k = K"),
    "f": (("f_r", "f_phi"), ("N", "N m"), "force/torque the motors deliver"),
    "err": (("e_r", "e_phi"), ("m", "m"), "metric errors r_d - r, r_d (phi_d - phi)"),
    "theta_hat": (("theta_hat_1", "theta_hat_2", "theta_hat_3"), ("kg", "kg m", "kg m^2"),
                  "parameter estimate held at t_k"),
    "theta_hat_dot": (("theta_hat_dot_1", "theta_hat_dot_2", "theta_hat_dot_3"), ("kg/s", "kg m/s", "kg m^2/s"),
                      "clipped adaptation rate used at sample k; NaN at k = K"),
    "s": (("s_r", "s_phi"), ("m", "rad"), "sliding variable s held at t_k (SOSMC)"),
    "s_dot": (("s_dot_r", "s_dot_phi"), ("m/s", "rad/s"), "s_dot at sample k (SOSMC, eq. 2); NaN at k = K"),
    "v": (("v_r", "v_phi"), ("m/s", "rad/s"), "filtered error v at sample k (Kelly, eq. 3); NaN at k = K"),
}  # fmt: skip

#: Series every episode has (the plant and the reference); the others depend on the controller.
REQUIRED_SERIES = ("t", "k", "q", "q_dot", "q_d", "q_dot_d", "q_ddot_d", "u", "f", "err")

#: Every flat column name, in file order (an episode holds the required ones and its controller's).
COLUMNS: tuple[str, ...] = tuple(c for comps, _, _ in SERIES.values() for c in comps)

#: The metadata entries of every file (JSON text).
META_KEYS = ("context", "controller", "summary", "provenance", "units")


@dataclass
class Episode:
    """One recorded episode: the time series on the sample grid and what they belong to.

    Attributes
    ----------
    series : dict of str to ndarray
        :data:`SERIES` name -> array of shape ``(K + 1, m)`` (``m`` components; ``t`` and ``k`` have
        ``m = 1``), in :data:`SERIES` order. ``k`` holds integers (as int64), the rest float64.
    context : dict
        The task, :meth:`Context.to_dict` (JSON-ready).
    controller : dict
        The policy's settings (``params()`` of a reference controller, else its type name).
    summary : dict
        :meth:`TrackingResult.summary` (metric, divergence, effort); :func:`record_episode` adds ``rigid``
        (the simulation option: a rigid plant is not a context feature).
    provenance : dict
        :func:`provenance_record` at recording time.
    """

    series: dict[str, np.ndarray]
    context: dict[str, Any]
    controller: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """``K + 1``, the number of samples."""
        return int(self.series["t"].shape[0])

    def columns(self) -> dict[str, np.ndarray]:
        """The flat columns (:data:`COLUMNS` order), each shape ``(K + 1,)``."""
        out: dict[str, np.ndarray] = {}
        for name, arr in self.series.items():
            for j, comp in enumerate(SERIES[name][0]):
                out[comp] = arr[:, j]
        return out

    def units(self) -> dict[str, str]:
        """Unit of every flat column."""
        return {c: u for name in self.series for c, u in zip(SERIES[name][0], SERIES[name][1], strict=True)}

    def metadata(self) -> dict[str, Any]:
        """The metadata entries (:data:`META_KEYS`) as Python objects."""
        return {"context": self.context, "controller": self.controller, "summary": self.summary,
                "provenance": self.provenance, "units": self.units()}  # fmt: skip


# ---------------------------------------------------------------------------
# recording
# ---------------------------------------------------------------------------
def provenance_record() -> dict[str, Any]:
    """Package version, git commit (if this is the package's own checkout), machine and stack versions, UTC time."""
    from ..provenance import git_commit, machine_info, package_version

    return {
        "sosmc_gym": package_version(),
        "git": git_commit(),
        "machine": machine_info(),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "argv": list(sys.argv),
    }


def _controller_record(policy: Any) -> dict[str, Any]:
    params = getattr(policy, "params", None)
    if callable(params):
        try:
            rec = dict(params())
        except TypeError:  # a params attribute that is not the reference controllers' method
            rec = {}
        if rec:
            return json_ready(rec)
    return {"policy": f"{type(policy).__module__}.{type(policy).__qualname__}"}


def json_ready(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays and tuples turned into JSON types (non-finite floats to None)."""
    if isinstance(obj, Mapping):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def _pad(a: np.ndarray, n: int, width: int) -> np.ndarray:
    """``a`` as ``(n, width)`` float64, NaN rows appended where it is shorter (values computed at k < K)."""
    out = np.full((n, width), np.nan)
    a = np.asarray(a, dtype=np.float64).reshape(len(a), width) if len(a) else np.zeros((0, width))
    out[: min(len(a), n)] = a[:n]
    return out


def episode_from_result(
    result: TrackingResult,
    context: Context,
    *,
    controller: Any = None,
    internals: Mapping[str, np.ndarray] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> Episode:
    """An :class:`Episode` from a :class:`TrackingResult` (plant and reference series) and its context.

    Parameters
    ----------
    result : TrackingResult
        The episode (:func:`~sosmc_gym.envs.evaluation.evaluate`, :meth:`RTRobotEnv.result`).
    context : Context
        Its task (``q_ddot_d`` is computed from its path; it is stored as JSON).
    controller : object or dict, optional
        The policy (its ``params()`` are stored) or a dict of settings.
    internals : mapping, optional
        Controller signals of :data:`SERIES` (``theta_hat``, ``s`` with ``K + 1`` rows; ``s_dot``, ``v``,
        ``theta_hat_dot`` with ``K``), as :func:`~sosmc_gym.bench.plotting.rollout_with_internals` records
        them. Without them the file has no controller signals (a :class:`TrackingResult` does not hold any).
    provenance : mapping, optional
        Default :func:`provenance_record` now.

    Raises
    ------
    TypeError
        ``result`` is not a TrackingResult or ``context`` not a Context.
    SosmcError
        The result has no time series, the context has a custom path (no JSON form), or an internal
        signal is unknown or of the wrong shape.
    """
    if not isinstance(result, TrackingResult):
        raise TypeError(f"result must be a TrackingResult, got {type(result).__name__}")
    if not isinstance(context, Context):
        raise TypeError(f"context must be a sosmc_gym.sim.context.Context, got {type(context).__name__}")
    ser = result.series
    missing = [k for k in ("t", "q", "q_dot", "q_d", "q_dot_d", "u", "f", "err") if k not in ser]
    if missing:
        raise SosmcError(f"the result has no time series {missing} (a summary-only result cannot be exported)")
    ctx_dict = context.to_dict()
    n = len(ser["t"])
    table = context.trajectory().reference_table(context.Ts, context.n_steps)
    if n > table.shape[0]:
        raise SosmcError(f"the result has {n} samples, its context's episode only {table.shape[0]}: wrong context?")
    series: dict[str, np.ndarray] = {
        "t": np.asarray(ser["t"], dtype=np.float64).reshape(n, 1),
        "k": np.arange(n, dtype=np.int64).reshape(n, 1),
        "q": _pad(ser["q"], n, 2),
        "q_dot": _pad(ser["q_dot"], n, 2),
        "q_d": _pad(ser["q_d"], n, 2),
        "q_dot_d": _pad(ser["q_dot_d"], n, 2),
        "q_ddot_d": table[:n, 4:6].astype(np.float64, copy=True),
        "u": _pad(ser["u"], n, 2),
        "f": _pad(ser["f"], n, 2),
        "err": _pad(ser["err"], n, 2),
    }
    for name, arr in (internals or {}).items():
        if name not in SERIES or name in REQUIRED_SERIES:
            known = [s for s in SERIES if s not in REQUIRED_SERIES]
            raise SosmcError(f"unknown controller signal {name!r}; known: {known}")
        width = len(SERIES[name][0])
        a = np.asarray(arr, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != width or not n - 1 <= a.shape[0] <= n:
            raise SosmcError(f"controller signal {name!r} must have shape ({n} or {n - 1}, {width}), got {a.shape}")
        series[name] = _pad(a, n, width)
    series = {name: series[name] for name in SERIES if name in series}  # SERIES order
    if isinstance(controller, Mapping):
        ctrl = json_ready(dict(controller))
    elif controller is None:
        ctrl = {}
    else:
        ctrl = _controller_record(controller)
    prov = provenance_record() if provenance is None else json_ready(dict(provenance))
    return Episode(series=series, context=ctx_dict, controller=ctrl, summary=json_ready(result.summary()),
                   provenance=prov)  # fmt: skip


def record_episode(
    policy: Any,
    context: Context | None = None,
    *,
    env: Any = None,
    seed: int | None = 0,
    **env_kwargs: Any,
) -> Episode:
    """Run one episode of ``policy`` and record every series, the controller's internal signals included.

    Parameters
    ----------
    policy : object
        A reference controller (its ``theta_hat``, ``s``, ``s_dot``, ``v``, ``theta_hat_dot`` are
        recorded after every sample), or any policy :func:`~sosmc_gym.envs.evaluation.evaluate` runs
        (then only the plant and reference series).
    context : Context, optional
        The task (default ``Context()``); not with ``env``. The env does not set a model-based
        policy's initial estimate: build it with ``theta_hat0=context.theta_hat0``.
    env : RTRobotEnv, optional
        An RTRobot environment (possibly wrapped) instead of ``context``; its context is recorded.
    seed : int or None
        Seed of ``env.reset``.
    **env_kwargs
        Simulation options of :class:`~sosmc_gym.RTRobotEnv` (``rigid``, ``rtol``, ...) when ``env`` is None.

    Returns
    -------
    Episode
    """
    from ..envs.env import RTRobotEnv
    from .plotting import rollout_with_internals

    if env is None:
        if context is not None and not isinstance(context, Context):
            raise TypeError(f"context must be a sosmc_gym.sim.context.Context, got {type(context).__name__}")
        env = RTRobotEnv(context=Context() if context is None else context, **env_kwargs)
    elif context is not None or env_kwargs:
        raise TypeError("context/env_kwargs given together with env (the env already has its task): pass one")
    ro = rollout_with_internals(policy, env=env, seed=seed)
    base = env.unwrapped
    ep = episode_from_result(ro.result, base.context, controller=policy, internals=ro.internals)
    ep.summary["rigid"] = bool(base.rigid)  # a simulation option, not a context feature
    return ep


# ---------------------------------------------------------------------------
# encoding
# ---------------------------------------------------------------------------
def check_export_path(path: str | os.PathLike[str], force: bool = False) -> Path:
    """Validate an export file name before anything runs: a known suffix, not a directory, new unless ``force``.

    Raises
    ------
    TypeError
        ``path`` is not a str or path-like.
    SosmcError
        Unknown suffix (the message lists :data:`EXPORT_FORMATS`), an empty name, a directory, an
        existing file without ``force``, or a parent that is not a directory.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"the export file must be a str or os.PathLike, got {type(path).__name__}")
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip() or "\0" in text:
        raise SosmcError(f"the export file name is empty or invalid: {text!r}")
    p = Path(text)
    if p.suffix.lower() not in EXPORT_FORMATS:
        raise SosmcError(
            f"unknown export format {p.suffix or '(no suffix)'!r} of {text!r}: the suffix must be one of "
            f"{list(EXPORT_FORMATS)}"
        )
    if p.is_dir():
        raise SosmcError(f"the export file {text!r} is a directory; give a file name ending in {list(EXPORT_FORMATS)}")
    if p.exists() and not force:
        raise SosmcError(f"the export file {text!r} exists; choose another name or pass --force (force=True)")
    parent = next((d for d in p.parents if d.exists()), None)  # the nearest existing folder (created below it)
    if parent is not None and not parent.is_dir():
        raise SosmcError(f"the export file {text!r} cannot be created: {str(parent)!r} is not a directory")
    if p.suffix.lower() == ".parquet":
        _import_pyarrow()
    return p


def _import_pyarrow() -> Any:
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'pyarrow is not installed: .parquet export needs it, run `pip install "sosmc-gym[parquet]"`'
        ) from exc
    return pyarrow


def _json(obj: Any) -> str:
    return json.dumps(obj, allow_nan=False, sort_keys=False)


def _encode_mat(ep: Episode) -> bytes:
    import scipy.io

    data: dict[str, Any] = dict(ep.series)
    data["k"] = ep.series["k"].astype(np.float64)  # MATLAB's double (exact for any sample index)
    data["columns"] = np.array(list(ep.columns()), dtype=object)
    for key, value in ep.metadata().items():
        data[f"{key}_json"] = _json(value)
    data["export_version"] = float(EXPORT_VERSION)
    buf = io.BytesIO()
    scipy.io.savemat(buf, data, do_compression=True, oned_as="column")
    return buf.getvalue()


def _encode_npz(ep: Episode) -> bytes:
    data: dict[str, Any] = dict(ep.series)
    data["columns"] = np.array(list(ep.columns()))
    for key, value in ep.metadata().items():
        data[f"{key}_json"] = np.array(_json(value))
    data["export_version"] = np.array(EXPORT_VERSION)
    buf = io.BytesIO()
    np.savez_compressed(buf, **data)
    return buf.getvalue()


def _cell(v: Any) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    f = float(v)
    return "NaN" if math.isnan(f) else repr(f)


def _encode_csv(ep: Episode) -> bytes:
    buf = io.StringIO()
    buf.write(f"# export_version: {EXPORT_VERSION}\n")
    for key, value in ep.metadata().items():
        buf.write(f"# {key}: {_json(value)}\n")
    cols = ep.columns()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(cols))
    k = cols["k"]
    names = list(cols)
    for i in range(ep.n_samples):
        w.writerow([str(int(k[i])) if name == "k" else _cell(cols[name][i]) for name in names])
    return buf.getvalue().encode("utf-8")


def _encode_parquet(ep: Episode) -> bytes:
    pa = _import_pyarrow()
    import pyarrow.parquet as pq

    cols = ep.columns()
    arrays = {name: (np.asarray(a, dtype=np.int64) if name == "k" else a) for name, a in cols.items()}
    meta = {key: _json(value) for key, value in ep.metadata().items()}
    meta["export_version"] = str(EXPORT_VERSION)
    table = pa.table(arrays).replace_schema_metadata(meta)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


_ENCODERS = {".mat": _encode_mat, ".npz": _encode_npz, ".csv": _encode_csv, ".parquet": _encode_parquet}


def encode_episode(episode: Episode, suffix: str) -> bytes:
    """The bytes of the file ``suffix`` (one of :data:`EXPORT_FORMATS`) names for ``episode``."""
    fmt = suffix.lower()
    if fmt not in _ENCODERS:
        raise SosmcError(f"unknown export format {suffix!r}: the suffix must be one of {list(EXPORT_FORMATS)}")
    return _ENCODERS[fmt](episode)


def write_new(path: str | os.PathLike[str], data: bytes, force: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically, claiming the name exclusively unless ``force``.

    The bytes go to a temporary file in the same directory (``fsync``\\ ed), which is then hard-linked
    to ``path``: the link fails if ``path`` exists, so an existing file (another run's result) is never
    overwritten and a reader never sees a partial file. ``force`` replaces an existing file atomically
    (:func:`~sosmc_gym.files.atomic_write`). The directory is created if needed.

    Raises
    ------
    SosmcError
        ``path`` exists and not ``force``.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if force:
        return atomic_write(p, data)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=TMP_SUFFIX, dir=p.parent)
    try:
        from ..files import UMASK

        os.chmod(tmp, 0o666 & ~UMASK)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            os.link(tmp, p)
        except FileExistsError:
            raise SosmcError(
                f"the export file {str(p)!r} exists (written by another run?); choose another name or pass "
                "--force (force=True)"
            ) from None
        except OSError:  # a file system without hard links: claim the name (exclusive create), then fill it
            try:
                fd2 = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                raise SosmcError(f"the export file {str(p)!r} exists; choose another name or pass --force") from None
            os.close(fd2)
            os.replace(tmp, p)  # the claimed (empty) name now gets the whole content at once
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    return p


def save_episode(
    episode: Episode | TrackingResult,
    path: str | os.PathLike[str],
    *,
    context: Context | None = None,
    controller: Any = None,
    internals: Mapping[str, np.ndarray] | None = None,
    force: bool = False,
) -> Path:
    """Write one episode's full time series to ``path``, in the format of its suffix (:data:`EXPORT_FORMATS`).

    Parameters
    ----------
    episode : Episode or TrackingResult
        A recorded :class:`Episode` (:func:`record_episode`), or a :class:`TrackingResult` together with
        its ``context`` (and optionally ``controller``, ``internals``: see :func:`episode_from_result`).
    path : str or path-like
        ``.mat``, ``.npz``, ``.csv`` or ``.parquet``; its folder is created if needed.
    context : Context, optional
        Required with a TrackingResult; not with an Episode (it has its context).
    controller : object or dict, optional
        With a TrackingResult: the policy or its settings.
    internals : mapping, optional
        With a TrackingResult: the controller's signals.
    force : bool
        Replace an existing file (atomically); without it an existing file is refused.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    SosmcError
        Unknown suffix, an existing file (without ``force``), a result without its context.
    TypeError
        ``episode`` is neither an Episode nor a TrackingResult.
    """
    p = check_export_path(path, force=force)
    if isinstance(episode, TrackingResult):
        if context is None:
            raise SosmcError("save_episode(TrackingResult, ...) needs context= (the task the episode ran on)")
        episode = episode_from_result(episode, context, controller=controller, internals=internals)
    elif isinstance(episode, Episode):
        if context is not None or controller is not None or internals is not None:
            raise TypeError("context/controller/internals are for a TrackingResult; an Episode already has them")
    else:
        raise TypeError(f"episode must be an Episode or a TrackingResult, got {type(episode).__name__}")
    return write_new(p, encode_episode(episode, p.suffix), force=force)


# ---------------------------------------------------------------------------
# decoding
# ---------------------------------------------------------------------------
def _series_from_columns(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    series: dict[str, np.ndarray] = {}
    for name, (comps, _, _) in SERIES.items():
        if all(c in cols for c in comps):
            arr = np.column_stack([np.asarray(cols[c]) for c in comps])
            series[name] = arr.astype(np.int64) if name == "k" else arr.astype(np.float64)
    return series


def _episode(series: dict[str, np.ndarray], meta: Mapping[str, Any]) -> Episode:
    missing = [s for s in REQUIRED_SERIES if s not in series]
    if missing:
        raise SosmcError(f"not an episode export: the series {missing} are missing")
    return Episode(series=series, context=meta.get("context", {}), controller=meta.get("controller", {}),
                   summary=meta.get("summary", {}), provenance=meta.get("provenance", {}))  # fmt: skip


def load_episode(path: str | os.PathLike[str]) -> Episode:
    """Read a file of :func:`save_episode` back into an :class:`Episode` (any of :data:`EXPORT_FORMATS`).

    Every float reads back bit for bit (CSV floats are written by ``repr``).

    Raises
    ------
    SosmcError
        Unknown suffix, or a file that is not an episode export.
    """
    p = Path(path)
    fmt = p.suffix.lower()
    if fmt not in EXPORT_FORMATS:
        raise SosmcError(f"unknown export format {p.suffix!r} of {str(p)!r}: one of {list(EXPORT_FORMATS)}")
    if fmt == ".mat":
        import scipy.io

        d = scipy.io.loadmat(p, squeeze_me=False, chars_as_strings=True)
        meta = {key: json.loads(str(np.asarray(d[f"{key}_json"]).ravel()[0])) for key in META_KEYS}
        series = {}
        for name in SERIES:
            if name in d:
                a = np.asarray(d[name])
                series[name] = a.astype(np.int64) if name == "k" else a.astype(np.float64)
        return _episode(series, meta)
    if fmt == ".npz":
        with np.load(p, allow_pickle=False) as z:
            meta = {key: json.loads(str(z[f"{key}_json"])) for key in META_KEYS}
            series = {name: z[name] for name in SERIES if name in z.files}
        return _episode(series, meta)
    if fmt == ".csv":
        meta: dict[str, Any] = {}
        with open(p, newline="", encoding="utf-8") as fh:
            lines = fh.read().splitlines()
        i = 0
        while i < len(lines) and lines[i].startswith("# "):
            key, _, value = lines[i][2:].partition(": ")
            meta[key] = json.loads(value)
            i += 1
        rows = list(csv.reader(lines[i:]))
        if not rows:
            raise SosmcError(f"{str(p)!r} has no header line: not an episode export")
        header, body = rows[0], rows[1:]
        cols = {name: np.array([int(r[j]) if name == "k" else float(r[j]) for r in body])
                for j, name in enumerate(header)}  # fmt: skip
        return _episode(_series_from_columns(cols), meta)
    _import_pyarrow()
    import pyarrow.parquet as pq

    table = pq.read_table(p)
    raw = table.schema.metadata or {}
    meta = {k.decode(): json.loads(v.decode()) for k, v in raw.items() if k.decode() in META_KEYS}
    cols = {name: table.column(name).to_numpy() for name in table.column_names}
    return _episode(_series_from_columns(cols), meta)


__all__ = [
    "COLUMNS",
    "EXPORT_FORMATS",
    "EXPORT_VERSION",
    "REQUIRED_SERIES",
    "SERIES",
    "Episode",
    "check_export_path",
    "encode_episode",
    "episode_from_result",
    "json_ready",
    "load_episode",
    "provenance_record",
    "record_episode",
    "save_episode",
    "write_new",
]
