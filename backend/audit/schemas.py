"""Audit log API schemas."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any

from backend.core.schemas import ReadSchema


class AuditRead(ReadSchema):
    id: uuid.UUID
    at: dt.datetime
    actor_type: str
    actor_id: str | None
    actor_label: str
    action: str
    entity_type: str
    entity_id: str | None
    ip: str
    user_agent: str
    request_id: str
    detail: dict[str, Any] | None
