"""``/api/v1/exercises``: versioned exercises and ``POST /exercises/preview`` (feasibility)."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Query, Request, Response, status

from backend.core.deps import DbSession, require_scope
from backend.core.errors import problem_responses
from backend.core.pagination import Page, Pagination, sort_param
from backend.core.security import Principal
from backend.exercises import service
from backend.exercises.preview import PreviewRequest, PreviewResult, preview
from backend.exercises.schemas import (
    ControllerName,
    ExerciseCreate,
    ExerciseRead,
    ExerciseUpdate,
    ExerciseVersionRead,
    Mode,
)

router = APIRouter(
    prefix="/exercises", tags=["exercises"], responses=problem_responses(401, 403, 422)
)

Reader = Annotated[Principal, Depends(require_scope("read:exercises"))]
Writer = Annotated[Principal, Depends(require_scope("write:exercises"))]
ExerciseSort = sort_param(["name", "created_at", "updated_at"], default="name")
VersionNo = Annotated[int, Path(ge=1, le=1_000_000)]


@router.get("", response_model=Page[ExerciseRead], summary="List exercises (current versions)")
def list_exercises(
    db: DbSession,
    principal: Reader,
    page: Pagination,
    sort: ExerciseSort,
    q: Annotated[str | None, Query(max_length=100, description="Search in the name")] = None,
    mode: Mode | None = None,
    controller: ControllerName | None = None,
    include_archived: bool = False,
) -> Page[ExerciseRead]:
    rows, total = service.list_exercises(
        db,
        principal,
        page,
        sort,
        q=q,
        mode=mode,
        controller=controller,
        include_archived=include_archived,
    )
    return Page[ExerciseRead](
        items=[ExerciseRead.of(ex, v) for ex, v in rows],
        total=total,
        limit=page.limit,
        offset=page.offset,
    )


@router.post(
    "",
    response_model=ExerciseRead,
    status_code=status.HTTP_201_CREATED,
    summary="Create an exercise (version 1)",
)
def create_exercise(
    request: Request, db: DbSession, principal: Writer, body: ExerciseCreate
) -> ExerciseRead:
    return ExerciseRead.of(*service.create_exercise(db, principal, body, request))


@router.get(
    "/{exercise_id}",
    response_model=ExerciseRead,
    summary="Read an exercise (current version)",
    responses=problem_responses(404),
)
def get_exercise(db: DbSession, principal: Reader, exercise_id: uuid.UUID) -> ExerciseRead:
    return ExerciseRead.of(*service.get_exercise(db, principal, exercise_id))


@router.patch(
    "/{exercise_id}",
    response_model=ExerciseRead,
    summary="Update an exercise (a new version if the current one was used by a session)",
    responses=problem_responses(404),
)
def update_exercise(
    request: Request,
    db: DbSession,
    principal: Writer,
    exercise_id: uuid.UUID,
    body: ExerciseUpdate,
) -> ExerciseRead:
    return ExerciseRead.of(*service.update_exercise(db, principal, exercise_id, body, request))


@router.delete(
    "/{exercise_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    summary="Archive an exercise (its versions stay readable)",
    responses=problem_responses(404),
)
def archive_exercise(
    request: Request, db: DbSession, principal: Writer, exercise_id: uuid.UUID
) -> Response:
    service.archive_exercise(db, principal, exercise_id, request)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get(
    "/{exercise_id}/versions",
    response_model=Page[ExerciseVersionRead],
    summary="List the versions of an exercise (newest first)",
    responses=problem_responses(404),
)
def list_versions(
    db: DbSession, principal: Reader, exercise_id: uuid.UUID, page: Pagination
) -> Page[ExerciseVersionRead]:
    items, total = service.list_versions(db, principal, exercise_id, page)
    return Page[ExerciseVersionRead](
        items=[ExerciseVersionRead.of(v) for v in items],
        total=total,
        limit=page.limit,
        offset=page.offset,
    )


@router.get(
    "/{exercise_id}/versions/{version}",
    response_model=ExerciseVersionRead,
    summary="Read one version of an exercise",
    responses=problem_responses(404),
)
def get_version(
    db: DbSession, principal: Reader, exercise_id: uuid.UUID, version: VersionNo
) -> ExerciseVersionRead:
    return ExerciseVersionRead.of(service.get_version(db, principal, exercise_id, version))


@router.post(
    "/preview",
    response_model=PreviewResult,
    summary="Check an exercise against the robot (and a patient) and sample it for drawing",
    description=(
        "Plans the trajectory with the robot model and, given `patient_id`, the patient's range"
        " of motion, speed cap and arm weight. Returns every feasibility violation (kind,"
        " sample index, time, worst value, limit, plain-language message) and the path (mm)"
        " and joint angles (deg) at `max_points` evenly spaced times. Nothing is stored."
    ),
    responses=problem_responses(404),
)
def preview_exercise(
    request: Request, db: DbSession, principal: Reader, body: PreviewRequest
) -> PreviewResult:
    return preview(db, principal, body, request)
