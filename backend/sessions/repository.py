"""SQL for therapy sessions and their events (scoped by clinic)."""

from __future__ import annotations

import datetime as dt
import functools
import uuid
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from sqlalchemy import ColumnElement, Connection, String, bindparam, or_, select

from backend.core.errors import NotFoundError
from backend.core.pagination import PageParams, SortSpec
from backend.core.readpath import PageStatements, driver_rows, tenant_page
from backend.core.repository import TenantRepository
from backend.models import Robot, User
from backend.models.clinical import ExerciseVersion, SessionEvent, TherapySession

__all__ = ["EventRepository", "SessionRepository"]


_TS, _EV = TherapySession.__table__, ExerciseVersion.__table__
_DETAIL = (  # built once (a 25-column statement costs more to build than to run)
    select(*_TS.c, _EV.c.exercise_id, _EV.c.version)
    .join(_EV, _EV.c.id == _TS.c.exercise_version_id)
    .where(
        _TS.c.clinic_id == bindparam("clinic_id"),
        _TS.c.id == bindparam("session_id"),
        _EV.c.clinic_id == bindparam("clinic_id"),
    )
)

# the list read path: the same columns (a row reads like the session and its version), the
# filters of SessionRepository.filters as bound parameters (``status``: one parameter per
# state asked for; the version's exercise through the join, which also scopes it to the clinic)
_LIST_FILTERS: dict[str, ColumnElement[bool]] = {
    "patient_id": _TS.c.patient_id == bindparam("patient_id"),
    "robot_id": _TS.c.robot_id == bindparam("robot_id"),
    "therapist_id": _TS.c.therapist_id == bindparam("therapist_id"),
    "plan_id": _TS.c.plan_id == bindparam("plan_id"),
    "exercise_id": _EV.c.exercise_id == bindparam("exercise_id"),
    "date_from": _TS.c.scheduled_at >= bindparam("date_from"),
    "date_to": _TS.c.scheduled_at < bindparam("date_to"),
}


@functools.lru_cache(maxsize=1024)
def _list_statements(
    keys: tuple[str, ...], states: int, sort_field: str, descending: bool
) -> PageStatements:
    """The page and count statements of one shape of session list (filters given, number of
    states asked for, sort), built once."""
    where = [_EV.c.clinic_id == bindparam("clinic_id"), *(_LIST_FILTERS[k] for k in keys)]
    if states:
        where.append(
            or_(*(_TS.c.status == bindparam(f"status_{i}", type_=String) for i in range(states)))
        )
    base = (
        select(*_TS.c, _EV.c.exercise_id, _EV.c.version)
        .join(_EV, _EV.c.id == _TS.c.exercise_version_id)
        .where(_TS.c.clinic_id == bindparam("clinic_id"), *where)
    )
    sort = SortSpec(sort_field, descending)
    return PageStatements.of(base, sort, SessionRepository.sort_fields, default=_TS.c.id)


class SessionRepository(TenantRepository[TherapySession]):
    model = TherapySession
    not_found_name = "session"
    sort_fields: ClassVar[dict[str, Any]] = {
        "scheduled_at": TherapySession.scheduled_at,
        "started_at": TherapySession.started_at,
        "created_at": TherapySession.created_at,
        "status": TherapySession.status,
    }

    def get_for_update(self, session_id: uuid.UUID) -> TherapySession:
        """The session, row-locked until the transaction ends (PostgreSQL; SQLite writers are
        serialised anyway). 404 for other clinics' sessions."""
        stmt = self.select(TherapySession.id == session_id).with_for_update()
        s = self.db.scalars(stmt).one_or_none()
        if s is None:
            raise NotFoundError(f"session {session_id} not found")
        return s

    def filters(
        self,
        *,
        patient_id: uuid.UUID | None = None,
        status: Sequence[str] | None = None,
        robot_id: uuid.UUID | None = None,
        therapist_id: uuid.UUID | None = None,
        exercise_id: uuid.UUID | None = None,
        plan_id: uuid.UUID | None = None,
        date_from: dt.datetime | None = None,
        date_to: dt.datetime | None = None,
    ) -> list[ColumnElement[bool]]:
        where: list[ColumnElement[bool]] = []
        if patient_id is not None:
            where.append(TherapySession.patient_id == patient_id)
        if status:
            where.append(TherapySession.status.in_(list(status)))
        if robot_id is not None:
            where.append(TherapySession.robot_id == robot_id)
        if therapist_id is not None:
            where.append(TherapySession.therapist_id == therapist_id)
        if plan_id is not None:
            where.append(TherapySession.plan_id == plan_id)
        if exercise_id is not None:
            sub = select(ExerciseVersion.id).where(
                ExerciseVersion.clinic_id == self.clinic_id,
                ExerciseVersion.exercise_id == exercise_id,
            )
            where.append(TherapySession.exercise_version_id.in_(sub))
        if date_from is not None:
            where.append(TherapySession.scheduled_at >= date_from)
        if date_to is not None:
            where.append(TherapySession.scheduled_at < date_to)
        return where

    @staticmethod
    def page_rows(
        conn: Connection,
        clinic_id: uuid.UUID,
        page: PageParams,
        sort: SortSpec,
        filters: Mapping[str, Any],
    ) -> tuple[Sequence[Any], int]:
        """One page of the clinic's sessions as rows that read like the session and its
        exercise version (as :meth:`detail_row`), and the total: :meth:`list` over
        :meth:`filters` (the same keyword names; ``None`` = not filtered) without ORM objects."""
        values = {k: v for k, v in filters.items() if k != "status" and v is not None}
        states = list(dict.fromkeys(filters.get("status") or ()))
        values.update({f"status_{i}": s for i, s in enumerate(states)})
        keys = tuple(sorted(k for k in values if not k.startswith("status_")))
        stmts = _list_statements(keys, len(states), sort.field, sort.descending)
        return tenant_page(conn, stmts, clinic_id, page, values)

    def get_with_version_or_404(
        self, session_id: uuid.UUID
    ) -> tuple[TherapySession, ExerciseVersion]:
        """The session and its exercise version in one query (404 for other clinics')."""
        stmt = (
            select(TherapySession, ExerciseVersion)
            .join(ExerciseVersion, ExerciseVersion.id == TherapySession.exercise_version_id)
            .where(
                TherapySession.clinic_id == self.clinic_id,
                TherapySession.id == session_id,
                ExerciseVersion.clinic_id == self.clinic_id,
            )
        )
        row = self.db.execute(stmt).one_or_none()
        if row is None:
            raise NotFoundError(f"session {session_id} not found")
        return row[0], row[1]

    @staticmethod
    def detail_row(conn: Connection, clinic_id: uuid.UUID, session_id: uuid.UUID) -> Any:
        """:meth:`get_with_version_or_404` as one Core row (the read path of
        ``GET /sessions/{id}``): every column of the session plus its exercise version's
        ``exercise_id`` and ``version``, so the row reads like both objects (read through the
        driver on SQLite: :func:`backend.core.readpath.driver_rows`). 404 for other clinics'
        sessions."""
        rows = driver_rows(conn, _DETAIL, {"clinic_id": clinic_id, "session_id": session_id})
        if not rows:
            raise NotFoundError(f"session {session_id} not found")
        return rows[0]

    def versions_of(self, ids: Sequence[uuid.UUID]) -> dict[uuid.UUID, ExerciseVersion]:
        if not ids:
            return {}
        stmt = select(ExerciseVersion).where(
            ExerciseVersion.clinic_id == self.clinic_id, ExerciseVersion.id.in_(list(ids))
        )
        return {v.id: v for v in self.db.scalars(stmt)}

    def robot(self, robot_id: uuid.UUID) -> Robot | None:
        stmt = select(Robot).where(Robot.clinic_id == self.clinic_id, Robot.id == robot_id)
        return self.db.scalars(stmt).one_or_none()

    def user(self, user_id: uuid.UUID) -> User | None:
        stmt = select(User).where(User.clinic_id == self.clinic_id, User.id == user_id)
        return self.db.scalars(stmt).one_or_none()


class EventRepository(TenantRepository[SessionEvent]):
    model = SessionEvent
    not_found_name = "session event"
    sort_fields: ClassVar[dict[str, Any]] = {"at": SessionEvent.at, "t": SessionEvent.t}

    def of_session(
        self,
        session_id: uuid.UUID,
        page: PageParams,
        sort: SortSpec | None,
        *,
        kind: Sequence[str] | None = None,
        priority: Sequence[str] | None = None,
    ) -> tuple[Sequence[SessionEvent], int]:
        where: list[ColumnElement[bool]] = [SessionEvent.session_id == session_id]
        if kind:
            where.append(SessionEvent.kind.in_(list(kind)))
        if priority:
            where.append(SessionEvent.priority.in_(list(priority)))
        return self.list(page, sort, *where)
