"""A protective stop's cause reaches the console as an alarm Event of the stopped session: the
heartbeat watchdog is active at start-up, before the first heartbeat, and the runtime's alarm
filter reports a rule again only after ALARM_REPEAT s clear, so a link lost within ~1 s of the
link coming up used to stop the robot without a "no heartbeat for N ms" alarm (issue #9: chaos
``server_kill`` -> ``missing_safe_stop``). The filter now forgets the past on arm / start and
always reports an escalation to a stop (controller.runtime.safety.AlarmFilter).

Simulated time (explicit tick times, explicit heartbeats): no wall clock involved."""

from __future__ import annotations

import math
from typing import Any

from controller.link.report import Reporter
from controller.link.telemetry import TelemetryRing
from controller.model.patient import PatientEnvelope
from controller.protocol import Event
from controller.runtime.safety_types import SafetyConfig
from controller.runtime.states import State
from controller.runtime.testing import Q_REST, Rig, build_rig

SESSION = "sess-1"


def _rig() -> tuple[Rig[Any], Reporter]:
    rig = build_rig(safety=SafetyConfig(heartbeat_timeout=0.2))
    ring = TelemetryRing(4096)
    rep = Reporter(rig.rt, ring)
    rig.rt.sink = ring
    rig.rt.on_event = rep.on_runtime_event
    return rig, rep


def _tick_for(rig: Rig[Any], seconds: float, beat: bool) -> None:
    for _ in range(round(seconds / rig.rt.dt)):
        rig.tick()
        if beat:
            rig.rt.heartbeat(rig.rt.t)


def _start(rig: Rig[Any], rep: Reporter, ring: TelemetryRing) -> None:
    job = rig.job(T=30.0)
    assert rig.rt.submit(job).accepted
    rep.job_sessions[job.job_id] = SESSION
    ring.expect(job.job_id, SESSION)
    for c in ("arm", "start"):
        assert rig.rt.command(c).accepted, c
    _tick_for(rig, 0.3, beat=True)
    assert rig.rt.state is State.RUNNING


def _silence_until_stop(rig: Rig[Any]) -> float:
    for _ in range(round(1.0 / rig.rt.dt)):
        rig.tick()
        if rig.rt.state is State.HOLDING:
            return rig.rt.t
    raise AssertionError("no protective stop after 1 s without a heartbeat")


def _events(rep: Reporter) -> list[Event]:
    """What the agent's pump would send now (it drains every 10 ms: call after each phase)."""
    rep.drain_runtime_events()
    out = [b(i) for i, b in enumerate(rep.outbox)]
    rep.outbox.clear()
    return [e for e in out if isinstance(e, Event)]


def _stop_alarms(events: list[Event]) -> list[Event]:
    """The heartbeat alarms that name a silence (not the start-up "no heartbeat from the link")."""
    return [
        e
        for e in events
        if e.kind == "alarm"
        and e.data.get("rule") == "heartbeat"
        and e.message.startswith("no heartbeat for ")
    ]


def test_a_stop_soon_after_link_up_names_its_heartbeat_cause_on_the_session() -> None:
    rig, rep = _rig()
    ring = rep.ring
    _tick_for(rig, 0.3, beat=False)  # the control thread runs before the link is up
    early = _events(rep)
    assert [e.session_id for e in early if e.data.get("rule") == "heartbeat"] == [None]
    rig.rt.heartbeat(rig.rt.t)  # link up (the Welcome)
    _tick_for(rig, 0.05, beat=True)  # the watchdog clears; the console sends the job at once
    _start(rig, rep, ring)
    assert not _stop_alarms(_events(rep))
    _silence_until_stop(rig)  # the link is lost < ALARM_REPEAT after the watchdog cleared
    alarms = _stop_alarms(_events(rep))
    assert len(alarms) == 1, alarms
    ev = alarms[0]
    assert ev.session_id == SESSION
    assert ev.priority == "medium"
    assert ev.message.endswith(" ms"), ev.message
    assert ev.data["state"] == "running"
    assert "heartbeat" in rep.state_msg(0).alarms


def test_a_stop_the_runtime_reports_itself_is_not_reported_twice() -> None:
    rig, rep = _rig()
    ring = rep.ring
    _tick_for(rig, 0.3, beat=False)
    rig.rt.heartbeat(rig.rt.t)
    _tick_for(rig, 1.5, beat=True)  # clear for longer than ALARM_REPEAT: the runtime reports
    _events(rep)
    _start(rig, rep, ring)
    _silence_until_stop(rig)
    alarms = _stop_alarms(_events(rep))
    assert len(alarms) == 1, alarms
    assert alarms[0].session_id == SESSION


def test_a_second_stop_by_the_same_rule_within_a_second_is_reported_too() -> None:
    rig, rep = _rig()
    ring = rep.ring
    rig.rt.heartbeat(rig.rt.t)
    _tick_for(rig, 1.5, beat=True)
    _start(rig, rep, ring)
    t1 = _silence_until_stop(rig)
    first = _stop_alarms(_events(rep))
    rig.rt.heartbeat(rig.rt.t)
    _tick_for(rig, 0.05, beat=True)  # the watchdog clears
    for c in ("rearm", "start"):
        assert rig.rt.command(c).accepted, c
    _tick_for(rig, 0.2, beat=True)
    t2 = _silence_until_stop(rig)
    assert t2 - t1 < 1.0  # within the runtime's ALARM_REPEAT
    alarms = first + _stop_alarms(_events(rep))
    assert len(alarms) == 2, alarms
    assert all(e.session_id == SESSION for e in alarms)


def test_a_warning_that_escalates_to_a_stop_gets_the_stop_alarm() -> None:
    rig = build_rig()  # no watchdog: only the arm's motion
    ring = TelemetryRing(4096)
    rep = Reporter(rig.rt, ring)
    rig.rt.sink = ring
    rig.rt.on_event = rep.on_runtime_event
    rig.const_u = (1.0, 0.0, 1.0, 0.0)  # drives the arm fast, away from its rest posture
    d = math.radians
    q0, q1 = Q_REST
    env = PatientEnvelope(q0 - d(20.0), q0 + d(3.0), q1 - d(20.0), q1 + d(3.0), 0.1)
    rig.tick()
    job = rig.job(controller="constant", envelope=env, q1=Q_REST, T=30.0)
    assert rig.rt.submit(job).accepted
    rep.job_sessions[job.job_id] = SESSION
    ring.expect(job.job_id, SESSION)
    for c in ("arm", "start"):
        assert rig.rt.command(c).accepted, c
    events: list[Event] = []
    for _ in range(round(2.0 / rig.rt.dt)):
        rig.tick()
        events += _events(rep)
        if rig.rt.state is State.HOLDING:
            break
    assert rig.rt.state is State.HOLDING
    causes = {b.rule: b for b in rig.rt.supervisor.stopping()}
    assert causes
    alarms = {e.data["rule"]: e for e in events if e.kind in ("alarm", "limit_hit")}
    warned = {e.data["rule"] for e in events if e.priority == "low"}
    assert warned & set(causes), "the stop's rule warned first (the case under test)"
    for rule, b in causes.items():
        stop = [e for e in events if e.data.get("rule") == rule and e.priority != "low"]
        assert len(stop) == 1, (rule, events)
        assert stop[0].message == b.message
        assert stop[0].priority == b.severity.value
        assert stop[0].session_id == SESSION
        assert stop[0].data["state"] == "running"
    assert set(alarms) >= set(causes)
