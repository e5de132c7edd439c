"""Clinic webhooks: signatures, the outbox in the completing transaction, retries with backoff,
the delivery log, admin-only management, and a real signed delivery to a local receiver that
never blocks the request."""

from __future__ import annotations

import datetime as dt
import json
import random
import threading
import time
import uuid
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest
from fastapi import FastAPI
from report_helpers import ok, run_session, scenario
from sqlalchemy import select

from backend.models.reports import WebhookDelivery
from backend.reports import webhooks as wh


def test_signature_roundtrip_and_tampering() -> None:
    secret = wh.new_secret()
    body = b'{"type":"report.ready"}'
    now = int(time.time())
    header = wh.sign(secret, now, body)
    assert header.startswith(f"t={now},v1=") and len(header.split("v1=")[1]) == 64
    assert wh.verify(secret, header, body)
    assert not wh.verify(secret, header, body + b" ")
    assert not wh.verify("whsec_other", header, body)
    assert not wh.verify(secret, wh.sign(secret, now - 3600, body), body)  # replayed later
    assert not wh.verify(secret, "garbage", body)


def test_backoff_grows_exponentially_and_is_capped() -> None:
    rng = random.Random(1)
    delays = [wh.backoff_s(k, rng) for k in range(1, 12)]
    for k, d in enumerate(delays[:6], start=1):
        assert 0.8 * wh.BACKOFF_BASE_S * 2 ** (k - 1) <= d <= 1.2 * wh.BACKOFF_BASE_S * 2 ** (k - 1)
    assert max(delays) <= 1.2 * wh.BACKOFF_MAX_S


def _endpoint(client: Any, url: str, events: list[str]) -> dict[str, Any]:
    return ok(client.post("/api/v1/webhooks", json={"url": url, "events": events}), 201)  # type: ignore[no-any-return]


def _deliveries(app: FastAPI, **where: Any) -> list[WebhookDelivery]:
    with app.state.db.reader() as s:
        stmt = select(WebhookDelivery).order_by(WebhookDelivery.created_at)
        for k, v in where.items():
            stmt = stmt.where(getattr(WebhookDelivery, k) == v)
        return list(s.scalars(stmt))


def test_management_is_for_admins_and_the_secret_is_shown_once(
    app: FastAPI, world: Any, clients: Any
) -> None:
    ep = _endpoint(clients.a_admin, "http://127.0.0.1:9/hook", ["report.ready"])
    assert ep["secret"].startswith("whsec_")
    got = ok(clients.a_admin.get(f"/api/v1/webhooks/{ep['id']}"))
    assert "secret" not in got and ep["secret"] not in json.dumps(got)
    listed = ok(clients.a_admin.get("/api/v1/webhooks"))
    assert listed["total"] == 1 and ep["secret"] not in json.dumps(listed)
    for who in (clients.a_therapist, clients.a_key):
        assert who.get("/api/v1/webhooks").status_code == 403
        assert who.post("/api/v1/webhooks", json={"url": "http://127.0.0.1:9/x",
                                                  "events": ["report.ready"]}).status_code == 403
    rotated = ok(clients.a_admin.post(f"/api/v1/webhooks/{ep['id']}/rotate-secret"))
    assert rotated["secret"] != ep["secret"]
    ch = ok(clients.a_admin.patch(f"/api/v1/webhooks/{ep['id']}",
                                  json={"events": ["session.completed"], "active": False}))
    assert ch["events"] == ["session.completed"] and ch["active"] is False
    bad = clients.a_admin.post("/api/v1/webhooks", json={"url": "ftp://x.example/h",
                                                         "events": ["report.ready"]})
    assert bad.status_code == 422
    with pytest.raises(Exception, match="https"):
        from backend.reports.interop import check_url

        check_url("http://clinic.example/hook", dev=False)
    assert clients.b_admin.get(f"/api/v1/webhooks/{ep['id']}").status_code == 404
    r = clients.a_admin.delete(f"/api/v1/webhooks/{ep['id']}")
    assert r.status_code == 204


def test_completion_queues_deliveries_in_the_same_transaction(
    app: FastAPI, world: Any, clients: Any
) -> None:
    a = clients.a_admin
    on = _endpoint(a, "http://127.0.0.1:9/on", ["session.completed"])
    _endpoint(a, "http://127.0.0.1:9/other-event", ["report.ready"])
    off = _endpoint(a, "http://127.0.0.1:9/off", ["session.completed"])
    ok(a.patch(f"/api/v1/webhooks/{off['id']}", json={"active": False}))
    _endpoint(clients.b_admin, "http://127.0.0.1:9/b", ["session.completed"])
    sc = scenario(app, a, world.a.id)
    sid = run_session(app, a, sc, world.a.id, seconds=5.0, complete=False)
    assert _deliveries(app, event="session.completed") == []
    # a rolled-back completion leaves no delivery
    from backend.sessions.service import Actor, apply_action

    with app.state.db.writer() as s:
        apply_action(s, Actor("system", None, world.a.id, "test"), uuid.UUID(sid), "complete")
        s.flush()
        queued = s.scalars(select(WebhookDelivery)).all()  # visible inside the transaction
        assert len(queued) == 1
        s.rollback()
    assert _deliveries(app, event="session.completed") == []
    ok(a.post(f"/api/v1/sessions/{sid}/complete", json={}))
    (d,) = _deliveries(app, event="session.completed")
    assert str(d.endpoint_id) == on["id"] and d.clinic_id == world.a.id
    data = d.payload["data"]
    assert data["session_id"] == sid and data["status"] == "completed"
    assert "Bianchi" not in json.dumps(d.payload)  # ids only, no names


class _NoDispatcher:
    def submit(self, *_: Any) -> None:
        pass


def test_retries_with_backoff_then_delivered_or_failed(
    app: FastAPI, world: Any, clients: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(wh, "dispatcher_for", lambda engine: _NoDispatcher())  # driven by hand
    a = clients.a_admin
    ep = _endpoint(a, "http://127.0.0.1:9/retry", ["session.completed"])
    ok(a.post(f"/api/v1/webhooks/{ep['id']}/ping"), 202)
    maker = app.state.db.writer
    calls: list[dict[str, Any]] = []

    def failing(url: str, body: bytes, headers: dict[str, str]) -> wh.SendResult:
        calls.append({"url": url, "body": body, "headers": headers})
        return wh.SendResult(503, "busy")

    t0 = dt.datetime.now(dt.UTC) + dt.timedelta(seconds=5)
    assert wh.deliver_due(maker, failing, now=t0, rng=random.Random(0)) == 1
    (d,) = _deliveries(app, event="ping")
    assert d.status == "pending" and d.attempts == 1 and d.last_status_code == 503
    wait = (d.next_attempt_at - t0).total_seconds()
    assert 0.8 * wh.BACKOFF_BASE_S <= wait <= 1.2 * wh.BACKOFF_BASE_S
    assert wh.deliver_due(maker, failing, now=t0) == 0  # not due yet
    # the headers carry a valid signature of the exact body
    with app.state.db.reader() as s:
        from backend.models.reports import WebhookEndpoint

        secret = s.get(WebhookEndpoint, uuid.UUID(ep["id"])).secret  # type: ignore[union-attr]
    assert wh.verify(secret, calls[0]["headers"][wh.SIGNATURE_HEADER], calls[0]["body"])
    assert calls[0]["headers"]["X-Pneumarm-Event"] == "ping"
    now = t0
    for _ in range(2, wh.MAX_ATTEMPTS + 1):
        now = now + dt.timedelta(seconds=2 * wh.BACKOFF_MAX_S)
        assert wh.deliver_due(maker, failing, now=now) == 1
    (d,) = _deliveries(app, event="ping")
    assert d.status == "failed" and d.attempts == wh.MAX_ATTEMPTS and d.next_attempt_at is None
    log = ok(a.get(f"/api/v1/webhooks/{ep['id']}/deliveries"))
    assert log["items"][0]["status"] == "failed" and log["items"][0]["last_error"] == "busy"
    ok(a.post(f"/api/v1/webhooks/{ep['id']}/deliveries/{d.id}/redeliver"), 202)
    ok_sender = lambda u, b, h: wh.SendResult(204)  # noqa: E731
    assert wh.deliver_due(maker, ok_sender, now=now + dt.timedelta(seconds=1)) == 1
    (d,) = _deliveries(app, event="ping")
    assert d.status == "delivered" and d.delivered_at is not None


class _Receiver:
    """A local webhook receiver (127.0.0.1, free port) that verifies signatures. Requests are
    held until ``release`` is set (to show that the console never waits for them)."""

    def __init__(self) -> None:
        self.secret = ""
        self.got: list[dict[str, Any]] = []
        self.started = threading.Event()
        self.release = threading.Event()
        outer = self

        class H(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                body = self.rfile.read(int(self.headers["Content-Length"]))
                outer.started.set()
                outer.release.wait(10)
                valid = wh.verify(outer.secret, self.headers[wh.SIGNATURE_HEADER], body)
                outer.got.append({"valid": valid, "event": self.headers["X-Pneumarm-Event"],
                                  "payload": json.loads(body)})
                self.send_response(200 if valid else 400)
                self.send_header("Content-Length", "0")
                self.end_headers()

            def log_message(self, *args: Any) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), H)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/hooks/pneumarm"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def wait_for(self, n: int, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while len(self.got) < n and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(self.got) >= n, f"received {len(self.got)} of {n} deliveries"


@pytest.fixture
def receiver() -> Iterator[_Receiver]:
    r = _Receiver()
    yield r
    r.release.set()
    r.server.shutdown()
    r.server.server_close()


def test_signed_delivery_to_a_local_receiver_never_blocks_the_request(
    app: FastAPI, world: Any, clients: Any, receiver: _Receiver
) -> None:
    a = clients.a_admin
    ep = _endpoint(a, receiver.url, ["session.completed", "report.ready"])
    receiver.secret = ep["secret"]
    sc = scenario(app, a, world.a.id)
    sid = run_session(app, a, sc, world.a.id, seconds=8.0, complete=False)
    ok(a.post(f"/api/v1/sessions/{sid}/complete", json={}))
    # the console answered while the receiver still holds the first delivery
    assert receiver.started.wait(30), "no delivery arrived"
    assert receiver.got == []
    receiver.release.set()
    receiver.wait_for(2)
    events = {g["event"]: g for g in receiver.got}
    assert set(events) == {"session.completed", "report.ready"}
    assert all(g["valid"] for g in receiver.got)
    ready = events["report.ready"]["payload"]["data"]
    assert ready["session_id"] == sid and ready["analysis_version"]
    assert ready["report"]["pdf"] == f"/api/v1/sessions/{sid}/report.pdf"
    assert ready["metrics_si"]["repetitions_completed"] is not None
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        log = ok(a.get(f"/api/v1/webhooks/{ep['id']}/deliveries"))
        if all(x["status"] == "delivered" for x in log["items"]) and log["total"] == 2:
            break
        time.sleep(0.05)
    assert log["total"] == 2 and {x["status"] for x in log["items"]} == {"delivered"}
    assert {x["attempts"] for x in log["items"]} == {1}
