"""A lower bound on any controller's tracking error, from the twin's physics (issue 3).

``python -m controller.validation.tracking_bound [--json] [--seed N] [--quick]`` prints, for
the validate joint trajectories and the speed sweep's circle and shoulder cosines, the largest
tube half-width delta (deg) that NO valve command can keep the joint inside: the max tracking
error of every controller on that reference is at least that (docs/controllers.md, "A lower
bound on the tracking error").

The argument: suppose the joint stays within delta of its reference q_r for the whole run.
Take the couple c of the joint that must come down (the flexion couple when the arm is let
down; the extension couple for the mirror case), the other couple o, and smooth bumps
phi >= 0 on windows [a, a + w] (phi = sin^2, so phi and phi' vanish at the ends). Multiplying
the joint's equation of motion by phi and integrating by parts (int M q'' phi = int q (M phi)'',
int B q' phi = -int q (B phi)'), every term that depends on the unknown path is bounded by the
tube (|int (q - q_r) f| <= delta int |f|), so int tau phi, the actuator torque weighted by the
bump, lies in an interval computed from the reference alone.

1. **Anchors.** Over each anchor window the actuators must give at least the interval's lower
   end. Couple c's force is at most its value at the most favourable hysteresis state and
   grows with its pressure, and o pulls against it with a force >= 0: so c's pressure must
   reach some p* in the window. With c at the supply at best, o's pressure must drop to some
   m* in the window (o's force at any hysteresis state is at least a non-decreasing function
   of its pressure).
2. **Flow.** From there, u = p V^a of c (the twin's polytropic chamber) falls no faster than
   with its exhaust valve fully open from the window's start (ISO 6358 flow at the highest
   pressure u can mean inside the tube, no dead time, no PWM), and o's u rises no faster than
   with its supply valve fully open from the regulated supply. So c's pressure at t is at
   least pi(t) = u_lo(t) / V_max(t)^a - p_atm (V_max: the largest volume inside the tube at t;
   the compression of a lengthening muscle is therefore counted only as far as the tube forces
   it) and o's at most its mirror. Every anchor's bound holds at once: pi(t) is the largest of
   them, o's bound the smallest.
3. **Test.** Over each test window the actuators may give at most the interval's upper end,
   while c at >= pi(t) against o at <= its bound (hysteresis favourable, anywhere in the tube)
   gives at least a computable torque. When that is more, no path inside the tube exists: the
   max error is > delta.

The bound is the largest delta with a contradiction (bisection; windows start on a 0.1 s grid,
widths ``ANCHOR_WIDTHS`` / ``TEST_WIDTHS``). It is sound but not tight: delta = 0 is
contradicted only where even an exact track is out of reach, and the freedom the tube leaves
(accelerations, both hysteresis states, friction anywhere in [-tau_c, tau_c]) is large.

Assumptions (stated with every figure): the other joint follows its own reference exactly
(its motion enters as known inertial and Coriolis terms); the muscles' viscous terms act
linearly (a couple bounded from above is taut: it carries the arm); the patient is the passive
preset (no reflexes or voluntary torque); the end stops are not reached. A test checks the
argument on a path the twin itself drove with its valves saturated: no contradiction there.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from functools import partial
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view

from controller.model import units
from controller.model.params import default_robot
from controller.plant import layout as lay
from controller.plant.human import passive_torque
from controller.plant.mechanics import dynamics
from controller.plant.muscle import couple_volume, elastic_pressure
from controller.plant.pack import Packed, pack
from controller.plant.params import TwinParams
from controller.plant.patient import patient_preset
from controller.plant.valves import mass_flow
from controller.validation.experiments import experiments, sweep_experiments
from controller.validation.references import Reference

__all__ = [
    "ANCHOR_WIDTHS",
    "TEST_WIDTHS",
    "TrackingBound",
    "TubeProblem",
    "force_high",
    "force_low",
    "tracking_bound",
    "tracking_bound_report",
]

FloatArray = npt.NDArray[np.float64]

#: Window widths searched, s.
ANCHOR_WIDTHS = (0.3, 0.6, 1.2)
TEST_WIDTHS = (0.3, 0.6, 1.2, 2.4)
_STEP = 0.1  # window start grid, s
_NTUBE = 7  # samples across the tube for the min / max over it


def _bump(t: FloatArray, a: float, w: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """phi = sin^2(pi (t - a) / w) on [a, a + w] (0 outside), phi', phi''."""
    s = np.clip((t - a) / w, 0.0, 1.0)
    on = (t >= a) & (t <= a + w)
    k = math.pi / w
    phi = np.where(on, np.sin(math.pi * s) ** 2, 0.0)
    d1 = np.where(on, k * np.sin(2.0 * math.pi * s), 0.0)
    d2 = np.where(on, 2.0 * k * k * np.cos(2.0 * math.pi * s), 0.0)
    return phi, d1, d2


@dataclass(frozen=True, slots=True)
class TrackingBound:
    """The bound for one reference and joint: ``delta_deg`` (the max error of any controller
    is above it; 0 = no contradiction found even for an exact track), the couple that must
    come down (``couple``), the test window that gives the contradiction (s) and the starts
    (s) of the anchors whose bounds on the two couples' pressures bind at its start (NaN:
    the trivial bound, 0 or the supply)."""

    name: str
    joint: str
    delta_deg: float
    couple: str
    test_s: tuple[float, float] | None
    anchors_s: tuple[float, float] | None


def force_high(
    ea: FloatArray, pel: FloatArray, sp: FloatArray, mu: float, pg: FloatArray
) -> FloatArray:
    """An upper bound (N) on a taut couple's force plus its viscous term n c_v x' at gauge
    pressure pg, any hysteresis state (the twin's couple_force; ``ea`` = n eta A, ``sp`` = n x
    the fibre spring): non-decreasing in pg."""
    out: FloatArray = ea * (np.maximum(pg - pel, 0.0) + mu * pg) + sp
    return out


def force_low(
    ea: FloatArray, pel: FloatArray, sp: FloatArray, mu: float, pg: FloatArray
) -> FloatArray:
    """A lower bound (N) on a couple's force plus n c_v x' at ANY gauge pressure >= pg, any
    hysteresis state: eta A (p - p_el)+ - mu eta A p is lowest at p_el below it, so it is
    taken at max(pg, p_el): non-decreasing in pg."""
    pp = np.maximum(pg, pel)
    out: FloatArray = ea * (np.maximum(pp - pel, 0.0) - mu * pp) + sp
    return out


def _weighted(
    force: Callable[..., FloatArray],
    mu: float,
    arrays: tuple[FloatArray, FloatArray, FloatArray],
    highest: bool,
    ph: FloatArray,
    scale: float,
    pg: FloatArray,
) -> FloatArray:
    """scale x int F phi per anchor window: F = ``force`` (force_high / force_low) of the
    couple's per-window samples ``arrays`` (n eta A, p_el, spring; (A, K, T)) at one pressure
    per anchor ``pg`` (A,), its largest (``highest``) or least value over the tube."""
    f = force(*arrays, mu, pg[:, None, None])
    out: FloatArray = (f.max(axis=2) if highest else f.min(axis=2)) @ ph
    return scale * out


class _Chamber:
    """Couple c's u = p V^a bounds step by step along a tube (volumes ``vol`` (N, T), m^3):
    the fastest venting (exhaust valve fully open: the flow at the highest pressure u can mean,
    i.e. at the step's smallest volume) and the fastest filling (supply valve fully open, from
    the regulated supply: the flow at the lowest pressure, the largest volume), each rate taken
    at the step's start, where it is largest (the flow grows with p when venting, falls when
    filling, and u moves away from there)."""

    def __init__(self, prob: TubeProblem, c: int, vol: FloatArray) -> None:
        p = prob.pk.p
        a = prob.a
        vmin, vmax = vol.min(axis=1), vol.max(axis=1)
        self.v_lo = np.minimum(vmin[:-1], vmin[1:]) ** a  # V^a per step k -> k + 1
        self.v_hi = np.maximum(vmax[:-1], vmax[1:]) ** a
        lo, hi = np.minimum(vmin[:-1], vmin[1:]), np.maximum(vmax[:-1], vmax[1:])
        pw = np.maximum(lo ** (a - 1.0), hi ** (a - 1.0)) * prob.dt
        rt = float(p[lay.P_RGAS] * p[lay.P_TS])
        self.k_out = rt * float(p[lay.P_AOUT]) * pw
        self.k_in = rt * float(p[lay.P_AIN]) * pw
        self.vmax_a = vmax**a  # at each sample: for the pressure bounds
        self.vmin_a = vmin**a
        self.prob, self.c = prob, c
        self.patm, self.ps_abs = prob.patm, prob.ps + prob.patm

    def vent(self, u: FloatArray, k: int) -> FloatArray:
        f = self.prob.flow(self.c, u / self.v_lo[k], supply=False)
        out: FloatArray = np.maximum(u - self.k_out[k] * f, self.patm * self.v_lo[k])
        return out

    def fill(self, u: FloatArray, k: int) -> FloatArray:
        f = self.prob.flow(self.c, u / self.v_hi[k], supply=True)
        out: FloatArray = np.minimum(u + self.k_in[k] * f, self.ps_abs * self.v_hi[k])
        return out

    def p_low(self, u: FloatArray, k: int) -> FloatArray:
        """The lowest gauge pressure u can mean at sample k (the largest volume)."""
        out: FloatArray = np.maximum(u / self.vmax_a[k] - self.patm, 0.0)
        return out

    def p_high(self, u: FloatArray, k: int) -> FloatArray:
        out: FloatArray = np.maximum(u / self.vmin_a[k] - self.patm, 0.0)
        return out


class TubeProblem:
    """The twin's joint ``joint`` along ``ref`` (the other joint on its reference), with the
    terms of the weak-form argument precomputed (module docstring)."""

    def __init__(self, pk: Packed, ref: Reference, joint: int) -> None:
        self.pk = pk
        p = pk.p
        self.j = j = joint
        o = 1 - j
        self.t = ref.t
        self.dt = float(ref.t[1] - ref.t[0])
        self.ref = ref
        n = ref.t.size
        self.r = float(p[lay.P_R])
        self.nm = float(p[lay.P_NMC])
        self.patm = float(p[lay.P_PATM])
        self.ps = float(p[lay.P_PREG] - p[lay.P_PATM])
        self.a = float(p[lay.P_AVOL])
        self.tc = float(p[lay.P_TC + j])
        self.human = bool(p[lay.P_HON] > 0.5)
        # tau_j = m(t) q_j'' + beta(t) q_j' + static(q_j, t) + lin q_j' + friction, with
        # m = M_jj, beta the Coriolis coefficient of q_j' and static the rest (gravity, the
        # other joint's inertial and velocity terms, the patient's static passive torque):
        # the other joint on its reference, so each is a known function of t (and of q_j).
        self.m = np.empty(n)
        self.beta = np.empty(n)
        self._k = np.empty(n)  # the static part at the reference, minus its gravity
        for i in range(n):
            q = ref.q[i]
            v = ref.qd[i].copy()
            v[j] = 0.0
            mm, bias0 = self._mass_bias(q, v)
            v[j] = 1.0
            _, bias1 = self._mass_bias(q, v)
            self.m[i] = mm[j, j]
            self.beta[i] = bias1[j] - bias0[j]  # exact: the bias is affine in q_j'
            self._k[i] = mm[j, o] * ref.qdd[i, o] + bias0[j] - self._gravity(q)
        self.lin = float(p[lay.P_BJ + j]) + (float(p[lay.P_BH + j]) if self.human else 0.0)
        self.qdd = np.gradient(np.gradient(ref.q[:, j], self.dt), self.dt)
        self.qd = np.gradient(ref.q[:, j], self.dt)
        self.dm = np.gradient(self.m, self.dt)
        self.ddm = np.gradient(self.dm, self.dt)
        # each couple's valve mass flows at full duty, kg/s (exhaust to the atmosphere,
        # supply from the regulated supply) on a grid of absolute chamber pressures
        kt = math.sqrt(float(p[lay.P_T0] / p[lay.P_TS]))
        self._pgrid = np.linspace(self.patm, 2.0 * float(p[lay.P_PREG]), 4001)
        self._qout = {
            c: np.array(
                [
                    mass_flow(
                        float(p[lay.P_VC + 2 * c + 1]),
                        float(p[lay.P_VB + 2 * c + 1]),
                        float(p[lay.P_BLAM]),
                        float(p[lay.P_VM]),
                        float(pa),
                        self.patm,
                        float(p[lay.P_RHO0]),
                        kt,
                    )
                    for pa in self._pgrid
                ]
            )
            for c in (2 * j, 2 * j + 1)
        }
        ps_abs = float(p[lay.P_PREG])
        self._qin = {
            c: np.array(
                [
                    mass_flow(
                        float(p[lay.P_VC + 2 * c]),
                        float(p[lay.P_VB + 2 * c]),
                        float(p[lay.P_BLAM]),
                        float(p[lay.P_VM]),
                        ps_abs,
                        float(pa),
                        float(p[lay.P_RHO0]),
                        kt,
                    )
                    for pa in self._pgrid
                ]
            )
            for c in (2 * j, 2 * j + 1)
        }

    def _mass_bias(self, q: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """M(q) and the bias h(q, v) + G(q) of tau = M q'' + bias (from the twin's forward
        dynamics, as limits._required_torque)."""
        p = self.pk.p
        a0 = np.array(dynamics(p, float(q[0]), float(q[1]), float(v[0]), float(v[1]), 0.0, 0.0))
        cols = []
        for e0, e1 in ((1.0, 0.0), (0.0, 1.0)):
            a1 = np.array(dynamics(p, float(q[0]), float(q[1]), float(v[0]), float(v[1]), e0, e1))
            cols.append(a1 - a0)
        mm = np.linalg.inv(np.column_stack(cols))
        return mm, -(mm @ a0)

    def _gravity(self, q: FloatArray) -> float:
        _, g = self._mass_bias(q, np.zeros(2))
        return float(g[self.j])

    # ------------------------------------------------------------------ tube samples
    def tube(self, delta: float) -> FloatArray:
        p = self.pk.p
        qt = self.ref.q[:, self.j, None] + delta * np.linspace(-1.0, 1.0, _NTUBE)[None, :]
        # inside the stops (beyond them the stops only push back towards the reference)
        return np.clip(qt, float(p[lay.P_QLO + self.j]), float(p[lay.P_QHI + self.j]))

    def _static(self, qt: FloatArray) -> FloatArray:
        """The static part of tau_j at each tube sample (N, T), N m."""
        p = self.pk.p
        out = np.empty(qt.shape)
        for (i, s), qj in np.ndenumerate(qt):
            q = self.ref.q[i].copy()
            q[self.j] = qj
            g = self._gravity(q) + float(self._k[i])
            if self.human:
                g += float(passive_torque(p, self.j, float(qj), 0.0))
            out[i, s] = g
        return out

    def muscle(
        self, c: int, qt: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Per tube sample of couple c: n eta A (m^2), p_el (Pa), n x the fibre spring force
        (N, >= 0), the couple volume (m^3)."""
        p = self.pk.p
        ea = np.empty(qt.shape)
        pel = np.empty(qt.shape)
        spring = np.empty(qt.shape)
        vol = np.empty(qt.shape)
        for idx, qj in np.ndenumerate(qt):
            x = float(p[lay.P_X0 + c] + p[lay.P_XSIGN + c] * self.r * qj)
            v, area = couple_volume(p, self.pk.tab, c, x)
            ea[idx] = self.nm * float(p[lay.P_ETA + c]) * area
            pel[idx] = elastic_pressure(p, c, x)
            spring[idx] = -self.nm * float(p[lay.P_KF + c]) * x if x < 0.0 else 0.0
            vol[idx] = v
        return ea, pel, spring, vol

    # ------------------------------------------------------------------ the argument
    def flow(self, c: int, p_abs: FloatArray, supply: bool) -> FloatArray:
        """Upper bound on couple c's valve mass flow at full duty (kg/s) at chamber pressures
        ``p_abs``: the exhaust flow is non-decreasing in p (the grid point above), the supply
        flow non-increasing (the grid point below)."""
        g = self._pgrid
        if supply:
            k = np.clip(np.searchsorted(g, p_abs, side="right") - 1, 0, g.size - 1)
            return self._qin[c][k]
        k = np.clip(np.searchsorted(g, p_abs), 0, g.size - 1)
        return self._qout[c][k]

    def _bump(self, w: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        return _bump(np.arange(round(w / self.dt) + 1, dtype=np.float64) * self.dt, 0.0, w)

    def _corr(self, f: FloatArray, k: FloatArray) -> FloatArray:
        out: FloatArray = np.correlate(f, k, mode="valid") * self.dt
        return out

    def _motion(
        self, delta: float, s: float, b: FloatArray, st: FloatArray, w: float, sign: float
    ) -> FloatArray:
        """Bound (sign +1: upper, -1: lower) on int s tau phi over every window of width w
        (index: its first sample) from the motion inside the tube: the reference's part plus
        sign x delta x the tube's slack (|int (q - q_r) f| <= delta int |f|). ``b``: the
        coefficient of q_j' (with s folded in), ``st``: the static part's bound over the tube
        (of s x static, the lower or upper one)."""
        ph, d1, d2 = self._bump(w)
        corr = self._corr
        base = corr(s * self.m * self.qdd + b * self.qd + st + sign * self.tc, ph)
        slack = corr(np.abs(self.ddm), ph) + 2.0 * corr(np.abs(self.dm), np.abs(d1))
        slack += corr(np.abs(self.m), np.abs(d2)) + corr(np.abs(np.gradient(b, self.dt)), ph)
        slack += corr(np.abs(b), np.abs(d1))
        out: FloatArray = base + sign * delta * slack
        return out

    def torque_bounds(self, delta: float, w: float) -> tuple[FloatArray, FloatArray]:
        """Bounds (N m s) on int tau_j phi, the joint's actuator torque weighted by the bump of
        width w (s) starting at each sample, for any path inside the tube of ``delta`` (rad):
        the motion side of the argument alone."""
        stat = self._static(self.tube(delta))
        b = self.beta + self.lin
        lo = self._motion(delta, 1.0, b, stat.min(axis=1), w, -1.0)
        hi = self._motion(delta, 1.0, b, stat.max(axis=1), w, 1.0)
        return lo, hi

    def pressure_bounds(
        self, delta: float, c: int, k0: int, p0: float
    ) -> tuple[FloatArray, FloatArray]:
        """Couple c's gauge pressure from sample k0 on (Pa), given p0 there, is at least the
        first array (its exhaust fully open) and at most the second (its supply fully open),
        for any valve command and any path inside the tube of ``delta``."""
        vol = self.muscle(c, self.tube(delta))[3]
        ch = _Chamber(self, c, vol)
        u = np.array([(p0 + self.patm) * float(vol[k0].min()) ** self.a])
        w = np.array([(p0 + self.patm) * float(vol[k0].max()) ** self.a])
        n = self.t.size
        lo, hi = np.empty(n - k0), np.empty(n - k0)
        for k in range(k0, n):
            lo[k - k0] = float(ch.p_low(u, k)[0])
            hi[k - k0] = float(ch.p_high(w, k)[0])
            if k < n - 1:
                u, w = ch.vent(u, k), ch.fill(w, k)
        return lo, hi

    def contradiction(
        self, delta: float, flexion: bool
    ) -> tuple[float, float, float, float] | None:
        """A test window (a, w) and the starts of the anchors that bound the two couples at
        its start (s), proving that no path stays within ``delta`` (rad) of the reference
        while the flexion (``flexion``) or the extension couple must come down; None when no
        searched window does (module docstring)."""
        p = self.pk.p
        j = self.j
        c, o = (2 * j, 2 * j + 1) if flexion else (2 * j + 1, 2 * j)
        s = 1.0 if flexion else -1.0
        mu_c, mu_o = float(p[lay.P_MUH + c]), float(p[lay.P_MUH + o])
        qt = self.tube(delta)
        stat = s * self._static(qt)
        st_lo, st_hi = stat.min(axis=1), stat.max(axis=1)
        ea_c, pel_c, sp_c, vol_c = self.muscle(c, qt)
        ea_o, pel_o, sp_o, vol_o = self.muscle(o, qt)
        r = self.r
        dt = self.dt
        n = self.t.size
        ps = self.ps
        patm = self.patm
        a = self.a

        h, g = force_high, force_low

        # coefficients of q_j' on the motion side, with s folded in: s (beta + lin) and the
        # muscles' viscous forces -c_v x' (x' = s r q' for c, -s r q' for o) moved across
        cvr = r * r * self.nm
        cv_c, cv_o = float(p[lay.P_CV + c]), float(p[lay.P_CV + o])
        b_both = s * (self.beta + self.lin + cvr * (cv_c + cv_o))
        b_c = s * (self.beta + self.lin + cvr * cv_c)
        bump, corr = self._bump, self._corr

        def motion(b: FloatArray, st: FloatArray, w: float, sign: float) -> FloatArray:
            return self._motion(delta, s, b, st, w, sign)

        ch_c, ch_o = _Chamber(self, c, vol_c), _Chamber(self, o, vol_o)
        step = max(1, round(_STEP / dt))
        # pi(t): a lower bound on couple c's gauge pressure; hi_o(t): an upper bound on o's.
        # Each anchor gives one valid after its window; all hold at once: max / min of them.
        pi = np.zeros(n)
        pi_from = np.full(n, math.nan)
        hi_o = np.full(n, ps)
        hi_from = np.full(n, math.nan)
        for w0 in ANCHOR_WIDTHS:
            ph0 = bump(w0)[0]
            k0 = ph0.size
            starts = np.arange(0, n - k0 + 1, step)
            need = motion(b_c, st_lo, w0, -1.0)[starts]  # int s tau phi0 >= need
            cap = motion(b_both, st_lo, w0, -1.0)[starts]

            def windows(
                x: FloatArray, k0: int = k0, at: npt.NDArray[np.intp] = starts
            ) -> FloatArray:
                out: FloatArray = sliding_window_view(x, k0, axis=0)[at].transpose(
                    0, 2, 1
                )  # (A, K, T)
                return out

            def anchored(
                force: Callable[..., FloatArray],
                mu: float,
                arrays: tuple[FloatArray, FloatArray, FloatArray],
                high: bool,
                ph0: FloatArray = ph0,
            ) -> Callable[[FloatArray], FloatArray]:
                ea, pel, sp = (windows(x) for x in arrays)
                return partial(_weighted, force, mu, (ea, pel, sp), high, ph0, r * dt)

            # int r max_tube h_c(P) phi0 and int r min_tube g_o(m) phi0, per anchor
            f_c = anchored(h, mu_c, (ea_c, pel_c, sp_c), True)
            f_o = anchored(g, mu_o, (ea_o, pel_o, sp_o), False)

            # anchor of c: sup of its pressure over the window >= p_star
            lo_c = np.zeros(starts.size)
            hi_c = np.full(starts.size, ps)
            beyond = f_c(hi_c) < need
            if beyond.any():  # the supply cannot give what the tube needs: ruled out
                i = int(starts[int(np.argmax(beyond))])
                return (float(self.t[i]), w0, float(self.t[i]), float(self.t[i]))
            # anchor of o: c at the supply at best, so o's inf over the window <= m_hat
            room = f_c(np.full(starts.size, ps)) - cap  # int r g_o(p_o) phi0 <= room
            lo_o = np.zeros(starts.size)
            hi_oa = np.full(starts.size, ps)
            for _ in range(40):
                mid = 0.5 * (lo_c + hi_c)
                ok = f_c(mid) >= need
                hi_c = np.where(ok, mid, hi_c)
                lo_c = np.where(ok, lo_c, mid)
                mid = 0.5 * (lo_o + hi_oa)
                ok = f_o(mid) <= room
                lo_o = np.where(ok, mid, lo_o)
                hi_oa = np.where(ok, hi_oa, mid)
            anchored_c = f_c(np.zeros(starts.size)) < need  # else no pressure was needed
            # u = p V^a at the anchor's start; then venting (c) / filling (o) at full duty
            vmin_c = sliding_window_view(vol_c.min(axis=1), k0)[starts].min(axis=1)
            vmax_o = sliding_window_view(vol_o.max(axis=1), k0)[starts].max(axis=1)
            u_c = (lo_c + patm) * vmin_c**a
            u_o = (lo_o + patm) * vmax_o**a
            ends = starts + k0 - 1
            for k in range(int(starts[0]), n):
                on = starts <= k
                done = ends <= k
                if done.any():
                    pc = ch_c.p_low(u_c[done & anchored_c], k)
                    if pc.size:
                        best = int(np.argmax(pc))
                        if pc[best] > pi[k]:
                            pi[k] = pc[best]
                            pi_from[k] = float(self.t[starts[done & anchored_c][best]])
                    po = ch_o.p_high(u_o[done], k)
                    best = int(np.argmin(po))
                    if po[best] < hi_o[k]:
                        hi_o[k] = po[best]
                        hi_from[k] = float(self.t[starts[done][best]])
                if k == n - 1:
                    break
                u_c[on] = ch_c.vent(u_c[on], k)  # c venting, o filling as fast as they can
                u_o[on] = ch_o.fill(u_o[on], k)
        # the least s tau the couples can give, anywhere in the tube
        act = r * (
            g(ea_c, pel_c, sp_c, mu_c, pi[:, None]).min(axis=1)
            - h(ea_o, pel_o, sp_o, mu_o, np.minimum(hi_o, ps)[:, None]).max(axis=1)
        )
        for w in TEST_WIDTHS:
            ph = bump(w)[0]
            allow = motion(b_both, st_hi, w, 1.0)
            got = corr(act, ph)
            bad = np.nonzero(got > allow)[0]
            if bad.size:
                i = int(bad[0])
                return (float(self.t[i]), w, float(pi_from[i]), float(hi_from[i]))
        return None


def tracking_bound(
    pk: Packed, ref: Reference, joint: int, name: str = "", tol: float = units.deg(0.02)
) -> TrackingBound:
    """The largest tube half-width (within ``tol`` rad, searched up to 10 deg) that the
    argument rules out for ``joint`` along ``ref`` (module docstring)."""
    prob = TubeProblem(pk, ref, joint)
    best: tuple[float, str, tuple[float, float, float, float] | None] = (0.0, "none", None)
    for flexion in (True, False):
        wins = prob.contradiction(0.0, flexion)
        if wins is None:
            continue
        lo, hi = 0.0, units.deg(10.0)
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            got = prob.contradiction(mid, flexion)
            if got is None:
                hi = mid
            else:
                lo, wins = mid, got
        if best[2] is None or lo > best[0]:
            best = (lo, "flexion" if flexion else "extension", wins)
    delta, couple, wins = best
    return TrackingBound(
        name=name,
        joint="shoulder" if joint == 0 else "elbow",
        delta_deg=units.to_deg(delta),
        couple=couple,
        test_s=None if wins is None else (wins[0], wins[0] + wins[1]),
        anchors_s=None if wins is None else (wins[2], wins[3]),
    )


# ---------------------------------------------------------------- report
#: The validate trajectories and sweep runs the report covers (experiment key, joint): the
#: joint trajectories of ``pneumarm validate`` and the sweep's circle and shoulder cosines.
_SWEEP_SPEEDS = (0.03, 0.04, 0.06, 0.08, 0.1)
_SWEEP_PERIODS = (40.0, 30.0, 20.0, 10.0)


def _cases(quick: bool, rate_hz: float) -> list[tuple[str, Reference, int, str]]:
    """(name, reference, joint, goal kind) of every reference the report bounds."""
    model = default_robot()
    out: list[tuple[str, Reference, int, str]] = []
    if quick:
        from controller.validation.references import joint_track_reference

        q0 = np.array([units.deg(-90.0), units.deg(10.0)])
        ref = joint_track_reference(q0, 0, units.deg(40.0), 10.0, 1, rate_hz, settle=1.0)
        return [("track_shoulder_10s_rest (quick)", ref, 0, "track")]
    for ex in experiments(model, rate_hz):
        if ex.kind == "track":
            j = 0 if ex.key.startswith("track_shoulder") else 1
            out.append((f"{ex.key}: {ex.detail}", ex.reference, j, "track"))
    for ex in sweep_experiments(model, rate_hz, speeds=_SWEEP_SPEEDS, periods=_SWEEP_PERIODS):
        if ex.key.startswith("sweep_circle"):
            for j in (0, 1):
                out.append((ex.key, ex.reference, j, "circle"))
        elif ex.key.startswith("sweep_track_shoulder"):
            out.append((ex.key, ex.reference, 0, "track"))
    return out


def _reach(ref: Reference, joint: int) -> float:
    """The largest distance (m) from the shoulder to the hand along ``ref``: an error of
    delta at ``joint`` with the other joint on its path moves the hand by at least
    2 d sin(delta / 2), d the distance from that joint to the hand (its smallest value)."""
    model = default_robot()
    q = ref.q
    if joint == 1:
        return float(model.l2)
    x = model.l1 * np.cos(q[:, 0]) + model.l2 * np.cos(q[:, 0] + q[:, 1])
    y = model.l1 * np.sin(q[:, 0]) + model.l2 * np.sin(q[:, 0] + q[:, 1])
    return float(np.min(np.hypot(x, y)))


def tracking_bound_report(
    seed: int = 1, quick: bool = False, rate_hz: float = 100.0
) -> dict[str, Any]:
    """Bounds for the validate trajectories and the sweep's circle and shoulder cosines on
    the twin of ``seed`` (0 = nominal) with the passive 80 kg patient."""
    params = TwinParams.nominal() if seed == 0 else TwinParams.sample(seed)
    pk = pack(params, patient_preset("passive-80kg"))
    rows = []
    for name, ref, joint, kind in _cases(quick, rate_hz):
        b = tracking_bound(pk, ref, joint, name=name)
        row = asdict(b)
        row["kind"] = kind
        if kind == "circle":
            d = _reach(ref, joint)
            row["hand_mm_if_other_exact"] = round(
                2e3 * d * math.sin(units.deg(b.delta_deg) / 2.0), 2
            )
        rows.append(row)
    return {"seed": seed, "patient": "passive-80kg", "rate_hz": rate_hz, "bounds": rows}


def render_tracking_bound(rep: dict[str, Any]) -> str:
    lines = [
        f"Lower bound on any controller's max tracking error, twin seed {rep['seed']}, "
        f"{rep['patient']} (docs/controllers.md, 'A lower bound on the tracking error')",
        f"{'reference':<58} {'joint':<9} {'bound, deg':>10}  couple     test window (s)",
    ]
    for r in rep["bounds"]:
        win = "-" if r["test_s"] is None else f"{r['test_s'][0]:.1f}-{r['test_s'][1]:.1f}"
        extra = (
            f"  (hand >= {r['hand_mm_if_other_exact']:.1f} mm, other joint exact)"
            if "hand_mm_if_other_exact" in r
            else ""
        )
        lines.append(
            f"{r['name'][:58]:<58} {r['joint']:<9} {r['delta_deg']:>10.2f}  {r['couple']:<10} "
            f"{win}{extra}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m controller.validation.tracking_bound", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--seed", type=int, default=1, help="twin seed (0 = nominal); default 1")
    ap.add_argument("--quick", action="store_true", help="one short reference (tests)")
    ap.add_argument("--rate", type=float, default=100.0, help="reference sampling, Hz")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rep = tracking_bound_report(args.seed, args.quick, args.rate)
    print(json.dumps(rep, indent=2) if args.json else render_tracking_bound(rep))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
