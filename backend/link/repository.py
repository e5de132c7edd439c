"""SQL of the robot link: robots by id (any clinic: the token already named the robot) and a
robot's sessions that are still under way."""

from __future__ import annotations

import uuid
from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Robot
from backend.models.clinical import SessionEvent, TherapySession

__all__ = ["active_sessions", "robot_by_id", "robots_of_clinic_by_serial"]

ACTIVE = ("running", "paused")


def robot_by_id(db: Session, robot_id: uuid.UUID, *, for_update: bool = False) -> Robot | None:
    stmt = select(Robot).where(Robot.id == robot_id)
    if for_update:
        stmt = stmt.with_for_update()
    return db.scalars(stmt).one_or_none()


def active_sessions(
    db: Session, clinic_id: uuid.UUID, robot_id: uuid.UUID
) -> Sequence[TherapySession]:
    """The robot's running or paused sessions (normally at most one)."""
    stmt = (
        select(TherapySession)
        .where(
            TherapySession.clinic_id == clinic_id,
            TherapySession.robot_id == robot_id,
            TherapySession.status.in_(ACTIVE),
        )
        .order_by(TherapySession.started_at)
    )
    return db.scalars(stmt).all()


def robots_of_clinic_by_serial(db: Session, clinic_id: uuid.UUID) -> dict[str, Robot]:
    stmt = select(Robot).where(Robot.clinic_id == clinic_id)
    return {r.serial: r for r in db.scalars(stmt)}


def robot_event_exists(
    db: Session, session_id: uuid.UUID, kind: str, t: float, message: str
) -> bool:
    """An identical robot event (same session, kind, controller time and text) is stored: a
    controller re-sends the events of its last seconds after a link loss, since a half-dead
    link swallows what was written into it."""
    stmt = select(SessionEvent.id).where(
        SessionEvent.session_id == session_id,
        SessionEvent.source == "robot",
        SessionEvent.kind == kind,
        SessionEvent.t == t,
        SessionEvent.message == message[:1000],
    )
    return db.execute(stmt.limit(1)).first() is not None
