"""Attack: session fixation, logout and cookie flags (issue 9).

- A session id planted before login (an attacker-chosen value, or a real session of another
  user) is never the one after login, and a planted real session ends at login.
- Logout ends the session server-side: the old cookie (with its CSRF token) is refused with 401
  on reads and writes, and the refusal is audited under the former owner.
- A CSRF token belongs to one session: it does not work with the next one.
- Cookie flags: the session cookie is HttpOnly, SameSite (lax or the configured strict), Path=/,
  Max-Age = the session TTL, Secure outside dev; the CSRF cookie is readable by the page.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from atk_kit import SECURITY_ACTION, audit_entries, is_problem
from backend_testkit import PASSWORD, make_client, test_settings
from fastapi import FastAPI

from backend.core.security import CSRF_COOKIE, SESSION_COOKIE

pytestmark = pytest.mark.parametrize("db_url", ["sqlite", pytest.param(
    "postgres", marks=[pytest.mark.postgres, pytest.mark.slow])], indirect=True)


def _plant(c: Any, name: str, value: str) -> None:
    c.cookies.delete(name)
    c.cookies.set(name, value, domain="testserver.local", path="/")


def _with_cookie(app: FastAPI, token: str, csrf: str | None = None) -> Any:
    c = make_client(app, "replay")
    _plant(c, SESSION_COOKIE, token)
    if csrf:
        _plant(c, CSRF_COOKIE, csrf)
        c.headers["X-CSRF-Token"] = csrf
    return c


def test_planted_session_ids_do_not_survive_login(app: FastAPI, world: Any) -> None:
    victim = make_client(app, "victim")
    _plant(victim, SESSION_COOKIE, "attacker-chosen-session-id")
    victim.login(world.a.therapist.email)
    assert victim.cookies[SESSION_COOKIE] != "attacker-chosen-session-id"
    # the attacker's own real session planted in the victim's browser ends at the victim's login
    attacker = make_client(app, "attacker")
    attacker.login(world.b.therapist.email)
    planted = attacker.cookies[SESSION_COOKIE]
    browser = make_client(app, "browser")
    _plant(browser, SESSION_COOKIE, planted)
    browser.login(world.a.admin.email)
    assert browser.cookies[SESSION_COOKIE] != planted
    assert browser.get("/api/v1/auth/me").json()["email"] == world.a.admin.email
    assert _with_cookie(app, planted).get("/api/v1/auth/me").status_code == 401
    assert attacker.get("/api/v1/auth/me").status_code == 401


def test_logout_ends_the_session_server_side(app: FastAPI, world: Any, clients: Any) -> None:
    c = make_client(app, "leaving")
    c.login(world.a.admin.email)
    token, csrf = c.cookies[SESSION_COOKIE], c.cookies[CSRF_COOKIE]
    r = c.post("/api/v1/auth/logout")
    assert r.status_code == 204
    cleared = r.headers.get_list("set-cookie")
    assert any(h.startswith(SESSION_COOKIE + '=""') or "max-age=0" in h.lower() for h in cleared)
    stolen = _with_cookie(app, token, csrf)  # a copy of the cookies taken before the logout
    for method, path, body in [
        ("GET", "/api/v1/auth/me", None),
        ("GET", "/api/v1/patients", None),
        ("POST", "/api/v1/patients", {"identifier": "X"}),
        ("GET", f"/api/v1/users/{world.a.therapist.id}", None),
        ("POST", "/api/v1/auth/logout", None),
    ]:
        r = stolen.request(method, path, json=body)
        assert r.status_code == 401 and is_problem(r), (method, path, r.status_code, r.text)
    denied = [e for e in audit_entries(app, SECURITY_ACTION) if e.actor_id == str(
        world.a.admin.id) and (e.detail or {}).get("status") == 401]
    assert denied, "the refused use of an ended session was not audited under its owner"
    assert token not in str([e.detail for e in denied]) and csrf not in str(
        [e.detail for e in denied])


def test_csrf_token_is_bound_to_its_session(app: FastAPI, world: Any) -> None:
    c = make_client(app, "twice")
    c.login(world.a.therapist.email)
    old_csrf = c.cookies[CSRF_COOKIE]
    c.login(world.a.therapist.email)
    assert c.cookies[CSRF_COOKIE] != old_csrf
    c.headers["X-CSRF-Token"] = old_csrf
    _plant(c, CSRF_COOKIE, old_csrf)
    r = c.post("/api/v1/patients", json={"identifier": "CSRF-OLD"})
    assert r.status_code == 403 and r.json()["type"].endswith(":csrf")


def _flags(header: str) -> dict[str, str]:
    parts = [p.strip() for p in header.split(";")]
    out = {"value": parts[0].split("=", 1)[1]}
    for p in parts[1:]:
        k, _, v = p.partition("=")
        out[k.lower()] = v.lower()
    return out


@pytest.mark.parametrize("mode", ["dev", "production", "strict"])
def test_cookie_flags(tmp_path: Path, db_url: str, mode: str) -> None:
    from backend_testkit import make_clinic

    from backend.main import create_app

    extra: dict[str, Any] = {}
    if mode != "dev":
        extra = {"mode": "production", "secret_key": "Kq3v9ZpL2mN7bR4tY6wE1uI0oP5aS8dF-atk",
                 "allowed_hosts": ["testserver"], "argon2_time_cost": 2,
                 "argon2_memory_kib": 19456}
    if mode == "strict":
        extra["session_cookie_samesite"] = "strict"
    app = create_app(test_settings(tmp_path, db_url, **extra))
    try:
        cw = make_clinic(app, "Clinic C", "c")
        r = make_client(app).post("/api/v1/auth/login",
                                  json={"email": cw.admin.email, "password": PASSWORD})
        assert r.status_code == 200, r.text
        sets = {h.split("=", 1)[0]: _flags(h) for h in r.headers.get_list("set-cookie")}
        session, csrf = sets[SESSION_COOKIE], sets[CSRF_COOKIE]
        assert "httponly" in session and "httponly" not in csrf
        samesite = "strict" if mode == "strict" else "lax"
        assert session["samesite"] == csrf["samesite"] == samesite
        assert session["path"] == "/"
        assert int(session["max-age"]) == int(app.state.settings.session_ttl_hours * 3600)
        assert ("secure" in session) == (mode != "dev")
        assert len(session["value"]) >= 43  # 256-bit token, URL-safe base64
    finally:
        app.state.db.dispose()
