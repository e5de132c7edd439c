"""Engine, sessions and the per-request transaction.

- SQLite (default): every connection gets ``journal_mode=WAL``, ``foreign_keys=ON``,
  ``busy_timeout`` and ``synchronous=NORMAL`` (in WAL mode a committed transaction survives a
  process crash such as ``kill -9``; only an OS crash or power loss may lose the last commits).
- PostgreSQL through psycopg 3 (``postgresql+psycopg://...``).
- :data:`DbSession`: one session per request; committed when the path operation (and the
  serialisation of its response) succeeded, *before* the response is sent, rolled back on any
  error. Services and repositories never commit.

SQLite has one writer at a time, and a read transaction that later writes fails at once
(``SQLITE_BUSY_SNAPSHOT``) if another connection wrote in between. So:

- an unsafe request (POST/PUT/PATCH/DELETE) first takes this process's *write turn* (a lock,
  awaited without holding a worker thread, so waiting requests cannot starve the holder of the
  thread it needs), then its transaction starts with ``BEGIN IMMEDIATE``;
- a safe request (GET/HEAD) is a plain read transaction that must not write through its
  session: its small writes (the audit entry of a read, last-used stamps) are deferred with
  :func:`defer_write` and applied after the read, in one short write transaction under the
  turn, before the response is sent.

:func:`independent_session` is for code outside a request (or that knowingly blocks a thread
on the turn); never open one inside an unsafe request (it would wait for the request's own
turn and fail with 503 after the busy timeout).
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import Depends, Request
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from backend.core.gate import Gate, GateTimeout

SQLITE_BUSY_TIMEOUT_MS = 10_000
ADMISSION_TIMEOUT_S = 30.0  # queueing for the write turn / a slot, then 503
PG_POOL_SIZE = 5
PG_MAX_OVERFLOW = 20
#: requests holding a database session at once on PostgreSQL: fewer than a pool holds, so a
#: connection checkout never waits (see Database.enter)
PG_MAX_IN_FLIGHT = PG_POOL_SIZE + PG_MAX_OVERFLOW - 2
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
DEFERRED_KEY = "pneumarm_deferred_writes"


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
        self._turn = Gate(1) if self.is_sqlite else None
        # PostgreSQL pools are bounded: admit at most PG_MAX_IN_FLIGHT sessions at once
        self._slots = None if self.is_sqlite else Gate(PG_MAX_IN_FLIGHT)
        self._writers: Gate | None = None

    def limit_writers(self, n: int) -> None:
        """On PostgreSQL, let at most ``n`` unsafe requests run at once; ``n`` must be below the
        number of worker threads: a request waiting for another's row lock holds a worker
        thread, and the lock holder still needs one (to validate its response) to finish."""
        if not self.is_sqlite:  # SQLite: the write turn already admits one writer
            self._writers = Gate(max(1, n))

    @contextlib.contextmanager
    def write_turn(self) -> Iterator[None]:
        """Hold this process's SQLite write turn from a thread (no-op on PostgreSQL). Blocks
        the thread: not for request threads (see the module doc). Not re-entrant."""
        if self._turn is None:
            yield
            return
        try:
            self._turn.acquire_blocking(ADMISSION_TIMEOUT_S)
        except GateTimeout:
            from backend.core.errors import ServiceUnavailableError

            raise ServiceUnavailableError("the database is busy; retry shortly") from None
        try:
            yield
        finally:
            self._turn.release()

    async def _enter(self, gate: Gate | None, busy: str) -> bool:
        """Wait (holding no thread) for a permit of ``gate``; 503 after the admission timeout."""
        if gate is None:
            return False
        try:
            await gate.acquire(ADMISSION_TIMEOUT_S)
        except GateTimeout:
            from backend.core.errors import ServiceUnavailableError

            raise ServiceUnavailableError(busy) from None
        return True

    async def acquire_slot(self) -> bool:
        return await self._enter(self._slots, "too many requests in flight")

    def release_slot(self) -> None:
        if self._slots is not None:
            self._slots.release()

    async def acquire_writer(self) -> bool:
        return await self._enter(self._writers, "too many concurrent changes")

    def release_writer(self) -> None:
        if self._writers is not None:
            self._writers.release()

    async def acquire_turn(self) -> bool:
        return await self._enter(self._turn, "the database is busy; retry shortly")

    def release_turn(self) -> None:
        if self._turn is not None:
            self._turn.release()

    async def run_deferred(self, writes: list[Callable[[Session], object]]) -> None:
        """Apply the writes a safe request deferred (:func:`defer_write`), in one short write
        transaction under the write turn."""
        held = await self.acquire_turn()
        try:
            await run_in_threadpool(self._apply, writes)
        finally:
            if held:
                self.release_turn()

    def _apply(self, writes: list[Callable[[Session], object]]) -> None:
        with self.writer() as s:
            for fn in writes:
                fn(s)
            s.commit()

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
        # never exhausted: a request thread waiting for a connection would hold a worker thread
        # that the connection's holder may need to finish (SQLite connections are cheap)
        kwargs["max_overflow"] = -1
        engine = create_engine(url, **kwargs)
        event.listen(engine, "connect", _sqlite_pragmas(sqlite_foreign_keys, sqlite_autocheckpoint))
        event.listen(engine, "begin", _sqlite_on_begin)
        return engine
    kwargs["pool_pre_ping"] = True
    kwargs["pool_size"] = PG_POOL_SIZE
    kwargs["max_overflow"] = PG_MAX_OVERFLOW
    return create_engine(url, **kwargs)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded attributes after commit (responses serialise after it)."""
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=True)


def database_of(request: Request) -> Database:
    """The app's :class:`Database` (``app.state.db``)."""
    db: Database = request.app.state.db
    return db


async def get_db(request: Request) -> AsyncIterator[Session]:
    """The request's session: commit on success, rollback on error (see module doc).

    Unsafe requests on SQLite first take the write turn (waiting without a worker thread);
    a safe request's deferred writes (:func:`defer_write`) run after its read transaction."""
    database = database_of(request)
    safe = request.method in SAFE_METHODS
    slot = await database.acquire_slot()
    writer = held = False
    try:
        if not safe:
            writer = await database.acquire_writer()
            held = await database.acquire_turn()
    except BaseException:
        if writer:
            database.release_writer()
        if slot:
            database.release_slot()
        raise
    session = (database.reader if safe else database.writer)()
    session.info["request_method"] = request.method
    try:
        yield session
        # In the event loop, not a worker thread: a request holding row locks must be able to
        # commit even while every worker thread waits for those locks.
        session.commit()
        deferred = session.info.pop(DEFERRED_KEY, None)
        if deferred:
            if held:  # our own turn is still held: apply under it
                await run_in_threadpool(database._apply, deferred)
            else:
                await database.run_deferred(deferred)
    except BaseException:
        session.rollback()  # in the loop: must run even when the task is being cancelled
        raise
    finally:
        session.close()
        if held:
            database.release_turn()
        if writer:
            database.release_writer()
        if slot:
            database.release_slot()


def defer_write(
    db: Session, fn: Callable[[Session], object], *, after_commit: bool = False
) -> None:
    """Run the small write ``fn(session)`` as part of the request: at once in the request's
    transaction for unsafe requests (and for sessions outside a request), or, for a safe
    request (or with ``after_commit``), right after the request's transaction, in a short write
    transaction of its own (still before the response is sent). Use ``after_commit`` for rows
    that many requests touch (a session's last-seen stamp): holding their lock for a whole
    request would serialise those requests."""
    method = db.info.get("request_method")
    if method is not None and (after_commit or method in SAFE_METHODS):
        db.info.setdefault(DEFERRED_KEY, []).append(fn)
    else:
        fn(db)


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
