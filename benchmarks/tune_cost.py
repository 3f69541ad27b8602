"""The cost of one tuning trial and what the tuned controllers lose: ``python benchmarks/tune_cost.py``.

1. One trial of ``sosmc-gym tune`` is one batched run of a gain set on ``n`` train draws
   (:class:`sosmc_gym.bench.tuning.DrawObjective`); prints its wall time for n = 32, 64, 128 (the median of 5
   runs, after a warm-up), the numbers that budget a study.
2. The shipped tuned controllers on the ``start_phase`` draws of ``unseen_paths`` (where they fail most on the
   leaderboard), with the suite's actuator limit and without it: prints each run's RMS [um] or "diverged".
"""

from __future__ import annotations

import statistics
import time

from sosmc_gym.bench.leaderboard.policies import reference_kwargs, tuned_specs
from sosmc_gym.bench.suite2 import get_set
from sosmc_gym.bench.suite2.batch import run_controller_batch
from sosmc_gym.bench.tuning import DrawObjective, paper_point


def trial_cost() -> None:
    for n in (32, 64, 128):
        obj = DrawObjective.on_train("sosmc", n, 0)
        obj.evaluate(paper_point())  # warm-up
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            obj.evaluate(paper_point())
            times.append(time.perf_counter() - t0)
        print(f"one trial on {n} train draws: {statistics.median(times) * 1e3:.0f} ms (median of 5)")


def _fmt(res: list[dict]) -> str:
    return ", ".join("diverged" if r["diverged"] else f"{r['rms'] * 1e6:.1f}" for r in res)


def start_phase() -> None:
    draws = [d for d in get_set("unseen_paths").draws if d.component == "start_phase"][:6]
    seeds = [d.seed for d in draws]
    limited = [d.context for d in draws]
    free = [c.replace(**{"u_max.r": 1e6, "u_max.phi": 1e6}) for c in limited]
    print("unseen_paths/start_phase, first 6 draws, RMS [um]:")
    print(f"  SOSMC gamma=100 (paper's gains): {_fmt(run_controller_batch('sosmc', {'gamma': 100.0}, limited, seeds))}")
    for spec in tuned_specs()[0]:
        kw = reference_kwargs(spec)
        print(f"  {spec.label}, u_max (250 N, 1000 N m): {_fmt(run_controller_batch(spec.target, kw, limited, seeds))}")
        print(f"  {spec.label}, u_max 1e6: {_fmt(run_controller_batch(spec.target, kw, free, seeds))}")


if __name__ == "__main__":
    trial_cost()
    start_phase()
