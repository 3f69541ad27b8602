"""Loading contract of the trained RL agents (Stable-Baselines3 models with JSON metadata).

A shipped agent is a pair of files in ``baselines/pretrained/``: ``<name>.zip`` (the SB3 model)
and ``<name>.json`` (its metadata: algorithm, task, wrappers, hyperparameters, seed, timesteps,
wall time, package versions, git commit, env configuration and the command that produced it).

>>> from sosmc_gym.policies.agents import list_shipped_agents, load_agent   # doctest: +SKIP
>>> agent = load_agent(list_shipped_agents()[0])                    # doctest: +SKIP
>>> sosmc_gym.evaluate(agent).rms_r                                 # doctest: +SKIP

:func:`sosmc_gym.evaluate` calls :meth:`LoadedAgent.wrap_env`, which adds the wrappers the agent
was trained with (the residual wrapper with its base controller, or the observation scaling of
a direct agent). For a scenario with another initial estimate ``alpha`` of the residual base
controller, pass ``load_agent(path, base_alpha=alpha)`` or set ``agent.base_alpha = alpha``
before evaluating; the policy network itself is unchanged.

Stable-Baselines3 and torch are imported lazily inside the functions that need them, so
``import sosmc_gym`` (and this module) work without them.

Which files are unpickled
-------------------------
Loading an SB3 model unpickles Python objects (it can run arbitrary code), so only two kinds of
file are ever loaded:

- **shipped** files: listed in ``baselines/pretrained/MANIFEST.json`` with their SHA-256 and
  size, and whose bytes on disk match that entry (the bytes checked are the bytes loaded).
  :func:`list_shipped_agents` lists only those; a file in the folder that the manifest does
  not list is ignored, a listed file whose hash differs is refused (:func:`shipped_agent_problems`
  says why). ``load_agent("ppo_residual_sosmc_suite2_turning")``, a bare name (no path separator, no suffix), resolves
  only to the shipped agent of that name, never to a file of the working directory; so does
  any path into the shipped folder itself. The shipped ILC (``ilc_sosmc.npz``) is checked the
  same way (:func:`shipped_file`) and read with ``allow_pickle=False``.
- **user-named** files: a path (``./x.zip``, ``runs/a/final.zip``, anything with a separator
  or a suffix) is loaded as named: naming it is trusting it.

The ``vecnormalize.pkl`` saved beside a plain SB3 or RL Zoo model (:func:`vecnormalize_beside`) is neither:
nobody named it, so it is read as data only, by an allow-list unpickler that cannot run code
(:func:`read_vecnormalize`).

The manifest is regenerated (after training into ``baselines/pretrained/``) by
``python -m sosmc_gym.policies.agents --write-manifest``; ``--check-manifest`` compares it
with the files on disk (exit 1 on a difference).

A file that is not what it should be (bad or non-object JSON, missing metadata keys, not a zip,
a truncated zip, a zip that is not an SB3 model, a model whose spaces do not fit its task)
raises :class:`~sosmc_gym.errors.SosmcError` with a one-line message naming the file and the problem.
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import importlib.util
import io
import json
import math
import os
import pickle
import sys
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ..errors import SosmcError
from ..files import atomic_write


def _pretrained_dir() -> Path:
    """``pretrained/`` of the installed :mod:`sosmc_gym.baselines` package (``baselines/`` of the repository)."""
    spec = importlib.util.find_spec("sosmc_gym.baselines")
    if spec is None or not spec.submodule_search_locations:  # pragma: no cover - a broken installation
        raise ImportError("sosmc_gym.baselines is not installed")
    return Path(next(iter(spec.submodule_search_locations))) / "pretrained"


#: Folder of the shipped models: package data of ``sosmc_gym.baselines``.
PRETRAINED_DIR = _pretrained_dir()

#: Metadata format version written by ``sosmc_gym.baselines.train``.
METADATA_VERSION = 1

#: The algorithms an agent's metadata may name (``"algo"``): SB3's PPO, SAC, TD3 and sb3-contrib's RecurrentPPO.
ALGOS = ("ppo", "sac", "td3", "recurrent_ppo")

#: What loading a RecurrentPPO agent says without sb3-contrib.
SB3_CONTRIB_MISSING = "loading a RecurrentPPO agent needs sb3-contrib: pip install 'sb3-contrib>=2.9,<2.10'"

#: Observations a direct agent may act on (``wrappers.observation``): ``"scaled"`` (the default,
#: :class:`~sosmc_gym.envs.wrappers.ScaledObservation`) or ``"raw"`` (the env's own, no wrapper).
OBSERVATION_KINDS = ("scaled", "raw")

#: Observations a residual agent may act on (``wrappers.observation``): ``"full"`` (the default, 26 features)
#: ``"invariant"``, ``"turning"`` or ``"turning_wide"`` (21, no episode clock;
#: :class:`~sosmc_gym.envs.wrappers.ResidualAction`'s
#: ``observation``). The same names as :data:`sosmc_gym.envs.wrappers.RESIDUAL_OBSERVATIONS`
#: (``tests/test_invariant_obs.py``).
RESIDUAL_OBSERVATION_KINDS = ("full", "invariant", "turning", "turning_wide")

#: Keys every agent metadata file must have.
REQUIRED_METADATA_KEYS = ("algo", "wrappers")

#: File name of the manifest of the shipped files, in :data:`PRETRAINED_DIR`.
MANIFEST_NAME = "MANIFEST.json"

#: Manifest format version.
MANIFEST_VERSION = 1

#: Suffixes of the files the manifest covers (models, their metadata, the ILC policy).
SHIPPED_SUFFIXES = (".zip", ".json", ".npz")

#: How to regenerate the manifest (quoted in messages).
WRITE_MANIFEST_COMMAND = "python -m sosmc_gym.policies.agents --write-manifest"


def _sb3_class(algo: str) -> Any:
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ModuleNotFoundError(
            "loading RL agents needs stable-baselines3: pip install torch==2.13.0 && pip install 'sosmc-gym[rl]'",
            name="stable_baselines3",
        ) from exc
    if algo == "recurrent_ppo":
        return _recurrent_ppo_class()
    classes = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}
    if algo not in classes:
        raise SosmcError(f"Unknown algorithm {algo!r} in the metadata. Available: {list(ALGOS)}")
    return classes[algo]


def _recurrent_ppo_class() -> Any:
    try:
        from sb3_contrib import RecurrentPPO
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ModuleNotFoundError(SB3_CONTRIB_MISSING, name="sb3_contrib") from exc
    return RecurrentPPO


def is_recurrent_model(model: Any) -> bool:
    """True if ``model`` is an sb3-contrib ``RecurrentPPO`` (its policy keeps an LSTM state over an episode).

    sb3-contrib is not imported here: a RecurrentPPO model exists only once it has been.
    """
    contrib = sys.modules.get("sb3_contrib")
    return contrib is not None and isinstance(model, contrib.RecurrentPPO)


def wrap_for_task(env: gym.Env, wrappers: dict[str, Any], base_alpha: float | None = None) -> gym.Env:
    """Add the wrappers described by a metadata ``"wrappers"`` entry to an RTRobot env.

    Parameters
    ----------
    env : gym.Env
        An RTRobot environment (possibly wrapped already).
    wrappers : dict
        ``{"residual": {"base": name, "base_kwargs": {...}, "scale": [N, N m]}}`` for a residual
        agent (with ``"observation"`` one of :data:`~sosmc_gym.envs.wrappers.INVARIANT_OBSERVATIONS` beside
        ``"residual"``: the invariant residual observation, :class:`ResidualAction`'s ``observation``; absent:
        ``"full"``; and ``"history": K``:
        the memory of the last K samples appended, :class:`ResidualAction`'s ``history``; absent: 0), or
        ``{"residual": None}`` for a direct agent (then :class:`ScaledObservation`);
        ``{"residual": None, "observation": "raw"}`` for a direct agent on the env's own
        observations (a plain SB3 or RL Zoo model of ``RTRobot-v0``: no wrapper).
    base_alpha : float, optional
        Overrides the base controller's ``alpha`` of a residual agent [1].
    """
    from ..envs.wrappers import ResidualAction, ScaledObservation

    res = wrappers.get("residual")
    raw = res is None and wrappers.get("observation", "scaled") == "raw"
    observation = residual_observation(wrappers)
    e: Any = env
    while isinstance(e, gym.Wrapper):  # already wrapped: leave it (after checking it matches)
        if isinstance(e, (ResidualAction, ScaledObservation)):
            if raw:
                raise SosmcError(f"env is already wrapped with a {type(e).__name__}, but the agent acts on the "
                                 "RTRobot env's own observations")
            if isinstance(e, ResidualAction) != (res is not None):
                want = "a ResidualAction" if res is not None else "a ScaledObservation (direct agent)"
                raise SosmcError(f"env is already wrapped with a {type(e).__name__}, but the agent needs {want}")
            if isinstance(e, ResidualAction) and e.observation_kind != observation:
                raise SosmcError(f"env is already wrapped with a ResidualAction of the {e.observation_kind!r} "
                                 f"observation, but the agent acts on the {observation!r} one")
            if isinstance(e, ResidualAction) and e.history != int(wrappers.get("history", 0)):
                raise SosmcError(f"env is already wrapped with a ResidualAction of history {e.history}, but the "
                                 f"agent acts on history {int(wrappers.get('history', 0))}")
            if base_alpha is not None and isinstance(e, ResidualAction) and e.base_alpha != base_alpha:
                e.set_base_alpha(base_alpha)
            return env
        e = e.env
    if raw:
        return env
    if res is None:
        return ScaledObservation(env)
    kw = dict(res.get("base_kwargs", {}))
    if base_alpha is not None:
        kw["alpha"] = float(base_alpha)
    history = {"history": int(wrappers["history"])} if wrappers.get("history") else {}
    return ResidualAction(env, base=res["base"], scale=tuple(res["scale"]), observation=observation, **history, **kw)


def residual_observation(wrappers: dict[str, Any]) -> str | None:
    """The residual observation of a metadata ``"wrappers"`` entry: ``"full"`` (absent) or one of
    :data:`RESIDUAL_OBSERVATION_KINDS`; None for a direct agent."""
    if wrappers.get("residual") is None:
        return None
    return str(wrappers.get("observation", "full"))


class LoadedAgent:
    """A trained agent with its metadata; a policy for :func:`sosmc_gym.evaluate`.

    Parameters
    ----------
    model : stable_baselines3.common.base_class.BaseAlgorithm
        The SB3 model.
    metadata : dict
        Its metadata (see :mod:`sosmc_gym.policies.agents`).
    name : str
        Display name (the file stem).
    base_alpha : float, optional
        Initial-estimate scale of the residual base controller used by :meth:`wrap_env`
        (default: the training value, usually 1). Ignored by direct agents.
    obs_normalization : ObsNormalization, optional
        VecNormalize statistics applied to every observation before the network sees it (a
        model trained under SB3's ``VecNormalize``, e.g. by the RL Zoo); None: observations as is.

    Attributes
    ----------
    name : str
    metadata : dict
    model : BaseAlgorithm
    base_alpha : float or None
        Settable; None for a direct agent.
    obs_normalization : ObsNormalization or None
    is_recurrent : bool
        True for a RecurrentPPO model (:func:`is_recurrent_model`): see :meth:`predict`.
    """

    def __init__(self, model: Any, metadata: dict[str, Any], name: str = "agent",
                 base_alpha: float | None = None, obs_normalization: ObsNormalization | None = None) -> None:
        self.model = model
        self.metadata = metadata
        self.name = name
        self.obs_normalization = obs_normalization
        self.is_recurrent = is_recurrent_model(model)
        self._lstm_state: Any = None  # a recurrent model's state after the last predict(state=None)
        res = self.wrappers.get("residual")
        if res is None:
            self.base_alpha = None
        else:
            self.base_alpha = float(res.get("base_kwargs", {}).get("alpha", 1.0) if base_alpha is None else base_alpha)

    @property
    def wrappers(self) -> dict[str, Any]:
        """The ``"wrappers"`` entry of the metadata."""
        return dict(self.metadata.get("wrappers", {"residual": None}))

    @property
    def is_residual(self) -> bool:
        """True if a base controller runs in the loop."""
        return self.wrappers.get("residual") is not None

    def wrap_env(self, env: gym.Env) -> gym.Env:
        """``env`` with the wrappers of training (residual with its base controller at ``base_alpha``)."""
        return wrap_for_task(env, self.wrappers, self.base_alpha if self.is_residual else None)

    def predict(
        self,
        obs: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` on the wrapped observation (normalized by :attr:`obs_normalization`, if
        any; one observation or a batch of rows): returns ``(action, state)``.

        A recurrent model (:attr:`is_recurrent`) called with ``state=None`` carries its LSTM state itself,
        one per row of the batch: the state after this call is the next call's, and SB3 resets the rows
        whose ``episode_start`` is True to zeros. So the caller marks each episode's first observation (as
        :func:`sosmc_gym.evaluate` and the batched evaluations do) and keeps the rows in one order. A caller
        that passes ``state`` gets SB3's behaviour (the agent's own state is left as it was). A memoryless
        model ignores ``state`` and ``episode_start``, as in SB3.

        Raises
        ------
        SosmcError
            A recurrent model given ``state=None`` and a batch of another number of rows than its last
            call's while an episode runs (``episode_start`` not True on every row).
        """
        if self.obs_normalization is not None:
            obs = self.obs_normalization(obs)
        if not self.is_recurrent or state is not None:
            return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        n_rows = 1 if np.ndim(obs) <= 1 else int(np.shape(obs)[0])
        start = np.zeros(n_rows, dtype=bool) if episode_start is None else \
            np.asarray(episode_start, dtype=bool).reshape(-1)  # fmt: skip
        if start.size != n_rows:
            raise SosmcError(f"{self.name}: episode_start has {start.size} entries for a batch of {n_rows} rows")
        carried = self._lstm_state
        if carried is not None and carried[0].shape[1] != n_rows:
            if not start.all():
                raise SosmcError(f"{self.name}: a recurrent agent's batch changed from {carried[0].shape[1]} to "
                                 f"{n_rows} rows while an episode runs (episode_start not True on every row): "
                                 "its LSTM state is one per row")  # fmt: skip
            carried = None  # every row starts: SB3 starts from zeros
        action, self._lstm_state = self.model.predict(obs, state=carried, episode_start=start,
                                                      deterministic=deterministic)  # fmt: skip
        return action, self._lstm_state

    def copy_with(self, metadata: dict[str, Any], base_alpha: float | None = None) -> LoadedAgent:
        """A new agent around the same (read-only) model and normalization, with ``metadata`` and ``base_alpha``
        (and, for a recurrent model, a carried LSTM state of its own, :meth:`predict`)."""
        return LoadedAgent(self.model, metadata, name=self.name, base_alpha=base_alpha,
                           obs_normalization=self.obs_normalization)

    def params(self) -> dict[str, Any]:
        """Provenance summary for result tables."""
        m = self.metadata
        return {"agent": self.name, "algo": m.get("algo"), "task": m.get("task"), "seed": m.get("seed"),
                "timesteps": m.get("timesteps"), "base_alpha": self.base_alpha}

    def __repr__(self) -> str:
        return f"LoadedAgent({self.name!r}, algo={self.metadata.get('algo')!r}, task={self.metadata.get('task')!r})"


def metadata_path(path: str | Path) -> Path:
    """The metadata file beside a model: ``<name>.zip`` -> ``<name>.json``."""
    p = Path(path)
    return p.with_suffix(".json") if p.suffix == ".zip" else p.with_name(p.name + ".json")


# ---------------------------------------------------------------------------
# the manifest of the shipped files


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as 64 lowercase hex digits."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def manifest_path(folder: str | Path | None = None) -> Path:
    """``MANIFEST.json`` of ``folder`` (default :data:`PRETRAINED_DIR`)."""
    return (PRETRAINED_DIR if folder is None else Path(folder)) / MANIFEST_NAME


def _shipped_candidates(folder: Path) -> list[Path]:
    """The files of ``folder`` a manifest covers (:data:`SHIPPED_SUFFIXES`, the manifest excepted)."""
    return sorted(q for q in folder.iterdir()
                  if q.is_file() and q.suffix in SHIPPED_SUFFIXES and q.name != MANIFEST_NAME)


def build_manifest(folder: str | Path | None = None) -> dict[str, Any]:
    """The manifest of the files now in ``folder``: name -> SHA-256 and size [bytes].

    Every ``*.zip``, ``*.json`` and ``*.npz`` file of the folder is listed: writing the manifest
    is the act of shipping them, so run it only on a folder whose files you have checked.
    """
    d = PRETRAINED_DIR if folder is None else Path(folder)
    if not d.is_dir():
        raise SosmcError(f"no folder of shipped files at {str(d)!r}")
    files = {}
    for q in _shipped_candidates(d):
        data = q.read_bytes()
        files[q.name] = {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
    return {"manifest_version": MANIFEST_VERSION, "hash": "sha256", "regenerate": WRITE_MANIFEST_COMMAND,
            "files": files}


def write_manifest(folder: str | Path | None = None) -> Path:
    """Write :func:`build_manifest` to ``folder/MANIFEST.json`` (atomically); returns its path."""
    doc = build_manifest(folder)
    return atomic_write(manifest_path(folder), json.dumps(doc, indent=2, sort_keys=True) + "\n")


def _is_hex_digest(value: Any) -> bool:
    return isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)


def read_manifest(folder: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """The entries of ``folder``'s manifest: file name -> ``{"sha256": hex, "size": bytes}``.

    Returns an empty dict if the folder has no manifest (then nothing in it is shipped).

    Raises
    ------
    SosmcError
        If the manifest is not valid JSON or not of the manifest format; the message names the
        file and the problem.
    """
    path = manifest_path(folder)
    if not path.is_file():
        return {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise SosmcError(f"{path}: cannot read the manifest: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise SosmcError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), dict):
        raise SosmcError(f"{path}: not a manifest: expected a JSON object with a 'files' object")
    if doc.get("manifest_version") != MANIFEST_VERSION or doc.get("hash") != "sha256":
        raise SosmcError(f"{path}: manifest_version {doc.get('manifest_version')!r} / hash {doc.get('hash')!r}: "
                         f"this version reads manifest_version {MANIFEST_VERSION} with sha256")
    entries: dict[str, dict[str, Any]] = {}
    for name, entry in doc["files"].items():
        plain = name and Path(name).name == name and name not in (".", "..") and "\\" not in name
        if not plain:
            raise SosmcError(f"{path}: entry {name!r} is not a plain file name")
        if not isinstance(entry, dict) or not _is_hex_digest(entry.get("sha256")) \
                or type(entry.get("size")) is not int or entry["size"] < 0:
            raise SosmcError(f"{path}: entry {name!r} needs 'sha256' (64 lowercase hex digits) and 'size' (bytes)")
        entries[name] = {"sha256": entry["sha256"], "size": entry["size"]}
    return entries


def check_manifest(folder: str | Path | None = None) -> list[str]:
    """Differences between the manifest and the files on disk (empty if they match).

    One line per problem: a listed file that is missing or whose size or SHA-256 differs, and a
    file of the folder that the manifest does not list.
    """
    d = PRETRAINED_DIR if folder is None else Path(folder)
    entries = read_manifest(d)
    if not entries:
        return [f"{manifest_path(d)}: missing or empty (write it with {WRITE_MANIFEST_COMMAND})"]
    problems = [p for name in sorted(entries) if (p := _entry_problem(d, name, entries[name])) is not None]
    problems += [f"{q.name}: not listed in {MANIFEST_NAME}" for q in _shipped_candidates(d) if q.name not in entries]
    return problems


def _entry_problem(folder: Path, name: str, entry: dict[str, Any], data: bytes | None = None) -> str | None:
    """Why the file ``name`` of ``folder`` does not match its manifest ``entry`` (None if it does)."""
    q = folder / name
    if data is None:
        if not q.is_file():
            return f"{q}: listed in {MANIFEST_NAME} but missing"
        data = q.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if len(data) != entry["size"] or digest != entry["sha256"]:
        return (f"{q}: its SHA-256 {digest[:16]}... ({len(data)} bytes) differs from the {MANIFEST_NAME} entry "
                f"{entry['sha256'][:16]}... ({entry['size']} bytes): refusing to load a modified shipped file")
    return None


def read_shipped(name: str, folder: str | Path | None = None) -> bytes:
    """The bytes of the shipped file ``name``, checked against the manifest.

    The bytes returned are the bytes hashed, so nothing can change between check and use.

    Raises
    ------
    SosmcError
        If ``name`` is not listed in the manifest, is missing, or its size or SHA-256 differs.
    """
    d = PRETRAINED_DIR if folder is None else Path(folder)
    entries = read_manifest(d)
    if name not in entries:
        raise SosmcError(f"{d / name} is not listed in {manifest_path(d)}: not a shipped file, not loaded")
    q = d / name
    try:
        data = q.read_bytes()
    except OSError as exc:
        raise SosmcError(f"{q}: listed in {MANIFEST_NAME} but cannot be read: {exc}") from exc
    problem = _entry_problem(d, name, entries[name], data)
    if problem is not None:
        raise SosmcError(problem)
    return data


def shipped_file(name: str, folder: str | Path | None = None) -> Path:
    """The path of the shipped file ``name`` after checking it against the manifest (see :func:`read_shipped`).

    For loaders that need a path and cannot run code (the ILC's ``np.load(allow_pickle=False)``).
    """
    d = PRETRAINED_DIR if folder is None else Path(folder)
    read_shipped(name, d)
    return d / name


def shipped_agent_problems(folder: str | Path | None = None) -> list[tuple[str, str]]:
    """``(name, reason)`` of every agent in ``folder`` that is not loaded, and why.

    An agent is refused if its model or metadata is listed but does not match the manifest, or
    only one of the pair is listed; a ``*.zip`` the manifest does not list is reported as ignored.
    """
    return _survey(folder)[1]


def _survey(folder: str | Path | None) -> tuple[list[Path], list[tuple[str, str]]]:
    d = PRETRAINED_DIR if folder is None else Path(folder)
    if not d.is_dir():
        return [], []
    entries = read_manifest(d)
    ok: list[Path] = []
    problems: list[tuple[str, str]] = []
    for name in sorted(n for n in entries if n.endswith(".zip")):
        stem = name[: -len(".zip")]
        if f"{stem}.json" not in entries:
            problems.append((stem, f"{stem}.json is not listed in {MANIFEST_NAME}: not loaded"))
            continue
        why = [p for n in (name, f"{stem}.json") if (p := _entry_problem(d, n, entries[n])) is not None]
        if why:
            problems.append((stem, why[0]))
        else:
            ok.append(d / name)
    for q in sorted(d.glob("*.zip")):
        if q.name not in entries:
            problems.append((q.stem, f"{q} is not listed in {MANIFEST_NAME}: ignored, not loaded "
                                     f"(ship it with {WRITE_MANIFEST_COMMAND})"))
    return ok, problems


def list_shipped_agents(folder: str | Path | None = None) -> list[Path]:
    """The shipped agents' model files in ``baselines/pretrained/`` (or ``folder``), sorted by name.

    Only agents whose ``<name>.zip`` and ``<name>.json`` are both listed in the folder's
    ``MANIFEST.json`` and match their SHA-256 are listed; no file is unpickled here. The ones
    left out, and why, are :func:`shipped_agent_problems`.
    """
    return _survey(folder)[0]


def shipped_agent_names(folder: str | Path | None = None) -> list[str]:
    """Names of :func:`list_shipped_agents` (what ``load_agent(name)`` accepts)."""
    return [q.stem for q in list_shipped_agents(folder)]


# ---------------------------------------------------------------------------
# loading


def is_shipped_name(path: str | Path) -> bool:
    """True if ``path`` is a bare agent name: no path separator, no suffix (``"ppo_residual_sosmc_suite2_turning"``).

    A bare name refers only to a shipped agent; anything else is a path.
    """
    text = os.fspath(path)
    seps = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    return bool(text) and not any(c in text for c in seps) and text not in (".", "..", "~") \
        and Path(text).suffix == ""


def _in_shipped_folder(p: Path) -> bool:
    try:
        return p.resolve().parent == PRETRAINED_DIR.resolve()
    except OSError:  # pragma: no cover - an unreadable path
        return False


_JSON_TYPES = {list: "array", str: "string", int: "number", float: "number", bool: "boolean", type(None): "null"}


def parse_metadata(text: str, source: str | Path) -> dict[str, Any]:
    """Parse and check an agent's metadata JSON (``source`` names it in messages).

    Raises
    ------
    SosmcError
        Not valid JSON, not a JSON object, a missing key of :data:`REQUIRED_METADATA_KEYS`, an
        unknown ``algo``, or a malformed ``wrappers`` entry.
    """
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SosmcError(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from exc
    if not isinstance(meta, dict):
        kind = _JSON_TYPES.get(type(meta), type(meta).__name__)
        raise SosmcError(f"{source}: agent metadata must be a JSON object, got a JSON {kind}")
    missing = [k for k in REQUIRED_METADATA_KEYS if k not in meta]
    if missing:
        raise SosmcError(f"{source}: agent metadata lacks the key(s) {missing} (sosmc-gym train writes them)")
    version = meta.get("metadata_version", METADATA_VERSION)
    if type(version) is not int or not 1 <= version <= METADATA_VERSION:
        raise SosmcError(f"{source}: metadata_version {version!r}: this version reads 1 to {METADATA_VERSION}")
    if meta["algo"] not in ALGOS:
        raise SosmcError(f"{source}: Unknown algorithm {meta['algo']!r} in the metadata. Available: {list(ALGOS)}")
    wrappers = meta["wrappers"]
    if not isinstance(wrappers, dict) or "residual" not in wrappers:
        raise SosmcError(f"{source}: 'wrappers' must be an object with a 'residual' entry (null for a direct agent)")
    res = wrappers["residual"]
    kinds = OBSERVATION_KINDS if res is None else RESIDUAL_OBSERVATION_KINDS
    if wrappers.get("observation", kinds[0]) not in kinds:
        task = "direct" if res is None else "residual"
        raise SosmcError(f"{source}: 'wrappers.observation' of a {task} agent must be one of {list(kinds)}, "
                         f"got {wrappers.get('observation')!r}")
    if res is not None:
        scale = res.get("scale") if isinstance(res, dict) else None
        good_scale = isinstance(scale, list) and len(scale) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in scale)
        if not isinstance(res, dict) or not isinstance(res.get("base"), str) or not good_scale \
                or not isinstance(res.get("base_kwargs", {}), dict):
            raise SosmcError(f"{source}: 'wrappers.residual' must be null or an object with 'base' (a controller "
                             "name), 'scale' (two positive numbers [N, N m]) and optional 'base_kwargs' (an object)")
    return meta


def read_metadata(path: str | Path) -> dict[str, Any]:
    """Read and check the metadata file ``path`` (see :func:`parse_metadata`)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise SosmcError(f"{p}: not a UTF-8 text file, so not JSON metadata") from exc
    except OSError as exc:
        raise SosmcError(f"{p}: cannot read the metadata: {exc.strerror or exc}") from exc
    return parse_metadata(text, p)


#: Entries every Stable-Baselines3 model zip has.
SB3_ZIP_ENTRIES = ("data", "policy.pth")


def _zip_ends_the_file(data: bytes) -> bool:
    """True if the zip's end-of-central-directory record (22 bytes + comment) ends ``data``.

    A truncated SB3 zip still holds the end record of the torch zip stored inside it
    (``policy.pth``), which :func:`zipfile.is_zipfile` accepts; its record is not at the end.
    """
    pos = data.rfind(b"PK\x05\x06", max(0, len(data) - 22 - 0xFFFF))
    return pos >= 0 and len(data) >= pos + 22 and pos + 22 + int.from_bytes(data[pos + 20:pos + 22], "little") \
        == len(data)


def check_sb3_zip(data: bytes, source: str | Path) -> None:
    """Check that ``data`` (a file's bytes) is a whole Stable-Baselines3 model zip; nothing is unpickled.

    Raises
    ------
    SosmcError
        Not a zip (truncated or another format), a corrupt entry, no ``data`` / ``policy.pth``
        entry, or a ``data`` entry that is not a JSON object.
    """
    buf = io.BytesIO(data)
    if not zipfile.is_zipfile(buf) or not _zip_ends_the_file(data):
        raise SosmcError(f"{source}: not a zip file ({len(data)} bytes; truncated, or another format), "
                         "so not a Stable-Baselines3 model")
    try:
        with zipfile.ZipFile(buf) as z:
            if min((i.header_offset for i in z.infolist()), default=0) != 0:
                # the directory found belongs to a zip stored inside (SB3's policy.pth is one): cut short
                raise SosmcError(f"{source}: not a whole zip file ({len(data)} bytes; truncated or damaged), "
                                 "so not a Stable-Baselines3 model")
            names = z.namelist()
            missing = [n for n in SB3_ZIP_ENTRIES if n not in names]
            if missing:
                raise SosmcError(f"{source}: not a Stable-Baselines3 model: the zip lacks {missing} "
                                 f"(it has {names[:6]}{' ...' if len(names) > 6 else ''})")
            bad = z.testzip()
            if bad is not None:
                raise SosmcError(f"{source}: corrupt zip: the entry {bad!r} fails its CRC check")
            try:
                doc = json.loads(z.read("data").decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError):
                doc = None
            if not isinstance(doc, dict):
                raise SosmcError(f"{source}: not a Stable-Baselines3 model: its 'data' entry is not a JSON object")
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError, NotImplementedError) as exc:
        raise SosmcError(f"{source}: corrupt zip ({type(exc).__name__}: {exc})") from exc


#: The module of sb3-contrib's recurrent policies (a RecurrentPPO zip's ``data`` names it as its policy class's).
RECURRENT_POLICY_MODULE = "sb3_contrib.common.recurrent.policies"


def zip_is_recurrent(data: bytes) -> bool:
    """True if the SB3 model zip ``data`` holds a recurrent (sb3-contrib RecurrentPPO) policy.

    Read from the ``data`` entry's JSON (the policy class's ``__module__``): nothing is unpickled. Call on
    bytes :func:`check_sb3_zip` accepted.
    """
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        doc = json.loads(z.read("data").decode("utf-8"))
    policy = doc.get("policy_class")
    return isinstance(policy, dict) and policy.get("__module__") == RECURRENT_POLICY_MODULE


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _check_spaces(model: Any, metadata: dict[str, Any], source: str | Path) -> None:
    """The model's observation and action shapes must be the ones of its task's wrapped env."""
    from ..envs.wrappers import (
        INVARIANT_OBSERVATIONS,
        N_HISTORY_ENTRIES,
        N_INVARIANT_OBS,
        N_RESIDUAL_OBS,
        SCALED_OBS_NAMES,
    )
    from ..sim.kernel import N_OBS

    residual = metadata["wrappers"]["residual"] is not None
    raw = not residual and metadata["wrappers"].get("observation", "scaled") == "raw"
    if residual:
        invariant = residual_observation(metadata["wrappers"]) in INVARIANT_OBSERVATIONS
        memory = int(metadata["wrappers"].get("history", 0)) * N_HISTORY_ENTRIES
        want_obs = ((N_INVARIANT_OBS if invariant else N_RESIDUAL_OBS) + memory,)
    else:
        want_obs = (N_OBS,) if raw else (len(SCALED_OBS_NAMES),)
    got_obs = tuple(getattr(getattr(model, "observation_space", None), "shape", None) or ())
    got_act = tuple(getattr(getattr(model, "action_space", None), "shape", None) or ())
    if got_obs != want_obs or got_act != (2,):
        task = "residual" if residual else "direct"
        raise SosmcError(f"{source}: the model's spaces (observation {got_obs}, action {got_act}) do not fit a "
                         f"{task} agent of this env (observation {want_obs}, action (2,))")


def _load_model(data: bytes, metadata: dict[str, Any], source: str | Path, device: str) -> Any:
    """Unpickle a checked model zip (``data``: its bytes) as the metadata's algorithm."""
    check_sb3_zip(data, source)
    if zip_is_recurrent(data) != (metadata["algo"] == "recurrent_ppo"):
        what = "a recurrent (RecurrentPPO) policy" if zip_is_recurrent(data) else "a memoryless policy"
        raise SosmcError(f"{source}: the model holds {what}, but its metadata names algo {metadata['algo']!r}")
    cls = _sb3_class(metadata["algo"])
    try:
        model = cls.load(io.BytesIO(data), device=device)
    except Exception as exc:  # SB3 raises many kinds for a file of another algorithm or version
        raise SosmcError(f"{source}: Stable-Baselines3 could not load it as a {metadata['algo'].upper()} model "
                         f"({_one_line(exc)})") from exc
    _check_spaces(model, metadata, source)
    return model


def _load_shipped(name: str, base_alpha: float | None, device: str) -> LoadedAgent:
    if name not in shipped_agent_names():
        why = dict(shipped_agent_problems()).get(name)
        if why is not None:
            raise SosmcError(f"shipped agent {name!r} refused: {why}")
        here = Path(f"{name}.zip")
        hint = f"; to load the file {here} of the working directory, give its path './{here}'" if here.exists() else ""
        raise SosmcError(f"No shipped agent named {name!r}. Shipped agents: {shipped_agent_names()}{hint}")
    meta_name = f"{name}.json"
    metadata = parse_metadata(read_shipped(meta_name).decode("utf-8"), PRETRAINED_DIR / meta_name)
    model = _load_model(read_shipped(f"{name}.zip"), metadata, PRETRAINED_DIR / f"{name}.zip", device)
    return LoadedAgent(model, metadata, name=name, base_alpha=base_alpha)


def load_agent(path: str | Path, base_alpha: float | None = None, device: str = "cpu") -> LoadedAgent:
    """Load a trained agent: a shipped one by name, or a model file you name by its path.

    Parameters
    ----------
    path : str or Path
        A bare name (``"ppo_residual_sosmc_suite2_turning"``: no path separator, no suffix) is a shipped agent of
        :func:`list_shipped_agents`, checked against the manifest; the working directory never
        shadows it. Anything else (``"./ppo_residual_sosmc_suite2_turning.zip"``, ``"runs/a/final.zip"``, ``"m.zip"``)
        is a model file loaded as named, with its ``<name>.json`` metadata beside it (a path
        without ``.zip`` also tries ``<path>.zip``). A path into the shipped folder is checked
        against the manifest like a name.
    base_alpha : float, optional
        Initial-estimate scale of a residual agent's base controller [1] (default: training's).
    device : str
        Torch device (``"cpu"``).

    Returns
    -------
    LoadedAgent

    Raises
    ------
    SosmcError
        No such shipped agent or file; a shipped file that does not match the manifest; missing
        or bad metadata (not JSON, not an object, missing keys); a file that is not a whole SB3
        model zip, or whose spaces do not fit its task. The message names the file.

    .. warning:: Loading a model unpickles it: it can run arbitrary code. Name only files you trust.
    """
    if is_shipped_name(path):
        return _load_shipped(os.fspath(path), base_alpha, device)
    p = Path(path).expanduser()
    if not p.exists() and p.suffix != ".zip" and p.with_name(p.name + ".zip").exists():
        p = p.with_name(p.name + ".zip")
    if _in_shipped_folder(p) and p.suffix in ("", ".zip"):
        return _load_shipped(p.name[: -len(".zip")] if p.suffix == ".zip" else p.name, base_alpha, device)
    if not p.exists():
        hint = f" For a shipped agent give its bare name; Shipped agents: {shipped_agent_names()}"
        raise SosmcError(f"No agent model at {str(path)!r}.{hint}")
    if not p.is_file():
        raise SosmcError(f"{p} is not a file (an agent model is a .zip file)")
    meta_p = metadata_path(p)
    if not meta_p.exists():
        raise SosmcError(f"No metadata beside the model: expected {str(meta_p)!r}")
    metadata = read_metadata(meta_p)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SosmcError(f"{p}: cannot read the model: {exc.strerror or exc}") from exc
    model = _load_model(data, metadata, p, device)
    return LoadedAgent(model, metadata, name=p.stem, base_alpha=base_alpha)


# ---------------------------------------------------------------------------
# plain Stable-Baselines3 and RL Zoo models (no sosmc-gym metadata)


#: File name of SB3's saved ``VecNormalize`` statistics (as the RL Zoo and SB3's docs name it).
VECNORMALIZE_NAME = "vecnormalize.pkl"

#: SB3 algorithms tried, in order, on a model file without metadata.
SB3_ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG", "DQN")


@dataclass(frozen=True)
class ObsNormalization:
    r"""Observation statistics of SB3's ``VecNormalize``, applied as it applies them at test time.

    .. math:: o' = \mathrm{clip}\left((o - \mu) / \sqrt{\sigma^2 + \epsilon}, -c, c\right)

    Parameters
    ----------
    mean, var : tuple of float
        Running mean and variance of each observation feature (the observation's units).
    epsilon : float
        Added to the variance [units squared].
    clip_obs : float
        Bound of the normalized observation [1].
    source : str
        The file the statistics came from (for messages and the leaderboard's provenance).
    """

    mean: tuple[float, ...]
    var: tuple[float, ...]
    epsilon: float = 1e-8
    clip_obs: float = 10.0
    source: str = ""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The normalized observation(s), float32, same shape as ``obs`` (one row or a batch)."""
        o = np.asarray(obs, dtype=np.float64)
        mean, var = np.asarray(self.mean), np.asarray(self.var)
        return np.clip((o - mean) / np.sqrt(var + self.epsilon), -self.clip_obs, self.clip_obs).astype(np.float32)


def vecnormalize_beside(model_path: str | Path) -> Path | None:
    """The ``vecnormalize.pkl`` saved with a model, or None: only two places are looked at.

    The RL Zoo saves ``<log>/<algo>/<env>_N/<env>.zip`` and ``<log>/<algo>/<env>_N/<env>/vecnormalize.pkl``
    (a folder named after the model's stem, beside it); a script may save it directly beside the zip. The
    Zoo's place is tried first. Nothing is read here.
    """
    p = Path(model_path)
    stem = p.name[: -len(".zip")] if p.name.endswith(".zip") else p.name
    for cand in (p.parent / stem / VECNORMALIZE_NAME, p.parent / VECNORMALIZE_NAME):
        if cand.is_file():
            return cand
    return None


class _SavedObject:
    """What a ``vecnormalize.pkl`` holds in place of a class of SB3, Gymnasium or numpy's random module: its saved
    attributes only (built without the class, so none of its code runs)."""

    def __new__(cls, *args: Any, **kwargs: Any) -> _SavedObject:
        return object.__new__(cls)

    def __init__(self, *args: Any, **kwargs: Any) -> None:  # called as a reconstructor: nothing to do
        pass

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2:  # (state, slotstate)
            state, slots = state
            if isinstance(slots, dict):
                self.__dict__.update(slots)
        if isinstance(state, dict):
            self.__dict__.update(state)


def _numpy_pickle_globals() -> dict[tuple[str, str], Any]:
    """The numpy callables a pickled array, dtype or scalar is rebuilt with (data only: they run no saved code)."""
    try:
        from numpy._core import multiarray
    except ImportError:  # numpy < 2
        from numpy.core import multiarray  # type: ignore[no-redef]
    out: dict[tuple[str, str], Any] = {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype}
    for module in ("numpy.core.multiarray", "numpy._core.multiarray"):
        out[(module, "_reconstruct")] = multiarray._reconstruct
        out[(module, "scalar")] = multiarray.scalar
    return out


#: Classes a saved ``VecNormalize`` refers to that are read as :class:`_SavedObject` (their attributes only).
_VECNORMALIZE_CLASSES = {
    ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"),
    ("stable_baselines3.common.running_mean_std", "RunningMeanStd"),
}
#: Modules whose classes a saved ``VecNormalize``'s spaces and random generators refer to, read likewise.
_VECNORMALIZE_DATA_MODULES = ("gymnasium.spaces.", "gym.spaces.", "numpy.random.")  # gym: SB3 < 2.0's files


class _VecNormalizeUnpickler(pickle.Unpickler):
    """An allow-list unpickler for ``vecnormalize.pkl``: it rebuilds numpy arrays, dtypes and scalars, builtin
    containers and numbers, and the attributes of the few classes a saved ``VecNormalize`` holds (SB3's
    ``VecNormalize`` and ``RunningMeanStd``, Gymnasium's spaces, numpy's random generators) without their code;
    any other global (``os.system``, ``builtins.eval``, ...) is refused before anything calls it."""

    def find_class(self, module: str, name: str) -> Any:
        allowed = _numpy_pickle_globals()
        if (module, name) in allowed:
            return allowed[(module, name)]
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if (module, name) in _VECNORMALIZE_CLASSES or module.startswith(_VECNORMALIZE_DATA_MODULES):
            return type(name, (_SavedObject,), {"__module__": module})
        raise pickle.UnpicklingError(f"it refers to {module}.{name}, which a saved VecNormalize never holds: "
                                     "refused, nothing of it was run")


def read_vecnormalize(path: str | Path, n_obs: int) -> ObsNormalization | None:
    """The observation statistics of a saved SB3 ``VecNormalize`` (None if it does not normalize observations).

    Parameters
    ----------
    path : str or Path
        The ``vecnormalize.pkl`` file (``VecNormalize.save`` writes a pickle of the wrapper).
    n_obs : int
        Number of observation features the model takes; the statistics must have as many.

    Raises
    ------
    SosmcError
        The file cannot be read or unpickled, is not a VecNormalize, or its statistics do not have
        ``n_obs`` features; the message names the file.

    Notes
    -----
    The file is found beside a model, not named by the user (:func:`vecnormalize_beside`), so it is read as
    data only, by an allow-list unpickler that cannot run code: numpy arrays and numbers, and the saved
    attributes of ``VecNormalize`` and the classes it holds, rebuilt without those classes; a pickle that
    refers to anything else (a payload's ``os.system``, ``eval``, ...) is refused with :class:`SosmcError`
    before any of it runs.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            obj = _VecNormalizeUnpickler(fh).load()  # data only: it cannot run code (see the notes)
    except Exception as exc:  # unpickling raises many kinds
        raise SosmcError(f"{p}: cannot load the VecNormalize statistics ({_one_line(exc)})") from exc
    rms = getattr(obj, "obs_rms", None)
    if type(obj).__name__ != "VecNormalize" or not hasattr(obj, "norm_obs") or rms is None:
        raise SosmcError(f"{p}: not a saved Stable-Baselines3 VecNormalize (got a {type(obj).__name__})")
    if not obj.norm_obs:
        return None
    mean = np.asarray(getattr(rms, "mean", None), dtype=np.float64).reshape(-1)
    var = np.asarray(getattr(rms, "var", None), dtype=np.float64).reshape(-1)
    if mean.shape != (n_obs,) or var.shape != (n_obs,) or not (np.all(np.isfinite(mean)) and np.all(var >= 0)):
        raise SosmcError(f"{p}: VecNormalize statistics of {mean.size} features (finite mean, var >= 0 needed) "
                         f"for a model of {n_obs} observations")
    return ObsNormalization(tuple(mean.tolist()), tuple(var.tolist()), float(obj.epsilon), float(obj.clip_obs), str(p))


def rtrobot_env_ids() -> list[str]:
    """The registered Gymnasium ids of this package (entry points in :mod:`sosmc_gym`), sorted."""
    out = []
    for env_id, spec in gym.registry.items():
        ep = spec.entry_point
        module = ep.split(":", 1)[0] if isinstance(ep, str) else getattr(ep, "__module__", "")
        if module == "sosmc_gym" or module.startswith("sosmc_gym."):
            out.append(env_id)
    return sorted(out)


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is one of :func:`rtrobot_env_ids`, else :class:`SosmcError` naming it and the known ids."""
    known = rtrobot_env_ids()
    if env_id not in known:
        raise SosmcError(f"unknown env id {env_id!r}: this package registers {known}")
    return env_id


def _controller_name(ctrl: Any) -> str | None:
    from ..controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly

    if isinstance(ctrl, AdaptiveSOSMC):
        return "sosmc_modified" if ctrl.modified else "sosmc"
    if isinstance(ctrl, Kelly):
        return "kelly"
    if isinstance(ctrl, ComputedTorquePD):
        return "pd"
    return None


def env_task(env_id: str) -> tuple[dict[str, Any], tuple[int, ...], tuple[int, ...]]:
    """The task of a registered id: ``(wrappers, observation shape, action shape)``.

    ``wrappers`` is a metadata ``"wrappers"`` entry (:func:`wrap_for_task`): the residual wrapper with its
    base controller (name, ``gamma``, ``alpha``) and scale when the id's env has one, the scaled observation
    of a direct agent, or ``{"residual": None, "observation": "raw"}`` for the env's own observations. The
    env is made (not reset) and closed; the plant and path are the evaluation's, not the id's.
    """
    from ..envs.wrappers import ResidualAction, ScaledObservation

    check_env_id(env_id)
    env = gym.make(env_id, disable_env_checker=True)
    try:
        obs_shape = tuple(env.observation_space.shape or ())
        act_shape = tuple(env.action_space.shape or ())
        e: Any = env
        wrappers: dict[str, Any] = {"residual": None, "observation": "raw"}
        while isinstance(e, gym.Wrapper):
            if isinstance(e, ResidualAction):
                ctrl = e.base_controller
                name = _controller_name(ctrl)
                if name is None:
                    raise SosmcError(f"{env_id}: its base controller {type(ctrl).__name__} has no name in the "
                                     "leaderboard's tasks")
                kw = {"alpha": float(ctrl.alpha)} | ({"gamma": float(ctrl.gamma)} if name != "pd" else {})
                wrappers = {"residual": {"base": name, "base_kwargs": kw, "scale": list(e.scale)}}
                if e.observation_kind != "full":
                    wrappers["observation"] = e.observation_kind
                break
            if isinstance(e, ScaledObservation):
                wrappers = {"residual": None, "observation": "scaled"}
                break
            e = e.env
    finally:
        env.close()
    return wrappers, obs_shape, act_shape


def task_variants(env_id: str) -> list[tuple[dict[str, Any], tuple[int, ...], tuple[int, ...]]]:
    """The tasks a model of ``env_id`` may act in: :func:`env_task`'s, for a direct id with its own
    observations also the scaled observation (:class:`~sosmc_gym.envs.wrappers.ScaledObservation`, what the
    package's direct agents and its RL Zoo files, ``env_wrapper``, train on), and for a residual id on the full
    observation also the invariant one (``observation="invariant"``, 21 features: no other task has that shape)."""
    from ..envs.wrappers import N_INVARIANT_OBS, ScaledObservation

    wrappers, obs, act = env_task(env_id)
    out = [(wrappers, obs, act)]
    if wrappers.get("residual") is not None and residual_observation(wrappers) == "full":
        out.append(({**wrappers, "observation": "invariant"}, (N_INVARIANT_OBS,), act))
    if wrappers == {"residual": None, "observation": "raw"}:
        env = ScaledObservation(gym.make(env_id, disable_env_checker=True))
        try:
            out.append(({"residual": None, "observation": "scaled"}, tuple(env.observation_space.shape or ()),
                        tuple(env.action_space.shape or ())))  # fmt: skip
        finally:
            env.close()
    return out


def _task_text(wrappers: dict[str, Any]) -> str:
    res = wrappers.get("residual")
    if res is None:
        return f"direct ({wrappers.get('observation', 'scaled')} observation)"
    return f"residual on {res['base']} {res.get('base_kwargs', {})} ({residual_observation(wrappers)} observation)"


def infer_task(model: Any, source: str | Path, env_id: str | None = None) -> tuple[str, dict[str, Any]]:
    """The registered id and task (``wrappers``) a plain SB3 model acts in, from its spaces or ``env_id``.

    With ``env_id`` the model's spaces must be that id's. Without it, every id of :func:`rtrobot_env_ids`
    whose spaces are the model's is a candidate; ids of one task (``RTRobot-v0`` and ``RTRobotRigid-v0``:
    the plant is the evaluation's) count once. None or several tasks raise.

    Raises
    ------
    SosmcError
        An unknown ``env_id``; spaces that fit no id or not ``env_id``'s; spaces that fit ids of different
        tasks (give ``--env``). One line naming the file, the shapes and the ids.
    """
    got_obs = tuple(getattr(getattr(model, "observation_space", None), "shape", None) or ())
    got_act = tuple(getattr(getattr(model, "action_space", None), "shape", None) or ())
    if env_id is not None:
        variants = task_variants(env_id)
        for wrappers, obs, act in variants:
            if (obs, act) == (got_obs, got_act):
                return env_id, wrappers
        want = " or ".join(f"observation {obs}, action {act}" for _, obs, act in variants)
        raise SosmcError(f"{source}: the model's spaces (observation {got_obs}, action {got_act}) are not "
                         f"those of {env_id} ({want}): trained on another env?")
    tasks: dict[str, list[str]] = {}
    found: dict[str, dict[str, Any]] = {}
    shapes = []
    for eid in rtrobot_env_ids():
        for wrappers, obs, act in task_variants(eid):
            shapes.append(f"{eid} {obs}")
            if (obs, act) == (got_obs, got_act):
                key = json.dumps(wrappers, sort_keys=True)
                tasks.setdefault(key, []).append(eid)
                found[key] = wrappers
    if not tasks:
        raise SosmcError(f"{source}: the model's spaces (observation {got_obs}, action {got_act}) fit no env of "
                         f"this package (observations: {', '.join(shapes)}; actions (2,))")
    if len(tasks) > 1:
        which = "; ".join(f"{' or '.join(ids)}: {_task_text(found[k])}" for k, ids in tasks.items())
        raise SosmcError(f"{source}: the model's observation {got_obs} fits envs of different tasks ({which}): "
                         "name the one it was trained on with --env ID")
    key, ids = next(iter(tasks.items()))
    return ids[0], found[key]


def load_sb3_file(data: bytes, source: str | Path, device: str = "cpu") -> tuple[Any, str]:
    """Unpickle a checked SB3 model zip (``data``: its bytes), trying :data:`SB3_ALGOS` in turn: ``(model, algo)``.

    A zip of a recurrent policy (:func:`zip_is_recurrent`) is loaded as sb3-contrib's RecurrentPPO
    (``algo`` ``"recurrent_ppo"``; without sb3-contrib, :class:`SosmcError` saying so).

    .. warning:: This unpickles the file: it can run arbitrary code. Load only files you trust.
    """
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:
        raise ModuleNotFoundError(f"loading {source} needs stable-baselines3 (pip install sosmc-gym[rl]): {exc}",
                                  name="stable_baselines3") from exc
    check_sb3_zip(data, source)
    if zip_is_recurrent(data):  # PPO.load would take it too, as a PPO around a recurrent policy
        try:
            cls = _recurrent_ppo_class()
        except ModuleNotFoundError:
            raise SosmcError(f"{source} is a RecurrentPPO model: {SB3_CONTRIB_MISSING}") from None
        try:
            return cls.load(io.BytesIO(data), device=device), "recurrent_ppo"
        except Exception as exc:  # SB3 raises many kinds for a file of another version
            raise SosmcError(f"{source}: sb3-contrib could not load it as a RecurrentPPO model "
                             f"({_one_line(exc)})") from exc  # fmt: skip
    errors = []
    for algo in SB3_ALGOS:
        cls = getattr(sb3, algo, None)
        if cls is None:
            continue
        try:
            return cls.load(io.BytesIO(data), device=device), algo.lower()
        except Exception as exc:  # the wrong algorithm raises various errors
            errors.append(f"{algo}: {type(exc).__name__}")
    raise SosmcError(f"{source} is not a Stable-Baselines3 model file any algorithm could load ({', '.join(errors)})")


def load_sb3_artefact(path: str | Path, env_id: str | None = None, device: str = "cpu",
                      announce: Any = None) -> LoadedAgent:  # fmt: skip
    """A plain SB3 or RL Zoo model file (no sosmc-gym metadata) as a :class:`LoadedAgent` of its task.

    The task (residual or direct, which base controller) comes from the model's spaces or ``env_id``
    (:func:`infer_task`); a ``vecnormalize.pkl`` saved with the model (:func:`vecnormalize_beside`) is
    applied to its observations, and ``announce(text)`` (if given) is told so. The agent's metadata
    records the algorithm, the id (``task``), the wrappers and the statistics' file.

    Raises
    ------
    SosmcError
        Missing or unreadable file, not an SB3 model, spaces that fit no (or more than one) task, an unknown
        ``env_id``, unusable VecNormalize statistics; one line naming the file.

    .. warning:: This unpickles the model: it can run arbitrary code. Name only files you trust. (Its
       ``vecnormalize.pkl`` is read as data only: :func:`read_vecnormalize`.)
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise SosmcError(f"policy model file not found: {p}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SosmcError(f"{p}: cannot read the model: {exc.strerror or exc}") from exc
    check_sb3_zip(data, p)  # before anything is unpickled
    if env_id is not None:
        check_env_id(env_id)
    model, algo = load_sb3_file(data, p, device)
    used_id, wrappers = infer_task(model, p, env_id)
    norm = None
    vn = vecnormalize_beside(p)
    if vn is not None:
        norm = read_vecnormalize(vn, int(np.prod(model.observation_space.shape)))
        if announce is not None:
            announce(f"applying VecNormalize statistics from {vn}" if norm is not None else
                     f"{vn}: VecNormalize without observation normalization, observations used as is")
    metadata = {"metadata_version": METADATA_VERSION, "algo": algo, "task": used_id, "wrappers": wrappers,
                "source": "Stable-Baselines3 model without sosmc-gym metadata",
                "vecnormalize": None if norm is None else norm.source}  # fmt: skip
    return LoadedAgent(model, metadata, name=p.stem, obs_normalization=norm)


# ---------------------------------------------------------------------------
# command line: python -m sosmc_gym.policies.agents --write-manifest | --check-manifest


def main(argv: list[str] | None = None) -> int:
    """Write or check ``MANIFEST.json``; returns the exit status (1: the manifest differs from the files)."""
    p = argparse.ArgumentParser(prog="python -m sosmc_gym.policies.agents",
                                description="Write or check the manifest of the shipped agent and ILC files.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write-manifest", action="store_true",
                   help="list every .zip/.json/.npz file of the folder with its SHA-256 and size (ships them)")
    g.add_argument("--check-manifest", action="store_true", help="compare the manifest with the files on disk")
    g.add_argument("--list", action="store_true", help="print the shipped agents and the refused or ignored files")
    p.add_argument("--folder", type=Path, default=None, help=f"folder of the shipped files (default {PRETRAINED_DIR})")
    args = p.parse_args(argv)
    if args.write_manifest:
        path = write_manifest(args.folder)
        n = len(read_manifest(args.folder))
        print(f"wrote {path} ({n} files)")
        return 0
    if args.check_manifest:
        problems = check_manifest(args.folder)
        for line in problems:
            print(line, file=sys.stderr)
        print(f"{manifest_path(args.folder)}: " + ("matches the files on disk" if not problems else
                                                  f"{len(problems)} difference(s)"))
        return 1 if problems else 0
    for q in list_shipped_agents(args.folder):
        print(f"shipped {q.stem}")
    for name, why in shipped_agent_problems(args.folder):
        print(f"refused {name}: {why}")
    return 0


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess in the tests
    try:
        sys.exit(main())
    except SosmcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
