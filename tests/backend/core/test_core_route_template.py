"""Metric and access-log labels are full route templates, also for routes of nested routers
(the 3D viewer's page sits in a prefix-less router included by the robots' viz router)."""

from __future__ import annotations

import uuid
from typing import Any

from backend_testkit import make_client
from fastapi import FastAPI

from backend.core.middleware import new_request_id


def test_viewer_page_labelled_with_its_full_template(app: FastAPI, clients: Any) -> None:
    rid = uuid.uuid4()
    r = clients.a_therapist.get(f"/api/v1/robots/{rid}/viewer/")
    assert r.status_code == 404  # no such robot; the label is what matters here
    text = make_client(app).get("/metrics").text
    assert (
        'pneumarm_http_requests_total{method="GET",route="/api/v1/robots/{robot_id}/viewer/",'
        'status="404"}' in text
    )
    assert 'route="/{robot_id}/viewer/"' not in text
    assert str(rid) not in text


def test_plain_routes_keep_their_templates(app: FastAPI, clients: Any) -> None:
    clients.a_therapist.get(f"/api/v1/robots/{uuid.uuid4()}/viewer/state")
    clients.a_therapist.get(f"/api/v1/sessions/{uuid.uuid4()}")
    clients.a_therapist.get("/api/v1/patients")
    clients.anon.get("/api/v1/no-such-thing")
    text = make_client(app).get("/metrics").text
    for template in (
        "/api/v1/robots/{robot_id}/viewer/state",
        "/api/v1/sessions/{session_id}",
        "/api/v1/patients",
    ):
        assert f'route="{template}"' in text, template
    assert 'route="<unmatched>"' in text or "no-such-thing" not in text
    assert "no-such-thing" not in text


def test_request_ids_are_32_hex_digits_and_distinct(clients: Any) -> None:
    ids = {new_request_id() for _ in range(1000)}
    assert len(ids) == 1000
    assert all(len(i) == 32 and int(i, 16) >= 0 for i in ids)
    r = clients.anon.get("/healthz")
    assert len(r.headers["x-request-id"]) == 32
    assert (
        clients.anon.get("/healthz", headers={"X-Request-ID": "abcdefgh-1234"}).headers[
            "x-request-id"
        ]
        == "abcdefgh-1234"
    )
