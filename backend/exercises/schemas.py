"""Exercise API schemas. The trajectory ``spec`` is ``controller.trajectory.spec.ExerciseSpec``
(SI: m, rad, s, m/s) verbatim: the same validated data is stored and sent to the controller.

Exercises are versioned: :class:`ExerciseRead` shows the current version; a version that a
session has used (``used`` true) never changes, an update then creates the next version.
"""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from backend.core.schemas import InputSchema, Name, ReadSchema, Text
from controller.trajectory.spec import ExerciseSpec

__all__ = [
    "ControllerName",
    "ExerciseCreate",
    "ExerciseRead",
    "ExerciseUpdate",
    "ExerciseVersionRead",
    "Mode",
]

Mode = Literal["passive", "active-constrained", "active-assistive", "rom-assessment"]
ControllerName = Literal["paper-fuzzy", "fuzzy-pd", "pid", "gpc"]


class ExerciseCreate(InputSchema):
    name: Name
    description: Text = ""
    spec: ExerciseSpec
    mode: Mode = "passive"
    controller: ControllerName = "fuzzy-pd"  # the best on the twin (docs/controllers.md)


class ExerciseUpdate(InputSchema):
    """Partial update. If the current version was used by a session, a new version is created
    with the changes; otherwise the current version changes in place."""

    name: Name | None = None
    description: Text | None = None
    spec: ExerciseSpec | None = None
    mode: Mode | None = None
    controller: ControllerName | None = None

    @field_validator("name", "description", "spec", "mode", "controller", mode="before")
    @classmethod
    def _no_null(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("may be omitted but not null")
        return v


class ExerciseVersionRead(ReadSchema):
    id: uuid.UUID
    exercise_id: uuid.UUID
    version: int
    name: str
    description: str
    spec: ExerciseSpec
    mode: Mode
    controller: ControllerName
    created_at: dt.datetime
    used: Annotated[bool, Field(description="A session used this version: it is immutable")]
    used_at: dt.datetime | None

    @classmethod
    def of(cls, v: Any) -> ExerciseVersionRead:
        return cls(
            id=v.id,
            exercise_id=v.exercise_id,
            version=v.version,
            name=v.name,
            description=v.description,
            spec=ExerciseSpec.model_validate(v.spec),
            mode=v.mode,
            controller=v.controller,
            created_at=v.created_at,
            used=v.used_at is not None,
            used_at=v.used_at,
        )


class ExerciseRead(ReadSchema):
    id: uuid.UUID
    name: str
    current_version: int
    archived_at: dt.datetime | None
    created_at: dt.datetime
    updated_at: dt.datetime
    current: ExerciseVersionRead

    @classmethod
    def of(cls, ex: Any, version: Any) -> ExerciseRead:
        return cls(
            id=ex.id,
            name=ex.name,
            current_version=ex.current_version,
            archived_at=ex.archived_at,
            created_at=ex.created_at,
            updated_at=ex.updated_at,
            current=ExerciseVersionRead.of(version),
        )
