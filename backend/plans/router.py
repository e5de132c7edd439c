"""``/api/v1/plans``: therapy plans (prescriptions over weeks)."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request, Response, status

from backend.core.deps import DbSession, require_scope
from backend.core.errors import problem_responses
from backend.core.pagination import Page, Pagination, sort_param
from backend.core.security import Principal
from backend.plans import service
from backend.plans.schemas import PlanCreate, PlanRead, PlanStatus, PlanUpdate

router = APIRouter(prefix="/plans", tags=["plans"], responses=problem_responses(401, 403, 422))

Reader = Annotated[Principal, Depends(require_scope("read:plans"))]
Writer = Annotated[Principal, Depends(require_scope("write:plans"))]
PlanSort = sort_param(["start_date", "end_date", "name", "created_at"], default="-start_date")


@router.get("", response_model=Page[PlanRead], summary="List therapy plans")
def list_plans(
    request: Request,
    db: DbSession,
    principal: Reader,
    page: Pagination,
    sort: PlanSort,
    patient_id: uuid.UUID | None = None,
    status: PlanStatus | None = None,
    active_on: Annotated[
        dt.date | None, Query(description="Only plans whose date range contains this day")
    ] = None,
) -> Page[PlanRead]:
    rows, total = service.list_plans(
        db,
        principal,
        page,
        sort,
        request,
        patient_id=patient_id,
        status=status,
        active_on=active_on,
    )
    return Page[PlanRead](
        items=[PlanRead.of(p, items) for p, items in rows],
        total=total,
        limit=page.limit,
        offset=page.offset,
    )


@router.post(
    "",
    response_model=PlanRead,
    status_code=status.HTTP_201_CREATED,
    summary="Create a therapy plan",
)
def create_plan(request: Request, db: DbSession, principal: Writer, body: PlanCreate) -> PlanRead:
    return PlanRead.of(*service.create_plan(db, principal, body, request))


@router.get(
    "/{plan_id}",
    response_model=PlanRead,
    summary="Read a therapy plan",
    responses=problem_responses(404),
)
def get_plan(request: Request, db: DbSession, principal: Reader, plan_id: uuid.UUID) -> PlanRead:
    return PlanRead.of(*service.get_plan(db, principal, plan_id, request))


@router.patch(
    "/{plan_id}",
    response_model=PlanRead,
    summary="Update a therapy plan (items, when sent, replace the prescription)",
    responses=problem_responses(404),
)
def update_plan(
    request: Request, db: DbSession, principal: Writer, plan_id: uuid.UUID, body: PlanUpdate
) -> PlanRead:
    return PlanRead.of(*service.update_plan(db, principal, plan_id, body, request))


@router.delete(
    "/{plan_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    summary="Delete a therapy plan (its sessions are kept)",
    responses=problem_responses(404),
)
def delete_plan(request: Request, db: DbSession, principal: Writer, plan_id: uuid.UUID) -> Response:
    service.delete_plan(db, principal, plan_id, request)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
