"""Regenerate tests/data/golden_metrics.json: the benchmark metric of a few reference cells.

Run only when a change to the numerics is intended, and review the diff of the JSON:

    python benchmarks/regenerate_golden.py [--force]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import sosmc_gym as sg

GOLDEN = Path(__file__).resolve().parents[1] / "tests" / "data" / "golden_metrics.json"

#: (id, controller name, controller kwargs, plant kwargs)
CELLS = [
    ("sosmc_g0", "sosmc", {"gamma": 0.0}, {}),
    ("sosmc_g100", "sosmc", {"gamma": 100.0}, {}),
    ("sosmc_modified_g100", "sosmc_modified", {"gamma": 100.0}, {}),
    ("sosmc_g10_alpha0.5", "sosmc", {"gamma": 10.0, "alpha": 0.5}, {}),
    ("sosmc_g100_alpha2", "sosmc", {"gamma": 100.0, "alpha": 2.0}, {}),
    ("sosmc_g0_alpha0.3", "sosmc", {"gamma": 0.0, "alpha": 0.3}, {}),
    ("kelly_g100", "kelly", {"gamma": 100.0}, {}),
    ("pd", "pd", {}, {}),
    ("sosmc_g100_rigid", "sosmc", {"gamma": 100.0}, {"rigid": True}),
    ("sosmc_g100_tau_e_x4", "sosmc", {"gamma": 100.0}, {"tau_e": 0.01}),
]


def compute_cell(name: str, ctrl_kwargs: dict, plant_kwargs: dict) -> dict:
    """The metric of one cell (controller on the nominal circle with the given plant)."""
    plant_kwargs = dict(plant_kwargs)
    tau_e = plant_kwargs.pop("tau_e", None)
    plant = sg.PlantParams(**plant_kwargs)
    if tau_e is not None:
        plant = plant.with_tau_e(tau_e)
    res = sg.evaluate(sg.make_controller(name, **ctrl_kwargs), plant=plant)
    return {"rms_r": res.rms_r, "rms_phi": res.rms_phi, "diverged": res.diverged,
            "divergence_time": res.divergence_time}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--force", action="store_true", help="overwrite an existing golden file")
    args = ap.parse_args()
    if GOLDEN.exists() and not args.force:
        raise SystemExit(f"{GOLDEN} exists; pass --force to overwrite it (and review the diff)")
    data = {
        "version": sg.__version__,
        "cells": {cid: {"controller": n, "controller_kwargs": ck, "plant_kwargs": pk, **compute_cell(n, ck, pk)}
                  for cid, n, ck, pk in CELLS},
    }
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=GOLDEN.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, GOLDEN)
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    main()
