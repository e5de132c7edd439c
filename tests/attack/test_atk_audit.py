"""The audit of refusals (``backend/core/security_audit.py``): what an entry holds, and that a
flood of identical refusals is aggregated instead of flooding the audit log."""

from __future__ import annotations

from typing import Any

import pytest
from atk_kit import SECURITY_ACTION, audit_entries
from backend_testkit import make_client
from fastapi import FastAPI

from backend.core.security_audit import DenialThrottle, SecurityAuditMiddleware

SQLITE = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)


def test_throttle_admits_once_per_window_then_reports_the_suppressed() -> None:
    t = DenialThrottle(window_s=60.0, max_keys=3)
    key = ("who", "GET", "/api/v1/patients", "401")
    assert t.admit(key, now=0.0) == 0
    assert [t.admit(key, now=float(i)) for i in range(1, 6)] == [None] * 5
    assert t.admit(key, now=61.0) == 5  # the next window's entry carries the count
    assert t.admit(("other",), now=61.0) == 0  # keys are independent
    for i in range(5):  # bounded: past max_keys the table starts again
        t.admit((f"k{i}",), now=62.0)
    assert len(t._seen) <= 3


def _middleware(app: FastAPI) -> SecurityAuditMiddleware:
    app.middleware_stack = app.middleware_stack or app.build_middleware_stack()
    layer: Any = app.middleware_stack
    while not isinstance(layer, SecurityAuditMiddleware):
        layer = layer.app
    return layer


@SQLITE
def test_a_flood_of_refusals_writes_one_entry_with_the_count(app: FastAPI, world: Any) -> None:
    c = make_client(app)
    for _ in range(50):
        assert c.get("/api/v1/patients").status_code == 401
    entries = [e for e in audit_entries(app, SECURITY_ACTION)
               if (e.detail or {}).get("route") == "/api/v1/patients"]
    assert len(entries) == 1
    d = entries[0].detail
    assert d == {"method": "GET", "route": "/api/v1/patients", "path": "/api/v1/patients",
                 "status": 401, "reason": "unauthenticated", "credential": "none"}
    assert entries[0].actor_type == "anonymous" and entries[0].ip and entries[0].request_id
    # the window passes: the next refusal is written with the number suppressed meanwhile
    _middleware(app).throttle.window_s = 0.0
    c.get("/api/v1/patients")
    entries = [e for e in audit_entries(app, SECURITY_ACTION)
               if (e.detail or {}).get("route") == "/api/v1/patients"]
    assert len(entries) == 2
    assert sorted((e.detail or {}).get("suppressed", 0) for e in entries) == [0, 49]


@SQLITE
def test_a_refusal_names_the_principal_and_no_data(app: FastAPI, world: Any,
                                                   clients: Any) -> None:
    r = clients.a_therapist.get("/api/v1/audit?action=secret-query-value")
    assert r.status_code == 403
    e = next(e for e in audit_entries(app, SECURITY_ACTION)
             if (e.detail or {}).get("route") == "/api/v1/audit")
    assert e.actor_id == str(world.a.therapist.id) and e.clinic_id == world.a.id
    assert e.detail["reason"] == "forbidden" and "credential" not in e.detail
    assert "secret-query-value" not in str(e.detail)  # never the query string
    # requests outside /api/ (probes, the SPA) and 422 validation feedback are not audited
    before = len(audit_entries(app, SECURITY_ACTION))
    assert clients.a_admin.post("/api/v1/patients", json={"identifier": 5}).status_code == 422
    make_client(app).get("/healthz")
    assert len(audit_entries(app, SECURITY_ACTION)) == before
