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
  :func:`defer_write` and applied after the read, before the response is sent, by the
  :class:`GroupCommitter`: one thread that takes the write turn once for all the requests
  waiting at that moment and commits their writes in one transaction (group commit). Each
  request awaits the commit of its own writes (no loss window: a read's audit entry is
  committed before its answer leaves), and under load N reads cost one write transaction
  instead of N.

:func:`independent_session` is for code outside a request (or that knowingly blocks a thread
on the turn); never open one inside an unsafe request (it would wait for the request's own
turn and fail with 503 after the busy timeout).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections import deque
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request
from sqlalchemy import Connection, Engine, Table, create_engine, event, insert
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from backend.core.gate import Gate, GateTimeout

T = TypeVar("T")

SQLITE_BUSY_TIMEOUT_MS = 10_000
#: busy timeout of the connections read in the event loop (Database.read_here)
READ_HERE_BUSY_TIMEOUT_MS = 20
SQLITE_POOL_SIZE = 24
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
    # straight on the driver connection: this runs for every transaction, and going through
    # exec_driver_sql costs a full statement execution of SQLAlchemy's
    conn.connection.driver_connection.execute("BEGIN IMMEDIATE" if mode == "IMMEDIATE" else "BEGIN")


SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS", "TRACE"})
DEFERRED_KEY = "pneumarm_deferred_writes"


@dataclass(frozen=True, slots=True)
class DeferredInsert:
    """A deferred write inserting one row (``values`` must name every column the table's
    other deferred rows name: deferred rows of one table are inserted with one executemany)."""

    table: Table
    values: dict[str, Any]

    def __call__(self, db: Session) -> None:
        db.execute(insert(self.table), [self.values])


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
        self._committer: GroupCommitter | None = None
        self._committer_lock = threading.Lock()
        self._own_readers = threading.local()  # see read_here
        self._own_reader_conns: list[Connection] = []

    def limit_writers(self, n: int) -> None:
        """On PostgreSQL, let at most ``n`` unsafe requests run at once; ``n`` must be below the
        number of worker threads: a request waiting for another's row lock holds a worker
        thread, and the lock holder still needs one (to validate its response) to finish."""
        if not self.is_sqlite:  # SQLite: the write turn already admits one writer
            self._writers = Gate(max(1, n))

    @contextlib.contextmanager
    def write_turn(self, *, first: bool = False) -> Iterator[None]:
        """Hold this process's SQLite write turn from a thread (no-op on PostgreSQL). Blocks
        the thread: not for request threads (see the module doc). Not re-entrant. ``first``:
        before every other waiter (the group commit, see :class:`~backend.core.gate.Gate`)."""
        if self._turn is None:
            yield
            return
        try:
            self._turn.acquire_blocking(ADMISSION_TIMEOUT_S, first=first)
        except GateTimeout:
            from backend.core.errors import ServiceUnavailableError

            raise ServiceUnavailableError("the database is busy; retry shortly") from None
        try:
            yield
        finally:
            self._turn.release()

    async def _enter(self, gate: Gate | None, busy: str, bulk: bool = False) -> bool:
        """Wait (holding no thread) for a permit of ``gate``; 503 after the admission timeout."""
        if gate is None:
            return False
        try:
            await gate.acquire(ADMISSION_TIMEOUT_S, bulk=bulk)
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

    async def acquire_turn(self, *, bulk: bool = False) -> bool:
        """The SQLite write turn (False, at once, on PostgreSQL). ``bulk``: queue behind the
        requests (the robots' telemetry ingest, see :class:`~backend.core.gate.Gate`)."""
        return await self._enter(self._turn, "the database is busy; retry shortly", bulk)

    def release_turn(self) -> None:
        if self._turn is not None:
            self._turn.release()

    async def run_deferred(self, writes: list[Callable[[Session], object]]) -> None:
        """Apply the writes a safe request deferred (:func:`defer_write`) and return once they
        are committed (group commit with other requests' writes, see :class:`GroupCommitter`).
        A failure of these writes raises here (the request then fails: its audit entry could
        not be stored)."""
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        if self.committer().submit(writes, loop, fut):
            await fut
            return
        held = await self.acquire_turn()  # shutting down: one transaction of its own
        try:
            await run_in_threadpool(self._apply, writes)
        finally:
            if held:
                self.release_turn()

    def committer(self) -> GroupCommitter:
        """The group-commit thread (started on first use)."""
        c = self._committer
        if c is None:
            with self._committer_lock:
                if self._committer is None:
                    self._committer = GroupCommitter(self)
                c = self._committer
        return c

    def read_here(self, fn: Callable[[Connection], T]) -> T:
        """``fn(connection)`` in the calling thread, in one read transaction on a connection
        this thread keeps (SQLite only: see :meth:`ReadScope.read
        <backend.core.readpath.ReadScope.read>`). Never waits for a pool: a thread has its own
        connection, and an event loop runs one read at a time. The connection's busy timeout
        is :data:`READ_HERE_BUSY_TIMEOUT_MS`: in WAL mode a reader meets a lock only in rare
        moments (WAL recovery after a crash, another process resetting the WAL), and then it
        fails fast (``OperationalError``) instead of waiting up to the busy timeout."""
        conn: Connection | None = getattr(self._own_readers, "conn", None)
        if conn is None or conn.closed or conn.invalidated:
            conn = self._own_readers.conn = self.engine.connect()
            conn.exec_driver_sql(f"PRAGMA busy_timeout={READ_HERE_BUSY_TIMEOUT_MS}")
            conn.commit()
            self._own_reader_conns.append(conn)
        try:
            return fn(conn)
        finally:
            conn.rollback()  # ends the read transaction: nothing written, the WAL can reset

    def _apply(
        self,
        writes: list[Callable[[Session], object]],
        inserts: SqliteInserts | None = None,
    ) -> None:
        rows: dict[Table, list[dict[str, Any]]] = {}
        others: list[Callable[[Session], object]] = []
        for fn in writes:
            if isinstance(fn, DeferredInsert):  # gathered: one executemany per table
                rows.setdefault(fn.table, []).append(fn.values)
            else:
                others.append(fn)
        if not others:  # only rows to insert (the usual case): no ORM session needed
            if inserts is not None and inserts.covers(rows):
                inserts.apply(rows)
                return
            with self.write_engine.begin() as conn:
                for table, values in rows.items():
                    conn.execute(insert(table), values)
            return
        with self.writer() as s:
            for fn in others:
                fn(s)
            for table, values in rows.items():
                s.execute(insert(table), values)
            s.commit()

    def dispose(self) -> None:
        if self._committer is not None:  # commits what is queued, then stops
            self._committer.stop()
        for conn in self._own_reader_conns:  # back to the pool with the usual busy timeout
            with contextlib.suppress(Exception):
                conn.exec_driver_sql(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
                conn.commit()
            with contextlib.suppress(Exception):
                conn.close()
        self._own_reader_conns.clear()
        if self._checkpointer is not None:
            self._checkpointer.stop()
        self.engine.dispose()
        self.write_engine.dispose()


_Job = tuple[list[Callable[[Session], object]], asyncio.AbstractEventLoop, "asyncio.Future[None]"]


class SqliteInserts:
    """Inserts of whole rows on SQLite straight through the driver, on one connection that its
    owner (the group-commit thread) keeps: ``BEGIN IMMEDIATE``, one ``executemany`` per table,
    ``COMMIT``.

    The statement and the columns' bind processors are SQLAlchemy's own
    (``insert(table)`` compiled for the engine's dialect, ``TypeEngine.bind_processor``), built
    once per table, so the stored values are those of ``conn.execute(insert(table), rows)``;
    what is skipped is the per-commit machinery (pool checkout and reset, transaction and
    execution contexts): 0.18 ms -> 0.07 ms of CPU for a one-row commit. Only rows that name
    every column are taken (:meth:`covers`): SQLAlchemy's column defaults are not applied here.
    Not thread-safe: one owner thread."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._raw: Any = None  # the pool's connection proxy, kept
        self._statements: dict[Table, tuple[str, tuple[str, ...], list[Any]]] = {}

    def covers(self, rows: dict[Table, list[dict[str, Any]]]) -> bool:
        for table, values in rows.items():
            names = set(table.c.keys())
            if any(v.keys() != names for v in values):
                return False
        return True

    def apply(self, rows: dict[Table, list[dict[str, Any]]]) -> None:
        if self._raw is None:
            self._raw = self.engine.raw_connection()
        driver = self._raw.driver_connection
        try:
            driver.execute("BEGIN IMMEDIATE")
            for table, values in rows.items():
                sql, order, procs = self._statement(table)
                params = [
                    tuple(v[k] if p is None else p(v[k]) for k, p in zip(order, procs, strict=True))
                    for v in values
                ]
                driver.executemany(sql, params)
            driver.execute("COMMIT")
        except BaseException:
            try:
                if driver.in_transaction:
                    driver.execute("ROLLBACK")
            except Exception:
                self.close()  # a broken connection: the next batch opens another
            raise

    def _statement(self, table: Table) -> tuple[str, tuple[str, ...], list[Any]]:
        stmt = self._statements.get(table)
        if stmt is None:
            dialect = self.engine.dialect
            compiled = insert(table).compile(dialect=dialect)
            order = tuple(compiled.positiontup or ())
            procs = [table.c[k].type.bind_processor(dialect) for k in order]
            stmt = self._statements[table] = (str(compiled), order, procs)
        return stmt

    def close(self) -> None:
        raw, self._raw = self._raw, None
        if raw is not None:
            with contextlib.suppress(Exception):
                raw.close()


class GroupCommitter:
    """One daemon thread applying the deferred writes of safe requests (audit entries of
    reads, last-seen stamps) in group commits.

    A request submits its writes with a future and awaits it. The thread takes every job
    queued at that moment (up to :attr:`max_batch`), takes the write turn once, applies them
    all in one write transaction and commits, then resolves each job's future; so a request is
    answered only after its writes are committed, exactly as with one transaction per
    request, but N concurrent reads cost one ``BEGIN IMMEDIATE ... COMMIT`` instead of N.
    Nothing waits for a timer: an idle committer commits a lone job at once.

    If a batch fails, it is rolled back and each job is retried in its own transaction, so a
    bad write fails only its own request (its future gets the exception). :meth:`stop` (from
    :meth:`Database.dispose`) commits what is queued before the thread ends."""

    max_batch = 256

    def __init__(self, database: Database) -> None:
        self.database = database
        self._jobs: deque[_Job] = deque()
        self._cond = threading.Condition()
        self._stopping = False
        # jobs submitted during one pass of an event loop, handed over together at its next
        # pass (key: the loop; each list is touched only by its loop's thread)
        self._gathering: dict[asyncio.AbstractEventLoop, list[_Job]] = {}
        # the thread's own connection for batches of full rows (SQLite), see SqliteInserts
        self._inserts = SqliteInserts(database.write_engine) if database.is_sqlite else None
        self._thread = threading.Thread(target=self._run, name="db-group-commit", daemon=True)
        self._thread.start()

    def submit(
        self,
        writes: list[Callable[[Session], object]],
        loop: asyncio.AbstractEventLoop,
        fut: asyncio.Future[None],
    ) -> bool:
        """Queue a job (from ``loop``'s thread); False once :meth:`stop` was called (the caller
        applies it itself).

        The jobs that requests of one loop submit during one pass of the loop are handed to the
        thread together, at the loop's next pass (``call_soon``: no timer, no added latency
        beyond that pass). Otherwise a committer that is idle when each job arrives commits
        every job alone, and under load group commit would not group: measured at 50
        concurrent patient-list readers, 1.1 jobs per commit and 0.33 ms of CPU per commit."""
        if self._stopping:
            return False
        gathering = self._gathering.get(loop)
        if gathering is None:
            gathering = self._gathering[loop] = []
            loop.call_soon(self._hand_over, loop)
        gathering.append((writes, loop, fut))
        return True

    def _hand_over(self, loop: asyncio.AbstractEventLoop) -> None:
        jobs = self._gathering.pop(loop, [])
        with self._cond:
            if not self._stopping:
                self._jobs.extend(jobs)
                self._cond.notify()
                return
        # stopped between submit and this pass (the thread may be gone): commit them here,
        # without the thread's connection
        for i in range(0, len(jobs), self.max_batch):
            self._commit(jobs[i : i + self.max_batch], own_connection=False)

    def _run(self) -> None:
        try:
            while True:
                with self._cond:
                    while not self._jobs and not self._stopping:
                        self._cond.wait()
                    if not self._jobs:  # stopping and drained
                        return
                    n = min(len(self._jobs), self.max_batch)
                    batch = [self._jobs.popleft() for _ in range(n)]
                self._commit(batch)
        finally:
            if self._inserts is not None:
                self._inserts.close()

    def _commit(self, batch: list[_Job], *, own_connection: bool = True) -> None:
        """Commit ``batch`` (from the thread; ``own_connection`` False from another thread)."""
        inserts = self._inserts if own_connection else None
        try:
            # before the requests and the ingest: the answers of the reads in this batch wait
            # for nothing but this commit (their audit entries), so it waits only for the holder
            with self.database.write_turn(first=True):
                try:
                    writes = [fn for job_writes, _, _ in batch for fn in job_writes]
                    self.database._apply(writes, inserts)
                    results: list[BaseException | None] = [None] * len(batch)
                except Exception:
                    if len(batch) == 1:
                        raise
                    results = [self._apply_one(job, inserts) for job, _, _ in batch]
        except Exception as exc:  # the turn timed out, or a lone job failed
            results = [exc] * len(batch)
        by_loop: dict[asyncio.AbstractEventLoop, list[tuple[Any, BaseException | None]]] = {}
        for (_, loop, fut), err in zip(batch, results, strict=True):
            by_loop.setdefault(loop, []).append((fut, err))
        for loop, settled in by_loop.items():  # one wake-up per event loop, not per request
            with contextlib.suppress(RuntimeError):  # a closed loop: nobody waits any more
                loop.call_soon_threadsafe(_settle, settled)

    def _apply_one(
        self, writes: list[Callable[[Session], object]], inserts: SqliteInserts | None
    ) -> BaseException | None:
        try:
            self.database._apply(writes, inserts)
        except Exception as exc:
            return exc
        return None

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify()
        self._thread.join(timeout=30)


def _settle(settled: list[tuple[asyncio.Future[None], BaseException | None]]) -> None:
    for fut, err in settled:
        if fut.done():  # the waiter was cancelled
            continue
        if err is None:
            fut.set_result(None)
        else:
            fut.set_exception(err)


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
        # kept open: at least one per worker thread (settings.worker_threads, 16 by default),
        # else the overflow connections are opened (4 PRAGMAs) and closed on every request
        kwargs["pool_size"] = SQLITE_POOL_SIZE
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


request_session = contextlib.asynccontextmanager(get_db)
"""``async with request_session(request) as db``: the request's session as :func:`get_db` gives
it (the write turn taken on entry for an unsafe request on SQLite, commit on exit), for
endpoints that open their write transaction late (see
:func:`backend.link.dispatch.transition_phased`)."""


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
