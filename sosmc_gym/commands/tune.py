"""``sosmc-gym tune``: tune a reference controller's gains on suite 2.0's ``train``, select on ``validation``.

Writes ``tuning.json`` (the record: every trial's gains and objective, the validation scores, the chosen
gains, seed, versions, wall time) and ``history.png`` (the optimisation history) into ``--out``
(:mod:`sosmc_gym.bench.tuning`). Optuna is an optional dependency: ``pip install 'sosmc-gym[tune]'``.
"""

from __future__ import annotations

import argparse

from ..argtypes import SEED, int_range, nonempty_path
from ..errors import SosmcError

EXAMPLES = """\
examples:
  sosmc-gym tune --controller sosmc --trials 1000 --seed 0 --draws 128 --out tune_sosmc   # the shipped record
  sosmc-gym tune --controller sosmc_modified --trials 1000 --seed 0 --draws 128 --out tune_modified
  sosmc-gym tune --controller sosmc --trials 3 --draws 2 --top-k 1 --out smoke --no-figure

The objective (lower is better): J = mean over the train draws of log(rms / rms of SOSMC gamma=100) + 100 per
failed draw (diverged or rms > 1 mm). The top --top-k trials are re-evaluated on the validation set; the best
there is chosen. The test sets are never touched.
"""

#: Tunable controllers.
CONTROLLERS = ("sosmc", "sosmc_modified")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = EXAMPLES
    p.add_argument("--controller", "-c", choices=CONTROLLERS, default="sosmc",
                   help="the law whose gains (K_p, K_d, Omega, Lambda, K_s, Phi per joint, gamma) are tuned")
    p.add_argument("--trials", "-n", type=int_range(1, 100_000), default=100,
                   help="Optuna trials (the first is the paper's gains)")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the TPE sampler and of the train draws")
    p.add_argument("--draws", type=int_range(1, 4096), default=64,
                   help="train draws (sample_train(DRAWS, SEED)) every trial is evaluated on, as one batch")
    p.add_argument("--top-k", type=int_range(1, 1000), default=5,
                   help="trials of lowest train objective re-evaluated on validation")
    p.add_argument("--out", "-o", type=nonempty_path, required=True, metavar="DIR",
                   help="output directory (tuning.json, history.png); must be new or empty")
    p.add_argument("--force", action="store_true", help="overwrite the tuning files of a non-empty DIR")
    p.add_argument("--no-figure", action="store_true", help="skip history.png (no matplotlib needed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def command_line(args: argparse.Namespace) -> list[str]:
    """The equivalent command line of the parsed ``args`` (for the record)."""
    cmd = ["sosmc-gym", "tune", "--controller", args.controller, "--trials", str(args.trials), "--seed",
           str(args.seed), "--draws", str(args.draws), "--top-k", str(args.top_k), "--out", str(args.out)]  # fmt: skip
    return cmd + [f"--{k.replace('_', '-')}" for k in ("force", "no_figure", "no_progress") if getattr(args, k)]


def run(args: argparse.Namespace) -> int:
    """Run the study, write its files, print the chosen gains and their scores; returns 0."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ..bench.tuning.record import write_record
    from ..bench.tuning.study import import_optuna, tune
    from ..files import check_dir_path, holds_anything, is_incomplete

    out = check_dir_path(args.out)
    # fail before the run, not after it (a partial set of a run that died is replaced, as claim_dir does)
    if holds_anything(out) and not is_incomplete(out) and not args.force:
        raise SosmcError(f"the output directory {str(out)!r} is not empty; choose another one or pass --force")
    import_optuna()  # a missing Optuna is reported before the run (exit 3, naming the extra)
    if not args.no_figure:
        from ..bench.tuning.plot import figure_class

        figure_class()
    err = Console(stderr=True)
    columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("best J {task.fields[best]}"), TimeElapsedColumn())  # fmt: skip
    with Progress(*columns, console=err, disable=args.no_progress, transient=True) as bar:
        task = bar.add_task(f"tune {args.controller}", total=None, best="-")

        def progress(done: int, total: int, best: float) -> None:
            bar.update(task, completed=done, total=total, best=f"{best:.4g}")

        record = tune(args.controller, args.trials, seed=args.seed, n_draws=args.draws, top_k=args.top_k,
                      progress=progress, argv=command_line(args))  # fmt: skip
    paths = write_record(record, out, force=args.force, figure=not args.no_figure)
    c, p = record["chosen"], record["paper"]
    kw = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}=({v[0]:.4g}, {v[1]:.4g})"
                   for k, v in c["kwargs"].items())  # fmt: skip
    print(f"{record['label']}: trial {c['number']} of {record['n_trials']}: {kw}")
    for name in ("train", "validation"):
        ch, pa = c[name], p[name]
        print(f"  {name}: J {ch['objective']:.4f} (paper's gains {pa['objective']:.4f}), IQM ratio "
              f"{ch['iqm_ratio']:.3f} ({pa['iqm_ratio']:.3f}), failed {ch['n_failed']}/{ch['n_draws']} "
              f"({pa['n_failed']}/{pa['n_draws']})")  # fmt: skip
    print(f"{record['n_trials']} trials in {record['wall_time_s']['total']:.1f} s; "
          f"wrote {', '.join(str(x) for x in paths)}")  # fmt: skip
    return 0
