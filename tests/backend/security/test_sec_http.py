"""Security headers, body size limits, malformed input and the problem+json shape."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Any

import pytest
from backend_testkit import make_client
from fastapi import APIRouter, FastAPI, Request

PROBLEM_KEYS = {"type", "title", "status", "detail", "instance", "field", "errors", "request_id"}

# SQLite only: HTTP behaviour does not depend on the database (the walker and the API tests
# cover PostgreSQL)
pytestmark = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)


def _assert_problem(r: Any, status: int) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json"), r.headers
    body: dict[str, Any] = r.json()
    assert set(body) >= PROBLEM_KEYS, body
    assert body["status"] == status and body["type"].startswith("urn:pneumarm:problem:")
    assert body["request_id"] == r.headers["x-request-id"]
    return body


def _assert_security_headers(r: Any) -> None:
    h = r.headers
    assert h["x-content-type-options"] == "nosniff"
    assert h["referrer-policy"] == "strict-origin-when-cross-origin"
    assert "frame-ancestors 'self'" in h["content-security-policy"]
    assert "default-src 'self'" in h["content-security-policy"]
    assert "strict-transport-security" not in h  # dev mode
    assert h["x-request-id"]


def test_security_headers_on_every_kind_of_response(app: FastAPI, clients: Any) -> None:
    c = clients.a_admin
    responses = [
        c.get("/healthz"),
        c.get("/api/v1/auth/me"),
        c.get("/api/v1/nope"),
        c.get("/api/v1/users?limit=0"),
        c.post(
            "/api/v1/robots", content=b"x" * (2 << 20), headers={"content-type": "application/json"}
        ),
        make_client(app).get("/api/v1/auth/me"),
        c.get("/openapi.json"),
    ]
    for r in responses:
        _assert_security_headers(r)


def test_unknown_route_and_method_are_problems(clients: Any) -> None:
    _assert_problem(clients.a_admin.get("/api/v1/does-not-exist"), 404)
    _assert_problem(clients.a_admin.put("/api/v1/auth/me"), 405)


def test_huge_body_is_413_with_content_length(clients: Any) -> None:
    r = clients.a_admin.post(
        "/api/v1/robots",
        content=b"{" + b" " * (2 << 20) + b"}",
        headers={"content-type": "application/json"},
    )
    body = _assert_problem(r, 413)
    assert "1048576" in body["detail"]


def test_huge_chunked_body_is_413(clients: Any) -> None:
    def chunks() -> Iterator[bytes]:
        for _ in range(40):
            yield b" " * 65536

    r = clients.a_admin.post(
        "/api/v1/robots", content=chunks(), headers={"content-type": "application/json"}
    )
    _assert_problem(r, 413)


def test_malformed_json_is_400_with_position(clients: Any) -> None:
    r = clients.a_admin.post(
        "/api/v1/robots", content=b'{"serial": "A",}', headers={"content-type": "application/json"}
    )
    body = _assert_problem(r, 400)
    assert body["type"].endswith("malformed-json") and "character 15" in body["detail"]


def test_validation_lists_every_invalid_field(clients: Any) -> None:
    r = clients.a_admin.post(
        "/api/v1/users",
        json={"email": "not-an-email", "full_name": "bad\x00name", "role": "king", "extra": 1},
    )
    body = _assert_problem(r, 422)
    locs = {e["loc"] for e in body["errors"]}
    assert {"body.email", "body.full_name", "body.role", "body.password", "body.extra"} <= locs
    assert body["field"] in locs
    r = clients.a_admin.get("/api/v1/users?limit=500&offset=-1&sort=password_hash")
    locs = {e["loc"] for e in _assert_problem(r, 422)["errors"]}
    assert locs == {"query.limit", "query.offset", "query.sort"}


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_numbers_are_refused(clients: Any, world: Any, value: str) -> None:
    r = clients.a_admin.post("/api/v1/robots", json={"serial": "NF-1"})
    rid = r.json()["id"]
    r = clients.a_admin.patch(
        f"/api/v1/robots/{rid}",
        content=('{"calibration": {"offset": ' + value + "}}").encode(),
        headers={"content-type": "application/json"},
    )
    assert _assert_problem(r, 422)["errors"][0]["loc"].startswith("body.calibration")


def test_unhandled_exception_is_a_500_problem_without_internals(
    app: FastAPI, caplog: pytest.LogCaptureFixture
) -> None:
    from fastapi.routing import APIRoute

    def boom() -> None:
        raise RuntimeError("secret internal detail 42")

    app.router.routes.insert(0, APIRoute("/boom", boom))  # before the SPA mount at "/"

    with caplog.at_level(logging.ERROR):
        r = make_client(app).get("/boom")
    body = _assert_problem(r, 500)
    assert "secret internal detail" not in r.text and "RuntimeError" not in r.text
    _assert_security_headers(r)
    logged = [rec for rec in caplog.records if body["request_id"] in rec.getMessage()]
    assert logged and logged[0].exc_info is not None


def test_request_id_is_echoed_when_sane(clients: Any) -> None:
    r = clients.a_admin.get("/healthz", headers={"X-Request-ID": "abc12345-test"})
    assert r.headers["x-request-id"] == "abc12345-test"
    r = clients.a_admin.get("/healthz", headers={"X-Request-ID": "bad id\nwith newline"})
    assert r.headers["x-request-id"] != "bad id\nwith newline"


def test_openapi_documents_problems(app: FastAPI) -> None:
    spec = make_client(app).get("/openapi.json").json()
    assert "Problem" in spec["components"]["schemas"]
    assert "HTTPValidationError" not in spec["components"]["schemas"]
    for path, item in spec["paths"].items():
        for method, op in item.items():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            assert "default" in op["responses"], (method, path)
            for code, resp in op["responses"].items():
                if code == "default" or int(code) >= 400:
                    assert list(resp["content"]) == ["application/problem+json"], (method, path)
            if path.startswith("/api/v1") and path != "/api/v1/auth/login":
                assert "401" in op["responses"], (method, path)
    assert make_client(app).get("/api/docs").status_code == 200


def test_route_can_raise_its_body_limit(monkeypatch: pytest.MonkeyPatch, settings: Any) -> None:
    import backend.routers
    from backend.core.middleware import body_limit
    from backend.main import create_app

    big = APIRouter(prefix="/bulk")

    @big.post("/{thing_id}/upload", openapi_extra=body_limit(4 << 20))
    async def upload(thing_id: str, request: Request) -> dict[str, int]:
        return {"n": len(await request.body())}

    monkeypatch.setattr(backend.routers, "ROUTERS", [*backend.routers.ROUTERS, big])
    app = create_app(settings)
    c = make_client(app)
    r = c.post("/api/v1/bulk/x1/upload", content=b"0" * (3 << 20))
    assert r.status_code == 200 and r.json() == {"n": 3 << 20}
    _assert_problem(c.post("/api/v1/bulk/x1/upload", content=b"0" * (5 << 20)), 413)
    _assert_problem(c.post("/api/v1/auth/login", content=b"0" * (2 << 20)), 413)
    app.state.db.dispose()
