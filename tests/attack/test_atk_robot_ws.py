"""Attack: the robot WebSocket (``/api/v1/robots/link``) and the browsers' WebSockets (issue 9).

A real uvicorn server (the link tests' ``lw`` fixture) takes, in one test: unauthenticated and
forged handshakes (close 4401/4403), then on an open link an oversized frame, garbage msgpack,
well-formed messages with wrong field types, a replayed and an out-of-order message id — each
answered with an ``ErrorMsg`` while the link keeps serving — and finally a flood of bad frames,
which closes the link (4429). Afterwards a new connection of the same robot works and the HTTP
API still answers: the server survived. Every refusal left a ``security.denied`` audit entry.
The live and viewer WebSockets refuse connections without a session the same way.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any

import msgpack
import pytest
from atk_kit import SECURITY_ACTION, audit_entries

from controller.protocol import ErrorMsg, Heartbeat, StateMsg

pytestmark = pytest.mark.timeout(120)

LINK = "/api/v1/robots/link"


def _bad_frames(f: Any) -> list[tuple[str, Any, str]]:
    """(name, frame or a function of a fresh message id, expected error code)."""
    return [
        ("oversized frame", b"\x00" * (4 * 1024 * 1024 + 10), "oversized"),
        ("garbage msgpack", b"\xc1\xc1\xc1", "malformed"),
        ("truncated msgpack", msgpack.packb({"type": "state", "id": 1})[:-2], "malformed"),
        ("not a map", msgpack.packb([1, 2, 3]), "malformed"),
        ("unknown type", lambda i: msgpack.packb({"type": "root-shell", "id": i}), "malformed"),
        ("wrong types", lambda i: msgpack.packb({"type": "state", "id": i, "state": 7,
                                                 "t": "yesterday"}), "malformed"),
        ("id as a string", msgpack.packb({"type": "heartbeat", "id": "1; DROP TABLE robots",
                                          "seq": 0, "t_sent": 0.0}), "malformed"),
        ("deep nesting", b"\x91" * 100_000 + b"\xc0", "malformed"),
        ("a text frame", "{\"type\": \"hello\"}", "malformed"),
    ]


def _denials(app: Any) -> list[dict[str, Any]]:
    return [dict(e.detail or {}) for e in audit_entries(app, SECURITY_ACTION)
            if (e.detail or {}).get("route") == LINK]


def test_robot_link_survives_every_attack(lw: Any) -> None:
    from link_helpers import wait_until

    r, other = lw.robot("a"), lw.robot("b")
    # handshakes without, with garbage and with another robot's credentials
    for kw, close in (({"token": None}, 4401), ({"token": "rt_" + "0" * 32 + "_forged"}, 4401),
                      ({"token": "pk_notarobot_secret"}, 4401),
                      ({"robot_id": other.id}, 4403)):
        f = lw.fake(r, connect=False, **kw)
        out = f.connect()
        assert isinstance(out, ErrorMsg) and out.code == "unauthenticated", (kw, out)
        assert f.robot.close_code == close, (kw, f.robot.close_code)
    assert not lw.online(r) and not lw.online(other)
    # an open link: every bad frame is answered and the link keeps working
    f = lw.fake(r)
    tried = 0
    for name, data, code in _bad_frames(f):
        f.send_raw(data(f.next_id()) if callable(data) else data)
        try:
            err = f.expect(ErrorMsg, timeout=8)
        except TimeoutError:
            raise AssertionError(f"{name}: no error answered") from None
        tried += 1
        assert err.code == code, (name, err)
    good = StateMsg(id=f.next_id(), state="idle", t=1.0)
    f.send(good)
    f.send(good)  # replayed
    assert f.expect(ErrorMsg).code == "replayed"
    f.send(Heartbeat(id=3, seq=1, t_sent=0.0))  # out of order
    assert f.expect(ErrorMsg).code == "out_of_order"
    tried += 2
    out = lw.clients.a_therapist.post(f"/api/v1/robots/{r.id}/estop")
    assert out.status_code == 200 and out.json()["delivered"] is True, out.text
    # a flood closes the link (max_errors = 20 in the test settings)
    for _ in range(30):
        try:
            f.send_raw(b"\xc1")
        except Exception:
            break
    assert f.wait_closed(8) == 4429
    wait_until(lambda: not lw.online(r), what="offline after the flood")
    # the server survived: the robot reconnects and is commanded; the HTTP API answers
    g = lw.fake(r)
    assert lw.online(r)
    out = lw.clients.a_therapist.post(f"/api/v1/robots/{r.id}/estop")
    assert out.status_code == 200 and out.json()["delivered"] is True, out.text
    assert lw.clients.a_admin.get("/api/v1/auth/me").status_code == 200
    g.close()
    statuses = {d["status"] for d in _denials(lw.app)}
    assert {401, 403, 429} <= statuses, statuses
    assert all(r.token not in str(d) for d in _denials(lw.app))
    print(f"robot link: 4 refused handshakes, {tried} bad messages, 1 flood; server survived")


@pytest.mark.parametrize("path", ["/api/v1/live/robots/{rid}", "/api/v1/robots/{rid}/viewer"])
def test_browser_websockets_refuse_without_a_session(lw: Any, path: str) -> None:
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    r = lw.robot("a")
    url = f"ws://127.0.0.1:{lw.server.port}" + path.format(rid=r.id)

    async def go(headers: dict[str, str]) -> int | None:
        try:
            async with connect(url, additional_headers=headers) as ws:
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(ws.recv(), 5)
                return ws.close_code
        except InvalidStatus as exc:  # refused before the handshake (a denial response)
            return int(exc.response.status_code)

    for headers in ({}, {"Cookie": "pneumarm_session=garbage"},
                    {"Authorization": f"Bearer {lw.world.a.api_key}"}):
        code = asyncio.run(go(headers))
        assert code in (401, 403, 4401, 4403), (headers, code)


def test_non_finite_state_is_refused(lw: Any) -> None:
    r = lw.robot("a")
    f = lw.fake(r)
    f.send_raw(msgpack.packb({"type": "state", "id": f.next_id(), "state": "idle",
                              "t": float("nan")}))
    assert f.expect(ErrorMsg, timeout=5).code == "malformed"
