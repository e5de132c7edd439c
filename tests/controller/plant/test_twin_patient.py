"""Patient presets and the human-torque kernel (plant-model.md section 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.hardware.interface import ValveCommand
from controller.hardware.sim import SimHardware
from controller.plant import PATIENT_PRESETS, patient_preset
from controller.plant import layout as lay
from controller.plant.human import human_torque, passive_torque
from controller.plant.pack import initial_state, pack
from controller.plant.params import TwinParams

D = math.radians


def test_every_preset_parses() -> None:
    for name in PATIENT_PRESETS:
        p = patient_preset(name)
        assert p.present == (name != "none")
    assert patient_preset("passive-60kg").body_mass == 60.0
    assert patient_preset("spastic-severe-95kg").body_mass == 95.0
    assert patient_preset("spastic-mild").body_mass == 80.0


@pytest.mark.parametrize(
    "bad", ["", "sleepy", "spastic-extreme", "none-80kg", "passive-10kg", "passive-80"]
)
def test_unknown_presets_are_refused(bad: str) -> None:
    with pytest.raises(ValueError, match="preset"):
        patient_preset(bad)


def _constant_motion(
    name: str, q: tuple[float, float], qd: tuple[float, float], seconds: float
) -> np.ndarray:
    """Patient torque (n, 2) while the arm is moved at constant qd around q (the angle is held
    at q: only the reflex dynamics evolve)."""
    pk = pack(TwinParams.nominal(), patient_preset(name))
    st, buf = initial_state(pk, np.array(q), np.array(qd), np.zeros(4))
    u = np.zeros(lay.U_SIZE)
    h = pk.p[lay.P_H]
    ka = 1.0 - math.exp(-h / pk.p[lay.P_TAUA])
    out = []
    col = int(st[lay.S_BIDX])
    for i in range(round(seconds / h)):
        col = (col + 1) % pk.nbuf
        out.append(
            human_torque(st, pk.p, buf, col, pk.nbuf, u, 0.0, i * h, ka, q[0], q[1], qd[0], qd[1])
        )
    return np.array(out)


def test_spasticity_is_velocity_dependent_and_delayed() -> None:
    q = (D(-90.0), D(60.0))
    slow = _constant_motion("spastic-moderate", q, (0.0, D(-20.0)), 0.4)
    fast = _constant_motion("spastic-moderate", q, (0.0, D(-150.0)), 0.4)
    passive = _constant_motion("passive-80kg", q, (0.0, D(-150.0)), 0.4)
    # elbow extended fast: the stretched elbow flexors resist with a flexing (+) torque
    assert fast[-1, 1] > slow[-1, 1] + 1.0
    assert fast[-1, 1] - passive[-1, 1] > 1.0
    # nothing before the reflex delay (40 ms)
    n_delay = round(0.04 / 1e-4)
    assert fast[n_delay - 5, 1] == pytest.approx(passive[n_delay - 5, 1] * 1.5, rel=0.05)
    # capped at the preset's torque_max (5 N m for moderate at the elbow)
    extra = (
        _constant_motion("spastic-severe", q, (0.0, D(-400.0)), 0.6)[-1, 1]
        - _constant_motion("spastic-severe", q, (0.0, 0.0), 0.6)[-1, 1]
    )
    assert extra <= 9.0 + 1.5 * 0.4 * D(400.0) + 1e-6  # reflex cap + scaled passive damping


def test_severity_orders_the_resistance() -> None:
    q = (D(-90.0), D(60.0))
    qd = (0.0, D(-150.0))
    r = [
        _constant_motion(f"spastic-{s}", q, qd, 0.4)[-1, 1] for s in ("mild", "moderate", "severe")
    ]
    assert r[0] < r[1] < r[2]


def test_shoulder_extensors_resist_arm_raising() -> None:
    q = (D(20.0), D(30.0))
    up = _constant_motion("spastic-moderate", q, (D(120.0), 0.0), 0.4)[-1, 0]
    rest = _constant_motion("spastic-moderate", q, (0.0, 0.0), 0.4)[-1, 0]
    assert up < rest - 2.0  # extending (-) torque while the arm is raised quickly


def test_passive_end_range_resists_beyond_anatomy() -> None:
    pk = pack(TwinParams.nominal(), patient_preset("passive-80kg"))
    p = pk.p
    mid = passive_torque(p, 1, D(70.0), 0.0)
    beyond = passive_torque(p, 1, D(158.0), 0.0)  # robot allows 160, the elbow ~145
    assert beyond > mid + 3.0
    assert passive_torque(p, 1, D(-10.0), 0.0) < -3.0


def test_tremor_frequency() -> None:
    hw = SimHardware(patient="tremor-80kg")
    hw.configure()
    hw.activate()
    tau = []
    t = 0.0
    for _ in range(1000):
        hw.write(t, 0.002, ValveCommand.closed())
        t += 0.002
        tau.append(hw.truth().tau_human[1])
    x = np.array(tau) - np.mean(tau)
    f = np.fft.rfftfreq(len(x), 0.002)
    peak = f[np.argmax(np.abs(np.fft.rfft(x)))]
    assert peak == pytest.approx(5.2, abs=0.6)


def test_voluntary_intent_pulls_towards_the_target() -> None:
    hw = SimHardware(patient="active-80kg", q0=(D(-60.0), D(60.0)))
    hw.configure()
    hw.activate()
    hw.set_intent((D(-60.0), D(100.0)), effort=1.0)
    hw.write(0.0, 0.002, ValveCommand.closed())
    strong = hw.truth().tau_human[1]
    hw.set_intent(lambda t: (D(-60.0), D(100.0)), effort=0.3)
    hw.write(0.002, 0.002, ValveCommand.closed())
    weak = hw.truth().tau_human[1]
    hw.set_intent(None)
    hw.write(0.004, 0.002, ValveCommand.closed())
    none = hw.truth().tau_human[1]
    assert strong > weak > none
    assert strong - none == pytest.approx(5.0, rel=0.05)  # K_h 10 N m/rad x 40 deg, capped 5


def test_intent_needs_an_active_patient() -> None:
    hw = SimHardware(patient="passive-80kg")
    with pytest.raises(ValueError, match="voluntary"):
        hw.set_intent((0.0, 1.0))
