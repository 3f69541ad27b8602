"""Agent metadata: the ``<name>.json`` beside a model (algorithm, task, wrappers), read and checked."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ...envs.wrappers import RESIDUAL_OBSERVATIONS
from ...errors import SosmcError

#: Metadata format version written by ``sosmc_gym.baselines.train``.
METADATA_VERSION = 1


#: The algorithms an agent's metadata may name (``"algo"``): SB3's PPO, SAC, TD3 and sb3-contrib's RecurrentPPO.
ALGOS = ("ppo", "sac", "td3", "recurrent_ppo")


#: Observations a direct agent may act on (``wrappers.observation``): ``"scaled"`` (the default,
#: :class:`~sosmc_gym.envs.wrappers.ScaledObservation`) or ``"raw"`` (the env's own, no wrapper).
OBSERVATION_KINDS = ("scaled", "raw")


#: Keys every agent metadata file must have.
REQUIRED_METADATA_KEYS = ("algo", "wrappers")


def metadata_path(path: str | Path) -> Path:
    """The metadata file beside a model: ``<name>.zip`` -> ``<name>.json``."""
    p = Path(path)
    return p.with_suffix(".json") if p.suffix == ".zip" else p.with_name(p.name + ".json")


def residual_observation(wrappers: dict[str, Any]) -> str | None:
    """The residual observation of a metadata ``"wrappers"`` entry: ``"full"`` (absent) or one of
    :data:`~sosmc_gym.envs.wrappers.RESIDUAL_OBSERVATIONS`; None for a direct agent."""
    if wrappers.get("residual") is None:
        return None
    return str(wrappers.get("observation", "full"))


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
    kinds = OBSERVATION_KINDS if res is None else RESIDUAL_OBSERVATIONS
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
