"""Issue 16: a shipped agent trained on suite 2.0's train distribution does not key on the episode clock.

The benchmark circle started a quarter turn later (``path.phase = pi / 2``) is the same path traversed from
another point: a policy that learned a feedforward of the clock (the nominal-trained ``ppo_residual_sosmc``:
its rms_r grows 7x there) breaks, a feedback policy does not. SOSMC gamma = 100 alone moves by 75 % in rms_r
(the start transient differs), so the bound below says the agent compensates what its base controller does not.
The agents' numbers pass through torch inference: the bound (25 %) sits far from the measured changes
(``ppo_residual_sosmc_suite2_turning``: +9 % rms_r, -9 % rms_phi; ``recurrent_ppo_residual_sosmc_suite2_inv``:
-12 % / +9 %; benchmarks/phase_shift.out.txt) and from torch's cross-CPU spread of their nominal RMS (at most
1.3e-5 relative, benchmarks/torch_reproducibility.out.txt).
"""

from __future__ import annotations

import math

import pytest

from sosmc_gym import AdaptiveSOSMC, Context, evaluate

NOMINAL = Context()
QUARTER = Context().replace(**{"path.phase": math.pi / 2})
#: The largest relative change of rms_r or rms_phi the issue allows under the quarter-turn shift.
BOUND = 0.25


def _rms(policy, ctx: Context) -> tuple[float, float]:
    res = evaluate(policy, context=ctx, seed=0)
    assert not res.diverged
    return res.rms_r, res.rms_phi


def _change(policy) -> list[float]:
    a, b = _rms(policy, NOMINAL), _rms(policy, QUARTER)
    return [b[j] / a[j] - 1.0 for j in range(2)]


def test_the_shift_is_not_trivial_for_the_base_controller():
    """SOSMC alone changes by more than the bound: the test below could fail."""
    change = _change(AdaptiveSOSMC(gamma=100))
    assert max(abs(c) for c in change) > 2 * BOUND


def _train_only_agents() -> list[str]:
    """The shipped agents whose metadata declare suite 2.0's train set as all they trained on (JSON only)."""
    from sosmc_gym.policies.agents import read_metadata, shipped_agent_names, shipped_file

    names = []
    for name in shipped_agent_names():
        meta = read_metadata(shipped_file(name + ".json"))
        if meta.get("exposure", {}).get("trained_on") == ["train"]:
            names.append(name)
    return names


def test_some_shipped_agent_is_trained_on_train_only():
    assert "ppo_residual_sosmc_suite2_turning" in _train_only_agents()


@pytest.mark.parametrize("name", _train_only_agents())
def test_a_quarter_turn_start_phase_changes_a_train_only_agent_by_less_than_a_quarter(name):
    pytest.importorskip("stable_baselines3")
    from sosmc_gym.policies.agents import load_agent

    change = _change(load_agent(name))
    assert all(abs(c) < BOUND for c in change), f"{name}: rms_r {change[0]:+.1%}, rms_phi {change[1]:+.1%}"
