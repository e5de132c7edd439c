"""Clinic webhooks: ``session.completed`` and ``report.ready``, HMAC-SHA256 signed, delivered
by a background dispatcher with retries and exponential backoff; every attempt is logged in
``webhook_deliveries``.

Flow (a transactional outbox, so a request never waits for a clinic's server):

1. When a session's status changes to ``completed`` (console, API or robot link: every path
   goes through the ORM), a ``before_flush`` hook adds one pending delivery per subscribed
   endpoint of the session's clinic IN THE SAME TRANSACTION (rolled back with it).
2. After the commit, the :class:`Dispatcher` of that database (one daemon thread, started on
   demand, ending when idle) analyses the session if the clinic awaits ``report.ready``
   (``backend.reports.service.ensure_analysis`` queues it when it stores a new analysis; a
   report request that stores one does too) and sends due deliveries.
3. A delivery is claimed in a short transaction (its next attempt pushed out by a lease, so two
   dispatchers never send it twice), sent OUTSIDE any transaction (no database lock is held
   during network I/O), then marked delivered (2xx) or rescheduled with backoff
   ``min(BACKOFF_MAX_S, BACKOFF_BASE_S * 2 ** (attempt - 1))`` x a random 0.8..1.2, until
   :data:`MAX_ATTEMPTS`, when it is marked failed.

Signature (docs/reports.md shows verification in Python and curl/openssl)::

    X-Pneumarm-Signature: t=<unix seconds>,v1=<hex HMAC-SHA256(secret, "<t>.<raw body>")>

Payloads carry ids, dates and metrics, never names or notes (the receiver fetches details with
its API key).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import hmac
import json
import logging
import random
import secrets
import threading
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import event, inspect
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from backend.models.base import utcnow
from backend.models.clinical import TherapySession
from backend.models.reports import WebhookDelivery

__all__ = [
    "BACKOFF_BASE_S",
    "BACKOFF_MAX_S",
    "MAX_ATTEMPTS",
    "SIGNATURE_HEADER",
    "Dispatcher",
    "SendResult",
    "backoff_s",
    "deliver_due",
    "dispatcher_for",
    "enqueue",
    "new_secret",
    "sign",
    "verify",
]

log = logging.getLogger("pneumarm.webhooks")

SIGNATURE_HEADER = "X-Pneumarm-Signature"
MAX_ATTEMPTS = 8
BACKOFF_BASE_S = 10.0
BACKOFF_MAX_S = 3600.0
LEASE_S = 120.0  # a claimed delivery is not claimed again for this long (crash safety)
SEND_TIMEOUT_S = 10.0
_INFO_COMPLETED = "pneumarm.reports.completed"
_INFO_QUEUED = "pneumarm.reports.queued"


def new_secret() -> str:
    """A fresh endpoint secret (``whsec_`` + 43 url-safe characters, 256 bits)."""
    return "whsec_" + secrets.token_urlsafe(32)


def sign(secret: str, timestamp: int, body: bytes) -> str:
    """The signature header value for ``body`` sent at ``timestamp`` (unix s)."""
    mac = hmac.new(secret.encode(), f"{timestamp}.".encode() + body, hashlib.sha256)
    return f"t={timestamp},v1={mac.hexdigest()}"


def verify(
    secret: str, header: str, body: bytes, tolerance_s: float = 300.0, now: float | None = None
) -> bool:
    """True if ``header`` is a valid signature of ``body`` no older than ``tolerance_s`` (what
    a receiver does; constant-time comparison)."""
    try:
        parts = dict(p.split("=", 1) for p in header.split(","))
        ts = int(parts["t"])
        got = parts["v1"]
    except (KeyError, ValueError):
        return False
    if abs((time.time() if now is None else now) - ts) > tolerance_s:
        return False
    want = sign(secret, ts, body).split("v1=", 1)[1]
    return hmac.compare_digest(want, got)


def backoff_s(attempt: int, rng: random.Random | None = None) -> float:
    """Delay (s) before the attempt after failed attempt number ``attempt`` (from 1)."""
    base = min(BACKOFF_MAX_S, BACKOFF_BASE_S * 2.0 ** max(0, attempt - 1))
    return base * (rng or random).uniform(0.8, 1.2)


def enqueue(db: Session, clinic_id: uuid.UUID, event_name: str, data: dict[str, Any]) -> int:
    """Add one pending delivery of ``event_name`` per subscribed active endpoint of the clinic
    to the caller's transaction; returns how many. Wakes the dispatcher after the commit."""
    from backend.reports.repository import EndpointRepository

    with db.no_autoflush:
        endpoints = EndpointRepository(db, clinic_id).subscribed(event_name)
    now = utcnow()
    for ep in endpoints:
        event_id = uuid.uuid4()
        payload = {
            "id": str(event_id),
            "type": event_name,
            "created_at": now.isoformat().replace("+00:00", "Z"),
            "clinic_id": str(clinic_id),
            "data": data,
        }
        db.add(WebhookDelivery(clinic_id=clinic_id, endpoint_id=ep.id, event=event_name,
                               event_id=event_id, payload=payload, next_attempt_at=now))
    if endpoints:
        db.info[_INFO_QUEUED] = True
    return len(endpoints)


def _iso(t: dt.datetime | None) -> str | None:
    return t.astimezone(dt.UTC).isoformat().replace("+00:00", "Z") if t else None


def session_payload(s: TherapySession) -> dict[str, Any]:
    """Ids and times of a session (no names, notes or outcome text)."""
    return {
        "session_id": str(s.id),
        "patient_id": str(s.patient_id),
        "robot_id": str(s.robot_id) if s.robot_id else None,
        "exercise_version_id": str(s.exercise_version_id),
        "status": s.status,
        "started_at": _iso(s.started_at),
        "ended_at": _iso(s.ended_at),
        "report": f"/api/v1/sessions/{s.id}/report.json",
    }


# --------------------------------------------------------------------------- ORM hooks


def _subscribed(db: Session, clinic_id: uuid.UUID, event_name: str) -> bool:
    from backend.reports.repository import EndpointRepository

    with db.no_autoflush:
        return bool(EndpointRepository(db, clinic_id).subscribed(event_name))


@event.listens_for(Session, "before_flush")
def _on_flush(session: Session, _ctx: Any, _instances: Any) -> None:
    for obj in list(session.dirty):
        if not isinstance(obj, TherapySession):
            continue
        hist = inspect(obj).attrs.status.history
        if hist.added and hist.added[0] == "completed" and "completed" not in (hist.deleted or ()):
            enqueue(session, obj.clinic_id, "session.completed", session_payload(obj))
            if _subscribed(session, obj.clinic_id, "report.ready"):  # analyse only if awaited
                session.info.setdefault(_INFO_COMPLETED, []).append((obj.clinic_id, obj.id))


@event.listens_for(Session, "after_commit")
def _on_commit(session: Session) -> None:
    completed = session.info.pop(_INFO_COMPLETED, [])
    queued = session.info.pop(_INFO_QUEUED, False)
    if not (completed or queued):
        return
    bind = session.get_bind()
    if isinstance(bind, Engine):
        from backend.reports.analysis_queue import queue_for

        if queue_for(bind) is not None:  # the server's analysis queue analyses every finished
            completed = []  # session (its store queues report.ready and wakes this dispatcher)
        dispatcher_for(bind).submit(completed)


@event.listens_for(Session, "after_rollback")
def _on_rollback(session: Session) -> None:
    session.info.pop(_INFO_COMPLETED, None)
    session.info.pop(_INFO_QUEUED, None)


# --------------------------------------------------------------------------- delivery


@dataclass(frozen=True, slots=True)
class SendResult:
    """``status`` HTTP status (None on a transport error), ``error`` text (empty if none)."""

    status: int | None
    error: str = ""


Sender = Callable[[str, bytes, dict[str, str]], SendResult]


def http_sender(url: str, body: bytes, headers: dict[str, str]) -> SendResult:
    """POST ``body`` to ``url`` (httpx, no redirects, :data:`SEND_TIMEOUT_S`)."""
    import httpx

    try:
        r = httpx.post(url, content=body, headers=headers, timeout=SEND_TIMEOUT_S,
                       follow_redirects=False)
    except httpx.HTTPError as exc:
        return SendResult(None, f"{type(exc).__name__}: {exc}"[:500])
    return SendResult(r.status_code, "" if r.is_success else r.text[:200])


def _claim(maker: sessionmaker[Session], now: dt.datetime, limit: int) -> list[dict[str, Any]]:
    from backend.reports.repository import due_deliveries, endpoint_by_id

    jobs: list[dict[str, Any]] = []
    with maker() as db:
        for d in due_deliveries(db, now, limit):
            ep = endpoint_by_id(db, d.endpoint_id, d.clinic_id)
            d.attempts += 1
            d.last_attempt_at = now
            d.next_attempt_at = now + dt.timedelta(seconds=LEASE_S)
            if ep is None or not ep.active:
                d.status, d.last_error, d.next_attempt_at = "failed", "endpoint disabled", None
                continue
            jobs.append({"id": d.id, "url": ep.url, "secret": ep.secret, "event": d.event,
                         "attempt": d.attempts, "payload": d.payload})
        db.commit()
    return jobs


def deliver_due(
    maker: sessionmaker[Session],
    sender: Sender | None = None,
    now: dt.datetime | None = None,
    limit: int = 50,
    rng: random.Random | None = None,
) -> int:
    """Send every due pending delivery once (claim, send, record); returns how many were
    attempted. ``now`` and ``rng`` make tests deterministic."""
    send = sender or http_sender
    now = now or utcnow()
    jobs = _claim(maker, now, limit)
    results: list[tuple[uuid.UUID, int, SendResult]] = []
    for job in jobs:
        body = json.dumps(job["payload"], separators=(",", ":"), sort_keys=True).encode()
        ts = int(time.time())
        headers = {
            "Content-Type": "application/json",
            "User-Agent": "pneumarm-webhooks/1",
            "X-Pneumarm-Event": job["event"],
            "X-Pneumarm-Delivery": str(job["id"]),
            SIGNATURE_HEADER: sign(job["secret"], ts, body),
        }
        results.append((job["id"], job["attempt"], send(job["url"], body, headers)))
    if results:
        with maker() as db:
            for delivery_id, attempt, res in results:
                d = db.get(WebhookDelivery, delivery_id)
                if d is None:
                    continue
                d.last_status_code = res.status
                if res.status is not None and 200 <= res.status < 300:
                    d.status, d.delivered_at, d.next_attempt_at, d.last_error = (
                        "delivered", utcnow(), None, "")
                elif attempt >= MAX_ATTEMPTS:
                    d.status, d.next_attempt_at = "failed", None
                    d.last_error = res.error or f"HTTP {res.status}"
                else:
                    d.next_attempt_at = now + dt.timedelta(seconds=backoff_s(attempt, rng))
                    d.last_error = res.error or f"HTTP {res.status}"
            db.commit()
    return len(jobs)


class Dispatcher:
    """The background worker of one database: analyses completed sessions (then queues
    ``report.ready``) and sends due deliveries. One daemon thread, started by :meth:`submit`,
    ending when there is nothing pending."""

    def __init__(self, engine: Engine, sender: Sender | None = None) -> None:
        self.maker = sessionmaker(bind=engine, expire_on_commit=False)
        self.sender = sender
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._jobs: list[tuple[uuid.UUID, uuid.UUID]] = []
        self._thread: threading.Thread | None = None

    def submit(self, sessions: Iterable[tuple[uuid.UUID, uuid.UUID]] = ()) -> None:
        """Queue (clinic_id, session_id) analyses and wake (or start) the worker."""
        with self._lock:
            self._jobs.extend(sessions)
            self._wake.set()
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="pneumarm-webhooks",
                                                daemon=True)
                self._thread.start()

    def _analyse(self, jobs: list[tuple[uuid.UUID, uuid.UUID]]) -> None:
        from backend.reports.service import ensure_analysis

        for clinic_id, session_id in jobs:
            try:
                with self.maker() as db:
                    ensure_analysis(db, clinic_id, session_id)
                    db.commit()
            except Exception:
                log.exception("analysis of session %s failed", session_id)

    def _run(self) -> None:
        from backend.reports.repository import next_due

        while True:
            self._wake.clear()
            with self._lock:
                jobs, self._jobs = self._jobs, []
            try:
                self._analyse(jobs)
                while deliver_due(self.maker, self.sender):
                    pass
                with self.maker() as db:
                    due = next_due(db)
            except Exception:
                log.exception("webhook dispatcher failed; it restarts on the next event")
                return
            with self._lock:
                if due is None and not self._jobs:
                    self._thread = None
                    return
            wait = 60.0 if due is None else max(0.05, (due - utcnow()).total_seconds())
            self._wake.wait(min(wait, 60.0))


_DISPATCHERS: dict[int, Dispatcher] = {}
_DLOCK = threading.Lock()


def dispatcher_for(engine: Engine) -> Dispatcher:
    """The process-wide dispatcher of ``engine`` (created on first use)."""
    with _DLOCK:
        d = _DISPATCHERS.get(id(engine))
        if d is None or d.maker.kw.get("bind") is not engine:
            d = Dispatcher(engine)
            _DISPATCHERS[id(engine)] = d
        return d
