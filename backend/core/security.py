"""Security primitives: password hashing and policy, random tokens and their hashes, scopes,
CSRF tokens and the :class:`Principal` (who is calling).

- Passwords: argon2id (argon2-cffi), cost from the settings.
- Session tokens, API-key secrets and robot tokens: 256-bit random values; only their SHA-256
  is stored (high entropy makes a slow hash unnecessary and keeps per-request checks cheap).
- CSRF: signed double submit. The readable cookie ``pneumarm_csrf`` holds
  HMAC-SHA256(secret_key, session token); unsafe cookie-authenticated requests must echo it in
  ``X-CSRF-Token``.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import uuid
from dataclasses import dataclass, field
from typing import Literal

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError

from backend.core.errors import ValidationProblem
from backend.core.settings import Settings

SESSION_COOKIE = "pneumarm_session"
CSRF_COOKIE = "pneumarm_csrf"
CSRF_HEADER = "X-CSRF-Token"

Role = Literal["admin", "therapist"]

SCOPES: dict[str, str] = {
    "read:patients": "read patients",
    "write:patients": "create and change patients",
    "read:exercises": "read exercises",
    "write:exercises": "create and change exercises",
    "read:plans": "read therapy plans",
    "write:plans": "create and change therapy plans",
    "read:sessions": "read therapy sessions, their events and telemetry",
    "write:sessions": "create and drive therapy sessions",
    "read:assessments": "read clinical assessments",
    "write:assessments": "record clinical assessments",
    "read:reports": "read reports and exports",
    "read:robots": "read the clinic's robots",
}
"""Scopes an API key may hold. Users (admin or therapist) hold all of them within their clinic."""

MIN_PASSWORD_LEN = 12
COMMON_PASSWORDS = frozenset(
    {
        "123456789012", "1234567890123", "12345678901234", "password1234", "password12345",
        "passwordpassword", "qwertyuiop12", "qwertyuiopas", "1q2w3e4r5t6y", "1qaz2wsx3edc",
        "qwerty123456", "iloveyou1234", "adminadmin12", "administrator", "letmein12345",
        "welcome12345", "changeme1234", "abc123456789", "aaaaaaaaaaaa", "111111111111",
        "000000000000", "monkey123456", "dragon123456", "football1234", "baseball1234",
        "sunshine1234", "princess1234", "superman1234", "trustno11234", "password123!",
        "password2024", "password2025", "password2026", "p@ssw0rd1234", "qwertyqwerty",
        "asdfghjkl123", "zxcvbnm12345", "hospital1234", "clinic123456", "therapist123",
        "pneumarm1234", "rehabilitation",
    }
)


def make_password_hasher(settings: Settings) -> PasswordHasher:
    """argon2id with the configured cost."""
    return PasswordHasher(
        time_cost=settings.argon2_time_cost,
        memory_cost=settings.argon2_memory_kib,
        parallelism=settings.argon2_parallelism,
    )


def check_password_policy(password: str, email: str, *, field: str = "body.password") -> None:
    """Raise :class:`ValidationProblem` naming ``field`` unless ``password`` is at least
    :data:`MIN_PASSWORD_LEN` characters, differs from the email (and its local part) and is not a
    common password."""
    reason = None
    lowered = password.lower()
    email_l = email.lower()
    if len(password) < MIN_PASSWORD_LEN:
        reason = f"must have at least {MIN_PASSWORD_LEN} characters (got {len(password)})"
    elif lowered in (email_l, email_l.split("@", 1)[0]):
        reason = "must not be the email address"
    elif lowered in COMMON_PASSWORDS or len(set(password)) < 4:
        reason = "is too common or too repetitive"
    if reason:
        raise ValidationProblem(f"password {reason}", field=field)


def verify_password(hasher: PasswordHasher, password_hash: str, password: str) -> bool:
    try:
        return hasher.verify(password_hash, password)
    except (VerifyMismatchError, VerificationError, InvalidHashError):
        return False


def new_token(nbytes: int = 32) -> str:
    """A URL-safe random token with ``nbytes`` of entropy."""
    return secrets.token_urlsafe(nbytes)


def hash_token(token: str) -> str:
    """SHA-256 hex digest of a high-entropy token (what the database stores)."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def tokens_equal(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode("utf-8"), b.encode("utf-8"))


def csrf_token_for(session_token: str, secret_key: str) -> str:
    """The CSRF token bound to a session token (see module doc)."""
    return hmac.new(
        secret_key.encode("utf-8"), b"csrf:" + session_token.encode("utf-8"), hashlib.sha256
    ).hexdigest()


@dataclass(frozen=True, slots=True)
class Principal:
    """The authenticated caller: a user (``kind="user"``, with ``role``) or an API client key
    (``kind="api_key"``, with ``scopes``). ``clinic_id`` is the tenant every query is bound to."""

    kind: Literal["user", "api_key"]
    id: uuid.UUID
    clinic_id: uuid.UUID
    label: str
    role: Role | None = None
    scopes: frozenset[str] = field(default_factory=frozenset)

    @property
    def is_admin(self) -> bool:
        return self.kind == "user" and self.role == "admin"

    def has_scope(self, scope: str) -> bool:
        if self.kind == "user":
            return True
        return scope in self.scopes
