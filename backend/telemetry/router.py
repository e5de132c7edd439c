"""Telemetry endpoints: ``POST /sessions/{id}/telemetry`` (ingest, robot token or admin),
``GET /sessions/{id}/telemetry`` (time window, LTTB-downsampled), ``GET
/sessions/{id}/telemetry/stats`` and ``GET /telemetry/channels``.

The live robot link (issue 5) calls :func:`backend.telemetry.service.store_batch` directly."""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Annotated

from fastapi import APIRouter, Depends, FastAPI, Query, Request

from backend.audit import record
from backend.core.deps import DbSession, get_principal, require_scope
from backend.core.errors import (
    NotFoundError,
    PermissionDeniedError,
    ValidationProblem,
    problem_responses,
)
from backend.core.middleware import body_limit
from backend.core.security import Principal
from backend.sessions.repository import SessionRepository
from backend.sessions.service import Actor
from backend.telemetry import service
from backend.telemetry.channels import DATA_CHANNELS, DEFAULT_PLOT_CHANNELS
from backend.telemetry.codec import CodecError
from backend.telemetry.schemas import (
    ChannelRead,
    IngestRead,
    TelemetryBatchIn,
    TelemetryStatsRead,
    WindowRead,
    channel_list,
)


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    # numba kernels: compiled (or loaded from numba's cache) before the app serves. Compiling
    # holds the interpreter lock for up to seconds: done after start-up it stalled the loop that
    # serves the robot links (seen by bench viz); a first query must not pay for it either.
    await asyncio.to_thread(service.warm_up)
    yield


router = APIRouter(
    tags=["telemetry"], responses=problem_responses(401, 403, 422), lifespan=_lifespan
)

Reader = Annotated[Principal, Depends(require_scope("read:sessions"))]
MAX_BODY = 4 * 1024 * 1024


def telemetry_writer(request: Request, db: DbSession) -> Actor:
    """A robot (``Authorization: Bearer rt_...``) or an admin user."""
    from backend.auth.service import ROBOT_TOKEN_PREFIX, authenticate_robot_token

    auth = request.headers.get("authorization", "")
    scheme, _, credential = auth.partition(" ")
    credential = credential.strip()
    if scheme.lower() == "bearer" and credential.startswith(ROBOT_TOKEN_PREFIX):
        robot = authenticate_robot_token(db, credential)
        return Actor("robot", robot.id, robot.clinic_id, f"robot:{robot.serial}"[:320])
    principal = get_principal(request, db)
    if not principal.is_admin:
        raise PermissionDeniedError("telemetry is written by robots (robot token) or admins")
    return Actor.of(principal)


Writer = Annotated[Actor, Depends(telemetry_writer)]


@router.get(
    "/telemetry/channels",
    response_model=list[ChannelRead],
    summary="The telemetry channels: names, SI units and storage resolution",
)
def channels(principal: Reader) -> list[ChannelRead]:
    return channel_list()


@router.post(
    "/sessions/{session_id}/telemetry",
    response_model=IngestRead,
    summary="Store a batch of telemetry (idempotent by seq; robot token or admin)",
    responses=problem_responses(404, 409, 413),
    openapi_extra=body_limit(MAX_BODY),
)
def ingest(
    request: Request, db: DbSession, actor: Writer, session_id: uuid.UUID, body: TelemetryBatchIn
) -> IngestRead:
    if actor.kind == "robot":
        s = SessionRepository(db, actor.clinic_id).get_or_404(session_id)
        if s.robot_id != actor.id:
            raise NotFoundError(f"session {session_id} not found")
    try:
        res = service.store_batch(db, session_id, body.to_block(), clinic_id=actor.clinic_id)
    except CodecError as exc:
        raise ValidationProblem(str(exc), field=f"body.channels.{exc.field}") from None
    if actor.principal is not None:
        record(db, actor.principal, "session.telemetry.write", "session", session_id, request,
               {"stored": res.stored})  # fmt: skip
    else:
        record(
            db, None, "session.telemetry.write", "session", session_id, request,
            {"stored": res.stored}, clinic_id=actor.clinic_id, actor_type="robot",
            actor_id=str(actor.id), actor_label=actor.label,
        )  # fmt: skip
    return IngestRead(
        received=res.received,
        stored=res.stored,
        duplicates=res.duplicates,
        chunks_created=res.chunks_created,
        chunks_extended=res.chunks_extended,
        through_seq=res.through_seq,
        max_seq=res.max_seq,
    )


ChannelsQuery = Annotated[
    str | None,
    Query(
        max_length=1000,
        pattern=r"^[a-z0-9_]+(,[a-z0-9_]+)*$",
        description="Comma-separated channel names (default: "
        + ",".join(DEFAULT_PLOT_CHANNELS)
        + "); see GET /telemetry/channels",
    ),
]
Seconds = Annotated[
    float | None, Query(ge=-1.0, le=1e6, allow_inf_nan=False, description="s since start")
]


@router.get(
    "/sessions/{session_id}/telemetry",
    response_model=WindowRead,
    summary="Telemetry in a time window, downsampled per channel (LTTB) to max_points",
    responses=problem_responses(404),
)
def query(
    request: Request,
    db: DbSession,
    principal: Reader,
    session_id: uuid.UUID,
    t_from: Seconds = None,
    t_to: Seconds = None,
    channels: ChannelsQuery = None,
    max_points: Annotated[int, Query(ge=3, le=20_000)] = 1000,
) -> WindowRead:
    names = channels.split(",") if channels else list(DEFAULT_PLOT_CHANNELS)
    unknown = [n for n in names if n not in DATA_CHANNELS]
    if unknown:
        raise ValidationProblem(f"unknown channel(s): {', '.join(unknown)}", field="query.channels")
    if t_from is not None and t_to is not None and t_to < t_from:
        raise ValidationProblem("t_to is before t_from", field="query.t_to")
    SessionRepository(db, principal.clinic_id).get_or_404(session_id)
    names = list(dict.fromkeys(names))
    w = service.query_window(
        db, principal.clinic_id, session_id, channels=names, t_from=t_from, t_to=t_to,
        max_points=max_points,
    )  # fmt: skip
    record(db, principal, "session.telemetry.read", "session", session_id, request,
           {"channels": names, "samples": w.samples})  # fmt: skip
    return WindowRead.model_validate(w, from_attributes=True)


@router.get(
    "/sessions/{session_id}/telemetry/stats",
    response_model=TelemetryStatsRead,
    summary="How much telemetry a session has (chunks, samples, time span, stored bytes)",
    responses=problem_responses(404),
)
def stats(
    request: Request, db: DbSession, principal: Reader, session_id: uuid.UUID
) -> TelemetryStatsRead:
    SessionRepository(db, principal.clinic_id).get_or_404(session_id)
    record(db, principal, "session.telemetry.stats", "session", session_id, request)
    from backend.telemetry.repository import ChunkRepository

    chunks, samples, t0, t1, size = ChunkRepository(db, principal.clinic_id).stats(session_id)
    return TelemetryStatsRead(
        chunks=chunks,
        samples=samples,
        t_first=t0,
        t_last=t1,
        stored_bytes=size,
        bytes_per_sample=size / samples if samples else None,
    )
