"""``/api/v1/assessments``: FMA-UE, Modified Ashworth, pain and robot-measured ROM; the ROM
reaches the patient only through ``POST /assessments/{id}/apply-rom`` (a user's confirmation)."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Query, Request, Response, status

from backend.assessments import service
from backend.assessments.schemas import (
    ApplyRomIn,
    AssessmentCreate,
    AssessmentRead,
    AssessmentUpdate,
)
from backend.core.deps import CurrentUser, DbSession, require_scope
from backend.core.errors import problem_responses
from backend.core.pagination import Page, Pagination, sort_param
from backend.core.security import Principal
from backend.patients.schemas import PatientRead

router = APIRouter(
    prefix="/assessments", tags=["assessments"], responses=problem_responses(401, 403, 422)
)

Reader = Annotated[Principal, Depends(require_scope("read:assessments"))]
Writer = Annotated[Principal, Depends(require_scope("write:assessments"))]
AssessmentSort = sort_param(["assessed_at", "created_at", "fma_ue"], default="-assessed_at")


def _utc(t: dt.datetime | None) -> dt.datetime | None:
    return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t


@router.get("", response_model=Page[AssessmentRead], summary="List assessments")
def list_assessments(
    request: Request,
    db: DbSession,
    principal: Reader,
    page: Pagination,
    sort: AssessmentSort,
    patient_id: uuid.UUID | None = None,
    session_id: uuid.UUID | None = None,
    date_from: Annotated[dt.datetime | None, Query(description="assessed_at >= this")] = None,
    date_to: Annotated[dt.datetime | None, Query(description="assessed_at < this")] = None,
    has: Annotated[
        Literal["fma_ue", "ashworth", "pain", "rom"] | None,
        Query(description="Only assessments recording this instrument"),
    ] = None,
) -> Page[AssessmentRead]:
    items, total = service.list_assessments(
        db, principal, page, sort, request, patient_id=patient_id, session_id=session_id,
        date_from=_utc(date_from), date_to=_utc(date_to), has=has,
    )  # fmt: skip
    return Page[AssessmentRead](
        items=[AssessmentRead.of(a) for a in items],
        total=total,
        limit=page.limit,
        offset=page.offset,
    )


@router.post(
    "",
    response_model=AssessmentRead,
    status_code=status.HTTP_201_CREATED,
    summary="Record an assessment",
)
def create_assessment(
    request: Request, db: DbSession, principal: Writer, body: AssessmentCreate
) -> AssessmentRead:
    return AssessmentRead.of(service.create_assessment(db, principal, body, request))


@router.get(
    "/{assessment_id}",
    response_model=AssessmentRead,
    summary="Read an assessment",
    responses=problem_responses(404),
)
def get_assessment(
    request: Request, db: DbSession, principal: Reader, assessment_id: uuid.UUID
) -> AssessmentRead:
    return AssessmentRead.of(service.get_assessment(db, principal, assessment_id, request))


@router.patch(
    "/{assessment_id}",
    response_model=AssessmentRead,
    summary="Update an assessment (null clears an instrument)",
    responses=problem_responses(404, 409),
)
def update_assessment(
    request: Request,
    db: DbSession,
    principal: Writer,
    assessment_id: uuid.UUID,
    body: AssessmentUpdate,
) -> AssessmentRead:
    a = service.update_assessment(db, principal, assessment_id, body, request)
    return AssessmentRead.of(a)


@router.delete(
    "/{assessment_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    summary="Delete an assessment",
    responses=problem_responses(404),
)
def delete_assessment(
    request: Request, db: DbSession, principal: Writer, assessment_id: uuid.UUID
) -> Response:
    service.delete_assessment(db, principal, assessment_id, request)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post(
    "/{assessment_id}/apply-rom",
    response_model=PatientRead,
    summary="Confirm: make the measured ROM the patient's ROM (logged-in users only)",
    responses=problem_responses(404, 409),
)
def apply_rom(
    request: Request,
    db: DbSession,
    user: CurrentUser,
    assessment_id: uuid.UUID,
    body: ApplyRomIn,
) -> PatientRead:
    _, patient = service.apply_rom(db, user, assessment_id, request)
    return PatientRead.model_validate(patient)
