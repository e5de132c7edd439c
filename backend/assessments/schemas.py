"""Assessment API schemas: FMA-UE (motor, 0-66), Modified Ashworth per joint, pain 0-10
before/after, robot-measured range of motion (degrees at this edge)."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from backend.core.schemas import InputSchema, ReadSchema, Text
from backend.patients.schemas import RomDeg, RomRead

__all__ = [
    "ApplyRomIn",
    "AshworthIn",
    "AssessmentCreate",
    "AssessmentRead",
    "AssessmentUpdate",
    "FmaUeIn",
    "PainIn",
]

FMA_UE_MAX = 66
FMA_UE_ITEMS = 33
Mas = Literal["0", "1", "1+", "2", "3", "4"]
ItemKey = Annotated[str, Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9._-]+$")]
ItemScore = Literal[0, 1, 2]
Pain = Annotated[int, Field(ge=0, le=10)]


class FmaUeIn(InputSchema):
    """Fugl-Meyer upper-extremity motor score: ``total`` 0..66 and/or ``items`` (item id ->
    0|1|2, at most 33 items). With all 33 items the total must equal their sum; with fewer,
    their sum cannot exceed it; without a total it is the sum of the items."""

    total: Annotated[int, Field(ge=0, le=FMA_UE_MAX)] | None = None
    items: Annotated[dict[ItemKey, ItemScore], Field(max_length=FMA_UE_ITEMS)] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> FmaUeIn:
        if self.total is None and not self.items:
            raise ValueError("give the total, the item scores, or both")
        if self.items:
            s = sum(self.items.values())
            if self.total is None:
                self.total = s
            elif len(self.items) == FMA_UE_ITEMS and s != self.total:
                raise ValueError(f"total {self.total} differs from the sum of the 33 items ({s})")
            elif s > self.total:
                raise ValueError(f"the items sum to {s}, more than the total {self.total}")
        return self


class AshworthIn(InputSchema):
    """Modified Ashworth Scale per joint (muscle tone on passive movement)."""

    shoulder: Mas | None = None
    elbow: Mas | None = None
    wrist: Mas | None = None

    @model_validator(mode="after")
    def _some(self) -> AshworthIn:
        if self.shoulder is None and self.elbow is None and self.wrist is None:
            raise ValueError("score at least one joint")
        return self


class PainIn(InputSchema):
    """Pain on a 0-10 numeric rating scale before and/or after the session."""

    before: Pain | None = None
    after: Pain | None = None

    @model_validator(mode="after")
    def _some(self) -> PainIn:
        if self.before is None and self.after is None:
            raise ValueError("give pain before, after, or both")
        return self


def _when(v: dt.datetime | None) -> dt.datetime | None:
    if v is None:
        return v
    if v.tzinfo is None:
        raise ValueError("give a timezone (e.g. 2026-01-31T09:00:00Z)")
    if v > dt.datetime.now(dt.UTC) + dt.timedelta(days=1):
        raise ValueError("is in the future")
    if v.year < 1990:
        raise ValueError("is implausibly old")
    return v


class AssessmentCreate(InputSchema):
    patient_id: uuid.UUID
    session_id: uuid.UUID | None = None
    assessed_at: Annotated[dt.datetime | None, Field(description="Default: now")] = None
    fma_ue: FmaUeIn | None = None
    ashworth: AshworthIn | None = None
    pain: PainIn | None = None
    rom: Annotated[RomDeg | None, Field(description="Measured ROM entered by hand")] = None
    rom_from_session: Annotated[
        bool,
        Field(description="Measure the ROM from the session's telemetry (needs session_id)"),
    ] = False
    notes: Text = ""

    @field_validator("assessed_at")
    @classmethod
    def _at(cls, v: dt.datetime | None) -> dt.datetime | None:
        return _when(v)

    @model_validator(mode="after")
    def _some(self) -> AssessmentCreate:
        if self.rom is not None and self.rom_from_session:
            raise ValueError("give rom or rom_from_session, not both")
        if self.rom_from_session and self.session_id is None:
            raise ValueError("rom_from_session needs a session_id")
        if not (self.fma_ue or self.ashworth or self.pain or self.rom or self.rom_from_session):
            raise ValueError("record at least one of fma_ue, ashworth, pain, rom")
        return self


class AssessmentUpdate(InputSchema):
    """Partial update; ``null`` clears an instrument. The ROM cannot change once applied."""

    assessed_at: dt.datetime | None = None
    fma_ue: FmaUeIn | None = None
    ashworth: AshworthIn | None = None
    pain: PainIn | None = None
    rom: RomDeg | None = None
    notes: Text | None = None

    @field_validator("assessed_at", "notes", mode="before")
    @classmethod
    def _no_null(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("may be omitted but not null")
        return v

    @field_validator("assessed_at")
    @classmethod
    def _at(cls, v: dt.datetime | None) -> dt.datetime | None:
        return _when(v)


class ApplyRomIn(InputSchema):
    """The therapist's explicit confirmation that the measured ROM becomes the patient's."""

    confirm: Literal[True]


class FmaUeRead(ReadSchema):
    total: int | None
    items: dict[str, int] | None


class AshworthRead(ReadSchema):
    shoulder: Mas | None = None
    elbow: Mas | None = None
    wrist: Mas | None = None


class PainRead(ReadSchema):
    before: int | None
    after: int | None


class AssessmentRead(ReadSchema):
    id: uuid.UUID
    patient_id: uuid.UUID
    session_id: uuid.UUID | None
    assessor_id: uuid.UUID | None
    assessed_at: dt.datetime
    fma_ue: FmaUeRead | None
    ashworth: AshworthRead | None
    pain: PainRead | None
    rom: RomRead | None
    rom_applied_at: dt.datetime | None
    rom_applied_by_id: uuid.UUID | None
    notes: str
    created_at: dt.datetime
    updated_at: dt.datetime

    @classmethod
    def of(cls, a: Any) -> AssessmentRead:
        from controller.model import units

        rom = None
        if a.rom:
            rom = RomRead(**{f"{k}_deg": round(units.to_deg(v), 6) for k, v in a.rom.items()})
        fma = None
        if a.fma_ue_total is not None or a.fma_ue_items:
            fma = FmaUeRead(total=a.fma_ue_total, items=a.fma_ue_items)
        pain = None
        if a.pain_before is not None or a.pain_after is not None:
            pain = PainRead(before=a.pain_before, after=a.pain_after)
        return cls(
            id=a.id,
            patient_id=a.patient_id,
            session_id=a.session_id,
            assessor_id=a.assessor_id,
            assessed_at=a.assessed_at,
            fma_ue=fma,
            ashworth=AshworthRead(**a.ashworth) if a.ashworth else None,
            pain=pain,
            rom=rom,
            rom_applied_at=a.rom_applied_at,
            rom_applied_by_id=a.rom_applied_by_id,
            notes=a.notes,
            created_at=a.created_at,
            updated_at=a.updated_at,
        )
