"""``/healthz`` (process alive), ``/readyz`` (database reachable, else 503 problem) and
``/metrics`` (Prometheus text). Unauthenticated, outside ``/api/v1``."""

from __future__ import annotations

import logging

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel
from sqlalchemy import text

from backend.core.db import database_of
from backend.core.errors import ServiceUnavailableError, problem_responses

router = APIRouter(tags=["health"])
log = logging.getLogger("pneumarm.health")


class Health(BaseModel):
    status: str


@router.get("/healthz", response_model=Health, summary="Liveness")
def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Health,
    summary="Readiness: the database answers",
    responses=problem_responses(503),
)
def readyz(request: Request) -> Health:
    try:
        with database_of(request).engine.connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:
        log.warning("readiness check failed: %s", type(exc).__name__)
        raise ServiceUnavailableError("the database is not reachable") from None
    return Health(status="ready")


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}},
)
def metrics(request: Request) -> Response:
    m = request.app.state.metrics
    return Response(m.render(), media_type=m.content_type)
