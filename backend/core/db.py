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
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import Depends, Request
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 10_000


def _sqlite_pragmas(foreign_keys: bool) -> Any:
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        _sqlite_on_connect(dbapi_conn, foreign_keys)

    return _on_connect


def _sqlite_on_connect(dbapi_conn: Any, foreign_keys: bool = True) -> None:
    # Let SQLAlchemy drive transactions (BEGIN on first statement), pysqlite's own handling off.
    dbapi_conn.isolation_level = None
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute(f"PRAGMA foreign_keys={'ON' if foreign_keys else 'OFF'}")
    cur.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
    cur.execute("PRAGMA synchronous=NORMAL")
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
        self.engine = make_engine(url, echo=echo)
        self.is_sqlite = self.engine.dialect.name == "sqlite"
        write_engine = (
            self.engine.execution_options(sqlite_begin="IMMEDIATE")
            if self.is_sqlite
            else self.engine
        )
        self.reader = make_sessionmaker(self.engine)
        self.writer = make_sessionmaker(write_engine)

    def dispose(self) -> None:
        self.engine.dispose()


def make_engine(url: str, *, echo: bool = False, sqlite_foreign_keys: bool = True) -> Engine:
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
        kwargs["pool_size"] = 20
        kwargs["max_overflow"] = 20
        engine = create_engine(url, **kwargs)
        event.listen(engine, "connect", _sqlite_pragmas(sqlite_foreign_keys))
        event.listen(engine, "begin", _sqlite_on_begin)
        return engine
    kwargs["pool_pre_ping"] = True
    kwargs["pool_size"] = 10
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
    maker = database.reader if request.method in SAFE_METHODS else database.writer
    session = maker()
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
    session = database.writer()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()
