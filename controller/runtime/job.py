"""Jobs: what the console asks the robot to do, re-validated by the controller on submit.

A :class:`Job` carries the reference (sampled arrays, anything with ``t, q, qd, qdd`` such as the
trajectory package's ``JointSamples``, or a callable ``f(t) -> (q, qd, qdd)`` with a duration),
the controller name, the therapy mode, the patient's envelope, the speed caps and the stiffness.

:func:`validate_job` checks it against the machine limits and the patient's envelope and either
returns a :class:`ValidatedJob` (the reference as a :class:`~controller.runtime.modes.Path`) or
raises :class:`JobRejected` listing EVERY reason; a job is never partially accepted.
:class:`JobBook` rejects stale and duplicate job ids.

Units: rad, rad/s, m/s, s.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Container
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from controller.control.base import Controller
from controller.kinematics.planar import jacobian_batch
from controller.model import units
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.runtime.modes import (
    Approach,
    JobReference,
    ModeConfig,
    Path,
    TherapyMode,
    approach_duration,
    make_mode,
)

__all__ = [
    "Job",
    "JobBook",
    "JobRejected",
    "ReferenceFunction",
    "SampledReference",
    "ValidatedJob",
    "admit",
    "job_reference",
    "validate_job",
]

FloatArray = npt.NDArray[np.float64]
ReferenceFunction = Callable[[float], tuple[FloatArray, FloatArray, FloatArray]]


@runtime_checkable
class SampledReference(Protocol):
    """Joint samples: t (N,) s, q / qd / qdd (N, 2) rad, rad/s, rad/s^2."""

    @property
    def t(self) -> FloatArray: ...

    @property
    def q(self) -> FloatArray: ...

    @property
    def qd(self) -> FloatArray: ...

    @property
    def qdd(self) -> FloatArray: ...


class JobRejected(ValueError):
    """The job was refused; ``reasons`` lists every problem found, ``job_id`` names it."""

    def __init__(self, job_id: str, reasons: list[str]) -> None:
        self.job_id = job_id
        self.reasons = reasons
        super().__init__(f"job {job_id!r} rejected: " + "; ".join(reasons))


@dataclass(frozen=True, slots=True)
class Job:
    """A job as submitted.

    reference: sampled (``SampledReference``) or a function of time with ``duration`` (s).
    issued_at: when the console issued it, in the controller's clock (s); stale if older than
    ``JobBook.max_age``. profile: the patient's anthropometrics for the controller's
    feed-forward (None: the robot alone). max_joint_speed / max_ee_speed: the job's own caps
    (rad/s, m/s), None = the envelope's. stiffness: co-contraction in [0, 1]
    (ControlInput.stiffness).
    """

    job_id: str
    reference: SampledReference | ReferenceFunction
    controller: str
    envelope: PatientEnvelope
    mode: TherapyMode = TherapyMode.PASSIVE
    duration: float | None = None
    max_joint_speed: float | None = None
    max_ee_speed: float | None = None
    stiffness: float = 0.0
    issued_at: float | None = None
    profile: PatientProfile | None = None
    mode_config: ModeConfig = field(default_factory=ModeConfig)


@dataclass(frozen=True, slots=True)
class ValidatedJob:
    """A job that passed validation: its path and the caps in force (SI)."""

    job: Job
    path: Path
    max_joint_speed: float
    max_ee_speed: float

    @property
    def job_id(self) -> str:
        return self.job.job_id


# Speed checks allow 2 % above the cap: interpolation of a planner's exact samples.
_SPEED_TOL = 1.02
_POS_TOL = 1e-6


def _sample_function(fn: ReferenceFunction, duration: float, rate_hz: float) -> Path:
    n = max(2, math.ceil(duration * rate_hz) + 1)
    t = np.linspace(0.0, duration, n)
    q = np.empty((n, 2))
    qd = np.empty((n, 2))
    qdd = np.empty((n, 2))
    for i, ti in enumerate(t):
        a, b, c = fn(float(ti))
        q[i], qd[i], qdd[i] = a, b, c
    return Path(t, q, qd, qdd)


def _as_path(job: Job, rate_hz: float, reasons: list[str]) -> Path | None:
    ref = job.reference
    if isinstance(ref, SampledReference):
        try:
            t = np.asarray(ref.t, dtype=np.float64)
            q = np.asarray(ref.q, dtype=np.float64)
            qd = np.asarray(ref.qd, dtype=np.float64)
            qdd = np.asarray(ref.qdd, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            reasons.append(f"reference arrays are not numeric: {exc}")
            return None
        if t.ndim != 1 or t.shape[0] < 2:
            reasons.append(f"reference t must have shape (N,) with N >= 2, got {t.shape}")
            return None
        n = t.shape[0]
        for name, a in (("q", q), ("qd", qd), ("qdd", qdd)):
            if a.shape != (n, 2):
                reasons.append(f"reference {name} must have shape ({n}, 2), got {a.shape}")
                return None
        if not all(np.isfinite(a).all() for a in (t, q, qd, qdd)):
            reasons.append("reference contains non-finite values")
            return None
        if not (np.diff(t) > 0).all():
            reasons.append("reference times must be strictly increasing")
            return None
        return Path(t, q, qd, qdd)
    if callable(ref):
        if job.duration is None or not (math.isfinite(job.duration) and job.duration > 0):
            reasons.append("a callable reference needs a positive finite duration")
            return None
        try:
            path = _sample_function(ref, job.duration, rate_hz)
        except Exception as exc:  # the function is foreign code: report, never crash
            reasons.append(f"reference function failed: {type(exc).__name__}: {exc}")
            return None
        if not (
            np.isfinite(path.q).all() and np.isfinite(path.qd).all() and np.isfinite(path.qdd).all()
        ):
            reasons.append("reference function returned non-finite values")
            return None
        return path
    reasons.append("reference must be joint samples (t, q, qd, qdd) or a function of time")
    return None


def validate_job(
    job: Job,
    model: RobotModel,
    *,
    machine_margin: float = 0.0,
    controllers: Container[str] | None = None,
    rate_hz: float = 500.0,
) -> ValidatedJob:
    """Validate ``job`` against the machine and the patient's envelope; raise JobRejected
    with every reason, or return the ValidatedJob.

    machine_margin (rad): the reference must stay this far inside the machine limits.
    controllers: the known controller names (None = do not check).
    rate_hz: sampling rate for callable references.
    """
    reasons: list[str] = []
    if not isinstance(job.job_id, str) or not job.job_id.strip() or len(job.job_id) > 100:
        reasons.append("job_id must be a non-empty string of at most 100 characters")
    if controllers is not None and job.controller not in controllers:
        reasons.append(f"unknown controller {job.controller!r}")
    try:
        TherapyMode(job.mode)
    except ValueError:
        reasons.append(f"unknown therapy mode {job.mode!r}")
    if not (math.isfinite(job.stiffness) and 0.0 <= job.stiffness <= 1.0):
        reasons.append(f"stiffness must be in [0, 1], got {job.stiffness!r}")
    env = job.envelope
    reasons += [f"patient envelope: {r}" for r in env.violations_vs_machine(model)]
    if env.max_joint_speed is not None and env.max_joint_speed > model.max_joint_speed + 1e-12:
        reasons.append("patient envelope: max_joint_speed above the machine's joint speed limit")
    jcap = min(model.max_joint_speed, env.max_joint_speed or math.inf)
    ecap = min(model.max_ee_speed, env.max_ee_speed)
    for name, cap, lim in (
        ("max_joint_speed", job.max_joint_speed, jcap),
        ("max_ee_speed", job.max_ee_speed, ecap),
    ):
        if cap is None:
            continue
        if not (math.isfinite(cap) and cap > 0):
            reasons.append(f"{name} must be positive and finite, got {cap!r}")
        elif cap > lim + 1e-12:
            reasons.append(f"{name} {cap:g} above the envelope's cap {lim:g}")
    if job.max_joint_speed is not None and math.isfinite(job.max_joint_speed):
        jcap = min(jcap, job.max_joint_speed)
    if job.max_ee_speed is not None and math.isfinite(job.max_ee_speed):
        ecap = min(ecap, job.max_ee_speed)

    path = _as_path(job, rate_hz, reasons)
    if path is not None:
        _check_path(path, model, env, machine_margin, jcap, ecap, reasons)
    if reasons or path is None:
        raise JobRejected(str(job.job_id), reasons or ["invalid reference"])
    return ValidatedJob(job, path, max(jcap, 1e-9), max(ecap, 1e-9))


def _check_path(
    path: Path,
    model: RobotModel,
    env: PatientEnvelope,
    margin: float,
    jcap: float,
    ecap: float,
    reasons: list[str],
) -> None:
    q, qd = path.q, path.qd
    lo_m = model.q_min + margin
    hi_m = model.q_max - margin
    names = ("shoulder", "elbow")
    for j in (0, 1):
        qmin, qmax = float(q[:, j].min()), float(q[:, j].max())
        if qmin < lo_m[j] - _POS_TOL or qmax > hi_m[j] + _POS_TOL:
            reasons.append(
                f"reference {names[j]} spans [{units.to_deg(qmin):.1f}, {units.to_deg(qmax):.1f}]"
                f" deg, outside the machine range [{units.to_deg(lo_m[j]):.1f}, "
                f"{units.to_deg(hi_m[j]):.1f}] deg (with margin)"
            )
        if qmin < env.q_min[j] - _POS_TOL or qmax > env.q_max[j] + _POS_TOL:
            reasons.append(
                f"reference {names[j]} spans [{units.to_deg(qmin):.1f}, {units.to_deg(qmax):.1f}]"
                f" deg, outside the patient's ROM [{units.to_deg(float(env.q_min[j])):.1f}, "
                f"{units.to_deg(float(env.q_max[j])):.1f}] deg"
            )
    # speeds: the samples' qd, and the finite-difference speed of the path (a planner's qd
    # could understate how fast q really moves)
    dt = np.diff(path.t)
    fd = np.diff(q, axis=0) / dt[:, None]
    vj = max(float(np.abs(qd).max()), float(np.abs(fd).max()) if fd.size else 0.0)
    if vj > jcap * _SPEED_TOL:
        reasons.append(
            f"reference joint speed {units.to_deg(vj):.1f} deg/s above the cap "
            f"{units.to_deg(jcap):.1f} deg/s"
        )
    J = jacobian_batch(q, model.l1, model.l2)
    v = np.einsum("nij,nj->ni", J, qd)
    ve = float(np.sqrt((v * v).sum(axis=1)).max())
    if ve > ecap * _SPEED_TOL:
        reasons.append(
            f"reference hand speed {units.to_mm(ve):.0f} mm/s above the cap "
            f"{units.to_mm(ecap):.0f} mm/s"
        )


class JobBook:
    """Remembers job ids already submitted (duplicates are refused) and refuses stale jobs
    (``issued_at`` older than ``max_age`` s, or more than ``max_skew`` s in the future)."""

    def __init__(self, max_age: float = 30.0, max_skew: float = 1.0, memory: int = 10000) -> None:
        self.max_age = max_age
        self.max_skew = max_skew
        self._seen: set[str] = set()
        self._order: deque[str] = deque()
        self._memory = memory

    def check(self, job: Job, now: float) -> list[str]:
        """Reasons to refuse ``job`` at time ``now`` (empty if acceptable)."""
        out: list[str] = []
        if job.job_id in self._seen:
            out.append(f"duplicate job id {job.job_id!r} (already submitted)")
        if job.issued_at is not None:
            age = now - job.issued_at
            if not math.isfinite(age):
                out.append("issued_at is not a finite time")
            elif age > self.max_age:
                out.append(f"stale job: issued {age:.1f} s ago (limit {self.max_age:g} s)")
            elif age < -self.max_skew:
                out.append(f"job issued {-age:.1f} s in the future (clock skew?)")
        return out

    def remember(self, job_id: str) -> None:
        self._seen.add(job_id)
        self._order.append(job_id)
        while len(self._order) > self._memory:
            self._seen.discard(self._order.popleft())


ControllerFactory = Callable[[str, RobotModel, PatientProfile | None], Controller]


def admit(
    job: Job,
    model: RobotModel,
    book: JobBook,
    now: float,
    factory: ControllerFactory,
    *,
    machine_margin: float = 0.0,
    controllers: Container[str] | None = None,
    rate_hz: float = 500.0,
) -> tuple[ValidatedJob, Controller]:
    """Everything a submit checks: the job book (stale / duplicate id), :func:`validate_job`,
    and that the named controller can be built. Raises JobRejected with every reason; on
    success the id is remembered and (validated job, fresh controller) returned."""
    reasons = book.check(job, now)
    vj: ValidatedJob | None = None
    try:
        vj = validate_job(
            job, model, machine_margin=machine_margin, controllers=controllers, rate_hz=rate_hz
        )
    except JobRejected as exc:
        reasons += exc.reasons
    if vj is None or reasons:
        raise JobRejected(str(job.job_id), reasons)
    try:
        ctrl = factory(job.controller, model, job.profile)
    except (KeyError, ValueError, TypeError) as exc:
        raise JobRejected(
            job.job_id, [f"controller {job.controller!r} unavailable: {exc}"]
        ) from exc
    book.remember(job.job_id)
    return vj, ctrl


def job_reference(
    vj: ValidatedJob, q: FloatArray, t: float, l1: float, l2: float, min_time: float
) -> JobReference:
    """The started reference of ``vj`` at time t from where the arm is (q, rad): a safe
    minimum-jerk approach to the path's start within the job's caps, then the therapy mode."""
    job, path = vj.job, vj.path
    dur = approach_duration(q, path.q[0], vj.max_joint_speed, vj.max_ee_speed, l1, l2, min_time)
    mode = make_mode(job.mode, path, job.mode_config, job.stiffness,
                     (job.envelope.q_min, job.envelope.q_max))
    ref = JobReference(Approach(path.q[0], dur, job.stiffness), mode)
    ref.start(t, q)
    return ref
