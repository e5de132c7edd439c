"""Robot link endpoints.

- ``WS /api/v1/robots/link``: the controllers' WebSocket (see :mod:`backend.link.connection`).
- ``POST /api/v1/robots/{robot_id}/estop`` / ``rearm``: robot-level commands (estop is never
  refused; ``delivered`` says whether the robot acknowledged it).
- ``GET /api/v1/robots/{robot_id}/link``: is a controller connected (on any server process)?
- ``POST /api/v1/sessions/{session_id}/arm``: load the session's job and arm the robot, or
  re-arm it after a stop.

The session transitions themselves (start/pause/resume/stop/estop) stay at
``POST /api/v1/sessions/{id}/<action>`` and reach the robot through
:func:`backend.link.dispatch.transition`.
"""

from __future__ import annotations

import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, Request, WebSocket

from backend.core.deps import DbSession, require_scope
from backend.core.errors import problem_responses
from backend.core.security import Principal
from backend.link import dispatch
from backend.link.connection import serve_robot
from backend.link.hub import get_link
from backend.link.schemas import RobotCommandRead, RobotLinkRead


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the live bus with the server (Redis connects here) and close every link at exit."""
    link = get_link(app)
    await link.bus.start()
    try:
        yield
    finally:
        await link.close()


router = APIRouter(
    prefix="/robots",
    tags=["robot link"],
    responses=problem_responses(401, 403, 404, 409),
    lifespan=lifespan,
)
sessions_router = APIRouter(
    prefix="/sessions", tags=["sessions"], responses=problem_responses(401, 403, 404, 409)
)
Commander = Annotated[Principal, Depends(require_scope("write:sessions"))]
Reader = Annotated[Principal, Depends(require_scope("read:robots"))]


@router.websocket("/link")
async def robot_link(websocket: WebSocket) -> None:
    """A robot controller's link (binary msgpack frames of ``controller.protocol``)."""
    await serve_robot(get_link(websocket.app), websocket)


def _read(out: dict[str, Any]) -> RobotCommandRead:
    return RobotCommandRead.model_validate(out)


@router.post(
    "/{robot_id}/estop",
    response_model=RobotCommandRead,
    summary="Emergency-stop a robot (never refused; `delivered` says if the robot confirmed)",
    description="Users (cookie + CSRF) and API keys with `write:sessions`. No database write"
    " lock is held while the command travels (see `backend.link.dispatch.robot_estop_fast`).",
    responses=problem_responses(401, 403, 404),
)
def estop_robot(robot_id: uuid.UUID, request: Request) -> RobotCommandRead:
    # a worker thread: the same on the event loop measured worse (docs/benchmarks.md, estop)
    return _read(dispatch.robot_estop_fast(request, robot_id))


@router.post(
    "/{robot_id}/rearm",
    response_model=RobotCommandRead,
    summary="Re-arm a robot after a protective stop or an e-stop (409 if offline)",
)
def rearm_robot(
    robot_id: uuid.UUID, request: Request, db: DbSession, principal: Commander
) -> RobotCommandRead:
    return _read(dispatch.robot_command(request, db, principal, robot_id, "rearm"))


@router.get("/{robot_id}/link", response_model=RobotLinkRead, summary="Robot link status")
def robot_link_status(
    robot_id: uuid.UUID, request: Request, db: DbSession, principal: Reader
) -> RobotLinkRead:
    return RobotLinkRead.model_validate(dispatch.robot_status(request, db, principal, robot_id))


@sessions_router.post(
    "/{session_id}/arm",
    response_model=RobotCommandRead,
    summary="Load the session's exercise on its robot and arm it (or re-arm after a stop)",
)
def arm_session(
    session_id: uuid.UUID, request: Request, db: DbSession, principal: Commander
) -> RobotCommandRead:
    return _read(dispatch.arm_session(request, db, principal, session_id))
