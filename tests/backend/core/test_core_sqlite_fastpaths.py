"""SQLite fast paths of backend.core.db: the group commit groups what one event-loop pass
submits, its driver-level inserts store exactly what SQLAlchemy stores, and ``read_here`` ends
its read transaction (a later read sees later commits)."""

from __future__ import annotations

import asyncio
import datetime as dt
import time
import uuid
from typing import Any

import pytest
from sqlalchemy import insert, text

from backend.core.db import Database, DeferredInsert, SqliteInserts
from backend.models import AuditLog, utcnow

TABLE: Any = AuditLog.__table__


def _values(action: str, **over: Any) -> dict[str, Any]:
    values: dict[str, Any] = {c.key: None for c in TABLE.columns}
    values.update(id=uuid.uuid4(), at=utcnow(), actor_type="user", actor_label="ada@example.org",
                  action=action, entity_type="patient", ip="127.0.0.1", user_agent="ua",
                  request_id="req-0001", note="", detail={"ids": ["a", "b"], "n": 2.5})  # fmt: skip
    values.update(over)
    return values


def _stored(db: Database, action: str) -> tuple[Any, ...]:
    with db.engine.connect() as c:  # the raw stored values, as SQLite holds them
        row = c.execute(text("SELECT * FROM audit_log WHERE action = :a"), {"a": action}).one()
    return tuple(row)


def test_one_pass_of_the_loop_is_one_commit(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    commits: list[int] = []
    apply = database._apply

    def counting(writes: Any, inserts: Any = None) -> None:
        commits.append(len(writes))
        apply(writes, inserts)

    monkeypatch.setattr(database, "_apply", counting)

    async def main() -> None:
        # 20 requests answering in the same pass of the loop, with time for the committer
        # thread between them (it takes the GIL while this thread sleeps): before, each job
        # was committed alone
        loop = asyncio.get_running_loop()
        committer = database.committer()
        futs = []
        for i in range(20):
            fut: asyncio.Future[None] = loop.create_future()
            assert committer.submit([DeferredInsert(TABLE, _values(f"g.{i}"))], loop, fut)
            futs.append(fut)
            time.sleep(0.002)
        await asyncio.gather(*futs)

    asyncio.run(main())
    assert commits == [20]  # one write transaction for all of them
    with database.engine.connect() as c:
        assert c.execute(text("SELECT count(*) FROM audit_log")).scalar() == 20


def test_driver_inserts_store_what_sqlalchemy_stores(database: Database) -> None:
    stamp = dt.datetime(2026, 12, 13, 14, 0, 1, 123456, tzinfo=dt.UTC)
    clinic = None  # nullable foreign key: no clinic row needed
    same = {"at": stamp, "clinic_id": clinic, "entity_id": str(uuid.uuid4()),
            "detail": {"ids": ["x"], "unicode": "città", "f": 0.1}}  # fmt: skip
    a, b = _values("via.sqlalchemy", **same), _values("via.driver", **same)
    with database.write_engine.begin() as conn:
        conn.execute(insert(TABLE), [a])
    inserts = SqliteInserts(database.write_engine)
    try:
        assert inserts.covers({TABLE: [b]})
        inserts.apply({TABLE: [b]})
    finally:
        inserts.close()
    ra, rb = _stored(database, "via.sqlalchemy"), _stored(database, "via.driver")
    names = list(TABLE.c.keys())
    for name, va, vb in zip(names, ra, rb, strict=True):
        if name in ("id", "action"):
            assert va != vb
        else:
            assert va == vb, name


def test_partial_rows_take_the_sqlalchemy_path(database: Database) -> None:
    values = _values("partial")
    del values["note"]  # a column left to SQLAlchemy's default handling
    inserts = SqliteInserts(database.write_engine)
    try:
        assert not inserts.covers({TABLE: [values]})
    finally:
        inserts.close()
    database._apply([DeferredInsert(TABLE, values)], inserts)  # falls back, stores it
    assert _stored(database, "partial")


def test_a_failed_driver_batch_stores_nothing_and_the_next_one_works(database: Database) -> None:
    inserts = SqliteInserts(database.write_engine)
    good, dup = _values("ok.1"), _values("ok.2")
    dup["id"] = good["id"]  # primary key clash inside one batch
    try:
        with pytest.raises(Exception, match="UNIQUE"):
            inserts.apply({TABLE: [good, dup]})
        inserts.apply({TABLE: [_values("ok.3")]})
    finally:
        inserts.close()
    with database.engine.connect() as c:
        actions = c.execute(text("SELECT action FROM audit_log")).scalars().all()
    assert actions == ["ok.3"]


def test_read_here_ends_its_read_transaction(database: Database) -> None:
    def count(conn: Any) -> int:
        return int(conn.execute(text("SELECT count(*) FROM audit_log")).scalar() or 0)

    assert database.read_here(count) == 0
    with database.write_engine.begin() as conn:  # another connection commits meanwhile
        conn.execute(insert(TABLE), [_values("later")])
    # a read transaction left open would still see its old snapshot (0)
    assert database.read_here(count) == 1
    assert database.read_here(lambda conn: conn) is database.read_here(lambda conn: conn)


def test_reads_in_the_loop_fail_fast_on_a_lock(database: Database) -> None:
    from backend.core.db import READ_HERE_BUSY_TIMEOUT_MS, SQLITE_BUSY_TIMEOUT_MS

    def timeout(conn: Any) -> int:
        return int(conn.exec_driver_sql("PRAGMA busy_timeout").scalar() or 0)

    assert database.read_here(timeout) == READ_HERE_BUSY_TIMEOUT_MS
    with database.engine.connect() as other:  # the pool's other connections keep theirs
        assert timeout(other) == SQLITE_BUSY_TIMEOUT_MS


def test_a_locked_read_in_the_loop_is_done_again_in_a_thread(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    import threading

    from sqlalchemy.exc import OperationalError

    from backend.core.readpath import ReadScope

    loop_thread = threading.get_ident()
    ran_in: list[int] = []
    scope = ReadScope(request=None, principal=None, database=database)  # type: ignore[arg-type]

    def fn(conn: Any) -> int:
        scope.writes.append(lambda s: None)  # as ReadScope.audit does, once the rows are read
        ran_in.append(threading.get_ident())
        if len(ran_in) == 1:
            raise OperationalError("SELECT", {}, Exception("database is locked"))
        return int(conn.execute(text("SELECT 1")).scalar() or 0)

    assert asyncio.run(scope.read(fn)) == 1
    assert ran_in[0] == loop_thread and ran_in[1] != loop_thread
    assert len(scope.writes) == 1  # the failed attempt's entry was dropped


def test_driver_query_returns_what_core_returns(database: Database) -> None:
    """DriverQuery: SQLAlchemy's SQL, bind and result processors without its execution: the
    rows equal Core's (UUID, aware datetimes, JSON, None, bool), in and out of a transaction."""
    from sqlalchemy import bindparam, select

    from backend.core.readpath import DriverQuery, DriverRow

    mixed = [_values("dq.a"), _values("dq.b", detail=None, actor_id=None, note="ü\x00?"),
             _values("dq.c", at=utcnow() - dt.timedelta(days=400))]  # fmt: skip
    with database.engine.begin() as c:
        c.execute(insert(TABLE), mixed)
    stmt = (
        select(*TABLE.c)
        .where(TABLE.c.action.like(bindparam("pat")), TABLE.c.entity_type == "patient")
        .order_by(TABLE.c.action)
    )
    with database.engine.connect() as c:
        q = DriverQuery(stmt, c.dialect)
        driver = c.connection.driver_connection
        got = q.rows(driver, {"pat": "dq.%"})
        assert not driver.in_transaction  # autocommit driver: the query left nothing open
        core = c.execute(stmt, {"pat": "dq.%"}).all()  # (Core begins a transaction)
        assert [tuple(r) for r in got] == [tuple(r) for r in core] and len(got) == 3
        assert all(isinstance(r, DriverRow) for r in got)
        assert got[1].detail is None and got[0].detail == {"ids": ["a", "b"], "n": 2.5}
        assert got[0].id == core[0].id and got[2].at.tzinfo is not None
        assert driver.in_transaction  # inside Core's transaction too
        assert [tuple(r) for r in q.rows(driver, {"pat": "dq.b"})] == [tuple(core[1])]
        c.rollback()
