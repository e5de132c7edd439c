"""Patient use cases. Services never commit (the request scope does); every read or change of
patient data writes an audit entry (ids and field names only, never values)."""

from __future__ import annotations

import uuid
from collections.abc import Sequence

from fastapi import Request
from sqlalchemy.orm import Session

from backend.audit import record
from backend.core.errors import ConflictError
from backend.core.pagination import PageParams, SortSpec
from backend.core.security import Principal
from backend.models.base import utcnow
from backend.models.clinical import Patient
from backend.patients.repository import PatientRepository
from backend.patients.schemas import ConsentIn, PatientCreate, PatientUpdate, rom_si
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile

__all__ = [
    "archive_patient",
    "create_patient",
    "get_patient",
    "list_patients",
    "patient_envelope",
    "patient_profile",
    "update_patient",
]


def _apply_consent(p: Patient, c: ConsentIn) -> None:
    p.consent_given = c.given
    p.consent_date = c.date
    p.consent_scope = c.scope or ""


def create_patient(
    db: Session, principal: Principal, data: PatientCreate, request: Request | None
) -> Patient:
    repo = PatientRepository(db, principal.clinic_id)
    if repo.identifier_taken(data.identifier):
        raise ConflictError(
            "a patient with this identifier already exists in the clinic", field="body.identifier"
        )
    p = Patient(
        identifier=data.identifier,
        given_name=data.given_name,
        family_name=data.family_name,
        birth_date=data.birth_date,
        sex=data.sex,
        affected_side=data.affected_side,
        diagnosis=data.diagnosis or "",
        body_mass=data.body_mass_kg,
        upper_arm_length=units.mm(data.upper_arm_length_mm),
        forearm_length=units.mm(data.forearm_length_mm),
        max_ee_speed=units.mm(data.max_ee_speed_mm_s),
        notes=data.notes,
        **rom_si(data.rom),
    )
    _apply_consent(p, data.consent)
    repo.add(p)
    record(db, principal, "patient.create", "patient", p.id, request)
    return p


def get_patient(
    db: Session,
    principal: Principal,
    patient_id: uuid.UUID,
    request: Request | None,
    *,
    audit: bool = True,
) -> Patient:
    """The patient (404 for unknown ids and other clinics' patients)."""
    p = PatientRepository(db, principal.clinic_id).get_or_404(patient_id)
    if audit:
        record(db, principal, "patient.read", "patient", p.id, request)
    return p


def list_patients(
    db: Session,
    principal: Principal,
    page: PageParams,
    sort: SortSpec,
    request: Request | None,
    **filters: object,
) -> tuple[Sequence[Patient], int]:
    repo = PatientRepository(db, principal.clinic_id)
    items, total = repo.list(page, sort, *repo.filters(**filters))  # type: ignore[arg-type]
    record(
        db,
        principal,
        "patient.list",
        "patient",
        None,
        request,
        {"count": len(items), "total": total, "ids": [str(p.id) for p in items]},
    )
    return items, total


def update_patient(
    db: Session,
    principal: Principal,
    patient_id: uuid.UUID,
    data: PatientUpdate,
    request: Request | None,
) -> Patient:
    repo = PatientRepository(db, principal.clinic_id)
    p = repo.get_or_404(patient_id)
    fields = sorted(data.model_fields_set)
    if data.identifier is not None and data.identifier != p.identifier:
        if repo.identifier_taken(data.identifier, exclude=p.id):
            raise ConflictError(
                "a patient with this identifier already exists in the clinic",
                field="body.identifier",
            )
        p.identifier = data.identifier
    for name in ("given_name", "family_name", "birth_date", "sex", "affected_side", "notes"):
        value = getattr(data, name)
        if value is not None:
            setattr(p, name, value)
    if "diagnosis" in data.model_fields_set:
        p.diagnosis = data.diagnosis or ""
    if data.body_mass_kg is not None:
        p.body_mass = data.body_mass_kg
    if data.upper_arm_length_mm is not None:
        p.upper_arm_length = units.mm(data.upper_arm_length_mm)
    if data.forearm_length_mm is not None:
        p.forearm_length = units.mm(data.forearm_length_mm)
    if data.max_ee_speed_mm_s is not None:
        p.max_ee_speed = units.mm(data.max_ee_speed_mm_s)
    if data.rom is not None:
        for key, value in rom_si(data.rom).items():
            setattr(p, key, value)
    if data.consent is not None:
        _apply_consent(p, data.consent)
    p.updated_at = utcnow()
    db.flush()
    record(db, principal, "patient.update", "patient", p.id, request, {"fields": fields})
    return p


def archive_patient(
    db: Session, principal: Principal, patient_id: uuid.UUID, request: Request | None
) -> Patient:
    """Archive (soft-delete): the record and its history stay, lists hide it by default."""
    p = PatientRepository(db, principal.clinic_id).get_or_404(patient_id)
    if p.archived_at is None:
        p.archived_at = utcnow()
        db.flush()
    record(db, principal, "patient.archive", "patient", p.id, request)
    return p


def patient_envelope(p: Patient, model: RobotModel | None = None) -> PatientEnvelope:
    """The patient's ROM and speed caps as the controller sees them (SI), never looser than
    the machine."""
    model = model or default_robot()
    return PatientEnvelope(
        shoulder_min=max(p.shoulder_min, model.shoulder.lower),
        shoulder_max=min(p.shoulder_max, model.shoulder.upper),
        elbow_min=max(p.elbow_min, model.elbow.lower),
        elbow_max=min(p.elbow_max, model.elbow.upper),
        max_ee_speed=min(p.max_ee_speed, model.max_ee_speed),
    )


def patient_profile(p: Patient, model: RobotModel | None = None) -> PatientProfile:
    """Anthropometrics and envelope for the controller (``controller.model.PatientProfile``)."""
    return PatientProfile(
        body_mass=p.body_mass,
        upper_arm_length=p.upper_arm_length,
        forearm_length=p.forearm_length,
        envelope=patient_envelope(p, model),
    )
