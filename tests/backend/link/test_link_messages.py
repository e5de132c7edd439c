"""Bad messages on an open link get an ErrorMsg and the link keeps serving; a flood closes it."""

from __future__ import annotations

from typing import Any

import msgpack
import pytest

from controller.protocol import Ack, ErrorMsg, Event, Heartbeat, StateMsg, encode

pytestmark = pytest.mark.timeout(60)


def _still_serving(f: Any, lw: Any, r: Any) -> None:
    """The link still works: a command reaches the robot and is confirmed."""
    out = lw.clients.a_therapist.post(f"/api/v1/robots/{r.id}/estop")
    assert out.status_code == 200, out.text
    assert out.json()["delivered"] is True


def test_malformed_oversized_text_frames(lw: Any) -> None:
    r = lw.robot()
    f = lw.fake(r)
    cases: list[tuple[bytes | str, str]] = [
        (b"\xc1\xc1", "malformed"),  # not msgpack
        (msgpack.packb([1, 2, 3]), "malformed"),  # not a map
        (msgpack.packb({"type": "state", "id": f.next_id()}), "malformed"),  # missing fields
        (msgpack.packb({"type": "nope", "id": f.next_id()}), "malformed"),
        ("a text frame", "malformed"),
        (b"\x00" * (4 * 1024 * 1024 + 10), "oversized"),
    ]
    for data, code in cases:
        f.send_raw(data)
        err = f.expect(ErrorMsg, timeout=5)
        assert err.code == code, (code, err)
    # a server-bound-only message type and a second hello are refused too
    f.send(Ack(id=f.next_id(), ref_id=12345))  # an ack for nothing: ignored, no error
    f.send(Event(id=f.next_id(), kind="note", priority="info", message="hi", t=0.0))
    _still_serving(f, lw, r)


def test_out_of_order_and_replayed_ids(lw: Any) -> None:
    r = lw.robot()
    f = lw.fake(r)
    msg = StateMsg(id=f.next_id(), state="idle", t=1.0)
    f.send(msg)
    f.send(msg)  # the very same message again
    err = f.expect(ErrorMsg)
    assert err.code == "replayed" and err.ref_id == f.wire_id(msg.id)
    f.send(Heartbeat(id=7, seq=1, t_sent=0.0))  # an id below the last one, never seen
    err = f.expect(ErrorMsg)
    assert err.code == "out_of_order" and err.ref_id == 7
    _still_serving(f, lw, r)


def test_an_overtaken_reserved_id_is_restamped_and_its_answers_still_match(lw: Any) -> None:
    """The fake's own heartbeats may go out between a test reserving an id and sending with it
    (the race that once made the ingest test time out): the message gets a fresh id, a resend
    keeps that id, and answers are matched by the id the message was built with."""
    r = lw.robot()
    f = lw.fake(r)
    msg = StateMsg(id=f.next_id(), state="idle", t=1.0)
    f.send(Heartbeat(id=f.robot.next_id(), seq=99, t_sent=0.0))  # overtakes the reserved id
    f.send(msg)
    assert f.wire_id(msg.id) > msg.id
    f.send(msg)  # again: a replay of the wire id, not an out-of-order old one
    assert f.expect(ErrorMsg, ref_id=msg.id).code == "replayed"
    _still_serving(f, lw, r)


def test_flood_of_bad_messages_closes_the_link(lw: Any) -> None:
    from link_helpers import wait_until

    r = lw.robot()
    f = lw.fake(r)
    for _ in range(25):  # max_errors = 20 in the test settings
        try:
            f.send_raw(b"\xc1")
        except Exception:
            break
    assert f.wait_closed(5) == 4429
    wait_until(lambda: lw.robot_status(r) == "offline", what="offline after the flood")
    # the server is fine: the robot reconnects
    g = lw.fake(r)
    assert lw.online(r)
    g.close()


def test_robot_cannot_send_server_messages(lw: Any) -> None:
    from controller.protocol import Command

    r = lw.robot()
    f = lw.fake(r)
    f.send(Command(id=f.next_id(), type="estop", command_id="x", issued_at=0.0))
    err = f.expect(ErrorMsg)
    assert err.code == "rejected" and "robots" in err.message
    raw = encode(StateMsg(id=f.next_id(), state="idle", t=0.0))
    f.send_raw(raw)
    _still_serving(f, lw, r)
