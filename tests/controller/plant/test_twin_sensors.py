"""Sensor model (plant-model.md section 5): the measured angle is not the true angle, and its
error stays inside the potentiometer + DAQ specification."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from controller.hardware.interface import ValveCommand
from controller.hardware.sim import SimHardware
from controller.plant import layout as lay
from controller.plant.pack import initial_state, pack
from controller.plant.params import TwinParams
from controller.plant.patient import patient_preset
from controller.plant.sensors import delayed_q, pot_volts

D = math.radians


def _measured(params: TwinParams, j: int, theta: np.ndarray) -> np.ndarray:
    """Noise-free, unquantised measured angle of joint j at true angles theta."""
    p = pack(params, patient_preset("none")).p
    v = np.array([pot_volts(p, j, float(x)) for x in theta])
    return np.asarray(p[lay.P_QMID + j] + (v / p[lay.P_VREF] - 0.5) * p[lay.P_ARC])


@pytest.mark.parametrize("seed", [None, 1, 2, 3])
def test_error_stays_inside_the_specification(seed: int | None) -> None:
    params = TwinParams.nominal() if seed is None else TwinParams.sample(seed)
    se = params.sensors
    for j, lim in enumerate(params.robot.joints):
        theta = np.linspace(lim.lower, lim.upper, 801)
        err = _measured(params, j, theta) - theta
        # linearity <= 2 % of 340 deg = 6.8 deg; loading x/(1 + k x (1-x)) <= k/4 of FS; offset
        k = se.pot_resistance / se.input_resistance
        bound = se.linearity_spec * se.arc + k / 4 * se.arc + abs(se.mount_offset[j])
        assert np.max(np.abs(err)) <= bound + 1e-9
        assert np.max(np.abs(err)) > D(0.5)  # a real unit is never exact


def test_without_loading_the_error_is_the_linearity_curve() -> None:
    p = TwinParams.nominal()
    p = dc.replace(p, sensors=dc.replace(p.sensors, input_resistance=1e15))
    theta = np.linspace(D(-100.0), D(80.0), 200)
    err = _measured(p, 0, theta) - theta
    u = 0.5 + (theta - D(-10.0)) / p.sensors.arc
    assert err == pytest.approx(p.sensors.linearity[0].error(u) * p.sensors.arc, abs=1e-6)
    assert np.max(np.abs(err)) <= D(6.8)


def test_reading_is_quantised_noisy_and_not_the_truth() -> None:
    hw = SimHardware(patient="none")
    hw.configure()
    hw.activate()
    lsb = hw.params.sensors.lsb
    volts = []
    t = 0.0
    for _ in range(400):
        r = hw.read(t, 0.002)
        hw.write(t, 0.002, ValveCommand.closed())
        t += 0.002
        volts.append(r.volts.copy())
    v = np.array(volts)
    codes = (v + 10.0) / lsb
    assert codes == pytest.approx(np.round(codes), abs=1e-6)  # 12-bit codes
    sd = v[:, 1].std() / lsb
    assert 0.6 < sd < 1.6  # 1 LSB RMS white noise, then quantised
    assert not np.allclose(r.q, hw.truth().q, atol=D(0.3))


def test_transport_delay_interpolates_the_history() -> None:
    pk = pack(TwinParams.nominal(), patient_preset("none"))
    st, buf = initial_state(pk, np.array([0.0, 0.0]), np.zeros(2), np.zeros(4))
    n = pk.nbuf
    h = pk.p[lay.P_H]
    # a ramp q0(t) = t in the history, newest column at t = 0
    buf[lay.B_Q] = buf[lay.B_T]
    assert delayed_q(st, buf, n, -0.002)[0] == pytest.approx(-0.002)
    assert delayed_q(st, buf, n, -0.00215)[0] == pytest.approx(-0.00215)
    assert delayed_q(st, buf, n, 1.0)[0] == 0.0  # newest
    assert delayed_q(st, buf, n, -10.0)[0] == pytest.approx(-(n - 1) * h)  # held at the oldest


def test_pressure_transducers_when_fitted() -> None:
    hw = SimHardware(patient="passive-80kg", pressure_sensors=True, supply_sensor=True)
    hw.configure()
    hw.activate()
    assert hw.capabilities.has_pressure_sensors
    r = hw.read(0.0, 0.002)
    assert r.pressure is not None and r.supply_pressure is not None
    fs = hw.params.sensors.pressure_full_scale
    tr = hw.truth()
    assert r.pressure == pytest.approx(tr.pressure, abs=0.01 * fs + 5 * fs / 4096)
    assert r.supply_pressure == pytest.approx(tr.supply_pressure, abs=0.01 * fs + 5 * fs / 4096)
    plain = SimHardware(patient="none")
    plain.configure()
    assert plain.read(0.0, 0.002).pressure is None
    assert plain.read(0.0, 0.002).supply_pressure is None
