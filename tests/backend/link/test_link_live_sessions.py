"""Live telemetry of a robot's SECOND session: its clock restarts at 0, the viewers see it."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import pytest
from websockets.asyncio.client import connect

from backend.core.security import SESSION_COOKIE
from backend.link.fake_robot import telemetry_batch

pytestmark = pytest.mark.timeout(60)


def test_the_next_short_session_is_streamed_from_its_first_sample(lw: Any) -> None:
    r = lw.robot()
    f = lw.fake(r)
    c = lw.clients.a_therapist
    url = f"ws://127.0.0.1:{lw.server.port}/api/v1/live/robots/{r.id}"
    headers = {"Cookie": f"{SESSION_COOKIE}={c.cookies[SESSION_COOKIE]}"}

    def one_session() -> int:
        """Live telemetry samples seen for a session with 1 s (t 0..1 s) of 500 Hz data."""
        s = lw.session(r)
        assert c.post(f"/api/v1/sessions/{s['id']}/start").status_code == 200

        async def watch() -> int:
            seen = 0
            async with connect(url, additional_headers=headers) as ws:
                await ws.recv()  # hello
                loop = asyncio.get_running_loop()
                for k in range(4):
                    b = telemetry_batch(f.next_id(), s["id"], k * 125, 125)
                    await loop.run_in_executor(None, f.send, b)
                deadline = loop.time() + 3.0
                while loop.time() < deadline:
                    try:
                        msg = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
                    except TimeoutError:
                        continue
                    if msg["type"] == "telemetry" and msg["session_id"] == s["id"]:
                        seen += len(msg["t"])
            return seen

        seen = asyncio.run(watch())
        assert c.post(f"/api/v1/sessions/{s['id']}/stop").status_code == 200
        return seen

    first = one_session()
    second = one_session()  # its t starts at 0 again, below where the first one ended
    assert 20 <= first <= 40
    assert 20 <= second <= 40
