"""The runtime loop: tick order, timing statistics and misses with a fake clock, faults,
e-stop priority, re-arm rules, jobs never moving by themselves."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from controller.control.base import ControlInput
from controller.hardware.interface import HardwareFault, SensorReading, ValveCommand
from controller.runtime.clock import FakeClock, SimClock, TimingStats, run_fixed_rate
from controller.runtime.config import RuntimeConfig
from controller.runtime.loop import Runtime
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.testing import (
    Q_REST,
    FakeArm,
    ProportionalController,
    Rig,
    build_rig,
)

RigFactory = Callable[..., Rig[Any]]
D = math.radians


# ------------------------------------------------------------------------------ order


class LoggingArm(FakeArm):
    log: list[str]

    def read(self, t: float, dt: float) -> SensorReading:
        self.log.append("read")
        return super().read(t, dt)

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        self.log.append("write")
        super().write(t, dt, command)


class LoggingController(ProportionalController):
    def __init__(self, log: list[str], rt: list[Runtime]) -> None:
        super().__init__()
        self.log = log
        self.rt = rt
        self.inputs: list[ControlInput] = []

    def update(self, inp: ControlInput) -> np.ndarray:
        self.log.append("control")
        # estimate ran before control: the input is this tick's estimate
        np.testing.assert_array_equal(inp.q, self.rt[0].estimator.q)
        self.inputs.append(inp)
        return super().update(inp)


def test_tick_order_read_estimate_control_safety_write_telemetry() -> None:
    log: list[str] = []
    arm = LoggingArm(q0=Q_REST)
    arm.log = log
    holder: list[Runtime] = []
    ctrl = LoggingController(log, holder)
    rig = build_rig(arm)
    rt = rig.rt
    holder.append(rt)
    rt._factory = lambda name, m, p: ctrl
    sup_eval = rt.supervisor.evaluate

    def logged_eval(ctx: Any) -> Any:
        log.append("safety")
        return sup_eval(ctx)

    rt.supervisor.evaluate = logged_eval  # type: ignore[method-assign]
    rt.sink = lambda rec: log.append("telemetry")
    rig.start()
    log.clear()
    rig.tick(3)
    assert log == ["read", "control", "safety", "write", "telemetry"] * 3


def test_safety_acts_between_control_and_write() -> None:
    """The pressure-cap limiter edits the controller's duty before it is written."""
    rig = build_rig()
    rig.const_u = (0.6, 0.6, 0.6, 0.6)
    rig.start(controller="constant")
    rig.tick(2)
    rig.arm.p[0] = rig.model.max_pressure - 1e3  # couple 0 at the cap
    rig.tick()
    w = rig.arm.writes[-1][1]
    assert w[0] == 0.0 and w[2] == pytest.approx(0.6)  # only couple 0's supply blocked
    assert rig.rt.state is State.RUNNING  # a low-priority limit, no stop


# ------------------------------------------------------------------------------ timing


def test_timing_stats_count_misses_with_a_fake_clock() -> None:
    clock = FakeClock()
    stats = TimingStats(0.002)
    slow = {10: 0.0045, 20: 0.0025}  # 2.25 and 1.25 periods of compute

    def body(start: float, period: float, last: float) -> bool:
        k = stats.ticks
        clock.advance(slow.get(k, 0.0005))
        return False

    n = run_fixed_rate(clock, 0.002, body, stats, n_max=40)
    assert n == 40
    assert stats.misses == 2 and stats.max_consecutive_misses == 1
    s = stats.summary()
    assert s["compute_median_us"] == pytest.approx(500.0)
    assert s["compute_max_us"] == pytest.approx(4500.0)
    # after the 4.5 ms tick the schedule skipped missed deadlines: the next period is 6 ms
    assert s["jitter_max_us"] == pytest.approx(4000.0)


def test_sim_clock_never_sleeps_and_reports_no_misses() -> None:
    rig = build_rig()
    stats = rig.rt.run(duration=0.5)
    assert stats.ticks == 250 and stats.misses == 0
    assert rig.rt.t == pytest.approx(0.498)
    assert len(rig.arm.writes) == 250


def test_loop_overrun_in_run_leads_to_holding() -> None:
    clock = FakeClock()
    rig = build_rig(rate_hz=500.0)
    rig.rt.clock = clock
    rig.rt._epoch = 0.0
    rig.const_u = (0.05, 0.05, 0.05, 0.05)
    rig.start(controller="constant")
    n = {"k": 0}

    def sink(rec: Any) -> None:
        n["k"] += 1
        if n["k"] > 10:
            clock.advance(0.0019)  # compute beyond 80 % of the period

    rig.rt.sink = sink
    rig.rt.run(ticks=40, until=lambda rt: rt.state is State.HOLDING)
    assert rig.rt.state is State.HOLDING
    assert "loop_overrun" in rig.alarms()
    assert 10 + SafetyConfig().overrun_count <= n["k"] <= 10 + SafetyConfig().overrun_count + 1


def test_rate_must_be_at_least_200_hz() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        RuntimeConfig(rate_hz=100.0)
    assert build_rig(rate_hz=1000.0).rt.dt == pytest.approx(0.001)


# ------------------------------------------------------------------------------ faults


def test_read_fault_deactivates_and_reset_needs_working_hardware() -> None:
    rig = build_rig()
    rig.start()
    rig.tick(5)
    n_writes = len(rig.arm.writes)
    rig.arm.fail_read = True
    rig.tick()
    assert rig.rt.state is State.FAULT and not rig.arm.active
    rig.tick(5)  # no hardware I/O in Fault
    assert len(rig.arm.writes) == n_writes
    assert math.isnan(rig.rt.record.q[0]) and not rig.rt.record.duty.any()
    ack = rig.rt.command("start")
    assert not ack.accepted and ack.state is State.FAULT and ack.message

    def dead() -> None:
        raise HardwareFault("dead")

    rig.arm.activate = dead  # type: ignore[method-assign]
    ack = rig.rt.command("reset")
    assert not ack.accepted and "hardware did not come back" in ack.message
    assert rig.rt.state is State.FAULT
    del rig.arm.activate
    rig.arm.fail_read = False
    assert rig.rt.command("reset").accepted and rig.rt.state is State.IDLE
    assert rig.arm.active and rig.rt.job is None  # the job was dropped


def test_write_fault_moves_to_fault() -> None:
    rig = build_rig()
    rig.start()
    rig.arm.fail_write = True
    rig.tick()
    assert rig.rt.state is State.FAULT and not rig.arm.active


# ------------------------------------------------------------------------------ e-stop


def test_estop_accepted_in_every_state_and_writes_the_stop_command() -> None:
    for setup in ("idle", "armed", "running", "paused", "holding", "fault"):
        rig = build_rig()
        rig.const_u = (0.05, 0.05, 0.05, 0.05)
        rig.tick()
        if setup != "idle":
            rig.rt.submit(rig.job(controller="constant"))
            rig.rt.command("arm")
        if setup in ("running", "paused", "holding"):
            rig.rt.command("start")
            rig.tick(3)
        if setup == "paused":
            rig.rt.command("pause")
        if setup == "holding":
            rig.rt.command("protective_stop")
        if setup == "fault":
            rig.arm.fail_read = True
            rig.tick()
        ack = rig.rt.command("estop")
        assert ack.accepted, (setup, ack)
        expected = State.FAULT if setup == "fault" else State.ESTOPPED
        assert rig.rt.state is expected
        if setup != "fault":
            rig.tick()
            assert not rig.arm.writes[-1][1].any()


def test_estop_during_a_tick_replaces_that_ticks_command() -> None:
    rig = build_rig()
    rig.const_u = (0.05, 0.05, 0.05, 0.05)
    rig.start(controller="constant")
    rig.tick(3)
    ctrl = rig.rt.controller
    assert ctrl is not None
    orig = ctrl.update

    def update(inp: ControlInput) -> np.ndarray:
        rig.rt.command("estop")  # as if the link thread pressed it mid-tick
        return orig(inp)

    ctrl.update = update  # type: ignore[method-assign]
    rig.tick()
    assert rig.rt.state is State.ESTOPPED
    assert not rig.arm.writes[-1][1].any() and rig.arm.writes[-2][1].any()


def test_estop_has_priority_over_a_protective_stop_and_never_auto_resumes() -> None:
    rig = build_rig()
    rig.start()
    rig.rt.command("protective_stop")
    assert rig.rt.state is State.HOLDING
    assert rig.rt.command("estop").accepted and rig.rt.state is State.ESTOPPED
    rig.tick(3000)  # 6 s: hold, then vent; nothing restarts
    assert rig.rt.state is State.ESTOPPED
    assert not rig.rt.command("start").accepted
    assert not rig.rt.command("resume").accepted


def test_estop_during_fault_is_latched_through_reset() -> None:
    rig = build_rig()
    rig.start()
    rig.arm.fail_read = True
    rig.tick()
    rig.rt.command("estop")
    rig.arm.fail_read = False
    assert rig.rt.command("reset").accepted
    assert rig.rt.state is State.ESTOPPED  # leaving Fault lands in EStopped
    assert rig.rt.command("reset").accepted and rig.rt.state is State.IDLE


# ------------------------------------------------------------------------------ re-arm


def test_after_a_protective_stop_only_explicit_rearm_then_start_moves_again() -> None:
    rig = build_rig(approach_min_time=0.5)
    rig.start(T=3.0)
    rig.tick(1000)  # 2 s: well into the job
    rig.arm.volts_override = (0.0, 5.0)  # open circuit
    rig.tick()
    assert rig.rt.state is State.HOLDING
    for cmd in ("start", "resume", "arm", "rearm"):
        ack = rig.rt.command(cmd)
        assert not ack.accepted, cmd
    assert "sensor_range" in rig.rt.supervisor.breaches[0].rule
    assert "safety breach active" in rig.rt.command("rearm").message
    rig.arm.volts_override = None
    rig.tick(1200)  # the sensor is back; still held / venting, not moving by itself
    assert rig.rt.state is State.HOLDING
    assert all(not w[0::2].any() for _, w in rig.arm.writes[-1200:])  # never a supply valve
    assert rig.rt.command("rearm").accepted and rig.rt.state is State.ARMED
    rig.tick(200)
    assert all(not w.any() for _, w in rig.arm.writes[-200:])  # armed: valves closed
    q_now = rig.rt.estimator.q.copy()
    assert rig.rt.command("start").accepted
    rig.tick()
    # the job restarts with a safe approach from where the arm is, not where it stopped
    assert rig.rt.reference is not None and rig.rt.reference.phase == "approach"
    np.testing.assert_allclose(rig.rt.record.q_ref, q_now, atol=D(0.2))


def test_a_new_job_never_starts_motion_by_itself() -> None:
    rig = build_rig()
    rig.tick()
    assert rig.rt.submit(rig.job()).accepted
    rig.tick(500)
    assert rig.rt.state is State.IDLE and all(not w.any() for _, w in rig.arm.writes)
    assert rig.rt.command("arm").accepted
    rig.tick(500)
    assert rig.rt.state is State.ARMED and all(not w.any() for _, w in rig.arm.writes)
    np.testing.assert_allclose(rig.arm.q, Q_REST, atol=1e-9)


def test_arm_needs_a_job_a_reading_and_no_breach() -> None:
    rig = build_rig()
    ack = rig.rt.command("arm")
    assert not ack.accepted and "no job" in ack.message
    rig.rt.submit(rig.job())
    ack = rig.rt.command("arm")
    assert not ack.accepted and "no sensor reading" in ack.message
    rig.arm.volts_override = (10.0, 5.0)
    rig.tick()
    ack = rig.rt.command("arm")
    assert not ack.accepted and "safety breach" in ack.message
    rig.arm.volts_override = None
    rig.tick()  # the return from the bogus value is itself a jump
    assert "jumped" in rig.rt.command("arm").message
    rig.tick()
    assert rig.rt.command("arm").accepted


def test_arm_refused_without_heartbeat_when_the_watchdog_is_on() -> None:
    rig = build_rig(safety=SafetyConfig(heartbeat_timeout=0.2))
    rig.tick()
    rig.rt.submit(rig.job())
    assert "heartbeat" in rig.rt.command("arm").message
    rig.rt.heartbeat(rig.rt.t)
    rig.tick()
    assert rig.rt.command("arm").accepted


# ------------------------------------------------------------------------------ jobs


def test_submit_rules() -> None:
    rig = build_rig()
    rig.tick()
    assert rig.rt.submit(rig.job(job_id="a")).accepted
    ack = rig.rt.submit(rig.job(job_id="b"))
    assert ack.accepted  # in idle a new job replaces the loaded one (nothing moves either way)
    assert rig.rt.job is not None and rig.rt.job.job_id == "b"
    ack = rig.rt.submit(rig.job(job_id="a"))
    assert not ack.accepted and "duplicate" in ack.message
    ack = rig.rt.submit(rig.job(job_id="c", issued_at=rig.rt.t - 60.0))
    assert not ack.accepted and "stale" in ack.message
    ack = rig.rt.submit(rig.job(job_id="d", controller="nope"))
    assert not ack.accepted and "unknown controller" in ack.message
    rig.rt.command("arm")
    ack = rig.rt.submit(rig.job(job_id="e"))
    assert not ack.accepted and "only in idle" in ack.message
    assert rig.rt.job is not None and rig.rt.job.job_id == "b"  # never partially replaced


def test_job_runs_to_completion_then_idle() -> None:
    rig = build_rig(keep_records=True, approach_min_time=0.2)
    rig.start(T=3.0)
    rig.rt.run(duration=5.0, until=lambda rt: rt.state is State.IDLE)
    assert rig.rt.state is State.IDLE and rig.rt.job is None
    phases = {r.phase for r in rig.records}
    assert {"approach", "job"} <= phases
    err = max(abs(r.q_ref - r.q).max() for r in rig.records if r.phase == "job")
    assert err < D(3.0)
    np.testing.assert_allclose(rig.arm.q, np.add(Q_REST, D(8.0)), atol=D(2.0))
    assert rig.records[-1].state == "idle" or rig.rt.record.state == "idle"
    seqs = [r.seq for r in rig.records]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


def test_pause_freezes_the_reference_and_resume_continues() -> None:
    rig = build_rig(approach_min_time=0.2)
    rig.start(T=3.0)
    rig.tick(300)
    assert rig.rt.command("pause").accepted
    frozen = rig.rt.record.q_ref.copy()
    rig.tick(250)
    np.testing.assert_array_equal(rig.rt.record.q_ref, frozen)
    assert rig.rt.state is State.PAUSED
    assert rig.rt.command("resume").accepted
    rig.tick()
    # continues from where it paused (a step of one tick, no jump)
    assert np.abs(rig.rt.record.q_ref - frozen).max() < D(0.2)


def test_stop_from_running_goes_idle_and_closes_valves() -> None:
    rig = build_rig()
    rig.const_u = (0.05, 0.05, 0.05, 0.05)
    rig.start(controller="constant")
    rig.tick(10)
    assert rig.rt.command("stop").accepted and rig.rt.state is State.IDLE
    rig.tick()
    assert not rig.arm.writes[-1][1].any()
    assert not rig.rt.command("start").accepted


def test_events_report_transitions_alarms_and_jobs() -> None:
    rig = build_rig()
    rig.start()
    rig.arm.volts_override = (0.0, 5.0)
    rig.tick()
    kinds = [e.kind for e in rig.events]
    assert "job" in kinds and "transition" in kinds and "alarm" in kinds
    alarm = next(e for e in rig.events if e.kind == "alarm" and e.rule == "sensor_range")
    assert alarm.severity == "high"
    assert rig.rt.record.flags != 0 and rig.rt.record.breaches


def test_sim_clock_heartbeat_uses_session_time() -> None:
    rig = build_rig(safety=SafetyConfig(heartbeat_timeout=0.2))
    rig.rt.clock = SimClock(5.0)
    rig.rt._epoch = 5.0
    rig.rt.heartbeat()
    assert rig.rt._last_hb == pytest.approx(0.0)


def test_a_flickering_warning_is_reported_once_and_an_escalation_always() -> None:
    rig = build_rig()
    rig.const_u = (0.05, 0.05, 0.05, 0.05)
    rig.start(controller="constant")
    sup = rig.rt.supervisor
    lim = sup.limits
    for k in range(200):  # the arm sits at the edge of the patient's ROM: warn band on/off
        edge = float(rig.rt.estimator.q[0]) + (D(0.5) if k % 2 else -D(0.5))
        sup.set_limits(replace(lim, rom_max=(edge, lim.rom_max[1])))
        rig.tick()
    warn = [e for e in rig.events if e.kind == "alarm" and e.rule == "patient_rom"]
    assert len(warn) == 1 and warn[0].severity == "low"
    assert rig.rt.state is State.RUNNING
    sup.set_limits(replace(lim, rom_max=(float(rig.rt.estimator.q[0]) - D(6.0), lim.rom_max[1])))
    rig.tick()
    rom = [e for e in rig.events if e.kind == "alarm" and e.rule == "patient_rom"]
    assert len(rom) == 2 and rom[1].severity == "high"
    assert rig.rt.state is State.HOLDING


def test_a_controller_exception_is_a_protective_stop_on_the_same_tick() -> None:
    rig = build_rig()
    rig.const_u = (0.05, 0.05, 0.05, 0.05)
    rig.start(controller="constant")
    rig.tick(3)
    ctrl = rig.rt.controller
    assert ctrl is not None

    def broken(inp: ControlInput) -> np.ndarray:
        raise IndexError("bug")

    ctrl.update = broken  # type: ignore[method-assign]
    rig.tick()
    assert rig.rt.state is State.HOLDING
    assert "IndexError" in rig.rt.sm.history[-1].reason
    assert not rig.arm.writes[-1][1].any() and rig.arm.writes[-2][1].any()


def test_a_driver_error_of_any_type_is_a_fault_not_a_crash() -> None:
    rig = build_rig()
    rig.start()

    def bad_write(t: float, dt: float, command: ValveCommand) -> None:
        raise ValueError("write before the device time")

    rig.arm.write = bad_write  # type: ignore[method-assign]
    rig.tick()
    assert rig.rt.state is State.FAULT
    assert "ValueError" in rig.rt.sm.history[-1].reason


def test_a_second_run_continues_after_the_last_tick() -> None:
    rig = build_rig()
    rig.rt.run(ticks=10)
    t = rig.rt.t
    rig.rt.run(ticks=1)
    assert rig.rt.t == pytest.approx(t + rig.rt.dt)


def test_wall_clock_runs_ticks_in_session_time() -> None:
    """Exercises the real clock path (no assertion on how long anything took)."""
    from controller.runtime.clock import WallClock

    rig = build_rig()
    rig.rt.clock = WallClock()
    rig.rt._epoch = rig.rt.clock.now()
    stats = rig.rt.run(ticks=5)
    assert stats.ticks == 5 and len(rig.arm.writes) == 5
    times = [t for t, _ in rig.arm.writes]
    assert times == sorted(times) and times[0] >= 0.0
