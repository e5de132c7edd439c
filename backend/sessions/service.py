"""Therapy session use cases: create, read, list, update, delete (planned only), lifecycle
transitions and events. Services never commit.

Transitions go through :func:`apply_action`, which takes an :class:`Actor` rather than an HTTP
principal so that the robot link (issue 5) can drive the same state machine: the console's
``POST /sessions/{id}/<action>`` and a controller's state report end in the same code, the same
409 for illegal transitions and the same events.
"""

from __future__ import annotations

import datetime as dt
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from fastapi import Request
from sqlalchemy.orm import Session

from backend.audit import record
from backend.core.errors import ConflictError, NotFoundError, ValidationProblem
from backend.core.pagination import PageParams, SortSpec
from backend.core.security import Principal
from backend.exercises.repository import ExerciseRepository, ExerciseVersionRepository
from backend.exercises.service import mark_used
from backend.models.base import utcnow
from backend.models.clinical import ExerciseVersion, SessionEvent, TherapySession
from backend.patients.repository import PatientRepository
from backend.plans.repository import PlanRepository
from backend.sessions.repository import EventRepository, SessionRepository
from backend.sessions.schemas import EventCreate, SessionCreate, SessionUpdate
from backend.sessions.state import (
    TERMINAL,
    IllegalTransitionError,
    SessionAction,
    SessionStatus,
    next_state,
)

__all__ = [
    "Actor",
    "add_event",
    "apply_action",
    "create_session",
    "delete_session",
    "get_session",
    "list_events",
    "list_sessions",
    "update_session",
]

WithVersion = tuple[TherapySession, ExerciseVersion]


@dataclass(frozen=True, slots=True)
class Actor:
    """Who drives a session: a console principal, or a robot (``kind="robot"``)."""

    kind: Literal["user", "api_key", "robot", "system"]
    id: uuid.UUID | None
    clinic_id: uuid.UUID
    label: str = ""
    principal: Principal | None = None

    @classmethod
    def of(cls, principal: Principal) -> Actor:
        return cls(principal.kind, principal.id, principal.clinic_id, principal.label, principal)

    @property
    def source(self) -> str:
        return "robot" if self.kind == "robot" else "system" if self.kind == "system" else "console"


def _audit(
    db: Session,
    actor: Actor,
    action: str,
    entity_id: uuid.UUID | None,
    request: Request | None,
    detail: dict[str, Any] | None = None,
) -> None:
    if actor.principal is not None:
        record(db, actor.principal, action, "session", entity_id, request, detail)
    else:
        record(
            db, None, action, "session", entity_id, request, detail,
            clinic_id=actor.clinic_id, actor_type=actor.kind,
            actor_id=str(actor.id) if actor.id else None, actor_label=actor.label,
        )  # fmt: skip


def _version(db: Session, clinic_id: uuid.UUID, s: TherapySession) -> ExerciseVersion:
    v = SessionRepository(db, clinic_id).versions_of([s.exercise_version_id])
    return v[s.exercise_version_id]


def create_session(
    db: Session, principal: Principal, data: SessionCreate, request: Request | None
) -> WithVersion:
    cid = principal.clinic_id
    repo = SessionRepository(db, cid)
    patient = PatientRepository(db, cid).get(data.patient_id)
    if patient is None:
        raise ValidationProblem("no patient with this id in your clinic", field="body.patient_id")
    if patient.archived_at is not None:
        raise ValidationProblem("the patient is archived", field="body.patient_id")
    exercise = ExerciseRepository(db, cid).get(data.exercise_id)
    if exercise is None:
        raise ValidationProblem("no exercise with this id in your clinic", field="body.exercise_id")
    if exercise.archived_at is not None:
        raise ValidationProblem("the exercise is archived", field="body.exercise_id")
    vno = data.exercise_version or exercise.current_version
    try:
        version = ExerciseVersionRepository(db, cid).get_version(exercise.id, vno, for_update=True)
    except NotFoundError:  # a reference in the body: 422 naming the field
        raise ValidationProblem(
            f"exercise has no version {vno}", field="body.exercise_version"
        ) from None
    if data.robot_id is not None and repo.robot(data.robot_id) is None:
        raise ValidationProblem("no robot with this id in your clinic", field="body.robot_id")
    therapist_id = data.therapist_id
    if therapist_id is None and principal.kind == "user":
        therapist_id = principal.id
    if therapist_id is not None and repo.user(therapist_id) is None:
        raise ValidationProblem("no user with this id in your clinic", field="body.therapist_id")
    if data.plan_id is not None:
        plan = PlanRepository(db, cid).get(data.plan_id)
        if plan is None or plan.patient_id != patient.id:
            raise ValidationProblem(
                "no therapy plan with this id for this patient", field="body.plan_id"
            )
    s = repo.add(
        TherapySession(
            patient_id=patient.id,
            therapist_id=therapist_id,
            robot_id=data.robot_id,
            exercise_version_id=version.id,
            plan_id=data.plan_id,
            status=SessionStatus.PLANNED.value,
            scheduled_at=data.scheduled_at or utcnow(),
            pain_before=data.pain_before,
            notes=data.notes,
        )
    )
    mark_used(version)
    db.flush()
    record(db, principal, "session.create", "session", s.id, request,
           {"patient_id": str(patient.id), "exercise_version_id": str(version.id)})  # fmt: skip
    return s, version


def get_session(
    db: Session, principal: Principal, session_id: uuid.UUID, request: Request | None
) -> WithVersion:
    s, version = SessionRepository(db, principal.clinic_id).get_with_version_or_404(session_id)
    record(db, principal, "session.read", "session", s.id, request)
    return s, version


def list_sessions(
    db: Session,
    principal: Principal,
    page: PageParams,
    sort: SortSpec,
    request: Request | None,
    **filters: Any,
) -> tuple[list[WithVersion], int]:
    repo = SessionRepository(db, principal.clinic_id)
    items, total = repo.list(page, sort, *repo.filters(**filters))
    versions = repo.versions_of([s.exercise_version_id for s in items])
    record(db, principal, "session.list", "session", None, request,
           {"count": len(items), "total": total, "ids": [str(s.id) for s in items]})  # fmt: skip
    return [(s, versions[s.exercise_version_id]) for s in items], total


def update_session(
    db: Session,
    principal: Principal,
    session_id: uuid.UUID,
    data: SessionUpdate,
    request: Request | None,
) -> WithVersion:
    repo = SessionRepository(db, principal.clinic_id)
    s = repo.get_for_update(session_id)
    fields = data.model_fields_set
    if fields & {"robot_id", "scheduled_at"} and s.status != SessionStatus.PLANNED.value:
        raise ConflictError(
            f"robot_id and scheduled_at change only while planned; the session is {s.status}",
            field="body.robot_id" if "robot_id" in fields else "body.scheduled_at",
        )
    if "robot_id" in fields:
        if data.robot_id is not None and repo.robot(data.robot_id) is None:
            raise ValidationProblem("no robot with this id in your clinic", field="body.robot_id")
        s.robot_id = data.robot_id
    if data.scheduled_at is not None:
        s.scheduled_at = data.scheduled_at
    for name in ("notes", "outcome"):
        value = getattr(data, name)
        if value is not None:
            setattr(s, name, value)
    for name in ("pain_before", "pain_after"):
        if name in fields:
            setattr(s, name, getattr(data, name))
    s.updated_at = utcnow()
    db.flush()
    record(db, principal, "session.update", "session", s.id, request,
           {"fields": sorted(fields)})  # fmt: skip
    return s, _version(db, principal.clinic_id, s)


def delete_session(
    db: Session, principal: Principal, session_id: uuid.UUID, request: Request | None
) -> None:
    """Delete a session that never started (a clinical record, once started, is kept)."""
    repo = SessionRepository(db, principal.clinic_id)
    s = repo.get_for_update(session_id)
    if s.status != SessionStatus.PLANNED.value:
        raise ConflictError(
            f"only planned sessions can be deleted; this one is {s.status}", field="status"
        )
    record(db, principal, "session.delete", "session", s.id, request)
    repo.delete(s)


def _event(
    db: Session,
    actor: Actor,
    s: TherapySession,
    kind: str,
    priority: str,
    message: str,
    *,
    at: dt.datetime,
    t: float | None = None,
    data: dict[str, Any] | None = None,
) -> SessionEvent:
    return EventRepository(db, actor.clinic_id).add(
        SessionEvent(
            session_id=s.id, at=at, t=t, kind=kind, priority=priority, message=message,
            data=data, source=actor.source, actor_id=str(actor.id) if actor.id else None,
        )
    )  # fmt: skip


class Unset:
    """The type of :data:`UNSET`: no value given."""


UNSET = Unset()


def apply_action(
    db: Session,
    actor: Actor,
    session_id: uuid.UUID,
    action: SessionAction | str,
    request: Request | None = None,
    *,
    message: str | None = None,
    outcome: str | None = None,
    pain_after: int | None = None,
    t: float | None = None,
    data: dict[str, Any] | None = None,
    summary: dict[str, Any] | Unset | None = UNSET,
) -> WithVersion:
    """Move the session through ``action`` (409 :class:`ConflictError` naming the current
    state if not allowed), stamp start/end times, and record the events: a ``state_change``
    for every transition, plus ``stop`` (medium) or ``estop`` (high) for those actions.

    A transition that ends the session stores the telemetry's summary: ``summary`` when the
    caller computed it before its write transaction (:func:`terminal_summary`; decoding a
    session's telemetry inside it held SQLite's write turn for up to 0.25 s), else computed
    here."""
    act = SessionAction(action)
    repo = SessionRepository(db, actor.clinic_id)
    s = repo.get_for_update(session_id)
    current = SessionStatus(s.status)
    try:
        new = next_state(current, act)
    except IllegalTransitionError as exc:
        raise ConflictError(str(exc), field="status") from None
    now = utcnow()
    if act == SessionAction.START and s.started_at is None:
        s.started_at = now
    if new in TERMINAL:
        s.ended_at = now
    if outcome is not None:
        s.outcome = outcome
    if pain_after is not None:
        s.pain_after = pain_after
    s.status = new.value
    s.updated_at = now
    if act in (SessionAction.STOP, SessionAction.ESTOP):
        high = act == SessionAction.ESTOP
        default = "emergency stop" if high else "stopped by the therapist"
        _event(db, actor, s, act.value, "high" if high else "medium", message or default,
               at=now, t=t, data=data)  # fmt: skip
    _event(
        db, actor, s, "state_change", "info",
        f"{current.value} -> {new.value}" + (f": {message}" if message else ""),
        at=now, t=t, data={"from": current.value, "to": new.value, "action": act.value},
    )  # fmt: skip
    if new in TERMINAL:
        if isinstance(summary, Unset):
            from backend.telemetry.service import summarise_session

            summary = summarise_session(db, actor.clinic_id, s.id)
        s.summary = summary
    db.flush()
    _audit(db, actor, f"session.{act.value}", s.id, request,
           {"from": current.value, "to": new.value})  # fmt: skip
    return s, _version(db, actor.clinic_id, s)


def terminal_summary(
    database: Any, clinic_id: uuid.UUID, session_id: uuid.UUID
) -> dict[str, Any] | None:
    """The telemetry summary a session's end stores, computed in a read session before the
    write transaction that :func:`apply_action` runs in (blocking; decoding a session's
    telemetry inside that transaction held SQLite's write turn for up to 0.25 s).

    Not in a process pool: measured on this 2-core machine with 20 robots ending sessions
    together, pool processes took the cores from the server (the console's worst minute went
    from 0.54 to about 1 s), while here the work is bounded by this process's GIL."""
    from backend.telemetry.service import summarise_session

    with database.reader() as db:
        return summarise_session(db, clinic_id, session_id)


def add_event(
    db: Session,
    principal: Principal,
    session_id: uuid.UUID,
    data: EventCreate,
    request: Request | None,
) -> SessionEvent:
    s = SessionRepository(db, principal.clinic_id).get_or_404(session_id)
    ev = _event(db, Actor.of(principal), s, data.kind, data.priority, data.message,
                at=utcnow(), t=data.t, data=data.data)  # fmt: skip
    record(db, principal, "session.event.create", "session", s.id, request,
           {"event_id": str(ev.id), "kind": data.kind})  # fmt: skip
    return ev


def list_events(
    db: Session,
    principal: Principal,
    session_id: uuid.UUID,
    page: PageParams,
    sort: SortSpec,
    request: Request | None,
    *,
    kind: Sequence[str] | None = None,
    priority: Sequence[str] | None = None,
) -> tuple[Sequence[SessionEvent], int]:
    s = SessionRepository(db, principal.clinic_id).get_or_404(session_id)
    items, total = EventRepository(db, principal.clinic_id).of_session(
        s.id, page, sort, kind=kind, priority=priority
    )
    record(db, principal, "session.events.read", "session", s.id, request,
           {"count": len(items)})  # fmt: skip
    return items, total
