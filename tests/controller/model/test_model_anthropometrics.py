"""Patient arm segments against plant-model.md section 6.1 (Dempster/Winter, de Leva)."""

from __future__ import annotations

import math

import pytest

from controller.model.anthropometrics import DE_LEVA_HAND_TO_FOREARM, arm_segments

L1, L2, G = 0.435, 0.385, 9.81


@pytest.mark.parametrize(
    ("mass", "upper", "fore", "elbow_nm", "shoulder_nm", "i1"),
    [
        (60.0, 1.68, 1.32, 3.40, 12.2, 0.78),
        (80.0, 2.24, 1.76, 4.53, 16.2, 1.04),
        (100.0, 2.80, 2.20, 5.67, 20.3, 1.30),
    ],
)
def test_dempster_winter_reproduces_the_derived_loads_table(
    mass: float, upper: float, fore: float, elbow_nm: float, shoulder_nm: float, i1: float
) -> None:
    """plant-model.md 6.1 "Derived loads": segments set to the robot links, arm aligned
    horizontally; I1 is the added inertia about the shoulder with the arm straight."""
    a = arm_segments(mass, L1, L2)
    assert a.upper_mass == pytest.approx(upper, abs=0.005)
    assert a.fore_mass == pytest.approx(fore, abs=0.005)
    assert a.fore_com == pytest.approx(0.682 * L2)
    assert a.upper_com == pytest.approx(0.436 * L1)
    assert a.fore_mass * G * a.fore_com == pytest.approx(elbow_nm, abs=0.005)
    shoulder = G * (a.upper_mass * a.upper_com + a.fore_mass * (L1 + a.fore_com))
    assert shoulder == pytest.approx(shoulder_nm, abs=0.05)
    inertia = (
        a.upper_inertia
        + a.upper_mass * a.upper_com**2
        + a.fore_inertia
        + a.fore_mass * (L1 + a.fore_com) ** 2
    )
    assert inertia == pytest.approx(i1, abs=0.005)


def test_elbow_static_torque_80_kg_is_142_n_at_the_pulley() -> None:
    a = arm_segments(80.0, L1, L2)
    torque = a.fore_mass * G * a.fore_com
    assert torque == pytest.approx(4.53, abs=0.005)
    assert torque / 0.03183 == pytest.approx(142.0, abs=0.5)


def test_dempster_inertias_use_the_radius_of_gyration() -> None:
    a = arm_segments(70.0, 0.30, 0.25)
    assert a.upper_inertia == pytest.approx(0.028 * 70 * (0.322 * 0.30) ** 2)
    assert a.fore_inertia == pytest.approx(0.022 * 70 * (0.468 * 0.25) ** 2)


@pytest.mark.parametrize(
    ("table", "pu", "cu", "ru", "pf", "cf", "rf", "ph", "ch", "rh"),
    [
        ("de_leva_male", 2.71, 57.72, 28.5, 1.62, 45.74, 27.6, 0.61, 79.00, 62.8),
        ("de_leva_female", 2.55, 57.54, 27.8, 1.38, 45.59, 26.1, 0.56, 74.74, 53.1),
    ],
)
def test_de_leva_forearm_and_hand_are_combined_by_parallel_axis(
    table: str,
    pu: float,
    cu: float,
    ru: float,
    pf: float,
    cf: float,
    rf: float,
    ph: float,
    ch: float,
    rh: float,
) -> None:
    m, lu, lf = 75.0, 0.30, 0.27
    lh = DE_LEVA_HAND_TO_FOREARM[table] * lf
    a = arm_segments(m, lu, lf, table)  # type: ignore[arg-type]
    assert a.upper_mass == pytest.approx(pu / 100 * m)
    assert a.upper_com == pytest.approx(cu / 100 * lu)
    assert a.upper_inertia == pytest.approx(pu / 100 * m * (ru / 100 * lu) ** 2)
    mf, mh = pf / 100 * m, ph / 100 * m
    assert a.fore_mass == pytest.approx(mf + mh)
    # Independent check: inertia about the elbow = sum of (own + m d^2) about the elbow, then
    # shift to the combined CoM.
    cfd, chd = cf / 100 * lf, lf + ch / 100 * lh
    com = (mf * cfd + mh * chd) / (mf + mh)
    assert a.fore_com == pytest.approx(com)
    i_elbow = mf * ((rf / 100 * lf) ** 2 + cfd**2) + mh * ((rh / 100 * lh) ** 2 + chd**2)
    assert a.fore_inertia == pytest.approx(i_elbow - (mf + mh) * com**2)
    # The combined CoM is beyond the forearm's own CoM and short of the hand's.
    assert cfd < a.fore_com < chd


def test_de_leva_puts_the_upper_arm_com_further_out_than_dempster() -> None:
    dw = arm_segments(80.0, L1, L2)
    dl = arm_segments(80.0, L1, L2, "de_leva_male")
    assert dl.upper_com / L1 == pytest.approx(0.5772)
    assert dw.upper_com / L1 == pytest.approx(0.436)
    # Same order of magnitude for the distal segment (2.2 % vs 2.23 % of body mass).
    assert dl.fore_mass == pytest.approx(0.0223 * 80)
    assert abs(dl.fore_mass - dw.fore_mass) < 0.05


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"body_mass": 19.9}, "body_mass"),
        ({"body_mass": 251.0}, "body_mass"),
        ({"body_mass": math.nan}, "body_mass"),
        ({"body_mass": math.inf}, "body_mass"),
        ({"body_mass": "80"}, "body_mass"),
        ({"upper_arm_length": 0.0}, "upper_arm_length"),
        ({"upper_arm_length": -0.3}, "upper_arm_length"),
        ({"upper_arm_length": math.inf}, "upper_arm_length"),
        ({"upper_arm_length": 3.0}, "upper_arm_length"),
        ({"forearm_length": 0.0}, "forearm_length"),
        ({"forearm_length": math.nan}, "forearm_length"),
        ({"table": "winter"}, "table"),
    ],
)
def test_bad_inputs_name_the_argument(kwargs: dict[str, object], name: str) -> None:
    args: dict[str, object] = {"body_mass": 80.0, "upper_arm_length": L1, "forearm_length": L2}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        arm_segments(**args)  # type: ignore[arg-type]


def test_limits_of_body_mass_are_accepted() -> None:
    assert arm_segments(20.0, L1, L2).fore_mass == pytest.approx(0.44)
    assert arm_segments(250.0, L1, L2).fore_mass == pytest.approx(5.5)
