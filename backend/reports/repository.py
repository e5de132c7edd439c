"""SQL for reports (scoped by clinic): stored analyses, the rows a report reads, webhook
endpoints and deliveries. The only unscoped query is :func:`due_deliveries`, used by the
webhook dispatcher (a system worker serving every clinic)."""

from __future__ import annotations

import datetime as dt
import uuid
from collections.abc import Sequence
from typing import Any, ClassVar

from sqlalchemy import ColumnElement, or_, select
from sqlalchemy.orm import Session

from backend.core.repository import TenantRepository
from backend.models import Robot
from backend.models.clinical import (
    Assessment,
    Exercise,
    ExerciseVersion,
    Patient,
    SessionEvent,
    TherapyPlan,
    TherapyPlanItem,
    TherapySession,
)
from backend.models.reports import SessionAnalysis, WebhookDelivery, WebhookEndpoint

__all__ = [
    "AnalysisRepository",
    "DeliveryRepository",
    "EndpointRepository",
    "ReportRepository",
    "due_deliveries",
]

STOP_EVENT_KINDS = ("stop", "estop", "state_change", "fault", "alarm", "limit_hit")


class AnalysisRepository(TenantRepository[SessionAnalysis]):
    model = SessionAnalysis
    not_found_name = "session analysis"

    def of(self, session_id: uuid.UUID, version: str) -> SessionAnalysis | None:
        return self.db.scalars(
            self.select(
                SessionAnalysis.session_id == session_id,
                SessionAnalysis.analysis_version == version,
            )
        ).one_or_none()

    def of_sessions(
        self, session_ids: Sequence[uuid.UUID], version: str
    ) -> dict[uuid.UUID, SessionAnalysis]:
        out: dict[uuid.UUID, SessionAnalysis] = {}
        ids = list(session_ids)
        for k in range(0, len(ids), 500):
            stmt = self.select(
                SessionAnalysis.session_id.in_(ids[k : k + 500]),
                SessionAnalysis.analysis_version == version,
            )
            out.update({a.session_id: a for a in self.db.scalars(stmt)})
        return out

    def versions(self, session_id: uuid.UUID) -> list[str]:
        stmt = (
            select(SessionAnalysis.analysis_version)
            .where(
                SessionAnalysis.clinic_id == self.clinic_id,
                SessionAnalysis.session_id == session_id,
            )
            .order_by(SessionAnalysis.computed_at)
        )
        return list(self.db.scalars(stmt))


class ReportRepository:
    """Reads for reports, every statement scoped by ``clinic_id``."""

    def __init__(self, db: Session, clinic_id: uuid.UUID) -> None:
        self.db = db
        self.clinic_id = clinic_id

    def sessions_of(
        self,
        patient_id: uuid.UUID,
        date_from: dt.datetime | None,
        date_to: dt.datetime | None,
        limit: int = 2000,
    ) -> list[TherapySession]:
        """The patient's sessions by time (``started_at``, else ``scheduled_at``) in
        ``[date_from, date_to)``."""
        when = TherapySession.started_at
        where: list[ColumnElement[bool]] = [
            TherapySession.clinic_id == self.clinic_id,
            TherapySession.patient_id == patient_id,
        ]
        if date_from is not None:
            where.append(or_(when >= date_from, (when.is_(None)) &
                             (TherapySession.scheduled_at >= date_from)))
        if date_to is not None:
            where.append(or_(when < date_to, (when.is_(None)) &
                             (TherapySession.scheduled_at < date_to)))
        stmt = (
            select(TherapySession)
            .where(*where)
            .order_by(TherapySession.scheduled_at, TherapySession.id)
            .limit(limit)
        )
        return list(self.db.scalars(stmt))

    def versions(self, ids: Sequence[uuid.UUID]) -> dict[uuid.UUID, ExerciseVersion]:
        if not ids:
            return {}
        stmt = select(ExerciseVersion).where(
            ExerciseVersion.clinic_id == self.clinic_id, ExerciseVersion.id.in_(list(set(ids)))
        )
        return {v.id: v for v in self.db.scalars(stmt)}

    def exercises(self, ids: Sequence[uuid.UUID]) -> dict[uuid.UUID, Exercise]:
        if not ids:
            return {}
        stmt = select(Exercise).where(
            Exercise.clinic_id == self.clinic_id, Exercise.id.in_(list(set(ids)))
        )
        return {e.id: e for e in self.db.scalars(stmt)}

    def robots(self, ids: Sequence[uuid.UUID | None]) -> dict[uuid.UUID, Robot]:
        real = [i for i in set(ids) if i is not None]
        if not real:
            return {}
        stmt = select(Robot).where(Robot.clinic_id == self.clinic_id, Robot.id.in_(real))
        return {r.id: r for r in self.db.scalars(stmt)}

    def events_of(self, session_ids: Sequence[uuid.UUID]) -> dict[uuid.UUID, list[SessionEvent]]:
        """Stop-related events (stops, e-stops, state changes, faults, alarms, limit hits) of
        the sessions, by time."""
        out: dict[uuid.UUID, list[SessionEvent]] = {i: [] for i in session_ids}
        ids = list(session_ids)
        for k in range(0, len(ids), 500):
            stmt = (
                select(SessionEvent)
                .where(
                    SessionEvent.clinic_id == self.clinic_id,
                    SessionEvent.session_id.in_(ids[k : k + 500]),
                    SessionEvent.kind.in_(STOP_EVENT_KINDS),
                )
                .order_by(SessionEvent.at)
            )
            for e in self.db.scalars(stmt):
                out[e.session_id].append(e)
        return out

    def assessments_of(
        self, patient_id: uuid.UUID, date_from: dt.datetime | None, date_to: dt.datetime | None
    ) -> list[Assessment]:
        where: list[ColumnElement[bool]] = [
            Assessment.clinic_id == self.clinic_id,
            Assessment.patient_id == patient_id,
        ]
        if date_from is not None:
            where.append(Assessment.assessed_at >= date_from)
        if date_to is not None:
            where.append(Assessment.assessed_at < date_to)
        return list(self.db.scalars(select(Assessment).where(*where).order_by(
            Assessment.assessed_at)))

    def plans_of(self, patient_id: uuid.UUID) -> list[tuple[TherapyPlan, list[TherapyPlanItem]]]:
        plans = list(
            self.db.scalars(
                select(TherapyPlan)
                .where(TherapyPlan.clinic_id == self.clinic_id,
                       TherapyPlan.patient_id == patient_id)
                .order_by(TherapyPlan.start_date)
            )
        )
        if not plans:
            return []
        items: dict[uuid.UUID, list[TherapyPlanItem]] = {p.id: [] for p in plans}
        stmt = (
            select(TherapyPlanItem)
            .where(TherapyPlanItem.clinic_id == self.clinic_id,
                   TherapyPlanItem.plan_id.in_(list(items)))
            .order_by(TherapyPlanItem.position)
        )
        for it in self.db.scalars(stmt):
            items[it.plan_id].append(it)
        return [(p, items[p.id]) for p in plans]

    def patient(self, patient_id: uuid.UUID) -> Patient | None:
        return self.db.scalars(
            select(Patient).where(Patient.clinic_id == self.clinic_id, Patient.id == patient_id)
        ).one_or_none()


class EndpointRepository(TenantRepository[WebhookEndpoint]):
    model = WebhookEndpoint
    not_found_name = "webhook endpoint"
    sort_fields: ClassVar[dict[str, Any]] = {
        "created_at": WebhookEndpoint.created_at,
        "url": WebhookEndpoint.url,
    }

    def subscribed(self, event: str) -> list[WebhookEndpoint]:
        """Active endpoints of this clinic subscribed to ``event`` (filtered in Python: the
        event list is a small JSON array)."""
        rows = self.db.scalars(self.select(WebhookEndpoint.active.is_(True)))
        return [e for e in rows if event in (e.events or [])]


class DeliveryRepository(TenantRepository[WebhookDelivery]):
    model = WebhookDelivery
    not_found_name = "webhook delivery"
    sort_fields: ClassVar[dict[str, Any]] = {
        "created_at": WebhookDelivery.created_at,
        "status": WebhookDelivery.status,
    }


def due_deliveries(db: Session, now: dt.datetime, limit: int = 50) -> list[WebhookDelivery]:
    """Pending deliveries of ANY clinic whose next attempt is due, oldest first (the
    dispatcher's queue; it sends each to its own clinic's endpoint only)."""
    stmt = (
        select(WebhookDelivery)
        .where(WebhookDelivery.status == "pending", WebhookDelivery.next_attempt_at <= now)
        .order_by(WebhookDelivery.next_attempt_at)
        .limit(limit)
        .with_for_update(skip_locked=True)  # PostgreSQL: concurrent dispatchers skip claimed rows
    )
    return list(db.scalars(stmt))


def next_due(db: Session) -> dt.datetime | None:
    """When the earliest pending delivery of any clinic is due."""
    from sqlalchemy import func

    return db.scalar(
        select(func.min(WebhookDelivery.next_attempt_at)).where(WebhookDelivery.status == "pending")
    )


def endpoint_by_id(db: Session, endpoint_id: uuid.UUID, clinic_id: uuid.UUID) -> Any:
    """The endpoint of a delivery (same clinic as the delivery), for the dispatcher."""
    return db.scalars(
        select(WebhookEndpoint).where(
            WebhookEndpoint.id == endpoint_id, WebhookEndpoint.clinic_id == clinic_id
        )
    ).one_or_none()


def chunk_index(db: Session, clinic_id: uuid.UUID, session_id: uuid.UUID) -> list[tuple[Any, int]]:
    """(chunk id, channel bit mask) of a session's telemetry chunks by ``seq_start`` (no
    blobs: exports fetch them a few at a time)."""
    from backend.models.clinical import TelemetryChunk

    stmt = (
        select(TelemetryChunk.id, TelemetryChunk.channels)
        .where(TelemetryChunk.clinic_id == clinic_id, TelemetryChunk.session_id == session_id)
        .order_by(TelemetryChunk.seq_start)
    )
    return [(r[0], int(r[1])) for r in db.execute(stmt)]


def chunk_blobs(db: Session, clinic_id: uuid.UUID, ids: Sequence[Any]) -> list[bytes]:
    """The blobs of chunks ``ids`` of the clinic, in the order given."""
    from backend.models.clinical import TelemetryChunk

    stmt = select(TelemetryChunk.id, TelemetryChunk.blob).where(
        TelemetryChunk.clinic_id == clinic_id, TelemetryChunk.id.in_(list(ids))
    )
    got = {r[0]: bytes(r[1]) for r in db.execute(stmt)}
    return [got[i] for i in ids if i in got]
