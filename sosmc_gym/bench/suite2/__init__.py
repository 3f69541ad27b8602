"""Suite 2.0: a train/validation/test protocol over contexts, scored with honest uncertainty.

:mod:`.sets` defines the named, versioned distributions (``train``, ``validation``, the test sets
``interpolation``, ``extrapolation``, ``unseen_paths``, the paper's ``nominal`` task, ``repeat``) and
the tracks; :mod:`.batch` evaluates a policy on a whole set as one batch; :mod:`.scoring` turns
per-draw results into per-set and per-track statistics (:mod:`sosmc_gym.bench.stats`) and ranks.
The leaderboard that runs them is :mod:`sosmc_gym.bench.leaderboard` (``sosmc-gym leaderboard``).
"""

from __future__ import annotations

from .sets import (
    RESERVED_SEED_BASE,
    SETS,
    SUITE2_VERSION,
    TEST_SETS,
    TRACKS,
    TRAIN_SPACE,
    Draw,
    DrawSet,
    get_set,
    get_track,
    sample_train,
)

__all__ = [
    "RESERVED_SEED_BASE",
    "SETS",
    "SUITE2_VERSION",
    "TEST_SETS",
    "TRACKS",
    "TRAIN_SPACE",
    "Draw",
    "DrawSet",
    "get_set",
    "get_track",
    "sample_train",
]
