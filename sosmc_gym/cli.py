"""The ``sosmc-gym`` command line.

Each subcommand lives in its own module, which exposes ``add_parser(subparsers)``
registering its arguments and a ``func``; :data:`COMMANDS` maps names to those modules,
imported lazily so that ``sosmc-gym --help`` stays fast.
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
}


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="sosmc-gym",
        description="RT-robot benchmark of adaptive second-order sliding mode control.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, help_text) in COMMANDS.items():
        mod = importlib.import_module(module)
        p = sub.add_parser(name, help=help_text, description=help_text,
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sosmc-gym`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # user input errors: print cleanly
        print(f"sosmc-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
