"""Clinic interoperability use cases: the FHIR export of a patient, the robot ROM assessment
of a session, and the clinic admins' webhook endpoints. Services never commit."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from typing import Any
from urllib.parse import urlsplit

from fastapi import Request
from sqlalchemy.orm import Session

from backend.assessments.repository import AssessmentRepository
from backend.assessments.rom import RomEnvelope, rom_envelope
from backend.audit import record
from backend.core.errors import ConflictError, ProblemError, ValidationProblem
from backend.core.pagination import PageParams, SortSpec
from backend.core.security import Principal
from backend.models.base import utcnow
from backend.models.clinical import Assessment, TherapySession
from backend.models.reports import WebhookDelivery, WebhookEndpoint
from backend.reports.fhir import FhirExportError, FhirSession, build_bundle, validated_bundle
from backend.reports.repository import DeliveryRepository, EndpointRepository, ReportRepository
from backend.reports.service import Writer, analyses_for
from backend.reports.webhooks import new_secret
from backend.telemetry.service import load_block
from controller.model.params import default_robot

__all__ = [
    "create_endpoint",
    "delete_endpoint",
    "fhir_export",
    "list_deliveries",
    "rom_assessment",
    "update_endpoint",
]


class FhirInvalidError(ProblemError):
    status, slug, title = 500, "fhir-export-invalid", "FHIR Export Failed Validation"


def _software_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"pneumarm {version('pneumarm')}"
    except PackageNotFoundError:  # pragma: no cover - source tree without install
        return "pneumarm (unknown version)"


def fhir_export(db: Session, principal: Principal, patient_id: uuid.UUID, request: Request | None,
                writer: Writer | None) -> dict[str, Any]:
    """The patient's FHIR R4B Bundle, validated (fhir.resources + our checks)."""
    from backend.patients.repository import PatientRepository

    cid = principal.clinic_id
    patient = PatientRepository(db, cid).get_or_404(patient_id)
    rr = ReportRepository(db, cid)
    sessions = rr.sessions_of(patient.id, None, None)
    bundles = analyses_for(db, cid, sessions, patient, writer)
    robots = rr.robots([s.robot_id for s in sessions])
    exercises = rr.exercises([b.version.exercise_id for b in bundles])
    items = [FhirSession(b.session, b.version,
                         exercises[b.version.exercise_id].name
                         if b.version.exercise_id in exercises else b.version.name,
                         robots.get(b.session.robot_id) if b.session.robot_id else None,
                         b.result) for b in bundles]
    assessments = rr.assessments_of(patient.id, None, None)
    raw = build_bundle(patient, items, assessments, _software_version(), utcnow())
    try:
        out = validated_bundle(raw)
    except FhirExportError as exc:
        raise FhirInvalidError(str(exc)) from None
    record(db, principal, "report.fhir.export", "patient", patient.id, request,
           {"entries": len(out.get("entry", [])), "sessions": len(sessions)})
    return out


ROM_MODE = "rom-assessment"
ROM_NOTES = "Robot ROM assessment (envelope of the running state)"


def _rom_of(db: Session, cid: uuid.UUID, s: Any) -> tuple[dict[str, float], RomEnvelope]:
    env = rom_envelope(load_block(db, cid, s.id, ["state", "q_shoulder", "q_elbow"]))
    if env is None:
        raise ConflictError("the session has too few measured joint angles in the running "
                            "state to measure a range of motion", field="telemetry")
    m = default_robot()
    rom = {"shoulder_min": max(env.shoulder_min, m.shoulder.lower),
           "shoulder_max": min(env.shoulder_max, m.shoulder.upper),
           "elbow_min": max(env.elbow_min, m.elbow.lower),
           "elbow_max": min(env.elbow_max, m.elbow.upper)}
    if rom["shoulder_max"] <= rom["shoulder_min"] or rom["elbow_max"] <= rom["elbow_min"]:
        raise ConflictError("the measured range is empty inside the machine limits",
                            field="telemetry")
    return rom, env


def _proposal(db: Session, cid: uuid.UUID, session_id: uuid.UUID) -> Assessment | None:
    """The robot ROM proposal already recorded from this session (not yet applied)."""
    from sqlalchemy import select

    return db.scalars(select(Assessment).where(
        Assessment.clinic_id == cid, Assessment.session_id == session_id,
        Assessment.rom.is_not(None), Assessment.rom_applied_at.is_(None),
    ).order_by(Assessment.assessed_at.desc()).limit(1)).first()


def _session_mode(db: Session, cid: uuid.UUID, s: Any) -> str | None:
    v = ReportRepository(db, cid).versions([s.exercise_version_id]).get(s.exercise_version_id)
    return v.mode if v is not None else None


def rom_assessment(db: Session, principal: Principal, session_id: uuid.UUID, notes: str,
                   request: Request | None) -> tuple[Assessment, RomEnvelope]:
    """Record the ROM envelope of a ROM-assessment session (exercise mode ``rom-assessment``:
    the patient moved in the robot's low-stiffness mode) as an assessment, NOT applied to the
    patient (that needs ``POST /assessments/{id}/apply-rom``). The proposal made when the
    session ended (:func:`propose_rom`) is returned instead of a second one."""
    from backend.sessions.repository import SessionRepository

    cid = principal.clinic_id
    s = SessionRepository(db, cid).get_or_404(session_id)
    if s.started_at is None:
        raise ConflictError("the session has not started: no movement to measure", field="status")
    mode = _session_mode(db, cid, s)
    if mode != ROM_MODE:
        raise ConflictError(f"the session's exercise mode is {mode!r}: a ROM assessment needs "
                            f"a {ROM_MODE!r} session (the robot follows the patient with minimal "
                            "stiffness)", field="mode")
    rom, env = _rom_of(db, cid, s)
    a = _proposal(db, cid, s.id)
    if a is not None:
        if notes:
            a.notes = notes
        return a, env
    a = Assessment(patient_id=s.patient_id, session_id=s.id,
                   assessor_id=principal.id if principal.kind == "user" else None,
                   assessed_at=s.ended_at or utcnow(), rom=rom, notes=notes or ROM_NOTES)
    AssessmentRepository(db, cid).add(a)
    record(db, principal, "assessment.create", "assessment", a.id, request,
           {"patient_id": str(s.patient_id), "from_session": str(s.id), "kind": "robot-rom"})
    return a, env


def needs_rom_proposal(db: Session, clinic_id: uuid.UUID, session_id: uuid.UUID) -> bool:
    """A finished ROM-assessment session without a proposal yet."""
    s = db.get(TherapySession, session_id)
    return (s is not None and s.clinic_id == clinic_id and s.started_at is not None
            and s.status in ("completed", "stopped")
            and _session_mode(db, clinic_id, s) == ROM_MODE
            and _proposal(db, clinic_id, s.id) is None)


def propose_rom(db: Session, clinic_id: uuid.UUID, session_id: uuid.UUID) -> Assessment | None:
    """When a ROM-assessment session ends (the background analysis queue): record its envelope
    as a proposed assessment for the therapist to confirm; None if the session is of another
    mode, already has a proposal, or has too little telemetry. Never applies it."""
    s = db.get(TherapySession, session_id)
    if s is None or s.clinic_id != clinic_id or s.started_at is None:
        return None
    if _session_mode(db, clinic_id, s) != ROM_MODE or _proposal(db, clinic_id, s.id) is not None:
        return None
    try:
        rom, _ = _rom_of(db, clinic_id, s)
    except ConflictError:
        return None
    a = Assessment(patient_id=s.patient_id, session_id=s.id, assessor_id=None,
                   assessed_at=s.ended_at or utcnow(), rom=rom,
                   notes=ROM_NOTES + ", proposed when the session ended")
    AssessmentRepository(db, clinic_id).add(a)
    record(db, None, "assessment.create", "assessment", a.id, None,
           {"patient_id": str(s.patient_id), "from_session": str(s.id), "kind": "robot-rom"},
           clinic_id=clinic_id, actor_type="system", actor_label="ROM assessment")
    return a


# --------------------------------------------------------------------------- webhooks


def check_url(url: str, dev: bool) -> str:
    """An endpoint URL: http(s) with a host, no credentials; https outside dev mode."""
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ValidationProblem("must be an http or https URL with a host", field="body.url")
    if parts.username or parts.password:
        raise ValidationProblem("must not carry credentials", field="body.url")
    if parts.scheme != "https" and not dev:
        raise ValidationProblem("must use https outside dev mode", field="body.url")
    return url


def create_endpoint(db: Session, principal: Principal, url: str, events: Sequence[str],
                    description: str, active: bool, dev: bool,
                    request: Request | None) -> WebhookEndpoint:
    ep = EndpointRepository(db, principal.clinic_id).add(WebhookEndpoint(
        url=check_url(url, dev), events=sorted(set(events)), description=description,
        active=active, secret=new_secret(), created_by_id=principal.id))
    record(db, principal, "webhook.create", "webhook_endpoint", ep.id, request,
           {"events": ep.events})
    return ep


def update_endpoint(db: Session, principal: Principal, endpoint_id: uuid.UUID,
                    changes: dict[str, Any], dev: bool, request: Request | None,
                    rotate: bool = False) -> WebhookEndpoint:
    ep = EndpointRepository(db, principal.clinic_id).get_or_404(endpoint_id)
    if "url" in changes:
        ep.url = check_url(changes["url"], dev)
    if "events" in changes:
        ep.events = sorted(set(changes["events"]))
    for k in ("description", "active"):
        if k in changes:
            setattr(ep, k, changes[k])
    if rotate:
        ep.secret = new_secret()
    ep.updated_at = utcnow()
    db.flush()
    record(db, principal, "webhook.rotate_secret" if rotate else "webhook.update",
           "webhook_endpoint", ep.id, request, {"fields": sorted(changes)})
    return ep


def delete_endpoint(db: Session, principal: Principal, endpoint_id: uuid.UUID,
                    request: Request | None) -> None:
    repo = EndpointRepository(db, principal.clinic_id)
    ep = repo.get_or_404(endpoint_id)
    record(db, principal, "webhook.delete", "webhook_endpoint", ep.id, request)
    repo.delete(ep)


def ping_endpoint(db: Session, principal: Principal, endpoint_id: uuid.UUID,
                  request: Request | None) -> WebhookDelivery:
    """Queue a ``ping`` delivery to one endpoint (to test the receiver's verification)."""
    ep = EndpointRepository(db, principal.clinic_id).get_or_404(endpoint_id)
    event_id = uuid.uuid4()
    d = DeliveryRepository(db, principal.clinic_id).add(WebhookDelivery(
        endpoint_id=ep.id, event="ping", event_id=event_id, next_attempt_at=utcnow(),
        payload={"id": str(event_id), "type": "ping", "clinic_id": str(principal.clinic_id),
                 "created_at": utcnow().isoformat().replace("+00:00", "Z"), "data": {}}))
    db.info["pneumarm.reports.queued"] = True
    record(db, principal, "webhook.ping", "webhook_endpoint", ep.id, request)
    return d


def list_deliveries(db: Session, principal: Principal, endpoint_id: uuid.UUID, page: PageParams,
                    sort: SortSpec, status: str | None) -> tuple[Sequence[WebhookDelivery], int]:
    EndpointRepository(db, principal.clinic_id).get_or_404(endpoint_id)
    repo = DeliveryRepository(db, principal.clinic_id)
    where = [WebhookDelivery.endpoint_id == endpoint_id]
    if status:
        where.append(WebhookDelivery.status == status)
    return repo.list(page, sort, *where)


def redeliver(db: Session, principal: Principal, endpoint_id: uuid.UUID, delivery_id: uuid.UUID,
              request: Request | None) -> WebhookDelivery:
    """Send a delivery again now (pending, attempts kept)."""
    EndpointRepository(db, principal.clinic_id).get_or_404(endpoint_id)
    d = DeliveryRepository(db, principal.clinic_id).get_or_404(delivery_id)
    if d.endpoint_id != endpoint_id:
        raise ValidationProblem("this delivery belongs to another endpoint", field="delivery_id")
    d.status, d.next_attempt_at = "pending", utcnow()
    db.flush()
    db.info["pneumarm.reports.queued"] = True
    record(db, principal, "webhook.redeliver", "webhook_endpoint", endpoint_id, request,
           {"delivery_id": str(delivery_id)})
    return d

