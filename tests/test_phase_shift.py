"""Issue 16: a shipped agent trained on suite 2.0's train distribution does not key on the episode clock.

The benchmark circle started a quarter turn later (``path.phase = pi / 2``) is the same path traversed from
another point: a policy that learned a feedforward of the clock (the nominal-trained ``ppo_residual_sosmc``:
its rms_r grows 7x there) breaks, a feedback policy does not. SOSMC gamma = 100 alone moves by 75 % in rms_r
(the start transient differs), so the bound below says the agent compensates what its base controller does not.
The agents' numbers pass through torch inference: the bound (25 %) sits far from the measured changes
(``ppo_residual_sosmc_suite2_turning``: +9 % rms_r, -9 % rms_phi; ``ppo_residual_sosmc_suite2_turning_wide``:
-5 % / -16 %; ``recurrent_ppo_residual_sosmc_suite2_inv``: -12 % / +9 %; benchmarks/phase_shift.out.txt) and from
torch's cross-CPU spread of their nominal RMS (at most 1.9e-5 relative, benchmarks/torch_reproducibility.out.txt).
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


def _start_radial_rate(ctx: Context) -> float:
    """``r_dot_d`` at the first sample of ``ctx``'s episode (the robot starts at rest there) [m/s]."""
    from sosmc_gym.envs.env import OBS_NAMES, RTRobotEnv

    obs, _ = RTRobotEnv(context=ctx).reset(seed=0)
    assert obs[OBS_NAMES.index("r_dot")] == 0.0  # so r_dot_d(0) is the start's radial velocity error
    return float(obs[OBS_NAMES.index("r_dot_d")])


def test_the_quarter_turn_start_is_a_radial_velocity_step_the_train_set_never_has():
    """Why a quarter turn later is another task: the robot starts at rest, and on a circle
    ``x_c + R cos(w t + p), y_c + R sin(w t + p)`` the reference's radial rate at the start is
    ``r_dot_d(0) = R w (y_c cos p - x_c sin p) / r_d(0)``: at ``p = 0`` (every train draw) only the small centre
    offset ``y_c`` makes it non-zero; at ``p = pi / 2`` (the benchmark circle: ``x_c = 0.5``) it is
    ``-x_c R w / r_d(0)``, nine times the train set's largest."""
    from sosmc_gym.bench.suite2 import TRAIN_SPACE, sample_train

    for ctx in [*sample_train(16, seed=7), NOMINAL, QUARTER]:
        p = ctx.path
        w = p.direction * 2.0 * math.pi / p.period
        x0, y0 = p.x_c + p.radius * math.cos(p.phase), p.y_c + p.radius * math.sin(p.phase)
        expected = p.radius * w * (p.y_c * math.cos(p.phase) - p.x_c * math.sin(p.phase)) / math.hypot(x0, y0)
        assert _start_radial_rate(ctx) == pytest.approx(expected, rel=1e-7, abs=1e-12)  # float32 observation
    rng = {k: TRAIN_SPACE.to_dict()["ranges"][f"path.{k}"] for k in ("x_c", "y_c", "radius", "period")}
    # the train set's largest |r_dot_d(0)| is at most |y_c| R w / (x_c + R) with each factor at its bound
    worst = max(abs(rng["y_c"]["lo"]), abs(rng["y_c"]["hi"])) * rng["radius"]["hi"] * 2.0 * math.pi \
        / rng["period"]["lo"] / (rng["x_c"]["lo"] + rng["radius"]["lo"])  # fmt: skip
    assert all(abs(_start_radial_rate(ctx)) <= worst for ctx in sample_train(64, seed=8))
    assert abs(_start_radial_rate(NOMINAL)) == 0.0
    assert abs(_start_radial_rate(QUARTER)) > 9 * worst
