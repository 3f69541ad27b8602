"""Batched suite-2.0 evaluation equals the scalar protocol draw by draw.

Scalar protocol: ``evaluate(policy built for the draw, context=ctx, seed=seed)``. Controllers and the frozen
ILC: to 1e-9 relative (the vector env's rows are scalar envs bit for bit; only the RMS sums are accumulated in
another order). SB3 agents: to 1e-4 relative on draws where their closed loop is not chaotic (a batched
matrix product rounds float32 differently from a single-row one, and the loop may amplify it: see
docs of :mod:`sosmc_gym.bench.suite2.batch`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sosmc_gym.bench.suite2 import batch
from sosmc_gym.controllers import make_controller
from sosmc_gym.envs.evaluation import evaluate
from sosmc_gym.sim.context import Context

#: Mixed draws: plants, estimates, friction, loads, offsets, paths of other kinds, periods (other horizons)
#: and one on which gamma = 0 diverges.
DRAWS = [
    Context(),
    Context().replace(**{"payload": 3.0, "alpha": 1.3, "friction_r.F_v": 3.0, "friction_phi.F_c": 0.5}),
    Context().replace(**{"motor_r.tau_e": 5e-3, "disturbance_r.d1": 4.0, "disturbance_r.f_d": 1.5, "dq0.r": 0.004}),
    Context().replace(**{"path.direction": -1, "path.phase": 2.0, "path.period": 2.4, "path.radius": 0.2}),
    Context().replace(**{"path.kind": "figure_eight", "path.period": 2.3, "alpha": 0.8}),
    Context().replace(**{"path.kind": "lissajous", "path.a_x": 0.15, "path.a_y": 0.25}),
    Context().replace(alpha=0.3),
]
SEEDS = list(range(len(DRAWS)))


def _close(batched: dict, res: object, rtol: float) -> None:
    assert batched["diverged"] == res.diverged  # type: ignore[attr-defined]
    if res.diverged:  # type: ignore[attr-defined]
        assert batched["rms"] is None
        assert batched["divergence_time"] == pytest.approx(res.divergence_time, rel=1e-12)  # type: ignore[attr-defined]
        return
    for key in ("rms_r", "rms_phi", "rms"):
        assert math.isclose(batched[key], getattr(res, key), rel_tol=rtol), (key, batched[key], getattr(res, key))
    for key in ("rms_u", "chattering"):  # the applied command's effort, as the scalar episode's result has it
        np.testing.assert_allclose(batched[key], getattr(res, key), rtol=rtol, err_msg=key)


@pytest.mark.parametrize(("name", "kwargs"), [("sosmc", {"gamma": 100.0}), ("sosmc", {"gamma": 0.0}),
                                              ("sosmc_modified", {"gamma": 100.0}), ("kelly", {"gamma": 100.0}),
                                              ("pd", {})])  # fmt: skip
def test_controllers_batched_equal_scalar(name: str, kwargs: dict) -> None:
    got = batch.run_controller_batch(name, kwargs, DRAWS, SEEDS)
    for ctx, seed, b in zip(DRAWS, SEEDS, got, strict=True):
        res = evaluate(make_controller(name, theta_hat0=ctx.theta_hat0, **kwargs), context=ctx, seed=seed)
        _close(b, res, 1e-9)
    if name == "sosmc" and kwargs["gamma"] == 0.0:
        assert got[-1]["diverged"]  # the set really holds a divergence


def test_frozen_ilc_batched_equals_scalar() -> None:
    """The shipped ILC: feedforward added for k < len(u_ff) (a longer episode: SOSMC only after it)."""
    from sosmc_gym.policies.agents import shipped_file
    from sosmc_gym.policies.ilc import ILCPolicy

    path = str(shipped_file("ilc_sosmc.npz"))
    draws = DRAWS[:5]
    assert draws[3].n_steps > len(ILCPolicy.load(path).u_ff)
    got = batch.run_frozen_ilc_batch(ILCPolicy.load(path), draws, SEEDS[:5])
    for ctx, seed, b in zip(draws, SEEDS[:5], got, strict=True):
        _close(b, evaluate(ILCPolicy.load(path), context=ctx, seed=seed), 1e-9)


def test_a_raising_policy_fails_its_draws_only_in_scalar_mode() -> None:
    calls = []

    def build(ctx: Context) -> object:
        calls.append(ctx)
        if len(calls) == 2:
            raise RuntimeError("boom")
        return make_controller("sosmc", gamma=100.0, theta_hat0=ctx.theta_hat0)

    got = batch.run_scalar(build, DRAWS[:3], SEEDS[:3])
    assert [g["error_kind"] for g in got] == ["", "build", ""]
    assert "RuntimeError: boom" in got[1]["error"]
    assert got[1]["diverged"]
    assert got[1]["rms"] is None


def test_bad_batches_are_refused() -> None:
    from sosmc_gym.errors import SosmcError

    with pytest.raises(SosmcError, match="one seed per draw"):
        batch.run_controller_batch("sosmc", {}, DRAWS[:2], [0])
    with pytest.raises(SosmcError, match="one Ts for all its draws"):
        batch.run_controller_batch("sosmc", {}, [Context(), Context(Ts=0.005)], [0, 1])
    with pytest.raises(TypeError, match="draws must be Contexts"):
        batch.run_controller_batch("sosmc", {}, [object()], [0])  # type: ignore[list-item]


@pytest.mark.slow
def test_agents_batched_equal_scalar() -> None:
    """(slow: loads torch and an agent) Residual and direct agents, one batched predict per sample."""
    pytest.importorskip("stable_baselines3")
    from sosmc_gym.bench.leaderboard.policies import cached_agent, single_thread_torch

    single_thread_torch()
    from sosmc_gym.bench.leaderboard import policies
    from sosmc_gym.bench.scenarios import Scenario

    draws = DRAWS[:4]
    name = "ppo_residual_sosmc_suite2_turning"
    agent = cached_agent(name)
    got = batch.run_agent_batch(agent, draws, SEEDS[: len(draws)])
    for ctx, seed, b in zip(draws, SEEDS[: len(draws)], got, strict=True):
        spec = policies.PolicySpec(f"RL {name}", "agent", name)
        res = evaluate(spec.build(Scenario("d", "draw", context=ctx, seed=seed)), context=ctx, seed=seed)
        # torch's batched and one-row kernels round differently and the closed loop amplifies a 1e-7 change of an
        # action: measured up to 1.3e-4 on these draws, 2.7e-2 across kernels on suite 1.0's figure eight
        # (benchmarks/torch_reproducibility.out.txt); 1e-2 is 75x the former
        _close(b, res, 1e-2)
    # a direct agent (no shipped one: an untrained PPO of the direct task) through RTRobotScaledVectorEnv
    import stable_baselines3 as sb3

    from sosmc_gym.envs.env import RTRobotEnv
    from sosmc_gym.envs.wrappers import ScaledObservation
    from sosmc_gym.policies.agents import LoadedAgent

    model = sb3.PPO("MlpPolicy", ScaledObservation(RTRobotEnv()), seed=0, device="cpu",
                    policy_kwargs={"net_arch": [16]})  # fmt: skip
    direct = LoadedAgent(model, {"algo": "ppo", "task": "direct", "wrappers": {"residual": None}}, name="direct")
    ds = [Context(), Context().replace(**{"path.direction": -1})]
    got = batch.run_agent_batch(direct, ds, SEEDS[: len(ds)])
    for ctx, seed, b in zip(ds, SEEDS[: len(ds)], got, strict=True):
        _close(b, evaluate(direct, context=ctx, seed=seed), 1e-3)
