"""Path geometry: arc-length parameterisation, derivatives, splines through their waypoints,
blended polylines; time laws: bounds and end conditions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from controller.trajectory.errors import TrajectoryError
from controller.trajectory.paths import LineArcCurve, SplineCurve, blended_polyline
from controller.trajectory.timelaw import DoubleS, MinJerk

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _waypoints(n_min: int = 2, n_max: int = 12) -> st.SearchStrategy[np.ndarray]:
    pt = st.tuples(st.floats(0.1, 0.7), st.floats(-0.4, 0.4))
    return st.lists(pt, min_size=n_min, max_size=n_max).map(np.array).filter(_smooth_ok)


def _smooth_ok(p: np.ndarray, closed: bool = False) -> bool:
    """Waypoints a spline accepts: spaced, and never doubling back (turn <= 170 deg)."""
    q = np.vstack((p, p[:2])) if closed else p
    d = np.diff(q, axis=0)
    if np.any(np.linalg.norm(d, axis=1) <= 5e-3):
        return False
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = np.sum(d[:-1] * d[1:], axis=1)
    return bool(np.all(np.abs(np.arctan2(cross, dot)) <= math.radians(170.0)))


def _spline(pts: np.ndarray, method: str = "catmull_rom", closed: bool = False) -> SplineCurve:
    """A random spline, discarding the rare near-cusp ones the constructor refuses."""
    try:
        return SplineCurve(pts, method, closed)
    except TrajectoryError as exc:
        assert "turns too sharply" in str(exc)
        assume(False)
        raise


def _check_derivatives(curve: LineArcCurve | SplineCurve, tol1: float, tol2: float) -> None:
    s = np.linspace(0.0, curve.length, 401)[1:-1]
    h = 1e-6
    _, d1, d2 = curve.eval(s)
    pa, d1a, d2a = curve.eval(s + h)
    pb, d1b, d2b = curve.eval(s - h)
    assert np.allclose(np.linalg.norm(d1, axis=1), 1.0, atol=1e-9)
    assert np.max(np.abs((pa - pb) / (2 * h) - d1)) < tol1
    # Skip samples straddling a curvature jump (C1 curves: knots, line/arc junctions).
    jump = np.linalg.norm(d2a - d2b, axis=1) > 1e-3 * (1.0 + np.linalg.norm(d2, axis=1))
    assert np.mean(jump) < 0.5  # most samples are checked
    err2 = np.linalg.norm((d1a - d1b) / (2 * h) - d2, axis=1)[~jump]
    assert np.max(err2) < tol2 * max(1.0, float(np.max(np.linalg.norm(d2, axis=1))))


def test_circle_closed_form() -> None:
    c = LineArcCurve([("arc", np.array([0.45, 0.0]), 0.15, 0.0, 2 * math.pi)])
    assert c.length == pytest.approx(2 * math.pi * 0.15)
    assert c.closed
    p, d1, d2 = c.eval(np.linspace(0, c.length, 50))
    assert np.allclose(np.linalg.norm(p - [0.45, 0.0], axis=1), 0.15)
    assert np.allclose(np.linalg.norm(d2, axis=1), 1 / 0.15)  # curvature 1/r
    # Counter-clockwise: the tangent at angle 0 points up.
    assert np.allclose(d1[0], [0.0, 1.0])
    cw = LineArcCurve([("arc", np.array([0.45, 0.0]), 0.15, 0.0, -2 * math.pi)])
    assert np.allclose(cw.eval(np.array([0.0]))[1][0], [0.0, -1.0])
    _check_derivatives(c, 1e-6, 1e-4)


@SETTINGS
@given(_waypoints(), st.sampled_from(["catmull_rom", "natural_cubic"]))
def test_spline_passes_through_waypoints(pts: np.ndarray, method: str) -> None:
    c = _spline(pts, method)
    p, _, _ = c.eval(c.knots)
    assert np.max(np.abs(p - pts)) < 1e-9
    assert c.knots[0] == 0.0 and c.knots[-1] == pytest.approx(c.length)
    # Arc length is at least the chord length through the waypoints.
    assert c.length >= np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)) - 1e-9


@SETTINGS
@given(_waypoints(3, 8), st.sampled_from(["catmull_rom", "natural_cubic"]), st.booleans())
def test_spline_derivatives(pts: np.ndarray, method: str, closed: bool) -> None:
    if closed and not _smooth_ok(pts, closed=True):
        return
    c = _spline(pts, method, closed)
    _check_derivatives(c, 1e-4, 1e-2)
    if closed:
        assert c.closed
        _, d1, _ = c.eval(np.array([0.0, c.length]))
        assert np.allclose(d1[0], d1[1], atol=1e-6)  # C1 across the seam


def _segments_intersect(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
        return float((p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]))

    return (cross(a, b, c) * cross(a, b, d) < 0) and (cross(c, d, a) * cross(c, d, b) < 0)


@SETTINGS
@given(_waypoints(3, 7))
def test_centripetal_catmull_rom_has_no_loops_within_segments(pts: np.ndarray) -> None:
    c = _spline(pts, "catmull_rom")
    for k in range(len(c.knots) - 1):
        s = np.linspace(c.knots[k], c.knots[k + 1], 60)
        poly = c.eval(s)[0]
        for i in range(len(poly) - 1):
            for j in range(i + 2, len(poly) - 1):
                assert not _segments_intersect(poly[i], poly[i + 1], poly[j], poly[j + 1])


def test_catmull_rom_hairpin_no_overshoot_loop() -> None:
    # Uneven spacing with a sharp turn: uniform Catmull-Rom forms a loop here; centripetal not.
    pts = np.array([[0.3, 0.0], [0.5, 0.0], [0.51, 0.01], [0.3, 0.02]])
    c = SplineCurve(pts, "catmull_rom")
    s = np.linspace(c.knots[1], c.knots[2], 400)
    p = c.eval(s)[0]
    # Stays within a small neighbourhood of the short middle chord.
    assert np.max(np.linalg.norm(p - pts[1], axis=1)) < 0.03


def test_blended_polyline_is_tangent_continuous_and_near_corners() -> None:
    pts = np.array([[0.3, 0.0], [0.5, 0.0], [0.5, 0.2], [0.3, 0.25]])
    curves = blended_polyline(pts, 0.03)
    assert len(curves) == 1
    c = curves[0]
    s = np.linspace(0, c.length, 20001)
    _, d1, d2 = c.eval(s)
    assert np.max(np.linalg.norm(np.diff(d1, axis=0), axis=1)) < 1e-2  # no tangent jump
    assert np.max(np.linalg.norm(d2, axis=1)) == pytest.approx(1 / 0.03, rel=1e-6)
    # The blend passes within r (1/cos(phi/2) - 1) of each corner, never through it.
    p = c.eval(s)[0]
    d = np.min(np.linalg.norm(p - pts[1], axis=1))
    assert 0.0 < d <= 0.03 * (1 / math.cos(math.pi / 4) - 1) + 1e-6
    assert np.allclose(c.eval(np.array([0.0, c.length]))[0], pts[[0, -1]])
    _check_derivatives(c, 1e-4, 1e-3)


def test_unblended_polyline_stops_at_corners_only() -> None:
    pts = np.array([[0.3, 0.0], [0.4, 0.0], [0.5, 0.0], [0.5, 0.2]])
    curves = blended_polyline(pts, 0.0)
    assert [round(c.length, 9) for c in curves] == [0.2, 0.2]  # collinear vertex merged
    assert np.allclose(curves[0].knots, [0.0, 0.1, 0.2])


def test_blend_shrinks_on_short_segments() -> None:
    pts = np.array([[0.3, 0.0], [0.32, 0.0], [0.32, 0.02]])
    (c,) = blended_polyline(pts, 0.1)
    r = 1.0 / np.max(np.linalg.norm(c.eval(np.linspace(0, c.length, 2001))[2], axis=1))
    assert r == pytest.approx(0.01, rel=1e-3)  # half of the 20 mm segments


@settings(max_examples=200, deadline=None)
@given(st.floats(1e-4, 3.0), st.floats(0.01, 1.0), st.floats(0.01, 5.0), st.floats(0.05, 50.0))
def test_double_s_respects_its_bounds(length: float, v: float, a: float, j: float) -> None:
    law = DoubleS(length, v, a, j)
    t = np.linspace(0.0, law.duration, 20001)
    s, sd, sdd, sddd = law.eval(t)
    assert s[0] == 0.0 and s[-1] == length
    assert np.all(np.diff(s) >= -1e-12)
    assert np.max(sd) <= v * (1 + 1e-9)
    assert np.max(np.abs(sdd)) <= a * (1 + 1e-9)
    assert np.max(np.abs(sddd)) <= j * (1 + 1e-9)
    assert sd[0] == 0.0 and sdd[0] == 0.0 and sd[-1] == 0.0 and sdd[-1] == 0.0
    # Consistent derivatives (finite differences of s and sd).
    dt = t[1] - t[0]
    assert np.max(np.abs(np.gradient(s, dt) - sd)) < 1e-3 * v + 2 * a * dt
    # Time scaling: k times slower, same path.
    k = 1.7
    slow = law.scaled(k)
    assert slow.duration == pytest.approx(k * law.duration, rel=1e-9)
    s2 = slow.eval(t * k)[0]
    assert np.allclose(s2, s, atol=1e-9 * length + 1e-12)


def test_double_s_reaches_cruise_speed_on_long_paths() -> None:
    law = DoubleS(1.0, 0.1, 0.25, 1.0)
    sd = law.eval(np.linspace(0, law.duration, 10001))[1]
    assert np.max(sd) == pytest.approx(0.1)
    assert law.duration == pytest.approx(1.0 / 0.1 + 0.25 / 1.0 + 0.1 / 0.25)  # L/v + Ta


def test_min_jerk_ends_at_rest() -> None:
    law = MinJerk(0.3, 2.0)
    s, sd, sdd, _ = law.eval(np.array([0.0, 1.0, 2.0]))
    assert s.tolist() == pytest.approx([0.0, 0.15, 0.3])
    assert sd[0] == sd[2] == 0.0 and sdd[0] == sdd[2] == 0.0
    assert sd[1] == pytest.approx(1.875 * 0.3 / 2.0)


def test_near_cusp_spline_is_refused() -> None:
    # A natural cubic through waypoints that almost double back forms a near-cusp.
    pts = np.array([[0.25, 0.0], [0.625, 0.0], [0.5, -0.0625], [0.21875, 0.0], [0.125, 0.5],
                    [0.09375, 0.0]])  # fmt: skip
    with pytest.raises(TrajectoryError, match="turns too sharply near waypoint 4") as err:
        SplineCurve(pts, "natural_cubic")
    assert err.value.field == "waypoints"
    # Centripetal Catmull-Rom through the same points is fine (no cusps by construction).
    assert SplineCurve(pts, "catmull_rom").min_radius > 2e-4
