"""Assessment use cases (patient data: every read and change is audited). No commits.

A robot-measured ROM changes the patient's ROM only through :func:`apply_rom`, the explicit
confirmation of a logged-in user (a therapist or an admin)."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from typing import Any

from fastapi import Request
from sqlalchemy.orm import Session

from backend.assessments.repository import AssessmentRepository
from backend.assessments.schemas import AssessmentCreate, AssessmentUpdate, FmaUeIn
from backend.audit import record
from backend.core.errors import ConflictError, ValidationProblem
from backend.core.pagination import PageParams, SortSpec
from backend.core.security import Principal
from backend.models.base import utcnow
from backend.models.clinical import Assessment, Patient
from backend.patients.repository import PatientRepository
from backend.patients.schemas import rom_si
from backend.sessions.repository import SessionRepository
from backend.telemetry.metrics import measured_rom
from backend.telemetry.service import load_block
from controller.model.params import default_robot

__all__ = [
    "apply_rom",
    "create_assessment",
    "delete_assessment",
    "get_assessment",
    "list_assessments",
    "update_assessment",
]


def _set_fma(a: Assessment, f: FmaUeIn | None) -> None:
    a.fma_ue_total = f.total if f else None
    a.fma_ue_items = dict(f.items) if f and f.items else None


def _clip_to_machine(rom: dict[str, float]) -> dict[str, float]:
    m = default_robot()
    out = {
        "shoulder_min": max(rom["shoulder_min"], m.shoulder.lower),
        "shoulder_max": min(rom["shoulder_max"], m.shoulder.upper),
        "elbow_min": max(rom["elbow_min"], m.elbow.lower),
        "elbow_max": min(rom["elbow_max"], m.elbow.upper),
    }
    return out


def create_assessment(
    db: Session, principal: Principal, data: AssessmentCreate, request: Request | None
) -> Assessment:
    cid = principal.clinic_id
    patient = PatientRepository(db, cid).get(data.patient_id)
    if patient is None:
        raise ValidationProblem("no patient with this id in your clinic", field="body.patient_id")
    if data.session_id is not None:
        s = SessionRepository(db, cid).get(data.session_id)
        if s is None or s.patient_id != patient.id:
            raise ValidationProblem(
                "no session with this id for this patient", field="body.session_id"
            )
    rom: dict[str, float] | None = rom_si(data.rom) if data.rom else None
    if data.rom_from_session:
        assert data.session_id is not None
        block = load_block(db, cid, data.session_id, ["q_shoulder", "q_elbow"])
        measured = measured_rom(block)
        if measured is None:
            raise ValidationProblem(
                "the session has no joint-angle telemetry to measure a ROM from",
                field="body.rom_from_session",
            )
        rom = _clip_to_machine(measured)
        if rom["shoulder_max"] <= rom["shoulder_min"] or rom["elbow_max"] <= rom["elbow_min"]:
            raise ValidationProblem(
                "the measured ROM is empty inside the machine limits",
                field="body.rom_from_session",
            )
    a = Assessment(
        patient_id=patient.id,
        session_id=data.session_id,
        assessor_id=principal.id if principal.kind == "user" else None,
        assessed_at=data.assessed_at or utcnow(),
        ashworth=data.ashworth.model_dump(exclude_none=True) if data.ashworth else None,
        pain_before=data.pain.before if data.pain else None,
        pain_after=data.pain.after if data.pain else None,
        rom=rom,
        notes=data.notes,
    )
    _set_fma(a, data.fma_ue)
    AssessmentRepository(db, cid).add(a)
    record(db, principal, "assessment.create", "assessment", a.id, request,
           {"patient_id": str(patient.id)})  # fmt: skip
    return a


def get_assessment(
    db: Session, principal: Principal, assessment_id: uuid.UUID, request: Request | None
) -> Assessment:
    a = AssessmentRepository(db, principal.clinic_id).get_or_404(assessment_id)
    record(db, principal, "assessment.read", "assessment", a.id, request)
    return a


def list_assessments(
    db: Session,
    principal: Principal,
    page: PageParams,
    sort: SortSpec,
    request: Request | None,
    **filters: Any,
) -> tuple[Sequence[Assessment], int]:
    repo = AssessmentRepository(db, principal.clinic_id)
    items, total = repo.list(page, sort, *repo.filters(**filters))
    record(db, principal, "assessment.list", "assessment", None, request,
           {"count": len(items), "total": total, "ids": [str(a.id) for a in items]})  # fmt: skip
    return items, total


def update_assessment(
    db: Session,
    principal: Principal,
    assessment_id: uuid.UUID,
    data: AssessmentUpdate,
    request: Request | None,
) -> Assessment:
    a = AssessmentRepository(db, principal.clinic_id).get_or_404(assessment_id)
    fields = data.model_fields_set
    if "rom" in fields:
        if a.rom_applied_at is not None:
            raise ConflictError(
                "the measured ROM was already applied to the patient; record a new assessment",
                field="body.rom",
            )
        a.rom = rom_si(data.rom) if data.rom else None
    if data.assessed_at is not None:
        a.assessed_at = data.assessed_at
    if "fma_ue" in fields:
        _set_fma(a, data.fma_ue)
    if "ashworth" in fields:
        a.ashworth = data.ashworth.model_dump(exclude_none=True) if data.ashworth else None
    if "pain" in fields:
        a.pain_before = data.pain.before if data.pain else None
        a.pain_after = data.pain.after if data.pain else None
    if data.notes is not None:
        a.notes = data.notes
    if not (a.fma_ue_total is not None or a.ashworth or a.rom or a.pain_before is not None
            or a.pain_after is not None):  # fmt: skip
        raise ValidationProblem("an assessment must keep at least one instrument", field="body")
    a.updated_at = utcnow()
    db.flush()
    record(db, principal, "assessment.update", "assessment", a.id, request,
           {"fields": sorted(fields)})  # fmt: skip
    return a


def delete_assessment(
    db: Session, principal: Principal, assessment_id: uuid.UUID, request: Request | None
) -> None:
    repo = AssessmentRepository(db, principal.clinic_id)
    a = repo.get_or_404(assessment_id)
    record(db, principal, "assessment.delete", "assessment", a.id, request)
    repo.delete(a)


def apply_rom(
    db: Session, principal: Principal, assessment_id: uuid.UUID, request: Request | None
) -> tuple[Assessment, Patient]:
    """Make the assessment's measured ROM the patient's ROM (409 if it has none or was
    applied already)."""
    a = AssessmentRepository(db, principal.clinic_id).get_or_404(assessment_id)
    if not a.rom:
        raise ConflictError("this assessment has no measured ROM to apply", field="rom")
    if a.rom_applied_at is not None:
        raise ConflictError("this ROM was already applied", field="rom_applied_at")
    patient = PatientRepository(db, principal.clinic_id).get_or_404(a.patient_id)
    rom = _clip_to_machine(a.rom)
    for key, value in rom.items():
        setattr(patient, key, value)
    now = utcnow()
    patient.updated_at = now
    a.rom_applied_at = now
    a.rom_applied_by_id = principal.id
    a.updated_at = now
    db.flush()
    record(db, principal, "assessment.apply_rom", "assessment", a.id, request,
           {"patient_id": str(patient.id)})  # fmt: skip
    record(db, principal, "patient.update", "patient", patient.id, request,
           {"fields": ["rom"], "from_assessment": str(a.id)})  # fmt: skip
    return a, patient
