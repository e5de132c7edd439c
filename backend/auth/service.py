"""Authentication logic: who is calling (session cookie, API key, robot token) and the login
flow with per-account lockout. No SQL here (see :mod:`backend.auth.repository`), no commits."""

from __future__ import annotations

import datetime as dt
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from argon2 import PasswordHasher
from fastapi import Request
from sqlalchemy.orm import Session

from backend import audit
from backend.auth import repository as repo
from backend.auth.cache import Entry, cache
from backend.core.db import SAFE_METHODS, defer_write
from backend.core.errors import AuthenticationError, CSRFError, RateLimitedError
from backend.core.security import (
    CSRF_COOKIE,
    CSRF_HEADER,
    SESSION_COOKIE,
    Principal,
    Role,
    csrf_token_for,
    hash_token,
    new_token,
    tokens_equal,
    verify_password,
)
from backend.core.settings import Settings
from backend.models import LoginAttempt, LoginSession, Robot, User, utcnow

TOUCH_EVERY = dt.timedelta(minutes=1)
API_KEY_PREFIX = "pk_"
ROBOT_TOKEN_PREFIX = "rt_"

# A valid argon2id hash of a random password: verified against when the email is unknown so
# that a login for a missing account costs the same time as one with a wrong password.
_DUMMY_HASHES: dict[tuple[int, int, int], str] = {}


def _dummy_hash(hasher: PasswordHasher) -> str:
    key = (hasher.time_cost, hasher.memory_cost, hasher.parallelism)
    if key not in _DUMMY_HASHES:
        _DUMMY_HASHES[key] = hasher.hash(new_token(16))
    return _DUMMY_HASHES[key]


# --- who is calling ----------------------------------------------------------------------------


def cached_principal(request: Request, db: Session) -> Principal | None:
    """The :class:`Principal` of ``request`` from the in-process cache
    (:mod:`backend.auth.cache`), or None when the database must be asked
    (:func:`authenticate_request`). No I/O: safe to call in the event loop. Expiry and, for
    unsafe cookie requests, the CSRF header are checked as on the database path."""
    hit = cached_principal_and_stamp(request)
    if hit is None:
        return None
    principal, stamp = hit
    if stamp is not None:
        _side_write(request, db, stamp)
    return principal


def cached_principal_and_stamp(
    request: Request,
) -> tuple[Principal, Callable[[Session], object] | None] | None:
    """:func:`cached_principal` for callers without an ORM session (the read paths of
    :mod:`backend.core.readpath`): the principal and the last-seen stamp to write after the
    request's read (or None when the stamp is fresh), or None on a cache miss."""
    auth = request.headers.get("authorization")
    if auth is not None:
        scheme, _, credential = auth.partition(" ")
        if scheme.lower() != "bearer" or not credential.strip():
            return None
        entry = cache.get("k:" + hash_token(credential.strip()))
        if entry is None:
            return None
        touch = repo.touch_api_key
    else:
        token = request.cookies.get(SESSION_COOKIE)
        if not token:
            return None
        entry = cache.get("s:" + hash_token(token))
        if entry is None or entry.expires_at is None or entry.expires_at <= utcnow():
            return None
        if request.method not in SAFE_METHODS:
            _check_csrf(request, token)
        touch = repo.touch_session
    now = utcnow()
    stamp: Callable[[Session], object] | None = None
    if entry.last_seen_at is None or now - entry.last_seen_at > TOUCH_EVERY:
        entry.last_seen_at = now
        row_id = entry.row_id

        def stamp(s: Session) -> object:
            return touch(s, row_id, now)

    return entry.principal, stamp


def credential_key(request: Request) -> str | None:
    """The principal cache's key of the credential ``request`` presents (``k:``/``s:`` and the
    SHA-256 of the API key or session token), or None when it presents none usable."""
    auth = request.headers.get("authorization")
    if auth is not None:
        scheme, _, credential = auth.partition(" ")
        if scheme.lower() != "bearer" or not credential.strip():
            return None
        return "k:" + hash_token(credential.strip())
    token = request.cookies.get(SESSION_COOKIE)
    return "s:" + hash_token(token) if token else None


def authenticate_request(request: Request, db: Session) -> Principal:
    """The :class:`Principal` of ``request`` or :class:`AuthenticationError` (401).

    ``Authorization: Bearer pk_...`` selects API-key auth (no cookie, so no CSRF check);
    otherwise the session cookie, and for unsafe methods the CSRF header must match.
    Successful lookups are cached (:mod:`backend.auth.cache`); :func:`cached_principal` is
    the fast path."""
    auth = request.headers.get("authorization")
    if auth is not None:
        scheme, _, credential = auth.partition(" ")
        if scheme.lower() != "bearer" or not credential.strip():
            raise AuthenticationError("use 'Authorization: Bearer <api key>'", headers=_www())
        return _authenticate_api_key(request, db, credential.strip())
    token = request.cookies.get(SESSION_COOKIE)
    if not token:
        raise AuthenticationError("log in first (no session cookie)", headers=_www())
    return _authenticate_session(request, db, token)


def _www() -> dict[str, str]:
    return {"WWW-Authenticate": 'Bearer realm="pneumarm"'}


def _live_session(db: Session, token_hash: str, now: dt.datetime) -> Any | None:
    """The session row of ``token_hash`` (see :func:`repo.session_with_user`) if it is still
    valid: not revoked, not expired, its user active; else None."""
    row = repo.session_with_user(db, token_hash)
    if row is None or row.revoked_at is not None or row.expires_at <= now or not row.is_active:
        return None
    return row


def _user_principal(row: Any) -> Principal:
    return Principal(
        kind="user",
        id=row.user_id,
        clinic_id=row.clinic_id,
        label=row.email,
        role=_role(row.role),
    )


def session_principal(db: Session, token: str) -> Principal | None:
    """The user logged in with session cookie value ``token``, or None when the session is
    unknown or has ended: the check of :func:`authenticate_request` for callers that are not
    HTTP requests (the console's WebSockets). No CSRF (a WebSocket handshake is a GET), no
    last-seen stamp."""
    row = _live_session(db, hash_token(token), utcnow())
    return None if row is None else _user_principal(row)


def _authenticate_session(request: Request, db: Session, token: str) -> Principal:
    generation = cache.generation  # before the read (see PrincipalCache.put)
    token_hash = hash_token(token)
    now = utcnow()
    row = _live_session(db, token_hash, now)
    if row is None:
        raise AuthenticationError("the session is unknown or has ended", headers=_www())
    if request.method not in SAFE_METHODS:
        _check_csrf(request, token)
    last_seen = row.last_seen_at
    if now - row.last_seen_at > TOUCH_EVERY:
        sid = row.session_id
        _side_write(request, db, lambda s: repo.touch_session(s, sid, now))
        last_seen = now
    principal = _user_principal(row)
    entry = Entry(principal, row.session_id, row.expires_at, last_seen)
    cache.put("s:" + token_hash, entry, generation)
    return principal


def _check_csrf(request: Request, session_token: str) -> None:
    header = request.headers.get(CSRF_HEADER)
    cookie = request.cookies.get(CSRF_COOKIE)
    if not header:
        raise CSRFError(f"the {CSRF_HEADER} header is required with cookie authentication")
    secret = request.app.state.secret_key
    expected = csrf_token_for(session_token, secret)
    if not (cookie and tokens_equal(header, cookie) and tokens_equal(header, expected)):
        raise CSRFError(f"the {CSRF_HEADER} header does not match this session's CSRF token")


def _role(value: str) -> Role:
    if value == "admin":
        return "admin"
    return "therapist"


def parse_api_key(key: str) -> tuple[str, str] | None:
    """``pk_<key_id>_<secret>`` -> (key_id, secret), or None if malformed."""
    if not key.startswith(API_KEY_PREFIX):
        return None
    key_id, sep, secret = key[len(API_KEY_PREFIX) :].partition("_")
    if not sep or not key_id or not secret or len(key_id) > 32:
        return None
    return key_id, secret


def _authenticate_api_key(request: Request, db: Session, key: str) -> Principal:
    parsed = parse_api_key(key)
    if parsed is None:
        raise AuthenticationError("malformed API key (expected pk_<id>_<secret>)", headers=_www())
    key_id, secret = parsed
    generation = cache.generation  # before the read (see PrincipalCache.put)
    row = repo.api_key_by_key_id(db, key_id)
    if row is None or not tokens_equal(row.secret_hash, hash_token(secret)):
        raise AuthenticationError("invalid API key", headers=_www())
    if row.revoked_at is not None:
        raise AuthenticationError("this API key has been revoked", headers=_www())
    now = utcnow()
    last_used = row.last_used_at
    if row.last_used_at is None or now - row.last_used_at > TOUCH_EVERY:
        pk = row.id
        _side_write(request, db, lambda s: repo.touch_api_key(s, pk, now))
        last_used = now
    principal = Principal(
        kind="api_key",
        id=row.id,
        clinic_id=row.clinic_id,
        label=f"api-key:{row.name}"[:320],
        scopes=frozenset(row.scopes or ()),
    )
    cache.put("k:" + hash_token(key), Entry(principal, row.id, None, last_used), generation)
    return principal


def _side_write(request: Request, db: Session, fn: object) -> None:
    """A small write beside the request (see :func:`backend.core.db.defer_write`)."""
    assert callable(fn)
    defer_write(db, fn, after_commit=True)


def authenticate_robot_token(db: Session, token: str) -> Robot:
    """The robot owning ``token`` (``rt_<robot id hex>_<secret>``) or AuthenticationError."""
    if not token.startswith(ROBOT_TOKEN_PREFIX):
        raise AuthenticationError("malformed robot token")
    rid, sep, secret = token[len(ROBOT_TOKEN_PREFIX) :].partition("_")
    try:
        robot_id = uuid.UUID(hex=rid)
    except ValueError:
        raise AuthenticationError("malformed robot token") from None
    robot = repo.robot_by_id(db, robot_id)
    if (
        robot is None
        or not sep
        or robot.token_hash is None
        or not tokens_equal(robot.token_hash, hash_token(secret))
    ):
        raise AuthenticationError("invalid robot token")
    return robot


def new_robot_token(robot: Robot) -> str:
    """Give ``robot`` a fresh token (replacing any previous one); returns it (shown once)."""
    secret = new_token(32)
    robot.token_hash = hash_token(secret)
    robot.token_created_at = utcnow()
    return f"{ROBOT_TOKEN_PREFIX}{robot.id.hex}_{secret}"


# --- login / logout ----------------------------------------------------------------------------


@dataclass(frozen=True)
class LoginOk:
    user: User
    token: str
    csrf: str
    expires_at: dt.datetime


@dataclass(frozen=True)
class LoginRefused:
    error: AuthenticationError | RateLimitedError


def normalize_email(email: str) -> str:
    return email.strip().lower()


@dataclass(frozen=True)
class CredentialCheck:
    """The password check of a login, made before the login's write transaction (see
    :func:`check_credentials`): for whom, whether the password was right, and the new hash
    when the stored one needs a rehash."""

    email: str
    user_id: uuid.UUID | None
    password_ok: bool
    new_hash: str | None = None


def _failures(db: Session, email: str, settings: Settings, now: dt.datetime) -> list[LoginAttempt]:
    """The failed logins of ``email`` since its last success inside the lockout window."""
    window = dt.timedelta(minutes=settings.login_lockout_minutes)
    failures: list[LoginAttempt] = []
    for a in repo.recent_attempts(db, email, now - window):
        failures = [] if a.success else [*failures, a]
    return failures


def _lockout(
    failures: list[LoginAttempt], settings: Settings, now: dt.datetime
) -> LoginRefused | None:
    """The refusal of a login while its account is locked out (``login_max_failures`` of
    ``failures``), else None."""
    n = settings.login_max_failures
    if len(failures) < n:
        return None
    window = dt.timedelta(minutes=settings.login_lockout_minutes)
    retry = failures[len(failures) - n].at + window - now
    seconds = max(1, int(retry.total_seconds()) + 1)
    return LoginRefused(
        RateLimitedError(
            "too many failed logins for this account; try again later",
            slug="login-locked",
            headers={"Retry-After": str(seconds)},
        )
    )


def check_credentials(
    db: Session, settings: Settings, hasher: PasswordHasher, email: str, password: str
) -> CredentialCheck | LoginRefused:
    """The first phase of a login, in a read session: the lockout check and the argon2
    verification (100+ ms of CPU at the default cost), which therefore never hold the SQLite
    write turn; :func:`login` records the outcome. Writes nothing."""
    email = normalize_email(email)
    now = utcnow()
    locked = _lockout(_failures(db, email, settings, now), settings, now)
    if locked is not None:
        return locked
    user = repo.user_by_email(db, email)
    ok = verify_password(hasher, user.password_hash if user else _dummy_hash(hasher), password)
    new_hash = None
    if ok and user is not None and hasher.check_needs_rehash(user.password_hash):
        new_hash = hasher.hash(password)
    return CredentialCheck(email, user.id if user else None, ok, new_hash)


def login(
    db: Session,
    request: Request,
    settings: Settings,
    secret_key: str,
    check: CredentialCheck,
) -> LoginOk | LoginRefused:
    """Record a checked login (:func:`check_credentials`) and open a session. Failures are
    *returned* (so the attempt and its audit entry are committed with the request) and never
    say whether the email exists.

    The lockout is checked again here, in the write transaction: failures recorded by
    concurrent logins since the check count, so a lockout reached meanwhile refuses even the
    right password (whose check is then never revealed)."""
    email = check.email
    ip = audit.service.client_ip(request)
    now = utcnow()
    failures = _failures(db, email, settings, now)
    locked = _lockout(failures, settings, now)
    if locked is not None:
        return locked
    user = db.get(User, check.user_id) if check.user_id is not None else None
    ok = check.password_ok and user is not None and user.is_active
    repo.add_attempt(db, LoginAttempt(at=now, email=email, ip=ip, success=ok))
    clinic_id = user.clinic_id if user else None
    if not ok or user is None:
        audit.record(
            db,
            None,
            "login.failed",
            "user",
            user.id if user else None,
            request,
            clinic_id=clinic_id,
            actor_label=email,
        )
        if len(failures) + 1 >= settings.login_max_failures:
            audit.record(
                db,
                None,
                "login.lockout",
                "user",
                user.id if user else None,
                request,
                {"failures": len(failures) + 1, "minutes": settings.login_lockout_minutes},
                clinic_id=clinic_id,
                actor_label=email,
            )
        return LoginRefused(AuthenticationError("wrong email or password", slug="login-failed"))
    if check.new_hash is not None:
        user.password_hash = check.new_hash
    old = request.cookies.get(SESSION_COOKIE)
    if old:  # no fixation: whatever session the browser had ends here
        repo.revoke_session_by_hash(db, hash_token(old), now)
    token = new_token(32)
    expires = now + dt.timedelta(hours=settings.session_ttl_hours)
    repo.add_session(
        db,
        LoginSession(
            token_hash=hash_token(token),
            user_id=user.id,
            clinic_id=user.clinic_id,
            created_at=now,
            expires_at=expires,
            last_seen_at=now,
            ip=ip,
            user_agent=request.headers.get("user-agent", "")[:300],
        ),
    )
    audit.record(
        db,
        None,
        "login.ok",
        "user",
        user.id,
        request,
        clinic_id=user.clinic_id,
        actor_type="user",
        actor_id=str(user.id),
        actor_label=user.email,
    )
    csrf = csrf_token_for(token, secret_key)
    return LoginOk(user=user, token=token, csrf=csrf, expires_at=expires)


def logout(db: Session, request: Request, principal: Principal) -> None:
    token = request.cookies.get(SESSION_COOKIE)
    if token:
        repo.revoke_session_by_hash(db, hash_token(token), utcnow())
    audit.record(db, principal, "logout", "user", principal.id, request)
