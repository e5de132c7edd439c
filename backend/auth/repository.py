"""SQL for authentication.

These lookups are the only ones not bound to a clinic: they *establish* the clinic (a login by
email, a session by its token hash, an API key by its key id, a robot by its id)."""

from __future__ import annotations

import datetime as dt
import uuid
from collections.abc import Sequence
from typing import Any

from sqlalchemy import Row, select, update
from sqlalchemy.orm import Session

from backend.models import ApiKey, LoginAttempt, LoginSession, Robot, User


def user_by_email(db: Session, email: str) -> User | None:
    return db.scalars(select(User).where(User.email == email)).one_or_none()


def session_with_user(db: Session, token_hash: str) -> Row[Any] | None:
    """The session and its user's columns needed to authenticate (one Core query, no ORM
    objects: this runs on every request). Columns: ``session_id, revoked_at, expires_at,
    last_seen_at, user_id, clinic_id, email, role, is_active``."""
    return db.execute(
        select(
            LoginSession.id.label("session_id"),
            LoginSession.revoked_at,
            LoginSession.expires_at,
            LoginSession.last_seen_at,
            User.id.label("user_id"),
            User.clinic_id,
            User.email,
            User.role,
            User.is_active,
        )
        .join(User, User.id == LoginSession.user_id)
        .where(LoginSession.token_hash == token_hash)
    ).one_or_none()


def add_session(db: Session, s: LoginSession) -> None:
    db.add(s)
    db.flush()


def revoke_session_by_hash(db: Session, token_hash: str, now: dt.datetime) -> None:
    db.execute(
        update(LoginSession)
        .where(LoginSession.token_hash == token_hash, LoginSession.revoked_at.is_(None))
        .values(revoked_at=now)
    )


def revoke_user_sessions(db: Session, user_id: uuid.UUID, now: dt.datetime) -> None:
    db.execute(
        update(LoginSession)
        .where(LoginSession.user_id == user_id, LoginSession.revoked_at.is_(None))
        .values(revoked_at=now)
    )


def touch_session(db: Session, session_id: uuid.UUID, now: dt.datetime) -> None:
    db.execute(
        update(LoginSession)
        .where(LoginSession.id == session_id)
        .values(last_seen_at=now)
        .execution_options(auth_cache_neutral=True)  # no effect on who may log in
    )


def add_attempt(db: Session, attempt: LoginAttempt) -> None:
    db.add(attempt)


def recent_attempts(db: Session, email: str, since: dt.datetime) -> Sequence[LoginAttempt]:
    """Attempts for ``email`` at or after ``since``, oldest first."""
    return db.scalars(
        select(LoginAttempt)
        .where(LoginAttempt.email == email, LoginAttempt.at >= since)
        .order_by(LoginAttempt.at)
    ).all()


def api_key_by_key_id(db: Session, key_id: str) -> ApiKey | None:
    return db.scalars(select(ApiKey).where(ApiKey.key_id == key_id)).one_or_none()


def touch_api_key(db: Session, key_pk: uuid.UUID, now: dt.datetime) -> None:
    db.execute(
        update(ApiKey)
        .where(ApiKey.id == key_pk)
        .values(last_used_at=now)
        .execution_options(auth_cache_neutral=True)  # no effect on who may authenticate
    )


def robot_by_id(db: Session, robot_id: uuid.UUID) -> Robot | None:
    return db.get(Robot, robot_id)
