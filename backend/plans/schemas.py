"""Therapy plan API schemas: a prescription over weeks (exercises with a weekly frequency)."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from backend.core.schemas import InputSchema, Name, ReadSchema, Text

__all__ = ["PlanCreate", "PlanItemIn", "PlanItemRead", "PlanRead", "PlanUpdate"]

PlanStatus = Literal["active", "completed", "cancelled"]
MAX_PLAN_DAYS = 2 * 366


class PlanItemIn(InputSchema):
    exercise_id: uuid.UUID
    sessions_per_week: Annotated[int, Field(ge=1, le=14)]
    notes: Text = ""


Items = Annotated[list[PlanItemIn], Field(max_length=50)]


def _unique(items: list[PlanItemIn] | None) -> list[PlanItemIn] | None:
    if items is not None:
        seen: set[uuid.UUID] = set()
        for i, it in enumerate(items):
            if it.exercise_id in seen:
                raise ValueError(f"item {i}: exercise {it.exercise_id} is listed twice")
            seen.add(it.exercise_id)
    return items


def _span(start: dt.date | None, end: dt.date | None) -> None:
    if start is not None and end is not None:
        if end < start:
            raise ValueError("end_date is before start_date")
        if (end - start).days > MAX_PLAN_DAYS:
            raise ValueError(f"a plan spans at most {MAX_PLAN_DAYS} days")


class PlanCreate(InputSchema):
    patient_id: uuid.UUID
    name: Name
    start_date: dt.date
    end_date: dt.date
    goals: Text = ""
    status: PlanStatus = "active"
    items: Items = Field(default_factory=list)

    @field_validator("items")
    @classmethod
    def _items(cls, v: list[PlanItemIn]) -> list[PlanItemIn]:
        _unique(v)
        return v

    @field_validator("end_date")
    @classmethod
    def _dates(cls, v: dt.date, info: Any) -> dt.date:
        _span(info.data.get("start_date"), v)
        return v


class PlanUpdate(InputSchema):
    """Partial update; ``items`` (when sent) replaces the whole prescription."""

    name: Name | None = None
    start_date: dt.date | None = None
    end_date: dt.date | None = None
    goals: Text | None = None
    status: PlanStatus | None = None
    items: Items | None = None

    @field_validator("name", "start_date", "end_date", "goals", "status", "items", mode="before")
    @classmethod
    def _no_null(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("may be omitted but not null")
        return v

    @field_validator("items")
    @classmethod
    def _items(cls, v: list[PlanItemIn] | None) -> list[PlanItemIn] | None:
        return _unique(v)

    @model_validator(mode="after")
    def _dates(self) -> PlanUpdate:
        _span(self.start_date, self.end_date)
        return self


class PlanItemRead(ReadSchema):
    id: uuid.UUID
    exercise_id: uuid.UUID
    sessions_per_week: int
    notes: str


class PlanRead(ReadSchema):
    id: uuid.UUID
    patient_id: uuid.UUID
    name: str
    start_date: dt.date
    end_date: dt.date
    weeks: Annotated[float, Field(description="Length of the plan in weeks (inclusive days / 7)")]
    goals: str
    status: PlanStatus
    items: list[PlanItemRead]
    prescribed_sessions: Annotated[
        float, Field(description="Sessions prescribed over the plan (per-week sum x weeks)")
    ]
    created_at: dt.datetime
    updated_at: dt.datetime

    @classmethod
    def of(cls, plan: Any, items: list[Any]) -> PlanRead:
        weeks = ((plan.end_date - plan.start_date).days + 1) / 7.0
        return cls(
            id=plan.id,
            patient_id=plan.patient_id,
            name=plan.name,
            start_date=plan.start_date,
            end_date=plan.end_date,
            weeks=round(weeks, 4),
            goals=plan.goals,
            status=plan.status,
            items=[PlanItemRead.model_validate(i) for i in items],
            prescribed_sessions=round(sum(i.sessions_per_week for i in items) * weeks, 4),
            created_at=plan.created_at,
            updated_at=plan.updated_at,
        )
