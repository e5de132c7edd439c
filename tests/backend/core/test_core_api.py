"""Core endpoints: health, readiness, metrics, pagination/sorting, users, robots, audit."""

from __future__ import annotations

from typing import Any

from backend_testkit import make_client
from fastapi import FastAPI

from backend.core.db import make_engine


def test_health_and_readiness(app: FastAPI) -> None:
    c = make_client(app)
    assert c.get("/healthz").json() == {"status": "ok"}
    assert c.get("/readyz").json() == {"status": "ready"}


def test_readiness_fails_without_database(app: FastAPI) -> None:
    app.state.db.engine = make_engine("postgresql+psycopg://nobody@127.0.0.1:9/none")
    r = make_client(app).get("/readyz")
    assert r.status_code == 503
    assert r.headers["content-type"].startswith("application/problem+json")
    assert "9" not in r.json()["detail"]  # no connection details leak
    assert make_client(app).get("/healthz").status_code == 200


def test_metrics_by_route_template(app: FastAPI, clients: Any) -> None:
    r = clients.a_admin.post("/api/v1/robots", json={"serial": "M-1"})
    rid = r.json()["id"]
    clients.a_admin.get(f"/api/v1/robots/{rid}")
    clients.a_admin.get("/api/v1/robots/00000000-0000-0000-0000-000000000000")
    text = make_client(app).get("/metrics").text
    assert 'route="/api/v1/robots/{robot_id}"' in text
    assert (
        'pneumarm_http_requests_total{method="GET",route="/api/v1/robots/{robot_id}",status="404"}'
        in text
    )
    assert "pneumarm_http_request_duration_seconds_bucket" in text
    assert rid not in text and "00000000-0000" not in text


def test_pagination_and_sorting(clients: Any, world: Any) -> None:
    c = clients.a_admin
    for i in range(7):
        assert (
            c.post("/api/v1/robots", json={"serial": f"S-{i:02d}", "name": f"n{6 - i}"}).status_code
            == 201
        )
    page = c.get("/api/v1/robots?limit=3&offset=2&sort=serial").json()
    assert page["total"] == 7 and page["limit"] == 3 and page["offset"] == 2
    assert [r["serial"] for r in page["items"]] == ["S-02", "S-03", "S-04"]
    page = c.get("/api/v1/robots?limit=2&sort=-serial").json()
    assert [r["serial"] for r in page["items"]] == ["S-06", "S-05"]
    page = c.get("/api/v1/robots?sort=name&limit=1").json()
    assert page["items"][0]["name"] == "n0"
    assert c.get("/api/v1/robots?offset=100").json()["items"] == []
    r = c.get("/api/v1/robots?sort=token_hash")
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == "query.sort"
    assert c.get("/api/v1/robots?limit=201").status_code == 422
    assert c.get("/api/v1/robots").json()["limit"] == 50


def test_users_crud_by_admin(clients: Any, world: Any) -> None:
    c = clients.a_admin
    r = c.post(
        "/api/v1/users",
        json={
            "email": "New.Person@A.example",
            "full_name": "New Person",
            "role": "therapist",
            "password": "violet-tram-ocean-42",
        },
    )
    assert r.status_code == 201, r.text
    user = r.json()
    assert user["email"] == "new.person@a.example" and "password_hash" not in user
    assert c.get(f"/api/v1/users/{user['id']}").json()["full_name"] == "New Person"
    r = c.patch(f"/api/v1/users/{user['id']}", json={"role": "admin", "full_name": "NP"})
    assert r.json()["role"] == "admin" and r.json()["full_name"] == "NP"
    emails = [u["email"] for u in c.get("/api/v1/users?sort=email").json()["items"]]
    assert emails == sorted(emails) and world.b.admin.email not in emails
    other = make_client(c.app)
    other.login("new.person@a.example", "violet-tram-ocean-42")
    c.patch(f"/api/v1/users/{user['id']}", json={"password": "another-long-passphrase"})
    assert other.get("/api/v1/auth/me").status_code == 401  # password change ends sessions


def test_robot_update(clients: Any) -> None:
    c = clients.a_admin
    rid = c.post("/api/v1/robots", json={"serial": "U-1"}).json()["id"]
    r = c.patch(
        f"/api/v1/robots/{rid}",
        json={
            "name": "Left bay",
            "status": "maintenance",
            "calibration": {"shoulder_offset_rad": 0.01},
        },
    )
    assert r.status_code == 200, r.text
    assert r.json()["status"] == "maintenance" and r.json()["calibration"] == {
        "shoulder_offset_rad": 0.01
    }
    assert c.patch(f"/api/v1/robots/{rid}", json={"status": "running"}).status_code == 422
    assert c.post("/api/v1/robots", json={"serial": "U-1"}).status_code == 409
    assert c.post("/api/v1/robots", json={"serial": "bad serial\n"}).status_code == 422
    assert clients.a_therapist.get(f"/api/v1/robots/{rid}").status_code == 200
    assert clients.a_therapist.patch(f"/api/v1/robots/{rid}", json={"name": "x"}).status_code == 403


def test_audit_log_filters_and_isolation(clients: Any, world: Any) -> None:
    c = clients.a_admin
    rid = c.post("/api/v1/robots", json={"serial": "AU-1"}).json()["id"]
    c.patch(f"/api/v1/robots/{rid}", json={"name": "x"})
    page = c.get("/api/v1/audit?limit=200").json()
    actions = [e["action"] for e in page["items"]]
    assert {"robot.create", "robot.update", "login.ok"} <= set(actions)
    created = next(e for e in page["items"] if e["action"] == "robot.create")
    assert created["entity_id"] == rid and created["actor_id"] == str(world.a.admin.id)
    assert created["ip"] and created["request_id"]
    only = c.get("/api/v1/audit", params={"action": "robot.*"}).json()["items"]
    assert {e["action"] for e in only} == {"robot.create", "robot.update", "robot.token_create"}
    by_entity = c.get("/api/v1/audit", params={"entity_id": rid, "sort": "at"}).json()["items"]
    assert next(e["action"] for e in by_entity) == "robot.create"
    later = c.get("/api/v1/audit", params={"since": "2999-01-01T00:00:00Z"}).json()
    assert later["total"] == 0
    b_page = clients.b_admin.get("/api/v1/audit?limit=200").json()
    assert all(e["entity_id"] != rid for e in b_page["items"])
    assert world.a.admin.email not in str(b_page)
