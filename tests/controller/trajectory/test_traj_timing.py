"""Time parameterisation: limits respected, consistent derivatives, any-rate sampling,
repetitions, returns and the elbow branch."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from traj_strategies import any_path, cartesian_paths, joint_paths, timings

from controller.kinematics.workspace import singularity_distance
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope
from controller.trajectory import (
    Circle,
    JointMinJerk,
    JointSamples,
    JointStep,
    JointWaypoints,
    Line,
    PlannedTrajectory,
    Polyline,
    Spline,
    TimingSpec,
    TrajectoryError,
    plan,
)
from controller.trajectory.spec import PathSpec
from controller.trajectory.timing import PHASE_BACK, PHASE_OUT, PHASE_REST, PLAN_SINGULAR_MARGIN

SETTINGS = settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
TOL = 2e-3  # relative: the fit evaluates limits on a fine grid, samples fall between its points


def _plan(path: PathSpec, timing: TimingSpec | None, model: RobotModel) -> PlannedTrajectory:
    """Plan, discarding the rare random spline that turns too sharply to be built."""
    try:
        return plan(path, timing, model)
    except TrajectoryError as exc:
        assert "turns too sharply" in str(exc)
        assume(False)
        raise


def _joint_ok(pl: PlannedTrajectory, x: JointSamples) -> np.ndarray:
    """Samples where the plan promises the joint limits (away from singularities, reachable)."""
    if pl.space == "joint":
        return np.ones(len(x), dtype=bool)
    r = np.hypot(x.p[:, 0], x.p[:, 1])
    reach = (r <= pl.model.l1 + pl.model.l2) & (r >= abs(pl.model.l1 - pl.model.l2))
    return reach & (singularity_distance(x.q) >= PLAN_SINGULAR_MARGIN)


def _assert_within_limits(pl: PlannedTrajectory, x: JointSamples) -> None:
    lim = pl.limits
    v = np.linalg.norm(x.pd, axis=1)
    a = np.linalg.norm(x.pdd, axis=1)
    assert np.max(v) <= lim.ee_speed * (1 + TOL)
    assert np.max(a) <= lim.ee_acceleration * (1 + TOL)
    ok = _joint_ok(pl, x)
    if np.any(ok):
        assert np.max(np.abs(x.qd[ok])) <= lim.joint_speed * (1 + TOL)
        assert np.max(np.abs(x.qdd[ok])) <= lim.joint_acceleration * (1 + TOL)


def _integrates(x: JointSamples, ok: np.ndarray) -> None:
    """q is the integral of qd and qd the integral of qdd (trapezoid on a fine sampling)."""
    dt = np.diff(x.t)
    for pos, vel, scale in ((x.q, x.qd, 1.0), (x.qd, x.qdd, 1.0), (x.p, x.pd, 1.0)):
        step = np.diff(pos, axis=0)
        trap = 0.5 * (vel[1:] + vel[:-1]) * dt[:, None]
        good = ok[1:] & ok[:-1]
        if np.any(good):
            err = np.abs(step - trap)[good]
            span = float(np.max(np.abs(pos))) + 1e-9
            assert np.max(err) < 1e-3 * scale * span + 1e-6


@SETTINGS
@given(any_path, timings)
def test_sampled_trajectories_respect_their_limits(
    model: RobotModel, path: PathSpec, timing: TimingSpec
) -> None:
    pl = _plan(path, timing, model)
    assert pl.limits.ee_speed <= min(timing.max_ee_speed, model.max_ee_speed)
    assert pl.limits.joint_speed <= model.max_joint_speed
    x = pl.sample(100.0)
    assert np.all(np.isfinite(x.q)) and np.all(np.isfinite(x.qd)) and np.all(np.isfinite(x.qdd))
    _assert_within_limits(pl, x)
    # Starts and ends at rest.
    for s in (pl.at(0.0), pl.at(pl.duration)):
        assert np.allclose(s.qd, 0.0, atol=1e-12) and np.allclose(s.pd, 0.0, atol=1e-12)
    assert x.t[-1] <= pl.duration + 1e-9 and pl.duration - x.t[-1] < 0.01 + 1e-9


@SETTINGS
@given(any_path, timings)
def test_derivatives_are_consistent(model: RobotModel, path: PathSpec, timing: TimingSpec) -> None:
    pl = _plan(path, timing.model_copy(update={"repetitions": 1}), model)
    x = pl.sample(2000.0)
    ok = _joint_ok(pl, x)
    # Around singular / unreachable samples joint rates are not defined; skip their neighbours.
    ok = ok & np.roll(ok, 1) & np.roll(ok, -1)
    _integrates(x, ok)


@SETTINGS
@given(any_path, timings, st.sampled_from([30.0, 77.0, 250.0, 1000.0]))
def test_sampling_at_any_rate_agrees(
    model: RobotModel, path: PathSpec, timing: TimingSpec, rate: float
) -> None:
    pl = _plan(path, timing, model)
    a = pl.sample(100.0)
    b = pl.evaluate(a.t)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
    c = pl.sample(rate)
    # Evaluate at the other rate's times: the same functions of time.
    d = pl.evaluate(c.t)
    assert np.allclose(c.q, d.q, atol=1e-12) and np.allclose(c.qdd, d.qdd, atol=1e-9)
    # Linear interpolation of the fine 1000 Hz sampling at 100 Hz times matches the direct ones.
    fine = pl.sample(1000.0)
    for j in range(2):
        qi = np.interp(a.t, fine.t, fine.q[:, j])
        assert np.max(np.abs(qi - a.q[:, j])) < 1e-4
    st_ = pl.at(float(a.t[len(a) // 2]))
    assert np.allclose(st_.q, a.q[len(a) // 2]) and st_.rep == a.rep[len(a) // 2]


@SETTINGS
@given(cartesian_paths, timings)
def test_elbow_branch_never_flips(model: RobotModel, path: PathSpec, timing: TimingSpec) -> None:
    pl = _plan(path, timing, model)
    x = pl.sample(100.0)
    assert pl.branch == 1
    assert np.all(x.q[:, 1] >= -1e-12)  # q2 >= 0 all along: never the other elbow branch


def test_min_jerk_has_zero_velocity_and_acceleration_at_the_ends(model: RobotModel) -> None:
    once = TimingSpec(return_to_start=False)
    pl = plan(JointMinJerk(start=(-1.2, 0.4), target=(-0.4, 1.3)), once, model)
    for t in (0.0, pl.duration):
        s = pl.at(t)
        assert np.all(s.qd == 0.0) and np.all(s.qdd == 0.0)
        assert np.all(s.pd == 0.0) and np.all(s.pdd == 0.0)
    x = pl.sample(1000.0)
    # Bell-shaped speed with its peak in the middle; joint-space straight line.
    speed = np.linalg.norm(x.qd, axis=1)
    assert abs(x.t[np.argmax(speed)] - pl.duration / 2) < 2e-3
    d = np.array([-0.4 + 1.2, 1.3 - 0.4])
    rel = x.q - np.array([-1.2, 0.4])
    assert np.max(np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])) < 1e-12
    # Near the ends the speed grows like t^2 (zero velocity and zero acceleration).
    s1, s2 = pl.at(0.01), pl.at(0.02)
    assert np.linalg.norm(s2.qd) / np.linalg.norm(s1.qd) == pytest.approx(4.0, rel=0.02)


def test_min_jerk_duration_is_a_wish(model: RobotModel) -> None:
    once = TimingSpec(return_to_start=False)
    slow = plan(JointMinJerk(start=(-1.2, 0.4), target=(-1.0, 0.6), duration=40.0), once, model)
    assert slow.duration == pytest.approx(40.0)
    assert not slow.notes
    fast = plan(JointMinJerk(start=(-1.2, 0.4), target=(-0.4, 1.3), duration=0.5), once, model)
    assert fast.duration > 0.5
    assert "lengthened" in fast.notes[0]
    _assert_within_limits(fast, fast.sample(100.0))


def test_joint_step_holds_the_target(model: RobotModel) -> None:
    spec = JointStep(start=(-1.5, 0.2), target=(-1.0, 0.9), hold=2.0)
    pl = plan(spec, TimingSpec(return_to_start=False), model)
    x = pl.sample(100.0)
    held = x.t >= pl.duration - 2.0 + 1e-9
    assert np.sum(held) >= 199
    assert np.allclose(x.q[held], [-1.0, 0.9], atol=1e-12)
    assert np.all(x.qd[held] == 0.0)
    # The step itself is the jerk-limited S-curve: it reaches the joint speed cap on the way.
    assert np.max(np.abs(x.qd)) <= pl.limits.joint_speed * (1 + 1e-9)


def test_line_repetitions_with_return_and_rest(model: RobotModel) -> None:
    timing = TimingSpec(repetitions=3, rest=1.5, return_to_start=True)
    pl = plan(Line(start=(0.3, -0.2), end=(0.6, -0.2)), timing, model)
    one = plan(Line(start=(0.3, -0.2), end=(0.6, -0.2)), TimingSpec(), model)
    single = one.pass_duration / 2
    assert pl.returns and not pl.alternates
    assert pl.duration == pytest.approx(3 * 2 * single + 2 * 1.5)
    x = pl.sample(100.0)
    assert set(np.unique(x.rep)) == {0, 1, 2}
    assert set(np.unique(x.phase)) == {PHASE_OUT, PHASE_BACK, PHASE_REST}
    assert np.allclose(x.p[-1], [0.3, -0.2], atol=1e-12)  # back at the start
    assert np.all(x.qd[x.phase == PHASE_REST] == 0.0)
    assert np.allclose(x.p[x.phase == PHASE_REST], [0.3, -0.2], atol=1e-12)
    # Continuous: no sample-to-sample jump larger than the speed cap allows.
    assert np.max(np.linalg.norm(np.diff(x.p, axis=0), axis=1)) <= 0.1 * 0.01 * (1 + 1e-6)
    # Returning half: moving back towards the start (negative x speed).
    back = x.phase == PHASE_BACK
    assert np.all(x.pd[back, 0] <= 1e-12) and np.any(x.pd[back, 0] < -0.05)
    _assert_within_limits(pl, x)


def test_open_path_without_return_goes_back_and_forth(model: RobotModel) -> None:
    timing = TimingSpec(repetitions=3, rest=0.5, return_to_start=False)
    pl = plan(Line(start=(0.3, -0.2), end=(0.6, -0.2)), timing, model)
    assert pl.alternates and not pl.returns
    x = pl.sample(50.0)
    assert np.allclose(x.p[-1], [0.6, -0.2], atol=1e-12)  # 3 passes: ends at the far end
    assert np.all(x.phase[x.rep == 1] != PHASE_OUT)
    assert np.max(np.linalg.norm(np.diff(x.p, axis=0), axis=1)) <= 0.1 * 0.02 * (1 + 1e-6)


def test_circle_repeats_without_return(model: RobotModel) -> None:
    pl = plan(Circle(centre=(0.45, 0.0), radius=0.15), TimingSpec(repetitions=2, rest=1.0), model)
    assert not pl.returns and not pl.alternates
    one = plan(Circle(centre=(0.45, 0.0), radius=0.15), TimingSpec(), model)
    assert pl.duration == pytest.approx(2 * one.duration + 1.0)
    # Cruise at the robot's 0.1 m/s for most of the way.
    x = one.sample(100.0)
    v = np.linalg.norm(x.pd, axis=1)
    assert np.max(v) == pytest.approx(0.1, rel=1e-6)
    assert np.mean(v > 0.0999) > 0.8
    # The radius is kept exactly.
    assert np.allclose(np.linalg.norm(x.p - [0.45, 0.0], axis=1), 0.15, atol=1e-12)


def test_patient_envelope_lowers_the_speed(model: RobotModel) -> None:
    env = PatientEnvelope(-1.9, 1.5, 0.0, 2.7, max_ee_speed=0.04, max_joint_speed=0.3)
    pl = plan(Circle(centre=(0.45, 0.0), radius=0.15), TimingSpec(), model, env)
    assert pl.limits.ee_speed == 0.04 and pl.limits.joint_speed == 0.3
    x = pl.sample(100.0)
    assert np.max(np.linalg.norm(x.pd, axis=1)) <= 0.04 * (1 + 1e-9)
    assert np.max(np.abs(x.qd)) <= 0.3 * (1 + TOL)


def test_polyline_stops_at_unblended_corners(model: RobotModel) -> None:
    pts = ((0.3, -0.2), (0.5, -0.2), (0.5, 0.0))
    sharp = plan(Polyline(points=pts), TimingSpec(), model)
    assert len(sharp.curves) == 2
    x = sharp.sample(1000.0)
    corner = np.argmin(np.linalg.norm(x.p - [0.5, -0.2], axis=1))
    assert np.linalg.norm(x.pd[corner]) < 1e-3
    smooth = plan(Polyline(points=pts, corner_radius=0.05), TimingSpec(), model)
    assert len(smooth.curves) == 1 and smooth.duration < sharp.duration
    y = smooth.sample(1000.0)
    mid = np.argmin(np.linalg.norm(y.p - [0.5, -0.2], axis=1))
    assert np.linalg.norm(y.pd[mid]) > 0.03  # keeps moving through the blend


def test_joint_waypoints_stop_and_dwell(model: RobotModel) -> None:
    wps = ((-1.4, 0.3), (-1.0, 0.8), (-0.6, 0.5))
    pl = plan(JointWaypoints(waypoints=wps, dwell=1.0), TimingSpec(return_to_start=False), model)
    x = pl.sample(100.0)
    at_mid = np.all(np.abs(x.q - wps[1]) < 1e-12, axis=1)
    assert np.sum(at_mid) >= 100  # 1 s dwell at 100 Hz
    assert np.allclose(x.qd[at_mid], 0.0, atol=1e-6)
    smooth = plan(JointWaypoints(waypoints=wps, interpolation="catmull_rom"), None, model)
    y = smooth.sample(1000.0)
    i = np.argmin(np.linalg.norm(y.q - wps[1], axis=1))
    assert np.linalg.norm(y.q[i] - wps[1]) < 1e-3 and np.linalg.norm(y.qd[i]) > 0.01


def test_spline_plan_passes_through_waypoints(model: RobotModel) -> None:
    wps = ((0.3, -0.3), (0.4, -0.1), (0.55, -0.15), (0.6, 0.05))
    pl = plan(Spline(waypoints=wps), TimingSpec(), model)
    x = pl.sample(1000.0)
    for w in wps:
        assert np.min(np.linalg.norm(x.p - w, axis=1)) < 1e-4  # within 0.1 mm at 1 kHz
    (curve,) = pl.curves
    assert np.allclose(curve.eval(curve.knots)[0], wps, atol=1e-12)


def test_joint_paths_also_respect_the_hand_speed(model: RobotModel) -> None:
    # A fast shoulder swing with a straight arm: the hand speed cap binds, not the joint cap.
    pl = plan(JointMinJerk(start=(-1.5, 0.3), target=(1.2, 0.3)), TimingSpec(), model)
    x = pl.sample(100.0)
    v = np.linalg.norm(x.pd, axis=1)
    assert np.max(v) == pytest.approx(0.1, rel=2e-3)
    assert np.max(np.abs(x.qd)) < model.max_joint_speed


def test_sample_rejects_bad_rates(model: RobotModel) -> None:
    pl = plan(Line(start=(0.3, -0.2), end=(0.6, -0.2)), None, model)
    for bad in (0.0, -5.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="rate_hz"):
            pl.sample(bad)


@settings(max_examples=15, deadline=None)
@given(joint_paths)
def test_start_q_is_the_first_sample(path: PathSpec) -> None:
    from controller.model.params import default_robot

    pl = _plan(path, None, default_robot())
    assert np.array_equal(pl.start_q, pl.sample(10.0).q[0])
