"""Clinic A's report objects for the tenant-isolation walker (format:
``tests/backend/security/tenant_samples.py``): webhook endpoints and deliveries, plus valid
bodies for the report routes that take one."""

from __future__ import annotations

from typing import Any

from backend_walker import Sample, SampleContext


def _endpoint(ctx: SampleContext) -> Sample:
    # port 9 (discard) on loopback: deliveries fail at once, nothing leaves the machine
    r = ctx.clients.a_admin.post("/api/v1/webhooks", json={
        "url": "http://127.0.0.1:9/a-secret-hook", "events": ["session.completed"],
        "description": "A secret webhook"})
    assert r.status_code == 201, r.text
    body: dict[str, Any] = r.json()
    return Sample(body["id"], markers=["a-secret-hook", "A secret webhook", body["secret"]])


def _delivery(ctx: SampleContext) -> str:
    ep = ctx.need("endpoint_id")
    r = ctx.clients.a_admin.post(f"/api/v1/webhooks/{ep}/ping")
    assert r.status_code == 202, r.text
    return str(r.json()["id"])


SAMPLES: dict[str, Any] = {"endpoint_id": _endpoint, "delivery_id": _delivery}

BODIES: dict[tuple[str, str], Any] = {
    ("PATCH", "/api/v1/webhooks/{endpoint_id}"): {"description": "changed by B"},
    ("POST", "/api/v1/sessions/{session_id}/rom-assessment"): {"notes": "by B"},
}
