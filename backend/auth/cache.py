"""In-process cache of authenticated principals (session cookie / API key -> who is calling).

Every authenticated request used to look its session (or key) up in the database; with this
cache a request of an already seen credential costs a dictionary lookup. The cache is safe
because it is *invalidated*, not only timed out:

- **Keys** are the SHA-256 of the credential (the cookie's session token, the whole API key):
  the raw secret is never kept, and a wrong secret of a real key can never hit the entry of
  the right one. Only successful authentications are cached.
- **Explicit invalidation in this process.** Every ORM flush and every ``UPDATE``/``DELETE``
  statement run through a :class:`~sqlalchemy.orm.Session` that touches ``users``,
  ``login_sessions``, ``api_keys`` or ``clinics`` is seen by the session events below
  (logout, login replacing an old session, password change, role change, deactivation, key
  revocation, deletions, whatever code path makes them). The affected entries are dropped
  *at once* and again *after the commit*, and the cache's generation counter is bumped each
  time: a concurrent request that read the database before the commit cannot put its (old)
  answer back (:meth:`PrincipalCache.put` refuses entries read under an older generation).
  So a revocation is effective for every request of this process that starts after its
  commit. Statements that only move a last-seen stamp are marked
  ``execution_options(auth_cache_neutral=True)`` and leave the cache alone.
- **Other processes** (the ``pneumarm users`` / ``pneumarm api-keys`` CLI, a second server
  process on the same database) cannot reach this memory: their changes take effect here
  within :data:`TTL_S` at most, the lifetime of an entry (docs/api.md, "Performance").
- Expiry (``expires_at``) is checked on every hit, and the last-seen stamp keeps being
  written once per :data:`TOUCH_EVERY` as before.
"""

from __future__ import annotations

import datetime as dt
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import event
from sqlalchemy.orm import ORMExecuteState, Session

from backend.core.security import Principal
from backend.models import ApiKey, Clinic, LoginSession, User

TTL_S = 2.0
"""Seconds an entry lives: the delay for changes made by *other* processes (CLI, a second
server process). Changes made through this process invalidate at once."""
MAX_ENTRIES = 10_000
NEUTRAL = "auth_cache_neutral"
"""Execution option marking an UPDATE that cannot change who may authenticate (last-seen)."""
_TABLES = frozenset(t.__tablename__ for t in (User, LoginSession, ApiKey, Clinic))
_PENDING = "pneumarm_auth_cache_pending"


@dataclass(slots=True)
class Entry:
    """A cached authentication: the principal, the row it came from (a login session's or an
    API key's id) and what must still be checked or written on each hit."""

    principal: Principal
    row_id: uuid.UUID
    expires_at: dt.datetime | None  # login sessions; None for API keys
    last_seen_at: dt.datetime | None  # when the stamp in the database was last moved
    born: float = field(default_factory=lambda: time.monotonic())


class PrincipalCache:
    """A thread-safe map credential hash -> :class:`Entry` with a TTL and targeted
    invalidation (by user, by row, or all)."""

    def __init__(self, ttl_s: float = TTL_S, max_entries: int = MAX_ENTRIES) -> None:
        self.ttl_s = ttl_s
        self.max_entries = max_entries
        self._lock = threading.Lock()
        self._entries: dict[str, Entry] = {}
        self.generation = 0

    def get(self, key: str) -> Entry | None:
        entry = self._entries.get(key)
        if entry is None:
            return None
        if time.monotonic() - entry.born > self.ttl_s:
            with self._lock:
                if self._entries.get(key) is entry:
                    del self._entries[key]
            return None
        return entry

    def put(self, key: str, entry: Entry, generation: int) -> bool:
        """Store ``entry``, read from the database under ``generation`` (:attr:`generation`
        taken *before* the read); refused if anything was invalidated since."""
        with self._lock:
            if generation != self.generation:
                return False
            if len(self._entries) >= self.max_entries:
                self._evict_locked()
            self._entries[key] = entry
            return True

    def _evict_locked(self) -> None:
        now = time.monotonic()
        stale = [k for k, e in self._entries.items() if now - e.born > self.ttl_s]
        for k in stale:
            del self._entries[k]
        if len(self._entries) >= self.max_entries:
            self._entries.clear()

    def invalidate(
        self,
        *,
        users: set[uuid.UUID] | None = None,
        rows: set[uuid.UUID] | None = None,
        everything: bool = False,
    ) -> None:
        """Drop the entries of ``users`` (principal ids of kind user), of ``rows`` (login
        session / API key ids), or all of them; always bumps :attr:`generation`."""
        users = users or set()
        rows = rows or set()
        with self._lock:
            self.generation += 1
            if everything:
                self._entries.clear()
                return
            doomed = [
                k
                for k, e in self._entries.items()
                if e.row_id in rows or e.principal.id in users or e.principal.id in rows
            ]
            for k in doomed:
                del self._entries[k]

    def clear(self) -> None:
        self.invalidate(everything=True)

    def __len__(self) -> int:
        return len(self._entries)


cache = PrincipalCache()
"""The process's cache (module level: invalidation comes from session events, which know no
app; keys are hashes of 256-bit random secrets, so apps sharing it cannot collide)."""


# --- invalidation from the ORM ---------------------------------------------------------------


@dataclass(slots=True)
class _Pending:
    users: set[uuid.UUID] = field(default_factory=set)
    rows: set[uuid.UUID] = field(default_factory=set)
    everything: bool = False

    def apply(self) -> None:
        cache.invalidate(users=self.users, rows=self.rows, everything=self.everything)


def _pending(session: Session) -> _Pending:
    p = session.info.get(_PENDING)
    if p is None:
        p = session.info[_PENDING] = _Pending()
    return p


@event.listens_for(Session, "after_flush")
def _after_flush(session: Session, _ctx: Any) -> None:
    touched = False
    for obj in (*session.dirty, *session.deleted):
        if isinstance(obj, User):
            _pending(session).users.add(obj.id)
        elif isinstance(obj, LoginSession | ApiKey):
            _pending(session).rows.add(obj.id)
        elif isinstance(obj, Clinic):
            _pending(session).everything = True
        else:
            continue
        touched = True
    if touched:
        _pending(session).apply()


@event.listens_for(Session, "do_orm_execute")
def _on_execute(state: ORMExecuteState) -> None:
    if not (state.is_update or state.is_delete):
        return
    if state.execution_options.get(NEUTRAL) or state.statement.get_execution_options().get(NEUTRAL):
        return
    table = getattr(state.statement, "table", None)
    if getattr(table, "name", None) in _TABLES:
        p = _pending(state.session)
        p.everything = True  # bulk statements: which rows is not known here, drop all
        p.apply()


@event.listens_for(Session, "after_commit")
def _after_commit(session: Session) -> None:
    p = session.info.pop(_PENDING, None)
    if p is not None:
        p.apply()


@event.listens_for(Session, "after_soft_rollback")
def _after_rollback(session: Session, _previous: Any) -> None:
    # nothing changed in the database; the early invalidation only cost a re-read
    session.info.pop(_PENDING, None)
