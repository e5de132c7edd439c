"""Exact continuous centroid of a Mamdani aggregate max_t min(alpha_t, mu_t(u)) over [lo, hi].

Piecewise-linear sets (triangles, trapezoids, shoulders): the aggregate of clipped polylines is
itself piecewise linear, and every corner of it lies in a known finite set

    {lo, hi} U {corners of each set} U {crossings of two sets} U {u : mu_s(u) = alpha_t, any s, t}

(the last set holds each set's cut corners and the points where one set's slope meets another
set's plateau). Between two consecutive points of that set the aggregate is one straight line,
so the area and first moment are integrated exactly (trapezoid for the area, the exact moment
of a line for the moment). No sampling grid is involved: the result is the continuous centroid
to rounding (the only approximation: a vertical edge, e.g. a right-angled output triangle at the
universe end, is replaced by a ramp of width 1e-12 x universe width laid outside the set's core,
an O(1e-12) effect).

Gaussian or bell sets: the aggregate is smooth between corners whose places are not all known in
closed form (a gaussian crossing a triangle). Adaptive Simpson quadrature on the area and moment
integrals, seeded with the set centres, +-k widths, cut corners and polyline corners, refines
every interval until the Richardson error estimate is below 1e-10 x universe width (area) and
the same relative bound on the moment; kinks are resolved by subdivision. Typical cost a few
hundred evaluations; accuracy ~1e-9 on the centroid (tested against scikit-fuzzy on a fine grid).

``centroid`` is the scalar pure-Python path (only the sets with alpha > 0 take part);
``centroid_array`` is the numpy path for many inputs at once (used to compile tables).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.fuzzy.membership import MembershipFunction, PiecewiseLinear

__all__ = ["OutputPlan"]

FloatArray = npt.NDArray[np.float64]
RAMP = 1e-12  # vertical edges become ramps of RAMP x universe width
QUAD_TOL = 1e-10  # adaptive Simpson tolerance, relative to the universe width
_MAX_DEPTH = 48
_MIN_DEPTH = 3
_CHUNK = 2048


def _poly_eval(xs: tuple[float, ...], ys: tuple[float, ...], x: float) -> float:
    """Polyline with strictly increasing xs, constant beyond its ends."""
    if x <= xs[0]:
        return ys[0]
    for k in range(1, len(xs)):
        if x <= xs[k]:
            x0 = xs[k - 1]
            return ys[k - 1] + (ys[k] - ys[k - 1]) * (x - x0) / (xs[k] - x0)
    return ys[-1]


def _poly_fn(xs: tuple[float, ...], ys: tuple[float, ...]) -> Callable[[float], float]:
    def f(u: float) -> float:
        return _poly_eval(xs, ys, u)

    return f


def _support(
    p: tuple[tuple[float, ...], tuple[float, ...]] | None, lo: float, hi: float
) -> tuple[float, float]:
    """[first, last] abscissa in [lo, hi] where a polyline can be > 0 (whole universe if None)."""
    if p is None:
        return (lo, hi)
    xs, ys = p
    a = lo if ys[0] > 0 else next(xs[k] for k in range(len(xs) - 1) if ys[k + 1] > 0)
    b = hi if ys[-1] > 0 else next(xs[k] for k in range(len(xs) - 1, 0, -1) if ys[k - 1] > 0)
    return (max(a, lo), min(b, hi))


def _crossings(
    a: tuple[tuple[float, ...], tuple[float, ...]],
    b: tuple[tuple[float, ...], tuple[float, ...]],
    lo: float,
    hi: float,
) -> list[float]:
    """Abscissae in (lo, hi) where two polylines cross (sign change of their difference)."""
    xs = sorted({lo, hi, *(x for x in a[0] + b[0] if lo < x < hi)})
    out = []
    d_prev = _poly_eval(*a, xs[0]) - _poly_eval(*b, xs[0])
    for x0, x1 in itertools.pairwise(xs):
        d1 = _poly_eval(*a, x1) - _poly_eval(*b, x1)
        if d_prev * d1 < 0.0:
            out.append(x0 + d_prev / (d_prev - d1) * (x1 - x0))
        d_prev = d1
    return out


class OutputPlan:
    """Precomputed geometry of one output variable's sets over its universe [lo, hi]."""

    def __init__(self, lo: float, hi: float, mfs: Sequence[MembershipFunction]) -> None:
        self.lo = float(lo)
        self.hi = float(hi)
        self.mfs = tuple(mfs)
        self.n_terms = len(self.mfs)
        self.piecewise_linear = all(isinstance(m, PiecewiseLinear) for m in self.mfs)
        delta = RAMP * (self.hi - self.lo)
        self.polys: list[tuple[tuple[float, ...], tuple[float, ...]] | None] = [
            m.ramped(delta) if isinstance(m, PiecewiseLinear) else None for m in self.mfs
        ]
        self.knots: list[tuple[float, ...]] = []
        # sloped segments (x0, y0, dx/dy, ymin, ymax) of every polyline
        self.segs: list[tuple[tuple[float, float, float, float, float], ...]] = []
        for m, p in zip(self.mfs, self.polys, strict=True):
            if p is None:
                self.knots.append(tuple(x for x in m.hints() if lo < x < hi))
                self.segs.append(())
                continue
            xs, ys = p
            self.knots.append(tuple(x for x in xs if lo < x < hi))
            segs = []
            for k in range(len(xs) - 1):
                y0, y1 = ys[k], ys[k + 1]
                if y0 != y1:
                    dxdy = (xs[k + 1] - xs[k]) / (y1 - y0)
                    segs.append((xs[k], y0, dxdy, min(y0, y1), max(y0, y1)))
            self.segs.append(tuple(segs))
        self.cross: dict[tuple[int, int], tuple[float, ...]] = {}
        for s, t in itertools.combinations(range(self.n_terms), 2):
            ps, pt = self.polys[s], self.polys[t]
            if ps is not None and pt is not None:
                self.cross[(s, t)] = tuple(_crossings(ps, pt, self.lo, self.hi))
        # (segment of set t, level of set s) pairs that can cross: a plateau at alpha_s meets
        # a slope of set t only inside the support of s
        supports = [_support(p, self.lo, self.hi) for p in self.polys]
        self._pairs: list[tuple[int, int, float, float, float, float, float]] = []
        for t, segs_t in enumerate(self.segs):
            for x0, y0, dxdy, ymin, ymax in segs_t:
                xa, xb = sorted((x0, x0 + (ymax - ymin) * abs(dxdy)))
                for s, (sa, sb) in enumerate(supports):
                    if s == t or (sa <= xb and xa <= sb):
                        self._pairs.append((t, s, x0, y0, dxdy, ymin, ymax))
        self._groups: dict[int, _Group] = {}

    # ---------------------------------------------------------------- scalar
    def centroid(self, alpha: Sequence[float]) -> float | None:
        """Centroid for cut levels ``alpha`` (one per set); None when every alpha is 0."""
        active = [t for t in range(self.n_terms) if alpha[t] > 0.0]
        if not active:
            return None
        if self.piecewise_linear:
            return self._centroid_pwl(alpha, active)
        return self._centroid_smooth(alpha, active)

    def _agg_points(self, alpha: Sequence[float], active: list[int]) -> list[float]:
        lo, hi = self.lo, self.hi
        pts = [lo, hi]
        levels = [alpha[s] for s in active]
        for t in active:
            pts.extend(self.knots[t])
            if self.polys[t] is None:
                for a in levels:
                    pts.extend(self.mfs[t].level_crossings(a))
            else:
                for x0, y0, dxdy, ymin, ymax in self.segs[t]:
                    for a in levels:
                        if ymin <= a <= ymax:
                            pts.append(x0 + (a - y0) * dxdy)
        for s, t in itertools.combinations(active, 2):
            pts.extend(self.cross.get((s, t), ()))
        return sorted(p for p in pts if lo <= p <= hi)

    def _centroid_pwl(self, alpha: Sequence[float], active: list[int]) -> float | None:
        pts = self._agg_points(alpha, active)
        funcs = [(alpha[t], *p) for t in active if (p := self.polys[t]) is not None]

        def agg(u: float) -> float:
            best = 0.0
            for a, xs, ys in funcs:
                v = _poly_eval(xs, ys, u)
                if v > a:
                    v = a
                if v > best:
                    best = v
            return best

        area = 0.0
        mom = 0.0
        x0 = pts[0]
        a0 = agg(x0)
        for x1 in pts[1:]:
            if x1 == x0:
                continue
            a1 = agg(x1)
            dx = x1 - x0
            area += dx * (a0 + a1)
            mom += dx * (x0 * (2.0 * a0 + a1) + x1 * (a0 + 2.0 * a1))
            x0, a0 = x1, a1
        if area <= 0.0:
            return None
        return mom / (3.0 * area)

    def _centroid_smooth(self, alpha: Sequence[float], active: list[int]) -> float | None:
        fs: list[tuple[float, Callable[[float], float]]] = []
        for t in active:
            p = self.polys[t]
            if p is not None:
                xs, ys = p
                fs.append((alpha[t], _poly_fn(xs, ys)))
            else:
                fs.append((alpha[t], self.mfs[t].mu))

        def agg(u: float) -> float:
            best = 0.0
            for a, f in fs:
                v = f(u)
                if v > a:
                    v = a
                if v > best:
                    best = v
            return best

        pts = sorted(set(self._agg_points(alpha, active)))
        width = self.hi - self.lo
        eps = QUAD_TOL * width
        mscale = max(abs(self.lo), abs(self.hi), width)
        area = mom = 0.0
        for a, b in itertools.pairwise(pts):
            da, dm = _simpson(agg, a, b, eps * (b - a) / width, mscale)
            area += da
            mom += dm
        if area <= 0.0:
            return None
        return mom / area

    # ------------------------------------------------------------ vectorised
    def centroid_array(self, alpha: FloatArray, default: float) -> FloatArray:
        """Centroids for cut levels ``alpha`` of shape (N, n_terms); ``default`` where no set
        fires. Exact for piecewise-linear sets; otherwise loops over the scalar path."""
        alpha = np.asarray(alpha, dtype=np.float64)
        n = alpha.shape[0]
        out = np.empty(n, dtype=np.float64)
        if not self.piecewise_linear:
            for i in range(n):
                c = self.centroid(alpha[i].tolist())
                out[i] = default if c is None else c
            return out
        # rows that fire the same sets share one candidate-point layout (few columns, few sets)
        if self.n_terms <= 62:
            keys = (alpha > 0.0).astype(np.int64) @ (np.int64(1) << np.arange(self.n_terms))
        else:  # pragma: no cover - more than 62 sets: one layout with every set
            keys = np.full(n, (1 << self.n_terms) - 1, dtype=np.int64)
        order = np.argsort(keys, kind="stable")
        sk = keys[order]
        cuts = np.flatnonzero(np.diff(sk)) + 1
        for rows in np.split(order, cuts):
            if rows.size == 0:
                continue
            key = int(keys[rows[0]])
            for start in range(0, rows.size, _CHUNK):
                r = rows[start : start + _CHUNK]
                out[r] = self._pwl_rows(alpha[r], key, default)
        return out

    def _group(self, key: int) -> _Group:
        """Candidate-point geometry for the rows whose firing sets are the bits of ``key``."""
        g = self._groups.get(key)
        if g is None:
            active = [t for t in range(self.n_terms) if key >> t & 1]
            fixed = {self.lo, self.hi}
            for t in active:
                fixed.update(self.knots[t])
            for st in itertools.combinations(active, 2):
                fixed.update(self.cross.get(st, ()))
            rows = [p for p in self._pairs if p[0] in active and p[1] in active]
            arr = np.array([r[2:] for r in rows], dtype=np.float64).reshape(-1, 5)
            polys = [
                (t, np.asarray(pp[0]), np.asarray(pp[1]))
                for t in active
                if (pp := self.polys[t]) is not None
            ]
            g = _Group(
                fixed=np.array(sorted(fixed), dtype=np.float64),
                lev=np.array([r[1] for r in rows], dtype=np.intp),
                seg=arr,
                polys=polys,
            )
            self._groups[key] = g
        return g

    def _pwl_rows(self, alpha: FloatArray, key: int, default: float) -> FloatArray:
        m = alpha.shape[0]
        if key == 0:
            return np.full(m, default)
        g = self._group(key)
        lev = alpha[:, g.lev]  # (m, pairs)
        x0s, y0s, dxdy, ymin, ymax = (g.seg[:, j] for j in range(5))
        xc = np.where((lev >= ymin) & (lev <= ymax), x0s + (lev - y0s) * dxdy, self.lo)
        pts = np.concatenate([np.broadcast_to(g.fixed, (m, g.fixed.size)), xc], axis=1)
        pts = np.sort(np.clip(pts, self.lo, self.hi), axis=1)
        agg = np.zeros_like(pts)
        for t, px, py in g.polys:
            v = np.interp(pts, px, py)
            np.maximum(agg, np.minimum(v, alpha[:, t : t + 1]), out=agg)
        x0, x1 = pts[:, :-1], pts[:, 1:]
        a0, a1 = agg[:, :-1], agg[:, 1:]
        dx = x1 - x0
        area = np.sum(dx * (a0 + a1), axis=1)
        mom = np.sum(dx * (x0 * (2.0 * a0 + a1) + x1 * (a0 + 2.0 * a1)), axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            c = mom / (3.0 * area)
        return np.where(area > 0.0, c, default)


@dataclass(frozen=True)
class _Group:
    fixed: FloatArray
    lev: npt.NDArray[np.intp]
    seg: FloatArray
    polys: list[tuple[int, FloatArray, FloatArray]]


def _simpson(
    f: Callable[[float], float], a: float, b: float, eps: float, mscale: float
) -> tuple[float, float]:
    """Adaptive Simpson on [a, b] of f (area) and u f (moment); returns (area, moment)."""
    fa, fb, fm = f(a), f(b), f(0.5 * (a + b))
    area = mom = 0.0
    stack = [(a, b, fa, fm, fb, eps, 0)]
    while stack:
        a, b, fa, fm, fb, e, depth = stack.pop()
        m = 0.5 * (a + b)
        lm, rm = 0.5 * (a + m), 0.5 * (m + b)
        flm, frm = f(lm), f(rm)
        h = b - a
        s_area = h / 6.0 * (fa + 4.0 * fm + fb)
        s_mom = h / 6.0 * (a * fa + 4.0 * m * fm + b * fb)
        l_area = h / 12.0 * (fa + 4.0 * flm + fm)
        r_area = h / 12.0 * (fm + 4.0 * frm + fb)
        l_mom = h / 12.0 * (a * fa + 4.0 * lm * flm + m * fm)
        r_mom = h / 12.0 * (m * fm + 4.0 * rm * frm + b * fb)
        err_a = l_area + r_area - s_area
        err_m = l_mom + r_mom - s_mom
        done = abs(err_a) <= 15.0 * e and abs(err_m) <= 15.0 * e * mscale
        if depth >= _MAX_DEPTH or (done and depth >= _MIN_DEPTH):
            area += l_area + r_area + err_a / 15.0
            mom += l_mom + r_mom + err_m / 15.0
        else:
            stack.append((a, m, fa, flm, fm, 0.5 * e, depth + 1))
            stack.append((m, b, fm, frm, fb, 0.5 * e, depth + 1))
    return area, mom
