"""Core tables: clinics (the tenant), users, API client keys, robots, login sessions, login
attempts and the audit log.

Secrets are never stored: passwords as argon2id hashes, session tokens, API-key secrets and robot
tokens as SHA-256 hex digests of high-entropy random values.
"""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any

from sqlalchemy import JSON, ForeignKey, Index, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from backend.models.base import Base, TenantMixin, Timestamps, UUIDPk, utcnow

ROLES = ("admin", "therapist")
ROBOT_STATUSES = ("offline", "idle", "running", "fault", "maintenance")


class Clinic(UUIDPk, Timestamps, Base):
    """A clinic: the tenant. Every clinical row belongs to exactly one clinic."""

    __tablename__ = "clinics"

    name: Mapped[str] = mapped_column(String(200), unique=True)


class User(UUIDPk, Timestamps, TenantMixin, Base):
    """A console user: ``admin`` (manages users, robots, keys of the clinic) or ``therapist``."""

    __tablename__ = "users"

    email: Mapped[str] = mapped_column(String(320), unique=True)  # stored lower-cased
    full_name: Mapped[str] = mapped_column(String(200), default="")
    role: Mapped[str] = mapped_column(String(20))
    password_hash: Mapped[str] = mapped_column(String(255))
    is_active: Mapped[bool] = mapped_column(default=True)
    password_changed_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


class ApiKey(UUIDPk, TenantMixin, Base):
    """An API client key for a clinic integration: ``pk_<key_id>_<secret>``; only
    SHA-256(secret) is stored."""

    __tablename__ = "api_keys"

    key_id: Mapped[str] = mapped_column(String(32), unique=True)
    name: Mapped[str] = mapped_column(String(200))
    secret_hash: Mapped[str] = mapped_column(String(64))
    scopes: Mapped[list[str]] = mapped_column(JSON, default=list)
    created_by_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    last_used_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    revoked_at: Mapped[dt.datetime | None] = mapped_column(default=None)


class Robot(UUIDPk, Timestamps, TenantMixin, Base):
    """A robot of a clinic; its controller authenticates with a per-robot token
    (``rt_<robot id hex>_<secret>``, only SHA-256(secret) stored)."""

    __tablename__ = "robots"
    __table_args__ = (UniqueConstraint("clinic_id", "serial"),)

    serial: Mapped[str] = mapped_column(String(100))
    name: Mapped[str] = mapped_column(String(200), default="")
    config_version: Mapped[str] = mapped_column(String(100), default="pneumarm-2022")
    # Hello.robot_config_version of the last link attempt (accepted or refused)
    reported_config_version: Mapped[str | None] = mapped_column(String(100), default=None)
    # Hello.software_version of the last accepted link (the controller's software; FHIR Device)
    reported_software_version: Mapped[str | None] = mapped_column(String(64), default=None)
    calibration: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    status: Mapped[str] = mapped_column(String(20), default="offline")
    token_hash: Mapped[str | None] = mapped_column(String(64), default=None)
    token_created_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    last_seen_at: Mapped[dt.datetime | None] = mapped_column(default=None)


class LoginSession(UUIDPk, TenantMixin, Base):
    """A browser session: the cookie carries a random token; only SHA-256(token) is stored."""

    __tablename__ = "login_sessions"

    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    user_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("users.id", ondelete="CASCADE"), index=True
    )
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[dt.datetime] = mapped_column()
    last_seen_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    ip: Mapped[str] = mapped_column(String(64), default="")
    user_agent: Mapped[str] = mapped_column(String(300), default="")
    revoked_at: Mapped[dt.datetime | None] = mapped_column(default=None)


class LoginAttempt(UUIDPk, Base):
    """One login attempt (for lockout per account and per IP). Not tenant-scoped: the email may
    match no user."""

    __tablename__ = "login_attempts"
    __table_args__ = (
        Index("ix_login_attempts_email_at", "email", "at"),
        Index("ix_login_attempts_ip_at", "ip", "at"),
    )

    at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    email: Mapped[str] = mapped_column(String(320))
    ip: Mapped[str] = mapped_column(String(64))
    success: Mapped[bool] = mapped_column()


class AuditLog(UUIDPk, Base):
    """Who did what to which entity, when and from where. ``detail`` never holds patient data
    (ids and field names only). ``clinic_id`` is null for events with no known clinic (a failed
    login for an unknown email)."""

    __tablename__ = "audit_log"
    __table_args__ = (
        Index("ix_audit_log_clinic_id_at", "clinic_id", "at"),
        Index("ix_audit_log_entity", "entity_type", "entity_id"),
    )

    clinic_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("clinics.id", ondelete="CASCADE"), default=None
    )
    at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    actor_type: Mapped[str] = mapped_column(String(20))  # user | api_key | robot | anonymous
    actor_id: Mapped[str | None] = mapped_column(String(64), default=None)
    actor_label: Mapped[str] = mapped_column(String(320), default="")
    action: Mapped[str] = mapped_column(String(100), index=True)
    entity_type: Mapped[str] = mapped_column(String(100), default="")
    entity_id: Mapped[str | None] = mapped_column(String(64), default=None)
    ip: Mapped[str] = mapped_column(String(64), default="")
    user_agent: Mapped[str] = mapped_column(String(300), default="")
    request_id: Mapped[str] = mapped_column(String(64), default="")
    detail: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    note: Mapped[str] = mapped_column(Text, default="")
