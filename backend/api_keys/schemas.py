"""API key schemas."""

from __future__ import annotations

import datetime as dt
import uuid

from pydantic import Field, field_validator

from backend.core.schemas import InputSchema, Name, ReadSchema
from backend.core.security import SCOPES


class ApiKeyCreate(InputSchema):
    name: Name
    scopes: list[str] = Field(
        min_length=1, max_length=len(SCOPES), description="Scopes: " + ", ".join(SCOPES)
    )

    @field_validator("scopes")
    @classmethod
    def _known(cls, v: list[str]) -> list[str]:
        unknown = [s for s in v if s not in SCOPES]
        if unknown:
            raise ValueError(f"unknown scope(s) {unknown}; known: {sorted(SCOPES)}")
        return sorted(set(v))


class ApiKeyRead(ReadSchema):
    id: uuid.UUID
    key_id: str
    name: str
    scopes: list[str]
    created_at: dt.datetime
    last_used_at: dt.datetime | None
    revoked_at: dt.datetime | None


class ApiKeyCreated(ApiKeyRead):
    key: str = Field(description="The full key, pk_<key_id>_<secret>: shown only this once")
