"""Hypothesis strategies shared by the trajectory tests (imported as a plain module)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from controller.model.params import default_robot
from controller.trajectory import (
    Arc,
    Circle,
    JointMinJerk,
    JointStep,
    JointWaypoints,
    Line,
    Polyline,
    Spline,
    TimingSpec,
)

MODEL = default_robot()
_Q1 = st.floats(MODEL.shoulder.lower, MODEL.shoulder.upper)
_Q2 = st.floats(MODEL.elbow.lower, MODEL.elbow.upper)
_X = st.floats(0.05, 0.75)
_Y = st.floats(-0.6, 0.6)
POINT = st.tuples(_X, _Y)
JOINT = st.tuples(_Q1, _Q2)


def smooth_ok(pts: list[tuple[float, float]], min_gap: float = 5e-3) -> bool:
    """Waypoints a spline accepts: spaced, and never doubling back (turn <= 170 deg)."""
    p = np.asarray(pts)
    d = np.diff(p, axis=0)
    if np.any(np.linalg.norm(d, axis=1) <= min_gap):
        return False
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = np.sum(d[:-1] * d[1:], axis=1)
    return bool(np.all(np.abs(np.arctan2(cross, dot)) <= math.radians(169.0)))


def _far(a: tuple[float, float], b: tuple[float, float], d: float) -> bool:
    return math.dist(a, b) > d


lines = (
    st.tuples(POINT, POINT)
    .filter(lambda ab: _far(*ab, 1e-2))
    .map(lambda ab: Line(start=ab[0], end=ab[1]))
)
circles = st.builds(
    Circle,
    centre=POINT,
    radius=st.floats(0.02, 0.2),
    start_angle=st.floats(-math.pi, math.pi),
    direction=st.sampled_from(["ccw", "cw"]),
    turns=st.floats(0.25, 1.5),
)
arcs = st.tuples(
    POINT, st.floats(0.02, 0.2), st.floats(-3.0, 3.0), st.floats(0.2, 3.2), st.booleans()
).map(
    lambda a: Arc(
        centre=a[0], radius=a[1], start_angle=a[2], end_angle=a[2] + (a[3] if a[4] else -a[3])
    )
)
splines = st.tuples(
    st.lists(POINT, min_size=2, max_size=6).filter(smooth_ok),
    st.sampled_from(["catmull_rom", "natural_cubic"]),
).map(lambda a: Spline(waypoints=tuple(a[0]), method=a[1]))  # type: ignore[arg-type]
polylines = st.tuples(
    st.lists(POINT, min_size=2, max_size=5).filter(lambda p: smooth_ok(p, 1e-2)),
    st.sampled_from([0.0, 0.01, 0.05]),
).map(lambda a: Polyline(points=tuple(a[0]), corner_radius=a[1]))
joint_moves = st.tuples(JOINT, JOINT).filter(lambda ab: _far(*ab, 1e-2))
joint_steps = joint_moves.map(lambda ab: JointStep(start=ab[0], target=ab[1], hold=0.5))
joint_mj = joint_moves.map(lambda ab: JointMinJerk(start=ab[0], target=ab[1]))
joint_wps = st.tuples(
    st.lists(JOINT, min_size=2, max_size=5).filter(lambda p: smooth_ok(p, 2e-2)),
    st.sampled_from(["stop", "catmull_rom", "natural_cubic"]),
    st.sampled_from([0.0, 0.3]),
).map(lambda a: JointWaypoints(waypoints=tuple(a[0]), interpolation=a[1], dwell=a[2]))  # type: ignore[arg-type]

cartesian_paths = st.one_of(lines, circles, arcs, splines, polylines)
joint_paths = st.one_of(joint_steps, joint_mj, joint_wps)
any_path = st.one_of(cartesian_paths, joint_paths)

timings = st.builds(
    TimingSpec,
    max_ee_speed=st.floats(0.02, 0.1),
    max_ee_acceleration=st.floats(0.05, 1.0),
    max_ee_jerk=st.floats(0.2, 5.0),
    max_joint_speed=st.one_of(st.none(), st.floats(0.2, 1.0)),
    max_joint_acceleration=st.floats(0.2, 3.0),
    max_joint_jerk=st.floats(1.0, 20.0),
    profile=st.sampled_from(["auto", "s_curve", "min_jerk"]),
    repetitions=st.integers(1, 3),
    rest=st.sampled_from([0.0, 0.7]),
    return_to_start=st.booleans(),
)
