"""The leaderboard tables of the README and the docs are what the shipped policies give.

README.md shows the suite-2.0 generalization ranking of ``sosmc-gym leaderboard``: it must be the table of the
run that docs/leaderboard.md reproduces, and its reference-controller rows what a fresh run prints (numpy and
numba only: equal to the digit). docs/leaderboard.md also keeps the suite-1.0 table (``--suite 1.0``, all
shipped policies); this test runs that leaderboard and compares it with the docs, row by row:

- reference controllers and the shipped ILC (numpy and numba only, reproducible to the digit across machines):
  every printed cell is equal as a string, and so is their order;
- RL agents (torch inference, whose last bits depend on the CPU's SIMD kernels): their numbers are compared
  at the tolerances measured by ``benchmarks/torch_reproducibility.py`` (see ``AGENT_RTOL``), never to the digit,
  and cells where the closed loop amplifies such differences (``AGENT_UNSTABLE_CELLS``) are only checked to be
  results (not divergences) if the README says so.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from sosmc_gym.bench.leaderboard import default_policies, run_leaderboard
from sosmc_gym.bench.leaderboard.output import table_rows
from sosmc_gym.policies.agents import list_shipped_agents

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: The suite-1.0 table lives in the leaderboard page of the docs since suite 2.0 became the default.
SUITE1_PAGE = ROOT / "docs" / "leaderboard.md"

#: Relative tolerance of an RL agent's printed per-scenario RMS. benchmarks/torch_reproducibility.py (15 forced
#: kernel configurations of torch/MKL/oneDNN on one CPU, output in benchmarks/torch_reproducibility.out.txt) moved
#: these cells by at most 2e-3: 2e-2 is a 10x margin.
AGENT_RTOL = 2e-2

#: Cells that moved by more than 2e-3 in that measurement: the loop is marginal there and a 1e-7 change of an action
#: grows; only "a result, not a divergence" is compared.
AGENT_UNSTABLE_CELLS: set[tuple[str, str]] = {
    # benchmarks/torch_reproducibility.out.txt: slow_electrics 1.4e-2, figure_eight 2.7e-2, randomized draw 2 2.1e-3
    *(("RL ppo_residual_sosmc_suite2_turning", s) for s in ("slow_electrics", "figure_eight", "randomized")),
}

#: Relative tolerance of an agent's score (a geometric mean over the 10 entries, so an entry's spread enters
#: at a tenth of its log), per agent where the default is not enough.
AGENT_SCORE_RTOL: dict[str, float] = {}
DEFAULT_AGENT_SCORE_RTOL = 2e-2


def markdown_table(path: Path, head: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the first markdown table of ``path`` whose header line starts with ``head``."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(head))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return header, rows


def _numbers(cell: str) -> list[float]:
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", cell)]


def _close(a: str, b: str, rtol: float) -> bool:
    if ("div" in a) != ("div" in b):
        return False
    na, nb = _numbers(a), _numbers(b)
    return len(na) == len(nb) and all(math.isclose(x, y, rel_tol=rtol) for x, y in zip(na, nb, strict=True))


@pytest.fixture(scope="module")
def tables() -> tuple[tuple[list[str], list[list[str]]], tuple[list[str], list[list[str]]]]:
    pytest.importorskip("stable_baselines3")
    specs, skipped = default_policies()
    assert not skipped, skipped
    lb = run_leaderboard(specs, jobs=2)
    return readme_table(), table_rows(lb.report)


def readme_table() -> tuple[list[str], list[list[str]]]:
    """The suite-1.0 table (``| rank | policy | score | ...``) of docs/leaderboard.md."""
    return markdown_table(SUITE1_PAGE, "| rank | policy | score |")


GENERALIZATION_HEAD = "| rank | policy | fail % [95% CI] | IQM rho [95% CI] |"


def test_readme_shows_the_generalization_ranking_of_the_documented_run() -> None:
    """The README's table is the generalization table of the run whose leaderboard.md the docs reproduce."""
    assert markdown_table(README, GENERALIZATION_HEAD) == markdown_table(SUITE1_PAGE, GENERALIZATION_HEAD)


def test_readme_generalization_rows_of_the_controllers_are_what_a_run_prints() -> None:
    """The reference controllers on the generalization track, re-run: every cell but the rank and the
    nominal column (another track's set) is equal as printed."""
    from sosmc_gym.bench.leaderboard.output2 import track_rows
    from sosmc_gym.bench.leaderboard.policies import reference_specs
    from sosmc_gym.bench.leaderboard.suite2 import run_suite2

    header, rows = markdown_table(README, GENERALIZATION_HEAD)
    lb = run_suite2(reference_specs(), tracks=["generalization"], jobs=1)
    h_now, rows_now = track_rows(lb.report, "generalization")
    now = {r[1]: dict(zip(h_now, r, strict=True)) for r in rows_now}
    controllers = [dict(zip(header, r, strict=True)) for r in rows if r[1] in now]
    assert len(controllers) == len(reference_specs()) >= 7
    for row in controllers:
        for col in h_now:
            if col != "rank":
                assert row[col] == now[row["policy"]][col], f"{row['policy']} {col}: README {row[col]} != now"


def test_readme_lists_the_same_policies_and_scenarios(tables) -> None:
    (h_readme, rows_readme), (h_now, rows_now) = tables
    assert h_readme == h_now
    assert sorted(r[1] for r in rows_readme) == sorted(r[1] for r in rows_now)


def test_reference_controllers_and_ilc_match_to_the_digit(tables) -> None:
    (_, rows_readme), (_, rows_now) = tables
    now = {r[1]: r for r in rows_now}
    classical = [r for r in rows_readme if not r[1].startswith("RL ")]
    assert len(classical) >= 8
    for row in classical:
        # every cell but the rank (which depends on where the agents land) is equal as printed
        assert row[2:] == now[row[1]][2:], f"{row[1]}: README {row[2:]} != now {now[row[1]][2:]}"
    order_readme = [r[1] for r in classical]
    order_now = [r[1] for r in rows_now if not r[1].startswith("RL ")]
    assert order_readme == order_now


def test_agents_match_to_the_reproducible_digits(tables) -> None:
    (header, rows_readme), (_, rows_now) = tables
    now = {r[1]: r for r in rows_now}
    agents = [r for r in rows_readme if r[1].startswith("RL ")]
    assert len(agents) == len(list_shipped_agents()) >= 1  # every shipped agent is in the table
    for row in agents:
        got = now[row[1]]
        assert row[3] == got[3], f"{row[1]}: diverged count README {row[3]} != now {got[3]}"
        rtol = AGENT_SCORE_RTOL.get(row[1], DEFAULT_AGENT_SCORE_RTOL)
        assert _close(row[2], got[2], rtol), f"{row[1]} score: README {row[2]} != now {got[2]}"
        for name, a, b in zip(header[4:], row[4:], got[4:], strict=True):
            if (row[1], name) in AGENT_UNSTABLE_CELLS:
                assert ("div" in a) == ("div" in b), f"{row[1]} {name}: README {a} != now {b}"
            else:
                assert _close(a, b, AGENT_RTOL), f"{row[1]} {name}: README {a} != now {b}"
