"""``/api/v1/auth``: browser login, logout and who-am-I."""

from __future__ import annotations

from typing import Annotated
from urllib.parse import urlsplit

from argon2 import PasswordHasher
from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from backend.audit.service import client_ip
from backend.auth import service
from backend.auth.schemas import LoginRead, LoginRequest, MeRead
from backend.core.db import ADMISSION_TIMEOUT_S, Database, database_of
from backend.core.deps import AppSettings, CurrentPrincipal, DbSession
from backend.core.errors import (
    PermissionDeniedError,
    RateLimitedError,
    ServiceUnavailableError,
    problem_response,
    problem_responses,
)
from backend.core.gate import Gate, GateTimeout
from backend.core.security import CSRF_COOKIE, SESSION_COOKIE, Principal
from backend.core.settings import Settings
from backend.models import Clinic, User

router = APIRouter(prefix="/auth", tags=["auth"])


def _check_origin(request: Request, settings: Settings) -> None:
    """Login CSRF: a browser's cross-site POST carries a foreign Origin; refuse it."""
    origin = request.headers.get("origin")
    if not origin or (origin == "null" and settings.is_dev):
        return
    host = request.headers.get("host", "")
    allowed = set(settings.allowed_origins)
    if urlsplit(origin).netloc != host and origin not in allowed:
        raise PermissionDeniedError(f"cross-origin login from {origin!r} refused")


def _set_cookies(response: Response, settings: Settings, token: str, csrf: str) -> None:
    max_age = int(settings.session_ttl_hours * 3600)
    common = {
        "max_age": max_age,
        "secure": settings.secure_cookies,
        "samesite": settings.session_cookie_samesite,
        "path": "/",
    }
    response.set_cookie(SESSION_COOKIE, token, httponly=True, **common)  # type: ignore[arg-type]
    response.set_cookie(CSRF_COOKIE, csrf, httponly=False, **common)  # type: ignore[arg-type]


def me_of(db: DbSession, principal: Principal) -> MeRead:
    clinic = db.get(Clinic, principal.clinic_id)
    me = MeRead(
        kind=principal.kind,
        id=principal.id,
        clinic_id=principal.clinic_id,
        clinic_name=clinic.name if clinic else "",
        label=principal.label,
        role=principal.role,
        scopes=sorted(principal.scopes),
    )
    if principal.kind == "user":
        user = db.get(User, principal.id)
        if user is not None:
            me.email, me.full_name = user.email, user.full_name
    return me


async def checked_credentials(
    body: LoginRequest, request: Request, settings: AppSettings
) -> service.CredentialCheck | service.LoginRefused:
    """The login's first phase, before its write transaction (a dependency declared before
    ``DbSession``, so it runs first): origin and per-address limits, then the password check
    (:func:`service.check_credentials`) in a worker thread with no write turn held. Hashing
    holds a permit of the app's hashing gate, so a burst of logins (a clinic starting its
    day, a brute-force attempt) queues there without a worker thread and keeps a core for
    everything else. Before, each login held the SQLite write turn through its argon2
    verification (100+ ms), stalling every write of the server: audit entries of reads, the
    robots' telemetry."""
    _check_origin(request, settings)
    limiter = request.app.state.login_limiter
    wait = limiter.hit(client_ip(request) or "?")
    if wait is not None:
        raise RateLimitedError(
            "too many login requests from this address", headers={"Retry-After": str(int(wait) + 1)}
        )
    gate: Gate = request.app.state.hash_gate
    try:
        await gate.acquire(ADMISSION_TIMEOUT_S)
    except GateTimeout:
        raise ServiceUnavailableError("too many logins at once; retry shortly") from None
    try:
        return await run_in_threadpool(
            _check, database_of(request), settings, request.app.state.hasher, body
        )
    finally:
        gate.release()


def _check(
    database: Database, settings: Settings, hasher: PasswordHasher, body: LoginRequest
) -> service.CredentialCheck | service.LoginRefused:
    with database.reader() as s:
        return service.check_credentials(s, settings, hasher, body.email, body.password)


CheckedCredentials = Annotated[
    service.CredentialCheck | service.LoginRefused, Depends(checked_credentials)
]


@router.post(
    "/login",
    response_model=LoginRead,
    summary="Log in (sets the session and CSRF cookies)",
    responses=problem_responses(401, 403, 422, 429),
)
def login(
    check: CheckedCredentials,  # before db: the password check holds no write turn
    request: Request,
    response: Response,
    db: DbSession,
    settings: AppSettings,
) -> LoginRead | JSONResponse:
    if isinstance(check, service.LoginRefused):  # locked out: nothing to record
        return problem_response(check.error, request)
    result = service.login(db, request, settings, request.app.state.secret_key, check)
    if isinstance(result, service.LoginRefused):
        return problem_response(result.error, request)  # returned, so the attempt is committed
    _set_cookies(response, settings, result.token, result.csrf)
    principal = Principal(
        kind="user",
        id=result.user.id,
        clinic_id=result.user.clinic_id,
        label=result.user.email,
        role=service._role(result.user.role),
    )
    return LoginRead(me=me_of(db, principal), csrf_token=result.csrf, expires_at=result.expires_at)


@router.post(
    "/logout",
    status_code=204,
    summary="Log out (ends the session)",
    responses=problem_responses(401, 403),
)
def logout(
    request: Request, db: DbSession, principal: CurrentPrincipal, settings: AppSettings
) -> Response:
    service.logout(db, request, principal)
    response = Response(status_code=204)
    for name in (SESSION_COOKIE, CSRF_COOKIE):
        response.delete_cookie(
            name,
            path="/",
            secure=settings.secure_cookies,
            samesite=settings.session_cookie_samesite,
        )
    return response


@router.get("/me", response_model=MeRead, summary="Who am I", responses=problem_responses(401))
def me(db: DbSession, principal: CurrentPrincipal) -> MeRead:
    return me_of(db, principal)
