"""Loading an agent: :class:`LoadedAgent`, :func:`load_agent` (shipped or named) and :func:`load_sb3_artefact`."""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ...errors import SosmcError
from . import manifest
from .files import check_sb3_zip, load_sb3_file, one_line, sb3_class, zip_is_recurrent
from .manifest import (
    in_shipped_folder,
    is_shipped_name,
    read_shipped,
    shipped_agent_names,
    shipped_agent_problems,
)
from .metadata import METADATA_VERSION, metadata_path, parse_metadata, read_metadata
from .tasks import check_env_id, check_spaces, infer_task, wrap_for_task
from .vecnormalize import ObsNormalization, read_vecnormalize, vecnormalize_beside


def is_recurrent_model(model: Any) -> bool:
    """True if ``model`` is an sb3-contrib ``RecurrentPPO`` (its policy keeps an LSTM state over an episode).

    sb3-contrib is not imported here: a RecurrentPPO model exists only once it has been.
    """
    contrib = sys.modules.get("sb3_contrib")
    return contrib is not None and isinstance(model, contrib.RecurrentPPO)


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


def _load_model(data: bytes, metadata: dict[str, Any], source: str | Path, device: str) -> Any:
    """Unpickle a checked model zip (``data``: its bytes) as the metadata's algorithm."""
    check_sb3_zip(data, source)
    if zip_is_recurrent(data) != (metadata["algo"] == "recurrent_ppo"):
        what = "a recurrent (RecurrentPPO) policy" if zip_is_recurrent(data) else "a memoryless policy"
        raise SosmcError(f"{source}: the model holds {what}, but its metadata names algo {metadata['algo']!r}")
    cls = sb3_class(metadata["algo"])
    try:
        model = cls.load(io.BytesIO(data), device=device)
    except Exception as exc:  # SB3 raises many kinds for a file of another algorithm or version
        raise SosmcError(f"{source}: Stable-Baselines3 could not load it as a {metadata['algo'].upper()} model "
                         f"({one_line(exc)})") from exc
    check_spaces(model, metadata, source)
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
    metadata = parse_metadata(read_shipped(meta_name).decode("utf-8"), manifest.PRETRAINED_DIR / meta_name)
    model = _load_model(read_shipped(f"{name}.zip"), metadata, manifest.PRETRAINED_DIR / f"{name}.zip", device)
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
    if in_shipped_folder(p) and p.suffix in ("", ".zip"):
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
