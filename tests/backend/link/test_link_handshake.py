"""Robot link handshake: ok, incompatible, unauthenticated, wrong token, another clinic's
robot, config version mismatch, non-hello first message."""

from __future__ import annotations

from typing import Any

import pytest

from controller.protocol import ErrorMsg, Welcome

pytestmark = pytest.mark.timeout(60)


def test_handshake_ok_marks_online_and_then_offline(lw: Any) -> None:
    from link_helpers import wait_until

    r = lw.robot()
    assert lw.robot_status(r) == "offline"
    f = lw.fake(r)
    assert isinstance(f.welcome, Welcome)
    assert f.welcome.heartbeat_interval_s == pytest.approx(0.1)
    assert lw.robot_status(r) == "idle"
    import uuid

    from backend.models import Robot

    with lw.app.state.db.reader() as s:  # the hello's software version (the FHIR Device's)
        row = s.get(Robot, uuid.UUID(r.id))
        assert row is not None and row.reported_software_version == "fake-0"
    # by serial too
    f.close()
    wait_until(lambda: lw.robot_status(r) == "offline", what="offline after close")
    g = lw.fake(r, robot_id=r.serial)
    assert lw.online(r)
    g.close()


@pytest.mark.parametrize(
    ("kw", "code", "close"),
    [
        ({"protocol_version": 99}, "incompatible", 4426),
        ({"token": None}, "unauthenticated", 4401),
        ({"token": "rt_0000_bad"}, "unauthenticated", 4401),
        ({"config_version": "pneumarm-1999"}, "rejected", 4409),
    ],
)
def test_handshake_refusals(lw: Any, kw: dict[str, Any], code: str, close: int) -> None:
    r = lw.robot()
    f = lw.fake(r, connect=False, **kw)
    out = f.connect()
    assert isinstance(out, ErrorMsg), out
    assert out.code == code
    assert out.message
    assert f.robot.close_code == close
    assert not lw.online(r)
    assert lw.robot_status(r) == "offline"


def test_wrong_token_and_other_clinics_robot(lw: Any) -> None:
    a1, a2, b1 = lw.robot("a"), lw.robot("a"), lw.robot("b")
    # a1's token cannot open a2's link, nor clinic B's robot
    for target in (a2, b1):
        f = lw.fake(a1, connect=False, robot_id=target.id)
        out = f.connect()
        assert isinstance(out, ErrorMsg) and out.code == "unauthenticated"
        assert f.robot.close_code == 4403
        assert target.serial not in out.message or a1.serial in out.message
    # a token with a valid shape but another robot's secret
    bad = a2.token.split("_")
    forged = "_".join([bad[0], bad[1], a1.token.split("_")[2]])
    f = lw.fake(a2, connect=False, token=forged)
    out = f.connect()
    assert isinstance(out, ErrorMsg) and out.code == "unauthenticated"
    assert not lw.online(a2) and not lw.online(b1)


def test_first_message_must_be_binary_hello(lw: Any) -> None:
    import asyncio
    import contextlib

    from websockets.asyncio.client import connect

    from controller.protocol import Heartbeat, decode, encode

    r = lw.robot()

    async def go(first: bytes | str) -> tuple[Any, int | None]:
        async with connect(
            lw.server.ws_url, additional_headers={"Authorization": f"Bearer {r.token}"}
        ) as ws:
            await ws.send(first)
            msg = decode(await ws.recv())
            with contextlib.suppress(Exception):
                await asyncio.wait_for(ws.recv(), 3)
            return msg, ws.close_code

    for first in ("hello", encode(Heartbeat(id=1, seq=0, t_sent=0.0)), b"\xc1garbage"):
        msg, code = asyncio.run(go(first))
        assert isinstance(msg, ErrorMsg)
        assert code == 4400
    assert not lw.online(r)
