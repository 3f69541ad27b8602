"""Nothing of the shipped product depends on the working directory being the checkout (issue 12).

- ``python -m sosmc_gym.baselines.evaluate`` finds the shipped ILC in the package data (not in
  ``./sosmc_gym/policies/pretrained``) and refuses a user-given ``--ilc`` that is not there;
- ``python -m sosmc_gym.baselines.ilc`` writes only where it is told (``--out`` or ``--ship``);
- every dotted ``sosmc_gym.*`` path stored in the shipped metadata, and every entry point of the
  registered ``RTRobot*`` ids, resolves to an object of the installed package.
"""

from __future__ import annotations

import importlib
import json
import re
import subprocess
import sys
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
from sosmc_gym.baselines import evaluate as evaluate_cmd
from sosmc_gym.baselines import ilc as ilc_cmd

import sosmc_gym  # noqa: F401  (registers the ids)
from sosmc_gym.policies.agents import PRETRAINED_DIR, read_manifest, write_manifest

#: A dotted path into the package: ``sosmc_gym.a.b.C`` (inside any string, e.g. a command line).
DOTTED = re.compile(r"\bsosmc_gym(?:\.[A-Za-z_]\w*)+")


def _strings(doc: Any) -> Iterator[str]:
    """Every string of a JSON document, keys included."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield k
            yield from _strings(v)
    elif isinstance(doc, list):
        for v in doc:
            yield from _strings(v)
    elif isinstance(doc, str):
        yield doc


def _resolve(dotted: str) -> Any:
    """The object a dotted path names: the longest importable module prefix, then attributes."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError as exc:
            if exc.name is None or not ".".join(parts[:i]).startswith(exc.name):
                raise  # the module exists but one of its imports is missing: a real failure
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)  # AttributeError: the path names nothing
        return obj
    raise ModuleNotFoundError(dotted)


def _entry_point(ep: Any) -> Any:
    """The object of a gymnasium entry point ``"module:attr"`` (or a callable)."""
    if callable(ep):
        return ep
    module, _, attr = ep.partition(":")
    obj = importlib.import_module(module)
    for a in attr.split("."):
        obj = getattr(obj, a)
    return obj


def _shipped_metadata() -> list[Path]:
    files = sorted(PRETRAINED_DIR.glob("*.json"))
    assert files, f"no shipped metadata in {PRETRAINED_DIR}"
    return files


def test_every_dotted_path_in_the_shipped_metadata_resolves() -> None:
    found = []
    for path in _shipped_metadata():
        for s in _strings(json.loads(path.read_text(encoding="utf-8"))):
            for dotted in DOTTED.findall(s):
                found.append(dotted)
                try:
                    _resolve(dotted)
                except (ImportError, AttributeError) as exc:
                    pytest.fail(f"{path.name}: {dotted!r} does not resolve: {type(exc).__name__}: {exc}")
    assert "sosmc_gym.policies.ilc.ILCPolicy" in found  # the ILC metadata names its class


def test_resolve_refuses_a_path_that_names_nothing() -> None:
    with pytest.raises(AttributeError):
        _resolve("sosmc_gym.ilc.ILCPolicy")  # the module before the layout by role
    with pytest.raises(AttributeError):
        _resolve("sosmc_gym.policies.ilc.NoSuchPolicy")
    assert _resolve("sosmc_gym.policies.ilc.ILCPolicy").__name__ == "ILCPolicy"


def test_every_registered_entry_point_resolves() -> None:
    ids = sorted(i for i in gym.registry if i.startswith("RTRobot"))
    assert {"RTRobot-v0", "RTRobotRigid-v0", "RTRobotResidual-v0"} <= set(ids)
    for env_id in ids:
        spec = gym.registry[env_id]
        assert callable(_entry_point(spec.entry_point)), env_id
        if spec.vector_entry_point is not None:
            assert callable(_entry_point(spec.vector_entry_point)), env_id
    assert gym.registry["RTRobot-v0"].vector_entry_point is not None


def test_evaluate_finds_the_shipped_ilc_outside_the_checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)  # no ./sosmc_gym/policies/pretrained here
    assert evaluate_cmd.main(["--agents", "--scenarios", "nominal", "--json", "out/res.json"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0] == "| scenario | SOSMC gamma=100 | ILC (ilc_sosmc) |"
    rows = json.loads((tmp_path / "out" / "res.json").read_text())
    ilc = rows["nominal"]["ILC (ilc_sosmc)"]
    assert not ilc["diverged"]
    assert ilc["rms_r"] < rows["nominal"]["SOSMC gamma=100"]["rms_r"]
    assert [q.name for q in (tmp_path / "out").iterdir()] == ["res.json"]  # no temporary file left


def test_evaluate_refuses_a_missing_ilc_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        evaluate_cmd.main(["--agents", "--scenarios", "nominal", "--ilc", "missing.npz"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--ilc: no ILC policy file at 'missing.npz'" in err
    assert len(err.strip().splitlines()) == 1


def test_evaluate_no_ilc_leaves_the_column_out(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert evaluate_cmd.main(["--agents", "--scenarios", "nominal", "--no-ilc"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "| scenario | SOSMC gamma=100 |"


def test_ilc_learning_needs_an_explicit_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        ilc_cmd.main([])  # no default output relative to the working directory
    assert exc.value.code == 2
    assert "one of the arguments --out --ship is required" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_train_versions_come_from_the_provenance_helper_without_importing_torch() -> None:
    code = ("import json, sys; from sosmc_gym.baselines.train import versions; "
            "from sosmc_gym.provenance import versions as stack; v = versions(); "
            "print(json.dumps([v, {k: stack()[k] for k in v}, "
            "sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules)]))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    v, expected, imported = json.loads(res.stdout)
    assert set(v) == {"python", "numpy", "torch", "stable_baselines3", "gymnasium", "sosmc_gym"}  # the recorded keys
    assert v == expected
    assert v["torch"] == metadata.version("torch")
    assert v["stable_baselines3"] == metadata.version("stable-baselines3")
    assert imported == []  # the versions are read from package metadata


def test_write_manifest_uses_a_unique_temporary_name(tmp_path: Path) -> None:
    (tmp_path / "a.json").write_text("{}")
    (tmp_path / "MANIFEST.json.tmp").mkdir()  # a fixed temporary name would collide with this
    path = write_manifest(tmp_path)
    assert path == tmp_path / "MANIFEST.json"
    assert list(read_manifest(tmp_path)) == ["a.json"]
    assert sorted(q.name for q in tmp_path.iterdir()) == ["MANIFEST.json", "MANIFEST.json.tmp", "a.json"]
