"""``sosmc-gym reproduce``: run the paper's experiments (Figs. 2 to 5), evaluate its claims, write a report."""

from __future__ import annotations

import argparse
import shlex
import sys

from rich.console import Console
from rich.table import Table

from ..argtypes import WORKERS, int_range, nonempty_path
from ._options import add_backend_arguments, check_backend, context_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..bench.reproduce import DEFAULT_REVOLUTIONS, GRIDS

    p.add_argument(
        "--out",
        "-o",
        type=nonempty_path,
        required=True,
        metavar="DIR",
        help="output directory (CSV, PNG, claims.json, report.md); must be new or empty",
    )
    p.add_argument("--force", action="store_true", help="overwrite the reproduction's files in a non-empty DIR")
    p.add_argument(
        "--grid",
        default="paper",
        choices=sorted(GRIDS),
        help="sweep values: 'paper' (the default reproduction) or 'quick' (a reduced grid)",
    )
    p.add_argument(
        "--revolutions",
        type=int_range(2, 1000, special={0: "skip"}),
        default=DEFAULT_REVOLUTIONS,
        metavar="N",
        help="horizon of the extended-horizon experiment in revolutions (metric over the last one); "
        "0 skips it. Figs. 2 to 5 always use the paper's 2 revolutions",
    )
    p.add_argument(
        "--workers",
        type=WORKERS,
        default=None,
        help="worker processes, or CPUs of a local Ray runtime (default: the available CPUs)",
    )
    add_backend_arguments(p)  # --backend {local,ray}, --address
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-batch",
        action="store_true",
        help="one scalar RTRobotEnv per grid run instead of batched RTRobotVectorEnv (slower, same results)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures (no matplotlib needed)")
    p.add_argument(
        "--context",
        type=context_file,
        default=None,
        metavar="FILE.json",
        help="base context of every run (a Context.to_json file; default: the paper's task with the actuator "
        "limit off): the experiments vary alpha, gamma, tau_e, tau_m and the law around it",
    )


def run(args: argparse.Namespace) -> int:
    """Run the reproduction, print the claims' verdicts; returns the exit status.

    0 on success; 130 on Ctrl-C and 143 on ``SIGTERM``: the worker processes are killed at
    once, and the output directory keeps its ``.incomplete`` marker if any file was written
    (a rerun replaces that partial set), see :func:`sosmc_gym.bench.reproduce.reproduce`.
    """
    import signal

    from ..bench.backends import Interrupted, handle_signals
    from ..bench.reproduce import reproduce

    check_backend(args)
    command = "sosmc-gym reproduce " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else None
    try:
        with handle_signals():  # SIGTERM unwinds like Ctrl-C: the pool's workers are killed
            rep = reproduce(
                args.out,
                grid=args.grid,
                revolutions=args.revolutions,
                workers=args.workers,
                force=args.force,
                progress=not args.no_progress,
                make_figures=not args.no_figures,
                command=command,
                batched=not args.no_batch,
                backend=args.backend,
                address=args.address,
                context=args.context,
            )
    except Interrupted as exc:
        if exc.signum == signal.SIGINT:
            raise  # the command line's KeyboardInterrupt handling: "interrupted", status 130
        print(f"sosmc-gym reproduce: terminated by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    console = Console()
    table = Table(title="Claims of the paper, evaluated from the data (details in report.md)")
    table.add_column("claim")
    table.add_column("verdict")
    table.add_column("numbers", overflow="fold")
    colors = {"holds": "green", "partly holds": "yellow", "does not hold": "red"}
    for c in rep.claims:
        key = f"({c.key})" if len(c.key) == 1 else c.key
        table.add_row(key, f"[{colors.get(c.verdict, 'white')}]{c.verdict}[/]", c.summary)
    console.print(table)
    m = rep.meta
    console.print(
        f"{rep.n_runs} runs ({m['n_grid_runs']} grid, {m['n_bisection_runs']} bisection) on {m['workers']} "
        f"workers in [bold]{rep.wall_time:.1f} s[/bold] (load average {m['load_before']:.2f} -> "
        f"{m['load_after']:.2f}); results in {rep.out_dir}/ (report.md)"
    )
    return 0
