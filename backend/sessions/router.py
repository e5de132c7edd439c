"""``/api/v1/sessions``: therapy sessions, their lifecycle and their events.

Transitions: ``POST /sessions/{id}/start|pause|resume|complete|stop|estop|abort``; an illegal
one answers 409 naming the current state (see ``backend.sessions.state``)."""

from __future__ import annotations

import datetime as dt
import uuid
from collections.abc import Callable, Sequence
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Query, Request, Response, status
from pydantic import TypeAdapter
from sqlalchemy import Connection
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from backend.core.db import request_session
from backend.core.deps import DbSession, require_scope
from backend.core.errors import problem_responses
from backend.core.pagination import Page, PageParams, Pagination, sort_param
from backend.core.readpath import ReadScope, read_access, unlocked_access
from backend.core.security import Principal
from backend.sessions import service
from backend.sessions.repository import SessionRepository
from backend.sessions.schemas import (
    EventCreate,
    EventKind,
    EventRead,
    Priority,
    SessionCreate,
    SessionRead,
    SessionUpdate,
    Status,
    TransitionIn,
)
from backend.sessions.state import SessionAction

router = APIRouter(
    prefix="/sessions", tags=["sessions"], responses=problem_responses(401, 403, 422)
)

Reader = Annotated[Principal, Depends(require_scope("read:sessions"))]
ReadSessions = Annotated[ReadScope, Depends(read_access("read:sessions"))]
Writer = Annotated[Principal, Depends(require_scope("write:sessions"))]
# transitions open their write transaction themselves (backend.link.dispatch.transition_phased)
Transitioner = Annotated[ReadScope, Depends(unlocked_access("write:sessions"))]
SessionSort = sort_param(["scheduled_at", "started_at", "created_at", "status"], "-scheduled_at")
EventSort = sort_param(["at", "t"], default="at")


@router.get("", response_model=Page[SessionRead], summary="List sessions")
async def list_sessions(
    reader: ReadSessions,
    page: Pagination,
    sort: SessionSort,
    patient_id: uuid.UUID | None = None,
    status: Annotated[list[Status] | None, Query(description="One or more states")] = None,
    robot_id: uuid.UUID | None = None,
    therapist_id: uuid.UUID | None = None,
    exercise_id: uuid.UUID | None = None,
    plan_id: uuid.UUID | None = None,
    date_from: Annotated[
        dt.datetime | None, Query(description="scheduled_at >= this (ISO 8601, UTC if no zone)")
    ] = None,
    date_to: Annotated[
        dt.datetime | None, Query(description="scheduled_at < this (ISO 8601, UTC if no zone)")
    ] = None,
) -> Response:
    # the read path (backend.core.readpath): rows -> Page[SessionRead] JSON; the same rows,
    # body and audit entry as service.list_sessions + SessionRead.of
    clinic_id = reader.principal.clinic_id
    filters = {
        "patient_id": patient_id, "status": status, "robot_id": robot_id,
        "therapist_id": therapist_id, "exercise_id": exercise_id, "plan_id": plan_id,
        "date_from": _utc(date_from), "date_to": _utc(date_to),
    }  # fmt: skip

    def run(conn: Connection) -> bytes:
        rows, total = SessionRepository.page_rows(conn, clinic_id, page, sort, filters)
        ids = [str(r.id) for r in rows]
        reader.audit(
            "session.list", "session", None, {"count": len(ids), "total": total, "ids": ids}
        )
        return session_page_json([(r, r) for r in rows], total, page)

    return await reader.respond(await reader.read(run))


_SESSION_PAGE: TypeAdapter[Page[SessionRead]] = TypeAdapter(Page[SessionRead])


def session_page_json(items: Sequence[tuple[Any, Any]], total: int, page: PageParams) -> bytes:
    """The JSON body of ``GET /sessions`` for ``(session, version)`` pairs (ORM objects or the
    rows of :meth:`SessionRepository.page_rows`), as FastAPI would dump the response model."""
    value = Page[SessionRead](
        items=[SessionRead.of(s, v) for s, v in items],
        total=total,
        limit=page.limit,
        offset=page.offset,
    )
    return _SESSION_PAGE.dump_json(value, by_alias=True)


def _utc(t: dt.datetime | None) -> dt.datetime | None:
    return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t


@router.post(
    "",
    response_model=SessionRead,
    status_code=status.HTTP_201_CREATED,
    summary="Plan a session (freezes the exercise version it uses)",
)
def create_session(
    request: Request, db: DbSession, principal: Writer, body: SessionCreate
) -> SessionRead:
    return SessionRead.of(*service.create_session(db, principal, body, request))


@router.get(
    "/{session_id}",
    response_model=SessionRead,
    summary="Read a session",
    responses=problem_responses(404),
)
async def get_session(reader: ReadSessions, session_id: uuid.UUID) -> Response:
    # the read path (backend.core.readpath): one Core row -> SessionRead JSON in one worker
    # thread hop; the same body and audit entry as service.get_session + SessionRead.of
    clinic_id = reader.principal.clinic_id

    def run(conn: Connection) -> bytes:
        row = SessionRepository.detail_row(conn, clinic_id, session_id)  # 404: not this clinic's
        reader.audit("session.read", "session", row.id)
        return session_json(row, row)

    return await reader.respond(await reader.read(run))


_SESSION: TypeAdapter[SessionRead] = TypeAdapter(SessionRead)


def session_json(s: Any, version: Any) -> bytes:
    """The JSON body of ``GET /sessions/{id}`` (``s``/``version``: ORM objects or one Core row
    of :meth:`SessionRepository.detail_row`), as FastAPI would dump the response model."""
    return _SESSION.dump_json(SessionRead.of(s, version), by_alias=True)


@router.patch(
    "/{session_id}",
    response_model=SessionRead,
    summary="Update a session's notes, outcome, pain scores (robot and time while planned)",
    responses=problem_responses(404, 409),
)
def update_session(
    request: Request,
    db: DbSession,
    principal: Writer,
    session_id: uuid.UUID,
    body: SessionUpdate,
) -> SessionRead:
    return SessionRead.of(*service.update_session(db, principal, session_id, body, request))


@router.delete(
    "/{session_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    summary="Delete a session that never started",
    responses=problem_responses(404, 409),
)
def delete_session(
    request: Request, db: DbSession, principal: Writer, session_id: uuid.UUID
) -> Response:
    service.delete_session(db, principal, session_id, request)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


_DESCRIPTIONS = {
    SessionAction.START: "planned -> running",
    SessionAction.PAUSE: "running -> paused",
    SessionAction.RESUME: "paused -> running",
    SessionAction.COMPLETE: "running -> completed",
    SessionAction.STOP: "running | paused -> stopped (a 'stop' event is recorded)",
    SessionAction.ESTOP: "running | paused -> stopped (a high-priority 'estop' event)",
    SessionAction.ABORT: "planned | running | paused -> aborted",
}


def _transition_route(action: SessionAction) -> None:
    async def endpoint(
        request: Request,
        access: Transitioner,
        session_id: uuid.UUID,
        body: Annotated[TransitionIn | None, Body()] = None,
    ) -> SessionRead:
        from backend.link.dispatch import transition, transition_phased  # the robot link

        b = body or TransitionIn()
        kw: dict[str, Any] = {
            "message": b.message,
            "outcome": b.outcome,
            "pain_after": b.pain_after,
        }
        principal = access.principal

        async def record(fn: Callable[[Session], service.WithVersion]) -> SessionRead:
            async with request_session(request) as db:  # the write turn from here on
                return await run_in_threadpool(lambda: SessionRead.of(*fn(db)))

        if access.database.is_sqlite:  # no write transaction open while the robot answers
            out = await transition_phased(request, principal, session_id, action, record, **kw)
        else:  # PostgreSQL: one transaction with the row locked until the robot answered
            out = await record(
                lambda db: transition(request, db, principal, session_id, action, **kw)
            )
        return await access.finish(out)

    endpoint.__name__ = f"{action.value}_session"
    router.add_api_route(
        f"/{{session_id}}/{action.value}",
        endpoint,
        methods=["POST"],
        response_model=SessionRead,
        summary=f"{action.value.capitalize()} a session ({_DESCRIPTIONS[action]})",
        responses=problem_responses(404, 409, 503),  # 503: the robot did not answer in time
    )


for _action in SessionAction:
    _transition_route(_action)


@router.get(
    "/{session_id}/events",
    response_model=Page[EventRead],
    summary="List a session's events",
    responses=problem_responses(404),
)
def list_events(
    request: Request,
    db: DbSession,
    principal: Reader,
    session_id: uuid.UUID,
    page: Pagination,
    sort: EventSort,
    kind: Annotated[list[EventKind] | None, Query()] = None,
    priority: Annotated[list[Priority] | None, Query()] = None,
) -> Page[EventRead]:
    items, total = service.list_events(
        db, principal, session_id, page, sort, request, kind=kind, priority=priority
    )
    return Page.build(items, total, page, EventRead)


@router.post(
    "/{session_id}/events",
    response_model=EventRead,
    status_code=status.HTTP_201_CREATED,
    summary="Record an event (note, alarm, limit hit, fault)",
    responses=problem_responses(404),
)
def add_event(
    request: Request,
    db: DbSession,
    principal: Writer,
    session_id: uuid.UUID,
    body: EventCreate,
) -> EventRead:
    return EventRead.model_validate(service.add_event(db, principal, session_id, body, request))
