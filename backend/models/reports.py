"""Report tables (issue 8): stored session analyses (per analysis version), clinic webhook
endpoints and their delivery log.

Every row carries ``clinic_id`` (:class:`TenantMixin`). Analysis results are SI (see
``backend.reports.definitions``).
"""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any

from sqlalchemy import JSON, BigInteger, ForeignKey, Index, Integer, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from backend.models.base import Base, TenantMixin, Timestamps, UUIDPk, utcnow

__all__ = [
    "DELIVERY_STATUSES",
    "WEBHOOK_EVENTS",
    "SessionAnalysis",
    "WebhookDelivery",
    "WebhookEndpoint",
]

WEBHOOK_EVENTS = ("session.completed", "report.ready")
DELIVERY_STATUSES = ("pending", "delivered", "failed")


class SessionAnalysis(UUIDPk, TenantMixin, Base):
    """The analysis of one session by one analysis version (``backend.reports.analysis``).

    ``telemetry_samples`` is the session's sample count when it was computed: a session that
    received telemetry since then is analysed again."""

    __tablename__ = "session_analyses"
    __table_args__ = (
        UniqueConstraint("session_id", "analysis_version"),
        Index("ix_session_analyses_clinic_session", "clinic_id", "session_id"),
    )

    session_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("therapy_sessions.id", ondelete="CASCADE")
    )
    analysis_version: Mapped[str] = mapped_column(String(20))
    computed_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    telemetry_samples: Mapped[int] = mapped_column(BigInteger, default=0)
    result: Mapped[dict[str, Any]] = mapped_column(JSON)


class WebhookEndpoint(UUIDPk, Timestamps, TenantMixin, Base):
    """A clinic's webhook receiver. ``secret`` signs every delivery (HMAC-SHA256); it is shown
    once at creation (it must be kept to sign, so it is stored, never returned again)."""

    __tablename__ = "webhook_endpoints"

    url: Mapped[str] = mapped_column(String(2000))
    description: Mapped[str] = mapped_column(String(500), default="")
    secret: Mapped[str] = mapped_column(String(100))
    events: Mapped[list[str]] = mapped_column(JSON, default=list)
    active: Mapped[bool] = mapped_column(default=True)
    created_by_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )


class WebhookDelivery(UUIDPk, TenantMixin, Base):
    """One event for one endpoint and its delivery state (the outbox and the delivery log).

    ``status``: pending (``next_attempt_at`` says when), delivered, or failed (gave up after the
    last retry). ``payload`` holds ids and metrics only, never names or notes."""

    __tablename__ = "webhook_deliveries"
    __table_args__ = (
        Index("ix_webhook_deliveries_due", "status", "next_attempt_at"),
        Index("ix_webhook_deliveries_endpoint_created", "endpoint_id", "created_at"),
    )

    endpoint_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("webhook_endpoints.id", ondelete="CASCADE")
    )
    event: Mapped[str] = mapped_column(String(40))
    event_id: Mapped[uuid.UUID] = mapped_column(default=uuid.uuid4)
    payload: Mapped[dict[str, Any]] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(20), default="pending")
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    next_attempt_at: Mapped[dt.datetime | None] = mapped_column(default=utcnow)
    last_attempt_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    last_status_code: Mapped[int | None] = mapped_column(Integer, default=None)
    last_error: Mapped[str] = mapped_column(String(500), default="")
    delivered_at: Mapped[dt.datetime | None] = mapped_column(default=None)
