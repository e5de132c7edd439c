"""Engine, sessions and the per-request transaction.

- SQLite (default): every connection gets ``journal_mode=WAL``, ``foreign_keys=ON``,
  ``busy_timeout`` and ``synchronous=NORMAL`` (in WAL mode a committed transaction survives a
  process crash such as ``kill -9``; only an OS crash or power loss may lose the last commits).
- PostgreSQL through psycopg 3 (``postgresql+psycopg://...``).
- :data:`DbSession`: one session per request; committed when the path operation (and the
  serialisation of its response) succeeded, *before* the response is sent, rolled back on any
  error. Services and repositories never commit.

SQLite has one writer at a time, and a read transaction that later writes fails at once
(``SQLITE_BUSY_SNAPSHOT``) if another connection wrote in between. So on SQLite the request
transaction of an unsafe method (POST/PUT/PATCH/DELETE) starts with ``BEGIN IMMEDIATE`` (it waits
for the write lock up to the busy timeout), and a safe method's (GET/HEAD) is a plain read
transaction that must not write: its few writes (audit of a read, last-used stamps) go through
:func:`independent_session`, a short transaction of its own. Never open an independent session
inside an unsafe request on SQLite (it would wait for the request's own write lock).
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import Depends, Request
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 10_000
log = logging.getLogger("pneumarm.db")


def _sqlite_pragmas(foreign_keys: bool, autocheckpoint: bool) -> Any:
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        _sqlite_on_connect(dbapi_conn, foreign_keys, autocheckpoint)

    return _on_connect


def _sqlite_on_connect(
    dbapi_conn: Any, foreign_keys: bool = True, autocheckpoint: bool = True
) -> None:
    # Let SQLAlchemy drive transactions (BEGIN on first statement), pysqlite's own handling off.
    dbapi_conn.isolation_level = None
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute(f"PRAGMA foreign_keys={'ON' if foreign_keys else 'OFF'}")
    cur.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
    cur.execute("PRAGMA synchronous=NORMAL")
    if not autocheckpoint:  # a Checkpointer thread does it (see Database)
        cur.execute("PRAGMA wal_autocheckpoint=0")
    cur.close()


def _sqlite_on_begin(conn: Any) -> None:
    mode = conn.get_execution_options().get("sqlite_begin", "DEFERRED")
    conn.exec_driver_sql("BEGIN IMMEDIATE" if mode == "IMMEDIATE" else "BEGIN")


SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS", "TRACE"})


class Database:
    """The engine of one app plus its session factories.

    ``reader``: sessions for safe requests; ``writer``: sessions whose transaction takes the
    write lock at begin (unsafe requests, independent writes). On PostgreSQL both are the same.
    """

    def __init__(self, url: str, *, echo: bool = False) -> None:
        self.url = url
        # On SQLite the WAL is checkpointed by a background thread, not by the committing
        # request: under steady reads the automatic checkpoint can never reset the WAL, so it
        # would run (and fsync) on every commit.
        self.engine = make_engine(url, echo=echo, sqlite_autocheckpoint=False)
        self.is_sqlite = self.engine.dialect.name == "sqlite"
        # A separate pool for writes: a safe request holds a read connection while it writes its
        # audit entry through the write pool, so one shared pool could deadlock under load
        # (every connection held by a reader waiting for a second one).
        self.write_engine = make_engine(url, echo=echo, sqlite_autocheckpoint=False)
        if self.is_sqlite:
            self.write_engine = self.write_engine.execution_options(sqlite_begin="IMMEDIATE")
        self.reader = make_sessionmaker(self.engine)
        self.writer = make_sessionmaker(self.write_engine)
        self._checkpointer = Checkpointer(self.write_engine) if self.is_sqlite else None
        # SQLite has one writer: this process's writers queue on a lock (woken at once when it
        # is free) instead of SQLite's busy handler (which sleeps with back-off up to 100 ms and
        # made the latency tail). Other processes still meet the busy timeout.
        self._write_lock = threading.Lock() if self.is_sqlite else None

    @contextlib.contextmanager
    def write_turn(self) -> Iterator[None]:
        """Hold this process's SQLite write turn (no-op on PostgreSQL). Not re-entrant: a
        nested write turn in the same request fails after the busy timeout (503)."""
        lock = self._write_lock
        if lock is None:
            yield
            return
        if not lock.acquire(timeout=SQLITE_BUSY_TIMEOUT_MS / 1000):
            from backend.core.errors import ServiceUnavailableError

            raise ServiceUnavailableError("the database is busy; retry shortly")
        try:
            yield
        finally:
            lock.release()

    def dispose(self) -> None:
        if self._checkpointer is not None:
            self._checkpointer.stop()
        self.engine.dispose()
        self.write_engine.dispose()


class Checkpointer:
    """Checkpoints a SQLite WAL every ``period_s`` from a daemon thread (PASSIVE: never blocks
    readers or writers), so commits never pay for it."""

    def __init__(self, engine: Engine, period_s: float = 1.0) -> None:
        self.engine = engine
        self.period_s = period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sqlite-checkpoint", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.checkpoint()

    def checkpoint(self) -> None:
        try:
            raw = self.engine.raw_connection()  # autocommit DBAPI connection: no BEGIN
            try:
                raw.driver_connection.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
            finally:
                raw.close()
        except Exception as exc:  # never kill the thread; the next period retries
            log.warning("WAL checkpoint failed: %s", type(exc).__name__)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.checkpoint()


def make_engine(
    url: str,
    *,
    echo: bool = False,
    sqlite_foreign_keys: bool = True,
    sqlite_autocheckpoint: bool = True,
) -> Engine:
    """An engine for ``url`` with the pragmas/options this project relies on.

    SQL parameters are hidden from exception messages (``hide_parameters``) so that patient
    data never reaches a log through an error. ``sqlite_foreign_keys=False`` only for
    migrations (Alembic's batch mode recreates tables)."""
    u = make_url(url)
    kwargs: dict[str, Any] = {"echo": echo, "hide_parameters": True, "future": True}
    if u.get_backend_name() == "sqlite":
        if u.database and u.database != ":memory:":
            Path(u.database).parent.mkdir(parents=True, exist_ok=True)
        kwargs["connect_args"] = {"check_same_thread": False, "timeout": 10}
        kwargs["pool_size"] = 10
        kwargs["max_overflow"] = 50  # >= the request thread pool (40), see Database
        engine = create_engine(url, **kwargs)
        event.listen(engine, "connect", _sqlite_pragmas(sqlite_foreign_keys, sqlite_autocheckpoint))
        event.listen(engine, "begin", _sqlite_on_begin)
        return engine
    kwargs["pool_pre_ping"] = True
    kwargs["pool_size"] = 5
    kwargs["max_overflow"] = 20
    return create_engine(url, **kwargs)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded attributes after commit (responses serialise after it)."""
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=True)


def database_of(request: Request) -> Database:
    """The app's :class:`Database` (``app.state.db``)."""
    db: Database = request.app.state.db
    return db


def get_db(request: Request) -> Iterator[Session]:
    """The request's session: commit on success, rollback on error (see module doc)."""
    database = database_of(request)
    safe = request.method in SAFE_METHODS
    turn = contextlib.nullcontext() if safe else database.write_turn()
    with turn:
        session = (database.reader if safe else database.writer)()
        session.info["request_method"] = request.method
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise
        finally:
            session.close()


DbSession = Annotated[Session, Depends(get_db, scope="function")]
"""The per-request database session (``def endpoint(db: DbSession)``)."""


@contextlib.contextmanager
def independent_session(source: Request | Database) -> Iterator[Session]:
    """A write session on its own connection, committed at the end of the ``with`` block even
    when the surrounding (safe) request later fails. See the module doc for when to use it."""
    database = source if isinstance(source, Database) else database_of(source)
    with database.write_turn():
        session = database.writer()
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise
        finally:
            session.close()
