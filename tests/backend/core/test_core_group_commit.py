"""The group commit of safe requests' deferred writes (backend.core.db.GroupCommitter): a read's
audit entry is committed before its answer leaves, concurrent reads all get theirs, a bad
write fails only its own request, and shutting down commits what is queued."""

from __future__ import annotations

import asyncio
import uuid
from pathlib import Path
from typing import Any

import httpx
from fastapi import FastAPI
from sqlalchemy import func, select, text
from sqlalchemy.orm import Session

from backend.core.db import Database, DeferredInsert
from backend.core.migrate import upgrade
from backend.models import AuditLog, utcnow


def _patient(client: Any) -> str:
    body = {
        "identifier": f"GC-{uuid.uuid4().hex[:8]}", "given_name": "Ada", "family_name": "Group",
        "birth_date": "1950-01-01", "sex": "female", "affected_side": "left",
        "body_mass_kg": 60.0, "upper_arm_length_mm": 300.0, "forearm_length_mm": 330.0,
        "rom": {"shoulder_min_deg": -90.0, "shoulder_max_deg": 30.0, "elbow_min_deg": 10.0,
                "elbow_max_deg": 120.0},
        "max_ee_speed_mm_s": 80.0, "consent": {"given": True, "date": "2026-01-10"},
    }  # fmt: skip
    r = client.post("/api/v1/patients", json=body)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def _reads(app: FastAPI, request_id: str | None = None) -> int:
    with app.state.db.reader() as s:
        q = select(func.count()).select_from(AuditLog).where(AuditLog.action == "patient.read")
        if request_id is not None:
            q = q.where(AuditLog.request_id == request_id)
        return int(s.scalar(q) or 0)


def test_each_answer_leaves_after_its_audit_entry_is_committed(app: FastAPI, clients: Any) -> None:
    pid = _patient(clients.a_admin)
    for _ in range(5):
        r = clients.a_therapist.get(f"/api/v1/patients/{pid}")
        assert r.status_code == 200
        # read on another connection as soon as the answer is there: already committed
        assert _reads(app, r.headers["x-request-id"]) == 1


def test_concurrent_reads_each_store_their_entry(app: FastAPI, clients: Any) -> None:
    pid = _patient(clients.a_admin)
    c = clients.a_therapist
    n = 60

    async def main() -> list[httpx.Response]:
        async with httpx.AsyncClient(
            transport=httpx.ASGITransport(app=app),
            base_url="http://testserver",
            cookies=dict(c.cookies),
        ) as ac:
            return await asyncio.gather(*(ac.get(f"/api/v1/patients/{pid}") for _ in range(n)))

    before = _reads(app)
    rs = asyncio.run(main())
    assert [r.status_code for r in rs] == [200] * n
    assert _reads(app) == before + n
    ids = {r.headers["x-request-id"] for r in rs}
    with app.state.db.reader() as s:
        stored = set(
            s.scalars(select(AuditLog.request_id).where(AuditLog.request_id.in_(ids))).all()
        )
    assert stored == ids


# --- the committer on its own ----------------------------------------------------------------


def _row(action: str) -> DeferredInsert:
    table: Any = AuditLog.__table__
    values = {c.key: None for c in table.columns}
    values.update(id=uuid.uuid4(), at=utcnow(), actor_type="test", actor_label="",
                  action=action, entity_type="", ip="", user_agent="", request_id="",
                  note="")  # fmt: skip
    return DeferredInsert(table, values)


def _actions(db: Database) -> list[str]:
    with db.reader() as s:
        return sorted(s.scalars(select(AuditLog.action)).all())


def _boom(_s: Session) -> None:
    _s.execute(text("INSERT INTO no_such_table VALUES (1)"))


def test_a_bad_write_fails_only_its_own_job(database: Database) -> None:
    async def main() -> list[Any]:
        loop = asyncio.get_running_loop()
        futs = [loop.create_future() for _ in range(3)]
        jobs = [([_row("good.1")], loop, futs[0]), ([_boom], loop, futs[1]),
                ([_row("good.2")], loop, futs[2])]  # fmt: skip
        committer = database.committer()
        await asyncio.to_thread(committer._commit, jobs)  # one batch, deterministically
        return await asyncio.gather(*futs, return_exceptions=True)

    results = asyncio.run(main())
    assert results[0] is None and results[2] is None
    assert isinstance(results[1], Exception)
    assert _actions(database) == ["good.1", "good.2"]


def test_run_deferred_waits_for_the_commit(database: Database) -> None:
    async def main() -> None:
        await asyncio.gather(*(database.run_deferred([_row(f"r.{i}")]) for i in range(20)))
        assert len(_actions(database)) == 20  # every awaited write is committed

    asyncio.run(main())


def test_dispose_commits_what_is_queued(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'gc2.db'}"
    upgrade(url)
    db = Database(url)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        committer = db.committer()
        for i in range(10):
            assert committer.submit([_row(f"q.{i}")], loop, loop.create_future())

    asyncio.run(main())
    db.dispose()
    check = Database(url)
    try:
        assert len(_actions(check)) == 10
    finally:
        check.dispose()
