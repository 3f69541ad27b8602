"""``python -m sosmc_gym.commands.manifest``: write or check the manifest of the shipped agent and ILC files.

A developer's tool (not a ``sosmc-gym`` subcommand): ``--write-manifest`` ships the files of the folder (it lists
each with its SHA-256 and size in ``MANIFEST.json``), ``--check-manifest`` compares the manifest with the files on
disk (exit 1 on a difference), ``--list`` prints the shipped agents and the refused or ignored files
(:mod:`sosmc_gym.policies.agents.manifest`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import SosmcError
from ..policies.agents.manifest import (
    PRETRAINED_DIR,
    check_manifest,
    list_shipped_agents,
    manifest_path,
    read_manifest,
    shipped_agent_problems,
    write_manifest,
)


def main(argv: list[str] | None = None) -> int:
    """Write or check ``MANIFEST.json``; returns the exit status (1: the manifest differs from the files)."""
    p = argparse.ArgumentParser(prog="python -m sosmc_gym.commands.manifest",
                                description="Write or check the manifest of the shipped agent and ILC files.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write-manifest", action="store_true",
                   help="list every .zip/.json/.npz file of the folder with its SHA-256 and size (ships them)")
    g.add_argument("--check-manifest", action="store_true", help="compare the manifest with the files on disk")
    g.add_argument("--list", action="store_true", help="print the shipped agents and the refused or ignored files")
    p.add_argument("--folder", type=Path, default=None, help=f"folder of the shipped files (default {PRETRAINED_DIR})")
    args = p.parse_args(argv)
    if args.write_manifest:
        path = write_manifest(args.folder)
        n = len(read_manifest(args.folder))
        print(f"wrote {path} ({n} files)")
        return 0
    if args.check_manifest:
        problems = check_manifest(args.folder)
        for line in problems:
            print(line, file=sys.stderr)
        print(f"{manifest_path(args.folder)}: " + ("matches the files on disk" if not problems else
                                                  f"{len(problems)} difference(s)"))
        return 1 if problems else 0
    for q in list_shipped_agents(args.folder):
        print(f"shipped {q.stem}")
    for name, why in shipped_agent_problems(args.folder):
        print(f"refused {name}: {why}")
    return 0


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess in the tests
    try:
        sys.exit(main())
    except SosmcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
