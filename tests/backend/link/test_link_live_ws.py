"""The consoles' live WebSocket: refuses unauthenticated, cross-origin and other-clinic viewers;
streams state, decimated telemetry and the offline alarm."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from backend.core.security import SESSION_COOKIE
from backend.link.fake_robot import telemetry_batch

pytestmark = pytest.mark.timeout(60)


def _url(lw: Any, robot_id: str) -> str:
    return f"ws://127.0.0.1:{lw.server.port}/api/v1/live/robots/{robot_id}"


def _cookie(client: Any) -> dict[str, str]:
    return {"Cookie": f"{SESSION_COOKIE}={client.cookies[SESSION_COOKIE]}"}


def _status(lw: Any, robot_id: str, headers: dict[str, str]) -> int:
    async def go() -> int:
        try:
            async with connect(_url(lw, robot_id), additional_headers=headers):
                return 101
        except InvalidStatus as exc:
            return int(exc.response.status_code)

    return asyncio.run(go())


def test_live_refusals(lw: Any) -> None:
    a, b = lw.robot("a"), lw.robot("b")
    assert _status(lw, a.id, {}) == 401
    assert _status(lw, a.id, {"Cookie": f"{SESSION_COOKIE}=forged"}) == 401
    assert _status(lw, b.id, _cookie(lw.clients.a_therapist)) == 404
    assert _status(lw, "not-a-uuid", _cookie(lw.clients.a_therapist)) == 404
    assert _status(lw, a.id, _cookie(lw.clients.b_admin)) == 404
    evil = {**_cookie(lw.clients.a_therapist), "Origin": "https://evil.example"}
    assert _status(lw, a.id, evil) == 403
    assert _status(lw, a.id, _cookie(lw.clients.a_therapist)) == 101
    assert _status(lw, b.id, _cookie(lw.clients.b_therapist)) == 101


def test_live_stream(lw: Any) -> None:
    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    c = lw.clients.a_therapist
    assert c.post(f"/api/v1/sessions/{s['id']}/start").status_code == 200

    async def watch() -> list[dict[str, Any]]:
        got: list[dict[str, Any]] = []
        async with connect(_url(lw, r.id), additional_headers=_cookie(c)) as ws:
            hello = json.loads(await ws.recv())
            got.append(hello)
            loop = asyncio.get_running_loop()
            # 1 s of telemetry at 500 Hz in 4 batches, then a state report, then the robot dies
            for k in range(4):
                b = telemetry_batch(f.next_id(), s["id"], k * 125, 125)
                await loop.run_in_executor(None, f.send, b)
            await loop.run_in_executor(None, f.report, "running")
            await loop.run_in_executor(None, f.kill)
            deadline = loop.time() + 8
            while loop.time() < deadline:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 8))
                got.append(msg)
                if msg["type"] == "event" and msg["kind"] == "alarm":
                    break
        return got

    got = asyncio.run(watch())
    assert got[0] == {
        "type": "hello",
        "robot_id": r.id,
        "online": True,
        "state": "running",
        "session_id": s["id"],
    }
    tel = [m for m in got if m["type"] == "telemetry"]
    n = sum(len(m["t"]) for m in tel)
    assert 20 <= n <= 40  # 1 s decimated to about 30 Hz (not 500)
    assert set(tel[0]["channels"]) >= {"q_shoulder", "q_ref_elbow", "p_sh_flex"}
    assert any(m["type"] == "state" and m["state"] == "running" for m in got)
    assert any(m["type"] == "link" and m["online"] is False for m in got)
    alarm = got[-1]
    assert alarm["type"] == "event" and alarm["priority"] == "high"
    assert alarm["session_id"] == s["id"]
