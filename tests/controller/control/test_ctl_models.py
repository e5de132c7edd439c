"""The controller's own models: approximate muscles, feed-forward, pressure loop and observer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.control.feedforward import Feedforward
from controller.control.muscle_model import ApproxMuscleModel
from controller.control.pressure import PneumaticGuess, PressureLoop, PressureObserver
from controller.kinematics.statics import gravity_torques
from controller.model import default_robot, units
from controller.model.anthropometrics import arm_segments
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()


def profile(mass: float = 80.0) -> PatientProfile:
    return PatientProfile(mass, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))


def test_muscle_model_calibrated_on_table2_and_signs() -> None:
    mm = ApproxMuscleModel.from_robot(ROBOT)
    sh = mm.joints[0]
    # 508 N per muscle at mid-stroke at 0.24 MPa (the published sizing point)
    xm = sh.x_max / 2
    assert sh.area(xm) * (ROBOT.max_pressure - sh.threshold(xm)) == pytest.approx(508.0)
    # free contraction at the maximum pressure is the rated maximum contraction
    assert sh.threshold(sh.x_max) == pytest.approx(ROBOT.max_pressure)
    assert sh.area(sh.x_max) == 0.0
    q = np.array([0.0, units.deg(60.0)])
    # flexion couple pressurised alone -> positive (flexion) torque, extension alone -> negative
    assert mm.torques(q, np.array([2e5, 0, 2e5, 0]))[0] > 0
    assert mm.torques(q, np.array([2e5, 0, 2e5, 0]))[1] > 0
    assert mm.torques(q, np.array([0, 2e5, 0, 2e5]))[0] < 0
    assert mm.torques(q, np.array([0, 2e5, 0, 2e5]))[1] < 0
    # passive spring: at constant pressures the torque falls as the joint flexes
    assert sh.stiffness_at(0.0, 1e5, 1e5) > 0


@pytest.mark.parametrize("stiff", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("tau", [-15.0, -2.0, 0.0, 3.0, 20.0])
def test_pressure_allocation_inverts_torque(tau: float, stiff: float) -> None:
    mm = ApproxMuscleModel.from_robot(ROBOT)
    q = np.array([units.deg(-30.0), units.deg(70.0)])
    p, ach = mm.pressures(q, np.array([tau, tau / 5]), stiff, p_floor=0.02e6)
    assert np.all(p >= 0) and np.all(p <= ROBOT.max_pressure)
    np.testing.assert_allclose(mm.torques(q, p), ach, atol=1e-9)
    np.testing.assert_allclose(ach, [tau, tau / 5], atol=1e-6)


def test_cocontraction_raises_both_pressures_same_torque() -> None:
    mm = ApproxMuscleModel.from_robot(ROBOT)
    q = np.array([units.deg(-40.0), units.deg(50.0)])
    tau = np.array([5.0, 1.0])
    p0, a0 = mm.pressures(q, tau, 0.0)
    p1, a1 = mm.pressures(q, tau, 1.0)
    assert np.all(p1 > p0)
    np.testing.assert_allclose(a0, a1, atol=1e-6)


def test_torque_saturates_at_max_pressure() -> None:
    mm = ApproxMuscleModel.from_robot(ROBOT)
    q = np.array([0.0, units.deg(60.0)])
    p, ach = mm.pressures(q, np.array([1e4, -1e4]), 0.0)
    ef, ee = mm.joints[0].thresholds(float(q[0]))
    assert p[0] == ROBOT.max_pressure and p[1] < ee  # extension unloaded (below threshold)
    ef, ee = mm.joints[1].thresholds(float(q[1]))
    assert p[3] == ROBOT.max_pressure and p[2] < ef
    assert 0 < ach[0] < 1e4 and -1e4 < ach[1] < 0


def test_feedforward_static_equals_kinetostatics() -> None:
    ff = Feedforward(ROBOT, profile(80.0))
    arm = arm_segments(80.0, ROBOT.l1, ROBOT.l2)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(ROBOT.q_min, ROBOT.q_max)
        np.testing.assert_allclose(
            ff.torque(q, np.zeros(2), np.zeros(2)), gravity_torques(q, ROBOT, arm), atol=1e-12
        )
    # horizontal arm, 80 kg: forearm + hand alone 4.53 N m at the elbow (plant-model.md 6.1)
    tau_arm = ff.gravity(np.zeros(2)) - Feedforward(ROBOT, None).gravity(np.zeros(2))
    assert tau_arm[1] == pytest.approx(4.53, abs=0.02)


def test_feedforward_inertia_matches_energy() -> None:
    """M(q) is symmetric positive definite and the shoulder inertia grows with the patient."""
    ff0 = Feedforward(ROBOT, None)
    ff = Feedforward(ROBOT, profile(80.0))
    q = np.array([0.0, 0.0])
    m0, m = ff0.dyn.mass_matrix(q), ff.dyn.mass_matrix(q)
    assert np.allclose(m, m.T) and np.all(np.linalg.eigvalsh(m) > 0)
    # plant-model.md 4.3: robot-only aligned shoulder inertia about 0.755 kg m^2; +1.04 with 80 kg
    assert m0[0, 0] == pytest.approx(0.755, abs=0.03)
    assert m[0, 0] - m0[0, 0] == pytest.approx(1.04, abs=0.08)
    qdd = np.array([1.0, 0.0])
    extra = ff.torque(q, np.zeros(2), qdd) - ff.torque(q, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(extra, m @ qdd)


def test_pressure_loop_signs_and_hold_band() -> None:
    loop = PressureLoop(ROBOT, hold_band=1500.0)
    q = np.array([units.deg(-45.0), units.deg(45.0)])
    p = np.full(4, 0.1e6)
    u = loop.command(p + np.array([5e4, -5e4, 1000.0, 0.0]), p, q)
    assert u[0] > 0.1  # supply to raise pressure
    assert u[1] < -0.1  # exhaust to lower it
    assert u[2] == 0.0 and u[3] == 0.0  # inside the hold band: valves closed
    assert np.all(np.abs(u) <= 1.0)


def test_observer_fills_and_vents_monotonically() -> None:
    obs = PressureObserver(ROBOT, PneumaticGuess())
    q = np.array([units.deg(-45.0), units.deg(45.0)])
    obs.reset(q)
    last = 0.0
    for _ in range(200):
        p = obs.predict(np.array([1.0, 0.0, 0.0, 0.0]), q, 0.005)
        assert p[0] >= last - 1e-9
        last = float(p[0])
    assert 0.1e6 < last <= 0.24e6 + 1e-6  # 1 s of full supply fills most of the way
    assert p[1] == 0.0
    for _ in range(400):
        p = obs.predict(np.array([-1.0, 0.0, 0.0, 0.0]), q, 0.005)
    assert p[0] < 0.03e6
    # a duty inside the PWM dead zone does not move the estimate
    obs.reset(q, np.full(4, 0.1e6))
    p = obs.predict(np.array([0.05, -0.05, 0.0, 0.0]), q, 0.1)
    assert p[0] == pytest.approx(0.1e6) and p[1] == pytest.approx(0.1e6)
    assert math.isfinite(float(p.sum()))
