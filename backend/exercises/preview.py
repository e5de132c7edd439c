"""``POST /exercises/preview``: plan an exercise against the robot (and a patient), report
every feasibility violation and return the sampled path and joint trajectories for drawing.

Uses ``controller.trajectory.plan`` / ``check_feasibility`` (pure). The feasibility check runs
at 100 Hz (lower for very long exercises, so a check never samples more than
:data:`MAX_CHECK_SAMPLES` points); the drawing is ``max_points`` samples evenly spaced in time.
API units: the path in mm, angles in degrees, speeds in mm/s; violations keep SI ``value`` /
``limit`` with their ``unit`` and a plain-language ``message`` (degrees, millimetres).
"""

from __future__ import annotations

import math
import uuid
from typing import Annotated, Literal

import numpy as np
from fastapi import Request
from pydantic import BaseModel, Field
from sqlalchemy.orm import Session

from backend.audit import record
from backend.core.errors import ValidationProblem
from backend.core.schemas import InputSchema
from backend.core.security import Principal
from backend.patients.repository import PatientRepository
from backend.patients.service import patient_profile
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.trajectory import (
    ExerciseSpec,
    FeasibilityReport,
    TrajectoryError,
    Violation,
    check_feasibility,
    plan,
)

__all__ = ["PreviewRequest", "PreviewResult", "ViolationRead", "preview"]

MAX_CHECK_SAMPLES = 200_000
MAX_CHECK_DURATION_S = 4 * 3600.0  # longer (checked part of an) exercise: 422
CHECK_RATE_HZ = 100.0
MIN_CHECK_RATE_HZ = 5.0


class PreviewRequest(InputSchema):
    spec: ExerciseSpec
    patient_id: Annotated[
        uuid.UUID | None,
        Field(description="Also check the patient's range of motion, speed cap and arm weight"),
    ] = None
    max_points: Annotated[int, Field(ge=10, le=5000, description="Samples for drawing")] = 500


class ViolationRead(BaseModel):
    """One region of consecutive violating samples (see controller.trajectory.feasibility)."""

    kind: str
    message: str
    joint: Literal["shoulder", "elbow"] | None
    sample_index: int
    time: float
    end_index: int
    end_time: float
    count: int
    worst_index: int
    value: float | None = Field(description="Worst value, SI (see unit); null if not numeric")
    limit: float | None = Field(description="The limit crossed, SI; null if not numeric")
    unit: str

    @classmethod
    def of(cls, v: Violation) -> ViolationRead:
        def num(x: float | None) -> float | None:
            return x if x is not None and math.isfinite(x) else None

        return cls(
            kind=v.kind,
            message=v.message,
            joint=v.joint,
            sample_index=v.sample_index,
            time=v.time,
            end_index=v.end_index,
            end_time=v.end_time,
            count=v.count,
            worst_index=v.worst_index,
            value=num(v.value),
            limit=num(v.limit),
            unit=v.unit,
        )


class RangeDeg(BaseModel):
    shoulder_min_deg: float
    shoulder_max_deg: float
    elbow_min_deg: float
    elbow_max_deg: float

    @classmethod
    def of(cls, env: PatientEnvelope) -> RangeDeg:
        return cls(
            shoulder_min_deg=units.to_deg(env.shoulder_min),
            shoulder_max_deg=units.to_deg(env.shoulder_max),
            elbow_min_deg=units.to_deg(env.elbow_min),
            elbow_max_deg=units.to_deg(env.elbow_max),
        )


class PreviewResult(BaseModel):
    feasible: bool
    violations: list[ViolationRead]
    duration_s: float
    samples_checked: int
    check_rate_hz: float
    repetitions_checked: int
    notes: list[str]
    space: str | None = Field(description="'cartesian' or 'joint'; null if not plannable")
    machine_range: RangeDeg
    patient_range: RangeDeg | None
    max_ee_speed_mm_s: float = Field(description="The hand speed cap that was applied")
    t: list[float | None] = Field(description="Drawing sample times, s")
    path_mm: list[tuple[float | None, float | None]] = Field(
        description="Hand path [x, y], mm (shoulder frame); null where undefined"
    )
    q_deg: list[tuple[float | None, float | None]] = Field(
        description="Joint angles [shoulder, elbow], deg; null where no IK solution exists"
    )
    ee_speed_mm_s: list[float | None] = Field(description="Hand speed along the path, mm/s")


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _round(a: np.ndarray, nd: int) -> list[float | None]:
    return [_num(x) for x in np.round(a, nd)]


def _pairs(a: np.ndarray, nd: int) -> list[tuple[float | None, float | None]]:
    r = np.round(a, nd)
    return [(_num(x), _num(y)) for x, y in r]


def preview(
    db: Session, principal: Principal, req: PreviewRequest, request: Request | None
) -> PreviewResult:
    model = default_robot()
    envelope: PatientEnvelope | None = None
    profile: PatientProfile | None = None
    if req.patient_id is not None:
        patient = PatientRepository(db, principal.clinic_id).get_or_404(req.patient_id)
        profile = patient_profile(patient, model)
        envelope = profile.envelope
        record(
            db, principal, "patient.read", "patient", patient.id, request,
            {"purpose": "exercise.preview"},
        )  # fmt: skip
    spec = req.spec
    notes: list[str] = []
    reps = spec.timing.repetitions
    try:
        planned = plan(spec, None, model, envelope, profile)
        if planned.duration * CHECK_RATE_HZ > MAX_CHECK_SAMPLES and reps > 2:
            # Repetitions repeat (or mirror) the first two; check those only.
            short = spec.model_copy(
                update={"timing": spec.timing.model_copy(update={"repetitions": 2})}
            )
            planned_check = plan(short, None, model, envelope, profile)
            notes.append(f"checked the first 2 of {reps} repetitions (the others repeat them)")
            reps_checked = 2
        else:
            planned_check = planned
            reps_checked = reps
        if not math.isfinite(planned_check.duration) or not math.isfinite(planned.duration):
            raise ValidationProblem(
                "the exercise cannot be timed with these caps (its duration is not finite)",
                field="body.spec.timing",
            )
        if planned_check.duration > MAX_CHECK_DURATION_S:
            hours = planned_check.duration / 3600.0
            raise ValidationProblem(
                f"the exercise would last {hours:.3g} h (checked part); at most"
                f" {MAX_CHECK_DURATION_S / 3600:g} h can be previewed: raise the speed or lower"
                " the repetitions and rests",
                field="body.spec.timing",
            )
    except TrajectoryError as exc:
        return _unplannable(spec, model, envelope, profile, notes, exc)
    except (ValueError, ArithmeticError) as exc:  # degenerate caps the planner cannot time
        raise ValidationProblem(
            f"the exercise cannot be timed with these caps: {exc}", field="body.spec.timing"
        ) from None
    duration = max(planned_check.duration, 1e-9)
    rate = float(np.clip(MAX_CHECK_SAMPLES / duration, MIN_CHECK_RATE_HZ, CHECK_RATE_HZ))
    try:
        report = check_feasibility(planned_check, model, envelope, profile, rate_hz=rate)
        t = np.linspace(0.0, planned.duration, req.max_points)
        x = planned.evaluate(t)
    except (ValueError, ArithmeticError) as exc:
        raise ValidationProblem(
            f"the exercise cannot be sampled: {exc}", field="body.spec"
        ) from None
    notes.extend(planned.notes)
    speed = np.hypot(x.pd[:, 0], x.pd[:, 1])
    return PreviewResult(
        feasible=report.feasible,
        violations=[ViolationRead.of(v) for v in report.violations],
        duration_s=planned.duration,
        samples_checked=report.samples_checked,
        check_rate_hz=report.rate_hz,
        repetitions_checked=reps_checked,
        notes=notes,
        space=planned.space,
        machine_range=RangeDeg.of(PatientEnvelope.machine(model)),
        patient_range=RangeDeg.of(envelope) if envelope else None,
        max_ee_speed_mm_s=units.to_mm(planned.limits.ee_speed),
        t=_round(t, 4),
        path_mm=_pairs(units.to_mm(x.p), 3),
        q_deg=_pairs(units.to_deg(x.q), 4),
        ee_speed_mm_s=_round(units.to_mm(speed), 3),
    )


def _unplannable(
    spec: ExerciseSpec,
    model: RobotModel,
    envelope: PatientEnvelope | None,
    profile: PatientProfile | None,
    notes: list[str],
    exc: TrajectoryError,
) -> PreviewResult:
    """The geometry cannot be built: the feasibility report says why; nothing to draw."""
    try:
        report: FeasibilityReport = check_feasibility(spec, model, envelope, profile)
    except (ValueError, ArithmeticError) as err:
        raise ValidationProblem(f"the exercise cannot be built: {err}", field="body.spec") from None
    notes.append(str(exc))
    return PreviewResult(
        feasible=False,
        violations=[ViolationRead.of(v) for v in report.violations],
        duration_s=0.0,
        samples_checked=0,
        check_rate_hz=0.0,
        repetitions_checked=0,
        notes=notes,
        space=None,
        machine_range=RangeDeg.of(PatientEnvelope.machine(model)),
        patient_range=RangeDeg.of(envelope) if envelope else None,
        max_ee_speed_mm_s=units.to_mm(
            min(envelope.max_ee_speed, model.max_ee_speed) if envelope else model.max_ee_speed
        ),
        t=[],
        path_mm=[],
        q_deg=[],
        ee_speed_mm_s=[],
    )
