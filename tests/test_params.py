"""Parameter sets: Table 2 values, derived time constants, validation messages."""

import math

import numpy as np
import pytest

from sosmc_gym import GainParams, MotorParams, PlantParams
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.params import P_D0, P_F_V, P_L_PHI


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


@pytest.mark.parametrize(
    ("cls", "kwargs", "words"),
    [
        (PlantParams, {"theta1": "15"}, ["theta1", "'15'", "str", "kg"]),
        (PlantParams, {"theta2": None}, ["theta2", "None", "kg m"]),
        (PlantParams, {"theta3": True}, ["theta3", "True", "bool"]),
        (MotorParams, {"L": "4e-3"}, ["L", "'4e-3'", "H"]),
        (GainParams, {"K_p": "225"}, ["K_p[0]", "'225'", "1/s^2"]),
        (GainParams, {"tau_clip": "1"}, ["tau_clip", "'1'", "s"]),
    ],
)
def test_wrong_types_name_the_parameter(cls, kwargs, words):
    """A string is not a number: a TypeError naming the parameter, the value and the unit (not "'>' ...")."""
    with pytest.raises(TypeError) as exc:
        cls(**kwargs)
    assert all(w in str(exc.value) for w in words), str(exc.value)


@pytest.mark.parametrize("rigid", ["no", 0, 1.0, None])
def test_rigid_must_be_a_bool(rigid):
    """``rigid="no"`` once meant rigid=True (truthiness); only a bool (or numpy bool) is accepted."""
    with pytest.raises(TypeError, match="rigid must be a bool"):
        PlantParams(rigid=rigid)


def test_rigid_numpy_bool_is_a_bool():
    p = PlantParams(rigid=np.bool_(True))
    assert p.rigid is True
    assert p == PlantParams(rigid=True)


def test_from_array_round_trip_and_validation():
    p = PlantParams(theta1=12.0, theta3=7.0, rigid=True).with_tau_e(0.01)
    q = PlantParams.from_array(p.as_array())
    np.testing.assert_array_equal(q.as_array(), p.as_array())
    assert q.rigid is True
    bad_theta1 = PlantParams().as_array()
    bad_theta1[0] = -15.0
    with pytest.raises(ValueError, match="theta1 must be > 0"):
        PlantParams.from_array(bad_theta1)
    bad_L = PlantParams().as_array()
    bad_L[5] = 0.0
    with pytest.raises(ValueError, match="L must be > 0"):
        PlantParams.from_array(bad_L)
    bad_rigid = PlantParams().as_array()
    bad_rigid[8] = 0.5
    with pytest.raises(ValueError, match=r"0\.0 or 1\.0"):
        PlantParams.from_array(bad_rigid)
    with pytest.raises(ValueError, match=r"shape \(26,\)"):
        PlantParams.from_array(np.zeros(9))
    with pytest.raises(TypeError, match="real numbers"):
        PlantParams.from_array(np.array(["a"] * 26))
    # a richer plant (another rotational motor, friction) is a Context, not a PlantParams
    for j in (P_L_PHI, P_F_V, P_D0 + 1):
        rich = PlantParams().as_array()
        rich[j] += 1.0
        with pytest.raises(ValueError, match=rf"entries \[{j}\].*use a Context"):
            PlantParams.from_array(rich)


def test_huge_theta2_is_a_clear_error_not_an_overflow():
    """theta2**2 of a float overflows (OverflowError) past 1e154; the inertia check must still give its message."""
    with pytest.raises(SosmcError, match="non-physical inertia"):
        PlantParams(theta2=1e300)
