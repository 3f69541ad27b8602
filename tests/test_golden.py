"""Golden metrics: the benchmark numbers must not drift silently (regenerate with benchmarks/regenerate_golden.py)."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = json.loads((ROOT / "tests" / "data" / "golden_metrics.json").read_text())
_spec = importlib.util.spec_from_file_location("regenerate_golden", ROOT / "benchmarks" / "regenerate_golden.py")
regen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(regen)


@pytest.mark.parametrize("cell_id", sorted(GOLDEN["cells"]))
def test_golden_cell(cell_id):
    cell = GOLDEN["cells"][cell_id]
    got = regen.compute_cell(cell["controller"], cell["controller_kwargs"], cell["plant_kwargs"])
    assert got["diverged"] == cell["diverged"]
    if cell["diverged"]:
        assert got["rms_r"] is None
        assert got["divergence_time"] == pytest.approx(cell["divergence_time"])
    else:
        assert got["rms_r"] == pytest.approx(cell["rms_r"], rel=1e-6)
        assert got["rms_phi"] == pytest.approx(cell["rms_phi"], rel=1e-6)


def test_golden_covers_the_benchmark_cells():
    assert {"sosmc_g0", "sosmc_g100", "sosmc_modified_g100", "kelly_g100"} <= set(GOLDEN["cells"])
    assert any(c["diverged"] for c in GOLDEN["cells"].values()), "a diverging cell keeps the flag honest"
