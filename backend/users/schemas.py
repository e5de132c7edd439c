"""User API schemas."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Literal

from pydantic import Field, field_validator

from backend.core.schemas import InputSchema, Name, ReadSchema

EMAIL_PATTERN = r"^[^@\s]{1,64}@[^@\s]{1,255}$"


class UserCreate(InputSchema):
    email: str = Field(max_length=320, pattern=EMAIL_PATTERN)
    full_name: Name
    role: Literal["admin", "therapist"]
    password: str = Field(min_length=1, max_length=1024)

    @field_validator("email")
    @classmethod
    def _lower(cls, v: str) -> str:
        return v.lower()


class UserUpdate(InputSchema):
    full_name: Name | None = None
    role: Literal["admin", "therapist"] | None = None
    is_active: bool | None = None
    password: str | None = Field(default=None, min_length=1, max_length=1024)


class UserRead(ReadSchema):
    id: uuid.UUID
    clinic_id: uuid.UUID
    email: str
    full_name: str
    role: Literal["admin", "therapist"]
    is_active: bool
    created_at: dt.datetime
    updated_at: dt.datetime
