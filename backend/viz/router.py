"""``/api/v1/robots/{robot_id}/viewer...``: the 3D view of a robot.

- ``GET .../viewer/`` (page) and ``WS .../viewer`` (bridge): :mod:`backend.viz.proxy`;
- ``GET .../viewer/state``: is the view running, how many viewers, the badge state;
- ``POST .../viewer/preview``: plan an exercise (the body of ``POST /exercises/preview``, plus
  ``autoplay``) and load it on the ghost arm;
- ``POST .../viewer/replay``: load a recorded session (``session_id``, ``speed`` 1 | 2 | 4);
- ``GET | POST .../viewer/playback``: the playback state / ``play``, ``pause``, ``toggle``,
  ``seek`` (``position_s``), ``speed`` (``speed``), ``close``;
- ``PUT .../viewer/patient``: draw a patient's arm and ROM (``null``: the session's patient).

Logged-in users of the robot's clinic only (cookie + CSRF on unsafe methods; API keys 403).
The router's lifespan pays the view's first-use costs once per process before the app serves
(:func:`backend.viz.server.prewarm`), starts the hub's own loop thread (with the idle reaper)
and stops every viser server at shutdown.
"""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any, Literal

from fastapi import APIRouter, FastAPI, Request
from pydantic import BaseModel, Field

from backend.core.deps import CurrentUser, DbSession
from backend.core.errors import ValidationProblem, problem_responses
from backend.core.schemas import InputSchema
from backend.exercises.preview import PreviewRequest
from backend.viz import proxy
from backend.viz.data import patient_arm, robot_ref
from backend.viz.playback import PlaybackError
from backend.viz.preview import run_preview
from backend.viz.replay import load_replay
from backend.viz.server import RobotViz, get_viz, prewarm

__all__ = ["router"]


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    hub = get_viz(app)
    if hub.s.prewarm:  # before the app serves: no robot link is connected yet
        await asyncio.to_thread(prewarm, hub.s)
    hub.start()  # the hub's own loop thread (not this loop, which serves the robot links)
    try:
        yield
    finally:
        await hub.close()


router = APIRouter(
    prefix="/robots",
    tags=["robot viewer"],
    responses=problem_responses(401, 403, 404, 422),
    lifespan=lifespan,
)
router.include_router(proxy.router)


class PlaybackRead(BaseModel):
    loaded: bool
    kind: Literal["preview", "replay"] | None = None
    title: str | None = None
    playing: bool = False
    position_s: float | None = None
    duration_s: float | None = None
    speed: float | None = None
    speeds: list[float] = Field(default_factory=list)


class PreviewLoadRead(PlaybackRead):
    feasible: bool
    violations: int = Field(description="Feasibility violations (see POST /exercises/preview)")


class ViewerState(BaseModel):
    robot_id: uuid.UUID
    running: bool = Field(description="Whether this robot's view server is up in this process")
    viewers: int
    state: str | None = Field(description="The badge: runtime state, 'offline' or 'unknown'")
    session_id: str | None
    playback: PlaybackRead


class ViewerPreviewRequest(PreviewRequest):
    autoplay: bool = False


class ReplayRequest(InputSchema):
    session_id: uuid.UUID
    speed: Literal[1, 2, 4] = 1
    autoplay: bool = True


class PlaybackControl(InputSchema):
    action: Literal["play", "pause", "toggle", "seek", "speed", "close"]
    position_s: float | None = Field(default=None, ge=0)
    speed: float | None = Field(default=None, gt=0)


class PatientChoice(InputSchema):
    patient_id: uuid.UUID | None


def _view(request: Request, db: Any, user: Any, robot_id: uuid.UUID) -> RobotViz:
    robot = robot_ref(db, user.clinic_id, robot_id)
    return get_viz(request.app).ensure_sync(robot)


def _playback(rv: RobotViz | None) -> PlaybackRead:
    return PlaybackRead.model_validate(rv.player.status() if rv else {"loaded": False})


@router.get("/{robot_id}/viewer/state", response_model=ViewerState, summary="The view's state")
def viewer_state(
    robot_id: uuid.UUID, request: Request, db: DbSession, user: CurrentUser
) -> ViewerState:
    robot_ref(db, user.clinic_id, robot_id)
    rv = get_viz(request.app).get(str(robot_id))
    return ViewerState(
        robot_id=robot_id,
        running=rv is not None,
        viewers=rv.viewers if rv else 0,
        state=rv.scene.state if rv else None,
        session_id=rv.feed.session_id if rv else None,
        playback=_playback(rv),
    )


@router.post(
    "/{robot_id}/viewer/preview",
    response_model=PreviewLoadRead,
    summary="Animate an exercise on the robot's view before dispatch",
)
def viewer_preview(
    robot_id: uuid.UUID,
    request: Request,
    db: DbSession,
    user: CurrentUser,
    body: ViewerPreviewRequest,
) -> PreviewLoadRead:
    rv = _view(request, db, user, robot_id)
    try:
        result, track = run_preview(db, user, body, request, rv.model)
    except PlaybackError as exc:
        raise ValidationProblem(str(exc), field="body.spec") from None
    if body.patient_id is not None:
        rv.set_patient(patient_arm(db, user.clinic_id, body.patient_id, rv.model))
    status = rv.player.load(track, autoplay=body.autoplay)
    return PreviewLoadRead(**status, feasible=result.feasible, violations=len(result.violations))


@router.post(
    "/{robot_id}/viewer/replay",
    response_model=PlaybackRead,
    summary="Replay a recorded session on the robot's view (1x, 2x, 4x)",
)
def viewer_replay(
    robot_id: uuid.UUID, request: Request, db: DbSession, user: CurrentUser, body: ReplayRequest
) -> PlaybackRead:
    rv = _view(request, db, user, robot_id)
    track = load_replay(db, user.clinic_id, body.session_id, rv.model)
    return PlaybackRead.model_validate(
        rv.player.load(track, autoplay=body.autoplay, speed=float(body.speed))
    )


@router.get("/{robot_id}/viewer/playback", response_model=PlaybackRead, summary="Playback state")
def viewer_playback(
    robot_id: uuid.UUID, request: Request, db: DbSession, user: CurrentUser
) -> PlaybackRead:
    robot_ref(db, user.clinic_id, robot_id)
    return _playback(get_viz(request.app).get(str(robot_id)))


@router.post(
    "/{robot_id}/viewer/playback",
    response_model=PlaybackRead,
    summary="Play, pause, scrub (seek), change speed or close the playback",
)
def viewer_playback_control(
    robot_id: uuid.UUID, request: Request, db: DbSession, user: CurrentUser, body: PlaybackControl
) -> PlaybackRead:
    rv = _view(request, db, user, robot_id)
    try:
        status = rv.player.control(body.action, position=body.position_s, speed=body.speed)
    except PlaybackError as exc:
        raise ValidationProblem(str(exc), field="body") from None
    return PlaybackRead.model_validate(status)


@router.put(
    "/{robot_id}/viewer/patient",
    status_code=204,
    summary="Draw a patient's arm and range of motion (null: the running session's patient)",
)
def viewer_patient(
    robot_id: uuid.UUID, request: Request, db: DbSession, user: CurrentUser, body: PatientChoice
) -> None:
    rv = _view(request, db, user, robot_id)
    arm = (
        None
        if body.patient_id is None
        else patient_arm(db, user.clinic_id, body.patient_id, rv.model)
    )
    rv.set_patient(arm)
