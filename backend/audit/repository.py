"""SQL for the audit log."""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from typing import Any, ClassVar

from sqlalchemy import ColumnElement

from backend.core.repository import TenantRepository
from backend.models import AuditLog


class AuditRepository(TenantRepository[AuditLog]):
    model = AuditLog
    not_found_name = "audit entry"
    sort_fields: ClassVar[Mapping[str, Any]] = {"at": AuditLog.at, "action": AuditLog.action}

    def filters(
        self,
        *,
        action: str | None = None,
        entity_type: str | None = None,
        entity_id: str | None = None,
        actor_id: str | None = None,
        since: dt.datetime | None = None,
        until: dt.datetime | None = None,
    ) -> list[ColumnElement[bool]]:
        where: list[ColumnElement[bool]] = []
        if action:
            where.append(
                AuditLog.action.startswith(action[:-1]) if action.endswith("*")
                else AuditLog.action == action
            )
        if entity_type:
            where.append(AuditLog.entity_type == entity_type)
        if entity_id:
            where.append(AuditLog.entity_id == entity_id)
        if actor_id:
            where.append(AuditLog.actor_id == actor_id)
        if since:
            where.append(AuditLog.at >= since)
        if until:
            where.append(AuditLog.at < until)
        return where
