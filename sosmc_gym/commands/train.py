"""``sosmc-gym train``: train an RL agent (Stable-Baselines3); the same as ``python -m baselines.train``.

The training code, its hyperparameter table and the shipped models live in ``baselines/`` of a
source checkout of sosmc-gym (next to the ``sosmc_gym`` package); SB3 and torch are imported only
when a run starts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

_REPO_ROOT = Path(__file__).resolve().parent.parent.parent


def _baselines_train() -> Any:
    try:
        import baselines.train as bt
    except ImportError:
        if (_REPO_ROOT / "baselines" / "train.py").exists() and str(_REPO_ROOT) not in sys.path:
            sys.path.insert(0, str(_REPO_ROOT))
            import baselines.train as bt
        else:  # pragma: no cover - installed without the source tree
            raise ImportError("sosmc-gym train needs the baselines/ folder of a source checkout") from None
    return bt


def add_arguments(p: argparse.ArgumentParser) -> None:
    _baselines_train().add_arguments(p)


def run(args: argparse.Namespace) -> int:
    argv = sys.argv[2:] if sys.argv[1:2] == ["train"] else None
    return _baselines_train().run(args, argv, prog="sosmc-gym train")
