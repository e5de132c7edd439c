"""Attack: CSRF on every state-changing route (issue 9).

Clinic A's admin (allowed everywhere) sends every unsafe operation of the app with the session
cookie, a *valid* body and clinic A's real ids — so a missing check would change data — but
without the ``X-CSRF-Token`` header, with a wrong one, with a forged cookie/header pair, and with
another session's valid token. Every request must be refused with 403 problem+json of type
``csrf``, change nothing in the database (every table compared) and leave a ``security.denied``
audit entry. The same requests with an API key need no CSRF token."""

from __future__ import annotations

from typing import Any

import pytest
from atk_kit import (
    SECURITY_ACTION,
    all_operations,
    audit_entries,
    changed_tables,
    fingerprint,
    is_problem,
    real_url,
    registry_and_samples,
    valid_body,
)
from backend_testkit import make_client
from fastapi import FastAPI

from backend.core.security import CSRF_COOKIE, SESSION_COOKIE

UNSAFE = {"POST", "PUT", "PATCH", "DELETE"}
PUBLIC = {("POST", "/api/v1/auth/login")}


def _variants(clients: Any) -> dict[str, tuple[str | None, str | None]]:
    """name -> (X-CSRF-Token header, csrf cookie); None leaves it out."""
    good = clients.a_admin.cookies[CSRF_COOKIE]
    other = clients.b_admin.cookies[CSRF_COOKIE]
    return {
        "no header": (None, good),
        "wrong header": ("0" * len(good), good),
        "forged pair": ("f" * 64, "f" * 64),
        "another session's token": (other, other),
        "no cookie, no header": (None, None),
    }


def _client(app: FastAPI, clients: Any, header: str | None, cookie: str | None) -> Any:
    c = make_client(app, "a_admin/csrf")
    c.cookies.set(SESSION_COOKIE, clients.a_admin.cookies[SESSION_COOKIE],
                  domain="testserver.local", path="/")
    if cookie is not None:
        c.cookies.set(CSRF_COOKIE, cookie, domain="testserver.local", path="/")
    if header is not None:
        c.headers["X-CSRF-Token"] = header
    return c


def test_every_unsafe_cookie_request_needs_the_csrf_token(
        app: FastAPI, world: Any, clients: Any) -> None:
    reg, ctx = registry_and_samples(app, world, clients)
    ops = [op for op in all_operations(app)
           if op.method in UNSAFE and (op.method, op.path) not in PUBLIC]
    assert len(ops) > 40, len(ops)  # the app has ~50 unsafe operations
    before = fingerprint(app)
    bad: list[str] = []
    tried = 0
    for name, (header, cookie) in _variants(clients).items():
        c = _client(app, clients, header, cookie)
        for op in ops:
            kwargs: dict[str, Any] = {}
            if op.has_body:
                kwargs["json"] = valid_body(reg, ctx, op)
            r = c.request(op.method, real_url(op, ctx), **kwargs)
            tried += 1
            ok = (r.status_code == 403 and is_problem(r)
                  and r.json()["type"] == "urn:pneumarm:problem:csrf")
            if not ok:
                bad.append(f"{name}: {op.method} {op.path} -> {r.status_code} {r.text[:120]}")
        c.close()
    assert not bad, f"{len(bad)} of {tried} CSRF attempts not refused:\n" + "\n".join(bad)
    assert not changed_tables(before, fingerprint(app)), "a refused request changed data"
    # the session survived (the refused logout did not end it) and every route was audited
    assert clients.a_admin.get("/api/v1/auth/me").status_code == 200
    audited = {(e.detail or {}).get("route") for e in audit_entries(app, SECURITY_ACTION)
               if (e.detail or {}).get("reason") == "csrf"
               and e.actor_id == str(world.a.admin.id)}
    assert {op.path for op in ops} <= audited, sorted({op.path for op in ops} - audited)
    print(f"csrf: {tried} attempts on {len(ops)} unsafe operations, all refused")


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_api_keys_need_no_csrf_token(app: FastAPI, clients: Any) -> None:
    from clinical_factories import patient_body

    assert "X-CSRF-Token" not in clients.a_key.headers
    r = clients.a_key.post("/api/v1/patients", json=patient_body(identifier="ATK-KEY-1"))
    assert r.status_code == 201, r.text
    # a key plus a stray session cookie of another user: the key decides, still no CSRF needed
    clients.a_key.cookies.set(SESSION_COOKIE, clients.b_admin.cookies[SESSION_COOKIE],
                              domain="testserver.local", path="/")
    r = clients.a_key.patch(f"/api/v1/patients/{r.json()['id']}", json={"notes": "by key"})
    assert r.status_code == 200, r.text


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_cross_origin_login_refused_and_audited(app: FastAPI, world: Any) -> None:
    from backend_testkit import PASSWORD

    c = make_client(app)
    r = c.post("/api/v1/auth/login", json={"email": world.a.admin.email, "password": PASSWORD},
               headers={"Origin": "https://evil.example"})
    assert r.status_code == 403 and is_problem(r)
    assert SESSION_COOKIE not in c.cookies
    entries = [e for e in audit_entries(app, SECURITY_ACTION)
               if (e.detail or {}).get("route") == "/api/v1/auth/login"]
    assert entries and entries[0].detail["status"] == 403
    assert PASSWORD not in str(entries[0].detail) and world.a.admin.email not in str(
        entries[0].detail)
