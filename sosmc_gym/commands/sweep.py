"""``sosmc-gym sweep``: multi-seed x algorithm x configuration RL training, locally or on Ray Tune.

Example (a residual-PPO sweep over two learning rates, three seeds, in a process pool on this machine;
``--backend ray`` runs it on Ray Tune, the ``ray`` extra)::

    sosmc-gym sweep --algo ppo --residual sosmc --seeds 0 1 2 --timesteps 200000 \\
        --grid learning_rate=1e-4,3e-4 --out runs/sweeps/lr

``--context FILE.json`` gives the task every trial trains on (and is evaluated on, besides the suite);
a ``--grid`` key naming a context feature varies it around that base (``--grid delay=0,1``,
``--grid friction_r.F_v=0,20``, ``--grid alpha=0.5,1``).

Every trial is evaluated on the leaderboard suite; ``<out>/summary.md`` holds, per
configuration, the mean with its 95 % bootstrap confidence interval over the seeds and the
IQM, ``<out>/plots/`` one plot per metric. See ``docs/ray.md`` ("Ray and sweeps").
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from ..argtypes import SEED, WORKERS, checked, float_range, int_range, nonempty_path, nonempty_str
from ..baselines.hyperparams import N_ENVS, TIMESTEPS, check_grid_axis, check_override
from ..errors import SosmcError
from ._options import context_file

if TYPE_CHECKING:
    from ..bench.sweep.spec import SweepSpec


def grid_axis(text: str) -> str:
    """An argparse ``type=``: ``KEY=V1,V2,...``, a context-feature axis or a hyperparameter axis.

    A key naming a context feature (:func:`~sosmc_gym.bench.sweep.spec.is_context_axis`) has each value
    checked on the default context (``Context.replace``: an unknown name lists the valid ones; the base
    context is applied when the spec is built); any other key is a hyperparameter
    (:func:`~sosmc_gym.baselines.hyperparams.check_grid_axis`).
    """
    from ..bench.sweep.spec import check_context_features, is_context_axis, parse_grid_axis
    from ..sim.context import Context

    key = text.partition("=")[0].strip()
    try:
        parse_grid_axis(text)  # the form: a key and values, none empty (``lr=1e-4,`` is refused, not shortened)
        if not is_context_axis(key):
            try:
                return check_grid_axis(text)
            except SosmcError as exc:
                if "unknown hyperparameter" not in str(exc):
                    raise
                raise SosmcError(f"{exc}; or a context feature (e.g. 'delay', 'friction_r.F_v', "
                                 "'motor_phi.tau_e', 'alpha': sosmc_gym.sim.context.feature_names())") from None
        key, values = parse_grid_axis(text)
        for v in values:
            check_context_features(Context(), {key: v}, f"grid axis {key!r}")
    except (ValueError, TypeError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


grid_axis.__name__ = "KEY=V1,V2"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..bench.sweep.run import SCHEDULERS
    from ..bench.sweep.spec import ALGOS, RESIDUALS

    p.add_argument("--algo", nargs="+", choices=ALGOS, default=["ppo"], help="algorithms to train")
    p.add_argument("--residual", nargs="+", choices=RESIDUALS, default=["sosmc"],
                   help="base controllers in the loop ('none': a direct agent)")
    p.add_argument("--seeds", nargs="+", type=SEED, default=[0, 1, 2], metavar="SEED",
                   help="seeds of every configuration")
    p.add_argument("--timesteps", type=TIMESTEPS, default=100_000, help="training environment steps per trial")
    p.add_argument("--chunks", type=int_range(1, 1000), default=4,
                   help="evaluations + checkpoints per trial (training is split into this many chunks)")
    p.add_argument("--grid", action="append", type=grid_axis, default=[], metavar="KEY=V1,V2",
                   help="hyperparameter or context-feature axis (repeatable; JSON values), e.g. "
                   "--grid learning_rate=1e-4,3e-4 or --grid delay=0,1")
    p.add_argument("--context", type=context_file, default=None, metavar="FILE.json",
                   help="base context of every trial (a Context.to_json file): its training task, also "
                   "evaluated besides the suite; context axes of --grid vary it")
    p.add_argument("--set", action="append", type=checked(check_override, "KEY=VALUE"), default=[],
                   metavar="KEY=VALUE",
                   help="hyperparameter of every trial (repeatable; JSON value), e.g. --set n_epochs=5")
    p.add_argument("--n-envs", type=N_ENVS, default=None, help="training envs per trial (default: the table's)")
    p.add_argument("--randomize", action="store_true", help="domain randomization during training")
    p.add_argument("--scenarios", type=nonempty_str, default=None,
                   help="comma-separated leaderboard scenarios to evaluate on (default: the whole suite)")
    p.add_argument("--out", type=nonempty_path, default=Path("runs/sweeps/sweep"), help="sweep folder")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="a process pool on this machine, or Ray Tune (the 'ray' extra: pip install 'sosmc-gym[ray]')")
    p.add_argument("--address", type=nonempty_str, default=None,
                   help="Ray cluster to join ('auto', 'host:6379', 'ray://host:10001'); default: a local runtime")
    p.add_argument("--num-cpus", type=WORKERS, default=None,
                   help="CPUs of the local Ray runtime, or local worker processes (default: all cores)")
    p.add_argument("--cpus-per-trial", type=float_range(0.0, 1024.0, lo_open=True), default=1.0,
                   help="CPUs a Ray trial reserves")
    p.add_argument("--max-concurrent", type=int_range(1, 4096), default=None,
                   help="Ray: trials running at once (default: all fit)")
    p.add_argument("--max-failures", type=int_range(0, 100), default=2,
                   help="retries of a failed trial, from its last checkpoint")
    p.add_argument("--scheduler", choices=SCHEDULERS, default="fifo",
                   help="Ray: 'asha' stops poor configurations early (for hyperparameter search, not seed statistics)")
    p.add_argument("--storage", type=nonempty_str, default=None,
                   help="Ray: where Tune persists checkpoints and results (default <out>/tune; shared on a cluster)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted sweep in --out")
    p.add_argument("--no-plots", action="store_true", help="do not write the plots")
    p.add_argument("--verbose", type=int_range(0, 2), default=1, help="Ray Tune's verbosity")


def build_spec(args: argparse.Namespace) -> SweepSpec:
    """The :class:`~sosmc_gym.bench.sweep.spec.SweepSpec` of the command-line options."""
    from ..bench.sweep.spec import SweepSpec, parse_assignment, parse_grid_axis

    scenarios = None
    if args.scenarios:
        scenarios = tuple(s.strip() for s in args.scenarios.split(",") if s.strip())
    return SweepSpec(
        algos=tuple(dict.fromkeys(args.algo)),
        residuals=tuple(dict.fromkeys(args.residual)),
        seeds=tuple(args.seeds),
        timesteps=args.timesteps,
        chunks=args.chunks,
        grid=tuple(parse_grid_axis(g) for g in args.grid),
        fixed=tuple(parse_assignment(s) for s in args.set),
        n_envs=args.n_envs,
        randomize=args.randomize,
        scenarios=scenarios,
        context=args.context,
    )


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from ..bench.backends import check_ray_installed
    from ..bench.sweep.results import CONTEXT_METRICS, METRICS
    from ..bench.sweep.run import run_sweep
    from ..tables import PrintedTable, output_width

    spec = build_spec(args)
    if args.backend == "ray":
        check_ray_installed(tune=True)  # one line and exit 3 without Ray, before anything is printed or written
    console = Console()
    console.print(f"sweep: {len(spec.trials())} trials ({len(spec.groups())} configurations x "
                  f"{len(spec.seeds)} seeds), {spec.timesteps} steps each, backend {args.backend}, out {args.out}")
    if args.backend == "local" and (args.address or args.scheduler != "fifo" or args.storage):
        raise SosmcError("--address, --scheduler and --storage need --backend ray")

    def progress(done: int, total: int) -> None:
        console.print(f"  trial {done}/{total} finished")

    report = run_sweep(
        spec, args.out, backend=args.backend, address=args.address, num_cpus=args.num_cpus,
        cpus_per_trial=args.cpus_per_trial, max_failures=args.max_failures, resume=args.resume,
        scheduler=args.scheduler, max_concurrent=args.max_concurrent, storage_path=args.storage,
        verbose=args.verbose, plots=not args.no_plots, progress=progress,
    )  # fmt: skip
    console = Console(width=output_width())  # COLUMNS, the terminal's, or the full table's
    labels = {k: lab for k, lab, _ in (*METRICS, *CONTEXT_METRICS)}
    title = f"sweep results: mean [95 % bootstrap CI] (IQM) over seeds; wall time {report['wall_time_s']:.1f} s"
    shown = ("score", "rms_nominal", "n_diverged", *(("rms_context", "ratio_context") if spec.has_context else ()))
    rows = []
    for g, per in report["summary"].items():
        n_ok = sum(1 for r in report["trials"] if r["group"] == g and r["status"] == "ok")
        n_all = sum(1 for r in report["trials"] if r["group"] == g)
        cells = []
        for m in shown:
            s = per[m]
            if s["mean"] is None:
                cells.append("-")
                continue
            scale, unit = (1e6, " um") if m.startswith("rms") else (1.0, "")
            txt = f"{s['mean'] * scale:.4g}{unit}"
            if s["ci_low"] is not None:
                txt += f" [{s['ci_low'] * scale:.4g}, {s['ci_high'] * scale:.4g}]"
            txt += f" ({s['iqm'] * scale:.4g})"
            cells.append(txt)
        rows.append([g, f"{n_ok}/{n_all}", *cells])
    table = PrintedTable(["configuration", "seeds ok", *(labels[m] for m in shown)], rows, title=title, key=(0,))
    table.print(console)  # a grid if it fits, else one block per configuration
    bad = [r for r in report["trials"] if r["status"] != "ok"]
    for r in bad:
        console.print(f"[red]{r['trial']}: {r['status']}[/red] {r['error']}")
    console.print(f"results in {Path(args.out).resolve()} (summary.md, summary.csv, trials.csv, results.json, plots/)")
    return 1 if bad else 0
