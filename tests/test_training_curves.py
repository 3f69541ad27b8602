"""benchmarks/training_curves.py: the curves it writes are the runs' evaluations, and it never overwrites silently."""

import csv
import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("training_curves", ROOT / "benchmarks" / "training_curves.py")
training_curves = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(training_curves)


def _run(tmp_path: Path, name: str, iqms: list[float]) -> Path:
    """A run folder as ``sosmc-gym train --suite2`` leaves it, as far as the script reads it."""
    d = tmp_path / name
    d.mkdir()
    hist = [{"timesteps": 100 * (k + 1), "validation": {"n_failed": k, "iqm_ratio": v},
             "nominal": {"rms_r": 1e-5 * v, "rms_phi": 2e-5 * v}} for k, v in enumerate(iqms)]  # fmt: skip
    (d / "final.json").write_text(json.dumps({"eval_history": hist}))
    return d


def test_the_csv_holds_every_evaluation_of_every_run(tmp_path):
    a, b = _run(tmp_path, "design_s0", [0.5, 0.2]), _run(tmp_path, "design_s1", [0.4, 0.3, 0.1])
    out = tmp_path / "out" / "curves"
    assert training_curves.main([str(a), str(b), "--out", str(out)]) == 0
    rows = list(csv.DictReader(out.with_suffix(".csv").read_text().splitlines()))
    assert [(r["run"], int(r["timesteps"]), float(r["iqm_ratio"])) for r in rows] == [
        ("design_s0", 100, 0.5), ("design_s0", 200, 0.2), ("design_s1", 100, 0.4), ("design_s1", 200, 0.3),
        ("design_s1", 300, 0.1)]  # fmt: skip
    assert float(rows[-1]["nominal_rms_phi"]) == pytest.approx(2e-6)
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert training_curves.design_of("design_s1") == "design" == training_curves.design_of("design")


def test_existing_outputs_are_refused_unless_forced(tmp_path, capsys):
    a = _run(tmp_path, "x_s0", [0.5])
    out = tmp_path / "curves"
    out.with_suffix(".png").write_bytes(b"keep")
    with pytest.raises(SystemExit) as e:
        training_curves.main([str(a), "--out", str(out)])
    assert e.value.code == 2
    assert "output exists" in capsys.readouterr().err
    assert out.with_suffix(".png").read_bytes() == b"keep"
    assert not out.with_suffix(".csv").exists()
    assert training_curves.main([str(a), "--out", str(out), "--force"]) == 0
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


def test_a_folder_without_final_json_is_named(tmp_path, capsys):
    (tmp_path / "unfinished").mkdir()
    with pytest.raises(SystemExit) as e:
        training_curves.main([str(tmp_path / "unfinished"), "--out", str(tmp_path / "c")])
    assert e.value.code == 2
    assert "unfinished" in capsys.readouterr().err
