"""Lobe geometry and the muscle force law against plant-model.md section 2.2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.plant import layout as lay
from controller.plant.equilibrium import couple_static_force
from controller.plant.geometry import (
    build_table,
    contraction_of_alpha,
    hermite_va,
    lobe_alpha,
    lobe_volume,
)
from controller.plant.muscle import couple_force, couple_volume, dahl_update
from controller.plant.pack import pack
from controller.plant.params import TwinParams
from controller.plant.patient import patient_preset

L0, R0 = 0.1, 0.015

# plant-model 2.2: (segments, x mm, A_g cm^2, V cm^3)
GEOMETRY = [
    (4, 10, 164, 574),
    (4, 30, 98, 821),
    (4, 55, 66, 1022),
    (4, 80, 45, 1159),
    (4, 110, 25.5, 1263),
    (3, 10, 145, 468),
    (3, 30, 83, 683),
    (3, 45, 61, 790),
    (3, 70, 35.5, 909),
    (3, 90, 20, 964),
]

# plant-model 2.2 static force table: couple index (0 shoulder, 2 elbow), x mm, F at
# 0.06 / 0.12 / 0.18 / 0.24 MPa gauge (one muscle)
FORCES = [
    (0, 10, (409, 832, 1255, 1678)),
    (0, 30, (178, 432, 685, 939)),
    (0, 55, (0, 169, 339, 508)),
    (0, 80, (0, 0, 102, 217)),
    (0, 110, (0, 0, 0, 0)),
    (2, 10, (356, 730, 1104, 1478)),
    (2, 30, (119, 333, 547, 760)),
    (2, 45, (0, 157, 314, 471)),
    (2, 70, (0, 0, 53, 145)),
    (2, 90, (0, 0, 0, 0)),
]


def _table(segments: int) -> tuple[np.ndarray, float, float, int]:
    t = build_table(L0, R0, segments, 0.002)
    return np.vstack([t.volume, t.area]), t.x0, t.dx, len(t.volume)


@pytest.mark.parametrize(("n", "x_mm", "area_cm2", "vol_cm3"), GEOMETRY)
def test_lobe_area_and_volume_match_plant_model_table(
    n: int, x_mm: float, area_cm2: float, vol_cm3: float
) -> None:
    tab, x0, dx, nn = _table(n)
    v, a = hermite_va(tab, 0, x0, dx, nn, x_mm * 1e-3)
    assert a * 1e4 == pytest.approx(area_cm2, rel=0.015)
    assert v * 1e6 == pytest.approx(vol_cm3, rel=0.005)


def test_rest_volume_and_contraction_at_90_mm_diameter() -> None:
    # plant-model: rest 283 / 212 cm^3; D = 90 mm at alpha ~ 1.43 -> 122 / 92 mm
    assert lobe_volume(np.array([1e-4]), L0, R0, 4)[0] * 1e6 == pytest.approx(282.7, rel=1e-3)
    assert lobe_volume(np.array([1e-4]), L0, R0, 3)[0] * 1e6 == pytest.approx(212.1, rel=1e-3)
    alpha = np.linspace(0.01, math.pi / 2, 20001)
    r_max = R0 + (L0 / (2 * alpha)) * (1 - np.cos(alpha))
    a90 = alpha[np.searchsorted(r_max, 0.045)]
    assert contraction_of_alpha(np.array([a90]), L0, 4)[0] == pytest.approx(0.122, abs=0.001)
    assert contraction_of_alpha(np.array([a90]), L0, 3)[0] == pytest.approx(0.092, abs=0.001)


def test_inverse_geometry_round_trips() -> None:
    x = np.linspace(0.001, 0.14, 50)
    assert contraction_of_alpha(lobe_alpha(x, L0, 4), L0, 4) == pytest.approx(x, abs=1e-9)


def test_interpolated_area_is_the_derivative_of_the_interpolated_volume() -> None:
    tab, x0, dx, nn = _table(4)
    xs = np.linspace(-0.003, 0.15, 30001)  # includes both linear extensions
    va = np.array([hermite_va(tab, 0, x0, dx, nn, float(x)) for x in xs])
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (va[1:, 1] + va[:-1, 1]) * np.diff(xs))])
    assert va[:, 0] - va[0, 0] == pytest.approx(integral, abs=2e-9)  # m^3, vs ~1e-3


@pytest.fixture(scope="module")
def packed():  # type: ignore[no-untyped-def]
    return pack(TwinParams.nominal(), patient_preset("none"))


@pytest.mark.parametrize(("c", "x_mm", "forces"), FORCES)
def test_static_force_table_of_plant_model(packed, c: int, x_mm: float, forces) -> None:  # type: ignore[no-untyped-def]
    n = packed.p[lay.P_NMC]
    for p_mpa, expect in zip((0.06, 0.12, 0.18, 0.24), forces, strict=True):
        f = couple_static_force(packed, c, x_mm * 1e-3, p_mpa * 1e6) / n
        assert f == pytest.approx(expect, rel=0.03, abs=3.0), (c, x_mm, p_mpa)


def test_force_falls_with_contraction_and_rises_with_pressure(packed) -> None:  # type: ignore[no-untyped-def]
    xs = np.linspace(0.003, 0.1, 60)
    f = np.array([couple_static_force(packed, 0, float(x), 0.2e6) for x in xs])
    assert np.all(np.diff(f) <= 1e-9)
    fp = [couple_static_force(packed, 0, 0.04, p) for p in (0.05e6, 0.1e6, 0.2e6)]
    assert fp[0] < fp[1] < fp[2]


def test_belt_cannot_push_and_fibres_resist_stretch(packed) -> None:  # type: ignore[no-untyped-def]
    p = packed.p
    _, a = couple_volume(p, packed.tab, 0, 0.05)
    # contracting fast with no pressure: viscous term would push, the belt goes slack
    assert couple_force(p, 0, 0.05, 0.5, 0.0, 0.0, a) == 0.0
    _, a0 = couple_volume(p, packed.tab, 0, -0.001)
    # 1 mm past rest length, no pressure: fibre stiffness k_f per muscle
    f = couple_force(p, 0, -0.001, 0.0, 0.0, 0.0, a0)
    assert f == pytest.approx(p[lay.P_NMC] * p[lay.P_KF] * 0.001, rel=1e-9)


def test_dahl_hysteresis_loop_width(packed) -> None:  # type: ignore[no-untyped-def]
    p = packed.p
    x, pg = 0.05, 0.15e6
    _, a = couple_volume(p, packed.tab, 0, x)
    z_up = z_dn = 0.0
    for _ in range(200):  # 20 mm of travel each way, >> presliding 0.5 mm
        z_up = dahl_update(z_up, 1e-4, p[lay.P_DELTA])
        z_dn = dahl_update(z_dn, -1e-4, p[lay.P_DELTA])
    f_up = couple_force(p, 0, x, 0.0, pg, z_up, a)
    f_dn = couple_force(p, 0, x, 0.0, pg, z_dn, a)
    width = p[lay.P_NMC] * 2 * p[lay.P_MUH] * p[lay.P_ETA] * a * pg
    assert f_dn - f_up == pytest.approx(width, rel=1e-3)
    # small reversal: pre-sliding, the state does not jump
    z = dahl_update(z_up, -1e-6, p[lay.P_DELTA])
    assert 0.9 < z < z_up
