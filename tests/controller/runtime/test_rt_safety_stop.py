"""Every stopping rule through the runtime: a breach on tick k means the command written on
tick k is the protective-stop command (all valves closed), not the controller's."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from controller.model import units
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.testing import Q_REST, FakeArm, FakeArmParams, Rig, volts_of

RigFactory = Callable[..., Rig[Any]]

D = math.radians
HUGE = 1e6


def run_until(
    rig: Rig[Any],
    rule: str,
    max_ticks: int,
    before: Callable[[Rig[Any], int], dict[str, Any]] | None = None,
) -> int:
    """Tick until ``rule`` breaches; return the tick index (asserting it happened)."""
    for k in range(max_ticks):
        kw = before(rig, k) if before else {}
        push = getattr(rig.arm, "push", None)
        if push is not None:
            rig.arm.qd[:] = push  # an external push held for the whole tick
        rig.rt.tick(rig.rt.t + rig.rt.dt, **kw)
        if any(b.rule == rule for b in rig.rt.supervisor.breaches if b.stops):
            return k
    raise AssertionError(f"rule {rule} never breached in {max_ticks} ticks")


def assert_stop_written_on_breach_tick(rig: Rig[Any]) -> None:
    assert rig.rt.state is State.HOLDING
    written = rig.arm.writes[-1][1]
    before = rig.arm.writes[-2][1]
    assert before.any(), "the controller's command must be non-zero, or the test proves nothing"
    np.testing.assert_array_equal(written, np.zeros(8))
    assert rig.rt.record.duty.tolist() == [0.0] * 8  # telemetry shows what was written


def set_limits(rig: Rig[Any], **kw: Any) -> None:
    sup = rig.rt.supervisor
    sup.set_limits(replace(sup.limits, **kw))


def _sensor_nonfinite(rig: Rig[Any]) -> None:
    rig.arm.volts_override = (math.nan, 5.0)


def _sensor_range(rig: Rig[Any]) -> None:
    rig.arm.volts_override = (0.0, float(volts_of(rig.arm.q)[1]))


def _sensor_jump(rig: Rig[Any]) -> None:
    rig.arm.q_offset = (D(5.0), 0.0)


def _sensor_stale(rig: Rig[Any]) -> None:
    rig.arm.freeze_time = True


def _machine_limit(rig: Rig[Any]) -> None:
    L = rig.rt.supervisor.limits
    set_limits(rig, q_max=(float(rig.arm.q[0]) - D(3.0), L.q_max[1]))


def _patient_rom(rig: Rig[Any]) -> None:
    L = rig.rt.supervisor.limits
    set_limits(rig, rom_min=(L.rom_min[0], float(rig.arm.q[1]) + D(5.0)))


def _joint_speed(rig: Rig[Any]) -> None:
    set_limits(rig, max_ee_speed=HUGE)
    rig.arm.push = (0.0, 3.0)  # the patient throws the elbow at 170 deg/s


def _ee_speed(rig: Rig[Any]) -> None:
    set_limits(rig, max_joint_speed=HUGE)
    rig.arm.push = (0.5, 0.0)  # 0.5 rad/s at the shoulder: ~0.3 m/s at the hand


def _pressure_limit(rig: Rig[Any]) -> None:
    rig.arm.p[0] = rig.model.max_pressure + units.kpa(20.0)


def _supply_loss(rig: Rig[Any]) -> None:
    rig.arm.supply_pressure = units.mpa(0.05)


def _supply_over(rig: Rig[Any]) -> None:
    rig.arm.supply_pressure = units.mpa(0.3)


INJECT: dict[str, tuple[Callable[[Rig[Any]], None], int]] = {
    "sensor_nonfinite": (_sensor_nonfinite, 3),
    "sensor_range": (_sensor_range, 3),
    "sensor_jump": (_sensor_jump, 3),
    "sensor_stale": (_sensor_stale, 40),
    "machine_limit": (_machine_limit, 3),
    "patient_rom": (_patient_rom, 3),
    "joint_speed": (_joint_speed, 200),
    "ee_speed": (_ee_speed, 200),
    "pressure_limit": (_pressure_limit, 3),
    "supply_pressure": (_supply_loss, 3),
}


@pytest.mark.parametrize("rule", sorted(INJECT))
def test_breach_stops_on_the_same_tick(make_rig: RigFactory, rule: str) -> None:
    rig = make_rig()
    rig.const_u = (0.05, 0.05, 0.05, 0.05)  # co-contraction: valves open, no motion
    rig.start(controller="constant")
    rig.tick(20)
    assert rig.rt.state is State.RUNNING and rig.arm.writes[-1][1].any()
    inject, max_ticks = INJECT[rule]
    inject(rig)
    run_until(rig, rule, max_ticks)
    assert_stop_written_on_breach_tick(rig)
    assert rule in rig.alarms()


@pytest.mark.parametrize("phase", ["paused", "armed"])
@pytest.mark.parametrize("rule", sorted(INJECT))
def test_breach_stops_when_paused_or_armed(make_rig: RigFactory, rule: str, phase: str) -> None:
    """docs/safety.md 1: a stopping breach in Armed or Paused fires the protective stop too.
    In Paused the controller still drives the valves to hold the arm, so the tick's command is
    replaced as in Running; in Armed the valves are already closed and the state must go to
    Holding all the same (no motion can start from a breached arm)."""
    rig = make_rig()
    rig.const_u = (0.05, 0.05, 0.05, 0.05)
    if phase == "paused":
        rig.start(controller="constant")
        rig.tick(10)
        assert rig.rt.command("pause").accepted
        rig.tick(10)
        assert rig.rt.state is State.PAUSED and rig.arm.writes[-1][1].any()
    else:
        rig.tick()
        assert rig.rt.submit(rig.job(controller="constant")).accepted
        assert rig.rt.command("arm").accepted
        rig.tick(10)
        assert rig.rt.state is State.ARMED
    inject, max_ticks = INJECT[rule]
    inject(rig)
    run_until(rig, rule, max_ticks)
    if phase == "paused":
        assert_stop_written_on_breach_tick(rig)
    else:
        assert rig.rt.state is State.HOLDING
        np.testing.assert_array_equal(rig.arm.writes[-1][1], np.zeros(8))
    assert rule in rig.alarms()


def test_supply_over_pressure_stops(make_rig: RigFactory) -> None:
    rig = make_rig()
    rig.start(controller="constant")
    rig.tick(5)
    _supply_over(rig)
    run_until(rig, "supply_pressure", 3)
    assert_stop_written_on_breach_tick(rig)
    assert rig.rt.supervisor.breaches[0].severity.value == "high"


def test_tracking_error_stops(make_rig: RigFactory) -> None:
    rig = make_rig(
        safety=SafetyConfig(
            heartbeat_timeout=None, tracking_error_bound=D(0.5), tracking_dwell=0.2
        ),
        approach_min_time=0.1,
    )
    rig.start(controller="constant")  # the constant controller does not follow the move
    k = run_until(rig, "tracking_error", 2000)
    assert k > 100  # only after the reference moved away and the dwell passed
    assert_stop_written_on_breach_tick(rig)


def test_valve_response_stops(make_rig: RigFactory) -> None:
    rig = make_rig(FakeArm(q0=Q_REST, stuck_closed={0, 2}))  # shoulder supply valves dead
    rig.const_u = (0.6, 0.6, 0.6, 0.6)
    rig.start(controller="constant")
    k = run_until(rig, "valve_response", 400)
    assert k >= 249  # response_time 0.5 s at 2 ms
    assert_stop_written_on_breach_tick(rig)


def test_reverse_motion_stops(make_rig: RigFactory) -> None:
    swapped = FakeArmParams(torque_gain=(-8e-5, 2.5e-5))  # shoulder tubes swapped
    rig = make_rig(FakeArm(params=swapped, q0=Q_REST))
    rig.const_u = (0.6, -0.6, 0.0, 0.0)  # drive shoulder flexion hard
    rig.start(controller="constant")
    set_limits(rig, max_joint_speed=HUGE, max_ee_speed=HUGE)
    run_until(rig, "reverse_motion", 600)
    assert_stop_written_on_breach_tick(rig)
    assert rig.arm.q[0] < Q_REST[0]  # it really moved the wrong way


def test_loop_overrun_stops(make_rig: RigFactory) -> None:
    rig = make_rig()
    rig.start(controller="constant")
    rig.tick(5)
    k = run_until(rig, "loop_overrun", 20, before=lambda r, k: {"compute_s": 0.0019})
    assert k == SafetyConfig().overrun_count - 1
    assert_stop_written_on_breach_tick(rig)


def test_heartbeat_watchdog_stops(make_rig: RigFactory) -> None:
    rig = make_rig(safety=SafetyConfig(heartbeat_timeout=0.2))
    rig.rt.heartbeat(0.0)
    rig.start(controller="constant")
    for _ in range(50):
        rig.rt.heartbeat(rig.rt.t)
        rig.tick()
    assert rig.rt.state is State.RUNNING
    t_hb = rig.rt.t - rig.rt.dt  # the last heartbeat
    run_until(rig, "heartbeat", 200)
    assert 0.2 < rig.rt.t - t_hb <= 0.2 + rig.rt.dt + 1e-9
    assert_stop_written_on_breach_tick(rig)


def test_every_stopping_rule_has_a_runtime_test() -> None:
    from controller.runtime.safety import RULES

    covered = set(INJECT) | {
        "tracking_error",
        "valve_response",
        "reverse_motion",
        "loop_overrun",
        "heartbeat",
    }
    assert covered == {name for name, _ in RULES}
