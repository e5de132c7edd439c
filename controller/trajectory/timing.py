"""Time parameterisation: from a path spec and its timing to a :class:`PlannedTrajectory`.

Each curve of the geometry (:mod:`controller.trajectory.geometry`) gets a rest-to-rest time law
s(t) (:mod:`controller.trajectory.timelaw`). The law is fitted to every limit at once:

- end-effector speed |dp/dt| <= v, acceleration |d2p/dt2| <= a (tangential and centripetal),
  jerk along the path |d3s/dt3| <= j (Cartesian paths);
- joint speeds |dq_i/dt| <= qd and accelerations |d2q_i/dt2| <= qdd (through the inverse
  Jacobian for Cartesian paths), joint-space path jerk <= the joint jerk cap (joint paths).

The fit evaluates the limits on a fine grid of the curve and slows the profile down uniformly
(time scaling by k divides speeds by k, accelerations by k^2, jerks by k^3) until the
tightest point is at its limit; the jerk-limited S-curve is first re-shaped (cruise speed,
acceleration, jerk) so that only the binding limit slows it. Joint limits are not applied
within :data:`PLAN_SINGULAR_MARGIN` of a singularity or outside the workspace (the feasibility
check reports those regions instead of the planner stretching the whole exercise).

The fit is numerical (a fine grid refined around curvature peaks, knots and the law's
breakpoints); the property tests find sampled values within 0.2 % of the limits. The speed
profile has one shape per curve, so a single tight turn slows the whole curve.

The limits are the smallest of the timing caps, the robot's and the patient's envelope.
Cartesian paths follow the elbow branch of their start point and never switch. Everything
is evaluated in closed form, so sampling at any rate gives the same values at the same times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.kinematics.planar import ik_batch
from controller.kinematics.workspace import singularity_distance
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.trajectory.errors import TrajectoryError
from controller.trajectory.geometry import Geometry, Profile, Space, build_geometry
from controller.trajectory.mapping import PathPoints, cartesian_path, joint_path
from controller.trajectory.paths import Curve
from controller.trajectory.spec import ExerciseSpec, PathSpec, TimingSpec
from controller.trajectory.timelaw import DoubleS, MinJerk, TimeLaw

__all__ = [
    "PLAN_SINGULAR_MARGIN",
    "JointSamples",
    "JointState",
    "Limits",
    "PlannedTrajectory",
    "effective_limits",
    "plan",
]

FloatArray = npt.NDArray[np.float64]

#: Joint limits are not used to time the path closer than this to a singularity, rad (5 deg).
PLAN_SINGULAR_MARGIN = math.radians(5.0)
# The fit applies them a little closer, so that samples just outside the margin (between the
# fit's grid points) are covered too.
_FIT_SINGULAR_MARGIN = math.radians(4.5)
_MARGIN = 1e-3  # relative head-room the fit leaves when it stretches a law
_GRID_MIN, _GRID_MAX = 1001, 40001
_GRID_DT = 0.01  # s: the fit's grid is at least this fine in time (up to _GRID_MAX points)
_CURVE_SHARE = 0.8  # of the acceleration limit the cruise speed may use on curves
_TIGHT_RADIUS = 0.01  # m or rad: a plan note says the path turns tightly
_REFINE_PEAKS, _REFINE_POINTS = 64, 65  # local maxima refined per ratio, points across each
_RES = {"cartesian": 2e-4, "joint": 5e-4}  # grid step along the curve, m or rad

PHASE_OUT, PHASE_BACK, PHASE_REST = 0, 1, 2


@dataclass(frozen=True, slots=True)
class Limits:
    """The limits a plan respects (SI): end effector m/s, m/s^2, m/s^3; joints rad/s, rad/s^2,
    rad/s^3 (jerk: along the path)."""

    ee_speed: float
    ee_acceleration: float
    ee_jerk: float
    joint_speed: float
    joint_acceleration: float
    joint_jerk: float


def effective_limits(
    timing: TimingSpec, model: RobotModel, envelope: PatientEnvelope | None = None
) -> Limits:
    """The smaller of each timing cap and the robot's (and the patient's) limit."""
    v = min(timing.max_ee_speed, model.max_ee_speed)
    qd = model.max_joint_speed
    if timing.max_joint_speed is not None:
        qd = min(qd, timing.max_joint_speed)
    if envelope is not None:
        v = min(v, envelope.max_ee_speed)
        if envelope.max_joint_speed is not None:
            qd = min(qd, envelope.max_joint_speed)
    return Limits(
        v,
        timing.max_ee_acceleration,
        timing.max_ee_jerk,
        qd,
        timing.max_joint_acceleration,
        timing.max_joint_jerk,
    )


@dataclass(frozen=True, slots=True)
class JointSamples:
    """A trajectory sampled at N times.

    t (N,) s; q, qd, qdd (N, 2) rad, rad/s, rad/s^2 (shoulder, elbow; docs/conventions.md);
    p, pd, pdd (N, 2) m, m/s, m/s^2: the hand reference in the sagittal frame (for Cartesian
    paths the path point itself, even where unreachable; for joint paths FK of q);
    rep (N,) repetition index from 0; phase (N,) 0 = outbound, 1 = back towards the start
    (the return, or a backwards repetition), 2 = rest between repetitions.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    p: FloatArray
    pd: FloatArray
    pdd: FloatArray
    rep: npt.NDArray[np.int32]
    phase: npt.NDArray[np.int8]

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass(frozen=True, slots=True)
class JointState:
    """The trajectory at one time: arrays of shape (2,), units as :class:`JointSamples`."""

    t: float
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    p: FloatArray
    pd: FloatArray
    pdd: FloatArray
    rep: int
    phase: int


def _points(
    curve: Curve, space: Space, branch: int, model: RobotModel, s: FloatArray
) -> PathPoints:
    x, x1, x2 = curve.eval(s)
    if space == "cartesian":
        return cartesian_path(x, x1, x2, model, branch)
    return joint_path(x, x1, x2, model)


def _times_of(
    law: TimeLaw, s_target: FloatArray, t: FloatArray, s: FloatArray, sd: FloatArray
) -> FloatArray:
    """Times at which the law reaches arc lengths ``s_target`` (interpolation on the table
    (t, s), then Newton steps)."""
    if s_target.size == 0:
        return s_target
    tk = np.interp(s_target, s, t)
    for _ in range(3):
        sk, sdk, _, _ = law.eval(tk)
        step = np.where(sdk > 1e-12, (sk - s_target) / np.maximum(sdk, 1e-12), 0.0)
        tk = np.clip(tk - step, 0.0, law.duration)
    return tk


def _ratio_arrays(
    law: TimeLaw,
    curve: Curve,
    space: Space,
    branch: int,
    model: RobotModel,
    lim: Limits,
    t: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per-sample (speed, acceleration, jerk, velocity-product acceleration) ratios of value to
    limit at times ``t`` (N,), each the max over the end effector and both joints. The last is
    the acceleration the path's curvature alone demands at that speed (p'' sd^2, q'' sd^2)."""
    s, sd, sdd, sddd = law.eval(t)
    pp = _points(curve, space, branch, model, s)
    sdc, sddc = sd[:, None], sdd[:, None]
    rv = np.linalg.norm(pp.p1, axis=1) * np.abs(sd) / lim.ee_speed
    ra = np.linalg.norm(pp.p2 * sdc**2 + pp.p1 * sddc, axis=1) / lim.ee_acceleration
    v_j = np.max(np.abs(pp.q1) * np.abs(sdc), axis=1) / lim.joint_speed
    a_j = np.max(np.abs(pp.q2 * sdc**2 + pp.q1 * sddc), axis=1) / lim.joint_acceleration
    rn = np.linalg.norm(pp.p2, axis=1) * sd**2 / lim.ee_acceleration
    n_j = np.max(np.abs(pp.q2), axis=1) * sd**2 / lim.joint_acceleration
    if space == "cartesian":
        ok = pp.reachable & (singularity_distance(pp.q) >= _FIT_SINGULAR_MARGIN)
        rv = np.where(ok, np.maximum(rv, v_j), rv)
        ra = np.where(ok, np.maximum(ra, a_j), ra)
        rn = np.where(ok, np.maximum(rn, n_j), rn)
        rj = np.abs(sddd) * np.linalg.norm(pp.p1, axis=1) / lim.ee_jerk
    else:
        rv, ra, rn = np.maximum(rv, v_j), np.maximum(ra, a_j), np.maximum(rn, n_j)
        rj = np.abs(sddd) * np.max(np.abs(pp.q1), axis=1) / lim.joint_jerk
    return rv, ra, rj, rn


def _ratios(
    law: TimeLaw, curve: Curve, space: Space, branch: int, model: RobotModel, lim: Limits
) -> tuple[float, float, float, float]:
    """(speed, acceleration, jerk, velocity-product acceleration) ratios of peak value to
    limit along the law (see :func:`_ratio_arrays`).

    Evaluated on a fine time grid plus the times of the curve's features (knots and curvature
    peaks), then refined around them and the largest local maxima so that narrow peaks
    (tight turns of a spline) are not missed between grid points."""
    res = _RES[space]
    n = int(min(max(curve.length / res, law.duration / _GRID_DT, _GRID_MIN), _GRID_MAX))
    t = np.linspace(0.0, law.duration, n)
    s, sd, _, _ = law.eval(t)
    tk = _times_of(law, curve.features[1:-1], t, s, sd)
    tb = law.breakpoints
    t = np.unique(np.concatenate((t, tk, tb)))
    arrays = _ratio_arrays(law, curve, space, branch, model, lim, t)
    # Refine around: the law's breakpoints (its acceleration peaks), the curve's features
    # (tight turns of splines peak next to their waypoints) where either ratio is at least
    # half its maximum, and the largest local maxima of the speed and acceleration ratios.
    fi = np.searchsorted(t, tk)
    big = np.zeros(fi.shape, dtype=bool)
    for r in arrays[:2]:
        big |= r[fi] >= 0.5 * float(np.max(r))
    centres: list[npt.NDArray[np.intp]] = [fi[big], np.searchsorted(t, tb)]
    for r in arrays[:2]:
        interior = np.flatnonzero((r[1:-1] >= r[:-2]) & (r[1:-1] >= r[2:])) + 1
        interior = interior[r[interior] >= 0.5 * float(np.max(r))]
        centres.append(interior[np.argsort(r[interior])[-_REFINE_PEAKS:]])
        centres.append(np.array([int(np.argmax(r))]))
    idx = np.unique(np.concatenate(centres).astype(np.int64))
    lo = t[np.clip(idx - 1, 0, len(t) - 1)]
    hi = t[np.clip(idx + 1, 0, len(t) - 1)]
    frac = np.linspace(0.0, 1.0, _REFINE_POINTS)
    tf = (lo[:, None] + (hi - lo)[:, None] * frac[None, :]).ravel()
    fine = _ratio_arrays(law, curve, space, branch, model, lim, tf)
    rv, ra, rj, rn = (
        max(float(np.max(c)), float(np.max(f))) for c, f in zip(arrays, fine, strict=True)
    )
    return rv, ra, rj, rn


def _fit(
    curve: Curve,
    space: Space,
    branch: int,
    model: RobotModel,
    lim: Limits,
    profile: Profile,
    min_duration: float | None,
) -> tuple[TimeLaw, list[str]]:
    """The fastest law of this ``profile`` on ``curve`` within ``lim`` (and at least
    ``min_duration`` long)."""
    notes: list[str] = []
    big_l = curve.length
    law: TimeLaw
    if profile == "min_jerk":
        rv, ra, rj, _ = _ratios(MinJerk(big_l, 1.0), curve, space, branch, model, lim)
        dur = max(rv, math.sqrt(ra), rj ** (1.0 / 3.0)) * (1.0 + _MARGIN)
        law = MinJerk(big_l, dur)
    else:
        if space == "cartesian":
            v, a, j = lim.ee_speed, lim.ee_acceleration, lim.ee_jerk
        else:
            v, a, j = lim.joint_speed, lim.joint_acceleration, lim.joint_jerk
        law = DoubleS(big_l, v, a, j)
        # Re-shape: the cruise speed answers the speed limits and the curvature's share of the
        # acceleration (kept to _CURVE_SHARE of the limit so that speeding up and slowing
        # down keep some); the acceleration and jerk of the S-curve answer the rest.
        for _ in range(5):
            rv, ra, rj, rn = _ratios(law, curve, space, branch, model, lim)
            if rv <= 1.0 and ra <= 1.0 and rj <= 1.0:
                break
            kv = max(rv, math.sqrt(rn / _CURVE_SHARE) if ra > 1.0 else 0.0)
            if kv > 1.0:
                v = v / (kv * (1.0 + _MARGIN)) if kv > rv else v / kv
            elif ra > 1.0:
                a = a / (ra * (1.0 + _MARGIN))
            j = j / (rj * (1.0 + _MARGIN)) if rj > 1.0 else j
            law = DoubleS(big_l, v, a, j)
        rv, ra, rj, _ = _ratios(law, curve, space, branch, model, lim)
        k = max(rv, math.sqrt(ra), rj ** (1.0 / 3.0))
        if k > 1.0:
            law = law.scaled(k * (1.0 + _MARGIN))
    if min_duration is not None:
        if min_duration >= law.duration:
            law = law.scaled(min_duration / law.duration)
        else:
            notes.append(
                f"duration lengthened from {min_duration:.2f} s to {law.duration:.2f} s"
                " to stay within the speed, acceleration and jerk limits"
            )
    return law, notes


class PlannedTrajectory:
    """A timed trajectory: one pass of the geometry (curves rest-to-rest, dwells, final hold),
    optionally a return along the same path, repeated with rests.

    Attributes: ``spec``, ``timing``, ``limits`` (:class:`Limits` it respects), ``space``
    ("cartesian" or "joint"), ``branch`` (+1 elbow-flexion branch, -1 the other; Cartesian
    paths only), ``curves``, ``duration`` (s), ``pass_duration`` (one repetition's motion, s),
    ``returns`` / ``alternates`` (how an open path repeats), ``notes`` (plain-English remarks).
    """

    def __init__(
        self,
        spec: PathSpec,
        timing: TimingSpec,
        model: RobotModel,
        geometry: Geometry,
        laws: list[TimeLaw],
        limits: Limits,
        branch: int,
        notes: list[str],
    ) -> None:
        self.spec, self.timing, self.model, self.limits = spec, timing, model, limits
        self.space: Space = geometry.space
        self.branch = branch
        self.curves = geometry.curves
        self.notes = tuple(notes)
        self._laws = laws
        # Segments of one forward pass: (start time, law index or -1 for a dwell).
        starts: list[float] = []
        kinds: list[int] = []
        t = 0.0
        for i, law in enumerate(laws):
            if i > 0 and geometry.dwell > 0.0:
                starts.append(t)
                kinds.append(-1 - (i - 1))  # dwell at the end of curve i - 1
                t += geometry.dwell
            starts.append(t)
            kinds.append(i)
            t += law.duration
        self._motion_end = t
        if geometry.hold > 0.0:
            starts.append(t)
            kinds.append(-len(laws))
            t += geometry.hold
        self._fwd = t
        self._seg_t0 = np.array(starts)
        self._seg_kind = kinds
        reps = timing.repetitions
        self.returns = bool(timing.return_to_start and not geometry.closed)
        self.alternates = bool(not timing.return_to_start and not geometry.closed and reps > 1)
        self.pass_duration = self._fwd + (self._motion_end if self.returns else 0.0)
        self._period = self.pass_duration + timing.rest
        self.repetitions = reps
        self.duration = reps * self.pass_duration + (reps - 1) * timing.rest

    # ------------------------------------------------------------------ evaluation
    def _forward(self, tc: FloatArray) -> tuple[FloatArray, ...]:
        """(q, qd, qdd, p, pd, pdd) of the forward pass at pass times ``tc`` (N,)."""
        n = len(tc)
        out = [np.zeros((n, 2)) for _ in range(6)]
        seg = np.clip(np.searchsorted(self._seg_t0, tc, side="right") - 1, 0, len(self._seg_t0) - 1)
        order = np.argsort(seg, kind="stable")
        bounds = np.searchsorted(seg[order], np.arange(len(self._seg_t0) + 1))
        for k in range(len(self._seg_t0)):
            idx = order[bounds[k] : bounds[k + 1]]
            if idx.size == 0:
                continue
            kind = self._seg_kind[k]
            if kind >= 0:
                law, curve = self._laws[kind], self.curves[kind]
                s, sd, sdd, _ = law.eval(tc[idx] - self._seg_t0[k])
                hold = False
            else:  # dwell or hold at the end of curve -kind - 1
                curve = self.curves[-kind - 1]
                s = np.full(idx.size, curve.length)
                sd = sdd = np.zeros(idx.size)
                hold = True
            pp = _points(curve, self.space, self.branch, self.model, s)
            sdc, sddc = sd[:, None], sdd[:, None]
            out[0][idx] = pp.q
            out[3][idx] = pp.p
            if not hold:
                out[1][idx] = pp.q1 * sdc
                out[2][idx] = pp.q2 * sdc**2 + pp.q1 * sddc
                out[4][idx] = pp.p1 * sdc
                out[5][idx] = pp.p2 * sdc**2 + pp.p1 * sddc
        return tuple(out)

    def evaluate(self, t: FloatArray) -> JointSamples:
        """The trajectory at times ``t`` (N,) s; times are clipped to [0, duration]."""
        t_in = np.asarray(t, dtype=np.float64).reshape(-1)
        tt = np.clip(t_in, 0.0, self.duration)
        rep = np.minimum(np.floor(tt / self._period), self.repetitions - 1).astype(np.int32)
        tau = tt - rep * self._period
        tc = tau.copy()
        sign = np.ones_like(tt)
        phase = np.zeros(tt.shape, dtype=np.int8)
        back = np.zeros(tt.shape, dtype=bool)
        if self.returns:
            back = (tau > self._fwd) & (tau <= self._fwd + self._motion_end)
            tc[back] = self._motion_end - (tau[back] - self._fwd)
        rest = tau > self.pass_duration
        if self.alternates:
            odd = (rep % 2 == 1) & ~rest
            tc[odd] = self._fwd - tau[odd]
            back |= odd
        sign[back] = -1.0
        phase[back] = PHASE_BACK
        if np.any(rest):
            at_start = np.full(tt.shape, self.returns) | (self.alternates & (rep % 2 == 1))
            tc[rest] = np.where(at_start[rest], 0.0, self._fwd)
            phase[rest] = PHASE_REST
        q, qd, qdd, p, pd, pdd = self._forward(np.clip(tc, 0.0, self._fwd))
        still = rest[:, None]
        qd = np.where(still, 0.0, qd * sign[:, None])
        pd = np.where(still, 0.0, pd * sign[:, None])
        qdd = np.where(still, 0.0, qdd)
        pdd = np.where(still, 0.0, pdd)
        return JointSamples(t_in, q, qd, qdd, p, pd, pdd, rep, phase)

    def sample(self, rate_hz: float) -> JointSamples:
        """Samples at t = k / rate_hz, k = 0 .. floor(duration * rate_hz)."""
        if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 100_000.0):
            raise ValueError(f"rate_hz must be in (0, 100000] Hz, got {rate_hz!r}")
        n = math.floor(self.duration * rate_hz + 1e-9) + 1
        return self.evaluate(np.arange(n, dtype=np.float64) / rate_hz)

    def at(self, t: float) -> JointState:
        """The trajectory at one time ``t`` s (clipped to [0, duration])."""
        x = self.evaluate(np.array([t], dtype=np.float64))
        return JointState(
            float(x.t[0]), x.q[0], x.qd[0], x.qdd[0], x.p[0], x.pd[0], x.pdd[0],
            int(x.rep[0]), int(x.phase[0]),
        )  # fmt: skip

    @property
    def start_q(self) -> FloatArray:
        """Joint angles at t = 0, (2,) rad (where the robot must be before it starts)."""
        return self.at(0.0).q


def _branch_at(p0: FloatArray, model: RobotModel) -> int:
    res = ik_batch(p0[None, :], model)
    b = int(res.branch[0])
    return b if b != 0 else 1


def plan(
    spec: PathSpec | ExerciseSpec,
    timing: TimingSpec | None,
    model: RobotModel,
    envelope: PatientEnvelope | None = None,
    profile: PatientProfile | None = None,
) -> PlannedTrajectory:
    """Time-parameterise a path within the limits of ``timing``, the robot and the patient.

    Args:
        spec: a path primitive, or an :class:`ExerciseSpec` (its timing is used when
            ``timing`` is None).
        timing: caps and repetitions; None = the exercise's or the defaults.
        model: the robot.
        envelope: the patient's envelope (speed caps; ADL layout); defaults to
            ``profile.envelope``.
        profile: the patient (only its envelope is used here).

    The plan is returned even when parts of the path are outside the workspace, the machine
    range or the patient's ROM: :func:`controller.trajectory.check_feasibility` reports them.
    Raises :class:`TrajectoryError` only when the geometry cannot be built.
    """
    if isinstance(spec, ExerciseSpec):
        timing = timing if timing is not None else spec.timing
        spec = spec.path
    if timing is None:
        timing = TimingSpec()
    if envelope is None and profile is not None:
        envelope = profile.envelope
    geometry = build_geometry(spec, model, envelope)
    limits = effective_limits(timing, model, envelope)
    prof: Profile = geometry.profile
    if not geometry.forced and timing.profile != "auto":
        prof = timing.profile
    branch = _branch_at(geometry.start, model) if geometry.space == "cartesian" else 1
    notes = list(geometry.notes)
    laws: list[TimeLaw] = []
    for curve in geometry.curves:
        if curve.length <= 0.0:
            raise TrajectoryError("a segment of the path has zero length", spec.kind)
        law, law_notes = _fit(
            curve, geometry.space, branch, model, limits, prof, geometry.min_duration
        )
        laws.append(law)
        notes.extend(law_notes)
        if curve.min_radius < _TIGHT_RADIUS:
            unit, scale = ("mm", 1e3) if geometry.space == "cartesian" else ("mrad", 1e3)
            notes.append(
                f"The path turns tightly (radius {curve.min_radius * scale:.1f} {unit}); the whole"
                " movement is slowed so that the acceleration there stays within its limit."
            )
    return PlannedTrajectory(spec, timing, model, geometry, laws, limits, branch, notes)
