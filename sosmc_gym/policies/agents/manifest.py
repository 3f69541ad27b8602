"""The manifest of the shipped files (``MANIFEST.json``: SHA-256 and size of each) and the shipped agents."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from ...errors import SosmcError
from ...files import atomic_write

#: Folder of the shipped models and the ILC policy: ``sosmc_gym/policies/pretrained/``, package data of the layer
#: that reads them (beside this subpackage, inside the installed package).
PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"


#: File name of the manifest of the shipped files, in :data:`PRETRAINED_DIR`.
MANIFEST_NAME = "MANIFEST.json"


#: Manifest format version.
MANIFEST_VERSION = 1


#: Suffixes of the files the manifest covers (models, their metadata, the ILC policy).
SHIPPED_SUFFIXES = (".zip", ".json", ".npz")


#: How to regenerate the manifest (quoted in messages).
WRITE_MANIFEST_COMMAND = "python -m sosmc_gym.commands.manifest --write-manifest"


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
    """The shipped agents' model files in ``sosmc_gym/policies/pretrained/`` (or ``folder``), sorted by name.

    Only agents whose ``<name>.zip`` and ``<name>.json`` are both listed in the folder's
    ``MANIFEST.json`` and match their SHA-256 are listed; no file is unpickled here. The ones
    left out, and why, are :func:`shipped_agent_problems`.
    """
    return _survey(folder)[0]


def shipped_agent_names(folder: str | Path | None = None) -> list[str]:
    """Names of :func:`list_shipped_agents` (what ``load_agent(name)`` accepts)."""
    return [q.stem for q in list_shipped_agents(folder)]


def is_shipped_name(path: str | Path) -> bool:
    """True if ``path`` is a bare agent name: no path separator, no suffix (``"ppo_residual_sosmc_suite2_turning"``).

    A bare name refers only to a shipped agent; anything else is a path.
    """
    text = os.fspath(path)
    seps = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    return bool(text) and not any(c in text for c in seps) and text not in (".", "..", "~") \
        and Path(text).suffix == ""


def in_shipped_folder(p: Path) -> bool:
    try:
        return p.resolve().parent == PRETRAINED_DIR.resolve()
    except OSError:  # pragma: no cover - an unreadable path
        return False
