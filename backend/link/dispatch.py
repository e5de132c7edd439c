"""Operator actions -> protocol messages to the robot that runs the session, wherever its link is.

Called from synchronous endpoints (a worker thread): the bus call runs on the event loop
through ``anyio.from_thread.run``; the request transaction stays open until the robot answered,
so a refusal rolls the console's state back and the session never says ``running`` for a robot
that did not start.

- :func:`transition` (``POST /sessions/{id}/<action>``): for a session with a robot, the
  transition is validated and recorded first (row lock, 409 for an illegal one), then the
  robot is told: ``start`` sends the ``Job`` (trajectory spec, timing, mode, controller, the
  patient's envelope in SI and anthropometrics without identity), ``arm`` and ``start`` as
  needed from the robot's reported state; ``pause`` / ``resume`` / ``stop`` the command. An
  offline robot -> 409 ``robot-offline``; a refusal -> 409 ``robot-rejected`` with the robot's
  reason; no answer in time -> 503. ``complete`` and ``abort`` tell the robot to stop when it
  is online and go ahead when it is not (that is how a session of a dead robot is closed).
- ``estop`` is never refused: it is sent to the robot first (before anything is written), then
  recorded; when it could not be delivered the session still stops in the records and a
  high-priority alarm event says the e-stop was NOT delivered (the controller performs its own
  protective stop when the link is lost).
- :func:`arm_session` (``POST /sessions/{id}/arm``): loads the job and arms, or re-arms after a
  protective stop / e-stop (required before resuming).
- :func:`robot_command` (``POST /robots/{id}/rearm``): robot-level, with or without a
  session; the robot-level e-stop is :func:`robot_estop_fast` (send first, record after).

Sessions without a robot are console-only records: their transitions are unchanged.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
import uuid
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import anyio.from_thread
from fastapi import Request
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from backend.audit import record
from backend.core.db import Database, database_of
from backend.core.errors import ConflictError, ServiceUnavailableError, ValidationProblem
from backend.core.security import Principal
from backend.link import repository as link_repo
from backend.link import session_locks
from backend.link.hub import get_link
from backend.models import utcnow
from backend.models.clinical import SessionEvent, TherapySession
from backend.patients.repository import PatientRepository
from backend.patients.service import patient_envelope
from backend.robots.repository import RobotRepository
from backend.sessions import service
from backend.sessions.repository import EventRepository, SessionRepository
from backend.sessions.state import (
    TERMINAL,
    IllegalTransitionError,
    SessionAction,
    SessionStatus,
    next_state,
)
from controller.protocol import Job

__all__ = [
    "arm_session",
    "build_job",
    "robot_command",
    "robot_estop_fast",
    "robot_status",
    "transition",
    "transition_phased",
]

T = TypeVar("T")

_TOLERANT = {SessionAction.COMPLETE, SessionAction.ABORT}


def _ask(request: Request, robot_id: uuid.UUID, body: dict[str, Any]) -> dict[str, Any]:
    link = get_link(request.app)
    t0 = time.perf_counter()
    answer: dict[str, Any] = anyio.from_thread.run(link.request, robot_id, body)
    answer.setdefault("round_trip_ms", (time.perf_counter() - t0) * 1e3)
    return answer


def _raise_for(answer: dict[str, Any], what: str) -> None:
    status = answer.get("status")
    if status == "acked":
        return
    if status == "offline":
        raise ConflictError(
            f"robot offline: cannot {what} (no controller is connected for this robot)",
            slug="robot-offline",
            title="Robot Offline",
        )
    if status == "rejected":
        raise ConflictError(
            f"the robot refused to {what}: {answer.get('detail', '')}",
            slug="robot-rejected",
            title="Robot Refused",
        )
    raise ServiceUnavailableError(
        f"the robot did not acknowledge ({what}): {answer.get('detail', status)}"
    )


def build_job(db: Session, clinic_id: uuid.UUID, s: TherapySession) -> dict[str, Any]:
    """The Job for ``s`` (without ``id`` / ``issued_at`` / ``expires_at``, set when sent)."""
    version = SessionRepository(db, clinic_id).versions_of([s.exercise_version_id])[
        s.exercise_version_id
    ]
    patient = PatientRepository(db, clinic_id).get(s.patient_id)
    if patient is None:  # the session's patient is in the same clinic by construction
        raise ValidationProblem("the session's patient is missing", field="patient_id")
    env = patient_envelope(patient)
    spec = dict(version.spec)
    job = {
        "job_id": uuid.uuid4().hex,
        "session_id": str(s.id),
        "trajectory": spec,
        "timing": dict(spec.get("timing") or {}),
        "mode": version.mode,
        "controller": version.controller,
        "envelope": {
            "shoulder_min": env.shoulder_min,
            "shoulder_max": env.shoulder_max,
            "elbow_min": env.elbow_min,
            "elbow_max": env.elbow_max,
            "max_ee_speed": env.max_ee_speed,
        },
        "patient": {
            "body_mass": patient.body_mass,
            "upper_arm_length": patient.upper_arm_length,
            "forearm_length": patient.forearm_length,
        },
    }
    try:  # validate now: a bad job is the console's 422, not a robot refusal
        Job.model_validate({**job, "id": 0, "issued_at": 0.0, "expires_at": 0.0})
    except ValueError as exc:
        raise ValidationProblem(f"the session cannot be sent to the robot: {exc}") from None
    return job


def _add_event(
    db: Session,
    principal: Principal,
    s: TherapySession,
    kind: str,
    priority: str,
    message: str,
    data: dict[str, Any] | None = None,
) -> None:
    EventRepository(db, principal.clinic_id).add(
        SessionEvent(
            session_id=s.id,
            at=utcnow(),
            kind=kind,
            priority=priority,
            message=message[:1000],
            data=data,
            source="console",
            actor_id=str(principal.id),
        )
    )


@dataclass(frozen=True)
class _Plan:
    """What a transition will tell the robot (read before the robot is asked)."""

    session_id: uuid.UUID
    robot_id: uuid.UUID | None
    body: dict[str, Any]
    target: SessionStatus | None = None  # the state the transition leads to (not e-stop)
    # a session-ending transition's telemetry summary, read before the write transaction
    summary: dict[str, Any] | service.Unset | None = service.UNSET


def _plan(
    db: Session, principal: Principal, session_id: uuid.UUID, act: SessionAction, *, lock: bool
) -> _Plan:
    """The session (404 for another clinic's), the transition's legality (409 naming the
    current state, before the robot is asked; the e-stop is never refused) and the message for
    the robot (``start`` carries the Job). ``lock``: row lock (one-transaction path)."""
    repo = SessionRepository(db, principal.clinic_id)
    s = repo.get_for_update(session_id) if lock else repo.get_or_404(session_id)
    if s.robot_id is None:
        return _Plan(s.id, None, {})
    target = None
    if act != SessionAction.ESTOP:
        try:
            target = next_state(SessionStatus(s.status), act)
        except IllegalTransitionError as exc:
            raise ConflictError(str(exc), field="status") from None
    body: dict[str, Any] = {"op": "action", "action": act.value, "session_id": str(s.id)}
    if act == SessionAction.START:
        body["job"] = build_job(db, principal.clinic_id, s)
    return _Plan(s.id, s.robot_id, body, target)


def _check_answer(act: SessionAction, answer: dict[str, Any]) -> None:
    """Raise the robot's refusal (409/503) unless the action goes ahead without it."""
    if act != SessionAction.ESTOP and act not in _TOLERANT:
        _raise_for(answer, act.value)


def _record(
    request: Request,
    db: Session,
    principal: Principal,
    plan: _Plan,
    act: SessionAction,
    answer: dict[str, Any],
    **kw: Any,
) -> service.WithVersion:
    """Record a transition the robot was asked about (``answer``, already checked by the
    caller with :func:`_check_answer`)."""
    s = SessionRepository(db, principal.clinic_id).get_for_update(plan.session_id)
    if act == SessionAction.ESTOP:
        return _record_estop(request, db, principal, s, answer, **kw)
    acked = answer.get("status") == "acked"
    if acked and plan.target is not None and s.status == plan.target.value:
        # the robot's report of this very change was mapped onto the session first (phased
        # path: the link writes while the robot is asked); record who asked for it
        note = f"{act.value} asked by {principal.label}; the robot had already reported it"
        _add_event(db, principal, s, "note", "info", note)
        detail = {"from": s.status, "to": s.status}
        record(db, principal, f"session.{act.value}", "session", s.id, request, detail)
        return service.get_session(db, principal, s.id, request)
    actor = service.Actor.of(principal)
    out = service.apply_action(db, actor, s.id, act, request, summary=plan.summary, **kw)
    if act in _TOLERANT and answer.get("status") != "acked":
        _not_told(db, principal, s, answer)
    return out


def _not_told(db: Session, principal: Principal, s: TherapySession, answer: dict[str, Any]) -> None:
    """The note of a complete/abort that went ahead without the robot's ack."""
    _add_event(
        db,
        principal,
        s,
        "note",
        "medium",
        f"the robot was not told to stop ({answer.get('status')})",
        {"robot_answer": answer.get("status")},
    )


def _record_estop(
    request: Request,
    db: Session,
    principal: Principal,
    s: TherapySession,
    answer: dict[str, Any],
    **kw: Any,
) -> service.WithVersion:
    delivered = answer.get("status") == "acked"
    data = {
        "delivered": delivered,
        "robot_answer": answer.get("status"),
        "round_trip_ms": round(float(answer.get("round_trip_ms", 0.0)), 3),
    }
    try:
        out = service.apply_action(
            db, service.Actor.of(principal), s.id, SessionAction.ESTOP, request, data=data, **kw
        )
    except ConflictError:  # not running/paused: record the e-stop without a transition
        _add_event(db, principal, s, "estop", "high", "emergency stop", data)
        out = service.get_session(db, principal, s.id, request)
    if not delivered:
        _add_event(
            db,
            principal,
            s,
            "alarm",
            "high",
            f"e-stop NOT delivered to the robot ({answer.get('status')}): the controller"
            " stops on its own when its link is lost; check the robot",
            data,
        )
    request.state.robot_delivery = data
    return out


def transition(
    request: Request,
    db: Session,
    principal: Principal,
    session_id: uuid.UUID,
    action: SessionAction | str,
    **kw: Any,
) -> service.WithVersion:
    """``service.apply_action`` plus the robot, in ONE transaction that stays open (row lock)
    until the robot answered (see the module doc): for PostgreSQL, where that transaction
    blocks no other writer."""
    act = SessionAction(action)
    plan = _plan(db, principal, session_id, act, lock=True)
    actor = service.Actor.of(principal)
    if plan.robot_id is None:
        return service.apply_action(db, actor, session_id, act, request, **kw)
    if act == SessionAction.ESTOP:  # sent first, recorded after
        return _record(request, db, principal, plan, act, _ask(request, plan.robot_id, plan.body))
    # recorded first: this transaction holds its row locks before the robot reports anything
    # (the link's mapping of that report, in whichever process, waits for them; asking first
    # let that mapping lock the robot's row and then wait for the session's: a deadlock)
    out = service.apply_action(db, actor, session_id, act, request, **kw)
    answer = _ask(request, plan.robot_id, plan.body)
    _check_answer(act, answer)  # a refusal rolls the whole transaction back
    if act in _TOLERANT and answer.get("status") != "acked":
        _not_told(db, principal, SessionRepository(db, principal.clinic_id).get_or_404(session_id),
                  answer)  # fmt: skip
    return out


def _undo(plan: _Plan, act: SessionAction, answer: dict[str, Any]) -> dict[str, Any] | None:
    """The message that undoes a start the robot acknowledged but the records refused."""
    if act == SessionAction.START and answer.get("status") == "acked":
        return {"op": "action", "action": "stop", "session_id": str(plan.session_id)}
    return None


async def transition_phased(
    request: Request,
    principal: Principal,
    session_id: uuid.UUID,
    action: SessionAction | str,
    record: Callable[[Callable[[Session], service.WithVersion]], Awaitable[T]],
    **kw: Any,
) -> T:
    """:func:`transition` on SQLite, in three phases so that no write transaction is open
    while the robot is asked: (1) :func:`_plan` in a read session; (2) the robot's answer, with
    no transaction open (a refusal ends here: nothing written); (3) ``record(fn)`` runs ``fn``
    in a write transaction of the caller's (which takes the write turn only now).

    SQLite has one writer per database: a transaction kept open through the robot's answer
    (up to a second while a controller plans its job) held the process's write turn and
    stalled every other write, the audit entries of all reads included (measured with 20
    robots: turn holds up to 1.09 s, which made the console's p99 latency). Transitions of one
    session are serialised by a per-session lock held through the three phases
    (:mod:`backend.link.session_locks`; SQLite runs one server process), so a stop pressed
    during a start still waits for the start, as the row lock made it wait, and the link maps
    the robot's reports in order with them. An e-stop takes the lock only to record: it is
    sent at once, never behind another transition. If recording a start the robot
    acknowledged fails (the session was deleted meanwhile), the robot is told to stop."""
    act = SessionAction(action)
    database = database_of(request)
    if act == SessionAction.ESTOP:  # never waits for another transition: sent at once
        plan = await run_in_threadpool(_in_reader, database, _reader_of(principal, session_id, act))
        answer = await _ask_async(request, plan) if plan.robot_id is not None else {}
        async with session_locks.holding(str(session_id)):  # recorded in order
            if plan.robot_id is None:
                return await record(_apply(request, principal, session_id, act, kw))
            return await record(lambda db: _record(request, db, principal, plan, act, answer, **kw))
    async with session_locks.holding(str(session_id)):
        plan = await run_in_threadpool(_in_reader, database, _reader_of(principal, session_id, act))
        if plan.target in TERMINAL:  # decoded now, not under the write turn
            summary = await run_in_threadpool(
                service.terminal_summary, database, principal.clinic_id, plan.session_id
            )
            plan = dataclasses.replace(plan, summary=summary)
        if plan.robot_id is None:
            return await record(_apply(request, principal, session_id, act, kw))
        answer = await _ask_async(request, plan)
        _check_answer(act, answer)
        try:
            return await record(lambda db: _record(request, db, principal, plan, act, answer, **kw))
        except BaseException:
            stop = _undo(plan, act, answer)
            if stop is not None:
                with contextlib.suppress(Exception):
                    await get_link(request.app).request(plan.robot_id, stop)
            raise


def _reader_of(
    principal: Principal, session_id: uuid.UUID, act: SessionAction
) -> Callable[[Session], _Plan]:
    return lambda db: _plan(db, principal, session_id, act, lock=False)


def _apply(
    request: Request,
    principal: Principal,
    session_id: uuid.UUID,
    act: SessionAction,
    kw: dict[str, Any],
) -> Callable[[Session], service.WithVersion]:
    """The transition of a session without a robot (only records)."""
    return lambda db: service.apply_action(
        db, service.Actor.of(principal), session_id, act, request, **kw
    )


async def _ask_async(request: Request, plan: _Plan) -> dict[str, Any]:
    assert plan.robot_id is not None
    t0 = time.perf_counter()
    answer: dict[str, Any] = await get_link(request.app).request(plan.robot_id, plan.body)
    answer.setdefault("round_trip_ms", (time.perf_counter() - t0) * 1e3)
    return answer


def _in_reader(database: Database, fn: Callable[[Session], _Plan]) -> _Plan:
    with database.reader() as db:
        return fn(db)


def arm_session(
    request: Request, db: Session, principal: Principal, session_id: uuid.UUID
) -> dict[str, Any]:
    """Load the session's job and arm the robot, or re-arm it after a stop."""
    s = SessionRepository(db, principal.clinic_id).get_or_404(session_id)
    if s.robot_id is None:
        raise ConflictError("the session has no robot", field="robot_id")
    if s.status not in ("planned", "paused"):
        raise ConflictError(
            f"arm applies to planned or paused sessions; this one is {s.status}", field="status"
        )
    body: dict[str, Any] = {"op": "action", "action": "arm", "session_id": str(s.id)}
    if s.status == "planned":
        body["job"] = build_job(db, principal.clinic_id, s)
    answer = _ask(request, s.robot_id, body)
    _raise_for(answer, "arm")
    record(db, principal, "session.arm", "session", s.id, request)
    return {
        "robot_id": s.robot_id,
        "session_id": s.id,
        "status": "acked",
        "steps": answer.get("steps", []),
        "delivered": True,
    }


def robot_command(
    request: Request, db: Session, principal: Principal, robot_id: uuid.UUID, command: str
) -> dict[str, Any]:
    """Robot-level ``estop`` (never refused; recorded on the robot's running session) or
    ``rearm``."""
    robot = RobotRepository(db, principal.clinic_id).get_or_404(robot_id)
    active = list(link_repo.active_sessions(db, principal.clinic_id, robot.id))
    sid = str(active[0].id) if active else None
    answer = _ask(request, robot.id, {"op": "action", "action": command, "session_id": sid})
    delivered = answer.get("status") == "acked"
    out: dict[str, Any] = {
        "robot_id": robot.id,
        "session_id": sid,
        "status": answer.get("status"),
        "delivered": delivered,
        "detail": answer.get("detail"),
        "round_trip_ms": answer.get("round_trip_ms"),
    }
    if command != "estop":
        _raise_for(answer, command)
        return out
    data = {"delivered": delivered, "robot_answer": answer.get("status")}
    for s in active:
        try:
            with db.begin_nested():
                service.apply_action(
                    db, service.Actor.of(principal), s.id, SessionAction.ESTOP, request, data=data
                )
        except ConflictError:
            pass
        if not delivered:
            _add_event(
                db,
                principal,
                s,
                "alarm",
                "high",
                f"e-stop NOT delivered to the robot ({answer.get('status')})",
                data,
            )
    return out


def robot_status(
    request: Request, db: Session, principal: Principal, robot_id: uuid.UUID
) -> dict[str, Any]:
    robot = RobotRepository(db, principal.clinic_id).get_or_404(robot_id)
    answer = _ask(request, robot.id, {"op": "status"})
    online = answer.get("status") == "acked"
    return {
        "robot_id": robot.id,
        "online": online,
        "state": answer.get("state") if online else None,
        "session_id": answer.get("session_id") if online else None,
    }


def _estop_lookup(
    request: Request, robot_id: uuid.UUID
) -> tuple[Principal, uuid.UUID, list[uuid.UUID], list[Any]]:
    """Authenticate the e-stop and find the robot and its running sessions: one short read
    transaction, no write. A side write of the authentication (a login session's last-seen
    stamp) is NOT done here: it is returned, to run after the command went out."""
    from backend.auth.service import authenticate_request
    from backend.core.db import DEFERRED_KEY, database_of
    from backend.core.errors import PermissionDeniedError

    database = database_of(request)
    with database.reader() as rdb:
        rdb.info["request_method"] = "POST"  # side writes are deferred (defer_write)
        principal = authenticate_request(request, rdb)
        if not principal.has_scope("write:sessions"):
            raise PermissionDeniedError("the API key lacks the scope 'write:sessions'")
        robot = RobotRepository(rdb, principal.clinic_id).get_or_404(robot_id)
        rid = robot.id
        active_ids = [s.id for s in link_repo.active_sessions(rdb, principal.clinic_id, rid)]
        deferred = list(rdb.info.pop(DEFERRED_KEY, None) or ())
        rdb.rollback()
    return principal, rid, active_ids, deferred


def _estop_record(
    request: Request,
    principal: Principal,
    robot_id: uuid.UUID,
    active_ids: list[uuid.UUID],
    answer: dict[str, Any],
    deferred: list[Any],
) -> dict[str, Any]:
    """Persist an e-stop that has already been sent (audit, session transitions, the
    not-delivered alarm, the authentication's deferred side writes); its own transaction."""
    from backend.core.db import database_of, independent_session

    delivered = answer.get("status") == "acked"
    data = {"delivered": delivered, "robot_answer": answer.get("status")}
    with independent_session(database_of(request)) as db:
        for fn in deferred:
            fn(db)
        record(db, principal, "robot.estop", "robot", robot_id, request, data)
        for session_id in active_ids:
            s = SessionRepository(db, principal.clinic_id).get(session_id)
            if s is None:
                continue
            try:
                with db.begin_nested():
                    service.apply_action(
                        db,
                        service.Actor.of(principal),
                        s.id,
                        SessionAction.ESTOP,
                        request,
                        data=data,
                    )
            except ConflictError:
                pass
            if not delivered:
                _add_event(
                    db,
                    principal,
                    s,
                    "alarm",
                    "high",
                    f"e-stop NOT delivered to the robot ({answer.get('status')})",
                    data,
                )
    return data


def robot_estop_fast(request: Request, robot_id: uuid.UUID) -> dict[str, Any]:
    """Robot-level e-stop (``POST /robots/{id}/estop``), dispatched before anything is written.

    (1) authenticate (cookie + CSRF, or an API key with ``write:sessions``) and look the robot
    up in one short read transaction that holds no write lock and writes nothing (SQLite's
    busy handler sleeps in steps of up to 100 ms behind another writer: telemetry ingest, a
    state report; the authentication's side write is deferred); (2) send the ``estop``
    command; (3) only then record it (audit, session transitions, alarm if not delivered, the
    deferred side writes) in a write transaction of its own. Runs in a worker thread: the
    same on the event loop measured worse on the shared machine (p50 11-22 ms vs 3 ms)."""
    principal, rid, active_ids, deferred = _estop_lookup(request, robot_id)
    sid = str(active_ids[0]) if active_ids else None
    answer = _ask(request, rid, {"op": "action", "action": "estop", "session_id": sid})
    data = _estop_record(request, principal, rid, active_ids, answer, deferred)
    return {
        "robot_id": rid,
        "session_id": sid,
        "status": answer.get("status"),
        "delivered": data["delivered"],
        "detail": answer.get("detail"),
        "round_trip_ms": answer.get("round_trip_ms"),
    }
