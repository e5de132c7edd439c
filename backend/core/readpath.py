"""Fast read paths for the hottest GET endpoints (issue 4: the patient list, a session's detail).

The general path of an endpoint (``DbSession`` + ``CurrentPrincipal`` dependencies, a sync
endpoint loading ORM objects, FastAPI validating and serialising the returned model) costs about
ten times a bare FastAPI endpoint under load, mostly in thread hand-offs, ORM object loading,
connection churn and response validation. A read path does the same work with less machinery:

- :func:`read_access` is the dependency: the caller from the principal cache in the event loop
  (:func:`backend.auth.service.cached_principal_and_stamp`; on a miss the database lookup of
  :func:`~backend.auth.service.authenticate_request` in a worker thread), the same 401/403
  problems, ``request.state.principal`` set for the refusal audit. No ORM session is opened.
- :meth:`ReadScope.read` runs one function on a connection of the reader pool in a worker
  thread: SQLAlchemy Core statements (same tenant ``WHERE clinic_id``, see :func:`tenant_page`)
  *and* the response's JSON bytes (the endpoint's response model, validated and dumped by
  pydantic), in one thread hop. The connection is returned at once.
- :meth:`ReadScope.audit` (called by that function once the rows are read) adds the read's
  audit entry (the row :func:`backend.audit.record` writes for a read);
  :meth:`ReadScope.respond` awaits its group
  commit (and any last-seen stamp) before the answer leaves, exactly as ``get_db`` does.

The endpoint keeps its ``response_model`` (the OpenAPI document is unchanged) and returns the
prebuilt :class:`~starlette.responses.Response`, which FastAPI sends as is. Errors raised
anywhere (404 for another clinic's id, ...) are the usual problem+json answers; an error drops
the deferred writes, as a failed request's session does.
"""

from __future__ import annotations

import asyncio
from collections import namedtuple
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from fastapi import Request
from sqlalchemy import (
    ColumnElement,
    Connection,
    Engine,
    Integer,
    Select,
    bindparam,
    func,
    select,
)
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response

from backend.core.db import DEFERRED_KEY, SAFE_METHODS, Database, database_of
from backend.core.errors import PermissionDeniedError
from backend.core.pagination import PageParams, SortSpec, apply_sort
from backend.core.security import SCOPES, Principal

__all__ = ["PageStatements", "ReadScope", "read_access", "tenant_page", "unlocked_access"]

T = TypeVar("T")
Write = Callable[[Session], object]


@dataclass(slots=True)
class ReadScope:
    """One fast read: who is calling, the app's database and the writes to commit before the
    answer (last-seen stamp, audit entries)."""

    request: Request
    principal: Principal
    database: Database
    writes: list[Write] = field(default_factory=list)

    async def read(self, fn: Callable[[Connection], T]) -> T:
        """``fn(connection)`` in one read transaction (ended, writing nothing, when ``fn``
        returns).

        On SQLite it runs right here in the event loop, on the loop thread's own connection
        (:meth:`Database.read_here <backend.core.db.Database.read_here>`): a read path's query
        is a bounded page or one row, in WAL mode a reader never waits for a writer, and the
        hop to a worker thread and back cost more than the query (measured at 50 concurrent
        session-detail readers: 0.27x -> 0.46x of the bare endpoint's throughput). That
        connection fails fast on a lock (``Database.read_here``): the read is then done again
        in a worker thread, with the usual busy timeout, so the loop (which also carries the
        robots' e-stop traffic) never waits on SQLite. On PostgreSQL (a network round trip per
        statement) it runs in a worker thread, holding one of the database's admission slots
        as ``get_db`` does."""
        if self.database.is_sqlite:
            n_writes = len(self.writes)
            try:
                return self.database.read_here(fn)
            except OperationalError as exc:
                if "locked" not in str(exc) and "busy" not in str(exc):
                    raise
                del self.writes[n_writes:]  # what fn recorded before it failed
            return await run_in_threadpool(_on_connection, self.database.engine, fn)
        slot = await self.database.acquire_slot()
        try:
            return await run_in_threadpool(_on_connection, self.database.engine, fn)
        finally:
            if slot:
                self.database.release_slot()

    def audit(
        self,
        action: str,
        entity_type: str,
        entity_id: Any = None,
        detail: dict[str, Any] | None = None,
    ) -> None:
        """Record the read (the entry :func:`backend.audit.record` writes for it). Call it from
        the function given to :meth:`read`, after the rows were read: in the worker thread
        (the entry's ``uuid4`` reads ``os.urandom``, a system call that in the event loop gives
        the GIL up to the worker threads and waits to get it back)."""
        from backend.audit.service import read_entry

        self.writes.append(
            read_entry(self.principal, action, entity_type, entity_id, self.request, detail)
        )

    async def finish(self, value: T) -> T:
        """``value``, once this request's deferred writes (last-seen stamp, audit entries) are
        committed (group commit; a failure to store them fails the request)."""
        if self.writes:
            await self.database.run_deferred(self.writes)
        return value

    async def respond(self, body: bytes) -> Response:
        """A 200 ``application/json`` answer of ``body``, once this read's writes are
        committed (group commit; a failure to store them fails the request)."""
        return Response(content=await self.finish(body), media_type="application/json")


def _on_connection(engine: Engine, fn: Callable[[Connection], T]) -> T:
    with engine.connect() as conn:  # closing rolls the read transaction back: nothing written
        return fn(conn)


def read_access(scope: str) -> Callable[[Request], Awaitable[ReadScope]]:
    """The dependency of a read path for callers holding ``scope`` (users pass, API keys need
    it): the same checks and problems as ``require_scope(scope)`` over ``CurrentPrincipal``."""
    check = _scope_check(scope)

    async def _read_access(request: Request) -> ReadScope:
        if request.method not in SAFE_METHODS:  # the writes below are deferred reads' writes
            raise RuntimeError("read paths serve safe methods only")
        principal, writes = await check(request)
        return ReadScope(request, principal, database_of(request), writes)

    _read_access.__name__ = f"read_access_{scope.replace(':', '_')}"
    return _read_access


def unlocked_access(scope: str) -> Callable[[Request], Awaitable[ReadScope]]:
    """:func:`read_access` for an UNSAFE request that manages its own write transactions
    (e.g. a session transition that waits for the robot between its read and its write, see
    :func:`backend.link.dispatch.transition_phased`): the caller is checked as
    ``require_scope(scope)`` checks it (CSRF included, on the cached path as on the database
    path) without ``DbSession``, which on SQLite would hold the process's write turn for the
    whole request. The last-seen stamp comes back in :attr:`ReadScope.writes`:
    :meth:`ReadScope.respond` (or ``Database.run_deferred``) commits it."""
    check = _scope_check(scope)

    async def _unlocked_access(request: Request) -> ReadScope:
        principal, writes = await check(request)
        return ReadScope(request, principal, database_of(request), writes)

    _unlocked_access.__name__ = f"unlocked_access_{scope.replace(':', '_')}"
    return _unlocked_access


def _scope_check(scope: str) -> Callable[[Request], Awaitable[tuple[Principal, list[Write]]]]:
    """The caller of a request holding ``scope``: from the principal cache in the event loop,
    else the database lookup (:func:`_authenticate`); 401/403 problems as usual; the deferred
    writes of the lookup (last-seen stamps) returned, not applied."""
    if scope not in SCOPES:
        raise ValueError(f"unknown scope {scope!r}; known: {sorted(SCOPES)}")

    async def check(request: Request) -> tuple[Principal, list[Write]]:
        from backend.auth.service import cached_principal_and_stamp

        hit = cached_principal_and_stamp(request)
        if hit is not None:
            principal, stamp = hit
            writes: list[Write] = [stamp] if stamp is not None else []
        else:
            principal, writes = await _authenticate(request, database_of(request))
        request.state.principal = principal
        if not principal.has_scope(scope):
            raise PermissionDeniedError(f"the API key lacks the scope {scope!r}")
        return principal, writes

    return check


_lookups: dict[str, asyncio.Future[Principal]] = {}
"""Database lookups of credentials in flight (key: the principal cache's key), for
:func:`_authenticate`."""


async def _authenticate(request: Request, database: Database) -> tuple[Principal, list[Write]]:
    """The database lookup of a credential missing from the principal cache, once per
    credential at a time: when a cache entry expires every concurrent request of that caller
    misses at once, and each would run the same lookup (a burst that made the latency tail).
    Requests arriving while a lookup of the *same credential* runs await its answer (the same
    principal, or the same refusal); its last-seen stamp is written by the first one."""
    from backend.auth.service import credential_key

    key = credential_key(request)
    loop = asyncio.get_running_loop()
    running = _lookups.get(key) if key is not None else None
    if running is not None and running.get_loop() is loop:
        try:
            return await asyncio.shield(running), []
        except asyncio.CancelledError:
            if not running.cancelled():
                raise  # this request was cancelled
            # the first request was cancelled before its answer: look up ourselves
    fut: asyncio.Future[Principal] | None = None
    if key is not None and key not in _lookups:
        fut = _lookups[key] = loop.create_future()
    try:
        slot = await database.acquire_slot()
        try:
            principal, writes = await run_in_threadpool(_authenticate_blocking, request, database)
        finally:
            if slot:
                database.release_slot()
    except BaseException as exc:
        if fut is not None:
            if isinstance(exc, Exception):
                fut.set_exception(exc)
                fut.exception()  # retrieved: no "never retrieved" warning without waiters
            else:
                fut.cancel()
        raise
    else:
        if fut is not None:
            fut.set_result(principal)
        return principal, writes
    finally:
        if fut is not None and key is not None:
            _lookups.pop(key, None)


def _authenticate_blocking(request: Request, database: Database) -> tuple[Principal, list[Write]]:
    from backend.auth.service import authenticate_request

    with database.reader() as session:
        session.info["request_method"] = request.method
        principal = authenticate_request(request, session)
        writes: list[Write] = session.info.pop(DEFERRED_KEY, None) or []
    return principal, writes


class DriverRow(tuple):  # type: ignore[type-arg]
    """Base of the rows :class:`DriverQuery` returns: named tuples (``row.id``) of the values
    SQLAlchemy's own result processors made of the driver's, so equal to a Core ``Row``'s."""

    __slots__ = ()


class DriverQuery:
    """A Core SELECT compiled once for a dialect and run straight on the DB-API connection
    (SQLite's read paths). SQLAlchemy's execution and result machinery cost about 60 % of a
    patient-list query's CPU (0.09 ms of which the driver ran 0.025 ms; py-spy and a timing
    script); what is kept are SQLAlchemy's compiled SQL, its bind processors and its result
    processors, so the bound and returned values are those of ``conn.execute(stmt)``."""

    __slots__ = ("_binds", "_defaults", "_order", "_results", "_row", "_sql")

    def __init__(self, stmt: Select[Any], dialect: Any) -> None:
        compiled = stmt.compile(dialect=dialect)
        self._sql = str(compiled)
        self._order = tuple(compiled.positiontup or ())
        binds = compiled.binds
        self._defaults = {k: binds[k].value for k in self._order}
        self._binds = [binds[k].type.dialect_impl(dialect).bind_processor(dialect)
                       for k in self._order]  # fmt: skip
        cols = list(stmt.selected_columns)
        self._results = [c.type.dialect_impl(dialect).result_processor(dialect, None)
                         for c in cols]  # fmt: skip
        names = [c.key for c in cols]
        base = namedtuple("_Row", names, rename=True)  # type: ignore[misc]
        self._row: Any = type("DriverRow", (base, DriverRow), {"__slots__": ()})

    def rows(self, driver: Any, params: Mapping[str, Any]) -> list[Any]:
        values = [params[k] if k in params else self._defaults[k] for k in self._order]
        args = [v if p is None else p(v) for v, p in zip(values, self._binds, strict=True)]
        procs = self._results
        make = self._row._make
        return [
            make([v if p is None else p(v) for v, p in zip(raw, procs, strict=True)])
            for raw in driver.execute(self._sql, args).fetchall()
        ]


@dataclass(frozen=True, slots=True)
class PageStatements:
    """The statements of one page of a tenant table, built once and executed with bound values:
    ``rows`` (every column of the table, sorted, ``:limit``/``:offset``) and ``count`` (the
    total), both ``WHERE clinic_id = :clinic_id AND <where>``. Building a statement of a
    30-column table costs several times more than running it, so read paths keep them."""

    rows: Select[Any]
    count: Select[Any]

    @classmethod
    def build(
        cls,
        model: type[Any],
        where: Sequence[ColumnElement[bool]],
        sort: SortSpec | None,
        sort_fields: Mapping[str, Any],
    ) -> PageStatements:
        table = model.__table__
        base = select(*table.c).where(table.c.clinic_id == bindparam("clinic_id"), *where)
        return cls.of(base, sort, sort_fields, default=table.c.id)

    @classmethod
    def of(
        cls,
        base: Select[Any],
        sort: SortSpec | None,
        sort_fields: Mapping[str, Any],
        *,
        default: Any,
    ) -> PageStatements:
        """The page (``base`` sorted, then ``default``; ``:limit``/``:offset``) and count
        statements of any filtered SELECT (e.g. one with a join)."""
        ordered = apply_sort(base, sort, sort_fields, default=default)
        rows = ordered.limit(bindparam("limit", type_=Integer)).offset(
            bindparam("offset", type_=Integer)
        )
        return cls(rows, select(func.count()).select_from(base.order_by(None).subquery()))


def tenant_page(
    conn: Connection,
    stmts: PageStatements,
    clinic_id: Any,
    page: PageParams,
    values: Mapping[str, Any],
) -> tuple[Sequence[Any], int]:
    """Rows of one page of a tenant table and the total (``values``: the bound values of
    the statements' filters): the statements and count rule of
    :meth:`TenantRepository.list <backend.core.repository.TenantRepository.list>` (the count
    runs only when the page does not tell the total), without ORM objects. On SQLite the rows
    are :class:`DriverRow` named tuples read through the driver (:class:`DriverQuery`), in one
    read transaction of their own unless the connection is in one already; elsewhere Core
    ``Row`` objects. Both are read by attribute (``row.id``)."""
    params = {**values, "clinic_id": clinic_id, "limit": page.limit, "offset": page.offset}
    if conn.dialect.name != "sqlite":  # Core: the connection's read transaction
        return _page(conn, stmts, page, params)
    driver = conn.connection.driver_connection
    own = not driver.in_transaction  # rows and count in one snapshot
    if own:
        driver.execute("BEGIN")
    try:
        return _page(conn, stmts, page, params)
    finally:
        if own:
            driver.execute("ROLLBACK")


def _page(
    conn: Connection, stmts: PageStatements, page: PageParams, params: Mapping[str, Any]
) -> tuple[Sequence[Any], int]:
    rows = driver_rows(conn, stmts.rows, params)
    if len(rows) < page.limit and (rows or page.offset == 0):
        return rows, page.offset + len(rows)  # same read transaction: exact
    return rows, int(driver_rows(conn, stmts.count, params)[0][0] or 0)


_DRIVER_QUERIES: dict[tuple[Select[Any], str], DriverQuery] = {}
_DRIVER_QUERIES_MAX = 4096  # statements are built once per shape (lru caches): a guard only


def driver_rows(conn: Connection, stmt: Select[Any], params: Mapping[str, Any]) -> list[Any]:
    """The rows of ``stmt`` (a statement built once and kept: the compiled query is cached by
    the statement object) on SQLite through the driver as :class:`DriverRow` named tuples
    (one statement: its own snapshot unless the connection is in a transaction); elsewhere
    Core rows. Both are read by attribute."""
    if conn.dialect.name != "sqlite":
        return list(conn.execute(stmt, params).all())
    key = (stmt, conn.dialect.name)
    query = _DRIVER_QUERIES.get(key)
    if query is None:
        if len(_DRIVER_QUERIES) >= _DRIVER_QUERIES_MAX:
            _DRIVER_QUERIES.clear()
        query = _DRIVER_QUERIES[key] = DriverQuery(stmt, conn.dialect)
    return query.rows(conn.connection.driver_connection, params)
