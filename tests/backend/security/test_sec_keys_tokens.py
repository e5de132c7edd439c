"""API client keys (scopes, revocation, last use), robot tokens and the password policy."""

from __future__ import annotations

from typing import Any

import pytest
from backend_testkit import make_client
from fastapi import FastAPI
from sqlalchemy import select

from backend.auth.service import authenticate_robot_token
from backend.core.errors import AuthenticationError, ValidationProblem
from backend.core.security import check_password_policy
from backend.models import ApiKey, AuditLog


def _key_client(app: FastAPI, key: str) -> Any:
    c = make_client(app, "key")
    c.headers["Authorization"] = f"Bearer {key}"
    return c


def test_admin_creates_key_shown_once_and_scopes_apply(app: FastAPI, clients: Any) -> None:
    r = clients.a_admin.post("/api/v1/api-keys", json={"name": "EHR", "scopes": ["read:robots"]})
    assert r.status_code == 201, r.text
    created = r.json()
    key = created["key"]
    assert key.startswith(f"pk_{created['key_id']}_")
    listed = clients.a_admin.get("/api/v1/api-keys").json()["items"]
    assert all("key" not in item for item in listed)  # shown only once
    with app.state.db.reader() as s:
        row = s.scalars(select(ApiKey).where(ApiKey.key_id == created["key_id"])).one()
        assert key.split("_", 2)[2] not in row.secret_hash
    c = _key_client(app, key)
    assert c.get("/api/v1/robots").status_code == 200
    assert c.get("/api/v1/auth/me").json()["scopes"] == ["read:robots"]
    assert c.get("/api/v1/users").status_code == 403  # admin-only, keys are not users
    # no cookie, so no CSRF: the POST is refused for the role, not for CSRF
    r = c.post("/api/v1/robots", json={"serial": "K-1"})
    assert r.status_code == 403 and not r.json()["type"].endswith(":csrf")
    with app.state.db.reader() as s:
        assert (
            s.scalars(select(ApiKey).where(ApiKey.key_id == created["key_id"])).one().last_used_at
        )
        actions = set(s.scalars(select(AuditLog.action)).all())
    assert "api_key.create" in actions


def test_key_without_scope_is_refused(app: FastAPI, clients: Any) -> None:
    r = clients.a_admin.post(
        "/api/v1/api-keys", json={"name": "reports", "scopes": ["read:reports"]}
    )
    c = _key_client(app, r.json()["key"])
    r = c.get("/api/v1/robots")
    assert r.status_code == 403 and "read:robots" in r.json()["detail"]


def test_unknown_scope_is_422(clients: Any) -> None:
    r = clients.a_admin.post("/api/v1/api-keys", json={"name": "x", "scopes": ["root:all"]})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == "body.scopes"


def test_revoked_key_stops_working(app: FastAPI, clients: Any) -> None:
    r = clients.a_admin.post("/api/v1/api-keys", json={"name": "tmp", "scopes": ["read:robots"]})
    created = r.json()
    c = _key_client(app, created["key"])
    assert c.get("/api/v1/robots").status_code == 200
    r = clients.a_admin.delete(f"/api/v1/api-keys/{created['id']}")
    assert r.status_code == 200 and r.json()["revoked_at"]
    r = c.get("/api/v1/robots")
    assert r.status_code == 401 and "revoked" in r.json()["detail"]
    with app.state.db.reader() as s:
        assert "api_key.revoke" in set(s.scalars(select(AuditLog.action)).all())


@pytest.mark.parametrize(
    "header",
    [
        "Bearer pk_nope",
        "Bearer pk_abc_wrongsecret",
        "Basic dXNlcjpwYXNz",
        "Bearer ",
        "Bearer rt_x_y",
    ],
)
def test_bad_credentials_are_401(app: FastAPI, header: str) -> None:
    c = make_client(app)
    r = c.get("/api/v1/auth/me", headers={"Authorization": header})
    assert r.status_code == 401
    assert r.headers["content-type"].startswith("application/problem+json")
    assert "www-authenticate" in r.headers


def test_wrong_secret_of_a_real_key_is_401(app: FastAPI, world: Any) -> None:
    key_id = world.a.api_key.split("_")[1]
    c = _key_client(app, f"pk_{key_id}_{'A' * 43}")
    assert c.get("/api/v1/auth/me").status_code == 401


def test_robot_token_helper(app: FastAPI, clients: Any) -> None:
    r = clients.a_admin.post("/api/v1/robots", json={"serial": "RB-1"})
    assert r.status_code == 201
    robot = r.json()
    token = robot["token"]
    with app.state.db.reader() as s:
        assert str(authenticate_robot_token(s, token).id) == robot["id"]
        for bad in (token[:-2] + "xx", "rt_nothex_abc", "pk_a_b", token.replace("rt_", "")):
            with pytest.raises(AuthenticationError):
                authenticate_robot_token(s, bad)
    r = clients.a_admin.post(f"/api/v1/robots/{robot['id']}/token")
    assert r.status_code == 200
    new = r.json()["token"]
    with app.state.db.reader() as s:
        with pytest.raises(AuthenticationError):
            authenticate_robot_token(s, token)  # the old one stopped working
        assert str(authenticate_robot_token(s, new).id) == robot["id"]
        actions = list(s.scalars(select(AuditLog.action)).all())
    assert actions.count("robot.token_create") == 2
    assert "token" not in clients.a_admin.get(f"/api/v1/robots/{robot['id']}").json()


@pytest.mark.parametrize(
    ("password", "reason"),
    [
        ("short-pw", "at least 12"),
        ("anna.rossi@clinic.example", "email"),
        ("anna.rossi", "at least 12"),
        ("password1234", "common"),
        ("aaaaaaaaaaaaaaaa", "common"),
        ("PASSWORDPASSWORD", "common"),
    ],
)
def test_password_policy_refuses(password: str, reason: str) -> None:
    with pytest.raises(ValidationProblem) as err:
        check_password_policy(password, "anna.rossi@clinic.example")
    assert reason in str(err.value.detail) and err.value.field == "body.password"


def test_password_policy_accepts_a_passphrase() -> None:
    check_password_policy("violet-tram-ocean-42", "anna.rossi@clinic.example")


def test_password_policy_applies_to_user_creation(clients: Any) -> None:
    r = clients.a_admin.post(
        "/api/v1/users",
        json={
            "email": "new@a.example",
            "full_name": "New",
            "role": "therapist",
            "password": "password1234",
        },
    )
    assert r.status_code == 422 and r.json()["field"] == "body.password"
    r = clients.a_admin.post(
        "/api/v1/users",
        json={
            "email": "new@a.example",
            "full_name": "New",
            "role": "therapist",
            "password": "violet-tram-ocean-42",
        },
    )
    assert r.status_code == 201, r.text
    assert "password" not in r.text.lower() or "password_hash" not in r.json()
    r = clients.a_admin.post(
        "/api/v1/users",
        json={
            "email": "NEW@a.example",
            "full_name": "Dup",
            "role": "therapist",
            "password": "violet-tram-ocean-42",
        },
    )
    assert r.status_code == 409 and r.json()["field"] == "body.email"
