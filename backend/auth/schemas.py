"""Authentication API schemas."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Literal

from pydantic import AfterValidator, Field

from backend.core.schemas import InputSchema, ReadSchema, single_line


class LoginRequest(InputSchema):
    # control characters refused like in every name: a NUL reached the query (500 on PostgreSQL)
    email: Annotated[str, AfterValidator(single_line)] = Field(min_length=3, max_length=320)
    password: str = Field(min_length=1, max_length=1024)


class MeRead(ReadSchema):
    kind: Literal["user", "api_key"]
    id: uuid.UUID
    clinic_id: uuid.UUID
    clinic_name: str
    label: str
    role: Literal["admin", "therapist"] | None = None
    email: str | None = None
    full_name: str | None = None
    scopes: list[str] = Field(default_factory=list)


class LoginRead(ReadSchema):
    me: MeRead
    csrf_token: str = Field(description="Also set as the readable cookie pneumarm_csrf")
    expires_at: dt.datetime
