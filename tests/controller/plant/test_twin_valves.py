"""ISO 6358 flow, fill/exhaust times of plant-model.md section 3.5, PWM and spool model."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from controller.plant import layout as lay
from controller.plant.faults import fault_array
from controller.plant.pack import initial_state, pack
from controller.plant.params import TwinParams
from controller.plant.patient import patient_preset
from controller.plant.valves import chamber_update, flow_phi, mass_flow, valve_advance

PATM = 0.1013e6
PS = PATM + 0.24e6
C04 = 0.4e-8  # 0.4 dm^3/(s bar)
RT = 287.0 * 293.0
KT = math.sqrt(293.15 / 293.0)


def test_flow_function_shape() -> None:
    b, blam, m = 0.4, 0.999, 0.5
    assert flow_phi(0.1, b, blam, m) == 1.0
    assert flow_phi(b, b, blam, m) == 1.0
    assert flow_phi(b + 1e-9, b, blam, m) == pytest.approx(1.0, abs=1e-6)
    # continuous at the laminar patch, zero at equal pressures
    assert flow_phi(blam - 1e-12, b, blam, m) == pytest.approx(flow_phi(blam + 1e-12, b, blam, m))
    assert flow_phi(1.0, b, blam, m) == 0.0
    r = np.linspace(0.0, 1.0, 2001)
    phi = np.array([flow_phi(float(x), b, blam, m) for x in r])
    assert np.all(np.diff(phi) <= 1e-12)


def test_mass_flow_is_signed_and_choked_value() -> None:
    q = mass_flow(C04, 0.4, 0.999, 0.5, PS, PATM, 1.185, KT)
    assert q == pytest.approx(C04 * 1.185 * PS * KT)  # choked: ratio 0.3 < b
    assert mass_flow(C04, 0.4, 0.999, 0.5, PATM, PS, 1.185, KT) == pytest.approx(-q)
    assert mass_flow(0.0, 0.4, 0.999, 0.5, PS, PATM, 1.185, KT) == 0.0


def _fill_exhaust(volume: float, n: float) -> tuple[float, float]:
    h = 1e-4
    p, t = PATM, 0.0
    while p - PATM < 0.95 * 0.24e6:
        m = mass_flow(C04, 0.4, 0.999, 0.5, PS, p, 1.185, KT)
        p = chamber_update(p, volume, volume, m, 0.0, n, n, n, RT, h)
        t += h
    t_fill, p, t = t, PS, 0.0
    while p - PATM > 0.05 * 0.24e6:
        m = mass_flow(C04, 0.4, 0.999, 0.5, p, PATM, 1.185, KT)
        p = chamber_update(p, volume, volume, 0.0, m, n, n, n, RT, h)
        t += h
    return t_fill, t


# plant-model 3.5: volume L -> (fill range, exhaust range) for n = 1.0 .. 1.4, C = 0.4
@pytest.mark.parametrize(
    ("volume_l", "fill", "exhaust"),
    [(0.2, (0.30, 0.42), (0.43, 0.61)), (1.0, (1.5, 2.1), (2.2, 3.0))],
)
def test_fill_and_exhaust_times_of_plant_model(volume_l: float, fill, exhaust) -> None:  # type: ignore[no-untyped-def]
    slow = _fill_exhaust(volume_l * 1e-3, 1.0)  # isothermal: slowest
    fast = _fill_exhaust(volume_l * 1e-3, 1.4)  # adiabatic: fastest
    assert fast[0] == pytest.approx(fill[0], rel=0.03)
    assert slow[0] == pytest.approx(fill[1], rel=0.03)
    assert fast[1] == pytest.approx(exhaust[0], rel=0.03)
    assert slow[1] == pytest.approx(exhaust[1], rel=0.03)
    assert slow[1] > slow[0]  # exhausting is slower than filling at 0.24 MPa


def test_closed_chamber_is_polytropic() -> None:
    p1 = chamber_update(2e5, 1e-3, 0.8e-3, 0.0, 0.0, 1.3, 1.1, 1.2, RT, 1e-4)
    assert p1 * (0.8e-3) ** 1.2 == pytest.approx(2e5 * (1e-3) ** 1.2, rel=1e-12)


@pytest.fixture()
def valve_state():  # type: ignore[no-untyped-def]
    packed = pack(TwinParams.nominal(), patient_preset("none"))
    st, _ = initial_state(packed, np.zeros(2), np.zeros(2), np.zeros(4))
    return packed.p, st


def _mean_opening(p, st, duty: float, periods: int = 5, k: int = 0) -> float:  # type: ignore[no-untyped-def]
    period = p[lay.P_TPWM]
    h = 1e-4
    n = round(periods * period / h)
    acc = 0.0
    for i in range(n):
        acc += valve_advance(st, p, k, duty, i * h, (i + 1) * h)
    return acc / (n * h)


def test_duty_dead_zone_gives_no_flow(valve_state) -> None:  # type: ignore[no-untyped-def]
    p, st = valve_state
    dead = p[lay.P_TON] / p[lay.P_TPWM]  # 1 ms at 50 Hz: 5 %
    assert dead == pytest.approx(0.05)
    assert _mean_opening(p, st.copy(), 0.9 * dead) == 0.0
    assert _mean_opening(p, st.copy(), 1.2 * dead) > 0.0


def test_opening_is_continuous_and_monotone_in_duty(valve_state) -> None:  # type: ignore[no-untyped-def]
    p, st = valve_state
    duties = np.linspace(0.0, 1.0, 81)
    means = np.array([_mean_opening(p, st.copy(), float(d)) for d in duties])
    assert np.all(np.diff(means) >= -1e-12)
    assert np.max(np.diff(means)) < 0.05  # no jumps (ballistic partial openings)
    # long pulses: with equal on/off dead times and symmetric strokes the flow-weighted
    # opening equals the duty; at 100 % the valve is simply open after the first stroke
    assert means[40] == pytest.approx(0.5, abs=0.01)
    assert _mean_opening(p, st.copy(), 1.0) == pytest.approx(1.0, abs=0.02)


def test_spool_obeys_dead_time_and_stroke(valve_state) -> None:  # type: ignore[no-untyped-def]
    p, st = valve_state
    h = 1e-5
    lifts = []
    for i in range(400):  # 4 ms of a 50 % pulse from t = 0
        valve_advance(st, p, 0, 0.5, i * h, (i + 1) * h)
        lifts.append(st[lay.S_SP])
    lifts_a = np.array(lifts)
    t = (np.arange(400) + 1) * h
    assert np.all(lifts_a[t <= p[lay.P_TON]] == 0.0)  # dead time
    t_full = t[np.argmax(lifts_a >= 1.0)]
    assert t_full == pytest.approx(p[lay.P_TON] + p[lay.P_TSTR], abs=2 * h)


def test_duty_is_latched_per_pwm_period(valve_state) -> None:  # type: ignore[no-untyped-def]
    p, st = valve_state
    h = 1e-4
    valve_advance(st, p, 0, 0.0, 0.0, h)  # period 0 latches 0 %
    acc = 0.0
    for i in range(1, 150):  # 15 ms later, inside the same 20 ms period, command 100 %
        acc += valve_advance(st, p, 0, 1.0, i * h, (i + 1) * h)
    assert acc == 0.0
    assert st[lay.S_DUTY] == 0.0
    for i in range(150, 260):  # the next period starts at 20 ms
        acc += valve_advance(st, p, 0, 1.0, i * h, (i + 1) * h)
    assert st[lay.S_DUTY] == 1.0
    assert acc > 0.0


def test_streamed_pwm_applies_a_new_duty_inside_the_period() -> None:
    from controller.plant.kernel import advance

    p = TwinParams.nominal()
    p = dc.replace(p, gas=dc.replace(p.gas, pwm_latched=False))
    packed = pack(p, patient_preset("none"))
    st, buf = initial_state(packed, np.zeros(2), np.zeros(2), np.zeros(4))
    flt = fault_array([])
    u = np.zeros(lay.U_SIZE)
    duty = np.zeros(8)
    assert advance(st, packed.p, packed.tab, buf, flt, u, duty, 0.004) == lay.OK
    duty[0] = 0.5  # at 4 ms, inside the period that started at 0 with duty 0
    advance(st, packed.p, packed.tab, buf, flt, u, duty, 0.006)
    assert st[lay.S_COIL] == 1.0  # on at once (streamed), until 10 ms
    advance(st, packed.p, packed.tab, buf, flt, u, duty, 0.011)
    assert st[lay.S_COIL] == 0.0
    duty[0] = 0.8  # at 11 ms: phase 0.55 < 0.8 -> on again inside the same period
    advance(st, packed.p, packed.tab, buf, flt, u, duty, 0.012)
    assert st[lay.S_COIL] == 1.0


def test_latched_pwm_is_the_default() -> None:
    assert TwinParams.nominal().gas.pwm_latched
