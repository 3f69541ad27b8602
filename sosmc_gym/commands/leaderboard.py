"""``sosmc-gym leaderboard``: rank every policy on the versioned benchmark suite.

Suite 2.0 (the default, :mod:`sosmc_gym.bench.suite2`): the reference controllers, the shipped
(frozen) ILC, every shipped RL agent and the user's ``--policy`` entries on every set of the
tracks ``generalization`` (the headline: the held-out test sets ``interpolation``, ``extrapolation``,
``unseen_paths``), ``nominal`` and ``repeat`` (where the ILC re-learned on each draw is ranked too);
``--track``/``--set`` (repeatable) select. It prints the rankings (generalization first) and writes
``leaderboard.{md,csv,json}`` plus performance-profile PNGs into ``--out`` (a new ``DIR-2``, ``DIR-3``
... if ``DIR`` already holds a result, unless ``--force``). An unknown suite, track or set name exits
with status 2 and one line listing the valid ones.

``--suite 1.0`` runs the suite of :mod:`sosmc_gym.bench.scenarios` as before (same numbers, same
files); ``--scenario`` and ``--context`` are options of that suite and imply it.

``--context FILE`` (repeatable) ranks the policies on a task of your own: ``FILE`` is the JSON of
:meth:`~sosmc_gym.sim.context.Context.to_json` (only parsed, never executed), the scenario is named
after its stem (``my_task.json`` -> ``my_task``, ``my task.json`` -> ``my task``). Without ``--scenario`` only
the given contexts run; a file that cannot be read or is not a valid context exits with status 2 and one line naming it.

``--policy model.zip`` of a plain Stable-Baselines3 or RL Zoo model (no sosmc-gym ``.json`` beside it) runs
in the task its observation space fits (26 features: ``RTRobotResidual-v0``; 14: ``RTRobot-v0``'s own
observations), or in the one ``--env ID`` names; a ``vecnormalize.pkl`` saved with it (the Zoo's
``<env>_N/<env>/vecnormalize.pkl``, or beside the zip) is applied to its observations, announced on stderr.
Spaces that fit no task, or an unknown id, exit with status 2 before the run.

``--policy module:callable`` imports ``module`` with the working directory first on the import path (so
``./mymodule.py`` is found, here and in the workers). The same ``--policy`` given twice (the same text, or the
same model file by its resolved path) is ranked once, with a notice on stderr. The processes a policy starts
end with the command (the workers' process groups are killed, and so are the children of this process).

Loading a Stable-Baselines3 model file (``--policy model.zip``, or a shipped agent) unpickles
it, which can run arbitrary code: only the shipped models and the files you name are unpickled so; the
``vecnormalize.pkl`` saved with a model is read as data only (an allow-list unpickler that cannot run code).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from ..argtypes import WORKERS, float_range, nonempty_path, nonempty_str
from ..bench.scenarios import SCENARIOS, Scenario, get_scenario, scenario_from_file
from ..bench.suite2.sets import SETS, TRACKS
from ..errors import SosmcError, exception_text
from ..tables import FULL_WIDTH, output_width
from ._options import add_backend_arguments, check_backend

#: Benchmark suites of ``--suite``.
SUITES = ("2.0", "1.0")

#: Width [characters] of the printed tables when the output is not a terminal and COLUMNS is not set.
FULL_TABLE_WIDTH = FULL_WIDTH

#: Default output directory.
DEFAULT_OUT = "leaderboard-results"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options of ``sosmc-gym leaderboard`` on ``p``."""
    p.add_argument("--out", "-o", type=nonempty_path, default=Path(DEFAULT_OUT),
                   help="directory for leaderboard.{md,csv,json} and the PNGs; if it already holds a result, "
                        "a new DIR-2, DIR-3, ... is used unless --force")  # fmt: skip
    p.add_argument("--force", action="store_true", help="overwrite an existing result in --out")
    p.add_argument("--policy", "-p", action="append", type=nonempty_str, default=[], metavar="SPEC",
                   help="extra policy to rank (repeatable): 'module:callable' or an SB3 model file .zip "
                        "(WARNING: loading a model unpickles it and can run code: trusted files only)")  # fmt: skip
    p.add_argument("--env", default=None, metavar="ID",
                   help="the registered id a --policy model without sosmc-gym metadata (plain SB3, RL Zoo) was "
                        "trained on, e.g. RTRobotResidual-v0 (default: the task its observation space fits)")
    p.add_argument("--suite", default=None, metavar="VERSION",
                   help=f"benchmark suite: one of {list(SUITES)} (default 2.0; --scenario/--context imply 1.0)")
    p.add_argument("--track", action="append", default=None, metavar="NAME",
                   help=f"suite 2.0: run only these tracks (repeatable); one of {list(TRACKS)}")
    p.add_argument("--set", dest="sets", action="append", default=None, metavar="NAME",
                   help=f"suite 2.0: run only these sets (repeatable); one of {list(SETS)}")
    p.add_argument("--scenario", "-s", action="append", default=None, metavar="NAME",
                   help=f"suite 1.0: run only these scenarios (repeatable); one of {list(SCENARIOS)}")
    p.add_argument("--context", action="append", type=nonempty_path, default=[], metavar="FILE",
                   help="also rank on the task of this context file (repeatable): the JSON of Context.to_json, "
                        "scenario named after the file stem; without --scenario only these contexts run")
    p.add_argument("--no-agents", action="store_true", help="skip the shipped RL agents")
    p.add_argument("--no-ilc", action="store_true",
                   help="skip the ILC policies: the shipped (nominal-trained, frozen) one and, in suite 2.0, the one "
                        "re-learned on each draw of the repeat track's sets (nominal, repeat)")  # fmt: skip
    p.add_argument("--ilc-relearn", action="store_true",
                   help="suite 1.0 only (suite 2.0 always ranks the ILC re-learned on each draw of its nominal and "
                        "repeat sets, unless --no-ilc, and ignores this flag): also rank the ILC re-learned on every "
                        "scenario's own task, a yardstick of what repeating the task buys, not a one-shot policy; "
                        "about 3x the run time")  # fmt: skip
    p.add_argument("--jobs", "-j", type=WORKERS, default=2,
                   help="worker processes, or CPUs of a local Ray runtime (1: run in this process)")
    add_backend_arguments(p)  # --backend {local,ray}, --address
    p.add_argument("--episode-timeout", type=float_range(0.0, 86400.0, lo_open=True, unit="s"), default=600.0,
                   metavar="SECONDS", help="wall-clock limit of one episode (suite 2.0: of one policy on one set); a "
                                           "policy over it is recorded as failed ('timeout after N s') and the run "
                                           "goes on")  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="do not draw the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _command_line(args: argparse.Namespace) -> list[str]:
    """The equivalent command line of the parsed ``args`` (for the provenance)."""
    cmd = ["sosmc-gym", "leaderboard", "--out", str(args.out), "--jobs", str(args.jobs)]
    if getattr(args, "suite", None):
        cmd += ["--suite", args.suite]
    for name in getattr(args, "track", None) or []:
        cmd += ["--track", name]
    for name in getattr(args, "sets", None) or []:
        cmd += ["--set", name]
    for text in args.policy:
        cmd += ["--policy", text]
    if getattr(args, "env", None):
        cmd += ["--env", args.env]
    for name in args.scenario or []:
        cmd += ["--scenario", name]
    for path in getattr(args, "context", None) or []:
        cmd += ["--context", str(path)]
    if getattr(args, "backend", "local") != "local":
        cmd += ["--backend", args.backend]
    if getattr(args, "address", None):
        cmd += ["--address", args.address]
    if getattr(args, "episode_timeout", 600.0) != 600.0:
        cmd += ["--episode-timeout", f"{args.episode_timeout:g}"]
    for flag in ("force", "no_agents", "no_ilc", "ilc_relearn", "no_plots", "no_progress"):
        if getattr(args, flag):
            cmd.append("--" + flag.replace("_", "-"))
    return cmd


def context_scenarios(paths: Sequence[Path]) -> list[Scenario]:
    """The scenarios of ``--context`` files (:func:`~sosmc_gym.bench.scenarios.scenario_from_file`), in order.

    Raises
    ------
    SosmcError
        One line naming the file: it cannot be read or is not a valid context, or its stem (the
        scenario's name) is a name of the suite or another file's.
    """
    out: list[Scenario] = []
    for path in paths:
        sc = scenario_from_file(path)
        if sc.name in SCENARIOS:
            raise SosmcError(f"context file {str(path)!r} would be scenario {sc.name!r}, a name of the suite "
                             f"{list(SCENARIOS)}: rename the file")  # fmt: skip
        if sc.name in [o.name for o in out]:
            raise SosmcError(f"context file {str(path)!r} would be scenario {sc.name!r}, as an earlier --context "
                             "file: scenarios are named after the file stem, rename one")  # fmt: skip
        out.append(sc)
    return out


def check_out_writable(out: Path) -> None:
    """Refuse an ``--out`` this process cannot write, before the run (not after it, with the results lost).

    ``out`` must be a writable directory, or not exist yet with its nearest existing parent a
    writable directory (the claim creates the missing levels). Besides :func:`os.access` (which
    says yes to root everywhere), an empty temporary directory is created there and removed at
    once: ``/proc`` or a read-only mount is refused for root too, and nothing is left behind.

    Raises
    ------
    SosmcError
        If that directory is not a directory (e.g. a file ``x`` for ``--out x/out``) or not writable.
    """
    import os
    import tempfile

    target = Path(out).absolute()
    probe = target
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    what = "--out" if probe == target else f"the nearest existing parent {str(probe)!r} of --out"
    if not probe.is_dir():
        raise SosmcError(f"--out {str(out)!r} cannot be created: {what} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise SosmcError(f"--out {str(out)!r} is not writable: {what} is a directory this user cannot write to")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".sosmc-write-check-", dir=probe))
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise SosmcError(f"--out {str(out)!r} is not writable: nothing can be created in {what} ({why})") from None


def run(args: argparse.Namespace) -> int:
    """Run the leaderboard, print the table, write the files; returns the exit status.

    0 on success (a policy that fails, hangs or kills its worker is a recorded result, not an
    error); 2 if a policy named with ``--policy`` cannot be loaded at all or a ``--context`` file is
    not a valid context (both checked before the run); 130 on Ctrl-C and 143 on ``SIGTERM``: the
    worker processes are killed at once and no directory is claimed (the results are written only
    after the run, into a directory claimed atomically: ``--out``, else the first free ``DIR-2``,
    ``DIR-3``, ...).
    """
    import signal
    import sys

    from ..bench.backends import Interrupted, ending_children, handle_signals
    from ..bench.leaderboard import default_policies, run_leaderboard
    from ..bench.leaderboard.output import (
        check_out_dir,
        claim_out_dir,
        ranking_table,
        unbuildable_policies,
        write_results,
    )
    from ..bench.leaderboard.run import DEFAULT_EPISODE_TIMEOUT

    check_backend(args)
    try:
        # SIGTERM unwinds like Ctrl-C: the pool's workers are killed; so are the processes a policy started here
        with handle_signals(), ending_children():
            if choose_suite(args) == "2.0":
                return run_suite2_command(args)
            err = Console(stderr=True, soft_wrap=True)
            contexts = context_scenarios(getattr(args, "context", None) or [])
            if args.scenario:
                names = list(dict.fromkeys(args.scenario))  # once each, in order
            else:
                names = [] if contexts else list(SCENARIOS)
            scenarios = [*(get_scenario(n) for n in names), *contexts]
            if args.jobs < 1:
                raise SosmcError(f"--jobs must be >= 1, got {args.jobs}")
            out = check_out_dir(args.out)  # an empty path or a file: refused before the run
            check_out_writable(out)  # likewise a directory that cannot be written or created
            timeout = getattr(args, "episode_timeout", DEFAULT_EPISODE_TIMEOUT)
            specs, skipped = default_policies(
                include_agents=not args.no_agents, include_ilc=not args.no_ilc, include_ilc_relearn=args.ilc_relearn
            )
            take_user_policies(args, specs, skipped, scenarios[0], timeout, err)

            from ..bench.suite2.batch import warm_up_kernels

            warm_up_kernels()  # a fresh install compiles here, announced once, before the workers start
            n_runs = sum(len(e.seeds) for e in scenarios)
            columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
                       TimeElapsedColumn())  # fmt: skip
            with Progress(*columns, console=err, disable=args.no_progress, transient=True) as bar:
                task = bar.add_task(f"{len(specs)} policies x {n_runs} runs", total=len(specs) * n_runs)
                lb = run_leaderboard(specs, scenarios, jobs=args.jobs, skipped=skipped,
                                     progress=lambda done, total: bar.update(task, completed=done, total=total),
                                     argv=_command_line(args), backend=args.backend, address=args.address,
                                     episode_timeout=timeout)  # fmt: skip
            for label, error in unbuildable_policies(lb.report):
                err.print(f"{label}: could not be built or loaded on any scenario, every run counted as diverged: "
                          f"{error}", style="red", markup=False)  # fmt: skip
            # Claimed after the run (an interrupted run leaves no directory behind), atomically: a
            # second run on the same --out at the same moment gets DIR-2, never the same files.
            with claim_out_dir(out, force=args.force) as claim:
                out_dir = claim.path
                if out_dir != out:
                    err.print(f"[yellow]{out} already holds a result or is being written; writing to {out_dir} "
                              "(use --force to overwrite)")  # fmt: skip
                plots: list[Path] = []
                if not args.no_plots:
                    try:
                        import matplotlib  # noqa: F401
                    except ImportError:
                        err.print("[yellow]no plots: matplotlib is not installed (pip install sosmc-gym[plots])")
                    else:
                        from ..bench.leaderboard.plots import make_plots
                        from ..bench.leaderboard.policies import REFERENCE_LABEL

                        plots = make_plots(lb.report, lb.episodes, claim, REFERENCE_LABEL)
                paths = write_results(claim, lb.report, [p.name for p in plots])
            console = Console(width=output_width(full=FULL_TABLE_WIDTH))  # COLUMNS, the terminal's, or full
            ranking_table(lb.report).print(console)  # a grid if it fits, else one block per policy
            prov = lb.report["provenance"]
            console.print(f"{len(lb.episodes)} episodes in {prov['wall_time_s']:.1f} s with {args.jobs} worker(s); "
                          f"wrote {', '.join(str(p) for p in [*paths, *plots])}")  # fmt: skip
            return 0
    except Interrupted as exc:
        if exc.signum == signal.SIGINT:
            raise  # the command line's KeyboardInterrupt handling: "interrupted", status 130
        print(f"sosmc-gym leaderboard: terminated by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum


def take_user_policies(args: argparse.Namespace, specs: list[Any], skipped: list[dict[str, str]], probe: Scenario,
                       timeout: float | None, err: Console) -> None:  # fmt: skip
    """The user's policies of either suite: append each ``--policy`` (:func:`unique_policies`, ``--env``) to
    ``specs``, then the ``--no-agents``/``--no-ilc`` notes to ``skipped``, and print every skip on ``err``.

    A model file whose label is taken already is told apart by its folder (e.g. two runs' ``best.zip``); a label
    still taken, or a policy that cannot be built on ``probe`` within ``timeout`` seconds, raises
    :class:`SosmcError` (one line), before the run rather than after it.
    """
    from ..bench.backends import call_with_timeout, must_propagate
    from ..bench.leaderboard import parse_user_policy

    env_id = user_env_id(args)
    for text in unique_policies(args.policy, err):
        spec = parse_user_policy(text, env_id, announce=lambda m: err.print(m, style="yellow", markup=False))
        if spec.label in [s.label for s in specs] and spec.kind in ("agent", "sb3"):
            # e.g. two runs' best.zip: tell them apart by their folder
            spec = replace(spec, label=f"{spec.label} ({Path(spec.target).parent.name})")
        if spec.label in [s.label for s in specs]:
            raise SosmcError(f"policy {spec.label!r} is already in the leaderboard")
        try:  # a policy the user named that cannot be built at all: fail now, not after the run
            call_with_timeout(spec.build, (probe,), {}, timeout)
        except BaseException as exc:
            if must_propagate(exc):
                raise
            raise SosmcError(f"--policy {text!r} cannot be loaded: {exception_text(exc)}") from exc
        specs.append(spec)
    if args.no_agents:
        skipped.append({"label": "RL agents", "reason": "--no-agents"})
    if args.no_ilc:
        skipped.append({"label": "ILC", "reason": "--no-ilc"})
    for s in skipped:
        err.print(f"[yellow]skipped {s['label']}: {s['reason']}")


def unique_policies(texts: Sequence[str], err: Console) -> list[str]:
    """The ``--policy`` texts, each policy once: a repeat (the same text, or a model file with the same resolved
    path) is dropped with a one-line notice on ``err``."""
    out: list[str] = []
    seen: dict[str, str] = {}
    for text in texts:
        key = str(Path(text).expanduser().resolve()) if text.endswith(".zip") else text
        if key in seen:
            same = "" if seen[key] == text else f" (the same file as --policy {seen[key]!r})"
            err.print(f"--policy {text!r} given twice{same}: ranked once", style="yellow", markup=False)
            continue
        seen[key] = text
        out.append(text)
    return out


def user_env_id(args: argparse.Namespace) -> str | None:
    """``--env``, checked: a registered id of this package (else :class:`SosmcError` naming it and the ids);
    it needs a ``--policy`` model file."""
    env_id = getattr(args, "env", None)
    if env_id is None:
        return None
    from ..policies.agents import check_env_id

    check_env_id(env_id)
    if not any(text.endswith(".zip") for text in args.policy):
        raise SosmcError(f"--env {env_id} names the task of a --policy model file (.zip); none was given")
    return env_id


def choose_suite(args: argparse.Namespace) -> str:
    """``--suite``, else ``"1.0"`` with ``--scenario``/``--context``, else ``"2.0"``; unknown or mixed options
    raise :class:`SosmcError` (one line, listing the valid names)."""
    suite = getattr(args, "suite", None)
    v1 = bool(getattr(args, "scenario", None) or getattr(args, "context", None))
    v2 = bool(getattr(args, "track", None) or getattr(args, "sets", None))
    if suite is not None and suite not in SUITES:
        raise SosmcError(f"unknown suite {suite!r}. Valid suites: {list(SUITES)}")
    suite = suite or ("1.0" if v1 else "2.0")
    if suite == "2.0" and v1:
        raise SosmcError(f"--scenario and --context are suite-1.0 options; suite 2.0 selects with --track "
                         f"{list(TRACKS)} and --set {list(SETS)}")  # fmt: skip
    if suite == "1.0" and v2:
        raise SosmcError(f"--track and --set are suite-2.0 options; suite 1.0 selects with --scenario "
                         f"{list(SCENARIOS)}")
    return suite


#: Label of the ILC re-learned on each draw of the repeat track.
ILC_RELEARN_LABEL = "ILC re-learned on the task"


def run_suite2_command(args: argparse.Namespace) -> int:
    """The suite-2.0 leaderboard (see the module docstring); returns the exit status."""
    from ..bench.leaderboard import default_policies
    from ..bench.leaderboard.output import check_out_dir, claim_out_dir, write_results
    from ..bench.leaderboard.output2 import SUITE2_FORMAT, plot_profiles, track_tables
    from ..bench.leaderboard.policies import PolicySpec
    from ..bench.leaderboard.suite2 import ILC_TRIALS, run_suite2, select
    from ..sim.context import Context

    err = Console(stderr=True, soft_wrap=True)
    tracks, sets = select(args.track, args.sets)  # unknown names: one line listing the valid ones
    out = check_out_dir(args.out)
    check_out_writable(out)
    timeout = args.episode_timeout
    specs, skipped = default_policies(include_agents=not args.no_agents, include_ilc=not args.no_ilc)
    if not args.no_ilc and "repeat" in tracks:
        specs.append(PolicySpec(f"{ILC_RELEARN_LABEL} ({ILC_TRIALS} trials)", "ilc", "sosmc_gym.policies.ilc"))
    probe = Scenario("nominal-probe", "the nominal task", context=Context(), seed=0)
    take_user_policies(args, specs, skipped, probe, timeout, err)
    from ..bench.suite2.batch import warm_up_kernels

    warm_up_kernels()  # a fresh install compiles here, announced once, before the workers start
    columns = (TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())  # fmt: skip
    with Progress(*columns, console=err, disable=args.no_progress, transient=True) as bar:
        task = bar.add_task(f"{len(specs)} policies x {len(sets)} sets", total=None)
        lb = run_suite2(specs, tracks=args.track, sets=args.sets, jobs=args.jobs, skipped=skipped,
                        progress=lambda done, total: bar.update(task, completed=done, total=total),
                        argv=_command_line(args), backend=args.backend, address=args.address,
                        timeout=timeout)  # fmt: skip
    with claim_out_dir(out, force=args.force) as claim:
        out_dir = claim.path
        if out_dir != out:
            err.print(f"[yellow]{out} already holds a result or is being written; writing to {out_dir} "
                      "(use --force to overwrite)")  # fmt: skip
        plots: list[Path] = []
        if not args.no_plots:
            try:
                import matplotlib  # noqa: F401
            except ImportError:
                err.print("[yellow]no plots: matplotlib is not installed (pip install sosmc-gym[plots])")
            else:
                plots = plot_profiles(lb.report, claim)
        paths = write_results(claim, lb.report, [p.name for p in plots], SUITE2_FORMAT)
    console = Console(width=output_width(full=FULL_TABLE_WIDTH))  # COLUMNS, the terminal's, or full
    for table in track_tables(lb.report):
        table.print(console)  # a grid if it fits, else one block per policy
    prov = lb.report["provenance"]
    n_draws = sum(len(e["runs"]) for p in lb.report["policies"] for e in p["sets"].values())
    console.print(f"{n_draws} draws of {len(specs)} policies on {len(sets)} sets in {prov['wall_time_s']:.1f} s "
                  f"with {args.jobs} worker(s); wrote {', '.join(str(p) for p in [*paths, *plots])}")  # fmt: skip
    return 0
