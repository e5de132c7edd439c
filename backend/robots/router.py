"""``/api/v1/robots``: the clinic's robots (read: users and keys with read:robots; changes:
admins)."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, Depends, Request

from backend.core.deps import AdminUser, DbSession, require_scope
from backend.core.errors import problem_responses
from backend.core.pagination import Page, Pagination, sort_param
from backend.core.security import Principal
from backend.robots import service
from backend.robots.repository import RobotRepository
from backend.robots.schemas import RobotCreate, RobotCreated, RobotRead, RobotUpdate

router = APIRouter(
    prefix="/robots", tags=["robots"], responses=problem_responses(401, 403, 404, 409, 422)
)
RobotSort = sort_param(["serial", "name", "created_at"], default="serial")
RobotReader = Annotated[Principal, Depends(require_scope("read:robots"))]


@router.get("", response_model=Page[RobotRead], summary="List the clinic's robots")
def list_robots(
    db: DbSession, principal: RobotReader, page: Pagination, sort: RobotSort
) -> Page[RobotRead]:
    items, total = RobotRepository(db, principal.clinic_id).list(page, sort)
    return Page[RobotRead](
        items=[service.read(r) for r in items], total=total, limit=page.limit, offset=page.offset
    )


@router.post("", response_model=RobotCreated, status_code=201, summary="Register a robot (admin)")
def create_robot(
    body: RobotCreate, request: Request, db: DbSession, admin: AdminUser
) -> RobotCreated:
    robot, token = service.create_robot(db, admin.clinic_id, body, actor=admin, request=request)
    return RobotCreated(**service.read(robot).model_dump(), token=token)


@router.get("/{robot_id}", response_model=RobotRead, summary="Get a robot")
def get_robot(robot_id: uuid.UUID, db: DbSession, principal: RobotReader) -> RobotRead:
    return service.read(RobotRepository(db, principal.clinic_id).get_or_404(robot_id))


@router.patch("/{robot_id}", response_model=RobotRead, summary="Change a robot (admin)")
def update_robot(
    robot_id: uuid.UUID, body: RobotUpdate, request: Request, db: DbSession, admin: AdminUser
) -> RobotRead:
    return service.read(service.update_robot(db, admin, robot_id, body, request))


@router.post(
    "/{robot_id}/token",
    response_model=RobotCreated,
    summary="Issue a new controller token (admin; the old one stops working)",
)
def rotate_token(
    robot_id: uuid.UUID, request: Request, db: DbSession, admin: AdminUser
) -> RobotCreated:
    robot, token = service.rotate_token(db, admin, robot_id, request)
    return RobotCreated(**service.read(robot).model_dump(), token=token)
