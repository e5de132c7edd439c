"""Attack: API-key misuse (issue 9).

Revoked keys, a key lacking the scope, clinic A's key on clinic B's objects, a key (or a robot
token, or a session token) where no key belongs (query string, cookie, other header schemes),
and malformed ``Authorization`` headers. Each is refused with the right status as problem+json,
changes nothing and is audited (``security.denied``, credential kind only, never the key)."""

from __future__ import annotations

from typing import Any

import pytest
from atk_kit import (
    SECURITY_ACTION,
    audit_entries,
    bearer_client,
    changed_tables,
    fingerprint,
    is_problem,
    make_key,
)
from backend_testkit import make_client
from fastapi import FastAPI

pytestmark = pytest.mark.parametrize("db_url", ["sqlite", pytest.param(
    "postgres", marks=[pytest.mark.postgres, pytest.mark.slow])], indirect=True)


def _patient(c: Any, identifier: str) -> str:
    from clinical_factories import patient_body

    r = c.post("/api/v1/patients", json=patient_body(identifier=identifier))
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def test_revoked_key_is_refused_at_once(app: FastAPI, world: Any, clients: Any) -> None:
    kid, key = make_key(app, world.a.id, "soon revoked", ["read:patients", "write:patients"])
    k = bearer_client(app, "soon_revoked", key)
    assert k.get("/api/v1/patients").status_code == 200
    assert clients.a_admin.delete(f"/api/v1/api-keys/{kid}").status_code in (200, 204)
    before = fingerprint(app)
    for method, path in [("GET", "/api/v1/patients"), ("POST", "/api/v1/patients")]:
        r = k.request(method, path, json={"identifier": "X"} if method == "POST" else None)
        assert r.status_code == 401 and is_problem(r), r.text
        assert "revoked" in r.json()["detail"]
    assert not changed_tables(before, fingerprint(app))
    entries = [e for e in audit_entries(app, SECURITY_ACTION)
               if (e.detail or {}).get("credential") == "api-key"]
    assert entries and all(key not in str(e.detail) and key not in e.actor_label
                           for e in entries)


def test_scope_is_enforced_per_operation(app: FastAPI, world: Any) -> None:
    _, key = make_key(app, world.a.id, "read patients only", ["read:patients"])
    k = bearer_client(app, "read_only", key)
    assert k.get("/api/v1/patients").status_code == 200
    before = fingerprint(app)
    for method, path, body in [
        ("POST", "/api/v1/patients", {"identifier": "SCOPE-1"}),
        ("GET", "/api/v1/sessions", None),
        ("GET", "/api/v1/audit", None),
        ("GET", "/api/v1/api-keys", None),
        ("POST", "/api/v1/api-keys", {"name": "escalate", "scopes": ["write:patients"]}),
        ("GET", "/api/v1/auth/me", None),
    ]:
        r = k.request(method, path, json=body)
        expect = 200 if path.endswith("/me") else 403
        assert r.status_code == expect, (method, path, r.status_code, r.text)
    assert k.get("/api/v1/auth/me").json()["scopes"] == ["read:patients"]
    assert not changed_tables(before, fingerprint(app))


def test_key_of_clinic_a_on_clinic_b_objects(app: FastAPI, world: Any, clients: Any) -> None:
    pid = _patient(clients.b_admin, "B-KEYTEST-1")
    before = fingerprint(app)
    for method, body in [("GET", None), ("PATCH", {"notes": "by A's key"}), ("DELETE", None)]:
        r = clients.a_key.request(method, f"/api/v1/patients/{pid}", json=body)
        assert r.status_code == 404 and is_problem(r), (method, r.status_code, r.text)
        assert "B-KEYTEST-1" not in r.text
    assert not changed_tables(before, fingerprint(app))
    assert clients.b_admin.get(f"/api/v1/patients/{pid}").status_code == 200


def test_credentials_where_none_belong(app: FastAPI, world: Any, clients: Any) -> None:
    key, session = world.a.api_key, clients.a_admin.cookies["pneumarm_session"]
    anon = make_client(app)
    tries: list[tuple[dict[str, Any], dict[str, str]]] = [
        ({"params": {"api_key": key}}, {}),
        ({"params": {"access_token": key}}, {}),
        ({"params": {"key": key, "token": key}}, {}),
        ({}, {"X-API-Key": key}),
        ({}, {"Api-Key": key}),
        ({}, {"Cookie": f"pneumarm_session={key}"}),
        ({}, {"Authorization": f"Bearer {session}"}),  # a session token is not a bearer key
        ({}, {"Authorization": f"Token {key}"}),
        ({}, {"Authorization": f"Basic {key}"}),
    ]
    for kwargs, headers in tries:
        r = anon.get("/api/v1/patients", headers=headers, **kwargs)
        assert r.status_code == 401 and is_problem(r), (kwargs, headers, r.status_code)
        assert key not in r.text and session not in r.text


@pytest.mark.parametrize("header", [
    "Bearer", "Bearer ", "Bearer    ", "bearer", "Bearer pk_", "Bearer pk__", "Bearer pk_x_",
    "Bearer pk__secret", "Bearer pk_" + "a" * 40 + "_secret", "Bearer pk_abc_" + "s" * 8000,
    "Bearer pk_abc_def extra", "Bearer\tpk_abc_def", "Bearer pk_' OR '1'='1_x",
    "Bearer pk_%00_x", "Bearer rt_" + "0" * 32 + "_x", "Negotiate abc", ",,,", "Bearer ☃",
])
def test_malformed_authorization_headers(app: FastAPI, header: str) -> None:
    c = make_client(app)
    r = c.get("/api/v1/patients", headers={"Authorization": header.encode("utf-8")})  # type: ignore[dict-item]
    assert r.status_code == 401 and is_problem(r), (header[:40], r.status_code, r.text[:200])
    assert r.headers.get("www-authenticate", "").startswith("Bearer")


def test_mixed_key_id_and_secret(app: FastAPI, world: Any) -> None:
    """Clinic A's key id with clinic B's secret (and the reverse) is not a key."""
    a_id, a_secret = world.a.api_key[3:].split("_", 1)
    b_id, b_secret = world.b.api_key[3:].split("_", 1)
    for forged in (f"pk_{a_id}_{b_secret}", f"pk_{b_id}_{a_secret}"):
        r = bearer_client(app, "forged", forged).get("/api/v1/patients")
        assert r.status_code == 401, r.text
