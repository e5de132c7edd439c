"""A session through the link: handshake, job planned locally, arm/start, telemetry spooled,
sent, stored and acknowledged, states reported, stop; commands the state machine refuses."""

from __future__ import annotations

from typing import Any

import numpy as np
from ctl_link_helpers import WAIT, cmd, job, start_session, wait_until

from controller.link.telemetry import STATE_CODES
from controller.protocol import ErrorMsg, Event, StateMsg


def test_hello_names_the_robot_and_its_spool(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    wait_until(lambda: srv.server.hellos, what="hello")
    h = srv.server.hellos[0]
    assert h.robot_id == "R-TEST-1"
    assert h.robot_config_version == "pneumarm-2022"
    assert h.capabilities.control_rate_hz == 200.0
    assert h.spool == ()
    wait_until(lambda: any(isinstance(m, StateMsg) for m in srv.server.received), what="state")
    assert srv.server.states[0].state == "idle"
    # and again a few times a second, without any change
    wait_until(lambda: len(srv.server.states) >= 5, what="periodic states")
    assert {s.state for s in srv.server.states} == {"idle"}
    assert robot.agent.client.status == "connected"


def test_a_session_runs_and_every_sample_is_stored_once(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    start_session(srv, robot)
    wait_until(lambda: len(srv.server.store.seqs("sess-1")) > 200, what="samples stored")
    ans = srv.call(cmd("stop"))
    assert ans.type == "ack"
    wait_until(lambda: robot.state == "idle")
    wait_until(lambda: robot.spool.stats().batches == 0, what="spool emptied by acks")
    recorded = robot.agent.ring.next_seq["sess-1"]
    seqs = srv.server.store.seqs("sess-1")
    assert seqs == list(range(recorded)), "every sample, once, in order"
    states = [s.state for s in srv.server.states]
    assert "running" in states and states[-1] == "idle"
    # the session's samples: running first, the final (idle) tick last
    rows = srv.server.store.db.execute(
        "SELECT state FROM sample WHERE session='sess-1' ORDER BY seq"
    ).fetchall()
    assert rows[0][0] == STATE_CODES["running"] and rows[-1][0] == STATE_CODES["idle"]


def test_commands_before_arm_are_refused_and_the_arm_stays_safe(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    for kind in ("start", "arm", "resume", "pause", "rearm"):
        ans = srv.call(cmd(kind))
        assert isinstance(ans, ErrorMsg) and ans.code == "rejected", (kind, ans)
    assert "start is accepted only in armed" in srv.server.errors[0].message
    assert "no job loaded" in srv.server.errors[1].message
    assert robot.state == "idle"
    assert not robot.last_duty().any()  # valves closed
    wait_until(
        lambda: (
            sum(isinstance(m, Event) and "refused" in m.message for m in srv.server.received) >= 5
        ),
        what="an event per refused command",
    )


def test_job_outside_the_envelope_or_the_machine_is_rejected_with_the_reason(
    srv: Any, make_robot: Any
) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    narrow = {"shoulder_min": -1.0, "shoulder_max": -0.6, "elbow_min": 0.3, "elbow_max": 0.5,
              "max_ee_speed": 0.1}  # fmt: skip
    ans = srv.call(lambda i: job(i, "j-rom", envelope=narrow))
    assert isinstance(ans, ErrorMsg) and ans.code == "rejected"
    assert "range of motion" in ans.message and "j-rom" in ans.message
    beyond = {"shoulder_min": -2.5, "shoulder_max": 1.0, "elbow_min": 0.0, "elbow_max": 2.0,
              "max_ee_speed": 0.1}  # fmt: skip
    ans = srv.call(lambda i: job(i, "j-machine", envelope=beyond))
    assert isinstance(ans, ErrorMsg) and "shoulder_min below the machine" in ans.message
    fast = {**narrow, "shoulder_min": -2.0, "shoulder_max": 1.5, "elbow_min": 0.0,
            "elbow_max": 2.7, "max_ee_speed": 0.5}  # fmt: skip
    ans = srv.call(lambda i: job(i, "j-fast", envelope=fast))
    assert isinstance(ans, ErrorMsg) and "max_ee_speed above the machine" in ans.message
    assert robot.rt.job is None and robot.state == "idle"
    ans = srv.call(cmd("arm"))
    assert isinstance(ans, ErrorMsg), "nothing to arm: the rejected jobs left nothing loaded"
    assert not np.any([d.any() for _, d in robot.arm.writes[-50:]])


def test_a_second_job_with_the_same_id_is_rejected(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    assert srv.call(lambda i: job(i, "j-dup")).type == "ack"
    assert robot.state == "idle" and robot.rt.job is not None
    ans = srv.call(lambda i: job(i, "j-dup"))
    assert isinstance(ans, ErrorMsg) and "duplicate job id 'j-dup'" in ans.message


def test_stale_or_expired_jobs_are_rejected(srv: Any, make_robot: Any) -> None:
    import time

    make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    ans = srv.call(lambda i: job(i, "j-old", issued_at=time.time() - 60.0, ttl=300.0))
    assert isinstance(ans, ErrorMsg) and "stale job" in ans.message
    ans = srv.call(lambda i: job(i, "j-expired", issued_at=time.time() - 20.0, ttl=10.0))
    assert isinstance(ans, ErrorMsg) and "expired" in ans.message


def test_a_server_heartbeat_too_slow_for_the_watchdog_is_an_alarm(tmp_path: Any) -> None:
    from ctl_link_helpers import Robot

    from controller.link.testing import ServerThread

    srv = ServerThread(tmp_path / "slow.db", heartbeat_interval=0.15)
    srv.start()
    robot = Robot(srv.server.url, tmp_path / "spool.db").start()
    try:
        wait_until(
            lambda: any(isinstance(m, Event) and "too slow" in m.message
                        for m in srv.server.received),
            what="alarm about the heartbeat interval",
        )  # fmt: skip
    finally:
        robot.stop()
        robot.spool.close()
        srv.close()
