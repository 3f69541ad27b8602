"""The tuning record: writing it (with its history figure) into a claimed directory, reading it, the shipped ones.

A record (:func:`sosmc_gym.bench.tuning.study.tune`) is one JSON document: ``schema``, ``schema_version``,
``suite_version``, ``controller``, ``label``, ``command``, ``seed``, ``n_trials``, ``top_k``, ``sampler``,
``objective`` (its definition and the draws), ``space`` (one range per parameter), ``exposure``
(``trained_on: [train]``, ``selected_on: [validation]``), ``trials`` (per trial: ``number``, ``params``,
``train`` statistics), ``selection`` (the top trials' ``validation`` statistics and leaderboard score),
``paper`` (the paper's gains on both), ``chosen`` (``number``, ``params``, ``kwargs`` in plain floats,
its statistics), ``versions``, ``git`` and ``wall_time_s``.

:func:`write_record` writes ``tuning.json`` and ``history.png`` (:mod:`~sosmc_gym.bench.tuning.plot`) into a
directory claimed with :func:`sosmc_gym.files.claim_dir` (refused if it holds a result, unless ``force``),
each file atomically. The records of the shipped tuned controllers are package data,
``sosmc_gym/bench/tuning/data/<controller>_tuned.json`` (:func:`shipped_record`).
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from ...errors import SosmcError
from . import space
from .study import RECORD_SCHEMA, RECORD_VERSION

#: Files of a tuning run.
RECORD_FILE = "tuning.json"
HISTORY_FILE = "history.png"

#: Folder of the shipped records.
DATA_DIR = Path(__file__).resolve().parent / "data"

#: Keys of a record that differ between two runs of the same study (wall times, provenance).
VOLATILE_KEYS = ("command", "versions", "git", "wall_time_s")

#: Largest record file read [bytes].
MAX_RECORD_BYTES = 16 * 2**20


def record_json(record: dict[str, Any]) -> str:
    """The record as JSON text (finite numbers only): indented, one line per trial (``trials``)."""
    trials = record.get("trials")
    if not isinstance(trials, list):
        return json.dumps(record, indent=1, allow_nan=False) + "\n"
    marker = "\u0000trials\u0000"
    text = json.dumps({**record, "trials": marker}, indent=1, allow_nan=False)
    rows = ",\n  ".join(json.dumps(t, separators=(",", ":"), allow_nan=False) for t in trials)
    return text.replace(json.dumps(marker), "[\n  " + rows + "\n ]" if trials else "[]", 1) + "\n"


def write_record(record: dict[str, Any], out_dir: str | os.PathLike[str], force: bool = False,
                 figure: bool = True) -> list[Path]:  # fmt: skip
    """Write :data:`RECORD_FILE` (and :data:`HISTORY_FILE` unless ``figure`` is False) into ``out_dir``.

    The figure is drawn before the directory is claimed (a missing matplotlib leaves nothing behind).
    Returns the written paths.
    """
    from ...files import claim_dir

    text = record_json(record)
    png = None
    if figure:
        from .plot import history_png

        png = history_png(record)
    with claim_dir(out_dir, force=force) as claim:
        paths = []
        if png is not None:
            paths.append(claim.write(HISTORY_FILE, png))
        paths.append(claim.write(RECORD_FILE, text))
    return paths


def check_record(record: Any, where: str = "tuning record") -> dict[str, Any]:
    """``record`` if it is a tuning record whose chosen gains are a valid point; :class:`SosmcError` otherwise."""
    if not isinstance(record, dict) or record.get("schema") != RECORD_SCHEMA:
        raise SosmcError(f"{where}: not a {RECORD_SCHEMA!r} document")
    if record.get("schema_version") != RECORD_VERSION:
        raise SosmcError(f"{where}: schema_version {record.get('schema_version')!r}, this version reads "
                         f"{RECORD_VERSION}")  # fmt: skip
    chosen = record.get("chosen")
    if not isinstance(chosen, dict) or not isinstance(chosen.get("params"), dict):
        raise SosmcError(f"{where}: no chosen gains")
    try:
        space.check_point(chosen["params"])
    except SosmcError as exc:
        raise SosmcError(f"{where}: chosen gains: {exc}") from None
    return record


def read_record(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check a tuning record file (``tuning.json``)."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_RECORD_BYTES:
            raise SosmcError(f"tuning record {p}: larger than {MAX_RECORD_BYTES} bytes")
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SosmcError(f"tuning record {p}: cannot read it: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SosmcError(f"tuning record {p}: not JSON: {exc}") from None
    return check_record(data, f"tuning record {p}")


def shipped_path(controller: str) -> Path:
    """The shipped record of ``controller`` (``data/<controller>_tuned.json``)."""
    return DATA_DIR / f"{controller}_tuned.json"


@lru_cache(maxsize=8)
def _shipped(controller: str) -> str:
    return shipped_path(controller).read_text(encoding="utf-8")


def shipped_record(controller: str) -> dict[str, Any]:
    """The shipped tuning record of ``controller`` (``"sosmc"`` or ``"sosmc_modified"``), checked (a fresh copy)."""
    p = shipped_path(controller)
    if not p.is_file():
        raise SosmcError(f"no shipped tuning record for {controller!r} ({p} not found)")
    try:
        data = json.loads(_shipped(controller))
    except json.JSONDecodeError as exc:
        raise SosmcError(f"shipped tuning record {p}: not JSON: {exc}") from None
    rec = check_record(data, f"shipped tuning record {p}")
    if rec.get("controller") != controller:
        raise SosmcError(f"shipped tuning record {p} is for {rec.get('controller')!r}, not {controller!r}")
    return rec


def chosen_kwargs(record: dict[str, Any]) -> dict[str, Any]:
    """The chosen gains of ``record`` as flat controller keyword arguments (plain floats and pairs)."""
    return space.flat_kwargs(check_record(record)["chosen"]["params"])


def comparable(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` without its :data:`VOLATILE_KEYS` (two runs of one study give equal results)."""
    return {k: v for k, v in record.items() if k not in VOLATILE_KEYS}


__all__ = [
    "DATA_DIR",
    "HISTORY_FILE",
    "RECORD_FILE",
    "VOLATILE_KEYS",
    "check_record",
    "chosen_kwargs",
    "comparable",
    "read_record",
    "record_json",
    "shipped_path",
    "shipped_record",
    "write_record",
]
