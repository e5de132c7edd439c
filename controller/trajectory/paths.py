"""Path geometry: planar curves parameterised by arc length.

A :class:`Curve` maps arc length ``s`` in [0, length] to a point of the plane and gives the first
and second derivatives with respect to ``s``. The plane is either the Cartesian sagittal plane
(points in m, ``s`` in m) or joint space (points ``(theta1, theta2)`` in rad, ``s`` the
Euclidean joint-space path length in rad). Curves know nothing about time or the robot.

Two concrete curves cover every primitive:

- :class:`LineArcCurve`: a chain of straight segments and circular arcs (lines, circles, arcs,
  polylines with blended corners, straight joint-space moves), evaluated in closed form;
- :class:`SplineCurve`: a piecewise cubic through waypoints (centripetal Catmull-Rom, C1; or a
  natural / periodic cubic by chord length, C2), re-parameterised by arc length through a fine
  table and a cubic Hermite inverse, so that ``|dp/ds| = 1`` and it passes exactly through the
  waypoints at ``knots``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from controller.trajectory.errors import TrajectoryError

__all__ = ["Curve", "LineArcCurve", "SplineCurve", "blended_polyline", "polyline_pieces"]

FloatArray = npt.NDArray[np.float64]

# Sub-intervals per spline segment in the arc-length table (at most _TABLE_MAX nodes in all),
# and Gauss-Legendre nodes in each.
_TABLE_PER_SEGMENT = 64
_TABLE_MAX = 200_000
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
# Blends smaller than this are not worth it: the hand stops at the corner instead, m or rad.
MIN_BLEND_RADIUS = 1e-3
# A spline turning tighter than this has (nearly) a cusp: it is rejected, m or rad.
MIN_SPLINE_RADIUS = 2e-4


class Curve(ABC):
    """A planar curve parameterised by arc length. ``knots`` are the arc lengths of the
    primitive's defining points (waypoints, polyline vertices, ends), shape (K,)."""

    length: float
    knots: FloatArray
    #: Arc lengths where the time law must look closely (knots, curvature peaks), (F,).
    features: FloatArray
    #: Smallest radius of curvature (m or rad; inf for straight paths) and where it is.
    min_radius: float = math.inf
    min_radius_at: float = 0.0

    @abstractmethod
    def eval(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Point, d/ds and d2/ds2 at arc lengths ``s`` (N,) -> three (N, 2) arrays. ``s`` is
        clipped to [0, length]."""

    def point(self, s: float) -> FloatArray:
        """The point at arc length ``s``, shape (2,)."""
        out: FloatArray = self.eval(np.array([s], dtype=np.float64))[0][0]
        return out

    @property
    def start(self) -> FloatArray:
        return self.point(0.0)

    @property
    def end(self) -> FloatArray:
        return self.point(self.length)

    @property
    def closed(self) -> bool:
        """True when the curve ends where it starts (within 1e-6)."""
        return bool(np.linalg.norm(self.end - self.start) < 1e-6)


class LineArcCurve(Curve):
    """A tangent-or-not chain of straight segments and circular arcs.

    Built from pieces ``("line", a, b)`` (from point a to point b) and
    ``("arc", centre, radius, start_angle, sweep)`` (sweep > 0 counter-clockwise).
    """

    def __init__(self, pieces: list[tuple[object, ...]], knots: FloatArray | None = None) -> None:
        if not pieces:
            raise TrajectoryError("a path needs at least one segment")
        n = len(pieces)
        self._is_arc = np.zeros(n, dtype=bool)
        self._a = np.zeros((n, 2))  # line start / arc centre
        self._u = np.zeros((n, 2))  # line unit direction
        self._r = np.ones(n)
        self._a0 = np.zeros(n)
        self._sgn = np.ones(n)
        lengths = np.zeros(n)
        for i, pc in enumerate(pieces):
            if pc[0] == "line":
                a = np.asarray(pc[1], dtype=np.float64)
                b = np.asarray(pc[2], dtype=np.float64)
                d = float(np.linalg.norm(b - a))
                if d <= 0.0:
                    raise TrajectoryError(f"segment {i} has zero length")
                self._a[i], self._u[i], lengths[i] = a, (b - a) / d, d
            else:
                c = np.asarray(pc[1], dtype=np.float64)
                r, a0, sweep = float(pc[2]), float(pc[3]), float(pc[4])  # type: ignore[arg-type]
                if r <= 0.0 or sweep == 0.0:
                    raise TrajectoryError(f"arc {i} has zero length")
                self._is_arc[i] = True
                self._a[i], self._r[i], self._a0[i] = c, r, a0
                self._sgn[i] = 1.0 if sweep > 0 else -1.0
                lengths[i] = r * abs(sweep)
        self._s0 = np.concatenate(([0.0], np.cumsum(lengths)[:-1]))
        self.length = float(np.sum(lengths))
        self.knots = (
            np.concatenate((self._s0, [self.length])) if knots is None else np.asarray(knots)
        )
        self.features = np.unique(np.concatenate((self.knots, self._s0, [self.length])))
        if np.any(self._is_arc):
            k = int(np.argmin(np.where(self._is_arc, self._r, np.inf)))
            self.min_radius, self.min_radius_at = float(self._r[k]), float(self._s0[k])

    def eval(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        i = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self._s0) - 1)
        ds = s - self._s0[i]
        arc = self._is_arc[i][:, None]
        r = self._r[i]
        ang = self._a0[i] + self._sgn[i] * ds / r
        cs = np.stack((np.cos(ang), np.sin(ang)), axis=-1)
        tangent = self._sgn[i][:, None] * np.stack((-cs[:, 1], cs[:, 0]), axis=-1)
        p_arc = self._a[i] + r[:, None] * cs
        p_line = self._a[i] + self._u[i] * ds[:, None]
        p = np.where(arc, p_arc, p_line)
        d1 = np.where(arc, tangent, self._u[i])
        d2 = np.where(arc, -cs / r[:, None], 0.0)
        return p, d1, d2


def polyline_pieces(points: FloatArray) -> list[tuple[object, ...]]:
    """Straight pieces through ``points`` (K, 2)."""
    return [("line", points[i], points[i + 1]) for i in range(len(points) - 1)]


def blended_polyline(points: FloatArray, radius: float) -> list[LineArcCurve]:
    """Polyline through ``points`` (K, 2) with corners rounded by arcs of at most ``radius``.

    A corner's blend is shrunk so that neighbouring blends use at most half of each segment;
    corners whose blend would be smaller than :data:`MIN_BLEND_RADIUS` (or ``radius`` = 0) are
    stops: the polyline is split there into separate curves, each travelled rest-to-rest.
    Collinear vertices need neither. Knots of each curve are the arc lengths of its vertices
    (for blended corners, of the arc's midpoint).
    """
    pts = np.asarray(points, dtype=np.float64)
    seg = np.diff(pts, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    u = seg / seg_len[:, None]
    curves: list[LineArcCurve] = []
    pieces: list[tuple[object, ...]] = []
    vertex_s: list[float] = [0.0]
    s_acc = 0.0
    cur = pts[0]
    for k in range(1, len(pts) - 1):
        u1, u2 = u[k - 1], u[k]
        phi = math.atan2(u1[0] * u2[1] - u1[1] * u2[0], float(u1 @ u2))
        if abs(phi) < 1e-6:  # collinear: pass straight through
            vertex_s.append(s_acc + float(np.linalg.norm(pts[k] - cur)))
            continue
        tan_half = math.tan(abs(phi) / 2.0)
        d_max = 0.5 * min(seg_len[k - 1], seg_len[k])
        r_eff = min(radius, d_max / tan_half) if tan_half > 0 else 0.0
        if abs(phi) > math.pi - 1e-3 or r_eff < MIN_BLEND_RADIUS:
            pieces.append(("line", cur, pts[k]))
            s_acc += float(np.linalg.norm(pts[k] - cur))
            vertex_s.append(s_acc)
            curves.append(LineArcCurve(pieces, np.array(vertex_s)))
            pieces, vertex_s, s_acc, cur = [], [0.0], 0.0, pts[k]
            continue
        d = r_eff * tan_half
        t1 = pts[k] - d * u1
        t2 = pts[k] + d * u2
        sgn = 1.0 if phi > 0 else -1.0
        normal = sgn * np.array([-u1[1], u1[0]])
        centre = t1 + r_eff * normal
        a0 = math.atan2(t1[1] - centre[1], t1[0] - centre[0])
        if np.linalg.norm(t1 - cur) > 1e-12:
            pieces.append(("line", cur, t1))
            s_acc += float(np.linalg.norm(t1 - cur))
        pieces.append(("arc", centre, r_eff, a0, phi))
        vertex_s.append(s_acc + r_eff * abs(phi) / 2.0)
        s_acc += r_eff * abs(phi)
        cur = t2
    pieces.append(("line", cur, pts[-1]))
    s_acc += float(np.linalg.norm(pts[-1] - cur))
    vertex_s.append(s_acc)
    curves.append(LineArcCurve(pieces, np.array(vertex_s)))
    return curves


class SplineCurve(Curve):
    """Smooth interpolating spline through ``waypoints`` (K, 2), K >= 2, arc-length
    parameterised.

    ``method``: ``catmull_rom`` (centripetal, alpha = 0.5; C1) or ``natural_cubic`` (chord
    length; C2; periodic when ``closed``). ``closed`` joins the last waypoint back to the first
    smoothly.
    """

    def __init__(
        self,
        waypoints: FloatArray,
        method: str = "catmull_rom",
        closed: bool = False,
        min_radius: float = MIN_SPLINE_RADIUS,
    ) -> None:
        pts = np.asarray(waypoints, dtype=np.float64)
        if closed:
            pts = np.vstack((pts, pts[:1]))
        chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(chords <= 0.0):
            raise TrajectoryError("consecutive waypoints coincide", "waypoints")
        if method == "catmull_rom":
            d = np.sqrt(chords)  # centripetal knot intervals
            u = np.concatenate(([0.0], np.cumsum(d)))
            m = _catmull_rom_tangents(pts, d, closed)
            self._pp = CubicHermiteSpline(u, pts, m, axis=0)
        elif method == "natural_cubic":
            u = np.concatenate(([0.0], np.cumsum(chords)))
            bc = "periodic" if closed else "natural"
            self._pp = CubicSpline(u, pts, axis=0, bc_type=bc)
        else:
            raise TrajectoryError(f"unknown spline method {method!r}", "method")
        self._d1 = self._pp.derivative(1)
        self._d2 = self._pp.derivative(2)
        # Arc-length table: nodes at every knot plus sub-intervals, lengths by Gauss-Legendre.
        nseg = len(u) - 1
        per = int(min(_TABLE_PER_SEGMENT, max(16, _TABLE_MAX // nseg)))
        sub = np.linspace(0.0, 1.0, per + 1)
        un = (u[:-1, None] + np.diff(u)[:, None] * sub[None, :-1]).ravel()
        un = np.concatenate((un, u[-1:]))
        h = np.diff(un)
        xq = un[:-1, None] + h[:, None] * (_GL_X[None, :] + 1.0) / 2.0
        speed_q = np.linalg.norm(np.asarray(self._d1(xq.ravel())), axis=-1).reshape(xq.shape)
        if float(np.min(speed_q)) < 1e-6 * float(np.mean(speed_q)):
            raise TrajectoryError(
                "the spline has a cusp (it stops and turns back); use a polyline there",
                "waypoints",
            )
        seg_len = (speed_q @ _GL_W) * h / 2.0
        sn = np.concatenate(([0.0], np.cumsum(seg_len)))
        speed_n = np.maximum(np.linalg.norm(np.asarray(self._d1(un)), axis=-1), 1e-12)
        self._un, self._sn, self._dun = un, sn, 1.0 / speed_n
        self.length = float(sn[-1])
        self.knots = sn[::per].copy()
        assert len(self.knots) == nseg + 1
        self.waypoints = pts
        # Curvature peaks sit where |dp/du| is smallest: the roots of d|p_u|^2/du per segment.
        crit = _speed_minima(np.asarray(self._d1.c), u)
        uc = np.concatenate((un, crit))
        d1c = np.asarray(self._d1(uc))
        d2c = np.asarray(self._d2(uc))
        sp = np.maximum(np.linalg.norm(d1c, axis=-1), 1e-100)
        kappa = np.abs(d1c[:, 0] * d2c[:, 1] - d1c[:, 1] * d2c[:, 0]) / sp**3
        k = int(np.argmax(kappa))
        s_crit = np.interp(crit, un, sn) if crit.size else crit
        self.features = np.unique(np.concatenate((self.knots, s_crit)))
        self.min_radius = float(1.0 / kappa[k]) if kappa[k] > 1e-12 else math.inf
        self.min_radius_at = float(np.interp(uc[k], un, sn))
        if self.min_radius < min_radius:
            wp = int(np.argmin(np.abs(self.knots - self.min_radius_at)))
            raise TrajectoryError(
                f"the spline turns too sharply near waypoint {wp} (radius"
                f" {self.min_radius * 1e3:.3g} mm, at least {min_radius * 1e3:g} mm is needed):"
                " move the waypoints apart, or use a polyline, which stops at its corners",
                "waypoints",
            )

    def _u_of_s(self, s: FloatArray) -> FloatArray:
        """Inverse of the arc-length function: a cubic Hermite guess from the table (exact at
        the nodes), refined by one Newton step on the Gauss-Legendre arc length."""
        sn, un, dun = self._sn, self._un, self._dun
        i = np.clip(np.searchsorted(sn, s, side="right") - 1, 0, len(sn) - 2)
        h = sn[i + 1] - sn[i]
        t = (s - sn[i]) / h
        t2, t3 = t * t, t * t * t
        u = (
            (2 * t3 - 3 * t2 + 1) * un[i]
            + (t3 - 2 * t2 + t) * h * dun[i]
            + (-2 * t3 + 3 * t2) * un[i + 1]
            + (t3 - t2) * h * dun[i + 1]
        )
        u = np.clip(u, un[i], un[i + 1])
        du = u - un[i]
        xq = un[i][:, None] + du[:, None] * (_GL_X[None, :] + 1.0) / 2.0
        sp = np.linalg.norm(np.asarray(self._d1(xq.ravel())), axis=-1).reshape(xq.shape)
        s_u = sn[i] + (sp @ _GL_W) * du / 2.0
        speed = np.maximum(np.linalg.norm(np.asarray(self._d1(u)), axis=-1), 1e-12)
        out: FloatArray = np.clip(u - (s_u - s) / speed, un[i], un[i + 1])
        return out

    def eval(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        u = self._u_of_s(s)
        p = np.asarray(self._pp(u), dtype=np.float64)
        du = np.asarray(self._d1(u), dtype=np.float64)
        ddu = np.asarray(self._d2(u), dtype=np.float64)
        speed = np.maximum(np.linalg.norm(du, axis=-1), 1e-12)[:, None]
        t = du / speed
        d2 = (ddu - np.sum(ddu * t, axis=-1, keepdims=True) * t) / speed**2
        return p, t, d2


def _catmull_rom_tangents(pts: FloatArray, d: FloatArray, closed: bool) -> FloatArray:
    """Tangents dp/du of the non-uniform (centripetal) Catmull-Rom spline at each point.

    With knot intervals d[i] between points i and i+1, the tangent at an interior point is
    (P_i - P_{i-1})/d_{i-1} - (P_{i+1} - P_{i-1})/(d_{i-1} + d_i) + (P_{i+1} - P_i)/d_i.
    Open ends use a reflected phantom point (P_-1 = 2 P_0 - P_1), which gives the chord
    direction there; closed curves wrap around.
    """
    n = len(pts)
    m = np.zeros_like(pts)
    for i in range(n):
        if 0 < i < n - 1:
            pm, p0, pp, dm, dp = pts[i - 1], pts[i], pts[i + 1], d[i - 1], d[i]
        elif closed:  # pts[-1] == pts[0]
            pm, p0, pp, dm, dp = pts[n - 2], pts[0], pts[1], d[n - 2], d[0]
        elif i == 0:
            p0, pp, dp = pts[0], pts[1], d[0]
            pm, dm = 2 * p0 - pp, dp
        else:
            pm, p0, dm = pts[n - 2], pts[n - 1], d[n - 2]
            pp, dp = 2 * p0 - pm, dm
        m[i] = (p0 - pm) / dm - (pp - pm) / (dm + dp) + (pp - p0) / dp
    return m


def _speed_minima(c: FloatArray, u: FloatArray) -> FloatArray:
    """Parameters where |dp/du|^2 is stationary, inside each segment of a piecewise quadratic
    dp/du with coefficients ``c`` (3, nseg, 2) (highest power first, local variable) on knots
    ``u`` (nseg + 1,)."""
    a, b, cc = c[0], c[1], c[2]  # (nseg, 2) each
    # d/dx of sum_dim (a x^2 + b x + c)^2 = 4a^2 x^3 + 6ab x^2 + 2(b^2 + 2ac) x + 2bc
    coef = np.stack(
        (
            np.sum(4 * a * a, axis=1),
            np.sum(6 * a * b, axis=1),
            np.sum(2 * (b * b + 2 * a * cc), axis=1),
            np.sum(2 * b * cc, axis=1),
        ),
        axis=1,
    )
    out: list[float] = []
    h = np.diff(u)
    for i in range(len(h)):
        co = coef[i]
        nz = np.flatnonzero(np.abs(co) > 1e-300)
        if nz.size == 0 or nz[0] == 3:
            continue
        for r in np.roots(co[nz[0] :]):
            if abs(r.imag) < 1e-12 and 0.0 < r.real < h[i]:
                out.append(float(u[i] + r.real))
    return np.array(out, dtype=np.float64)
