"""The in-process principal cache (backend/auth/cache.py): it is really used (a cached
request does not look its session up), and every change of who may authenticate takes
effect on the very next request of this process (logout, password change, role change,
deactivation, API-key revocation, a direct ORM change), never after the TTL."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from typing import Any

import pytest
from backend_testkit import PASSWORD, make_client
from fastapi import FastAPI
from sqlalchemy import event, select
from sqlalchemy.orm import Session

from backend.auth import cache as cache_mod
from backend.auth.cache import Entry, PrincipalCache, cache
from backend.core.security import SESSION_COOKIE, Principal
from backend.models import User


@pytest.fixture
def statements(app: FastAPI) -> Iterator[list[str]]:
    """The SQL the app's read engine runs (the request sessions)."""
    seen: list[str] = []

    def _hook(_conn: Any, _cur: Any, statement: str, *_a: Any) -> None:
        seen.append(statement)

    engine = app.state.db.engine
    event.listen(engine, "before_cursor_execute", _hook)
    yield seen
    event.remove(engine, "before_cursor_execute", _hook)


def _login(app: FastAPI, email: str) -> Any:
    c = make_client(app)
    c.login(email)
    assert c.get("/api/v1/auth/me").status_code == 200  # the cache now holds this session
    return c


def test_a_cached_session_is_not_looked_up_again(
    app: FastAPI, world: Any, statements: list[str]
) -> None:
    c = _login(app, world.a.therapist.email)
    statements.clear()
    assert c.get("/api/v1/patients").status_code == 200
    assert statements, "the request ran no SQL at all"
    assert not [s for s in statements if "login_sessions" in s], statements
    # without the cache entry the same request asks the database again
    cache.clear()
    statements.clear()
    assert c.get("/api/v1/patients").status_code == 200
    assert [s for s in statements if "login_sessions" in s]


def test_logout_ends_a_cached_session_at_once(app: FastAPI, world: Any) -> None:
    c = _login(app, world.a.therapist.email)
    token = c.cookies[SESSION_COOKIE]
    assert c.post("/api/v1/auth/logout").status_code == 204
    replay = make_client(app)
    replay.cookies.set(SESSION_COOKIE, token, domain="testserver.local", path="/")
    r = replay.get("/api/v1/patients")
    assert r.status_code == 401, r.text


def test_deactivation_ends_cached_sessions_at_once(
    app: FastAPI, world: Any, clients: Any
) -> None:
    c = _login(app, world.a.therapist.email)
    r = clients.a_admin.patch(f"/api/v1/users/{world.a.therapist.id}", json={"is_active": False})
    assert r.status_code == 200, r.text
    assert c.get("/api/v1/patients").status_code == 401


def test_password_change_ends_cached_sessions_at_once(
    app: FastAPI, world: Any, clients: Any
) -> None:
    c = _login(app, world.a.therapist.email)
    new = "a-brand-new-passphrase-2026"
    r = clients.a_admin.patch(f"/api/v1/users/{world.a.therapist.id}", json={"password": new})
    assert r.status_code == 200, r.text
    assert c.get("/api/v1/patients").status_code == 401
    fresh = make_client(app)
    fresh.login(world.a.therapist.email, new)
    assert fresh.get("/api/v1/patients").status_code == 200
    assert make_client(app).post(
        "/api/v1/auth/login", json={"email": world.a.therapist.email, "password": PASSWORD}
    ).status_code == 401


def test_role_change_applies_to_cached_sessions_at_once(
    app: FastAPI, world: Any, clients: Any
) -> None:
    c = _login(app, world.a.therapist.email)
    assert c.get("/api/v1/users").status_code == 403  # therapists do not manage users
    r = clients.a_admin.patch(f"/api/v1/users/{world.a.therapist.id}", json={"role": "admin"})
    assert r.status_code == 200, r.text
    assert c.get("/api/v1/users").status_code == 200
    r = clients.a_admin.patch(f"/api/v1/users/{world.a.therapist.id}", json={"role": "therapist"})
    assert r.status_code == 200, r.text
    assert c.get("/api/v1/users").status_code == 403


def test_key_revocation_applies_to_a_cached_key_at_once(app: FastAPI, clients: Any) -> None:
    created = clients.a_admin.post(
        "/api/v1/api-keys", json={"name": "cached", "scopes": ["read:patients"]}
    ).json()
    k = make_client(app)
    k.headers["Authorization"] = f"Bearer {created['key']}"
    assert k.get("/api/v1/patients").status_code == 200
    assert k.get("/api/v1/patients").status_code == 200  # from the cache
    assert clients.a_admin.delete(f"/api/v1/api-keys/{created['id']}").status_code == 200
    r = k.get("/api/v1/patients")
    assert r.status_code == 401 and "revoked" in r.json()["detail"]


def test_a_wrong_secret_never_hits_the_cached_key(app: FastAPI, world: Any) -> None:
    good = make_client(app)
    good.headers["Authorization"] = f"Bearer {world.a.api_key}"
    assert good.get("/api/v1/patients").status_code == 200
    key_id = world.a.api_key.split("_")[1]
    bad = make_client(app)
    bad.headers["Authorization"] = f"Bearer pk_{key_id}_{'A' * 43}"
    assert bad.get("/api/v1/patients").status_code == 401


def test_a_direct_orm_change_invalidates_too(
    app: FastAPI, world: Any, db_session: Session
) -> None:
    """Not only the users service: any committed ORM change of the user does."""
    c = _login(app, world.a.therapist.email)
    user = db_session.scalars(select(User).where(User.id == world.a.therapist.id)).one()
    user.is_active = False
    db_session.commit()
    assert c.get("/api/v1/patients").status_code == 401


def test_cached_unsafe_requests_still_need_the_csrf_header(app: FastAPI, world: Any) -> None:
    c = _login(app, world.a.admin.email)
    del c.headers["X-CSRF-Token"]
    r = c.post("/api/v1/robots", json={"serial": "CACHE-CSRF"})
    assert r.status_code == 403 and r.json()["type"].endswith(":csrf")


# --- the cache itself ------------------------------------------------------------------------


def _entry() -> Entry:
    p = Principal(kind="user", id=uuid.uuid4(), clinic_id=uuid.uuid4(), label="x", role="admin")
    return Entry(p, uuid.uuid4(), None, None)


def test_an_answer_read_before_an_invalidation_is_not_stored() -> None:
    c = PrincipalCache()
    generation = c.generation  # a request starts its database read ...
    c.invalidate(users={uuid.uuid4()})  # ... a revocation commits meanwhile ...
    assert not c.put("s:x", _entry(), generation)  # ... so its (old) answer is refused
    assert c.get("s:x") is None
    assert c.put("s:x", _entry(), c.generation)
    assert c.get("s:x") is not None


def test_invalidation_by_user_and_by_row() -> None:
    c = PrincipalCache()
    a, b = _entry(), _entry()
    c.put("s:a", a, c.generation)
    c.put("s:b", b, c.generation)
    c.invalidate(users={a.principal.id})
    assert c.get("s:a") is None and c.get("s:b") is b
    c.invalidate(rows={b.row_id})
    assert c.get("s:b") is None


def test_entries_expire_after_the_ttl(monkeypatch: pytest.MonkeyPatch) -> None:
    now = [1000.0]
    monkeypatch.setattr(cache_mod.time, "monotonic", lambda: now[0])
    c = PrincipalCache(ttl_s=2.0)
    c.put("s:a", _entry(), c.generation)
    now[0] += 1.9
    assert c.get("s:a") is not None
    now[0] += 0.2
    assert c.get("s:a") is None and len(c) == 0
