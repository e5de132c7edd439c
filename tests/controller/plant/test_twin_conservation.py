"""Energy and mass bookkeeping of the whole plant (through SimHardware).

Closed valves, no friction, no damping: the mechanical energy plus the pneumatic potential
(polytropic gas in the couples + bladder elastic energy) is conserved. With friction it only
decreases. With valves working, the air mass in each couple changes exactly by the integrated
net mass flow (isothermal, so the mass is p V / (R T)).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from controller.hardware.interface import ValveCommand
from controller.hardware.sim import SimHardware
from controller.plant import layout as lay
from controller.plant.mechanics import kinetic_energy, potential_energy
from controller.plant.muscle import couple_volume, elastic_pressure
from controller.plant.params import TwinParams

Q_EQ = (math.radians(-30.0), math.radians(70.0))
Q_START = (math.radians(-27.0), math.radians(75.0))


def _lossless(p: TwinParams, hysteresis: bool = False, damping: bool = False) -> TwinParams:
    m = dc.replace(
        p.mech,
        joint_viscous=p.mech.joint_viscous if damping else (0.0, 0.0),
        joint_coulomb=(0.0, 0.0),
    )
    cs = tuple(
        dc.replace(
            c, hysteresis=c.hysteresis if hysteresis else 0.0, viscous=c.viscous if damping else 0.0
        )
        for c in p.couples
    )
    return dc.replace(p, mech=m, couples=cs)  # type: ignore[arg-type]


def _twin(params: TwinParams) -> SimHardware:
    hw = SimHardware(params=params, patient="none", q0=Q_EQ, base_pressure=0.12e6)
    hw.configure()
    eq = hw.truth().pressure
    hw.set_state(Q_START, pressure=eq)  # released 3-5 deg away from equilibrium
    hw.activate()
    return hw


_BLADDER: dict[int, tuple[np.ndarray, list[np.ndarray]]] = {}


def _bladder(hw: SimHardware, c: int, x: float) -> float:
    """n eta int_0^x p_el A_g dx (J) of couple c, from a fine cumulative table per twin."""
    pk = hw.packed
    pr = pk.p
    if id(hw) not in _BLADDER:
        xs = np.linspace(-0.005, 0.16, 40001)
        cums = []
        for k in range(4):
            f = np.array(
                [
                    elastic_pressure(pr, k, float(xx)) * couple_volume(pr, pk.tab, k, float(xx))[1]
                    for xx in xs
                ]
            )
            cum = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(xs))])
            cums.append(pr[lay.P_NMC] * pr[lay.P_ETA + k] * cum)
        _BLADDER[id(hw)] = (xs, cums)
    xs, cums = _BLADDER[id(hw)]
    return float(np.interp(x, xs, cums[c]))


def _energy(hw: SimHardware, with_dahl: bool = False) -> tuple[float, float]:
    """(total energy J, kinetic energy J)."""
    pk = hw.packed
    pr, st = pk.p, hw._st
    q0, q1, qd0, qd1 = st[lay.S_Q], st[lay.S_Q + 1], st[lay.S_QD], st[lay.S_QD + 1]
    ke = kinetic_energy(pr, q1, qd0, qd1)
    e = ke + potential_energy(pr, q0, q1)
    a, patm, n = pr[lay.P_AVOL], pr[lay.P_PATM], pr[lay.P_NMC]
    for c in range(4):
        qj = q0 if c < 2 else q1
        x = pr[lay.P_X0 + c] + pr[lay.P_XSIGN + c] * pr[lay.P_R] * qj
        vc, area = couple_volume(pr, pk.tab, c, x)
        p, eta = st[lay.S_P + c], pr[lay.P_ETA + c]
        e += eta * (p * vc / (a - 1.0) + patm * vc)  # closed chamber, p V^a = const
        e += _bladder(hw, c, x)
        if with_dahl:  # energy stored in the pre-sliding spring of the Dahl model
            fc = pr[lay.P_MUH + c] * eta * area * max(p - patm, 0.0)
            e += n * fc * pr[lay.P_DELTA + c] * st[lay.S_Z + c] ** 2 / 2.0
    return e, ke


def _run(hw: SimHardware, ticks: int, every: int, with_dahl: bool = False) -> np.ndarray:
    out = [_energy(hw, with_dahl)]
    t = 0.0
    for i in range(ticks):
        hw.write(t, 0.002, ValveCommand.closed())
        t += 0.002
        if i % every == every - 1:
            out.append(_energy(hw, with_dahl))
    return np.array(out)


def test_lossless_plant_conserves_energy() -> None:
    hw = _twin(_lossless(TwinParams.nominal()))
    e = _run(hw, 1000, 10)  # 2 s of free oscillation
    ke_max = e[:, 1].max()
    assert ke_max > 0.01  # it really oscillates
    dev = np.abs(e[:, 0] - e[0, 0])
    assert dev.max() < 0.01 * ke_max
    assert dev.max() < 1e-3  # J


def test_viscous_friction_only_dissipates() -> None:
    hw = _twin(_lossless(TwinParams.nominal(), damping=True))
    e = _run(hw, 1000, 10)[:, 0]
    assert np.all(np.diff(e) < 2e-4)  # within the integrator's bounded oscillation
    assert e[-1] < e[0] - 0.01


def test_hysteresis_and_all_friction_only_dissipate() -> None:
    hw = _twin(TwinParams.nominal())
    e = _run(hw, 1000, 5, with_dahl=True)[:, 0]
    assert np.all(np.diff(e) < 1e-3)
    assert e[-1] < e[0] - 0.05
    tr = hw.truth()
    assert tr.work_friction < 0.0  # joint friction took energy out


def test_air_mass_is_conserved_with_valves_working() -> None:
    p = TwinParams.nominal()
    p = dc.replace(p, gas=dc.replace(p.gas, alpha_in=1.0, alpha_out=1.0, alpha_volume=1.0))
    hw = SimHardware(params=p, patient="passive-80kg")
    hw.configure()
    hw.activate()
    pk = hw.packed
    pr = pk.p

    def mass() -> np.ndarray:
        st = hw._st
        out = []
        for c in range(4):
            qj = st[lay.S_Q] if c < 2 else st[lay.S_Q + 1]
            x = pr[lay.P_X0 + c] + pr[lay.P_XSIGN + c] * pr[lay.P_R] * qj
            v, _ = couple_volume(pr, pk.tab, c, x)
            out.append(st[lay.S_P + c] * v / (pr[lay.P_RGAS] * pr[lay.P_TS]))
        return np.array(out)

    m0 = mass()
    rng = np.random.default_rng(7)
    t = 0.0
    for i in range(1000):
        d = np.zeros(8)
        idx = [0, 3, 4, 7] if i % 200 < 100 else [1, 2, 5, 6]
        d[idx] = rng.uniform(0.0, 1.0, 4)
        hw.write(t, 0.002, ValveCommand(d))
        t += 0.002
    tr = hw.truth()
    net = tr.air_in - tr.air_out
    assert np.all(np.abs(net) > 1e-5)  # air really moved (kg)
    assert mass() - m0 == pytest.approx(net, rel=1e-9, abs=1e-12)
    assert tr.supply_air == pytest.approx(tr.air_in.sum(), rel=1e-9)  # no exhaust backflow here
