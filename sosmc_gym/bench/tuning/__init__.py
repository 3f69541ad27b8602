"""Classical baselines tuned like the agents: the gains of SOSMC and modified SOSMC tuned on suite 2.0.

The RL agents are trained on suite 2.0's ``train`` distribution and selected on ``validation``; this package
does the same for the reference controllers' gains (``K_p, K_d, Omega, Lambda, K_s, Phi`` per joint and
``gamma``), so the leaderboard can say whether RL beats well-tuned control or only the paper's gains.

- :mod:`.space`: the search space (log scale around the paper's gains) and its constraints;
- :mod:`.objective`: ``J`` of a gain set on fixed draws, batched (mean log ratio against SOSMC gamma = 100,
  failures penalized);
- :mod:`.study`: the seeded Optuna study on ``train`` and the selection on ``validation`` (``sosmc-gym tune``);
- :mod:`.record`: the tuning record (JSON) and its figure (:mod:`.plot`), and the shipped records
  (``data/sosmc_tuned.json``, ``data/sosmc_modified_tuned.json``) behind the leaderboard's "SOSMC tuned" and
  "modified SOSMC tuned".
"""

from __future__ import annotations

from .objective import FAIL_PENALTY, TUNABLE, DrawObjective, Evaluation
from .record import chosen_kwargs, read_record, shipped_record, write_record
from .space import PARAMETERS, check_point, controller_kwargs, flat_kwargs, paper_point
from .study import EXPOSURE, TUNED_LABELS, tune

__all__ = [
    "EXPOSURE",
    "FAIL_PENALTY",
    "PARAMETERS",
    "TUNABLE",
    "TUNED_LABELS",
    "DrawObjective",
    "Evaluation",
    "check_point",
    "chosen_kwargs",
    "controller_kwargs",
    "flat_kwargs",
    "paper_point",
    "read_record",
    "shipped_record",
    "tune",
    "write_record",
]
