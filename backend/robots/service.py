"""Robot registration and controller tokens. No commits here."""

from __future__ import annotations

import uuid

from fastapi import Request
from sqlalchemy.orm import Session

from backend import audit
from backend.auth.service import authenticate_robot_token, new_robot_token
from backend.core.errors import ConflictError
from backend.core.security import Principal
from backend.models import Robot
from backend.robots.repository import RobotRepository
from backend.robots.schemas import RobotCreate, RobotRead, RobotUpdate

__all__ = ["authenticate_robot_token", "create_robot", "read", "rotate_token", "update_robot"]


def read(robot: Robot) -> RobotRead:
    out = RobotRead.model_validate(robot)
    out.has_token = robot.token_hash is not None
    return out


def create_robot(
    db: Session,
    clinic_id: uuid.UUID,
    data: RobotCreate,
    *,
    actor: Principal | None = None,
    request: Request | None = None,
) -> tuple[Robot, str]:
    """Register a robot in ``clinic_id``; returns it and its controller token (shown once)."""
    repo = RobotRepository(db, clinic_id)
    if repo.serial_taken(data.serial):
        raise ConflictError(f"robot serial {data.serial!r} exists already", field="body.serial")
    robot = Robot(serial=data.serial, name=data.name, config_version=data.config_version)
    robot.id = uuid.uuid4()
    token = new_robot_token(robot)
    repo.add(robot)
    audit.record(db, actor, "robot.create", "robot", robot.id, request, clinic_id=clinic_id)
    audit.record(db, actor, "robot.token_create", "robot", robot.id, request, clinic_id=clinic_id)
    return robot, token


def rotate_token(
    db: Session, actor: Principal, robot_id: uuid.UUID, request: Request | None
) -> tuple[Robot, str]:
    robot = RobotRepository(db, actor.clinic_id).get_or_404(robot_id)
    token = new_robot_token(robot)
    db.flush()
    audit.record(db, actor, "robot.token_create", "robot", robot.id, request)
    return robot, token


def update_robot(
    db: Session, actor: Principal, robot_id: uuid.UUID, data: RobotUpdate, request: Request | None
) -> Robot:
    robot = RobotRepository(db, actor.clinic_id).get_or_404(robot_id)
    changes = data.model_dump(exclude_unset=True, exclude_none=True)
    for key, value in changes.items():
        setattr(robot, key, value)
    db.flush()
    audit.record(db, actor, "robot.update", "robot", robot.id, request, {"fields": sorted(changes)})
    return robot
