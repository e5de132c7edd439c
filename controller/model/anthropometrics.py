"""Body-segment parameters of the patient's arm (upper arm, forearm + hand) from standard tables.

Sources (plant-model.md section 6.1): Dempster as adapted by Winter (Winter, *Biomechanics and
Motor Control of Human Movement*, table 4.1) and de Leva (1996), "Adjustments to
Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9):1223-1230, female and male.

All outputs are SI: masses in kg, centre-of-mass (CoM) distances in m measured from the proximal
joint along the segment (shoulder for the upper arm, elbow for the forearm + hand), and moments of
inertia in kg m^2 about the segment's own CoM, for rotation in the sagittal plane (about an axis
parallel to the robot's joint axes, docs/conventions.md). Attach them rigidly to robot links 1
and 2 (the human segment lengths are the caller's choice; plant-model.md sets them to the robot
links, L1 = 0.435 m, L2 = 0.385 m).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "DE_LEVA_HAND_TO_FOREARM",
    "ArmSegments",
    "SegmentTable",
    "arm_segments",
]

SegmentTable = Literal["dempster_winter", "de_leva_male", "de_leva_female"]


@dataclass(frozen=True, slots=True)
class ArmSegments:
    """The patient's arm as two rigid segments.

    upper_*: upper arm (shoulder joint centre to elbow joint centre);
    fore_*: forearm + hand as ONE rigid segment (the wrist is strapped to the handle).
    ``*_mass`` kg, ``*_com`` m from the proximal joint, ``*_inertia`` kg m^2 about the
    segment's own CoM (sagittal-plane rotation).
    """

    upper_mass: float
    upper_com: float
    upper_inertia: float
    fore_mass: float
    fore_com: float
    fore_inertia: float


@dataclass(frozen=True, slots=True)
class _Row:
    """One table row: mass fraction of body mass, CoM and radius of gyration about the CoM as
    fractions of the segment length."""

    mass: float
    com: float
    rg: float


# Dempster via Winter. "Forearm + hand" is tabulated directly (EJC-STYL length).
_DW_UPPER = _Row(0.028, 0.436, 0.322)
_DW_FORE_HAND = _Row(0.022, 0.682, 0.468)

# de Leva (1996): (upper arm SJC-EJC, forearm EJC-WJC, hand WJC-MET3), Rg "sagittal" column as
# given in plant-model.md section 6.1.
_DE_LEVA: dict[str, tuple[_Row, _Row, _Row]] = {
    "de_leva_female": (
        _Row(0.0255, 0.5754, 0.278),
        _Row(0.0138, 0.4559, 0.261),
        _Row(0.0056, 0.7474, 0.531),
    ),
    "de_leva_male": (
        _Row(0.0271, 0.5772, 0.285),
        _Row(0.0162, 0.4574, 0.276),
        _Row(0.0061, 0.7900, 0.628),
    ),
}

# Hand length (WJC-MET3) as a fraction of forearm length (EJC-WJC), from de Leva's (1996,
# table 1) mean segment lengths: male 86.2 / 268.9 mm, female 78.0 / 264.3 mm. NOT in
# plant-model.md: an assumption needed because the robot gives one forearm length only.
DE_LEVA_HAND_TO_FOREARM: dict[str, float] = {
    "de_leva_male": 86.2 / 268.9,
    "de_leva_female": 78.0 / 264.3,
}

_TABLES = ("dempster_winter", "de_leva_male", "de_leva_female")


def _check_length(name: str, value: float) -> None:
    if not isinstance(value, numbers.Real) or not math.isfinite(float(value)) or value <= 0.0:
        raise ValueError(f"{name} must be a positive finite length in m, got {value!r}")
    if value > 1.5:
        raise ValueError(f"{name} = {value!r} m is not a human arm segment (expected < 1.5 m)")


def arm_segments(
    body_mass: float,
    upper_arm_length: float,
    forearm_length: float,
    table: SegmentTable = "dempster_winter",
) -> ArmSegments:
    """Segment masses, CoM positions and inertias of the patient's arm.

    Args:
        body_mass: kg, 20..250.
        upper_arm_length: m, shoulder to elbow joint centre (> 0).
        forearm_length: m, elbow joint centre to the wrist (Dempster: to the ulnar styloid,
            de Leva: to the wrist joint centre) (> 0).
        table: ``"dempster_winter"`` (default), ``"de_leva_male"`` or ``"de_leva_female"``.

    For ``dempster_winter`` the "forearm + hand" row is used directly: mass 0.022 M, CoM at
    0.682 of ``forearm_length``, radius of gyration 0.468 of it.

    For de Leva, forearm and hand are tabulated separately and combined here: the hand's length
    is ``DE_LEVA_HAND_TO_FOREARM[table] * forearm_length`` and it starts at the wrist (distance
    ``forearm_length`` from the elbow). With masses m_f, m_h, CoMs c_f = k_f L_f and
    c_h = L_f + k_h L_h (from the elbow) and own inertias I_f = m_f (r_f L_f)^2,
    I_h = m_h (r_h L_h)^2, the combined segment has

        m = m_f + m_h,   c = (m_f c_f + m_h c_h) / m,
        I = I_f + m_f (c_f - c)^2 + I_h + m_h (c_h - c)^2     (parallel-axis theorem).

    Raises:
        ValueError naming the argument that is not positive/finite or out of range, or an
        unknown ``table``.
    """
    if (
        not isinstance(body_mass, numbers.Real)
        or not math.isfinite(float(body_mass))
        or not 20.0 <= body_mass <= 250.0
    ):
        raise ValueError(f"body_mass must be a finite mass in 20..250 kg, got {body_mass!r}")
    _check_length("upper_arm_length", upper_arm_length)
    _check_length("forearm_length", forearm_length)
    if table not in _TABLES:
        raise ValueError(f"table must be one of {', '.join(_TABLES)}, got {table!r}")

    if table == "dempster_winter":
        up, fh = _DW_UPPER, _DW_FORE_HAND
        m_fore = fh.mass * body_mass
        return ArmSegments(
            upper_mass=up.mass * body_mass,
            upper_com=up.com * upper_arm_length,
            upper_inertia=up.mass * body_mass * (up.rg * upper_arm_length) ** 2,
            fore_mass=m_fore,
            fore_com=fh.com * forearm_length,
            fore_inertia=m_fore * (fh.rg * forearm_length) ** 2,
        )

    up, fa, hd = _DE_LEVA[table]
    l_f = forearm_length
    l_h = DE_LEVA_HAND_TO_FOREARM[table] * forearm_length
    m_f, m_h = fa.mass * body_mass, hd.mass * body_mass
    c_f, c_h = fa.com * l_f, l_f + hd.com * l_h
    m = m_f + m_h
    c = (m_f * c_f + m_h * c_h) / m
    inertia = (
        m_f * (fa.rg * l_f) ** 2
        + m_f * (c_f - c) ** 2
        + m_h * (hd.rg * l_h) ** 2
        + m_h * (c_h - c) ** 2
    )
    return ArmSegments(
        upper_mass=up.mass * body_mass,
        upper_com=up.com * upper_arm_length,
        upper_inertia=up.mass * body_mass * (up.rg * upper_arm_length) ** 2,
        fore_mass=m,
        fore_com=c,
        fore_inertia=inertia,
    )
