"""Browser login, session rotation, logout, CSRF, lockout and the login rate limit."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

from backend_testkit import PASSWORD, make_client, test_settings
from fastapi import FastAPI
from sqlalchemy import select

from backend.core.security import CSRF_COOKIE, SESSION_COOKIE, hash_token
from backend.models import AuditLog, LoginAttempt, LoginSession


def _set_cookie(c: Any, name: str, value: str) -> None:
    """Replace a cookie the way a browser would hold it (domain of the test server)."""
    c.cookies.delete(name)
    c.cookies.set(name, value, domain="testserver.local", path="/")


def _audit(app: FastAPI, action: str) -> list[AuditLog]:
    with app.state.db.reader() as s:
        return list(s.scalars(select(AuditLog).where(AuditLog.action == action)).all())


def test_login_sets_hardened_cookies_and_me_works(app: FastAPI, world: Any) -> None:
    c = make_client(app)
    r = c.post("/api/v1/auth/login", json={"email": world.a.admin.email, "password": PASSWORD})
    assert r.status_code == 200, r.text
    cookies = r.headers.get_list("set-cookie")
    session = next(h for h in cookies if h.startswith(SESSION_COOKIE + "="))
    csrf = next(h for h in cookies if h.startswith(CSRF_COOKIE + "="))
    assert "httponly" in session.lower() and "samesite=lax" in session.lower()
    assert "httponly" not in csrf.lower()
    assert "secure" not in session.lower()  # dev mode over http
    assert r.json()["csrf_token"] == c.cookies[CSRF_COOKIE]
    me = c.get("/api/v1/auth/me").json()
    assert me["email"] == world.a.admin.email and me["role"] == "admin"
    assert me["clinic_id"] == str(world.a.id)
    with app.state.db.reader() as s:  # only the hash of the token is stored
        token = c.cookies[SESSION_COOKIE]
        rows = s.scalars(select(LoginSession)).all()
        assert all(row.token_hash != token for row in rows)
        assert any(row.token_hash == hash_token(token) for row in rows)
    assert len(_audit(app, "login.ok")) == 1


def test_secure_cookie_outside_dev(tmp_path: Path, db_url: str, world: Any) -> None:
    from backend.main import create_app

    settings = test_settings(
        tmp_path,
        db_url,
        mode="production",
        secret_key="x" * 8 + "Kq3v9ZpL2mN7bR4tY6wE1uI0oP5aS8dF",
        allowed_hosts=["testserver"],
        argon2_time_cost=2,
        argon2_memory_kib=19456,
    )
    app = create_app(settings)
    c = make_client(app)
    r = c.post("/api/v1/auth/login", json={"email": world.a.admin.email, "password": PASSWORD})
    assert r.status_code == 200, r.text
    session = next(h for h in r.headers.get_list("set-cookie") if h.startswith(SESSION_COOKIE))
    assert "secure" in session.lower()
    assert "max-age=31536000" in r.headers["strict-transport-security"]
    app.state.db.dispose()


def test_wrong_password_and_unknown_email_look_the_same(app: FastAPI, world: Any) -> None:
    c = make_client(app)
    r1 = c.post("/api/v1/auth/login", json={"email": world.a.admin.email, "password": "nope" * 4})
    r2 = c.post("/api/v1/auth/login", json={"email": "nobody@x.example", "password": "nope" * 4})
    assert r1.status_code == r2.status_code == 401
    assert r1.headers["content-type"].startswith("application/problem+json")
    assert r1.json()["type"] == r2.json()["type"] == "urn:pneumarm:problem:login-failed"
    assert r1.json()["detail"] == r2.json()["detail"]
    assert SESSION_COOKIE not in c.cookies
    failed = _audit(app, "login.failed")
    assert len(failed) == 2 and {f.actor_label for f in failed} == {
        world.a.admin.email,
        "nobody@x.example",
    }


def test_session_rotates_on_login_no_fixation(app: FastAPI, world: Any) -> None:
    c = make_client(app)
    _set_cookie(c, SESSION_COOKIE, "attacker-chosen-value")
    c.login(world.a.admin.email)
    first = c.cookies[SESSION_COOKIE]
    assert first != "attacker-chosen-value"
    c.login(world.a.admin.email)
    second = c.cookies[SESSION_COOKIE]
    assert second != first
    old = make_client(app)
    _set_cookie(old, SESSION_COOKIE, first)
    assert old.get("/api/v1/auth/me").status_code == 401  # the earlier session ended
    assert c.get("/api/v1/auth/me").status_code == 200


def test_logout_ends_the_session_and_needs_csrf(app: FastAPI, world: Any) -> None:
    c = make_client(app)
    c.login(world.a.therapist.email)
    token = c.cookies[SESSION_COOKIE]
    del c.headers["X-CSRF-Token"]
    r = c.post("/api/v1/auth/logout")
    assert r.status_code == 403 and r.json()["type"].endswith(":csrf")
    c.headers["X-CSRF-Token"] = c.cookies[CSRF_COOKIE]
    assert c.post("/api/v1/auth/logout").status_code == 204
    replay = make_client(app)
    _set_cookie(replay, SESSION_COOKIE, token)
    assert replay.get("/api/v1/auth/me").status_code == 401
    assert len(_audit(app, "logout")) == 1


def test_csrf_required_and_checked(app: FastAPI, world: Any, clients: Any) -> None:
    c = clients.a_admin
    good = c.headers["X-CSRF-Token"]
    body = {"serial": "CSRF-1"}
    del c.headers["X-CSRF-Token"]
    r = c.post("/api/v1/robots", json=body)
    assert r.status_code == 403 and r.json()["type"] == "urn:pneumarm:problem:csrf"
    r = c.post("/api/v1/robots", json=body, headers={"X-CSRF-Token": "0" * 64})
    assert r.status_code == 403 and r.json()["type"] == "urn:pneumarm:problem:csrf"
    # a token of another session (clinic B's admin) does not fit this session either
    other = clients.b_admin.headers["X-CSRF-Token"]
    _set_cookie(c, CSRF_COOKIE, other)
    r = c.post("/api/v1/robots", json=body, headers={"X-CSRF-Token": other})
    assert r.status_code == 403
    _set_cookie(c, CSRF_COOKIE, good)
    assert c.get("/api/v1/robots").status_code == 200  # safe methods need no token
    r = c.post("/api/v1/robots", json=body, headers={"X-CSRF-Token": good})
    assert r.status_code == 201, r.text


def test_cross_origin_login_refused(app: FastAPI, world: Any) -> None:
    c = make_client(app)
    body = {"email": world.a.admin.email, "password": PASSWORD}
    r = c.post("/api/v1/auth/login", json=body, headers={"Origin": "https://evil.example"})
    assert r.status_code == 403
    r = c.post("/api/v1/auth/login", json=body, headers={"Origin": "http://testserver"})
    assert r.status_code == 200


def test_lockout_after_n_failures(app: FastAPI, world: Any) -> None:
    n = app.state.settings.login_max_failures
    c = make_client(app)
    email = world.a.therapist.email
    for _ in range(n):
        r = c.post("/api/v1/auth/login", json={"email": email, "password": "wrong-password-1"})
        assert r.status_code == 401
    r = c.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD})
    assert r.status_code == 429, r.text
    assert r.json()["type"] == "urn:pneumarm:problem:login-locked"
    retry = int(r.headers["retry-after"])
    assert 0 < retry <= app.state.settings.login_lockout_minutes * 60 + 1
    assert len(_audit(app, "login.lockout")) == 1
    # an unknown account locks the same way (no account enumeration)
    for _ in range(n):
        c.post("/api/v1/auth/login", json={"email": "ghost@x.example", "password": "wrong-pw-12"})
    r = c.post("/api/v1/auth/login", json={"email": "ghost@x.example", "password": "wrong-pw-12"})
    assert r.status_code == 429
    # other accounts are unaffected
    assert (
        c.post(
            "/api/v1/auth/login", json={"email": world.a.admin.email, "password": PASSWORD}
        ).status_code
        == 200
    )
    # after the lockout window the right password works again
    with app.state.db.writer() as s:
        past = dt.timedelta(minutes=app.state.settings.login_lockout_minutes + 1)
        for attempt in s.scalars(select(LoginAttempt)).all():
            attempt.at = attempt.at - past
        s.commit()
    r = c.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD})
    assert r.status_code == 200, r.text


def test_success_resets_the_failure_count(app: FastAPI, world: Any) -> None:
    n = app.state.settings.login_max_failures
    c = make_client(app)
    email = world.a.therapist.email
    for _ in range(n - 1):
        c.post("/api/v1/auth/login", json={"email": email, "password": "wrong-password-1"})
    assert (
        c.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD}).status_code == 200
    )
    for _ in range(n - 1):
        c.post("/api/v1/auth/login", json={"email": email, "password": "wrong-password-1"})
    assert (
        c.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD}).status_code == 200
    )


def test_login_rate_limited_per_ip(tmp_path: Path, db_url: str, world: Any) -> None:
    from backend.main import create_app

    app = create_app(test_settings(tmp_path, db_url, login_ip_per_minute=3))
    c = make_client(app)
    body = {"email": "x@y.example", "password": "whatever-123"}
    codes = [c.post("/api/v1/auth/login", json=body).status_code for _ in range(4)]
    assert codes == [401, 401, 401, 429]
    app.state.db.dispose()


def test_deactivated_user_loses_sessions(app: FastAPI, world: Any, clients: Any) -> None:
    r = clients.a_admin.patch(f"/api/v1/users/{world.a.therapist.id}", json={"is_active": False})
    assert r.status_code == 200, r.text
    assert clients.a_therapist.get("/api/v1/auth/me").status_code == 401
    c = make_client(app)
    r = c.post("/api/v1/auth/login", json={"email": world.a.therapist.email, "password": PASSWORD})
    assert r.status_code == 401


def test_last_admin_cannot_be_demoted(clients: Any, world: Any) -> None:
    r = clients.a_admin.patch(f"/api/v1/users/{world.a.admin.id}", json={"role": "therapist"})
    assert r.status_code == 409 and r.json()["field"] == "body.role"
