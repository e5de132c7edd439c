"""The protective-stop output: hold (all closed), then a paced, ramped vent."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from controller.hardware.interface import ValveCommand
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.stop import StopConfig, StopPhase, StopPolicy
from controller.runtime.testing import FakeArm, FakeArmParams, build_rig

D = math.radians


def test_hold_then_ramped_exhaust_only() -> None:
    p = StopPolicy(StopConfig(hold_time=3.0, vent_ramp_time=5.0, vent_max_duty=0.3))
    p.begin(10.0)
    assert not p.duty(10.0, (0.0, 0.0)).any() and p.phase is StopPhase.HOLD
    assert not p.duty(12.99, (0.0, 0.0)).any()
    d = p.duty(15.5, (0.0, 0.0))
    assert p.phase is StopPhase.VENT
    assert not d[0::2].any()  # never a supply valve
    np.testing.assert_allclose(d[1::2], 0.15)  # halfway up the ramp, all four exhausts
    np.testing.assert_allclose(p.duty(30.0, (0.0, 0.0))[1::2], 0.3)


def test_vent_pauses_per_joint_when_the_arm_moves_and_resumes_with_hysteresis() -> None:
    cfg = StopConfig(hold_time=0.0)
    p = StopPolicy(cfg)
    p.begin(0.0)
    fast = 1.1 * cfg.vent_pause_speed
    mid = 0.5 * (cfg.vent_pause_speed + cfg.vent_resume_speed)
    d = p.duty(1.0, (fast, 0.0))
    assert d[1] == d[3] == 0.0 and d[5] > 0 and d[7] > 0  # shoulder paused, elbow venting
    assert p.duty(1.1, (mid, 0.0))[1] == 0.0  # still paused between the thresholds
    assert p.duty(1.2, (0.9 * cfg.vent_resume_speed, 0.0))[1] > 0.0
    assert p.duty(1.3, (0.0, math.nan))[5] == 0.0  # an unknown speed pauses too


def test_blind_vent_when_sensors_are_implausible() -> None:
    cfg = StopConfig(hold_time=0.0, vent_ramp_time=1.0, vent_max_duty=0.4, blind_vent_factor=0.5)
    p = StopPolicy(cfg)
    p.begin(0.0)
    d = p.duty(5.0, (10.0, 10.0), sensors_ok=False)  # speed not trusted: ignored
    np.testing.assert_allclose(d[1::2], 0.2)


def test_never_vent_with_infinite_hold() -> None:
    p = StopPolicy(StopConfig(hold_time=math.inf))
    p.begin(0.0)
    assert not p.duty(1e6, (0.0, 0.0)).any()


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="vent_max_duty"):
        StopConfig(vent_max_duty=1.5)
    with pytest.raises(ValueError, match="vent_resume_speed"):
        StopConfig(vent_pause_speed=0.1, vent_resume_speed=0.2)


def vent_run(stop: StopConfig) -> tuple[np.ndarray, np.ndarray, int]:
    """Raise the FakeArm against a gravity torque, settle, protective stop, 12 s of stop.
    Returns (q before the stop, joint speeds per tick, ticks with the shoulder vent paused)."""
    params = FakeArmParams(gravity=(6.0, 0.5), spring=(15.0, 5.0))
    arm = FakeArm(params=params, q0=(D(-30), D(30)))
    arm.configure()
    arm.activate()
    for _ in range(2000):  # settle under gravity with the valves closed
        arm.write(0.0, 0.002, ValveCommand.closed())
    # the constant controller does not track: switch the tracking rule off for this test
    rig = build_rig(
        arm,
        SafetyConfig(heartbeat_timeout=None, tracking_error_bound=10.0),
        stop=stop,
        keep_records=True,
    )
    rig.const_u = (0.4, 0.0, 0.1, 0.0)
    rig.start(controller="constant")
    sup = rig.rt.supervisor
    sup.set_limits(replace(sup.limits, max_joint_speed=1e6, max_ee_speed=1e6))
    rig.tick(300)  # pressurise the flexion couples: the arm rises against gravity
    rig.const_u = (0.0, 0.0, 0.0, 0.0)
    rig.tick(1500)  # valves closed: settle
    assert rig.rt.state is State.RUNNING and rig.arm.p[0] > 50e3
    q_up = rig.arm.q.copy()
    rig.rt.command("protective_stop")
    rig.records.clear()
    rig.tick(int(stop.hold_time / rig.rt.dt) - 5)
    assert np.abs(rig.arm.q - q_up).max() < D(0.2)  # HOLD: held where it was
    rig.tick(int(12.0 / rig.rt.dt))
    assert rig.arm.q[0] < q_up[0] - D(20.0)  # VENT: it did come down
    assert {r.phase for r in rig.records} == {"hold", "vent"}
    speeds = np.array([np.abs(r.qd).max() for r in rig.records])
    paused = sum(1 for r in rig.records if r.phase == "vent" and not r.duty[1])
    return q_up, speeds, paused


def test_default_vent_lets_the_arm_down_slowly() -> None:
    cfg = StopConfig(hold_time=1.0)
    _, speeds, _ = vent_run(cfg)
    assert speeds.max() < cfg.vent_pause_speed


def test_vent_pacing_limits_the_drop_speed() -> None:
    fast = StopConfig(hold_time=1.0, vent_ramp_time=0.5, vent_max_duty=1.0)
    unpaced = replace(fast, vent_pause_speed=100.0, vent_resume_speed=50.0)
    _, s_paced, n_paused = vent_run(fast)
    _, s_free, n_free = vent_run(unpaced)
    assert n_paused > 0 and n_free == 0
    assert s_paced.max() < 0.6 * s_free.max()
    assert s_paced.max() < 2.0 * fast.vent_pause_speed


def test_a_sensor_breach_vents_blind_through_the_runtime() -> None:
    """docs/safety.md, protective stop: with a sensor rule active the speed estimate is not
    trusted, so the vent neither pauses for it nor runs at the full ramp: it runs at
    blind_vent_factor x the ramp's duty on every exhaust."""
    stop = StopConfig(hold_time=0.2, vent_ramp_time=0.5, vent_max_duty=0.4, blind_vent_factor=0.5)
    rig = build_rig(FakeArm(), SafetyConfig(heartbeat_timeout=None), stop=stop)
    rig.const_u = (0.05, 0.05, 0.05, 0.05)
    rig.start(controller="constant")
    rig.tick(20)
    assert rig.rt.state is State.RUNNING
    rig.arm.volts_override = (0.0, 5.0)  # the shoulder pot's wiper open: sensor_range
    rig.tick(1)
    assert rig.rt.state is State.HOLDING and "sensor_range" in rig.alarms()
    rig.tick(int((stop.hold_time + stop.vent_ramp_time + 0.2) / rig.rt.dt))
    duty = rig.arm.writes[-1][1]
    assert not duty[0::2].any()  # never a supply valve
    np.testing.assert_allclose(duty[1::2], stop.blind_vent_factor * stop.vent_max_duty)
    # the same stop with trusted sensors vents at the full ramp duty
    ok = build_rig(FakeArm(), SafetyConfig(heartbeat_timeout=None), stop=stop)
    ok.start(controller="constant")
    ok.tick(20)
    ok.rt.command("protective_stop")
    ok.tick(int((stop.hold_time + stop.vent_ramp_time + 0.2) / ok.rt.dt))
    np.testing.assert_allclose(ok.arm.writes[-1][1][1::2], stop.vent_max_duty)
