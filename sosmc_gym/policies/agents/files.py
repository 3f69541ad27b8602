"""Stable-Baselines3 model files: the zip checks (nothing unpickled) and the SB3 / sb3-contrib classes loading them."""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from pathlib import Path
from typing import Any

from ...errors import SosmcError
from .metadata import ALGOS

#: What loading a RecurrentPPO agent says without sb3-contrib.
SB3_CONTRIB_MISSING = "loading a RecurrentPPO agent needs sb3-contrib: pip install 'sb3-contrib>=2.9,<2.10'"


#: SB3 algorithms tried, in order, on a model file without metadata.
SB3_ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG", "DQN")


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


def one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def sb3_class(algo: str) -> Any:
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
                             f"({one_line(exc)})") from exc  # fmt: skip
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
