"""Audit entries for refused API requests (issue 9, "each must fail safely with an audit entry").

:class:`SecurityAuditMiddleware` is the app's outermost ASGI layer. It watches the status of
every ``/api/`` response and, for a refusal, writes one ``security.denied`` audit entry through
:func:`backend.audit.service.record` after the response has been sent:

- ``400`` malformed request (invalid JSON, ...), ``401`` no or bad credentials, ``403`` role,
  scope or CSRF, ``404`` an object that is not the caller's (or does not exist) or an unknown
  API path, ``413`` body over the limit, ``429`` login lockout or rate limit.
- 422 (ordinary validation feedback for the console's forms) is not a refusal and is not
  audited; neither is anything outside ``/api/`` (the SPA, the health probes).

The entry holds who (the principal when the credentials were valid; otherwise ``anonymous``
with the kind of credential presented, never the credential), the clinic when known, the
method, the route template, the request path (no query string, id segments masked as ``{id}``
so that another clinic's ids never land in the caller's audit log, at most 200 characters), the
status and the problem type's slug, plus the remote address, user agent and request id that
:func:`~backend.audit.service.record` adds. Never a body, a query string or patient data.

Flooding: entries are aggregated per (principal or remote address, method, route, status) over
:data:`WINDOW_S` seconds: the first refusal of a window is written at once; the next one after
the window carries ``suppressed``: how many identical refusals were not written in between.
The table of windows is bounded (:data:`MAX_KEYS`; when full it is cleared, so at worst an
entry too many is written). Writing costs one short write transaction per written entry, on a
worker thread; a failing write is logged and never changes the response.
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from typing import Any

import anyio.to_thread
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.core.db import Database, independent_session

log = logging.getLogger("pneumarm.security")

_ID_SEGMENT = re.compile(
    r"(?i)^(?:[0-9a-f]{8}-?[0-9a-f]{4}-?[0-9a-f]{4}-?[0-9a-f]{4}-?[0-9a-f]{12}|[0-9a-f]{16,})$")


def _mask_ids(path: str) -> str:
    """The path with every id-like segment (UUIDs, long hex) replaced by ``{id}``: a refused
    request for another clinic's object must not write that clinic's ids into the caller's
    clinic's audit log (the route template says what was asked for)."""
    return "/".join("{id}" if _ID_SEGMENT.match(s) else s for s in path.split("/"))

ACTION = "security.denied"
AUDITED = frozenset({400, 401, 403, 404, 413, 429})
WINDOW_S = 60.0
MAX_KEYS = 10_000
_BODY_PEEK = 2048
_TYPE_PREFIX = "urn:pneumarm:problem:"


class DenialThrottle:
    """Which refusals to write: the first per key and window, then one carrying the count."""

    def __init__(self, window_s: float = WINDOW_S, max_keys: int = MAX_KEYS) -> None:
        self.window_s = window_s
        self.max_keys = max_keys
        self._lock = threading.Lock()
        self._seen: dict[tuple[str, ...], tuple[float, int]] = {}

    def admit(self, key: tuple[str, ...], now: float | None = None) -> int | None:
        """None to skip this refusal, else the number suppressed since the last written one."""
        now = time.monotonic() if now is None else now
        with self._lock:
            last = self._seen.get(key)
            if last is not None and now - last[0] < self.window_s:
                self._seen[key] = (last[0], last[1] + 1)
                return None
            if last is None and len(self._seen) >= self.max_keys:
                self._seen.clear()
            self._seen[key] = (now, 0)
            return last[1] if last is not None else 0


def _credential(scope: Scope) -> str:
    headers = dict(scope.get("headers") or [])
    auth = headers.get(b"authorization", b"")
    if auth:
        return "api-key" if auth[7:10] == b"pk_" else "bearer-other"
    cookie = headers.get(b"cookie", b"")
    return "session-cookie" if b"pneumarm_session=" in cookie else "none"


def route_of(scope: Scope) -> str:
    """The matched route's full template (``/api/v1/robots/{robot_id}/viewer/``; the routers'
    prefixes are literal leading segments of the path), ``<unmatched>`` when none matched."""
    route = scope.get("route")
    fmt = getattr(route, "path_format", None) or getattr(route, "path", None)
    if not isinstance(fmt, str) or not fmt:
        return "<unmatched>"
    if ":path}" in fmt:
        return fmt
    segments = str(scope.get("path", "")).rstrip("/").split("/")
    extra = len(segments) - len(fmt.rstrip("/").split("/"))
    return "/".join(segments[: extra + 1]) + fmt if extra > 0 else fmt


class SecurityAuditMiddleware:
    """See the module doc. ``database`` is the app's :class:`~backend.core.db.Database`."""

    def __init__(self, app: ASGIApp, *, database: Database,
                 throttle: DenialThrottle | None = None) -> None:
        self.app = app
        self.database = database
        self.throttle = throttle or DenialThrottle()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if not str(scope.get("path", "")).startswith("/api/"):
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":
            await self._websocket(scope, receive, send)
            return
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = [0]
        peek = bytearray()

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status[0] = int(message["status"])
            elif (message["type"] == "http.response.body" and status[0] in AUDITED
                  and len(peek) < _BODY_PEEK):
                peek.extend(message.get("body", b"")[: _BODY_PEEK - len(peek)])
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            if status[0] in AUDITED:
                await self._audit(scope, status[0], bytes(peek))

    async def _websocket(self, scope: Scope, receive: Receive, send: Send) -> None:
        """A refused WebSocket: a denial response before the handshake (its HTTP status) or a
        close code 4400-4499 (the robot link's and viewers' refusals: 4401 unauthenticated,
        4403 not this robot, 4429 too many bad messages, ...)."""
        refused: list[tuple[int, str]] = []

        async def send_wrapper(message: Message) -> None:
            kind = message["type"]
            if kind == "websocket.http.response.start" and message["status"] in AUDITED:
                refused.append((int(message["status"]), ""))
            elif kind == "websocket.close" and 4400 <= int(message.get("code", 1000)) < 4500:
                code = int(message["code"])
                refused.append((code - 4000, f"close {code}: {message.get('reason', '')}"))
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            if refused:
                status, reason = refused[0]
                await self._audit(scope, status, json.dumps(
                    {"type": _TYPE_PREFIX + (reason[:60] or "websocket-denied")}).encode())

    async def _audit(self, scope: Scope, status: int, body: bytes) -> None:
        try:
            state = scope.get("state") or {}
            principal = state.get("principal")
            route = route_of(scope)
            client = scope.get("client")
            who = str(principal.id) if principal is not None else (client[0] if client else "?")
            method = str(scope.get("method", "WEBSOCKET"))
            suppressed = self.throttle.admit((who, method, route, str(status)))
            if suppressed is None:
                return
            detail: dict[str, Any] = {
                "method": scope.get("method", "WEBSOCKET"),
                "route": route,
                "path": _mask_ids(str(scope.get("path", "")))[:200],
                "status": status,
                "reason": _reason(body),
            }
            if principal is None:
                detail["credential"] = _credential(scope)
            if suppressed:
                detail["suppressed"] = suppressed
            await anyio.to_thread.run_sync(self._write, scope, principal, detail)
        except Exception:  # never let the audit of a refusal break the server
            log.exception("could not audit a refused request")

    def _write(self, scope: Scope, principal: Any, detail: dict[str, Any]) -> None:
        from backend.audit.service import record

        # a WebSocket scope has no method; a plain Request over a copy names it
        request = Request(scope if "method" in scope else {**scope, "type": "http",
                                                          "method": "WEBSOCKET"})
        with independent_session(self.database) as db:
            if principal is None and detail["status"] in (401, 403):
                principal = _session_owner(db, request, detail)
            record(db, principal, ACTION, "request", None, request, detail)


def _session_owner(db: Any, request: Request, detail: dict[str, Any]) -> Any:
    """Who holds the refused request's session cookie (a CSRF failure, an ended session), so
    the entry names the user; None for an unknown cookie."""
    from backend.auth.repository import session_with_user
    from backend.core.security import SESSION_COOKIE, Principal, hash_token

    token = request.cookies.get(SESSION_COOKIE)
    row = session_with_user(db, hash_token(token)) if token else None
    if row is None:
        return None
    detail["credential"] = "session-cookie"
    role = "admin" if row.role == "admin" else "therapist"
    return Principal(kind="user", id=row.user_id, clinic_id=row.clinic_id, label=row.email,
                     role=role)


def _reason(body: bytes) -> str:
    try:
        kind = json.loads(body).get("type", "")
    except (ValueError, AttributeError):
        return ""
    return str(kind).removeprefix(_TYPE_PREFIX)[:60]


def install_security_audit(app: Any) -> None:
    """Register the middleware on ``app`` as its outermost layer (call after the others)."""
    app.add_middleware(SecurityAuditMiddleware, database=app.state.db)
