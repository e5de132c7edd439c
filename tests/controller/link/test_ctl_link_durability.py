"""No sample is lost when the server dies or the network is cut in the middle of a session.

Each test runs a session, breaks the link, checks that the controller held the arm safely
(protective stop on the first tick past the 200 ms heartbeat timeout, every valve closed during
the hold, no supply valve after it), restores the link, ends the session, and then counts the
server's stored samples BY SEQUENCE: exactly 0 .. N-1 where N is what the controller recorded.

- network cut through a TCP proxy the test controls: ``PNEUMARM_LINK_CUT_S`` seconds (default
  2.5); the 30 s cut of issue 5 is the ``slow`` test below;
- a crash of the server (in-process: listening socket closed, connections aborted) and a
  restart on the same port with the same durable store;
- ``kill -9`` of a fake server PROCESS (python -m controller.link.testing) and a restart.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from ctl_link_helpers import WAIT, Robot, cmd, cut_and_stop, job, start_session, wait_until
from tcp_proxy import TcpProxy
from test_ctl_link_watchdog import assert_held, assert_protective_stop

from controller.link.testing import SampleStore

CUT_S = float(os.environ.get("PNEUMARM_LINK_CUT_S", "2.5"))


def finish_and_count(srv_call: Any, robot: Robot, store: SampleStore, session: str) -> None:
    """stop (reset from holding) -> idle; wait for the spool to drain; count by sequence."""
    wait_until(lambda: srv_call(cmd("stop", session)).type == "ack", what="stop acked")
    wait_until(lambda: robot.state == "idle")
    wait_until(lambda: robot.spool.stats().batches == 0, timeout=60, what="spool drained")
    n = robot.agent.ring.next_seq[session]
    seqs = store.seqs(session)
    assert len(seqs) == n, f"{n - len(seqs)} of {n} samples missing"
    assert seqs == list(range(n)), "every sequence number exactly once"


def _cut_and_restore(srv: Any, make_robot: Any, cut_s: float) -> None:
    proxy = TcpProxy(srv.server.port)
    try:
        robot = make_robot(f"ws://127.0.0.1:{proxy.port}/api/v1/robots/link")
        start_session(srv, robot)
        tr = cut_and_stop(srv, robot, lambda: proxy.set_cut(True))
        t_stop = assert_protective_stop(robot, tr)
        wait_until(lambda: robot.agent.client.status != "connected", what="link declared dead")
        time.sleep(cut_s)
        assert robot.state == "holding"
        assert_held(robot, t_stop)
        proxy.set_cut(False)
        wait_until(lambda: robot.agent.client.connects >= 2, what="reconnected")
        assert robot.state == "holding", "reconnecting is not a re-arm"
        finish_and_count(srv.call, robot, srv.server.store, "sess-1")
        assert robot.agent.uplink.stats.replayed > 0
    finally:
        proxy.close()


def test_network_cut_short(srv: Any, make_robot: Any) -> None:
    _cut_and_restore(srv, make_robot, CUT_S)


@pytest.mark.slow
def test_network_cut_30_s(srv: Any, make_robot: Any) -> None:
    _cut_and_restore(srv, make_robot, 30.0)


def test_server_crash_and_restart(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    start_session(srv, robot)
    port = srv.server.port
    t_stop = assert_protective_stop(robot, cut_and_stop(srv, robot, srv.crash))
    time.sleep(1.0)
    srv.start(port)
    wait_until(lambda: robot.agent.client.connects >= 2, what="reconnected")
    assert_held(robot, t_stop)
    hello = srv.server.hellos[-1]
    assert hello.spool and hello.spool[0].session_id == "sess-1", "hello reports the spool"
    finish_and_count(srv.call, robot, srv.server.store, "sess-1")
    assert robot.agent.uplink.stats.replayed > 0, "the spool was replayed after the restart"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _spawn(port: int, store: Path) -> subprocess.Popen[str]:
    p = subprocess.Popen(
        [sys.executable, "-m", "controller.link.testing", "--port", str(port), "--store",
         str(store)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert p.stdout is not None
    line = p.stdout.readline()
    assert line.startswith("listening"), line
    return p


class Control:
    """The fake server process's /control WebSocket (JSON)."""

    def __init__(self, port: int) -> None:
        self.url = f"ws://127.0.0.1:{port}/control"

    def ask(self, req: dict[str, Any]) -> dict[str, Any]:
        from websockets.sync.client import connect

        with connect(self.url, open_timeout=5) as ws:
            ws.send(json.dumps(req))
            out: dict[str, Any] = json.loads(ws.recv(timeout=15))
        return out

    def call(self, build: Any) -> Any:
        msg = build(0).model_dump(mode="python")
        msg.pop("id")
        out = self.ask({"op": "call", "msg": msg})

        class Answer:
            type = out.get("type", "error")
            message = out.get("message") or out.get("error", "")

        return Answer()


def test_kill_9_of_the_server_process_then_restart(tmp_path: Path, make_robot: Any) -> None:
    port, store_path = _free_port(), tmp_path / "server.db"
    proc = _spawn(port, store_path)
    ctl = Control(port)
    try:
        robot = make_robot(f"ws://127.0.0.1:{port}/api/v1/robots/link")
        wait_until(lambda: ctl.ask({"op": "connected"})["connected"], what="robot connected")
        wait_until(lambda: robot.agent.last_heartbeat is not None)
        assert ctl.call(lambda i: job(i, "job-k9", "sess-k9")).type == "ack"
        assert ctl.call(cmd("arm", "sess-k9")).type == "ack"

        def kill() -> None:
            proc.kill()  # SIGKILL
            proc.wait(10)

        t_stop = assert_protective_stop(robot, cut_and_stop(ctl, robot, kill, "sess-k9"))
        time.sleep(1.0)
        proc = _spawn(port, store_path)
        wait_until(lambda: robot.agent.client.connects >= 2, timeout=WAIT, what="reconnected")
        assert_held(robot, t_stop)
        store = SampleStore(store_path)
        try:
            finish_and_count(ctl.call, robot, store, "sess-k9")
            assert robot.agent.uplink.stats.replayed > 0
        finally:
            store.close()
    finally:
        proc.kill()
        proc.wait(10)


def test_a_restarted_controller_reports_and_replays_its_spool(srv: Any, tmp_path: Path) -> None:
    """Acks withheld, the controller stops (SIGTERM path): its spool keeps the session; the
    next controller on the same spool announces it in Hello, replays it, and a new job of the
    same session continues the numbering after it."""
    spool = tmp_path / "robot.spool.db"
    srv.server.acking = False
    first = Robot(srv.server.url, spool, stop_grace=0.2).start()
    try:
        start_session(srv, first)
        n = len(first.arm.writes)
        wait_until(lambda: len(first.arm.writes) > n + 100)
    finally:
        first.stop()
    recorded = first.agent.ring.recorded()["sess-1"]
    left = first.spool.stats().samples
    first.spool.close()
    assert left == recorded, "nothing acknowledged: everything is still spooled"
    srv.server.acking = True
    hellos = len(srv.server.hellos)
    second = Robot(srv.server.url, spool).start()
    try:
        wait_until(lambda: len(srv.server.hellos) > hellos)
        (st,) = srv.server.hellos[-1].spool
        assert (st.session_id, st.first_unacked_seq, st.last_seq) == ("sess-1", 0, recorded - 1)
        wait_until(lambda: second.spool.stats().batches == 0, what="replayed and acked")
        assert srv.server.store.seqs("sess-1") == list(range(recorded))
        # the same session again (a new job, the spool already empty): numbering goes on
        # after the replayed samples, whose numbers the server holds
        seen = len(srv.server.batch_log)
        srv.call(lambda i: job(i, "job-2", "sess-1"))
        for c in ("arm", "start"):
            assert srv.call(cmd(c)).type == "ack"
        wait_until(lambda: len(srv.server.batch_log) > seen + 3, what="new batches")
        starts = [a for _s, a, _n in srv.server.batch_log[seen:]]
        assert min(starts) == recorded, f"numbering restarted at {min(starts)}"
    finally:
        second.stop()
        second.spool.close()
