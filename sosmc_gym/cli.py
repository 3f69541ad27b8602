"""The ``sosmc-gym`` command line.

Each subcommand lives in its own module in :mod:`sosmc_gym.commands`, which exposes
``add_arguments(parser)`` and ``run(args) -> int``; :data:`COMMANDS` maps names to those
modules. ``main`` imports only the module of the command being run (``sosmc-gym --help``
imports none), so every command starts fast.

Exit codes: 0 success, 2 a usage or input error (one line on stderr: what is wrong, the
option, the valid range or choices), 3 a missing optional dependency (the message names the
extra to install; nothing else exits with 3), 130 interrupted. Every number option is
range-checked by its argparse type (:mod:`sosmc_gym.argtypes`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .argtypes import ArgumentParser, HelpFormatter, exit_status

#: Top-level modules of the optional dependencies -> the extra of pyproject.toml that installs them.
#: A missing one of these (and only these, or a ``DependencyNotInstalled``) exits with status 3.
OPTIONAL_DEPENDENCIES: dict[str, str] = {
    "matplotlib": "plots",
    "pygame": "render",
    "imageio": "render",
    "imageio_ffmpeg": "render",
    "moviepy": "render",
    "PIL": "render",
    "stable_baselines3": "rl",
    "torch": "rl",
    "tensorboard": "rl",
    "ray": "ray",
    "pyarrow": "parquet",
    "optuna": "tune",
    "onnx": "deploy",
    "onnxruntime": "deploy",
}

#: Exit status of a missing optional dependency.
EXIT_MISSING_DEPENDENCY = 3

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "evaluate": ("sosmc_gym.commands.evaluate", "run reference controllers on the benchmark and print rms_r, rms_phi"),
    "leaderboard": ("sosmc_gym.commands.leaderboard", "rank every policy on the scenario suite; write md/csv/json"),
    "reproduce": ("sosmc_gym.commands.reproduce", "reproduce the paper: Figs. 2 to 5, CSVs, report.md with the claims"),
    "speed": ("sosmc_gym.commands.speed", "measure env steps per second against Gymnasium's Pendulum-v1"),
    "plot": ("sosmc_gym.commands.plot", "diagnostic plots of one episode: path, errors, u and f, s, theta_hat (PNG)"),
    "video": ("sosmc_gym.commands.video", "watch a controller drive the robot: mp4/GIF video or a live window"),
    "sweep": ("sosmc_gym.commands.sweep", "multi-seed x algorithm x configuration RL training (local processes or Ray Tune), with CIs"),
    "train": ("sosmc_gym.commands.train", "train a PPO/SAC/TD3 agent (residual on SOSMC/Kelly/PD or direct) on SB3"),
    "atlas": ("sosmc_gym.commands.atlas", "2-D robustness map over two context features: RMS and stability boundary"),
    "tune": ("sosmc_gym.commands.tune", "tune SOSMC's gains on suite 2.0's train set (Optuna), select on validation"),
    "plant-server": ("sosmc_gym.commands.plant_server", "the simulator in real time over UDP, a stand-in for a rig"),
    "run-experiment": ("sosmc_gym.commands.run_experiment", "a policy against a plant on the wall clock, with a log"),
    "export": ("sosmc_gym.commands.export", "a policy as a folder for a rig: ONNX actor, base controller, contract"),
}


EPILOG = """\
quick start:
  sosmc-gym video --window        watch adaptive SOSMC track the circle, live
  sosmc-gym video                 the same as a video file, rtrobot.mp4
  sosmc-gym plot                  diagnostic plots of that episode, episode.png
  sosmc-gym evaluate              the paper's controllers on the benchmark
  sosmc-gym leaderboard           rank every shipped policy on the benchmark suite (about 2 min)

Run 'sosmc-gym COMMAND --help' for the options of a command.
"""


def build_parser(load: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser with every subcommand.

    Parameters
    ----------
    load : sequence of str, optional
        Commands whose modules are imported to add their options; the others get a
        parser with their one-line help only. Default: all of them.
    """
    return build_parsers(load)[0]


def build_parsers(
    load: Sequence[str] | None = None,
) -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The top-level parser and the parser of each subcommand (name -> parser); ``load`` as in :func:`build_parser`."""
    from . import __version__

    parser = ArgumentParser(
        prog="sosmc-gym",
        description="RT-robot benchmark of adaptive second-order sliding mode control "
        "(Gymnasium env, reference controllers, RL baselines).",
        epilog=EPILOG,
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text, formatter_class=HelpFormatter)
        if load is None or name in load:
            mod = importlib.import_module(module)
            mod.add_arguments(p)
            p.set_defaults(func=mod.run)
    return parser, dict(sub.choices)


def _command_in(argv: Sequence[str]) -> str | None:
    """The first argument that is not an option (the command), if any."""
    for a in argv:
        if not a.startswith("-"):
            return a
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sosmc-gym`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_in(argv)
    parser = build_parser(load=[command] if command in COMMANDS else [])
    if not argv:
        parser.print_help()
        return 0
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (status 2, one line on stderr), --help or --version (0)
        return exit_status(exc)
    if getattr(args, "func", None) is None:  # only top-level options were given
        parser.print_help()
        return 0
    from gymnasium.error import DependencyNotInstalled

    prefix = f"sosmc-gym {args.command}: error:"
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # user input errors (SosmcError): print cleanly
        print(f"{prefix} {exc}", file=sys.stderr)
        return 2
    except DependencyNotInstalled as exc:
        print(f"{prefix} {exc}", file=sys.stderr)
        return EXIT_MISSING_DEPENDENCY
    except ModuleNotFoundError as exc:
        name = exc.name or ""
        if name.startswith("sosmc_gym"):
            raise  # a bug, not a missing dependency
        extra = OPTIONAL_DEPENDENCIES.get(name.split(".")[0])
        if extra is not None:
            print(f"{prefix} {exc}: an optional dependency, pip install 'sosmc-gym[{extra}]'", file=sys.stderr)
            return EXIT_MISSING_DEPENDENCY
        print(f"{prefix} {exc} (not a dependency of sosmc-gym: imported by your policy module or model file?)",
              file=sys.stderr)
        return 2
    except OSError as exc:  # files and folders that cannot be read or written
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"{prefix} {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sosmc-gym {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
