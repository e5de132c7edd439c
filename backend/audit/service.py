"""Writing audit entries.

:func:`record` is what every domain calls. Entries of an unsafe request (POST/PATCH/...) join the
request's transaction (so a rolled-back change leaves no entry); entries of a safe request (a
read) are committed after its read transaction and before its answer is sent, in a group
commit with the entries of concurrent reads (see :mod:`backend.core.db`).
``detail`` must never hold patient data: ids, field names and counts only.
"""

from __future__ import annotations

import uuid
from typing import Any

from fastapi import Request
from sqlalchemy import Table
from sqlalchemy.orm import Session

from backend.core.db import SAFE_METHODS, DeferredInsert, defer_write
from backend.core.errors import request_id_of
from backend.core.security import Principal
from backend.models import AuditLog, utcnow

_TABLE: Table = AuditLog.__table__  # type: ignore[assignment]


def client_ip(request: Request | None) -> str:
    if request is None or request.client is None:
        return ""
    return request.client.host[:64]


def entry_values(
    principal: Principal | None,
    action: str,
    entity_type: str,
    entity_id: uuid.UUID | str | None,
    request: Request | None,
    detail: dict[str, Any] | None = None,
    *,
    clinic_id: uuid.UUID | None = None,
    actor_type: str | None = None,
    actor_id: str | None = None,
    actor_label: str | None = None,
) -> dict[str, Any]:
    """The column values of one audit entry (see :func:`record` for the arguments)."""
    if clinic_id is None and principal is not None:
        clinic_id = principal.clinic_id
    if actor_label is None:
        actor_label = principal.label if principal else ""
    return {
        "id": uuid.uuid4(),
        "clinic_id": clinic_id,
        "at": utcnow(),  # when it happened, not when the group commit ran
        "actor_type": actor_type or (principal.kind if principal else "anonymous"),
        "actor_id": actor_id or (str(principal.id) if principal else None),
        "actor_label": actor_label[:320],
        "action": action,
        "entity_type": entity_type,
        "entity_id": str(entity_id) if entity_id is not None else None,
        "ip": client_ip(request),
        "user_agent": (request.headers.get("user-agent", "") if request else "")[:300],
        "request_id": request_id_of(request) or "",
        "detail": detail,
        "note": "",
    }


def read_entry(
    principal: Principal,
    action: str,
    entity_type: str,
    entity_id: uuid.UUID | str | None,
    request: Request,
    detail: dict[str, Any] | None = None,
) -> DeferredInsert:
    """The audit entry of a read as a deferred insert, for read paths that hold no ORM session
    (:mod:`backend.core.readpath`): the same row :func:`record` defers for a safe request,
    committed by the group commit before the answer is sent."""
    return DeferredInsert(
        _TABLE, entry_values(principal, action, entity_type, entity_id, request, detail)
    )


def record(
    db: Session,
    principal: Principal | None,
    action: str,
    entity_type: str,
    entity_id: uuid.UUID | str | None,
    request: Request | None,
    detail: dict[str, Any] | None = None,
    *,
    clinic_id: uuid.UUID | None = None,
    actor_type: str | None = None,
    actor_id: str | None = None,
    actor_label: str | None = None,
) -> None:
    """Record that ``principal`` did ``action`` (e.g. ``"patient.read"``) on
    ``entity_type``/``entity_id`` during ``request``.

    ``principal`` None means an anonymous caller (then pass ``clinic_id`` when known, and an
    ``actor_label`` such as the email tried at login). Robots pass ``actor_type="robot"``."""
    values = entry_values(
        principal, action, entity_type, entity_id, request, detail,
        clinic_id=clinic_id, actor_type=actor_type, actor_id=actor_id, actor_label=actor_label,
    )  # fmt: skip
    if request is not None and request.method in SAFE_METHODS:
        # a read: committed right after the request's read transaction and before its answer
        # (group commit with other reads' entries, see backend.core.db.GroupCommitter)
        defer_write(db, DeferredInsert(_TABLE, values))
    else:
        db.add(AuditLog(**values))
