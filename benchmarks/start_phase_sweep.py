"""How much does a policy's RMS depend on where the benchmark circle starts? A sweep over the start phase.

``python benchmarks/start_phase_sweep.py [AGENT ...] [--phases N] --out STEM`` runs SOSMC gamma = 100 and each
agent (a shipped agent's name, default: every shipped agent, or a model file of ``sosmc-gym train`` with its
``.json`` beside it) on the nominal task started at ``N`` phases ``k 2 pi / N`` (``path.phase``, env seed 0),
and prints per policy and phase ``rms = hypot(rms_r, rms_phi)`` [um] and ``rho = rms / rms(SOSMC)`` at the same
phase, then the spread of each over the phases (max / min). It writes ``STEM.csv`` (a row per policy and
phase: rms_r, rms_phi, rho), ``STEM.json`` (the same and the summary) and ``STEM.png`` (rms and rho against
the phase); existing files are refused (``--force`` replaces them).

Why: ``tests/test_phase_shift.py`` bounds one point of this curve (a quarter turn, ``benchmarks/phase_shift.py``).
The benchmark circle (centre (0.5, 0) m) started later is a time shift, not a rotation about the robot's axis:
the start transient and the estimate ``theta_hat`` that the first revolution leaves differ, and the metric
window is the second revolution, so even SOSMC's own RMS moves with the start. The sweep separates a policy
that keys on its training start (rho swings where SOSMC's RMS does not) from one that follows the base
controller's own variation (rho about flat).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

from sosmc_gym import AdaptiveSOSMC, Context, evaluate

SOSMC_LABEL = "SOSMC gamma=100"


def _phases(text: str) -> int:
    n = int(text)
    if not 2 <= n <= 64:
        raise argparse.ArgumentTypeError(f"--phases must be an int in [2, 64], got {text!r}")
    return n


def sweep(policy: Any, n: int) -> list[tuple[float, float, float]]:
    """(phase, rms_r, rms_phi) [rad, m, m] at the ``n`` start phases (inf for a diverged episode)."""
    out = []
    for k in range(n):
        phase = 2.0 * math.pi * k / n
        r = evaluate(policy, context=Context().replace(**{"path.phase": phase}), seed=0)
        out.append((phase, math.inf, math.inf) if r.diverged else (phase, r.rms_r, r.rms_phi))
    return out


def summarize(runs: dict[str, list[tuple[float, float, float]]]) -> dict[str, Any]:
    """Per policy and phase rms and rho; per policy the max / min of each over the phases."""
    ref = [math.hypot(r, p) for _, r, p in runs[SOSMC_LABEL]]
    out: dict[str, Any] = {}
    for label, rows in runs.items():
        rms = [math.hypot(r, p) for _, r, p in rows]
        rho = [a / b for a, b in zip(rms, ref, strict=True)]
        out[label] = {
            "phase": [ph for ph, _, _ in rows], "rms_r": [r for _, r, _ in rows],
            "rms_phi": [p for _, _, p in rows], "rms": rms, "rho": rho,
            "rms_spread": max(rms) / min(rms), "rho_spread": max(rho) / min(rho),
        }  # fmt: skip
    return out


def table(summary: dict[str, Any]) -> str:
    first = next(iter(summary.values()))
    heads = [f"{ph / math.pi:.3g} pi" if ph else "0" for ph in first["phase"]]
    lines = ["| policy | " + " | ".join(heads) + " | rms max / min | rho max / min |",
             "|---|" + "---|" * (len(heads) + 2)]  # fmt: skip
    for label, s in summary.items():
        cells = [f"{a * 1e6:.1f} ({b:.2f})" for a, b in zip(s["rms"], s["rho"], strict=True)]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {s['rms_spread']:.2f} | {s['rho_spread']:.2f} |")
    return "\n".join(lines) + "\n"


def plot(summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, s in summary.items():
        x = [ph / math.pi for ph in s["phase"]]
        ax0.plot(x, [v * 1e6 for v in s["rms"]], marker="o", label=label)
        ax1.plot(x, s["rho"], marker="o", label=label)
    ax0.set(xlabel="start phase [pi rad]", ylabel="rms = hypot(rms_r, rms_phi) [um]", yscale="log",
            title="RMS on the benchmark circle")  # fmt: skip
    ax1.set(xlabel="start phase [pi rad]", ylabel="rho = rms / rms(SOSMC)", title="ratio to SOSMC gamma=100")
    for ax in (ax0, ax1):
        ax.grid(True, alpha=0.3)
    ax1.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    from sosmc_gym.files import atomic_write

    atomic_write(path, buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agents", nargs="*", help="shipped agent names or model files (default: every shipped agent)")
    p.add_argument("--phases", type=_phases, default=8, metavar="N", help="start phases k 2 pi / N (default 8)")
    p.add_argument("--out", type=Path, required=True, help="output stem (STEM.csv, .json, .png)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    args = p.parse_args(argv)
    targets = [args.out.with_suffix(s) for s in (".csv", ".json", ".png")]
    taken = [str(t) for t in targets if t.exists()]
    if taken and not args.force:
        p.error(f"output exists (use --force to replace): {', '.join(taken)}")
    from sosmc_gym.files import atomic_write
    from sosmc_gym.policies.agents import load_agent, shipped_agent_names

    runs = {SOSMC_LABEL: sweep(AdaptiveSOSMC(gamma=100), args.phases)}
    names = args.agents or shipped_agent_names()
    for i, name in enumerate(names):
        print(f"[{i + 1}/{len(names)}] {name}", file=sys.stderr, flush=True)
        runs[name] = sweep(load_agent(name), args.phases)
    summary = summarize(runs)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["policy", "phase", "rms_r", "rms_phi", "rho"])
    for label, s in summary.items():
        for ph, r, q, rho in zip(s["phase"], s["rms_r"], s["rms_phi"], s["rho"], strict=True):
            w.writerow([label, ph, r, q, rho])
    atomic_write(targets[0], buf.getvalue())
    command = "python benchmarks/start_phase_sweep.py " + " ".join(argv if argv is not None else sys.argv[1:])
    atomic_write(targets[1], json.dumps({"command": command, "policies": summary}, indent=1))
    plot(summary, targets[2])
    print(table(summary), end="")
    print(f"wrote {', '.join(str(t) for t in targets)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
