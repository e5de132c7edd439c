"""Therapy modes as reference generators on top of a planned path (clinical.md section 2).

- ``passive``: follow the time-parameterised reference (the robot moves the arm).
- ``active_constrained`` (path guidance): the patient moves; progress along the path is the
  patient's projection onto it (monotone, rate-limited). Inside a tunnel of ``tunnel_width``
  around the path the reference is dragged by the arm (at most ``drag_deadband`` behind it),
  so it stays where the patient leaves it (the robot does not correct); outside the tunnel the
  reference
  is the nearest point on the tunnel wall, so the robot pulls the arm back into the tunnel, no
  further.
- ``active_assistive``: the patient drives as in path guidance; when progress stalls for
  ``stall_timeout`` or falls behind ``min_speed`` x the nominal timing, the robot assists by
  advancing the reference along the path at ``assist_speed`` x nominal for ``assist_span`` s of
  path time.
- ``rom_assessment`` (the robot ROM assessment, clinical.md section 3): the robot follows the
  patient with minimal stiffness. No path is tracked (the path gives only the start pose, where
  the approach brings the arm, and the duration): the reference is where the arm is, led by
  :data:`ROM_FOLLOW_LEAD` s of its velocity, with zero velocity and acceleration and zero
  co-contraction, so the controller's feed-forward carries the arm's and the robot's weight at
  the pose the patient chose and its feedback has no error to resist with. The reference is
  clamped to the box it is given (:func:`rom_assessment_envelope`: the MACHINE limits less
  :data:`ROM_WALL_MARGIN`, not the patient's recorded ROM, which the assessment is there to
  re-measure), so the robot holds the arm at that wall; the safety supervisor enforces the same
  envelope and the lowered speed caps (docs/safety.md, "ROM assessment").

The tunnel and the projection are in joint space (rad): the robot is a joint-space device and the
joint-space metric is what its controller acts on. Every generator is a small object whose state
is plain numbers; ``update(t, q, qd)`` is a deterministic function of that state and its inputs,
testable without a plant. Path time ``s`` (s) is the progress variable: s = 0 at the start,
``path.duration`` at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope

__all__ = [
    "ROM_FOLLOW_LEAD",
    "ROM_SPEED_FRACTION",
    "ROM_WALL_MARGIN",
    "Approach",
    "AssistiveMode",
    "GuidanceMode",
    "JobReference",
    "ModeConfig",
    "PassiveMode",
    "Path",
    "RefPoint",
    "ReferenceGenerator",
    "RomAssessmentMode",
    "TherapyMode",
    "approach_duration",
    "make_mode",
    "rom_assessment_envelope",
]

FloatArray = npt.NDArray[np.float64]


class TherapyMode(StrEnum):
    PASSIVE = "passive"
    ACTIVE_CONSTRAINED = "active_constrained"
    ACTIVE_ASSISTIVE = "active_assistive"
    ROM_ASSESSMENT = "rom_assessment"


#: rad: a ROM assessment's reference (and its safety envelope) stays this far inside the
#: machine limits (the supervisor's machine-limit warn band)
ROM_WALL_MARGIN = math.radians(5.0)
#: a ROM assessment's speed caps are this fraction of the machine's (and never above the
#: patient's): the patient explores the edges of their range
ROM_SPEED_FRACTION = 0.5
#: s: a ROM assessment's reference leads the arm by this much of its estimated velocity (the
#: robot follows the motion the patient starts instead of resisting it; on the twin 0.02 s
#: lets an active patient reach most of the intended range without the robot carrying the arm
#: past it, 0.05 s overshoots, 0.2 s runs away into a speed stop)
ROM_FOLLOW_LEAD = 0.02


def rom_assessment_envelope(model: RobotModel, patient: PatientEnvelope) -> PatientEnvelope:
    """The envelope a ROM assessment runs in: the machine range less :data:`ROM_WALL_MARGIN`
    on every side (the patient's recorded ROM is what is being re-measured, so it is NOT a
    limit), hand and joint speed caps at :data:`ROM_SPEED_FRACTION` of the machine's, never
    above the patient's own caps."""
    js_patient = patient.max_joint_speed or model.max_joint_speed
    return PatientEnvelope(
        model.shoulder.lower + ROM_WALL_MARGIN,
        model.shoulder.upper - ROM_WALL_MARGIN,
        model.elbow.lower + ROM_WALL_MARGIN,
        model.elbow.upper - ROM_WALL_MARGIN,
        min(patient.max_ee_speed, ROM_SPEED_FRACTION * model.max_ee_speed),
        min(js_patient, ROM_SPEED_FRACTION * model.max_joint_speed),
    )


@dataclass(slots=True)
class RefPoint:
    """One reference sample: q (2,) rad, qd (2,) rad/s, qdd (2,) rad/s^2, progress s (path
    time, s), stiffness in [0, 1], done when the path is finished. Reused between ticks."""

    q: FloatArray = field(default_factory=lambda: np.zeros(2))
    qd: FloatArray = field(default_factory=lambda: np.zeros(2))
    qdd: FloatArray = field(default_factory=lambda: np.zeros(2))
    s: float = 0.0
    stiffness: float = 0.0
    done: bool = False
    assisting: bool = False


class Path:
    """A sampled joint path: t (N,) s from 0, q/qd/qdd (N, 2). Linear interpolation in time."""

    def __init__(self, t: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> None:
        self.t = np.ascontiguousarray(t, dtype=np.float64) - float(t[0])
        self.q = np.ascontiguousarray(q, dtype=np.float64)
        self.qd = np.ascontiguousarray(qd, dtype=np.float64)
        self.qdd = np.ascontiguousarray(qdd, dtype=np.float64)
        self.n = int(self.t.shape[0])
        self.duration = float(self.t[-1])
        steps = np.diff(self.t)
        self.step = float(steps.mean()) if steps.size else 0.0
        self.uniform = bool(steps.size and np.allclose(steps, self.step, rtol=1e-6, atol=1e-9))
        # one row per sample (q, qd, qdd): two row reads per interpolation instead of twelve
        # scalar numpy indexings
        self._rows = np.ascontiguousarray(np.concatenate([self.q, self.qd, self.qdd], axis=1))

    def index(self, s: float) -> tuple[int, float]:
        """Segment index i and fraction f in [0, 1] of path time s (clamped to the path)."""
        if s <= 0.0:
            return 0, 0.0
        if s >= self.duration:
            return self.n - 2, 1.0
        if self.uniform:
            x = s / self.step
            i = min(int(x), self.n - 2)
            return i, x - i
        i = int(np.searchsorted(self.t, s, side="right")) - 1
        i = min(max(i, 0), self.n - 2)
        return i, (s - self.t[i]) / (self.t[i + 1] - self.t[i])

    def at(self, s: float, out: RefPoint, rate: float = 1.0) -> RefPoint:
        """Fill ``out`` with the path at path time s; ``rate`` = ds/dt scales qd (and qdd by
        rate^2) when the path is traversed at another speed."""
        i, f = self.index(s)
        g = 1.0 - f
        a0, a1, v0, v1, c0, c1 = self._rows[i].tolist()
        b0, b1, w0, w1, d0, d1 = self._rows[i + 1].tolist()
        r2 = rate * rate
        q, qd, qdd = out.q, out.qd, out.qdd
        q[0] = g * a0 + f * b0
        q[1] = g * a1 + f * b1
        qd[0] = rate * (g * v0 + f * w0)
        qd[1] = rate * (g * v1 + f * w1)
        qdd[0] = r2 * (g * c0 + f * d0)
        qdd[1] = r2 * (g * c1 + f * d1)
        out.s = min(max(s, 0.0), self.duration)
        return out

    def project(self, q: FloatArray, s_lo: float, s_hi: float) -> tuple[float, float]:
        """Path time of the point of the path between s_lo and s_hi closest to q (joint
        space), and the distance (rad)."""
        i0, _ = self.index(s_lo)
        i1, _ = self.index(s_hi)
        a = self.q[i0 : i1 + 1]
        b = self.q[i0 + 1 : i1 + 2]
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        w = np.asarray(q, dtype=np.float64) - a
        f = np.where(L2 > 0.0, np.einsum("ij,ij->i", w, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
        np.clip(f, 0.0, 1.0, out=f)
        d = w - f[:, None] * ab
        d2 = np.einsum("ij,ij->i", d, d)
        k = int(np.argmin(d2))
        ta = self.t[i0 + k]
        tb = self.t[i0 + k + 1]
        s = float(ta + f[k] * (tb - ta))
        return min(max(s, s_lo), s_hi), math.sqrt(float(d2[k]))


class ReferenceGenerator:
    """Base of every reference: ``start(t0, q)``, ``update(t, q, qd) -> RefPoint``,
    ``shift(dt)`` (after a pause: move the time origin)."""

    def __init__(self, stiffness: float = 0.0) -> None:
        self.ref = RefPoint(stiffness=stiffness)
        self.t0 = 0.0

    def start(self, t0: float, q: FloatArray) -> None:
        self.t0 = t0

    def shift(self, dt: float) -> None:
        self.t0 += dt

    def update(self, t: float, q: FloatArray, qd: FloatArray) -> RefPoint:
        raise NotImplementedError


def approach_duration(
    q_from: FloatArray,
    q_to: FloatArray,
    max_joint_speed: float,
    max_ee_speed: float,
    l1: float,
    l2: float,
    min_time: float = 1.0,
) -> float:
    """Duration (s) of a minimum-jerk move q_from -> q_to whose peak joint speed (1.875 x the
    mean) stays within 80 % of both caps. The hand-speed bound uses |J qd| <= (l1 + l2)|qd1| +
    l2 |qd2|, conservative for every posture."""
    dq = np.abs(np.asarray(q_to, dtype=np.float64) - np.asarray(q_from, dtype=np.float64))
    peak = 1.875
    t_joint = peak * float(dq.max()) / (0.8 * max_joint_speed)
    t_ee = peak * ((l1 + l2) * float(dq[0]) + l2 * float(dq[1])) / (0.8 * max_ee_speed)
    return max(min_time, t_joint, t_ee)


class Approach(ReferenceGenerator):
    """Minimum-jerk move from where the arm is (at start) to ``target`` in ``duration`` s."""

    def __init__(self, target: FloatArray, duration: float, stiffness: float = 0.0) -> None:
        super().__init__(stiffness)
        self.target = np.array(target, dtype=np.float64)
        self.duration = duration
        self.q0 = np.zeros(2)

    def start(self, t0: float, q: FloatArray) -> None:
        self.t0 = t0
        self.q0 = np.array(q, dtype=np.float64)

    def update(self, t: float, q: FloatArray, qd: FloatArray) -> RefPoint:
        T = self.duration
        x = min(max((t - self.t0) / T, 0.0), 1.0)
        x2 = x * x
        x3 = x2 * x
        p = x3 * (10.0 - 15.0 * x + 6.0 * x2)
        v = 30.0 * x2 * (1.0 - x) ** 2 / T
        a = (60.0 * x - 180.0 * x2 + 120.0 * x3) / (T * T) if x < 1.0 else 0.0
        r = self.ref
        for j in (0, 1):
            d = self.target[j] - self.q0[j]
            r.q[j] = self.q0[j] + p * d
            r.qd[j] = v * d
            r.qdd[j] = a * d
        r.s = 0.0
        r.done = x >= 1.0
        return r


class PassiveMode(ReferenceGenerator):
    """Follow the path in time: s = t - t0."""

    def __init__(self, path: Path, stiffness: float = 0.0) -> None:
        super().__init__(stiffness)
        self.path = path

    def update(self, t: float, q: FloatArray, qd: FloatArray) -> RefPoint:
        s = t - self.t0
        self.path.at(s, self.ref)
        self.ref.done = s >= self.path.duration
        return self.ref


@dataclass(frozen=True, slots=True)
class ModeConfig:
    """Parameters of the active modes (rad, s, fractions of the nominal timing)."""

    tunnel_width: float = math.radians(5.0)
    drag_deadband: float = math.radians(1.5)  # rad: how far the arm leads the dragged reference
    max_progress_rate: float = 2.0  # ds/dt cap: the patient may go at most 2x nominal speed
    window: float = 1.0  # s of path time searched ahead for the projection
    stall_timeout: float = 2.0  # s without progress -> assist
    stall_epsilon: float = 0.05  # s of path time counted as progress
    min_speed: float = 0.3  # progress below 0.3 x nominal (after a grace) -> assist
    min_speed_grace: float = 2.0  # s of path time allowed behind the minimum-speed line
    assist_speed: float = 0.5  # ds/dt while assisting
    assist_span: float = 1.0  # s of path time per assist

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"mode config {name} must be finite and >= 0, got {v!r}")
        if self.max_progress_rate <= 0 or self.assist_speed <= 0 or self.window <= 0:
            raise ValueError("mode config max_progress_rate, assist_speed, window must be > 0")


class GuidanceMode(ReferenceGenerator):
    """Path guidance (active-constrained): see the module docstring."""

    def __init__(
        self, path: Path, config: ModeConfig | None = None, stiffness: float = 0.0
    ) -> None:
        super().__init__(stiffness)
        self.path = path
        self.config = config or ModeConfig()
        self.s = 0.0
        self.t_prev = 0.0
        self.distance = 0.0
        self._p = RefPoint()
        self._hold = [0.0, 0.0]
        self._holding = False

    def start(self, t0: float, q: FloatArray) -> None:
        self.t0 = t0
        self.t_prev = t0
        self.s = 0.0
        self._holding = False

    def shift(self, dt: float) -> None:
        self.t0 += dt
        self.t_prev += dt

    def progress(self, t: float, q: FloatArray) -> float:
        """Advance s to the patient's projection (monotone, at most max_progress_rate)."""
        cfg = self.config
        dt = max(t - self.t_prev, 0.0)
        self.t_prev = t
        hi = min(self.s + cfg.window, self.path.duration)
        s_proj, d = self.path.project(q, self.s, hi)
        self.distance = d
        self.s = min(max(s_proj, self.s), self.s + cfg.max_progress_rate * dt)
        return self.s

    def tunnel(self, q: FloatArray, qd: FloatArray, out: RefPoint) -> RefPoint:
        """Reference for the current s. Inside the tunnel: a point the patient drags along,
        never more than ``drag_deadband`` from the arm (a position controller given ref = q
        exactly would let the arm float away on its feed-forward errors; with the deadband its
        position feedback holds the arm wherever the patient leaves it). Outside the tunnel: the
        nearest point of the tunnel wall."""
        p = self.path.at(self.s, self._p)
        w = self.config.tunnel_width
        q0, q1 = float(q[0]), float(q[1])
        d0 = q0 - p.q[0]
        d1 = q1 - p.q[1]
        d = math.hypot(d0, d1)
        hold = self._hold
        if d <= w:
            if not self._holding:  # entering the tunnel (or starting): hold here
                hold[0], hold[1] = q0, q1
                self._holding = True
            e0, e1 = q0 - hold[0], q1 - hold[1]
            e = math.hypot(e0, e1)
            db = self.config.drag_deadband
            if e > db:  # dragged: the hold point follows, deadband behind the arm
                hold[0] = q0 - db * e0 / e
                hold[1] = q1 - db * e1 / e
        else:
            hold[0] = p.q[0] + w * d0 / d
            hold[1] = p.q[1] + w * d1 / d
            self._holding = False  # back inside, hold where the arm re-enters
        out.q[0], out.q[1] = hold[0], hold[1]
        out.qd.fill(0.0)
        out.qdd.fill(0.0)
        out.s = self.s
        return out

    def update(self, t: float, q: FloatArray, qd: FloatArray) -> RefPoint:
        self.progress(t, q)
        r = self.tunnel(q, qd, self.ref)
        r.done = self.s >= self.path.duration - 1e-9
        return r


class AssistiveMode(GuidanceMode):
    """Active-assistive: path guidance, plus assistance when progress stalls or lags."""

    def __init__(
        self, path: Path, config: ModeConfig | None = None, stiffness: float = 0.0
    ) -> None:
        super().__init__(path, config, stiffness)
        self.assisting = False
        self.s_mark = 0.0  # progress at the last time progress was seen
        self.t_mark = 0.0
        self.assist_from = 0.0

    def start(self, t0: float, q: FloatArray) -> None:
        super().start(t0, q)
        self.assisting = False
        self.s_mark = 0.0
        self.t_mark = t0

    def shift(self, dt: float) -> None:
        super().shift(dt)
        self.t_mark += dt

    def behind(self, t: float) -> bool:
        """True if progress is behind the minimum-speed line (with the grace)."""
        cfg = self.config
        return self.s < cfg.min_speed * (t - self.t0) - cfg.min_speed_grace

    def update(self, t: float, q: FloatArray, qd: FloatArray) -> RefPoint:
        cfg = self.config
        r = self.ref
        if self.assisting:
            dt = max(t - self.t_prev, 0.0)
            self.t_prev = t
            # the patient may still run ahead of the assistance
            s_proj, self.distance = self.path.project(
                q, self.s, min(self.s + cfg.window, self.path.duration)
            )
            self.s = min(
                max(self.s + cfg.assist_speed * dt, s_proj),
                self.s + cfg.max_progress_rate * dt,
                self.path.duration,
            )
            self.path.at(self.s, r, rate=cfg.assist_speed)
            if self.s - self.assist_from >= cfg.assist_span and not self.behind(t):
                self.assisting = False
                self.s_mark, self.t_mark = self.s, t
        else:
            self.progress(t, q)
            if self.s - self.s_mark >= cfg.stall_epsilon:
                self.s_mark, self.t_mark = self.s, t
            if t - self.t_mark >= cfg.stall_timeout or self.behind(t):
                self.assisting = True
                self.assist_from = self.s
            self.tunnel(q, qd, r)
        r.assisting = self.assisting
        r.done = self.s >= self.path.duration - 1e-9
        return r


class RomAssessmentMode(ReferenceGenerator):
    """The ROM assessment (see the module doc): the reference is the arm's estimated position
    plus ``lead`` s of its estimated velocity, clamped to the box ``q_lo`` .. ``q_hi`` (rad);
    zero reference velocity and acceleration, zero stiffness; done after ``duration`` s.

    A position controller given the arm's own position has no error to act on, so its
    feedback does not resist the patient (an integrating controller keeps its output where it
    is: what remains is the muscles' elasticity at those pressures and the feed-forward's
    errors); the small velocity lead moves the robot's equilibrium along with the motion."""

    def __init__(
        self, duration: float, q_lo: FloatArray, q_hi: FloatArray, lead: float = ROM_FOLLOW_LEAD
    ) -> None:
        super().__init__(0.0)
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"ROM assessment duration must be > 0, got {duration!r}")
        if not (math.isfinite(lead) and 0.0 <= lead <= 0.1):
            raise ValueError(f"ROM assessment lead must be in [0, 0.1] s, got {lead!r}")
        lo = [float(v) for v in q_lo]
        hi = [float(v) for v in q_hi]
        if not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise ValueError("ROM assessment box: q_lo must be below q_hi on both joints")
        self.duration = duration
        self.lo = lo
        self.hi = hi
        self.lead = lead

    def update(self, t: float, q: FloatArray, qd: FloatArray) -> RefPoint:
        r = self.ref
        lead = self.lead
        for j in (0, 1):
            # at the wall the reference stops: the robot holds the arm there
            r.q[j] = min(max(float(q[j]) + lead * float(qd[j]), self.lo[j]), self.hi[j])
        r.qd.fill(0.0)
        r.qdd.fill(0.0)
        r.stiffness = 0.0
        elapsed = t - self.t0
        r.s = min(max(elapsed, 0.0), self.duration)
        r.done = elapsed >= self.duration
        return r


def make_mode(
    mode: TherapyMode | str,
    path: Path,
    config: ModeConfig | None = None,
    stiffness: float = 0.0,
    bounds: tuple[FloatArray, FloatArray] | None = None,
) -> ReferenceGenerator:
    """The generator of a therapy mode on ``path``. ``bounds`` (q_min, q_max rad): the box of
    a ROM assessment (the job's envelope, :func:`rom_assessment_envelope`); required for it."""
    m = TherapyMode(mode)
    if m is TherapyMode.ROM_ASSESSMENT:
        if bounds is None:
            raise ValueError("a ROM assessment needs the bounds of its envelope")
        return RomAssessmentMode(path.duration, bounds[0], bounds[1])
    if m is TherapyMode.PASSIVE:
        return PassiveMode(path, stiffness)
    if m is TherapyMode.ACTIVE_CONSTRAINED:
        return GuidanceMode(path, config, stiffness)
    return AssistiveMode(path, config, stiffness)


class JobReference(ReferenceGenerator):
    """The whole reference of a started job: a safe approach from where the arm is to the
    path's start, then the therapy mode. Every start (the first and after any re-arm) begins
    with the approach, so the reference never jumps to where a stopped job was."""

    def __init__(self, approach: Approach, mode: ReferenceGenerator) -> None:
        super().__init__(mode.ref.stiffness)
        self.approach = approach
        self.mode = mode
        self.in_approach = True

    @property
    def phase(self) -> str:
        return "approach" if self.in_approach else "job"

    def start(self, t0: float, q: FloatArray) -> None:
        self.t0 = t0
        self.in_approach = True
        self.approach.start(t0, q)

    def shift(self, dt: float) -> None:
        self.t0 += dt
        (self.approach if self.in_approach else self.mode).shift(dt)

    def update(self, t: float, q: FloatArray, qd: FloatArray) -> RefPoint:
        if self.in_approach:
            r = self.approach.update(t, q, qd)
            if not r.done:
                r.stiffness = self.mode.ref.stiffness
                return r
            self.in_approach = False
            self.mode.start(t, q)
        r = self.mode.update(t, q, qd)
        return r
