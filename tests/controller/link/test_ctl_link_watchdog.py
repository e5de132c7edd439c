"""The link's liveness: 200 ms without a server heartbeat -> the runtime's protective stop on
the first tick past the timeout, valves closed on that very tick; never a resume without an
explicit re-arm; the e-stop from the server reaches the valves through the same path."""

from __future__ import annotations

from typing import Any

import numpy as np
from ctl_link_helpers import WAIT, cmd, cut_and_stop, start_session, wait_until

from controller.protocol import Event
from controller.runtime.states import State
from controller.runtime.stop import StopConfig

HOLD = StopConfig().hold_time
TIMEOUT = 0.2  # SafetyConfig().heartbeat_timeout


def assert_protective_stop(robot: Any, tr: Any) -> float:
    """The stop ``tr`` happened on the first tick more than TIMEOUT after the last heartbeat
    before it, for the heartbeat rule, writing closed valves on that tick; returns its time."""
    assert tr.target is State.HOLDING and "heartbeat" in tr.reason, tr.reason
    hb = max(h for h in robot.agent.heartbeat_log if h < tr.t)
    writes = list(robot.arm.writes)
    times = np.array([t for t, _ in writes])
    k = int(np.flatnonzero(np.isclose(times, tr.t, atol=1e-9))[0])
    assert tr.t - hb > TIMEOUT
    assert times[k - 1] - hb <= TIMEOUT, "not the first tick past the timeout"
    assert not writes[k][1].any(), "the stop tick itself writes closed valves"
    assert any(d.any() for _, d in writes[max(0, k - 20) : k]), "the arm was being driven"
    return float(tr.t)


def assert_held(robot: Any, t_stop: float) -> None:
    """After the stop: every valve closed during HOLD, never a supply valve after it."""
    for t, d in list(robot.arm.writes):
        if t < t_stop:
            continue
        if t < t_stop + HOLD:
            assert not d.any(), (t - t_stop, d)
        assert not d[0::2].any(), "a supply valve opened after the stop"


def test_silent_server_means_a_protective_stop_and_no_auto_resume(
    srv: Any, make_robot: Any
) -> None:
    robot = make_robot(srv.server.url, link_timeout=30.0)  # TCP link kept: the runtime decides
    start_session(srv, robot)
    # the runtime reports a rule again only after 1 s clear (ALARM_REPEAT): the watchdog was
    # active at start-up, before the first heartbeat
    wait_until(lambda: robot.rt.t > 2.0)

    def silence() -> None:
        srv.server.heartbeating = False

    t_stop = assert_protective_stop(robot, cut_and_stop(srv, robot, silence))
    srv.server.heartbeating = True
    wait_until(lambda: robot.agent.last_heartbeat > t_stop, what="heartbeats again")
    wait_until(lambda: robot.rt.t > t_stop + 1.0)
    assert robot.state == "holding", "no resume without an explicit re-arm"
    assert_held(robot, t_stop)
    st = [s for s in srv.server.states if s.state == "holding"]
    assert st and "heartbeat" in st[-1].alarms
    events = [m for m in srv.server.received if isinstance(m, Event) and m.t >= t_stop - 0.01]
    assert any(
        e.kind == "alarm"
        and e.priority == "medium"
        and e.data.get("rule") == "heartbeat"
        and e.session_id == "sess-1"
        for e in events
    ), "the alarm, with its priority"
    assert any(e.kind == "state_change" and e.priority == "high" and "holding" in e.message
               for e in events)  # fmt: skip
    assert srv.call(cmd("resume")).type == "error"
    assert srv.call(cmd("start")).type == "error"
    assert srv.call(cmd("rearm")).type == "ack"
    assert robot.state == "armed"
    assert srv.call(cmd("start")).type == "ack"
    wait_until(lambda: robot.state == "running")


def test_stop_in_holding_resets_to_idle_with_the_valves_closed(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url, link_timeout=30.0)
    start_session(srv, robot)
    srv.server.heartbeating = False
    wait_until(lambda: robot.state == "holding")
    srv.server.heartbeating = True
    wait_until(lambda: robot.agent.last_heartbeat > robot.rt.sm.history[-1].t)
    assert srv.call(cmd("stop")).type == "ack"
    assert robot.state == "idle" and robot.rt.job is None
    n = len(robot.arm.writes)
    wait_until(lambda: len(robot.arm.writes) > n + 10)
    assert not robot.last_duty().any()


def test_estop_from_the_server_closes_the_valves_on_the_next_write(
    srv: Any, make_robot: Any
) -> None:
    robot = make_robot(srv.server.url)
    start_session(srv, robot)
    wait_until(lambda: len(robot.arm.writes) > 50)
    n_before = len(robot.arm.writes)
    ans = srv.call(cmd("estop"))
    assert ans.type == "ack"
    assert robot.state == "estopped"
    wait_until(lambda: len(robot.arm.writes) > n_before + 10)
    tr = [t for t in robot.rt.sm.history if t.target is State.ESTOPPED][-1]
    assert "e-stop from the console" in tr.reason
    # every tick after the one the e-stop arrived in writes the stop command (hold: all
    # closed); the tick in flight may have written its own command first
    after = [d for t, d in list(robot.arm.writes) if t > tr.t]
    assert after and not any(d.any() for d in after)
    assert srv.call(cmd("start")).type == "error", "no motion after an e-stop without rearm"
    assert srv.call(cmd("rearm")).type == "ack" and robot.state == "armed"


def test_estop_is_accepted_in_every_state(srv: Any, make_robot: Any) -> None:
    robot = make_robot(srv.server.url)
    srv.run(srv.server.connected.wait(), WAIT)
    assert srv.call(cmd("estop", None)).type == "ack"  # idle, no job
    assert robot.state == "estopped"
    assert srv.call(cmd("estop", None)).type == "ack"  # again
    assert srv.call(cmd("stop", None)).type == "ack"  # estopped -> reset -> idle
    assert robot.state == "idle"


def test_a_hardware_fault_is_reported_as_a_high_priority_fault_event(
    srv: Any, make_robot: Any
) -> None:
    robot = make_robot(srv.server.url)
    start_session(srv, robot)
    robot.arm.fail_read = True
    wait_until(lambda: robot.state == "fault")

    def fault_event() -> Any:
        return [m for m in srv.server.received if isinstance(m, Event) and m.kind == "fault"]

    (ev,) = wait_until(fault_event, what="fault event")
    assert ev.priority == "high" and "injected read failure" in ev.message
    assert ev.session_id == "sess-1"
    wait_until(lambda: srv.server.states[-1].state == "fault")
    assert "fault" in srv.server.states[-1].alarms
    assert srv.call(cmd("rearm")).type == "error", "a fault is not re-armed from the console"
