"""The ``sosmc-gym`` command line.

Each subcommand lives in its own module in :mod:`sosmc_gym.commands`, which exposes
``add_arguments(parser)`` and ``run(args) -> int``; :data:`COMMANDS` maps names to those
modules. ``main`` imports only the module of the command being run (``sosmc-gym --help``
imports none), so every command starts fast.

Exit codes: 0 success, 2 a usage or input error (the message says what is wrong and lists
the valid choices), 3 a missing optional dependency (the message names the extra to
install), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "evaluate": ("sosmc_gym.commands.evaluate", "run reference controllers on the benchmark and print rms_r, rms_phi"),
    "leaderboard": ("sosmc_gym.commands.leaderboard", "rank every policy on the scenario suite; write md/csv/json"),
    "reproduce": ("sosmc_gym.commands.reproduce", "reproduce the paper: Figs. 2 to 5, CSVs, report.md with the claims"),
    "speed": ("sosmc_gym.commands.speed", "measure env steps per second against Gymnasium's Pendulum-v1"),
    "plot": ("sosmc_gym.commands.plot", "diagnostic plots of one episode: path, errors, u and f, s, theta_hat (PNG)"),
    "video": ("sosmc_gym.commands.video", "watch a controller drive the robot: mp4/GIF video or a live window"),
    "sweep": ("sosmc_gym.commands.sweep", "multi-seed x algorithm x configuration RL training on Ray Tune, with CIs"),
    "train": ("sosmc_gym.commands.train", "train a PPO/SAC/TD3 agent (residual on SOSMC/Kelly/PD or direct) on SB3"),
}


EPILOG = """\
quick start:
  sosmc-gym video --window        watch adaptive SOSMC track the circle, live
  sosmc-gym video                 the same as a video file, rtrobot.mp4
  sosmc-gym plot                  diagnostic plots of that episode, episode.png
  sosmc-gym evaluate              the paper's controllers on the benchmark

Run 'sosmc-gym COMMAND --help' for the options of a command.
"""


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Shows every option's default, keeps the examples' line breaks.

    A default of None is shown only if the help text does not explain it already (it says
    "default"); flags show ``(default: off)``.
    """

    def __init__(self, prog: str, indent_increment: int = 2, max_help_position: int = 30, width: int | None = None):
        super().__init__(prog, indent_increment, max_help_position, width)

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        if isinstance(action, argparse._SubParsersAction):  # argparse forgets the subcommands' extra indent
            longest = max((len(self._format_action_invocation(a)) for a in action._get_subactions()), default=0)
            indent = self._current_indent + self._indent_increment
            self._action_max_length = max(self._action_max_length, longest + indent)

    def _get_help_string(self, action: argparse.Action) -> str | None:
        help_text = action.help or ""
        if "%(default)" in help_text or action.default is argparse.SUPPRESS:
            return help_text
        if not action.option_strings and action.nargs not in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return help_text  # positional arguments have no default
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            return f"{help_text} (default: {'on' if action.default else 'off'})"
        if action.default is None:
            return help_text if "default" in help_text.lower() else f"{help_text} (default: not set)"
        return f"{help_text} (default: %(default)s)"


def build_parser(load: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser with every subcommand.

    Parameters
    ----------
    load : sequence of str, optional
        Commands whose modules are imported to add their options; the others get a
        parser with their one-line help only. Default: all of them.
    """
    from . import __version__

    parser = argparse.ArgumentParser(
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
    return parser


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
    args = parser.parse_args(argv)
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
        return 3
    except ModuleNotFoundError as exc:
        if (exc.name or "").startswith("sosmc_gym"):
            raise  # a bug, not a missing dependency
        print(f"{prefix} {exc}; see the extras in pyproject.toml (e.g. pip install 'sosmc-gym[render,plots]')",
              file=sys.stderr)
        return 3
    except OSError as exc:  # files and folders that cannot be read or written
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"{prefix} {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sosmc-gym {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
