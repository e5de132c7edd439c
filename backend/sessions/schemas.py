"""Therapy session and session event API schemas."""

from __future__ import annotations

import datetime as dt
import json
import uuid
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from backend.core.schemas import InputSchema, Name, ReadSchema, Text
from backend.sessions.state import SessionStatus, allowed_actions

__all__ = [
    "EventCreate",
    "EventRead",
    "SessionCreate",
    "SessionRead",
    "SessionUpdate",
    "TransitionIn",
]

Pain = Annotated[int, Field(ge=0, le=10, description="Numeric rating scale 0 (none) .. 10")]
Status = Literal["planned", "running", "paused", "completed", "stopped", "aborted"]
EventKind = Literal["stop", "estop", "limit_hit", "fault", "alarm", "note", "state_change"]
Priority = Literal["high", "medium", "low", "info"]
MAX_EVENT_DATA_BYTES = 8192


def _aware(v: dt.datetime | None) -> dt.datetime | None:
    if v is not None and v.tzinfo is None:
        raise ValueError("give a timezone (e.g. 2026-01-31T09:00:00Z)")
    return v


class SessionCreate(InputSchema):
    patient_id: uuid.UUID
    exercise_id: uuid.UUID
    exercise_version: Annotated[
        int | None, Field(ge=1, description="Default: the exercise's current version")
    ] = None
    robot_id: uuid.UUID | None = None
    therapist_id: Annotated[uuid.UUID | None, Field(description="Default: the calling user")] = None
    plan_id: uuid.UUID | None = None
    scheduled_at: Annotated[dt.datetime | None, Field(description="Default: now")] = None
    pain_before: Pain | None = None
    notes: Text = ""

    @field_validator("scheduled_at")
    @classmethod
    def _tz(cls, v: dt.datetime | None) -> dt.datetime | None:
        return _aware(v)


class SessionUpdate(InputSchema):
    """Partial update. ``robot_id`` and ``scheduled_at`` change only while planned."""

    notes: Text | None = None
    outcome: Text | None = None
    pain_before: Pain | None = None
    pain_after: Pain | None = None
    robot_id: uuid.UUID | None = None
    scheduled_at: dt.datetime | None = None

    @field_validator("notes", "outcome", "scheduled_at", mode="before")
    @classmethod
    def _no_null(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("may be omitted but not null")
        return v

    @field_validator("scheduled_at")
    @classmethod
    def _tz(cls, v: dt.datetime | None) -> dt.datetime | None:
        return _aware(v)


class TransitionIn(InputSchema):
    """Optional details of a transition (all may be omitted; an empty body is fine)."""

    message: Annotated[Name, Field(max_length=1000)] | None = None
    outcome: Text | None = None
    pain_after: Pain | None = None


class SessionRead(ReadSchema):
    id: uuid.UUID
    patient_id: uuid.UUID
    therapist_id: uuid.UUID | None
    robot_id: uuid.UUID | None
    exercise_id: uuid.UUID
    exercise_version_id: uuid.UUID
    exercise_version: int
    plan_id: uuid.UUID | None
    status: Status
    allowed_actions: list[str]
    scheduled_at: dt.datetime
    started_at: dt.datetime | None
    ended_at: dt.datetime | None
    duration_s: float | None
    outcome: str
    pain_before: int | None
    pain_after: int | None
    notes: str
    summary: dict[str, Any] | None
    telemetry_samples: int
    created_at: dt.datetime
    updated_at: dt.datetime

    @classmethod
    def of(cls, s: Any, version: Any) -> SessionRead:
        duration = None
        if s.started_at is not None and s.ended_at is not None:
            duration = (s.ended_at - s.started_at).total_seconds()
        return cls(
            id=s.id,
            patient_id=s.patient_id,
            therapist_id=s.therapist_id,
            robot_id=s.robot_id,
            exercise_id=version.exercise_id,
            exercise_version_id=s.exercise_version_id,
            exercise_version=version.version,
            plan_id=s.plan_id,
            status=s.status,
            allowed_actions=[a.value for a in allowed_actions(SessionStatus(s.status))],
            scheduled_at=s.scheduled_at,
            started_at=s.started_at,
            ended_at=s.ended_at,
            duration_s=duration,
            outcome=s.outcome,
            pain_before=s.pain_before,
            pain_after=s.pain_after,
            notes=s.notes,
            summary=s.summary,
            telemetry_samples=s.telemetry_samples,
            created_at=s.created_at,
            updated_at=s.updated_at,
        )


class EventCreate(InputSchema):
    """An event recorded by the console or an integration. ``state_change``, ``stop`` and
    ``estop`` are written by the transitions, not here."""

    kind: Literal["note", "alarm", "limit_hit", "fault"] = "note"
    priority: Priority = "info"
    message: Annotated[Name, Field(max_length=1000)]
    t: Annotated[
        float | None, Field(ge=0.0, le=1e6, description="Seconds since the session start")
    ] = None
    data: dict[str, Any] | None = None

    @field_validator("data")
    @classmethod
    def _small(cls, v: dict[str, Any] | None) -> dict[str, Any] | None:
        if v is not None:
            try:
                size = len(json.dumps(v, allow_nan=False))
            except ValueError as exc:
                raise ValueError(f"must be plain JSON without NaN/infinity ({exc})") from None
            if size > MAX_EVENT_DATA_BYTES:
                raise ValueError(f"is {size} bytes of JSON, at most {MAX_EVENT_DATA_BYTES}")
        return v


class EventRead(ReadSchema):
    id: uuid.UUID
    session_id: uuid.UUID
    at: dt.datetime
    t: float | None
    kind: EventKind
    priority: Priority
    message: str
    data: dict[str, Any] | None
    source: str
    actor_id: str | None
