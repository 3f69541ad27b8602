"""The leaderboard's scenario suite: definitions, validation, seeding, randomized draws."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sosmc_gym import evaluate
from sosmc_gym.bench.scenarios import (
    ENCODER_RESOLUTION,
    SCENARIOS,
    SENSOR_NOISE_STD,
    SUITE_VERSION,
    RandomizedScenario,
    Scenario,
    expand,
    get_scenario,
)
from sosmc_gym.controllers import make_controller
from sosmc_gym.sim.params import PlantParams

NOMINAL = PlantParams()
EXPECTED = [
    "nominal", "alpha_0.5", "alpha_2", "slow_electrics", "strong_back_emf", "payload",
    "noisy_sensors", "fast_circle", "figure_eight", "randomized",
]  # fmt: skip


def test_suite_has_the_issue_scenarios_in_order():
    assert list(SCENARIOS) == EXPECTED
    assert isinstance(SUITE_VERSION, str)
    assert SUITE_VERSION
    for name, sc in SCENARIOS.items():
        assert sc.name == name
        assert sc.description.strip()


def test_unknown_scenario_lists_available_names():
    with pytest.raises(ValueError, match="Unknown scenario 'nope'") as info:
        get_scenario("nope")
    for name in EXPECTED:
        assert repr(name) in str(info.value)


def test_scenarios_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        get_scenario("nominal").alpha = 2.0  # type: ignore[misc]


def test_physical_variations_change_only_what_they_say():
    assert get_scenario("alpha_0.5").alpha == 0.5
    assert get_scenario("alpha_2").alpha == 2.0
    slow = get_scenario("slow_electrics").plant
    assert slow.tau_e == pytest.approx(4 * NOMINAL.tau_e, rel=1e-12)
    assert slow.motor.k_m == NOMINAL.motor.k_m
    assert slow.tau_m == pytest.approx(NOMINAL.tau_m, rel=1e-12)
    emf = get_scenario("strong_back_emf").plant
    assert emf.tau_m == pytest.approx(0.5 * NOMINAL.tau_m, rel=1e-12)
    assert emf.motor.L == NOMINAL.motor.L
    payload = get_scenario("payload").plant
    assert payload.theta1 == pytest.approx(NOMINAL.theta1 + 3.0)
    assert (payload.theta2, payload.theta3) == (NOMINAL.theta2, NOMINAL.theta3)
    noisy = get_scenario("noisy_sensors")
    assert noisy.noise_std == SENSOR_NOISE_STD
    assert noisy.quantization == ENCODER_RESOLUTION
    assert get_scenario("fast_circle").path().period == 1.5
    for name in ("nominal", "alpha_0.5", "payload", "noisy_sensors", "fast_circle", "figure_eight"):
        sc = get_scenario(name)
        if name not in ("payload",):
            assert sc.plant == NOMINAL
        assert not sc.plant.rigid


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "two\nlines"}, "non-empty printable string"),  # a name with spaces is fine (test_env_edges.py)
        ({"name": "  "}, "non-empty printable string"),
        ({"description": " "}, "needs a description"),
        ({"trajectory": "spiral"}, "unknown trajectory 'spiral'"),
        ({"alpha": 0.0}, "alpha must be > 0"),
        ({"noise_std": (1e-5, 1e-5, -1.0, 0.0)}, "noise_std must be 4 finite values"),
        ({"noise_std": (1e-5, 1e-5)}, "noise_std must be 4 finite values"),
        ({"quantization": (math.nan, 0.0)}, "quantization must be 2 finite values"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"seed": 1.5}, "seed must be an integer >= 0"),
        ({"n_revolutions": 0}, "n_revolutions must be > 0"),
        ({"plant": "nominal"}, "plant must be a PlantParams"),
    ],
)
def test_scenario_validation(kwargs, match):
    base = {"name": "x", "description": "a test"}
    with pytest.raises(ValueError, match=match):
        Scenario(**{**base, **kwargs})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_draws": 0}, "n_draws must be an integer >= 1"),
        ({"theta_scale": (1.2, 0.8)}, "theta_scale must be"),
        ({"tau_e_scale": (0.0, 2.0)}, "tau_e_scale must be"),
        ({"seed": -3}, "seed must be an integer >= 0"),
    ],
)
def test_randomized_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RandomizedScenario(**{"name": "r", "description": "d", **kwargs})


def test_randomized_draws_are_seeded_and_in_range():
    rs = get_scenario("randomized")
    assert isinstance(rs, RandomizedScenario)
    draws = rs.draws()
    assert draws == rs.draws()  # same seed, same draws, to the digit
    assert len(draws) == rs.n_draws == len(rs.seeds)
    assert [d.name for d in draws] == [f"randomized/{i}" for i in range(rs.n_draws)]
    assert [d.seed for d in draws] == list(rs.seeds)
    other = dataclasses.replace(rs, seed=rs.seed + 1).draws()
    assert other[0].plant != draws[0].plant
    lo, hi = rs.theta_scale
    for d in draws:
        ratio = d.plant.theta / NOMINAL.theta
        assert np.all(ratio >= lo)
        assert np.all(ratio <= hi)
        assert rs.tau_e_scale[0] <= d.plant.tau_e / NOMINAL.tau_e <= rs.tau_e_scale[1]
        assert rs.tau_m_scale[0] <= d.plant.tau_m / NOMINAL.tau_m <= rs.tau_m_scale[1]
        assert d.plant.motor.R == NOMINAL.motor.R
        assert d.plant.motor.J_m == NOMINAL.motor.J_m
    # the draws spread: not all factors on one side of 1
    f = np.array([d.plant.tau_e / NOMINAL.tau_e for d in draws])
    assert f.min() < 1 < f.max()


def test_expand():
    assert expand(get_scenario("nominal")) == (get_scenario("nominal"),)
    assert expand(get_scenario("randomized")) == get_scenario("randomized").draws()
    with pytest.raises(ValueError, match="expected a Scenario"):
        expand("nominal")  # type: ignore[arg-type]


def test_max_rms_bound():
    # nominal circle: max r_d = 0.75 m, so B = hypot(0.25, 0.75 * 1 rad)
    assert get_scenario("nominal").max_rms() == pytest.approx(math.hypot(0.25, 0.75), rel=1e-12)
    fig8 = get_scenario("figure_eight")
    q_d, _, _ = fig8.path().polar(np.arange(401) * 0.01)
    assert fig8.max_rms() == pytest.approx(math.hypot(0.25, q_d[0].max()), rel=1e-12)


def test_noise_is_seeded_by_the_scenario_seed():
    sc = get_scenario("noisy_sensors")

    def run(seed):
        return evaluate(make_controller("sosmc", gamma=100.0, alpha=sc.alpha), sc.make_env(), seed=seed)

    a, b, c = run(sc.seed), run(sc.seed), run(sc.seed + 1)
    assert (a.rms_r, a.rms_phi) == (b.rms_r, b.rms_phi)
    assert a.rms_r != c.rms_r
    clean = evaluate(make_controller("sosmc", gamma=100.0), get_scenario("nominal").make_env(), seed=0)
    assert a.rms_r != clean.rms_r  # the noise reaches the controller


def test_to_dict_is_json_friendly():
    import json

    for sc in SCENARIOS.values():
        d = json.loads(json.dumps(sc.to_dict()))
        assert d["name"] == sc.name
    assert json.loads(json.dumps(get_scenario("fast_circle").to_dict()))["trajectory"]["period"] == 1.5
