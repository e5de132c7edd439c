"""Every fault the twin can inject produces the observable a real fault would."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.hardware.interface import HardwareFault, ValveCommand
from controller.hardware.sim import SimHardware
from controller.plant import DeviceLost, SensorDropout, SensorJump, SupplyLoss, ValveStuck

D = math.radians
DT = 0.002


def _twin(**kw) -> SimHardware:  # type: ignore[no-untyped-def]
    hw = SimHardware(**kw)
    hw.configure()
    hw.activate()
    return hw


def _run(hw: SimHardware, duty: dict[int, float], seconds: float) -> list:  # type: ignore[type-arg]
    d = np.zeros(8)
    for k, v in duty.items():
        d[k] = v
    out = []
    t = hw.t
    for _ in range(round(seconds / DT)):
        out.append(hw.read(t, DT))
        hw.write(t, DT, ValveCommand(d))
        t += DT
    return out


def test_valve_stuck_open_vents_the_couple_from_its_start_time() -> None:
    hw = _twin(patient="passive-80kg")
    hw.inject(ValveStuck(valve=1, mode="open", at=0.2))  # shoulder-flexion exhaust
    p0 = hw.truth().pressure[0]
    _run(hw, {}, 0.2)
    assert hw.truth().pressure[0] == pytest.approx(p0, rel=1e-6)  # not yet
    _run(hw, {}, 0.5)
    tr = hw.truth()
    assert tr.pressure[0] < 0.9 * p0  # ~1.6 L through one valve: exhausting takes seconds
    assert tr.air_out[0] > 0.0
    assert tr.spool[1] == 1.0
    assert tr.q[0] < D(-62.0)  # the arm sinks


def test_valve_stuck_closed_ignores_its_command() -> None:
    hw = _twin(patient="passive-80kg")
    hw.inject(ValveStuck(valve=4, mode="closed"))  # elbow-flexion supply
    p0 = hw.truth().pressure[2]
    _run(hw, {4: 1.0}, 0.5)
    tr = hw.truth()
    assert tr.coil[4] == 1.0 and tr.spool[4] == 0.0
    assert tr.pressure[2] <= p0 + 5e3  # only the motion of the others changes it
    assert tr.air_in[2] == 0.0


def test_sensor_dropout_reads_zero_volts() -> None:
    hw = _twin(patient="none")
    hw.inject(SensorDropout(joint=1, at=0.1))
    rs = _run(hw, {}, 0.2)
    lsb = hw.params.sensors.lsb
    before, after = rs[10], rs[-1]
    assert before.volts[1] > 1.0
    assert abs(after.volts[1]) <= 4 * lsb
    assert after.q[1] < D(-80.0)  # far outside the elbow's 0..160 deg: implausible
    assert after.volts[0] > 1.0  # the other joint is unaffected


def test_sensor_jump_steps_the_reading() -> None:
    hw = _twin(patient="none")
    hw.inject(SensorJump(joint=0, offset=D(5.0), at=0.1))
    rs = _run(hw, {}, 0.2)
    before = np.mean([r.q[0] for r in rs[10:40]])
    after = np.mean([r.q[0] for r in rs[60:100]])
    assert after - before == pytest.approx(D(5.0), abs=D(0.6))  # linearity slope, noise
    assert hw.truth().q[0] == pytest.approx(D(-60.0), abs=D(0.05))  # the arm did not move


def test_supply_loss_decays_the_supply_and_starves_the_muscles() -> None:
    hw = _twin(patient="passive-80kg", supply_sensor=True)
    hw.inject(SupplyLoss(at=0.1))
    ps0 = hw.truth().supply_pressure
    p0 = hw.truth().pressure[0]
    rs = _run(hw, {0: 1.0}, 2.1)
    tr = hw.truth()
    assert tr.supply_pressure < 0.05 * ps0  # 4 time constants of 0.5 s
    assert rs[-1].supply_pressure is not None and rs[-1].supply_pressure < 0.05 * ps0
    # the "supplied" couple empties back into the dead supply line through its open valve
    assert tr.pressure[0] < 0.8 * p0
    assert tr.supply_air < 0.0


def test_device_lost_raises_where_the_driver_would() -> None:
    hw = _twin(patient="none")
    hw.inject(DeviceLost(at=0.1))
    _run(hw, {0: 0.5}, 0.1)
    with pytest.raises(HardwareFault, match="lost"):
        hw.read(0.1, DT)
    with pytest.raises(HardwareFault, match="lost"):
        hw.write(0.1, DT, ValveCommand.closed())
    hw.deactivate()  # still safe
    hw.clear_faults()
    hw.read(0.1, DT)


@pytest.mark.parametrize(
    "make",
    [
        lambda: ValveStuck(valve=8, mode="open"),
        lambda: ValveStuck(valve=0, mode="ajar"),  # type: ignore[arg-type]
        lambda: SensorDropout(joint=2),
        lambda: SensorJump(joint=0, offset=math.nan),
        lambda: SupplyLoss(at=-1.0),
        lambda: DeviceLost(at=math.inf),
    ],
)
def test_fault_records_validate(make) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError):
        make()
