"""Training curves of ``sosmc-gym train --suite2`` runs: validation IQM of rho against steps, as PNG + CSV.

``python benchmarks/training_curves.py RUN_DIR [RUN_DIR ...] --out docs/images/suite2_training`` reads each run's
``final.json`` (its ``eval_history``: every ``--eval-freq`` evaluation on suite 2.0's validation set) and writes
``OUT.csv`` (run, label, timesteps, n_failed, iqm_ratio, nominal rms_r, rms_phi) and ``OUT.png`` (the IQM of rho
per run against the training steps; a run's label is its folder name, its colour its design's: the name
without a trailing ``_s<seed>``). Existing output files are refused (``--force`` replaces them); both are written
atomically.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import re
import sys
from pathlib import Path


def curves(run_dir: Path) -> list[dict]:
    """The validation evaluations of one run, in order."""
    hist = json.loads((run_dir / "final.json").read_text())["eval_history"]
    rows = []
    for h in hist:
        v, nom = h["validation"], h.get("nominal", {})
        rows.append({"run": run_dir.name, "timesteps": h["timesteps"], "n_failed": v["n_failed"],
                     "iqm_ratio": v["iqm_ratio"], "nominal_rms_r": nom.get("rms_r"),
                     "nominal_rms_phi": nom.get("rms_phi")})  # fmt: skip
    return rows


#: Line styles of a design's seeds, in the order given.
STYLES = ("-", "--", ":", "-.")


def design_of(run_name: str) -> str:
    """A run folder's design: its name without a trailing ``_s<seed>``."""
    return re.sub(r"_s\d+$", "", run_name)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", type=Path, required=True, help="output stem (OUT.csv, OUT.png)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    args = p.parse_args(argv)
    targets = [args.out.with_suffix(s) for s in (".csv", ".png")]
    taken = [str(t) for t in targets if t.exists()]
    if taken and not args.force:
        p.error(f"output exists (use --force to replace): {', '.join(taken)}")
    missing = [str(d) for d in args.runs if not (d / "final.json").is_file()]
    if missing:
        p.error(f"not a finished run (no final.json): {', '.join(missing)}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    all_rows = [r for d in args.runs for r in curves(d)]
    from sosmc_gym.files import atomic_write

    args.out.parent.mkdir(parents=True, exist_ok=True)
    text = io.StringIO()
    w = csv.DictWriter(text, fieldnames=list(all_rows[0]))
    w.writeheader()
    w.writerows(all_rows)
    atomic_write(targets[0], text.getvalue())
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    # one colour per design (the folder name without its "_sN" seed suffix), one line style per seed of it
    designs = list(dict.fromkeys(design_of(d.name) for d in args.runs))
    seen: dict[str, int] = {}
    for d in args.runs:
        rows = [r for r in all_rows if r["run"] == d.name]
        k = seen[design_of(d.name)] = seen.get(design_of(d.name), -1) + 1
        ax.plot([r["timesteps"] / 1e6 for r in rows], [r["iqm_ratio"] for r in rows], STYLES[k % len(STYLES)],
                color=f"C{designs.index(design_of(d.name)) % 10}", label=d.name)  # fmt: skip
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("training steps [millions]")
    ax.set_ylabel("validation IQM of rho (SOSMC gamma=100 = 1)")
    ax.set_title("sosmc-gym train --suite2: residual PPO on suite 2.0's train set")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=120)
    plt.close(fig)
    atomic_write(targets[1], png.getvalue())
    print(f"wrote {targets[0]} and {targets[1]} ({len(all_rows)} evaluations)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
