"""What a robot reports, mapped onto the console's records (blocking: run in a worker thread).

Robot runtime state (``StateMsg.state``) -> therapy session (``backend.sessions.state``):

=============  ==========================================================================
robot state    effect on the robot's session (only from the states listed)
=============  ==========================================================================
``holding``    running -> paused, plus a high-priority ``stop`` event naming the alarms
               (the controller's protective stop; resuming needs an explicit arm)
``estopped``   running | paused -> stopped through ``estop`` (high-priority ``estop`` event)
``fault``      running | paused -> aborted, plus a high-priority ``fault`` event
``paused``     running -> paused
``running``    paused -> running
``idle``       after ``running``: running -> completed (the job ran to its end);
               after ``paused``: paused -> stopped
=============  ==========================================================================

Transitions the console already made (a therapist's stop that the robot then confirms) are
no-ops: an illegal transition is skipped, never an error. Robot events are stored as session
events (source ``robot``), except ``state_change`` (the mapping above records those).

A lost link (:func:`robot_offline`): the robot becomes ``offline``, each running or paused
session of it gets a high-priority ``alarm`` event and is aborted; telemetry stays stored.
"""

from __future__ import annotations

import datetime as dt
import logging
import uuid
from typing import Any

from backend.core.db import Database
from backend.core.errors import ConflictError, NotFoundError
from backend.link import repository as repo
from backend.models import utcnow
from backend.models.clinical import SessionEvent, TherapySession
from backend.sessions.repository import EventRepository, SessionRepository
from backend.sessions.service import UNSET, Actor, Unset, apply_action
from controller.protocol import Event, StateMsg

__all__ = ["RobotRef", "apply_state", "record_event", "robot_offline", "robot_online", "seen"]

log = logging.getLogger("pneumarm.link")

Live = list[dict[str, Any]]


class RobotRef:
    """Who the robot is (from its token): id, clinic, serial."""

    __slots__ = ("clinic_id", "config_version", "id", "serial")

    def __init__(
        self, robot_id: uuid.UUID, clinic_id: uuid.UUID, serial: str, config_version: str = ""
    ) -> None:
        self.id, self.clinic_id, self.serial = robot_id, clinic_id, serial
        self.config_version = config_version

    @property
    def actor(self) -> Actor:
        return Actor("robot", self.id, self.clinic_id, f"robot:{self.serial}"[:320])


def _robot_status(state: str | None) -> str:
    if state == "fault":
        return "fault"
    if state in ("armed", "running", "paused", "holding", "estopped"):
        return "running"
    return "idle"


def robot_online(database: Database, robot: RobotRef, software_version: str | None = None) -> None:
    with database.writer() as db:
        r = repo.robot_by_id(db, robot.id, for_update=True)
        if r is not None:
            if r.status != "maintenance":
                r.status = "idle"
            r.last_seen_at = utcnow()
            if software_version is not None:  # Hello.software_version (the FHIR Device's)
                r.reported_software_version = software_version[:64]
        db.commit()


def seen(database: Database, robot: RobotRef, state: str | None) -> None:
    """Stamp ``last_seen_at`` (and the status from the robot's state)."""
    with database.writer() as db:
        r = repo.robot_by_id(db, robot.id, for_update=True)
        if r is not None:
            r.last_seen_at = utcnow()
            if r.status != "maintenance":
                r.status = _robot_status(state)
        db.commit()


def _session(db: Any, robot: RobotRef, session_id: str | None) -> TherapySession | None:
    """The robot's session named on the wire (None if unknown, another robot's or another
    clinic's: the robot cannot touch those)."""
    if not session_id:
        return None
    try:
        sid = uuid.UUID(session_id)
    except ValueError:
        return None
    s = SessionRepository(db, robot.clinic_id).get(sid)
    if s is None or s.robot_id != robot.id:
        return None
    return s


def _event(
    db: Any,
    robot: RobotRef,
    s: TherapySession,
    kind: str,
    priority: str,
    message: str,
    t: float | None = None,
    data: dict[str, Any] | None = None,
    source: str = "robot",
) -> SessionEvent:
    return EventRepository(db, robot.clinic_id).add(
        SessionEvent(
            session_id=s.id,
            at=utcnow(),
            t=t,
            kind=kind,
            priority=priority,
            message=message[:1000],
            data=data,
            source=source,
            actor_id=str(robot.id),
        )
    )


def _live_event(
    robot: RobotRef,
    s: TherapySession | None,
    kind: str,
    priority: str,
    message: str,
    t: float | None = None,
) -> dict[str, Any]:
    return {
        "type": "event",
        "robot_id": str(robot.id),
        "session_id": str(s.id) if s else None,
        "kind": kind,
        "priority": priority,
        "message": message,
        "t": t,
        "at": dt.datetime.now(dt.UTC).isoformat(),
    }


def _transition(
    db: Any,
    robot: RobotRef,
    s: TherapySession,
    action: str,
    message: str,
    t: float | None,
    data: dict[str, Any] | None = None,
    summary: dict[str, Any] | Unset | None = UNSET,
) -> bool:
    try:
        with db.begin_nested():
            apply_action(db, robot.actor, s.id, action, None, message=message, t=t, data=data,
                         summary=summary)  # fmt: skip
    except (ConflictError, NotFoundError):
        return False
    return True


#: robot states that can end the session they name (its summary is computed beforehand)
ENDING_STATES = frozenset({"idle", "estopped", "fault"})


def apply_state(
    database: Database,
    robot: RobotRef,
    prev: str | None,
    msg: StateMsg,
    summary: dict[str, Any] | Unset | None = UNSET,
) -> Live:
    """Map a robot state change onto its session (see the module doc); live messages out.
    ``summary``: the session's telemetry summary for a transition that ends it, computed by
    the caller before this write transaction (:func:`~backend.sessions.service.terminal_summary`
    for a state of :data:`ENDING_STATES`)."""
    live: Live = []
    new = msg.state
    with database.writer() as db:
        r = repo.robot_by_id(db, robot.id, for_update=True)
        if r is not None and r.status != "maintenance":
            r.status = _robot_status(new)
            r.last_seen_at = utcnow()
        s = _session(db, robot, msg.session_id)
        if s is None or new == prev:
            db.commit()
            return live
        cur, t = s.status, msg.t
        alarms = ", ".join(msg.alarms) or "no alarm named"
        data = {"robot_state": new, "alarms": list(msg.alarms)}
        changed: str | None = None
        if new == "holding":
            text = f"protective stop by the controller ({alarms}); arm again to resume"
            _event(db, robot, s, "stop", "high", text, t, data)
            live.append(_live_event(robot, s, "stop", "high", text, t))
            if cur == "running" and _transition(db, robot, s, "pause", "protective stop", t):
                changed = "paused"
        elif new == "estopped":
            if cur in ("running", "paused") and _transition(
                db, robot, s, "estop", f"e-stop reported by the robot ({alarms})", t, data, summary
            ):
                changed = "stopped"
                live.append(_live_event(robot, s, "estop", "high", "emergency stop", t))
        elif new == "fault":
            text = f"robot fault ({alarms}): the hardware is de-energised"
            _event(db, robot, s, "fault", "high", text, t, data)
            live.append(_live_event(robot, s, "fault", "high", text, t))
            ending = cur in ("running", "paused")
            if ending and _transition(db, robot, s, "abort", text, t, summary=summary):
                changed = "aborted"
        elif new == "paused" and cur == "running":
            changed = (
                "paused" if _transition(db, robot, s, "pause", "paused on the robot", t) else None
            )
        elif new == "running" and prev == "paused" and cur == "paused":  # resumed on the robot
            changed = (
                "running"
                if _transition(db, robot, s, "resume", "resumed on the robot", t)
                else None
            )
        elif new == "idle" and prev == "running" and cur == "running":
            ok = _transition(
                db, robot, s, "complete", "the robot finished the exercise", t, summary=summary
            )
            changed = "completed" if ok else None
        elif new == "idle" and prev == "paused" and cur == "paused":
            changed = (
                "stopped"
                if _transition(db, robot, s, "stop", "stopped on the robot", t, summary=summary)
                else None
            )
        db.commit()
        if changed:
            live.append(
                {
                    "type": "session",
                    "robot_id": str(robot.id),
                    "session_id": str(s.id),
                    "status": changed,
                }
            )
    return live


def record_event(database: Database, robot: RobotRef, ev: Event) -> Live:
    """Store a robot's event on its session (if it names one of its sessions)."""
    live = [_live_event(robot, None, ev.kind, ev.priority, ev.message, ev.t)]
    if ev.kind == "state_change":
        return live
    with database.writer() as db:
        s = _session(db, robot, ev.session_id)
        if s is not None:
            live[0]["session_id"] = str(s.id)
            if repo.robot_event_exists(db, s.id, ev.kind, ev.t, ev.message):
                return []  # re-sent after a link loss, already stored
            _event(db, robot, s, ev.kind, ev.priority, ev.message, ev.t, dict(ev.data) or None)
        db.commit()
    return live


def robot_offline(database: Database, robot: RobotRef, reason: str) -> Live:
    """The link is gone: robot offline, its running/paused sessions aborted with an alarm."""
    live: Live = [{"type": "link", "robot_id": str(robot.id), "online": False, "reason": reason}]
    with database.writer() as db:
        r = repo.robot_by_id(db, robot.id, for_update=True)
        if r is not None and r.status != "maintenance":
            r.status = "offline"
        for s in repo.active_sessions(db, robot.clinic_id, robot.id):
            text = f"lost the link to the robot ({reason}); session aborted"
            _event(db, robot, s, "alarm", "high", text, None, {"reason": reason}, "system")
            system = Actor("system", None, robot.clinic_id, "robot link")
            try:
                with db.begin_nested():
                    apply_action(db, system, s.id, "abort", None, message=text)
            except ConflictError:
                continue
            live.append(_live_event(robot, s, "alarm", "high", text))
            live.append(
                {
                    "type": "session",
                    "robot_id": str(robot.id),
                    "session_id": str(s.id),
                    "status": "aborted",
                }
            )
        db.commit()
    log.warning("robot %s offline (%s)", robot.serial, reason)
    return live
