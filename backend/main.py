"""``create_app()``: the console server (routers, error handlers, middleware, lifespan).

The app object holds everything per-process in ``app.state``: ``settings``, ``db``
(:class:`backend.core.db.Database`), ``hasher`` (argon2id), ``secret_key``, ``metrics``,
``login_limiter``. Tests build as many apps as they like, each on its own database.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import anyio.to_thread
from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.routing import Match, Mount

from backend.core.db import Database
from backend.core.errors import PROBLEM_MEDIA_TYPE, FieldError, Problem, install_error_handlers
from backend.core.gate import Gate
from backend.core.logging import setup_logging
from backend.core.metrics import Metrics
from backend.core.middleware import BODY_LIMIT_KEY, CoreMiddleware
from backend.core.ratelimit import SlidingWindowLimiter
from backend.core.security import make_password_hasher
from backend.core.security_audit import install_security_audit
from backend.core.settings import Settings, get_settings

log = logging.getLogger("pneumarm.server")
VERSION = "0.1.0"


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the console server for ``settings`` (default: from the environment)."""
    settings = settings or get_settings()
    setup_logging(settings.log_level, as_json=settings.log_json)
    secret_key = settings.resolved_secret_key()
    database = Database(settings.resolved_database_url)
    database.limit_writers(settings.worker_threads - 1)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # fewer threads than anyio's 40: less GIL thrash, shorter latency tail under load
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.worker_threads
        if settings.auto_migrate:
            from backend.core.migrate import upgrade

            await asyncio.to_thread(upgrade, database.url)
            log.info("database migrated to head")
        yield
        database.dispose()

    app = FastAPI(
        title="Pneumarm console API",
        version=VERSION,
        description=(
            "REST API of the Pneumarm console server. Errors are RFC 9457 problem details "
            "(`application/problem+json`). Browser clients authenticate with the session "
            "cookie (plus `X-CSRF-Token` on unsafe methods), integrations with "
            "`Authorization: Bearer pk_<id>_<secret>`."
        ),
        docs_url="/api/docs",
        redoc_url=None,
        openapi_url="/openapi.json",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.db = database
    app.state.secret_key = secret_key
    app.state.hasher = make_password_hasher(settings)
    # concurrent argon2 verifications (each takes a core for 100+ ms): one core stays free
    app.state.hash_gate = Gate(max(1, (os.cpu_count() or 2) - 1))
    app.state.metrics = Metrics()
    app.state.login_limiter = SlidingWindowLimiter(settings.login_ip_per_minute, 60.0)

    install_error_handlers(app)

    from backend.health.router import router as health_router
    from backend.routers import API_PREFIX, ROUTERS

    app.include_router(health_router)
    for router in sorted(ROUTERS, key=_routing_rank):
        app.include_router(router, prefix=API_PREFIX)

    if settings.allowed_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.allowed_origins,
            allow_credentials=True,
            allow_methods=["GET", "POST", "PUT", "PATCH", "DELETE"],
            allow_headers=["Content-Type", "X-CSRF-Token", "Authorization"],
        )
    if settings.allowed_hosts and "*" not in settings.allowed_hosts:
        app.add_middleware(TrustedHostMiddleware, allowed_hosts=settings.allowed_hosts)
    route_limits: list[tuple[re.Pattern[str], int]] = []
    app.add_middleware(
        CoreMiddleware,
        default_limit=settings.max_body_bytes,
        hsts=not settings.is_dev,
        metrics=app.state.metrics,
        route_limits=route_limits,
    )
    install_security_audit(app)  # outermost: audits refusals (security.denied), issue 9
    from backend.spa import mount_spa

    if mount_spa(app, settings.static_dir):
        _keep_api_paths_out_of_the_spa(app)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    route_limits.extend(_route_body_limits(ROUTERS, API_PREFIX))
    return app


#: the routers of the console's most frequent requests (its lists and a session's detail and
#: telemetry, polled by every open console): FastAPI finds a request's route by trying the
#: routes in the order they were included, so these are included first (about 9 % of a
#: patient-list request's CPU was spent matching the routes included before it). Their paths do
#: not overlap the other routers', so the order changes no route's meaning.
HOT_ROUTER_PREFIXES = ("/patients", "/sessions", "/robots")


def _routing_rank(router: Any) -> int:
    prefix = getattr(router, "prefix", "")
    return (
        HOT_ROUTER_PREFIXES.index(prefix)
        if prefix in HOT_ROUTER_PREFIXES
        else len(HOT_ROUTER_PREFIXES)
    )


def _route_body_limits(routers: list[Any], prefix: str) -> list[tuple[re.Pattern[str], int]]:
    """Routes declaring ``openapi_extra=body_limit(n)`` get their own body limit (read from the
    routers themselves: generating the OpenAPI document here would cost every app start ~1 s)."""
    from starlette.routing import compile_path

    out = []
    for router in routers:
        for route in getattr(router, "routes", []):
            extra = getattr(route, "openapi_extra", None) or {}
            limit = extra.get(BODY_LIMIT_KEY)
            if limit:
                regex, _, _ = compile_path(prefix + route.path)
                out.append((regex, int(limit)))
    return out


class _FallbackMount(Mount):
    """A mount at ``/`` that never claims the API's paths: otherwise its full match would win
    over a route's partial match and a wrong method on an API path would answer 404, not 405."""

    def matches(self, scope: Any) -> tuple[Match, Any]:
        from backend.spa import RESERVED_PREFIXES

        if str(scope.get("path", "")).startswith(RESERVED_PREFIXES):
            return Match.NONE, {}
        return super().matches(scope)


def _keep_api_paths_out_of_the_spa(app: FastAPI) -> None:
    routes = app.router.routes
    for i, route in enumerate(routes):
        if isinstance(route, Mount) and route.name == "spa" and route.path == "":
            routes[i] = _FallbackMount("", app=route.app, name="spa")


def _openapi(app: FastAPI) -> dict[str, Any]:
    """OpenAPI with every error response documented as a Problem in application/problem+json
    and a ``default`` problem response on every operation."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title, version=app.version, description=app.description, routes=app.routes
    )
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for model in (FieldError, Problem):
        js = model.model_json_schema(ref_template="#/components/schemas/{model}")
        for name, sub in js.pop("$defs", {}).items():
            components.setdefault(name, sub)
        components[model.__name__] = js
    problem = {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}
    for item in schema.get("paths", {}).values():
        for op in item.values():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            responses = op["responses"]
            for code, resp in responses.items():
                if code == "default" or (code.isdigit() and int(code) >= 400):
                    resp["content"] = dict(problem)
            responses.setdefault(
                "default", {"description": "Problem (RFC 9457)", "content": dict(problem)}
            )
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)
    app.openapi_schema = schema
    return schema
