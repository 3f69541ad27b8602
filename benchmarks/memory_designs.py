"""Memory designs against the memoryless baseline on suite 2.0 (issue 16): one table, several seeds, 95 % CIs.

``python benchmarks/memory_designs.py --design NAME=RUN[,RUN ...] [--design ...] --out STEM`` loads each run's
best checkpoint (``RUN/best.zip`` and its ``best.json``, as ``sosmc-gym train --suite2`` leaves them: chosen on
validation only), runs it on suite 2.0's validation set, the three test sets and the nominal task (batched,
:func:`sosmc_gym.bench.suite2.batch.run_agent_batch`; a recurrent agent carries its LSTM state per row), and
scores each design over its runs pooled: per draw ``rho = RMS / RMS(SOSMC gamma=100)``, the IQM of rho with a
stratified bootstrap 95 % CI whose strata are (run, set, component) -- rliable's recipe for few runs on many tasks
(:func:`sosmc_gym.bench.suite2.scoring.score`) -- failure counts with Wilson intervals, each run's own validation
and generalization IQM, the nominal RMS, the chattering against SOSMC's and the training wall time (from the
metadata). It writes ``STEM.json`` (everything), ``STEM.csv`` (a row per design and set), ``STEM.md`` (the
table) and ``STEM.png`` (IQM with CIs per set); existing files are refused (``--force`` replaces them).

The runs of docs/rl.md's table (1 M steps each, ``--eval-freq 100000``, seeds 0, 1, 2):

    sosmc-gym train --suite2 --algo ppo --residual sosmc --timesteps 1000000 --seed S --out runs/mlp_sS
    sosmc-gym train --suite2 --algo ppo --residual sosmc --history 10 --timesteps 1000000 --seed S --out runs/h10_sS
    sosmc-gym train --suite2 --algo recurrent_ppo --residual sosmc --timesteps 1000000 --seed S --out runs/lstm_sS

The same script scores docs/rl.md's reward table (``--out benchmarks/reward_designs``; the commands are there):
the invariant memoryless PPO on the table's quadratic reward against the log reward at l = 1 um (``--observation
invariant [--reward log --reward-length-scale 1e-6]``), 3 M steps (and 8 M for the log reward), and the invariant
LSTM on both rewards at 1 M steps, seeds 0, 1, 2.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: The sets every run is evaluated on, in the table's order; the test sets pool into "generalization".
SETS = ("validation", "interpolation", "extrapolation", "unseen_paths")
TEST_SETS = SETS[1:]


def _design(text: str) -> tuple[str, list[Path]]:
    name, sep, runs = text.partition("=")
    if not sep or not name or not runs:
        raise argparse.ArgumentTypeError(f"expected NAME=RUN[,RUN ...], got {text!r}")
    paths = [Path(r) for r in runs.split(",") if r]
    for p in paths:
        if not (p / "best.zip").is_file():
            raise argparse.ArgumentTypeError(f"{p}: no best.zip (a sosmc-gym train run folder)")
    return name, paths


def _chattering_ratio(results: list[dict[str, Any]], reference: list[dict[str, Any]]) -> list[float]:
    """Per draw both succeeded on: the mean over the two joints of chattering / chattering(SOSMC)."""
    out = []
    for r, ref in zip(results, reference, strict=True):
        c, c0 = r.get("chattering"), ref.get("chattering")
        if c is not None and c0 is not None and min(c0) > 0:
            out.append(float(np.mean(np.asarray(c) / np.asarray(c0))))
    return out


def evaluate_runs(designs: list[tuple[str, list[Path]]], progress: bool = True) -> dict[str, Any]:
    """Every run of every design on :data:`SETS` and the nominal task, scored per design (module docstring)."""
    from sosmc_gym.bench import stats
    from sosmc_gym.bench.suite2 import get_set
    from sosmc_gym.bench.suite2.batch import run_agent_batch, run_controller_batch
    from sosmc_gym.bench.suite2.scoring import FAIL_RMS, draw_ratios, is_failure, score
    from sosmc_gym.policies.agents import load_agent

    draws = {name: get_set(name).draws for name in (*SETS, "nominal")}
    ctx = {n: [d.context for d in ds] for n, ds in draws.items()}
    seeds = {n: [d.seed for d in ds] for n, ds in draws.items()}
    ref = {n: run_controller_batch("sosmc", {"gamma": 100.0}, ctx[n], seeds[n]) for n in draws}
    out: dict[str, Any] = {"fail_rms": FAIL_RMS, "sets": list(SETS), "designs": {}}
    for name, runs in designs:
        per_set: dict[str, dict[str, list[Any]]] = {n: {"rho": [], "failed": [], "rms": [], "strata": []} for n in SETS}
        run_rows, chat = [], []
        for i, run in enumerate(runs):
            t0 = time.perf_counter()
            agent = load_agent(run / "best.zip")
            meta = agent.metadata
            row: dict[str, Any] = {"run": str(run), "seed": meta.get("seed"), "algo": meta.get("algo"),
                                   "wrappers": meta.get("wrappers"), "best_timesteps": meta.get("timesteps"),
                                   "best_wall_time_s": meta.get("wall_time_s"),
                                   "training_wall_time_s": meta.get("training_wall_time_s"),
                                   "training_timesteps": meta.get("training_timesteps"),
                                   "command": meta.get("command")}  # fmt: skip
            for n in SETS:
                res = run_agent_batch(agent, ctx[n], seeds[n])
                rho = draw_ratios(res, ref[n])
                failed = [is_failure(r) for r in res]
                per_set[n]["rho"].append(rho)
                per_set[n]["failed"] += failed
                per_set[n]["rms"] += [r.get("rms") for r in res]
                per_set[n]["strata"] += [f"run{i}/{d.component}" for d in draws[n]]
                row[f"{n}_iqm"] = float(stats.iqm(rho))
                row[f"{n}_failed"] = int(sum(failed))
                if n in TEST_SETS:
                    chat += _chattering_ratio(res, ref[n])
            row["generalization_iqm"] = float(stats.iqm(np.concatenate([per_set[n]["rho"][-1] for n in TEST_SETS])))
            nom = run_agent_batch(agent, ctx["nominal"], seeds["nominal"])[0]
            ref_nom = ref["nominal"][0]
            row["nominal_rms_r"], row["nominal_rms_phi"] = nom.get("rms_r"), nom.get("rms_phi")
            if nom.get("rms_r") is not None:
                row["nominal_below_sosmc"] = [1.0 - nom["rms_r"] / ref_nom["rms_r"],
                                              1.0 - nom["rms_phi"] / ref_nom["rms_phi"]]  # fmt: skip
            run_rows.append(row)
            if progress:
                print(f"[{name}] {run}: validation IQM {row['validation_iqm']:.3f}, generalization IQM "
                      f"{row['generalization_iqm']:.3f} ({time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr, flush=True)  # fmt: skip
        scores = {}
        for n in SETS:
            d = per_set[n]
            scores[n] = score(name, np.concatenate(d["rho"]), np.asarray(d["failed"]), d["rms"], d["strata"]).to_dict()
        g = {k: [] for k in ("rho", "failed", "rms", "strata")}
        for n in TEST_SETS:
            d = per_set[n]
            g["rho"].append(np.concatenate(d["rho"]))
            g["failed"] += d["failed"]
            g["rms"] += d["rms"]
            g["strata"] += [f"{n}/{s}" for s in d["strata"]]
        scores["generalization"] = score(name, np.concatenate(g["rho"]), np.asarray(g["failed"]), g["rms"],
                                         g["strata"]).to_dict()  # fmt: skip
        out["designs"][name] = {"runs": run_rows, "scores": scores,
                                "chattering_vs_sosmc_median": float(np.median(chat)) if chat else None}  # fmt: skip
    out["reference_nominal"] = {"rms_r": ref["nominal"][0]["rms_r"], "rms_phi": ref["nominal"][0]["rms_phi"]}
    return out


def _ci(s: dict[str, Any]) -> str:
    return f"{s['iqm_ratio']:.3f} [{s['ci_low']:.3f}, {s['ci_high']:.3f}]"


def table(result: dict[str, Any]) -> str:
    """The markdown table: a row per design (runs pooled), then one per run."""
    cols = ["validation", *TEST_SETS, "generalization"]
    lines = ["| design | runs | " + " | ".join(f"{c} IQM rho [95 % CI]" for c in cols)
             + " | failed (test) | nominal below SOSMC r / phi | chattering / SOSMC | wall time per run [s] |",
             "|---" * (len(cols) + 6) + "|"]  # fmt: skip
    for name, d in result["designs"].items():
        sc, runs = d["scores"], d["runs"]
        below = [r["nominal_below_sosmc"] for r in runs if "nominal_below_sosmc" in r]
        nb = (f"{np.median([b[0] for b in below]):.0%} / {np.median([b[1] for b in below]):.0%}" if below else "-")
        walls = [r["training_wall_time_s"] for r in runs if r.get("training_wall_time_s") is not None]
        wall = f"{np.median(walls):.0f}" if walls else "-"
        ch = d["chattering_vs_sosmc_median"]
        g = sc["generalization"]
        lines.append(f"| {name} | {len(runs)} | " + " | ".join(_ci(sc[c]) for c in cols)
                     + f" | {g['n_failed']}/{g['n_draws']} | {nb} | {'-' if ch is None else f'{ch:.2f}x'} | {wall} |")
    lines += ["", "| design | seed | validation IQM | generalization IQM | failed (test) | best checkpoint [steps] |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for name, d in result["designs"].items():
        for r in d["runs"]:
            nf = sum(r[f"{n}_failed"] for n in TEST_SETS)
            lines.append(f"| {name} | {r['seed']} | {r['validation_iqm']:.3f} | {r['generalization_iqm']:.3f} | {nf} | "
                         f"{r['best_timesteps']} |")
    return "\n".join(lines) + "\n"


#: The plot's default title (``--title``).
TITLE = "suite 2.0: memory designs of residual PPO, runs pooled"


def plot(result: dict[str, Any], path: Path, title: str = TITLE) -> None:
    """IQM of rho with its 95 % CI per set (grouped bars, one colour per design)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = ["validation", *TEST_SETS, "generalization"]
    names = list(result["designs"])
    fig, ax = plt.subplots(figsize=(8.0, 4.2))
    w = 0.8 / max(len(names), 1)
    for k, name in enumerate(names):
        sc = result["designs"][name]["scores"]
        x = np.arange(len(cols)) + (k - (len(names) - 1) / 2) * w
        y = np.array([sc[c]["iqm_ratio"] for c in cols])
        lo = y - np.array([sc[c]["ci_low"] for c in cols])
        hi = np.array([sc[c]["ci_high"] for c in cols]) - y
        ax.bar(x, y, w, yerr=[lo, hi], capsize=3, label=f"{name} ({len(result['designs'][name]['runs'])} seeds)")
    ax.set_xticks(np.arange(len(cols)), cols)
    ax.set_ylabel("IQM of rho (SOSMC gamma=100 = 1), 95 % CI")
    ax.set_title(title)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    from sosmc_gym.files import atomic_write

    atomic_write(path, buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--design", action="append", type=_design, required=True, metavar="NAME=RUN[,RUN ...]")
    p.add_argument("--out", type=Path, required=True, help="output stem (STEM.json, .csv, .md, .png)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.add_argument("--title", default=TITLE, help="the plot's title")
    args = p.parse_args(argv)
    from sosmc_gym.files import atomic_write

    targets = [args.out.with_suffix(s) for s in (".json", ".csv", ".md", ".png")]
    taken = [str(t) for t in targets if t.exists()]
    if taken and not args.force:
        p.error(f"output exists (use --force to replace): {', '.join(taken)}")
    result = evaluate_runs(args.design)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(targets[0], json.dumps(result, indent=1))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["design", "set", "n_draws", "n_failed", "iqm_ratio", "ci_low", "ci_high", "prob_improvement",
                "rms_median"])  # fmt: skip
    for name, d in result["designs"].items():
        for s, sc in d["scores"].items():
            w.writerow([name, s, sc["n_draws"], sc["n_failed"], sc["iqm_ratio"], sc["ci_low"], sc["ci_high"],
                        sc["prob_improvement"], sc["rms_median"]])  # fmt: skip
    atomic_write(targets[1], buf.getvalue())
    md = table(result)
    atomic_write(targets[2], md)
    plot(result, targets[3], args.title)
    print(md)
    print(f"wrote {', '.join(str(t) for t in targets)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
