"""Only shipped (manifest-listed, hash-checked) or user-named model files are ever unpickled (issue 11).

The planted files here are real payloads: unpickling their ``data`` entry creates a marker file
(:func:`test_the_planted_payload_is_live` shows that it does), so "the marker never appears" is
the proof that nothing loaded them. Every test works on a temporary copy of the shipped folder
(``PRETRAINED_DIR`` monkeypatched) or on files of ``tmp_path``; the real folder is only read.
"""

from __future__ import annotations

import base64
import contextlib
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sosmc_gym.bench.leaderboard import policies as lbp
from sosmc_gym.bench.scenarios import get_scenario
from sosmc_gym.commands import manifest as manifest_command
from sosmc_gym.errors import SosmcError
from sosmc_gym.policies import agents
from sosmc_gym.policies.ilc import ILCPolicy

SHIPPED_AGENTS = ["ppo_residual_sosmc_suite2_turning", "ppo_residual_sosmc_suite2_turning_wide",
                  "recurrent_ppo_residual_sosmc_suite2_inv"]
REAL_DIR = agents.PRETRAINED_DIR


class _Touch:
    """Unpickling this creates the file ``path`` (what a malicious pickle could do, harmlessly)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def __reduce__(self):
        return (Path.touch, (self.path,))


def write_evil_zip(path: Path, marker: Path) -> Path:
    """An SB3-looking model zip whose ``data`` pickles a callable that creates ``marker``."""
    blob = base64.b64encode(pickle.dumps(_Touch(marker))).decode()
    data = {"policy_class": {":serialized:": blob}, "observation_space": {":serialized:": blob}}
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("policy.pth", b"not a state dict")
        z.writestr("_stable_baselines3_version", "2.9.2")
    return path


def write_metadata(path: Path, **extra) -> Path:
    path.write_text(json.dumps({"metadata_version": 1, "algo": "ppo", "task": "direct",
                                "wrappers": {"residual": None}, **extra}))
    return path


@pytest.fixture
def shipped_copy(tmp_path, monkeypatch):
    """A copy of sosmc_gym/policies/pretrained/ that the agents module (and the leaderboard) use as shipped folder."""
    d = tmp_path / "pretrained"
    shutil.copytree(REAL_DIR, d)
    monkeypatch.setattr(agents.manifest, "PRETRAINED_DIR", d)  # its home, read by the agents' functions
    monkeypatch.setattr(agents, "PRETRAINED_DIR", d)  # the package's name for it, read by the leaderboard
    monkeypatch.setattr(lbp, "_AGENT_CACHE", {})
    return d


@pytest.fixture
def marker(tmp_path):
    """The file the planted payloads create when they are unpickled."""
    return tmp_path / "PAYLOAD_RAN"


# ---------------------------------------------------------------------------
# the manifest


def test_manifest_matches_the_files_on_disk():
    """MANIFEST.json lists every shipped file with its SHA-256 and size; regenerate it with --write-manifest."""
    assert agents.check_manifest() == [], f"run: {agents.WRITE_MANIFEST_COMMAND}"
    entries = agents.read_manifest()
    expected = {f"{n}.{s}" for n in SHIPPED_AGENTS for s in ("zip", "json")} | {"ilc_sosmc.npz", "ilc_sosmc.json"}
    assert expected <= set(entries)
    for name, entry in entries.items():
        assert entry["sha256"] == agents.file_sha256(REAL_DIR / name)
        assert entry["size"] == (REAL_DIR / name).stat().st_size
    assert agents.build_manifest()["files"] == entries
    assert [p.stem for p in agents.list_shipped_agents()] == SHIPPED_AGENTS
    assert agents.shipped_agent_problems() == []


def test_write_and_check_manifest(tmp_path, capsys):
    d = tmp_path / "shipped"
    shutil.copytree(REAL_DIR, d)
    (d / agents.MANIFEST_NAME).unlink()
    assert agents.list_shipped_agents(d) == []  # no manifest: nothing is shipped
    assert manifest_command.main(["--check-manifest", "--folder", str(d)]) == 1
    assert manifest_command.main(["--write-manifest", "--folder", str(d)]) == 0
    assert json.loads((d / agents.MANIFEST_NAME).read_text())["files"] == agents.read_manifest(REAL_DIR)
    assert manifest_command.main(["--check-manifest", "--folder", str(d)]) == 0
    (d / "new.npz").write_bytes(b"x")
    (d / "ppo_residual_sosmc_suite2_turning.json").write_text("{}")
    problems = agents.check_manifest(d)
    assert any(p.startswith("new.npz: not listed") for p in problems)
    name = "ppo_residual_sosmc_suite2_turning.json"
    assert any(name in p and "differs from the MANIFEST.json entry" in p for p in problems)
    assert manifest_command.main(["--check-manifest", "--folder", str(d)]) == 1
    assert "difference" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{not json", "not valid JSON"),
        ("[]", "not a manifest"),
        ('{"manifest_version": 9, "hash": "sha256", "files": {}}', "manifest_version 9"),
        ('{"manifest_version": 1, "hash": "sha256", "files": {"../x.zip": {"sha256": "' + "0" * 64
         + '", "size": 1}}}', "not a plain file name"),
        ('{"manifest_version": 1, "hash": "sha256", "files": {"x.zip": {"sha256": "abc", "size": 1}}}',
         "needs 'sha256'"),
    ],
)
def test_bad_manifest_is_a_clear_error(shipped_copy, text, match):
    (shipped_copy / agents.MANIFEST_NAME).write_text(text)
    with pytest.raises(SosmcError, match=match):
        agents.list_shipped_agents()
    specs, skipped = lbp.shipped_agent_specs()
    assert specs == []
    assert "listing shipped agents failed" in skipped[0]["reason"]


# ---------------------------------------------------------------------------
# planted and tampered files


def test_the_planted_payload_is_live(tmp_path, marker):
    """Control: SB3 loading the planted zip does run its payload, so the tests below can fail."""
    sb3 = pytest.importorskip("stable_baselines3")
    evil = write_evil_zip(tmp_path / "evil.zip", marker)
    with contextlib.suppress(Exception):  # whatever SB3 makes of the rest of the file, the payload ran first
        sb3.PPO.load(str(evil))
    assert marker.exists()


def test_planted_unlisted_agent_is_never_loaded(shipped_copy, marker):
    pytest.importorskip("stable_baselines3")
    write_evil_zip(shipped_copy / "evil.zip", marker)
    write_metadata(shipped_copy / "evil.json")
    assert [p.stem for p in agents.list_shipped_agents()] == SHIPPED_AGENTS
    (name, why), = agents.shipped_agent_problems()
    assert name == "evil"
    assert "not listed in MANIFEST.json" in why
    specs, skipped = lbp.default_policies()  # the leaderboard's default set, shipped agents included
    labels = [s.label for s in specs]
    assert "RL evil" not in labels
    assert {f"RL {n}" for n in SHIPPED_AGENTS} <= set(labels)
    assert {"label": "RL evil", "reason": why} in skipped
    with pytest.raises(SosmcError, match=r"'evil' refused: .* not listed"):
        agents.load_agent("evil")
    with pytest.raises(SosmcError, match="not listed"):  # a path into the shipped folder is checked too
        agents.load_agent(shipped_copy / "evil.zip")
    assert not marker.exists()


@pytest.mark.parametrize("which", ["ppo_residual_sosmc_suite2_turning.zip", "ppo_residual_sosmc_suite2_turning.json"])
def test_tampered_listed_file_is_refused(shipped_copy, marker, which):
    pytest.importorskip("stable_baselines3")
    if which.endswith(".zip"):
        write_evil_zip(shipped_copy / which, marker)
    else:
        write_metadata(shipped_copy / which)
    assert [p.stem for p in agents.list_shipped_agents()] == SHIPPED_AGENTS[1:]
    (name, why), = agents.shipped_agent_problems()
    assert name == "ppo_residual_sosmc_suite2_turning"
    assert f"{which}: its SHA-256" in why
    assert "refusing to load a modified shipped file" in why
    with pytest.raises(SosmcError, match="refusing to load a modified shipped file"):
        agents.load_agent("ppo_residual_sosmc_suite2_turning")
    specs, skipped = lbp.shipped_agent_specs()
    assert "RL ppo_residual_sosmc_suite2_turning" not in [s.label for s in specs]
    assert {"label": "RL ppo_residual_sosmc_suite2_turning", "reason": why} in skipped
    assert not marker.exists()


def test_every_process_checks_the_manifest_when_it_builds_a_shipped_agent(shipped_copy, marker):
    """A spec names the shipped agent; a worker that builds it after the file changed refuses it."""
    pytest.importorskip("stable_baselines3")
    specs, _ = lbp.shipped_agent_specs()
    spec = next(s for s in specs if s.label == "RL ppo_residual_sosmc_suite2_turning")
    assert spec.target == "ppo_residual_sosmc_suite2_turning"
    write_evil_zip(shipped_copy / "ppo_residual_sosmc_suite2_turning.zip", marker)
    lbp._AGENT_CACHE.clear()  # a fresh worker process
    with pytest.raises(SosmcError, match="refusing to load a modified shipped file"):
        spec.build(get_scenario("nominal"))
    assert not marker.exists()


def test_working_directory_never_shadows_a_shipped_agent(tmp_path, monkeypatch, marker):
    pytest.importorskip("stable_baselines3")
    monkeypatch.chdir(tmp_path)
    write_evil_zip(tmp_path / "ppo_residual_sosmc_suite2_turning.zip", marker)
    write_metadata(tmp_path / "ppo_residual_sosmc_suite2_turning.json")
    agent = agents.load_agent("ppo_residual_sosmc_suite2_turning")
    assert agent.metadata == json.loads((REAL_DIR / "ppo_residual_sosmc_suite2_turning.json").read_text())
    assert not marker.exists()
    # naming the file by a path is trusting it: it is loaded as named (and here it runs the payload)
    with pytest.raises(SosmcError, match=r"ppo_residual_sosmc_suite2_turning\.zip"):
        agents.load_agent("./ppo_residual_sosmc_suite2_turning.zip")
    assert marker.exists()


def test_bare_names_and_paths():
    assert agents.is_shipped_name("ppo_residual_sosmc_suite2_turning")
    assert agents.is_shipped_name(Path("ppo_residual_sosmc_suite2_turning"))
    name = "ppo_residual_sosmc_suite2_turning"
    for text in (f"./{name}", f"{name}.zip", f"dir/{name}", f"/abs/{name}", "~/x", "", ".", ".."):
        assert not agents.is_shipped_name(text), text


def test_unknown_bare_name_says_how_to_load_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SosmcError, match=r"No shipped agent named 'mine'\. Shipped agents: \['ppo_residual_sosmc"):
        agents.load_agent("mine")
    (tmp_path / "mine.zip").write_bytes(b"")
    with pytest.raises(SosmcError, match=r"give its path '\./mine\.zip'"):
        agents.load_agent("mine")


def test_shipped_ilc_goes_through_the_manifest(shipped_copy):
    specs, skipped = lbp.shipped_ilc_specs()
    assert [s.target for s in specs] == ["ilc_sosmc.npz"]
    assert skipped == []
    assert specs[0].build(get_scenario("nominal")).frozen
    z = dict(np.load(shipped_copy / "ilc_sosmc.npz"))
    z["u_ff"] = z["u_ff"] * 2.0
    np.savez(shipped_copy / "ilc_sosmc.npz", **z)
    specs2, skipped = lbp.shipped_ilc_specs()
    assert specs2 == []
    assert "refusing to load a modified shipped file" in skipped[0]["reason"]
    with pytest.raises(SosmcError, match="refusing"):
        specs[0].build(get_scenario("nominal"))


def test_ilc_files_are_read_without_pickle(tmp_path, marker):
    """ILCPolicy.load reads with allow_pickle=False: an object array is refused, its pickle never runs."""
    z = dict(np.load(REAL_DIR / "ilc_sosmc.npz"))
    z["u_ff"] = np.array([_Touch(marker)], dtype=object)
    np.savez(tmp_path / "evil.npz", **z)
    with pytest.raises(ValueError, match="allow_pickle"):
        ILCPolicy.load(str(tmp_path / "evil.npz"))
    assert not marker.exists()


# ---------------------------------------------------------------------------
# bad user files: SosmcError naming the file and the problem


def _user_model(tmp_path: Path, meta_text: str | None, zip_bytes: bytes | None = None) -> Path:
    model = tmp_path / "user.zip"
    real = (REAL_DIR / "ppo_residual_sosmc_suite2_turning.zip").read_bytes()
    model.write_bytes(real if zip_bytes is None else zip_bytes)
    if meta_text is not None:
        (tmp_path / "user.json").write_text(meta_text)
    return model


GOOD_META = (REAL_DIR / "ppo_residual_sosmc_suite2_turning.json").read_text()
DIRECT_META = json.dumps({**json.loads(GOOD_META), "wrappers": {"residual": None}})  # the wrong task for the model


def _zip_of(entries: dict[str, bytes]) -> bytes:
    import io

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in entries.items():
            z.writestr(k, v)
    return buf.getvalue()


def _corrupt_entry() -> bytes:
    """The residual model with one byte of the compressed policy.pth flipped (the CRC catches it)."""
    data = bytearray((REAL_DIR / "ppo_residual_sosmc_suite2_turning.zip").read_bytes())
    with zipfile.ZipFile(REAL_DIR / "ppo_residual_sosmc_suite2_turning.zip") as z:
        info = z.getinfo("policy.pth")
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    data[start + info.compress_size // 2] ^= 0xFF
    return bytes(data)


BAD_FILES = [
    ("list_json", "[1, 2]", None, "user.json: agent metadata must be a JSON object, got a JSON array"),
    ("bad_json", '{"algo": "ppo",', None, r"user.json: not valid JSON \("),
    ("string_json", '"ppo"', None, "must be a JSON object, got a JSON string"),
    ("missing_keys", '{"task": "direct"}', None,
     r"user.json: agent metadata lacks the key\(s\) \['algo', 'wrappers'\]"),
    ("unknown_algo", '{"algo": "dqn", "wrappers": {"residual": null}}', None, "Unknown algorithm 'dqn'"),
    ("bad_wrappers", '{"algo": "ppo", "wrappers": {"residual": {"base": "sosmc"}}}', None, "'wrappers.residual' must"),
    ("wrong_task", DIRECT_META, None, r"spaces .* do not fit a direct agent"),
    ("empty_zip", GOOD_META, b"", r"user.zip: not a zip file \(0 bytes"),
    ("truncated_zip", GOOD_META, (REAL_DIR / "ppo_residual_sosmc_suite2_turning.zip").read_bytes()[:90_000],
     r"user.zip: not a zip file \(90000 bytes; truncated"),
    ("text_file", GOOD_META, b"hello, I am not a model\n" * 10, "user.zip: not a zip file"),
    ("other_zip", GOOD_META, _zip_of({"readme.txt": b"hi"}), r"not a Stable-Baselines3 model: the zip lacks \['data'"),
    ("data_not_json", GOOD_META, _zip_of({"data": b"\x80\x04pickle", "policy.pth": b""}),
     "its 'data' entry is not a JSON object"),
    ("corrupt_entry", GOOD_META, _corrupt_entry(), "user.zip: corrupt zip"),
    ("not_loadable", GOOD_META, _zip_of({"data": b"{}", "policy.pth": b"junk"}),
     "Stable-Baselines3 could not load it as a PPO model"),
]


@pytest.mark.parametrize(("meta", "blob", "match"), [b[1:] for b in BAD_FILES], ids=[b[0] for b in BAD_FILES])
def test_bad_user_files_raise_sosmc_error_naming_file_and_problem(tmp_path, meta, blob, match):
    pytest.importorskip("stable_baselines3")
    model = _user_model(tmp_path, meta, blob)
    with pytest.raises(SosmcError, match=match) as info:
        agents.load_agent(model)
    assert "\n" not in str(info.value)  # one line
    # the leaderboard validates a --policy file up front: the same error, before any episode
    with pytest.raises(SosmcError, match=match):
        lbp.parse_user_policy(str(model))


@pytest.mark.parametrize(("blob", "match"), [
    (b"", "not a zip file"),
    (_zip_of({"readme.txt": b"hi"}), "not a Stable-Baselines3 model"),
    (_zip_of({"data": b"{}", "policy.pth": b"junk"}), "not a Stable-Baselines3 model file any algorithm could load"),
], ids=["empty", "other_zip", "not_loadable"])
def test_bad_bare_sb3_file_fails_in_parse_user_policy(tmp_path, blob, match):
    pytest.importorskip("stable_baselines3")
    model = tmp_path / "bare.zip"
    model.write_bytes(blob)
    with pytest.raises(SosmcError, match=match):
        lbp.parse_user_policy(str(model))


def test_a_good_user_model_is_loaded_once_and_ranked(tmp_path):
    pytest.importorskip("stable_baselines3")
    model = _user_model(tmp_path, GOOD_META)
    lbp._AGENT_CACHE.clear()
    spec = lbp.parse_user_policy(str(model))
    assert (spec.kind, spec.label, spec.target) == ("agent", "RL user", str(model.resolve()))
    assert len(lbp._AGENT_CACHE) == 1  # validated (loaded) up front, reused by the in-process build
    agent = spec.build(get_scenario("alpha_2"))
    assert agent.base_alpha == 2.0
    assert len(lbp._AGENT_CACHE) == 1


def test_leaderboard_command_fails_before_the_run_on_a_bad_policy_file(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from sosmc_gym.cli import main

    model = _user_model(tmp_path, "[1, 2]")
    out = tmp_path / "lb"
    code = main(["leaderboard", "--policy", str(model), "--no-agents", "--no-ilc", "--no-plots", "--no-progress",
                 "-s", "nominal", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert "user.json" in err
    assert "JSON object" in err
    assert not out.exists()
