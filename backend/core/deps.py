"""Typed dependencies for routers (principle 3).

- :data:`DbSession` — the request's session (re-exported from :mod:`backend.core.db`).
- :data:`CurrentPrincipal` — a user (session cookie) or an API key (``Authorization: Bearer
  pk_...``); 401 otherwise. Cookie-authenticated unsafe requests must carry the CSRF header.
- :data:`CurrentUser` — a logged-in user (API keys get 403).
- :data:`AdminUser` — a logged-in admin (403 for therapists and API keys).
- :func:`require_scope` — ``Annotated[Principal, Depends(require_scope("read:patients"))]``:
  users pass, API keys need the scope (403 otherwise).
- :data:`AppSettings` — the app's :class:`Settings`.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Annotated

from fastapi import Depends, Request
from starlette.concurrency import run_in_threadpool

from backend.core.db import DbSession
from backend.core.errors import PermissionDeniedError
from backend.core.security import SCOPES, Principal
from backend.core.settings import Settings


async def get_settings_dep(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


AppSettings = Annotated[Settings, Depends(get_settings_dep)]


def get_principal(request: Request, db: DbSession) -> Principal:
    """The caller (blocking: may query the database; for code already in a worker thread)."""
    from backend.auth.service import authenticate_request, cached_principal

    principal = cached_principal(request, db) or authenticate_request(request, db)
    request.state.principal = principal
    return principal


async def current_principal(request: Request, db: DbSession) -> Principal:
    """The dependency behind :data:`CurrentPrincipal`: a cached principal in the event loop
    (no I/O, no thread hop), else the database lookup in a worker thread (see
    :mod:`backend.auth.cache` for how the cache is invalidated)."""
    from backend.auth.service import authenticate_request, cached_principal

    principal = cached_principal(request, db)
    if principal is None:
        principal = await run_in_threadpool(authenticate_request, request, db)
    request.state.principal = principal
    return principal


CurrentPrincipal = Annotated[Principal, Depends(current_principal)]


async def get_current_user(principal: CurrentPrincipal) -> Principal:
    if principal.kind != "user":
        raise PermissionDeniedError("this endpoint is for logged-in users, not API keys")
    return principal


CurrentUser = Annotated[Principal, Depends(get_current_user)]


async def get_admin_user(principal: CurrentUser) -> Principal:
    if not principal.is_admin:
        raise PermissionDeniedError("this endpoint needs the admin role")
    return principal


AdminUser = Annotated[Principal, Depends(get_admin_user)]


def require_scope(scope: str) -> Callable[[Principal], Awaitable[Principal]]:
    """A dependency passing users and API keys holding ``scope`` (a key of
    :data:`backend.core.security.SCOPES`; unknown scopes fail at import time)."""
    if scope not in SCOPES:
        raise ValueError(f"unknown scope {scope!r}; known: {sorted(SCOPES)}")

    async def _check(principal: CurrentPrincipal) -> Principal:  # no I/O: no thread hop
        if not principal.has_scope(scope):
            raise PermissionDeniedError(f"the API key lacks the scope {scope!r}")
        return principal

    _check.__name__ = f"require_{scope.replace(':', '_')}"
    return _check


__all__ = [
    "AdminUser",
    "AppSettings",
    "CurrentPrincipal",
    "CurrentUser",
    "DbSession",
    "require_scope",
]
