"""Mechanics numbers of plant-model.md 4.3, and docs/twin.md stays complete."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from controller.hardware.sim import SimHardware
from controller.plant import layout as lay
from controller.plant.equilibrium import gravity_torque
from controller.plant.mechanics import dynamics, link_properties
from controller.plant.pack import pack
from controller.plant.params import TwinParams
from controller.plant.params_file import DEFAULT_TWIN_FILE
from controller.plant.patient import patient_preset

DOC = Path(__file__).resolve().parents[3] / "docs" / "twin.md"


def test_robot_only_inertia_and_static_torques_of_plant_model() -> None:
    lk = link_properties(TwinParams.nominal().mech, None)
    l1 = 0.435
    i1 = lk.i_a + lk.m_a * lk.lc_a**2 + lk.i_b + lk.m_b * (l1 + lk.lc_b) ** 2  # links aligned
    assert i1 == pytest.approx(0.755, abs=0.002)
    assert lk.i_b + lk.m_b * lk.lc_b**2 == pytest.approx(0.037, abs=0.001)
    pk = pack(TwinParams.nominal(), patient_preset("none"))
    g = gravity_torque(pk, np.zeros(2))
    assert g == pytest.approx([16.4, 1.23], abs=0.05)


def test_patient_adds_plant_model_loads_with_its_own_table() -> None:
    none = pack(TwinParams.nominal(), patient_preset("none"))
    pat = pack(TwinParams.nominal(), patient_preset("passive-80kg"))
    extra = gravity_torque(pat, np.zeros(2)) - gravity_torque(none, np.zeros(2))
    # PM 4.3 (Dempster/Winter): +16.2 N m shoulder, +4.53 N m elbow; de Leva differs a little
    assert extra[0] == pytest.approx(16.2, rel=0.15)
    assert extra[1] == pytest.approx(4.53, rel=0.15)
    assert extra[1] != pytest.approx(4.53, rel=0.005)  # but it is not the controllers' table


def test_gravity_and_dynamics_agree_at_rest() -> None:
    pk = pack(TwinParams.nominal(), patient_preset("passive-80kg"))
    q = np.array([math.radians(-30.0), math.radians(50.0)])
    g = gravity_torque(pk, q)
    a = dynamics(pk.p, q[0], q[1], 0.0, 0.0, g[0], g[1])
    assert a == pytest.approx((0.0, 0.0), abs=1e-9)
    a_free = dynamics(pk.p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert a_free[0] < 0.0  # the arm falls


def test_contraction_offsets_follow_the_belt_preload() -> None:
    hw = SimHardware(patient="none", q0=(0.0, 0.0))
    hw.configure()
    p = hw.packed.p
    rb = hw.params.robot
    r = p[lay.P_R]
    x_lim = hw.params.couples[0].contraction_at_limit
    # flexion muscle at its lower limit and extension muscle at the upper limit: x_lim
    assert p[lay.P_X0 + 0] + r * rb.shoulder.lower == pytest.approx(x_lim)
    assert p[lay.P_X0 + 1] - r * rb.shoulder.upper == pytest.approx(x_lim)
    assert p[lay.P_X0 + 2] + r * rb.elbow.lower == pytest.approx(x_lim)


def test_docs_describe_every_parameter_and_keep_the_calibration_heading() -> None:
    text = DOC.read_text(encoding="utf-8")
    raw = tomllib.loads(DEFAULT_TWIN_FILE.read_text(encoding="utf-8"))
    for section, entries in raw.items():
        if isinstance(entries, dict):
            for key in entries:
                assert f"`{key}`" in text, f"docs/twin.md does not describe {section}.{key}"
    assert "## Calibration against the paper" in text
