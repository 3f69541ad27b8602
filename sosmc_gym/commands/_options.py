"""Command-line options shared by several subcommands (argparse code lives in ``commands/``)."""

from __future__ import annotations

import argparse

from ..bench.backends import BACKENDS, check_ray_installed


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--backend`` and ``--address`` (:func:`sosmc_gym.bench.backends.make_backend`'s choices) to a parser."""
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="where the tasks run: a process pool on this machine, or Ray")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join ('auto', 'host:6379', 'ray://host:10001'); "
                             "default: start a local Ray runtime (with --backend ray)")


def check_backend(args: argparse.Namespace) -> None:
    """Refuse ``--backend ray`` without Ray at once (one line, exit status 3), before any policy is built, any
    simulation runs or any file is written."""
    if getattr(args, "backend", "local") == "ray":
        check_ray_installed()
