"""The link's database writes queue for the SQLite write turn (LinkService.run_write), like the
requests and the ingest: outside it they starved in SQLite's busy handler under 20 robots."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from pathlib import Path
from typing import Any

from backend.core.db import Database
from backend.link.hub import LinkService


def test_run_write_waits_for_the_turn_and_releases_it(tmp_path: Path) -> None:
    database = Database(f"sqlite:///{tmp_path / 'x.db'}")
    link = LinkService(database, bus=None, settings=None)  # type: ignore[arg-type]
    ran = threading.Event()

    def work() -> str:
        ran.set()
        return "done"

    async def go() -> Any:
        assert await database.acquire_turn()  # someone else is writing
        task = asyncio.create_task(link.run_write(work))
        await asyncio.sleep(0.3)
        assert not ran.is_set(), "a link write ran while another writer held the turn"
        database.release_turn()
        out = await asyncio.wait_for(task, 10)
        # and it gave the turn back: the next writer gets it at once
        assert await database.acquire_turn()
        database.release_turn()
        return out

    try:
        assert asyncio.run(go()) == "done" and ran.is_set()
    finally:
        database.dispose()


def test_run_write_releases_the_turn_when_the_work_fails(tmp_path: Path) -> None:
    database = Database(f"sqlite:///{tmp_path / 'y.db'}")
    link = LinkService(database, bus=None, settings=None)  # type: ignore[arg-type]

    def boom() -> None:
        raise RuntimeError("write failed")

    async def go() -> None:
        with contextlib.suppress(RuntimeError):
            await link.run_write(boom)
        assert await asyncio.wait_for(database.acquire_turn(), 2)
        database.release_turn()

    try:
        asyncio.run(go())
    finally:
        database.dispose()
