"""``GET /api/v1/audit``: the clinic's audit log, for admins."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, Query

from backend.audit.repository import AuditRepository
from backend.audit.schemas import AuditRead
from backend.core.deps import AdminUser, DbSession
from backend.core.errors import problem_responses
from backend.core.pagination import Page, Pagination, sort_param

router = APIRouter(prefix="/audit", tags=["audit"], responses=problem_responses(401, 403, 422))

AuditSort = sort_param(["at", "action"], default="-at")


@router.get("", response_model=Page[AuditRead], summary="List audit entries (admin)")
def list_audit(
    db: DbSession,
    admin: AdminUser,
    page: Pagination,
    sort: AuditSort,
    action: Annotated[
        str | None, Query(max_length=100, description="Exact action, or a prefix ending in '*'")
    ] = None,
    entity_type: Annotated[str | None, Query(max_length=100)] = None,
    entity_id: Annotated[str | None, Query(max_length=64)] = None,
    actor_id: Annotated[str | None, Query(max_length=64)] = None,
    since: Annotated[dt.datetime | None, Query(description="Inclusive, ISO 8601")] = None,
    until: Annotated[dt.datetime | None, Query(description="Exclusive, ISO 8601")] = None,
) -> Page[AuditRead]:
    repo = AuditRepository(db, admin.clinic_id)
    where = repo.filters(
        action=action,
        entity_type=entity_type,
        entity_id=entity_id,
        actor_id=actor_id,
        since=_aware(since),
        until=_aware(until),
    )
    items, total = repo.list(page, sort, *where)
    return Page.build(items, total, page, AuditRead)


def _aware(t: dt.datetime | None) -> dt.datetime | None:
    if t is not None and t.tzinfo is None:
        return t.replace(tzinfo=dt.UTC)
    return t
