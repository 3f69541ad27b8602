"""Command-line options shared by several subcommands (argparse code lives in ``commands/``)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ..argtypes import nonempty_path
from ..bench.backends import BACKENDS, check_ray_installed

if TYPE_CHECKING:
    from ..sim.context import Context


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


def context_file(text: str) -> Context:
    """An argparse ``type=``: the :class:`~sosmc_gym.sim.context.Context` in the JSON file ``text``.

    Read by :func:`~sosmc_gym.sim.context.read_context_file` (JSON only, every feature of its path
    kind); a missing, unreadable, oversized, non-UTF-8, non-JSON or invalid file is an argparse error
    (exit status 2, one line naming the file and the problem).
    """
    from ..sim.context import read_context_file

    try:
        return read_context_file(nonempty_path(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


context_file.__name__ = "context file"  # argparse's fallback name
