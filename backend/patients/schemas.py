"""Patient API schemas (PatientCreate / PatientUpdate / PatientRead).

At the API edge lengths are millimetres, angles degrees and speeds mm/s (field names carry the
unit); the table stores SI (``controller.model.units`` converts). ROM must lie inside the robot's
machine limits (``controller.model.default_robot()``) with min < max, and the speed cap at most
the robot's; every violation is a 422 naming the field (``body.rom.shoulder_min_deg``).
"""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator
from sqlalchemy import Row

from backend.core.readpath import DriverRow
from backend.core.schemas import InputSchema, Name, ReadSchema, Text
from backend.models.clinical import Patient
from controller.model import units
from controller.model.params import default_robot

__all__ = [
    "ConsentIn",
    "ConsentRead",
    "PatientCreate",
    "PatientRead",
    "PatientUpdate",
    "RomDeg",
    "rom_si",
]

Sex = Literal["female", "male", "other", "unknown"]
Side = Literal["left", "right", "both"]
Identifier = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        pattern=r"^[A-Za-z0-9][A-Za-z0-9._/-]*$",
        description="The clinic's medical record number (unique in the clinic)",
        examples=["MRN-000123"],
    ),
]
PersonName = Annotated[Name, Field(max_length=100)]
Mass = Annotated[float, Field(ge=20.0, le=250.0, description="Body mass, kg")]
UpperArm = Annotated[float, Field(ge=150.0, le=500.0, description="Shoulder to elbow axis, mm")]
Forearm = Annotated[
    float, Field(ge=150.0, le=500.0, description="Elbow axis to the hand grip centre, mm")
]
Degrees = Annotated[float, Field(ge=-360.0, le=360.0)]


def _machine_speed_mm_s() -> float:
    return float(units.to_mm(default_robot().max_ee_speed))


class RomDeg(InputSchema):
    """Range of motion per joint in degrees (docs/conventions.md: shoulder absolute from the
    forward horizontal, elbow relative, 0 = straight). Must lie inside the machine limits
    (shoulder -110..90, elbow 0..160 for the 2022 prototype) with min < max."""

    shoulder_min_deg: Degrees
    shoulder_max_deg: Degrees
    elbow_min_deg: Degrees
    elbow_max_deg: Degrees

    @field_validator("shoulder_min_deg", "shoulder_max_deg", "elbow_min_deg", "elbow_max_deg")
    @classmethod
    def _inside_machine(cls, v: float, info: ValidationInfo) -> float:
        name = str(info.field_name)
        joint = default_robot().shoulder if name.startswith("shoulder") else default_robot().elbow
        lo, hi = units.to_deg(joint.lower), units.to_deg(joint.upper)
        if v < lo - 1e-9 or v > hi + 1e-9:
            raise ValueError(
                f"{v:g} deg is outside the robot's {joint.name} range {lo:g}..{hi:g} deg"
            )
        if name.endswith("max_deg"):
            lo_name = name.replace("max", "min")
            vmin = info.data.get(lo_name)
            if vmin is not None and v <= vmin:
                raise ValueError(f"must be greater than {lo_name} ({vmin:g} deg)")
        return v


def rom_si(rom: RomDeg) -> dict[str, float]:
    """ROM in rad keyed like the table columns (``shoulder_min`` ...)."""
    return {
        "shoulder_min": units.deg(rom.shoulder_min_deg),
        "shoulder_max": units.deg(rom.shoulder_max_deg),
        "elbow_min": units.deg(rom.elbow_min_deg),
        "elbow_max": units.deg(rom.elbow_max_deg),
    }


class ConsentIn(InputSchema):
    """Research/treatment consent: ``given`` needs a ``date`` (not in the future)."""

    given: bool = False
    date: dt.date | None = None
    scope: Annotated[Name, Field(max_length=200)] | None = None

    @field_validator("date")
    @classmethod
    def _not_future(cls, v: dt.date | None) -> dt.date | None:
        if v is not None and v > dt.date.today() + dt.timedelta(days=1):
            raise ValueError("consent date is in the future")
        if v is not None and v.year < 1990:
            raise ValueError("consent date is implausibly old")
        return v

    @model_validator(mode="after")
    def _dated(self) -> ConsentIn:
        if self.given and self.date is None:
            raise ValueError("consent given needs a date")
        return self


def _check_birth(v: dt.date) -> dt.date:
    today = dt.date.today()
    if v > today:
        raise ValueError("birth date is in the future")
    if v.year < 1900:
        raise ValueError("birth date before 1900")
    return v


def _max_speed(v: float) -> float:
    cap = _machine_speed_mm_s()
    if v > cap + 1e-9:
        raise ValueError(f"{v:g} mm/s exceeds the robot's end-effector limit of {cap:g} mm/s")
    return v


Speed = Annotated[float, Field(gt=0.0, le=1000.0, description="Max handle speed, mm/s")]


class PatientCreate(InputSchema):
    identifier: Identifier
    given_name: PersonName
    family_name: PersonName
    birth_date: dt.date
    sex: Sex
    affected_side: Side
    diagnosis: Annotated[Name, Field(max_length=500)] | None = None
    body_mass_kg: Mass
    upper_arm_length_mm: UpperArm
    forearm_length_mm: Forearm
    rom: RomDeg
    max_ee_speed_mm_s: Speed = Field(default_factory=_machine_speed_mm_s)
    consent: ConsentIn = Field(default_factory=ConsentIn)
    notes: Text = ""

    @field_validator("birth_date")
    @classmethod
    def _birth(cls, v: dt.date) -> dt.date:
        return _check_birth(v)

    @field_validator("max_ee_speed_mm_s")
    @classmethod
    def _speed(cls, v: float) -> float:
        return _max_speed(v)


_NOT_NULL = (
    "identifier",
    "given_name",
    "family_name",
    "birth_date",
    "sex",
    "affected_side",
    "body_mass_kg",
    "upper_arm_length_mm",
    "forearm_length_mm",
    "rom",
    "max_ee_speed_mm_s",
    "consent",
    "notes",
)


class PatientUpdate(InputSchema):
    """Partial update: only the fields sent change (``rom`` and ``consent`` as a whole)."""

    identifier: Identifier | None = None
    given_name: PersonName | None = None
    family_name: PersonName | None = None
    birth_date: dt.date | None = None
    sex: Sex | None = None
    affected_side: Side | None = None
    diagnosis: Annotated[Name, Field(max_length=500)] | None = None
    body_mass_kg: Mass | None = None
    upper_arm_length_mm: UpperArm | None = None
    forearm_length_mm: Forearm | None = None
    rom: RomDeg | None = None
    max_ee_speed_mm_s: Speed | None = None
    consent: ConsentIn | None = None
    notes: Text | None = None

    @field_validator(*_NOT_NULL, mode="before")
    @classmethod
    def _no_null(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("may be omitted but not null")
        return v

    @field_validator("birth_date")
    @classmethod
    def _birth(cls, v: dt.date | None) -> dt.date | None:
        return None if v is None else _check_birth(v)

    @field_validator("max_ee_speed_mm_s")
    @classmethod
    def _speed(cls, v: float | None) -> float | None:
        return None if v is None else _max_speed(v)


class RomRead(ReadSchema):
    shoulder_min_deg: float
    shoulder_max_deg: float
    elbow_min_deg: float
    elbow_max_deg: float


class ConsentRead(ReadSchema):
    given: bool
    date: dt.date | None
    scope: str


class _Attributes:
    """An ORM object or a :class:`DriverRow` read by key (``obj["name"]``), like a Core row's
    ``_mapping``."""

    __slots__ = ("obj",)

    def __init__(self, obj: object) -> None:
        self.obj = obj

    def __getitem__(self, name: str) -> Any:
        return getattr(self.obj, name)


class PatientRead(ReadSchema):
    id: uuid.UUID
    identifier: str
    given_name: str
    family_name: str
    birth_date: dt.date
    sex: Sex
    affected_side: Side
    diagnosis: str
    body_mass_kg: float
    upper_arm_length_mm: float
    forearm_length_mm: float
    rom: RomRead
    max_ee_speed_mm_s: float
    consent: ConsentRead
    notes: str
    created_at: dt.datetime
    updated_at: dt.datetime
    archived_at: dt.datetime | None

    @model_validator(mode="before")
    @classmethod
    def _from_table(cls, data: Any) -> Any:
        p: Any  # an ORM object or a Core row of the table, read by key
        if isinstance(data, Row):
            p = data._mapping  # by key: a fifth of the CPU of a Row's attribute lookups
        elif isinstance(data, Patient | DriverRow):
            p = _Attributes(data)
        else:
            return data
        return {
            "id": p["id"],
            "identifier": p["identifier"],
            "given_name": p["given_name"],
            "family_name": p["family_name"],
            "birth_date": p["birth_date"],
            "sex": p["sex"],
            "affected_side": p["affected_side"],
            "diagnosis": p["diagnosis"],
            "body_mass_kg": p["body_mass"],
            "upper_arm_length_mm": round(units.to_mm(p["upper_arm_length"]), 6),
            "forearm_length_mm": round(units.to_mm(p["forearm_length"]), 6),
            "rom": {
                "shoulder_min_deg": round(units.to_deg(p["shoulder_min"]), 6),
                "shoulder_max_deg": round(units.to_deg(p["shoulder_max"]), 6),
                "elbow_min_deg": round(units.to_deg(p["elbow_min"]), 6),
                "elbow_max_deg": round(units.to_deg(p["elbow_max"]), 6),
            },
            "max_ee_speed_mm_s": round(units.to_mm(p["max_ee_speed"]), 6),
            "consent": {
                "given": p["consent_given"],
                "date": p["consent_date"],
                "scope": p["consent_scope"],
            },
            "notes": p["notes"],
            "created_at": p["created_at"],
            "updated_at": p["updated_at"],
            "archived_at": p["archived_at"],
        }
