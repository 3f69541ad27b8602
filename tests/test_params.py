"""Parameter sets: Table 2 values, derived time constants, validation messages."""

import math

import pytest

from sosmc_gym import GainParams, MotorParams, PlantParams


def test_table2_time_constants():
    p = PlantParams()
    assert p.tau_e == pytest.approx(2.5e-3)
    assert p.tau_m == pytest.approx(8.816e-3, rel=1e-3)


def test_with_tau_e_changes_L_only():
    p = PlantParams().with_tau_e(5e-3)
    assert p.tau_e == pytest.approx(5e-3)
    assert p.motor.R == MotorParams().R
    assert p.motor.k_m == MotorParams().k_m
    assert p.tau_m == pytest.approx(PlantParams().tau_m)


def test_with_tau_m_changes_k_m_only():
    p = PlantParams().with_tau_m(4e-3)
    assert p.tau_m == pytest.approx(4e-3)
    assert p.motor.L == MotorParams().L
    assert p.tau_e == pytest.approx(PlantParams().tau_e)
    assert p.motor.k_m == pytest.approx(math.sqrt(27e-6 * 1.6 / 4e-3))


def test_rigid_variant():
    assert PlantParams().as_rigid().rigid
    assert PlantParams().as_array()[8] == 0.0
    assert PlantParams(rigid=True).as_array()[8] == 1.0


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"theta1": -1.0}, ["theta1", "-1.0", "kg"]),
        ({"theta1": 0.0}, ["theta1", "kg"]),
        ({"theta3": float("nan")}, ["theta3", "nan"]),
        ({"theta2": float("inf")}, ["theta2"]),
        ({"theta2": 20.0}, ["positive definite", "theta2=20.0"]),
    ],
)
def test_plant_validation(kwargs, words):
    with pytest.raises(ValueError, match=words[0]) as exc:
        PlantParams(**kwargs)
    for w in words:
        assert w in str(exc.value)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [({"L": 0.0}, ["L", "H"]), ({"R": -1.6}, ["R", "Ohm"]), ({"k_m": float("nan")}, ["k_m", "N m/A"])],
)
def test_motor_validation(kwargs, words):
    with pytest.raises(ValueError, match=words[0]) as exc:
        MotorParams(**kwargs)
    assert all(w in str(exc.value) for w in words)


def test_tau_validation():
    with pytest.raises(ValueError, match="tau_e"):
        PlantParams().with_tau_e(-1.0)
    with pytest.raises(ValueError, match="tau_m"):
        PlantParams().with_tau_m(0.0)


def test_gains_defaults_and_validation():
    g = GainParams()
    assert g.K_p == (225.0, 225.0)
    assert g.Lambda == (1.0, 5.0)
    arr = g.as_array(gamma=2.0, alpha=0.5)
    assert arr[12:15].tolist() == [20.0, 2.0, 2.0]
    assert arr[17:20].tolist() == pytest.approx([7.5, 2.5, 25 / 6])
    assert GainParams(K_s=3.0).K_s == (3.0, 3.0)
    with pytest.raises(ValueError, match=r"Phi\[0\]"):
        GainParams(Phi=0.0)
    with pytest.raises(ValueError, match="gamma"):
        g.as_array(gamma=-1.0, alpha=1.0)
    with pytest.raises(ValueError, match="alpha"):
        g.as_array(gamma=1.0, alpha=0.0)
    with pytest.raises(ValueError, match="pair"):
        GainParams(K_p=(1.0, 2.0, 3.0))
