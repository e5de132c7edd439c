"""Each safety rule on its own, at and around its threshold (docs/safety.md)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from controller.model.params import default_robot
from controller.model.patient import PatientEnvelope
from controller.runtime import rules
from controller.runtime.safety import (
    RULES,
    SafetyConfig,
    SafetyContext,
    SafetyLimits,
    SafetyMemory,
    SafetySupervisor,
    Severity,
    limits_for,
    rule_bit,
)

D = math.radians
MODEL = default_robot()
CFG = SafetyConfig()


def lim(**kw: float) -> SafetyLimits:
    env = PatientEnvelope.machine(MODEL)
    if kw:
        env = replace(env, **kw)
    return limits_for(MODEL, env, MODEL.max_joint_speed, MODEL.max_ee_speed)


def ctx(**kw: object) -> SafetyContext:
    c = SafetyContext(q=(D(-30), D(30)), qh=(D(-30), D(30)), volts=(4.0, 6.0))
    for k, v in kw.items():
        setattr(c, k, v)
    return c


def test_machine_limit_bands() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.machine_limit
    assert f(ctx(), CFG, L, m) is None
    b = f(ctx(q=(D(87), D(30))), CFG, L, m)  # 3 deg inside the 90 deg limit: warn band
    assert b is not None and b.severity is Severity.LOW and not b.stops
    b = f(ctx(q=(D(91), D(30))), CFG, L, m)  # 1 deg beyond: still within tolerance -> warn
    assert b is not None and b.severity is Severity.LOW
    b = f(ctx(q=(D(-30), D(-2.5))), CFG, L, m)  # elbow 2.5 deg below 0: stop
    assert b is not None and b.severity is Severity.HIGH and b.stops
    assert b.value == pytest.approx(D(2.5)) and b.limit == CFG.machine_stop_tolerance


def test_patient_rom_bands() -> None:
    L, m = lim(shoulder_min=D(-40), shoulder_max=D(-10)), SafetyMemory()
    f = rules.patient_rom
    assert f(ctx(), CFG, L, m) is None
    b = f(ctx(q=(D(-8), D(30))), CFG, L, m)  # 2 deg outside the ROM: warn
    assert b is not None and b.severity is Severity.LOW
    b = f(ctx(q=(D(-45), D(30))), CFG, L, m)  # 5 deg outside (> 4): stop
    assert b is not None and b.severity is Severity.HIGH and b.rule == "patient_rom"


RAW = replace(CFG, speed_filter_time=0.0)  # thresholds without the smoothing filter


def test_joint_speed_warn_then_stop_after_dwell() -> None:
    L, m = lim(), SafetyMemory()
    cap = L.max_joint_speed
    f = rules.joint_speed
    assert f(ctx(qdh=(0.9 * cap, 0.0)), RAW, L, m) is None
    b = f(ctx(qdh=(1.2 * cap, 0.0)), RAW, L, m)
    assert b is not None and b.severity is Severity.LOW
    assert f(ctx(t=1.0, qdh=(0.0, -1.6 * cap)), RAW, L, m).severity is Severity.LOW  # type: ignore[union-attr]
    b = f(ctx(t=1.0 + RAW.speed_dwell, qdh=(0.0, -1.6 * cap)), RAW, L, m)
    assert b is not None and b.severity is Severity.HIGH
    # dropping below resets the dwell timer
    f(ctx(t=1.1, qdh=(0.0, 0.0)), RAW, L, m)
    assert f(ctx(t=1.11, qdh=(1.6 * cap, 0.0)), RAW, L, m).severity is Severity.LOW  # type: ignore[union-attr]


def test_speed_filter_ignores_noise_spikes_but_not_a_sustained_overspeed() -> None:
    L, m = lim(), SafetyMemory()
    cap = L.max_joint_speed
    f = rules.joint_speed
    rng = np.random.default_rng(0)
    for k in range(2000):  # 4 s at 0.8 x the cap plus spikes up to 2 x the cap
        spike = 1.2 * cap if k % 50 == 0 else 0.0
        v = 0.8 * cap + spike + rng.normal(0.0, 0.05 * cap)
        b = f(ctx(t=k * 0.002, qdh=(v, 0.0)), CFG, L, m)
        assert b is None or not b.stops
    t0 = 4.0
    k = 0
    while True:  # a runaway at 3 x the cap is stopped within ~0.1 s
        k += 1
        b = f(ctx(t=t0 + k * 0.002, qdh=(3.0 * cap, 0.0)), CFG, L, m)
        if b is not None and b.stops:
            break
    assert k * 0.002 < CFG.speed_dwell + 0.05


def test_ee_speed_uses_the_jacobian() -> None:
    L, m = lim(), SafetyMemory()
    reach = MODEL.l1 + MODEL.l2
    f = rules.ee_speed
    w = 1.2 * MODEL.max_ee_speed / reach  # straight arm: hand speed = reach * w1
    b = f(ctx(qh=(0.0, 0.0), qdh=(w, 0.0)), RAW, L, m)
    assert b is not None and b.severity is Severity.LOW
    assert b.value == pytest.approx(1.2 * MODEL.max_ee_speed)
    # elbow only: hand speed = l2 * w2
    assert (
        f(
            ctx(qh=(0.0, 0.0), qdh=(0.0, 0.9 * MODEL.max_ee_speed / MODEL.l2)),
            CFG,
            L,
            SafetyMemory(),
        )
        is None
    )
    # elbow only, unfiltered: l2 * w2 at 1.2 x the cap warns with that value
    b = f(
        ctx(qh=(0.0, 0.0), qdh=(0.0, 1.2 * MODEL.max_ee_speed / MODEL.l2)), RAW, L, SafetyMemory()
    )
    assert b is not None and b.severity is Severity.LOW
    assert b.value == pytest.approx(1.2 * MODEL.max_ee_speed)
    # bent arm (elbow at 90 deg): the hand moves at |(-l2 (w1 + w2), l1 w1)|
    w1, w2 = 0.2, 0.25
    b = f(ctx(qh=(0.0, D(90)), qdh=(w1, w2)), RAW, L, SafetyMemory())
    v = math.hypot(MODEL.l2 * (w1 + w2), MODEL.l1 * w1)
    assert v > MODEL.max_ee_speed  # the case must warn, or it proves nothing
    assert b is not None and b.value == pytest.approx(v)
    w = 1.6 * MODEL.max_ee_speed / reach
    m = SafetyMemory()
    f(ctx(t=0.0, qh=(0.0, 0.0), qdh=(w, 0.0)), RAW, L, m)
    b = f(ctx(t=0.06, qh=(0.0, 0.0), qdh=(w, 0.0)), RAW, L, m)
    assert b is not None and b.severity is Severity.HIGH


def test_tracking_error_needs_the_dwell_and_motion() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.tracking_error
    far = (D(-30 + 11), D(30))
    assert f(ctx(t=0.0, motion=True, q_ref=far), CFG, L, m) is None
    assert f(ctx(t=0.99, motion=True, q_ref=far), CFG, L, m) is None
    b = f(ctx(t=1.0, motion=True, q_ref=far), CFG, L, m)
    assert b is not None and b.severity is Severity.MEDIUM and b.stops
    assert f(ctx(t=2.0, motion=False, q_ref=far), CFG, L, m) is None
    assert f(ctx(t=3.0, motion=True, q_ref=(D(-21), D(30))), CFG, L, m) is None  # 9 deg
    # the elbow's error counts the same
    m = SafetyMemory()
    elbow = (D(-30), D(30 - 11))
    assert f(ctx(t=0.0, motion=True, q_ref=elbow), CFG, L, m) is None
    b = f(ctx(t=1.0, motion=True, q_ref=elbow), CFG, L, m)
    assert b is not None and b.severity is Severity.MEDIUM and b.value == pytest.approx(D(11))


def test_pressure_limit_stop_and_supply_block() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.pressure_limit
    cap = MODEL.max_pressure
    assert f(ctx(pressure=None), CFG, L, m) is None
    duty = np.array([0.5, 0, 0.5, 0, 0, 0.3, 0.2, 0])
    assert f(ctx(pressure=(1e5, 1e5, 1e5, 1e5), duty=duty.copy()), CFG, L, m) is None
    c = ctx(pressure=(cap - 1e3, 1e5, 1e5, cap - 1e3), duty=duty.copy())
    b = f(c, CFG, L, m)
    assert b is not None and b.severity is Severity.LOW
    assert c.duty[0] == 0.0 and c.duty[2] == 0.5 and c.duty[6] == 0.0  # couples 0 and 3 blocked
    assert c.duty[5] == 0.3  # exhausting is never blocked
    b = f(ctx(pressure=(1e5, cap + 11e3, 1e5, 1e5)), CFG, L, m)
    assert b is not None and b.severity is Severity.HIGH


def test_supply_pressure() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.supply_pressure
    assert f(ctx(supply=None), CFG, L, m) is None
    assert f(ctx(supply=MODEL.max_pressure), CFG, L, m) is None
    assert f(ctx(supply=MODEL.max_pressure + 20e3), CFG, L, m).severity is Severity.HIGH  # type: ignore[union-attr]
    assert f(ctx(supply=50e3), CFG, L, m).severity is Severity.MEDIUM  # type: ignore[union-attr]
    # at the thresholds: 1 kPa either side
    over = MODEL.max_pressure + CFG.pressure_tolerance
    assert f(ctx(supply=over - 1e3), CFG, L, m) is None
    b = f(ctx(supply=over + 1e3), CFG, L, m)
    assert b is not None and b.severity is Severity.HIGH and b.limit == pytest.approx(over)
    assert f(ctx(supply=CFG.supply_min + 1e3), CFG, L, m) is None
    b = f(ctx(supply=CFG.supply_min - 1e3), CFG, L, m)
    assert b is not None and b.severity is Severity.MEDIUM and b.limit == CFG.supply_min


@pytest.mark.parametrize(
    ("field", "index"),
    [("q", 0), ("q", 1), ("volts", 0), ("volts", 1)]
    + [("pressure", i) for i in range(4)]
    + [("supply", None)],
)
def test_sensor_nonfinite(field: str, index: int | None) -> None:
    """Any angle, pot voltage, couple pressure or the supply reading NaN / inf: stop."""
    L, m = lim(), SafetyMemory()
    base = ctx(pressure=(0.0, 0.0, 0.0, 0.0), supply=200e3)
    assert rules.sensor_nonfinite(base, CFG, L, m) is None
    for bad_value in (math.nan, math.inf, -math.inf):
        c = ctx(pressure=(0.0, 0.0, 0.0, 0.0), supply=200e3)
        if index is None:
            setattr(c, field, bad_value)
        else:
            vals = list(getattr(c, field))
            vals[index] = bad_value
            setattr(c, field, tuple(vals))
        b = rules.sensor_nonfinite(c, CFG, L, m)
        assert b is not None and b.severity is Severity.HIGH and b.stops, (field, index)


def test_sensor_range_open_circuit() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.sensor_range
    assert f(ctx(volts=(0.2, 9.8)), CFG, L, m) is None
    assert f(ctx(volts=(0.0, 5.0)), CFG, L, m).severity is Severity.HIGH  # type: ignore[union-attr]
    assert f(ctx(volts=(5.0, 10.0)), CFG, L, m).limit == CFG.volts_max  # type: ignore[union-attr]


def test_sensor_jump() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.sensor_jump
    limit = CFG.jump_floor + CFG.jump_speed * 0.002
    assert f(ctx(q=(0.0, 0.0)), CFG, L, m) is None  # first sample
    assert f(ctx(q=(0.9 * limit, 0.0)), CFG, L, m) is None
    # a step that persists is confirmed on the next tick
    assert f(ctx(q=(0.9 * limit, 1.1 * limit)), CFG, L, m) is None
    b = f(ctx(q=(0.9 * limit, 1.1 * limit)), CFG, L, m)
    assert b is not None and b.severity is Severity.HIGH
    assert b.limit == pytest.approx(limit)


def test_sensor_jump_ignores_a_noise_spike_that_comes_back() -> None:
    """Seen on the twin (seed 2, 12-bit ADC, 2 LSB RMS noise): -48.85, -50.01, -47.69 deg while
    the true angle moved 0.02 deg. Not a jump."""
    L, m = lim(), SafetyMemory()
    f = rules.sensor_jump
    for q in (-48.85, -50.01, -47.69, -48.80):
        assert f(ctx(q=(math.radians(q), 0.0)), CFG, L, m) is None


def test_sensor_jump_huge_step_trips_at_once() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.sensor_jump
    assert f(ctx(q=(0.0, 0.0)), CFG, L, m) is None
    b = f(ctx(q=(0.0, math.radians(12.0))), CFG, L, m)
    assert b is not None and b.limit == pytest.approx(CFG.jump_immediate)


def test_sensor_stale_frozen_and_lagging() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.sensor_stale
    for k in range(26):  # reading_t stuck at 0 while the loop advances 2 ms per tick
        b = f(ctx(t=k * 0.002, reading_t=0.0), CFG, L, m)
        assert b is None
    b = f(ctx(t=0.052, reading_t=0.0), CFG, L, m)
    assert b is not None and b.severity is Severity.HIGH
    m2 = SafetyMemory()
    assert f(ctx(t=1.0, reading_t=0.9), CFG, L, m2) is not None  # lags by 100 ms
    # frozen AHEAD of the loop clock (never lagging): the frozen part alone must trip
    m3 = SafetyMemory()
    for k in range(25):  # up to 48 ms without a fresh sample
        assert f(ctx(t=1.0 + k * 0.002, reading_t=2.0), CFG, L, m3) is None
    b = f(ctx(t=1.052, reading_t=2.0), CFG, L, m3)
    assert b is not None and b.severity is Severity.HIGH


def test_valve_response_stuck_supply() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.valve_response
    duty = np.array([0.8, 0, 0, 0, 0, 0, 0, 0])
    for k in range(250):  # 0.5 s of supply, pressure flat
        b = f(ctx(t=k * 0.002, motion=True, duty=duty, pressure=(1e4, 0, 0, 0)), CFG, L, m)
        assert b is None
    b = f(ctx(t=0.5, motion=True, duty=duty, pressure=(1.2e4, 0, 0, 0)), CFG, L, m)
    assert b is not None and b.severity is Severity.MEDIUM
    # rising pressure passes
    m = SafetyMemory()
    for k in range(400):
        b = f(ctx(t=k * 0.002, motion=True, duty=duty, pressure=(k * 100.0, 0, 0, 0)), CFG, L, m)
        assert b is None


def test_reverse_motion() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.reverse_motion
    u = (0.8, -0.8, 0.0, 0.0)  # strong flexion on the shoulder
    against = (-D(20), 0.0)
    assert f(ctx(t=0.0, motion=True, u=u, qdh=against), CFG, L, m) is None
    assert f(ctx(t=0.49, motion=True, u=u, qdh=against), CFG, L, m) is None
    b = f(ctx(t=0.5, motion=True, u=u, qdh=against), CFG, L, m)
    assert b is not None and b.severity is Severity.HIGH
    m = SafetyMemory()
    for k in range(300):  # moving WITH the command is fine
        assert f(ctx(t=k * 0.002, motion=True, u=u, qdh=(D(20), 0.0)), CFG, L, m) is None
    # at the thresholds: just below the speed or the command never trips, just above does
    slow = (-0.9 * CFG.reverse_speed, 0.0)
    fast = (-1.1 * CFG.reverse_speed, 0.0)
    weak = (0.9 * CFG.reverse_command, -0.9 * CFG.reverse_command, 0.0, 0.0)
    strong = (1.1 * CFG.reverse_command, -1.1 * CFG.reverse_command, 0.0, 0.0)
    for u_k, qd_k, trips in ((strong, slow, False), (weak, fast, False), (strong, fast, True)):
        m = SafetyMemory()
        for k in range(round(1.2 * CFG.reverse_time / 0.002)):
            b = f(ctx(t=k * 0.002, motion=True, u=u_k, qdh=qd_k), CFG, L, m)
            if b is not None:
                break
        assert (b is not None) is trips, (u_k, qd_k)
    # the elbow too (net command of couples 2 and 3)
    m = SafetyMemory()
    elbow_u = (0.0, 0.0, -0.8, 0.8)
    f(ctx(t=0.0, motion=True, u=elbow_u, qdh=(0.0, D(20))), CFG, L, m)
    b = f(ctx(t=CFG.reverse_time, motion=True, u=elbow_u, qdh=(0.0, D(20))), CFG, L, m)
    assert b is not None and b.severity is Severity.HIGH


def test_loop_overrun_counts_consecutive() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.loop_overrun
    slow = ctx(compute_s=0.0019)
    for _ in range(CFG.overrun_count - 1):
        assert f(slow, CFG, L, m) is None
    assert f(ctx(), CFG, L, m) is None  # a good tick resets the count
    for _ in range(CFG.overrun_count - 1):
        assert f(ctx(period_s=0.004), CFG, L, m) is None
    b = f(ctx(period_s=0.004), CFG, L, m)
    assert b is not None and b.severity is Severity.MEDIUM


def test_heartbeat_watchdog() -> None:
    L, m = lim(), SafetyMemory()
    f = rules.heartbeat
    assert f(ctx(t=1.0, last_heartbeat=None), CFG, L, m).severity is Severity.MEDIUM  # type: ignore[union-attr]
    assert f(ctx(t=1.0, last_heartbeat=0.85), CFG, L, m) is None
    assert f(ctx(t=1.0, last_heartbeat=0.79), CFG, L, m) is not None
    off = SafetyConfig(heartbeat_timeout=None)
    assert f(ctx(t=1.0, last_heartbeat=None), off, L, m) is None


def test_supervisor_flags_and_stop() -> None:
    sup = SafetySupervisor(CFG, lim())
    c = ctx(last_heartbeat=0.0)
    assert sup.evaluate(c) == () and not sup.stop and sup.flags == 0
    c.volts = (0.0, 5.0)
    bs = sup.evaluate(c)
    assert sup.stop and [b.rule for b in bs] == ["sensor_range"]
    assert sup.flags == rule_bit("sensor_range")
    assert sup.stopping() == bs
    assert len({name for name, _ in RULES}) == len(RULES) == 15


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="tracking_dwell"):
        SafetyConfig(tracking_dwell=-1.0)
    with pytest.raises(ValueError, match="volts_max"):
        SafetyConfig(volts_min=5.0, volts_max=4.0)
