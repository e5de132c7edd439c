"""Validation metrics, references and the calibration table (pure functions, no twin)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.kinematics.planar import fk_batch
from controller.model import default_robot, units
from controller.validation.calibration import SensorCalibration, TwinInclinometer
from controller.validation.experiments import experiments
from controller.validation.metrics import (
    cartesian_errors,
    hold_errors,
    step_metrics,
    time_to_target,
    tracking_errors,
)
from controller.validation.references import (
    cartesian_reference,
    circle_path,
    joint_track_reference,
    step_reference,
)

ROBOT = default_robot()
D = units.deg


def test_time_to_target_is_the_last_entry_into_the_band() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    target = D(30.0)
    q = np.where(t < 2.0, 0.0, target * (1 - np.exp(-(t - 2.0) / 0.5)))
    # first-order response: within 1 deg of 30 when exp(-x/0.5) < 1/30 -> x = 0.5 ln 30
    ttt = time_to_target(t, q, target, 2.0, 10.0, D(1.0))
    assert ttt == pytest.approx(0.5 * math.log(30.0), abs=0.02)
    # a late excursion out of the band moves the time
    q2 = q.copy()
    q2[(t > 7.0) & (t < 7.5)] = target + D(2.0)
    assert time_to_target(t, q2, target, 2.0, 10.0, D(1.0)) == pytest.approx(5.5, abs=0.02)
    # never settles: None
    assert time_to_target(t, q * 0.5, target, 2.0, 10.0, D(1.0)) is None


def test_step_metrics_overshoot_and_steady_state() -> None:
    t = np.linspace(0.0, 10.0, 2001)
    target = D(30.0)
    q = np.where(t < 1.0, 0.0, target + D(2.0) * np.exp(-(t - 1.0)))  # overshoot 2 deg, decays
    q[t < 1.0] = 0.0
    m = step_metrics(t, q, target, 0.0, 1.0, 10.0)
    assert m["overshoot_deg"] == pytest.approx(2.0, abs=0.01)
    assert m["steady_state_error_deg"] == pytest.approx(
        units.to_deg(D(2.0) * np.mean(np.exp(-(t[(t > 9.0)] - 1.0)))), rel=0.05
    )
    assert m["max_abs_error_deg"] is not None and m["max_abs_error_deg"] < 0.01


def test_hold_tracking_cartesian_errors() -> None:
    t = np.linspace(0.0, 5.0, 501)
    ref = np.zeros_like(t)
    q = np.full_like(t, D(0.5))
    assert hold_errors(t, q, ref, 5.0)["max_abs_error_deg"] == pytest.approx(0.5)
    assert tracking_errors(t, q, ref, 0.0, 5.0)["rms_error_deg"] == pytest.approx(0.5)
    qq = np.tile(np.array([D(-30.0), D(60.0)]), (t.size, 1))
    p = fk_batch(qq, ROBOT.l1, ROBOT.l2)
    p_ref = p + np.array([0.003, 0.004])  # 5 mm off everywhere
    e = cartesian_errors(t, qq, p_ref, ROBOT.l1, ROBOT.l2, 0.0, 5.0)
    assert e["max_abs_error_mm"] == pytest.approx(5.0)


def test_references_are_consistent() -> None:
    r = step_reference(np.array([D(-60.0), D(30.0)]), 0, D(30.0), 200.0, 2.0, 3.0)
    assert r.q[0, 0] == pytest.approx(D(-60.0))
    assert r.q[int(2.5 * 200), 0] == pytest.approx(D(-30.0))
    assert r.q[-1, 0] == pytest.approx(D(-60.0))
    assert [w.label for w in r.windows] == ["step_up", "step_down"]
    one = step_reference(np.array([D(-60.0), D(30.0)]), 1, D(15.0), 200.0, 1.0, 2.0, back=False)
    assert one.q[-1, 1] == pytest.approx(D(45.0))  # held to the very end
    tr = joint_track_reference(np.array([D(-90.0), D(10.0)]), 1, D(40.0), 10.0, 1, 200.0, 1.0)
    np.testing.assert_allclose(np.gradient(tr.q[:, 1], 1 / 200.0), tr.qd[:, 1], atol=1e-3)
    assert units.to_deg(tr.q[:, 1].max()) == pytest.approx(50.0, abs=1e-6)
    length, fn = circle_path(np.array([0.5, 0.0]), 0.15, -math.pi / 2)
    c = cartesian_reference(ROBOT, length, fn, 0.08, 0.1, 200.0, 1.0)
    assert c.p is not None
    speed = np.linalg.norm(np.gradient(c.p, 1 / 200.0, axis=0), axis=1)
    assert speed.max() <= 0.08 + 1e-3  # never faster than asked (the goal allows 0.1 m/s)
    radius = np.linalg.norm(c.p - np.array([0.5, 0.0]), axis=1)
    np.testing.assert_allclose(radius, 0.15, atol=1e-9)
    np.testing.assert_allclose(fk_batch(c.q, ROBOT.l1, ROBOT.l2), c.p, atol=1e-12)


def test_all_experiments_inside_the_machine_range() -> None:
    for ex in experiments(ROBOT, 50.0, quick=False):
        assert np.all(ex.reference.q >= ROBOT.q_min - 1e-9), ex.key
        assert np.all(ex.reference.q <= ROBOT.q_max + 1e-9), ex.key
    keys = {ex.key for ex in experiments(ROBOT, 50.0, quick=True)}
    assert {"step_shoulder", "step_elbow", "track_shoulder", "track_elbow"} <= keys
    assert {"line_horizontal", "line_vertical", "circle_300mm"} <= keys


def test_calibration_table_inverts_a_smooth_sensor_error() -> None:
    def err(x: np.ndarray) -> np.ndarray:
        return D(4.0) * np.sin(2.0 * x + 0.3)

    true_pts = np.linspace(D(-105.0), D(85.0), 13)
    el_pts = np.linspace(D(5.0), D(155.0), 13)
    pairs = (
        [(float(a + err(a)), float(a)) for a in true_pts],
        [(float(b + err(b)), float(b)) for b in el_pts],
    )
    cal = SensorCalibration.from_pairs(pairs)
    rng = np.random.default_rng(0)
    worst_raw = worst_cal = 0.0
    for _ in range(200):
        q = np.array([rng.uniform(D(-100.0), D(80.0)), rng.uniform(D(10.0), D(150.0))])
        meas = q + err(q)
        worst_raw = max(worst_raw, float(np.max(np.abs(meas - q))))
        worst_cal = max(worst_cal, float(np.max(np.abs(cal.apply(meas) - q))))
    assert units.to_deg(worst_raw) > 3.0
    assert units.to_deg(worst_cal) < 0.5  # piecewise-linear over 13 points
    d = cal.to_dict()
    assert set(d) == {"shoulder", "elbow"} and len(d["shoulder"]) == 13
    with pytest.raises(ValueError, match="increase"):
        SensorCalibration((np.array([1.0, 0.5]), np.array([0.0, 1.0])), (np.zeros(2), np.ones(2)))


def test_inclinometer_resolution_and_noise() -> None:
    q = np.array([D(-33.33), D(71.71)])
    inc = TwinInclinometer(lambda: q, seed=1)
    reads = np.array([inc.measure() for _ in range(400)])
    assert np.all(np.abs(units.to_deg(reads - q)) < 0.5)
    assert abs(units.to_deg(float(np.mean(reads[:, 0] - q[0])))) < 0.05


def test_calibration_merges_indistinct_poses_and_bounds_extrapolation() -> None:
    # two poses the arm could not tell apart (stuck near a limit), with inconsistent references
    sh = [(D(-85.74), D(-84.0)), (D(-85.46), D(-85.5)), (D(-70.0), D(-69.0)), (D(-50.0), D(-48.0))]
    el = [(D(10.0), D(11.0)), (D(50.0), D(52.0)), (D(90.0), D(91.0))]
    cal = SensorCalibration.from_pairs((sh, el))
    assert cal.sensor[0].size == 3  # the first two merged
    assert np.all(np.diff(cal.reference[0]) > 0)
    # far below the table: the slope beyond the end stays close to 1
    below = cal.apply(np.array([D(-100.0), D(30.0)]))
    slope = float((below[0] - cal.reference[0][0]) / (D(-100.0) - cal.sensor[0][0]))
    assert 0.8 <= slope <= 1.25
    with pytest.raises(ValueError, match="fewer than 2"):
        SensorCalibration.from_pairs(([(0.0, 0.0), (0.001, 0.0)], el))
