"""The app's outermost ASGI middleware (one pure-ASGI layer, cheap per request):

- a request id (``X-Request-ID`` answered; kept in a context variable for log lines),
- security headers on every response (CSP for the SPA, nosniff, Referrer-Policy, frame-ancestors
  'self', HSTS outside dev),
- the request body size limit (default ``settings.max_body_bytes``; a route may raise its own
  with ``openapi_extra=body_limit(n)``): 413 problem, also for chunked bodies,
- Prometheus metrics by route template,
- an access log line by route template (never the raw path or query),
- a last-resort 500 problem for unhandled exceptions (no internals leaked; logged with the id).
"""

from __future__ import annotations

import json
import logging
import random
import re
import time
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.core.errors import PROBLEM_MEDIA_TYPE, Problem, internal_problem
from backend.core.logging import request_id_var
from backend.core.metrics import Metrics

BODY_LIMIT_KEY = "x-max-body-bytes"
access_log = logging.getLogger("pneumarm.access")
error_log = logging.getLogger("pneumarm.errors")

CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self' ws: wss:; "
    "frame-src 'self'; frame-ancestors 'self'; base-uri 'self'; form-action 'self'; "
    "object-src 'none'"
)
DOCS_CSP = (  # Swagger UI at /api/docs loads its assets from a CDN
    "default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; img-src 'self' data: "
    "https://fastapi.tiangolo.com; frame-ancestors 'self'; object-src 'none'"
)
_RID_OK = re.compile(r"^[A-Za-z0-9._\-]{8,64}$")


def body_limit(max_bytes: int) -> dict[str, Any]:
    """``openapi_extra=`` for a route accepting bodies up to ``max_bytes`` (e.g. telemetry)."""
    return {BODY_LIMIT_KEY: int(max_bytes)}


class CoreMiddleware:
    def __init__(
        self,
        app: ASGIApp,
        *,
        default_limit: int,
        hsts: bool,
        metrics: Metrics,
        route_limits: list[tuple[re.Pattern[str], int]] | None = None,
    ) -> None:
        self.app = app
        self.default_limit = default_limit
        self.metrics = metrics
        self.route_limits = route_limits if route_limits is not None else []
        headers = [
            (b"x-content-type-options", b"nosniff"),
            (b"referrer-policy", b"strict-origin-when-cross-origin"),
            (b"x-frame-options", b"SAMEORIGIN"),
            (b"cross-origin-opener-policy", b"same-origin"),
            (b"permissions-policy", b"camera=(), microphone=(), geolocation=()"),
        ]
        if hsts:
            headers.append((b"strict-transport-security", b"max-age=31536000; includeSubDomains"))
        self.static_headers = headers

    def limit_for(self, path: str) -> int:
        for pattern, limit in self.route_limits:
            if pattern.match(path):
                return limit
        return self.default_limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        rid_in = _header(scope, b"x-request-id")
        rid = rid_in if rid_in and _RID_OK.match(rid_in) else new_request_id()
        scope.setdefault("state", {})["request_id"] = rid
        token = request_id_var.set(rid)
        path: str = scope["path"]
        limit = self.limit_for(path)
        status_holder = [500]
        started = [False]
        csp = (DOCS_CSP if path.startswith("/api/docs") else CSP).encode()

        replied = [False]  # we answered 413 ourselves: drop whatever the app sends later

        async def send_wrapper(message: Message) -> None:
            if replied[0]:
                return
            if message["type"] == "http.response.start":
                started[0] = True
                status_holder[0] = message["status"]
                raw = list(message.get("headers", []))
                present = {k.lower() for k, _ in raw}
                raw += [(k, v) for k, v in self.static_headers if k not in present]
                if b"content-security-policy" not in present:
                    raw.append((b"content-security-policy", csp))
                raw.append((b"x-request-id", rid.encode()))
                message = {**message, "headers": raw}
            await send(message)

        declared = _header(scope, b"content-length")
        try:
            if declared is not None and declared.isdigit() and int(declared) > limit:
                await _send_problem(send_wrapper, _too_large(limit, path, rid))
                return
            received = [0]

            async def receive_wrapper() -> Message:
                if replied[0]:
                    return {"type": "http.disconnect"}
                message = await receive()
                if message["type"] == "http.request":
                    received[0] += len(message.get("body", b""))
                    if received[0] > limit and not started[0]:
                        # answer now; the app sees a disconnect and its answer is dropped
                        await _send_problem(send_wrapper, _too_large(limit, path, rid))
                        replied[0] = True
                        return {"type": "http.disconnect"}
                return message

            await self.app(scope, receive_wrapper, send_wrapper)
        except Exception as exc:
            error_log.error("unhandled %s (request %s)", type(exc).__name__, rid, exc_info=exc)
            if not started[0]:
                await _send_problem(send_wrapper, internal_problem(rid, path))
        finally:
            elapsed = time.perf_counter() - t0
            template = route_template(scope)
            method = scope.get("method", "")
            self.metrics.observe(method, template, status_holder[0], elapsed)
            access_log.info("%s %s %d %.1fms", method, template, status_holder[0], elapsed * 1000.0)
            request_id_var.reset(token)


KNOWN_PREFIXES = frozenset({"/api/v1"})


def route_template(scope: Scope) -> str:
    """The matched route's full path template (``/api/v1/robots/{robot_id}``), never the raw
    path; ``<unmatched>`` when no route matched.

    FastAPI records the route it selected, with every prefix of the routers it was included
    through, in the scope (its effective route context): that template is used when present.
    Otherwise a router prefix is taken from the leading segments of the raw path only when it
    is one of :data:`KNOWN_PREFIXES` (so no raw path segment, which could hold a name, ever
    reaches a log or a metric label)."""
    route = scope.get("route")
    fmt = getattr(route, "path_format", None) or getattr(route, "path", None)
    if not isinstance(fmt, str) or not fmt:
        return "<unmatched>"
    full = _effective_template(scope)
    if full is not None and full.endswith(fmt):
        return full
    if ":path}" in fmt:
        return fmt
    path: str = scope.get("path", "")
    segments, fmt_segments = path.rstrip("/").split("/"), fmt.rstrip("/").split("/")
    extra = len(segments) - len(fmt_segments)
    if extra <= 0:
        return fmt
    prefix = "/".join(segments[: extra + 1])
    return prefix + fmt if prefix in KNOWN_PREFIXES else fmt


def _effective_template(scope: Scope) -> str | None:
    """The full template of the route FastAPI selected (``scope["fastapi"]``), or None."""
    fastapi_scope = scope.get("fastapi")
    context = (
        fastapi_scope.get("effective_route_context") if isinstance(fastapi_scope, dict) else None
    )
    if context is None:
        return None
    starlette_route = getattr(context, "starlette_route", None)  # WebSocket routes
    fmt = getattr(starlette_route, "path_format", None) or getattr(context, "path_format", None)
    return fmt if isinstance(fmt, str) and fmt.startswith("/") else None


def new_request_id() -> str:
    """32 random hex digits (the shape of ``uuid4().hex``) from the process's PRNG, reseeded in
    forked children: a correlation id, not a secret, so no ``os.urandom`` system call in the
    event loop (under load each one gives up the GIL to the worker threads and waits for it)."""
    return f"{random.getrandbits(128):032x}"  # the module's generator: reseeded at fork


def _header(scope: Scope, name: bytes) -> str | None:
    for k, v in scope.get("headers", []):
        if k.lower() == name:
            return str(v.decode("latin-1"))
    return None


def _too_large(limit: int, path: str, rid: str) -> Problem:
    return Problem(
        type="urn:pneumarm:problem:payload-too-large",
        title="Payload Too Large",
        status=413,
        detail=f"the request body exceeds the limit of {limit} bytes for this endpoint",
        instance=path,
        request_id=rid,
    )


async def _send_problem(send: Send, problem: Problem) -> None:
    body = json.dumps(problem.model_dump(mode="json")).encode()
    await send(
        {
            "type": "http.response.start",
            "status": problem.status,
            "headers": [
                (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
