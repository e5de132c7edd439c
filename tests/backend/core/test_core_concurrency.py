"""Many concurrent writes and audited reads with very few worker threads: no deadlock (every
request answered, none with 503 "database busy") and every write and audit entry stored."""

from __future__ import annotations

import asyncio
from typing import Any

import anyio.to_thread
import httpx
from fastapi import FastAPI
from sqlalchemy import func, select

from backend.models import AuditLog, Robot


def test_concurrent_writes_and_audited_reads_with_two_threads(
    app: FastAPI, clients: Any
) -> None:
    admin = clients.a_admin
    cookies = dict(admin.cookies)
    headers = {"X-CSRF-Token": admin.headers["X-CSRF-Token"]}
    rid = admin.post("/api/v1/robots", json={"serial": "C-0"}).json()["id"]
    n = 25

    async def main() -> list[int]:
        anyio.to_thread.current_default_thread_limiter().total_tokens = 2
        app.state.db.limit_writers(1)  # what create_app does for worker_threads=2
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(
            transport=transport, base_url="http://testserver", cookies=cookies, headers=headers
        ) as c:
            writes = [c.post("/api/v1/robots", json={"serial": f"C-{i + 1}"}) for i in range(n)]
            patches = [c.patch(f"/api/v1/robots/{rid}", json={"name": f"n{i}"}) for i in range(n)]
            reads = [c.get("/api/v1/audit", params={"limit": 1}) for _ in range(n)]
            me = [c.get("/api/v1/auth/me") for _ in range(n)]
            rs = await asyncio.wait_for(asyncio.gather(*writes, *patches, *reads, *me), 120)
            bad = [r.text for r in rs if r.status_code >= 500]
            assert not bad, bad[:3]
            return [r.status_code for r in rs]

    codes = asyncio.run(main())
    assert codes[:n] == [201] * n, codes[:n]
    assert set(codes[n:]) == {200}, sorted(set(codes))
    with app.state.db.reader() as s:
        assert s.scalar(select(func.count()).select_from(Robot)) == n + 1
        updates = s.scalar(
            select(func.count()).select_from(AuditLog).where(AuditLog.action == "robot.update")
        )
        assert updates == n
