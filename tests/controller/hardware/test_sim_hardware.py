"""SimHardware behind the HardwareInterface: lifecycle, time, open-loop physics, stops,
determinism, and the hidden truth."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from controller.hardware.interface import HardwareFault, SensorReading, ValveCommand
from controller.hardware.sim import InvalidValveCommand, SimHardware
from controller.plant import EquilibriumError

D = math.radians
DT = 0.002


def _twin(**kw) -> SimHardware:  # type: ignore[no-untyped-def]
    hw = SimHardware(**kw)
    hw.configure()
    hw.activate()
    return hw


def _drive(hw: SimHardware, duty: dict[int, float], seconds: float, t: float = 0.0) -> float:
    d = np.zeros(8)
    for k, v in duty.items():
        d[k] = v
    cmd = ValveCommand(d)
    for _ in range(round(seconds / DT)):
        hw.read(t, DT)
        hw.write(t, DT, cmd)
        t += DT
    return t


def test_lifecycle_errors() -> None:
    hw = SimHardware(patient="none")
    hw.deactivate()  # safe before configure
    with pytest.raises(HardwareFault, match="not configured"):
        hw.read(0.0, DT)
    hw.configure()
    hw.read(0.0, DT)  # sensors are live once configured
    with pytest.raises(HardwareFault, match="not active"):
        hw.write(0.0, DT, ValveCommand.closed())
    hw.activate()
    hw.write(0.0, DT, ValveCommand.closed())
    hw.deactivate()
    hw.deactivate()  # twice is fine
    with pytest.raises(HardwareFault):
        hw.write(DT, DT, ValveCommand.closed())
    caps = hw.capabilities
    assert caps.kind == "sim" and caps.pwm_frequency_hz == 50.0
    assert not caps.has_pressure_sensors


def test_time_advances_only_through_the_interface() -> None:
    hw = _twin(patient="none")
    assert hw.t == 0.0
    hw.write(0.0, DT, ValveCommand.closed())
    assert hw.t == pytest.approx(DT)
    hw.read(0.01, DT)  # read catches the plant up to its sample time
    assert hw.t == pytest.approx(0.01)
    hw.write(0.02, 1 / 300, ValveCommand.closed())  # gap caught up, non-multiple period
    assert hw.t == pytest.approx(0.02 + 1 / 300, abs=1e-12)
    with pytest.raises(ValueError, match="before"):
        hw.write(0.0, DT, ValveCommand.closed())
    with pytest.raises(ValueError, match="dt"):
        hw.write(hw.t, 0.0, ValveCommand.closed())
    with pytest.raises(ValueError, match="shape"):
        hw.write(hw.t, DT, ValveCommand(np.zeros(4)))


@pytest.mark.parametrize("bad", [np.nan, -0.1, 1.5])
def test_invalid_duties_are_refused_like_a_driver_would(bad: float) -> None:
    hw = _twin(patient="none")
    d = np.zeros(8)
    d[2] = bad
    with pytest.raises(InvalidValveCommand) as ei:
        hw.write(0.0, DT, ValveCommand(d))
    assert isinstance(ei.value, HardwareFault) and isinstance(ei.value, ValueError)
    assert hw.t == 0.0  # nothing was integrated


@pytest.mark.parametrize(
    ("patient", "q0"),
    [("passive-80kg", (-60.0, 60.0)), ("none", (0.0, 0.0)), ("passive-100kg", (-70.0, 90.0))],
)
def test_equilibrium_pressures_hold_the_arm_still(patient: str, q0: tuple[float, float]) -> None:
    hw = _twin(patient=patient, q0=(D(q0[0]), D(q0[1])))
    _drive(hw, {}, 1.0)
    assert np.degrees(hw.truth().q) == pytest.approx(q0, abs=0.05)


def test_equilibrium_beyond_the_supply_is_reported() -> None:
    hw = SimHardware(patient="passive-100kg", q0=(D(0.0), D(0.0)), base_pressure=0.2e6)
    with pytest.raises(EquilibriumError, match="supply"):
        hw.configure()


@pytest.mark.parametrize(
    ("joint", "duty", "sign"),
    [
        (0, {0: 1.0}, 1),  # shoulder flexion couple supplied -> theta1 rises
        (0, {1: 1.0}, -1),  # shoulder flexion couple exhausted -> falls
        (0, {2: 1.0}, -1),  # shoulder extension couple supplied -> falls
        (1, {4: 1.0}, 1),  # elbow flexion supplied -> theta2 rises
        (1, {6: 1.0}, -1),  # elbow extension supplied -> falls
    ],
)
def test_open_loop_directions(joint: int, duty: dict[int, float], sign: int) -> None:
    hw = _twin(patient="passive-80kg", q0=(D(-40.0), D(70.0)))
    q_start = hw.truth().q.copy()
    _drive(hw, duty, 1.5)
    moved = hw.truth().q[joint] - q_start[joint]
    assert sign * moved > D(2.0)


def test_stops_hold_at_the_machine_limits() -> None:
    # Muscle force vanishes at the ends of travel (one muscle fully contracted), so the stops
    # are reached by pushing the handle back and down with 40 N, all couples exhausted.
    hw = _twin(patient="none", q0=(D(-90.0), D(10.0)))
    hw.set_external_force((-40.0, 0.0))
    _drive(hw, {1: 1.0, 3: 1.0, 5: 1.0, 7: 1.0}, 2.0)
    tr = hw.truth()
    rb, stop = hw.params.robot, hw.params.mech.stop_lower
    assert tr.q[0] < rb.shoulder.lower and tr.q[1] < rb.elbow.lower  # past the machine range
    assert tr.q[0] > stop[0] - D(1.5)  # ~33 N m on a 2000 N m/rad stop: < 1 deg deflection
    assert tr.q[1] > stop[1] - D(1.5)
    assert np.all(np.abs(tr.qd) < D(1.0))  # and it stays there


def test_muscles_cannot_reach_the_far_end_of_travel() -> None:
    # the flexion muscles lose all force towards x_max: full supply does not reach 90 / 160 deg
    hw = _twin(patient="none", q0=(D(-40.0), D(70.0)))
    _drive(hw, {0: 1.0, 3: 1.0, 4: 1.0, 7: 1.0}, 3.0)
    q = hw.truth().q
    assert D(0.0) < q[0] < hw.params.robot.shoulder.upper
    assert D(120.0) < q[1] < hw.params.robot.elbow.upper


def test_deactivate_closes_every_valve_at_once() -> None:
    hw = _twin(patient="passive-80kg")
    t = _drive(hw, {0: 1.0, 4: 0.7}, 0.05)
    assert hw.truth().spool.max() > 0.5
    hw.deactivate()
    hw.read(t + 0.005, DT)  # within the 20 ms PWM period that was running
    tr = hw.truth()
    assert tr.coil.max() == 0.0
    assert tr.spool.max() == 0.0


def test_determinism_with_a_seed() -> None:
    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        hw = _twin(seed=seed, patient="spastic-moderate")
        t = 0.0
        rng = np.random.default_rng(0)
        qs = []
        for i in range(300):
            r = hw.read(t, DT)
            d = np.zeros(8)
            d[[0, 3, 5, 6] if (i // 50) % 2 else [1, 2, 4, 7]] = rng.uniform(0, 1, 4)
            hw.write(t, DT, ValveCommand(d))
            t += DT
            qs.append(np.concatenate([r.q, r.volts]))
        return np.array(qs), hw.truth().q

    a, b, c = run(5), run(5), run(6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_nominal_twin_is_deterministic_too() -> None:
    r1 = _twin(patient="none").read(0.0, DT)
    r2 = _twin(patient="none").read(0.0, DT)
    assert np.array_equal(r1.volts, r2.volts)


def test_truth_is_not_reachable_through_the_reading() -> None:
    hw = _twin(patient="passive-80kg")
    _drive(hw, {0: 0.5}, 0.2)
    r = hw.read(hw.t, DT)
    assert type(r) is SensorReading
    assert {f.name for f in dc.fields(r)} == {"t", "q", "volts", "pressure", "supply_pressure"}
    tr = hw.truth()
    assert not np.allclose(r.q, tr.q, atol=D(0.2))
    # the arrays handed out are copies: mutating them does not touch the twin
    r.q[:] = 0.0
    tr.q[:] = 0.0
    assert np.all(hw.truth().q != 0.0)


def test_external_force_on_the_handle() -> None:
    hw = _twin(patient="none", q0=(D(-30.0), D(60.0)))
    hw.set_external_force((0.0, -20.0))  # 20 N pushing the handle down
    _drive(hw, {}, 0.5)
    assert hw.truth().q[0] < D(-30.5)
    with pytest.raises(ValueError):
        hw.set_external_force((1.0, 2.0, 3.0))


def test_set_state_only_while_inactive() -> None:
    hw = _twin(patient="none")
    with pytest.raises(RuntimeError):
        hw.set_state((0.0, 0.0))
    hw.deactivate()
    hw.set_state((D(-30.0), D(20.0)), qd=(0.1, 0.0))
    assert hw.truth().qd[0] == 0.1


@pytest.mark.parametrize("seed", [0, 11, 23, 37])
def test_sampled_plants_integrate_under_bang_bang_driving(seed: int) -> None:
    # extreme draws (fast valves, stiff hysteresis, low inertia) must stay finite and sane
    hw = SimHardware(seed=seed, patient="spastic-severe", q0=(D(-70.0), D(60.0)), base_pressure=0.0)
    hw.configure()
    hw.activate()
    rng = np.random.default_rng(seed)
    t = 0.0
    for i in range(750):
        d = np.zeros(8)
        if i % 100 == 0:
            pattern = rng.integers(0, 2, 4)
        for j in range(4):
            d[2 * j + int(pattern[j])] = 1.0  # each couple either filling or venting, full duty
        hw.read(t, DT)
        hw.write(t, DT, ValveCommand(d))
        t += DT
        tr = hw.truth()
        assert np.all(np.abs(tr.qd) < 20.0)
    assert np.all(np.isfinite(tr.q))
    assert np.all(tr.pressure > -hw.params.gas.atmosphere) and np.all(tr.pressure < 0.31e6)
    assert hw.params.mech.stop_lower[0] - D(3.0) < tr.q[0] < hw.params.mech.stop_upper[0] + D(3.0)
