"""Malformed, oversized, out-of-order, replayed, misdirected or unauthenticated input from the
server: each is answered with an ErrorMsg (and a local alarm event), the controller carries on,
and the arm stays where the state machine keeps it."""

from __future__ import annotations

import contextlib
import time
from typing import Any

import msgpack
from ctl_link_helpers import WAIT, cmd, job, start_session, wait_until

from controller.link.testing import command_message
from controller.protocol import ErrorMsg, Event, Heartbeat, TelemetryBatch, Welcome, encode


def _errors(srv: Any, code: str) -> list[ErrorMsg]:
    return [e for e in srv.server.errors if e.code == code]


def test_garbage_frames_are_answered_and_the_link_carries_on(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    srv.send_raw(b"\xc1\xc1 not msgpack")
    srv.send_raw("a text frame")
    srv.send_raw(msgpack.packb([1, 2, 3]))
    srv.send_raw(msgpack.packb({"type": "job", "id": 5}))  # missing fields
    srv.send_raw(msgpack.packb({"type": "launch", "id": 6}))  # unknown type
    srv.send_raw(b"\x00" * (robot.config.max_frame_bytes + 10))  # oversized
    wait_until(lambda: len(srv.server.errors) >= 6, what="six error answers")
    assert len(_errors(srv, "malformed")) == 5
    assert len(_errors(srv, "oversized")) == 1
    assert robot.agent.rejected_inbound == 6
    # still the same link, still answering
    assert srv.call(cmd("start")).type == "error"  # refused by the state machine, but answered
    assert robot.agent.client.connects == 1 and robot.state == "idle"
    wait_until(
        lambda: sum(isinstance(m, Event) and m.kind == "alarm" and "rejected a message" in m.message
                    for m in srv.server.received) >= 6,
        what="an alarm event per rejected frame",
    )  # fmt: skip


def test_out_of_order_and_replayed_ids_are_rejected(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    wait_until(lambda: robot.agent.last_heartbeat is not None)
    i = srv.send(lambda i: job(i, "j-1"))
    wait_until(lambda: robot.rt.job is not None, what="job loaded")
    # the same message id again (a replay), and a lower one (out of order)
    srv.send_raw(encode(command_message(i, "arm", "sess-1")))
    srv.send_raw(encode(command_message(i - 1000, "arm", "sess-1")))
    wait_until(lambda: _errors(srv, "replayed") and _errors(srv, "out_of_order"))
    assert robot.state == "idle", "neither replayed arm was executed"


def test_a_replayed_estop_is_still_executed(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    start_session(srv, robot)
    srv.send_raw(encode(command_message(1, "estop", "sess-1")))  # id far below the last one
    wait_until(lambda: robot.state == "estopped", what="estop despite the bad id")
    t_stop = robot.rt.sm.history[-1].t
    wait_until(lambda: robot.arm.writes[-1][0] > t_stop + 0.05)
    assert not any(d.any() for t, d in list(robot.arm.writes) if t > t_stop)


def test_server_only_messages_and_a_second_welcome_are_rejected(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    srv.send(lambda i: Welcome(id=i, protocol_version=1, server_version="x",
                               heartbeat_interval_s=0.05, heartbeat_timeout_s=0.2))  # fmt: skip
    import numpy as np

    from controller.link.telemetry import Segment, make_batches

    seg = Segment("s", 0, np.zeros((3, 19), dtype=np.float32))
    b = make_batches([seg], lambda: 1)[0]
    srv.send(lambda i: TelemetryBatch(id=i, session_id="s", seq_start=0, n=3, channels=b.channels))
    wait_until(lambda: len(_errors(srv, "rejected")) >= 2)
    assert robot.agent.client.connects == 1


def test_stale_replayed_or_misdirected_motion_commands_are_refused(
    srv: Any, make_robot: Any
) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    wait_until(lambda: robot.agent.last_heartbeat is not None)
    assert srv.call(lambda i: job(i, "j-1")).type == "ack"
    ans = srv.call(cmd("arm", issued_at=time.time() - 60.0))
    assert isinstance(ans, ErrorMsg) and "stale arm" in ans.message
    ans = srv.call(cmd("arm", "another-session"))
    assert isinstance(ans, ErrorMsg) and "names session another-session" in ans.message
    assert srv.call(cmd("arm", command_id="c-1")).type == "ack"
    assert srv.call(cmd("stop")).type == "ack"
    wait_until(lambda: robot.state == "idle")
    assert srv.call(lambda i: job(i, "j-2")).type == "ack"
    ans = srv.call(cmd("arm", command_id="c-1"))  # the same command id again
    assert isinstance(ans, ErrorMsg) and "replayed command id" in ans.message
    assert robot.state == "idle"


def test_an_error_flood_closes_the_link_and_the_controller_reconnects(
    srv: Any, make_robot: Any
) -> None:
    robot = make_robot(srv.server.url, max_errors=5, error_window=30.0)
    srv.run(srv.server.connected.wait(), WAIT)
    for _ in range(8):
        with contextlib.suppress(Exception):  # the robot hangs up after the 6th
            srv.send_raw(b"\xc1")
    wait_until(lambda: robot.agent.client.connects >= 2, what="reconnected after the flood")
    assert "too many invalid messages" in robot.agent.client.last_error
    assert robot.state == "idle"


def test_a_wrong_token_is_refused_and_retried_without_crashing(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url, token="rt_wrong")
    wait_until(lambda: "unauthenticated" in robot.agent.client.last_error, what="refusal seen")
    time.sleep(0.5)
    assert robot.agent.client.connects == 0
    assert robot.agent.control.alive and robot.state == "idle"
    assert not srv.server.hellos, "the fake refuses before reading the hello"
    # the runtime sees no heartbeat at all: arming is impossible (the watchdog rule is active)
    assert "heartbeat" in {b.rule for b in robot.rt.supervisor.breaches}


def test_nothing_but_welcome_is_accepted_before_the_handshake_ends(tmp_path: Any) -> None:
    """A server whose first frame is a Job (not a Welcome): refused, nothing executed."""
    import asyncio

    from ctl_link_helpers import Robot
    from websockets.asyncio.server import serve

    async def rogue(ws: Any) -> None:
        await ws.recv()
        await ws.send(encode(job(10**12, "j-rogue")))
        await ws.send(encode(Heartbeat(id=10**12 + 1, seq=0, t_sent=0.0)))
        await asyncio.sleep(0.5)

    loop = asyncio.new_event_loop()
    import threading

    threading.Thread(target=loop.run_forever, daemon=True).start()

    async def start() -> Any:
        return await serve(rogue, "127.0.0.1", 0)

    server = asyncio.run_coroutine_threadsafe(start(), loop).result(10)
    port = server.sockets[0].getsockname()[1]
    robot = Robot(f"ws://127.0.0.1:{port}", tmp_path / "spool.db").start()
    try:
        wait_until(lambda: "expected welcome" in robot.agent.client.last_error)
        assert robot.rt.job is None and robot.agent.client.connects == 0
        assert robot.agent.last_heartbeat is None
    finally:
        robot.stop()
        loop.call_soon_threadsafe(server.close)
