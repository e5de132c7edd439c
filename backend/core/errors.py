"""Typed errors answered as RFC 9457 ``application/problem+json``.

Raise a :class:`ProblemError` subclass anywhere below a router (services, repositories,
dependencies); :func:`install_error_handlers` turns it, FastAPI's validation errors, Starlette's
HTTP exceptions, malformed JSON and unexpected exceptions into one problem shape::

    {"type": "urn:pneumarm:problem:not-found", "title": "Not Found", "status": 404,
     "detail": "patient 3f... not found", "instance": "/api/v1/patients/3f...",
     "field": null, "errors": [], "request_id": "c0ffee..."}

Validation problems list every invalid field by its location joined with dots
(``body.rom.shoulder_max_deg``, ``query.limit``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy.exc import IntegrityError
from starlette.exceptions import HTTPException as StarletteHTTPException

PROBLEM_MEDIA_TYPE = "application/problem+json"
TYPE_PREFIX = "urn:pneumarm:problem:"

log = logging.getLogger("pneumarm.errors")


class FieldError(BaseModel):
    """One invalid input: where (``body.name``), what is wrong, and a machine-readable kind."""

    loc: str = Field(description="Location joined with dots, e.g. 'body.rom.shoulder_max_deg'")
    message: str
    type: str = "invalid"


class Problem(BaseModel):
    """RFC 9457 problem details (``application/problem+json``)."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    field: str | None = Field(default=None, description="The (first) offending field, if any")
    errors: list[FieldError] = Field(default_factory=list)
    request_id: str | None = None


class ProblemError(Exception):
    """Base of every error answered to a client. Subclasses fix ``status``/``slug``/``title``.

    ``field`` names the offending input (``body.email``); ``errors`` lists several."""

    status: int = 500
    slug: str = "internal"
    title: str = "Internal Server Error"

    def __init__(
        self,
        detail: str | None = None,
        *,
        status: int | None = None,
        slug: str | None = None,
        title: str | None = None,
        field: str | None = None,
        errors: Sequence[FieldError] | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(detail or title or self.title)
        self.detail = detail
        if status is not None:
            self.status = status
        if slug is not None:
            self.slug = slug
        if title is not None:
            self.title = title
        self.field = field
        self.errors = list(errors or [])
        self.headers = dict(headers or {})

    @property
    def type_uri(self) -> str:
        return TYPE_PREFIX + self.slug

    def to_problem(self, request: Request | None = None) -> Problem:
        return Problem(
            type=self.type_uri,
            title=self.title,
            status=self.status,
            detail=self.detail,
            instance=request.url.path if request is not None else None,
            field=self.field or (self.errors[0].loc if self.errors else None),
            errors=self.errors,
            request_id=request_id_of(request),
        )


class BadRequestError(ProblemError):
    status, slug, title = 400, "bad-request", "Bad Request"


class MalformedJSONError(BadRequestError):
    slug, title = "malformed-json", "Malformed JSON"


class AuthenticationError(ProblemError):
    status, slug, title = 401, "unauthenticated", "Authentication Required"


class PermissionDeniedError(ProblemError):
    """403: only for role/scope checks *inside* one's own clinic; other clinics' objects are
    :class:`NotFoundError` (never reveal that they exist)."""

    status, slug, title = 403, "forbidden", "Forbidden"


class CSRFError(PermissionDeniedError):
    slug, title = "csrf", "CSRF Token Missing or Wrong"


class NotFoundError(ProblemError):
    status, slug, title = 404, "not-found", "Not Found"


class ConflictError(ProblemError):
    status, slug, title = 409, "conflict", "Conflict"


class PayloadTooLargeError(ProblemError):
    status, slug, title = 413, "payload-too-large", "Payload Too Large"


class ValidationProblem(ProblemError):
    """422 raised by services for semantic validation (say which field and why)."""

    status, slug, title = 422, "validation", "Validation Failed"


class RateLimitedError(ProblemError):
    status, slug, title = 429, "rate-limited", "Too Many Requests"


class ServiceUnavailableError(ProblemError):
    status, slug, title = 503, "unavailable", "Service Unavailable"


def request_id_of(request: Request | None) -> str | None:
    if request is None:
        return None
    rid = request.scope.get("state", {}).get("request_id")
    return str(rid) if rid else None


def problem_response(
    problem: Problem | ProblemError, request: Request | None = None
) -> JSONResponse:
    """A ``JSONResponse`` with media type ``application/problem+json`` for ``problem``."""
    headers: dict[str, str] = {}
    if isinstance(problem, ProblemError):
        headers = problem.headers
        problem = problem.to_problem(request)
    return JSONResponse(
        problem.model_dump(mode="json"),
        status_code=problem.status,
        media_type=PROBLEM_MEDIA_TYPE,
        headers=headers,
    )


def _loc(parts: Iterable[Any]) -> str:
    return ".".join(str(p) for p in parts)


def _validation_errors(exc: RequestValidationError) -> list[FieldError]:
    out = []
    for err in exc.errors():
        msg = str(err.get("msg", "invalid"))
        out.append(FieldError(loc=_loc(err.get("loc", ())), message=msg, type=str(err["type"])))
    return out


async def _on_problem(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ProblemError)
    return problem_response(exc, request)


async def _on_validation(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errs = exc.errors()
    bad_json = [e for e in errs if e.get("type") == "json_invalid"]
    if bad_json:
        err = bad_json[0]
        loc = err.get("loc", ("body",))
        pos = loc[1] if len(loc) > 1 else None
        reason = (err.get("ctx") or {}).get("error", "invalid JSON")
        where = f" at character {pos}" if pos is not None else ""
        return problem_response(
            MalformedJSONError(
                f"the request body is not valid JSON{where}: {reason}", field="body"
            ),
            request,
        )
    errors = _validation_errors(exc)
    names = ", ".join(e.loc for e in errors[:10])
    return problem_response(
        ValidationProblem(f"{len(errors)} invalid field(s): {names}", errors=errors), request
    )


_HTTP_SLUGS = {
    400: ("bad-request", "Bad Request"),
    401: ("unauthenticated", "Authentication Required"),
    403: ("forbidden", "Forbidden"),
    404: ("not-found", "Not Found"),
    405: ("method-not-allowed", "Method Not Allowed"),
    406: ("not-acceptable", "Not Acceptable"),
    409: ("conflict", "Conflict"),
    413: ("payload-too-large", "Payload Too Large"),
    415: ("unsupported-media-type", "Unsupported Media Type"),
    429: ("rate-limited", "Too Many Requests"),
    503: ("unavailable", "Service Unavailable"),
}


async def _on_http(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    slug, title = _HTTP_SLUGS.get(exc.status_code, ("http-error", "HTTP Error"))
    detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
    if detail == title:
        detail = None
    if exc.status_code == 400 and detail == _BODY_PARSE_ERROR:  # bad UTF-8, nesting too deep
        return problem_response(MalformedJSONError(
            "the request body could not be parsed as JSON (invalid UTF-8 or nested too deeply)",
            field="body"), request)
    err = ProblemError(
        detail, status=exc.status_code, slug=slug, title=title, headers=exc.headers or {}
    )
    return problem_response(err, request)


_BODY_PARSE_ERROR = "There was an error parsing the body"  # FastAPI's 400 when json.loads fails


async def _on_integrity(request: Request, exc: Exception) -> JSONResponse:
    # The message may hold values (not parameters: hide_parameters); log only the class.
    log.warning("integrity error answered as 409 (request %s)", request_id_of(request))
    return problem_response(
        ConflictError("the change conflicts with existing data (duplicate or missing reference)"),
        request,
    )


def internal_problem(request_id: str | None, path: str | None) -> Problem:
    return Problem(
        type=TYPE_PREFIX + "internal",
        title="Internal Server Error",
        status=500,
        detail="an unexpected error occurred; quote the request id when reporting it",
        instance=path,
        request_id=request_id,
    )


async def _on_unhandled(request: Request, exc: Exception) -> JSONResponse:
    rid = request_id_of(request)
    log.error("unhandled %s (request %s)", type(exc).__name__, rid, exc_info=exc)
    return problem_response(internal_problem(rid, request.url.path), request)


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(ProblemError, _on_problem)
    app.add_exception_handler(RequestValidationError, _on_validation)
    app.add_exception_handler(StarletteHTTPException, _on_http)
    app.add_exception_handler(IntegrityError, _on_integrity)
    app.add_exception_handler(Exception, _on_unhandled)


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` for a router or route: each status documented as a :class:`Problem` in
    ``application/problem+json`` (the app's OpenAPI post-processing fixes the media type)."""
    descriptions = {
        400: "Malformed request (e.g. invalid JSON)",
        401: "Not authenticated",
        403: "Authenticated but not allowed (role, scope or CSRF)",
        404: "Not found (also for other clinics' objects)",
        409: "Conflict with existing data",
        413: "Request body too large",
        422: "Invalid input: every invalid field is listed in `errors`",
        429: "Too many requests",
        503: "Service unavailable",
    }
    return {
        s: {"model": Problem, "description": descriptions.get(s, "Problem")} for s in statuses
    }
