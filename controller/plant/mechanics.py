"""Two-link sagittal-plane dynamics of robot + patient arm (plant-model.md section 4.3).

Angles in the robot's convention (docs/conventions.md): q0 = theta1, link 1 from the forward
horizontal, q1 = theta2, link 2 relative to link 1. These are exactly the "from the horizontal"
angles of plant-model's formulas (q2 relative, gravity on cos(q1 + q2)), so no mapping is
needed. Link a = robot link 1 (uniform rod m1) + elbow joint mass mj2 at L1 + the patient's
upper arm; link b = robot link 2 (uniform rod m2) + handle mass mh at L2 + the patient's
forearm and hand, each lumped into (mass, CoM distance from its proximal joint, inertia about
its CoM).

    M(q) qdd + C(q, qd) qd + G(q) = tau_act - tau_fric + tau_human + tau_stop + J^T F_ext
    M11 = I_a + I_b + m_a l_a^2 + m_b (L1^2 + l_b^2 + 2 L1 l_b cos q1),  M12 = I_b + m_b (l_b^2
    + L1 l_b cos q1),  M22 = I_b + m_b l_b^2,  h = m_b L1 l_b sin q1,
    C qd = [-h (2 qd0 qd1 + qd1^2), h qd0^2],
    G = [(m_a l_a + m_b L1) g cos q0 + m_b l_b g cos(q0 + q1), m_b l_b g cos(q0 + q1)]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.model.anthropometrics import ArmSegments, arm_segments
from controller.plant._jit import njit
from controller.plant.layout import (
    P_BJ,
    P_CSTOP,
    P_G,
    P_IA,
    P_IB,
    P_KSTOP,
    P_L1,
    P_L2,
    P_LCA,
    P_LCB,
    P_MA,
    P_MB,
    P_QHI,
    P_QLO,
    P_TC,
    P_WS,
)
from controller.plant.params import MechanicsParams

__all__ = [
    "LinkProperties",
    "dynamics",
    "external_torque",
    "joint_passive",
    "kinetic_energy",
    "link_properties",
    "potential_energy",
]

Arr = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LinkProperties:
    """Lumped links (SI): masses kg, CoM distances m from the proximal joint, inertias kg m^2
    about the own CoM."""

    m_a: float
    lc_a: float
    i_a: float
    m_b: float
    lc_b: float
    i_b: float


def _lump(parts: list[tuple[float, float, float]]) -> tuple[float, float, float]:
    """Combine (mass, CoM, own inertia) bodies on one line into one (parallel-axis theorem)."""
    m = sum(p[0] for p in parts)
    if m <= 0.0:
        return 0.0, 0.0, 0.0
    c = sum(p[0] * p[1] for p in parts) / m
    i = sum(p[2] + p[0] * (p[1] - c) ** 2 for p in parts)
    return m, c, i


def link_properties(mech: MechanicsParams, arm: ArmSegments | None) -> LinkProperties:
    """Robot links (uniform rods + point masses) plus the patient's arm segments, rigidly
    attached (no cuff compliance)."""
    a = [
        (mech.m1, mech.l1 / 2.0, mech.m1 * mech.l1**2 / 12.0),
        (mech.mj2, mech.l1, 0.0),
    ]
    b = [
        (mech.m2, mech.l2 / 2.0, mech.m2 * mech.l2**2 / 12.0),
        (mech.mh, mech.l2, 0.0),
    ]
    if arm is not None:
        a.append((arm.upper_mass, arm.upper_com, arm.upper_inertia))
        b.append((arm.fore_mass, arm.fore_com, arm.fore_inertia))
    ma, la, ia = _lump(a)
    mb, lb, ib = _lump(b)
    return LinkProperties(ma, la, ia, mb, lb, ib)


def patient_arm(
    body_mass: float, upper_arm_length: float, forearm_length: float, table: str
) -> ArmSegments | None:
    """The patient's arm segments, or None for no patient (body_mass 0)."""
    if body_mass <= 0.0:
        return None
    if table not in ("dempster_winter", "de_leva_male", "de_leva_female"):
        raise ValueError(f"unknown anthropometric table {table!r}")
    return arm_segments(body_mass, upper_arm_length, forearm_length, table)  # type: ignore[arg-type]


@njit
def dynamics(
    pr: Arr, q0: float, q1: float, qd0: float, qd1: float, tau0: float, tau1: float
) -> tuple[float, float]:
    """Joint accelerations (rad/s^2) under joint torques tau (N m, everything but gravity and
    Coriolis/centrifugal terms)."""
    l1: float = pr[P_L1]
    ma: float = pr[P_MA]
    lca: float = pr[P_LCA]
    mb: float = pr[P_MB]
    lcb: float = pr[P_LCB]
    ib: float = pr[P_IB]
    g: float = pr[P_G]
    c2 = math.cos(q1)
    hh = mb * l1 * lcb * math.sin(q1)
    m22 = ib + mb * lcb * lcb
    m12 = m22 + mb * l1 * lcb * c2
    m11 = pr[P_IA] + ma * lca * lca + m22 + mb * (l1 * l1 + 2.0 * l1 * lcb * c2)
    g12 = mb * lcb * g * math.cos(q0 + q1)
    r0 = tau0 + hh * (2.0 * qd0 * qd1 + qd1 * qd1) - (ma * lca + mb * l1) * g * math.cos(q0) - g12
    r1 = tau1 - hh * qd0 * qd0 - g12
    det = m11 * m22 - m12 * m12
    return (m22 * r0 - m12 * r1) / det, (m11 * r1 - m12 * r0) / det


@njit
def joint_passive(pr: Arr, i: int, q: float, qd: float) -> float:
    """Joint friction (viscous + smooth Coulomb) plus end stop (spring-damper that only pushes)
    torque on joint i, N m."""
    tau = -pr[P_BJ + i] * qd - pr[P_TC + i] * math.tanh(qd / pr[P_WS])
    hi: float = pr[P_QHI + i]
    lo: float = pr[P_QLO + i]
    if q > hi:
        tau += min(0.0, -pr[P_KSTOP] * (q - hi) - pr[P_CSTOP] * qd)
    elif q < lo:
        tau += max(0.0, -pr[P_KSTOP] * (q - lo) - pr[P_CSTOP] * qd)
    out: float = tau
    return out


@njit
def external_torque(pr: Arr, q0: float, q1: float, fx: float, fy: float) -> tuple[float, float]:
    """J(q)^T F for a force F = (fx, fy) (N, robot frame) applied at the handle."""
    l1: float = pr[P_L1]
    l2: float = pr[P_L2]
    s12 = math.sin(q0 + q1)
    c12 = math.cos(q0 + q1)
    t0 = (-l1 * math.sin(q0) - l2 * s12) * fx + (l1 * math.cos(q0) + l2 * c12) * fy
    t1 = -l2 * s12 * fx + l2 * c12 * fy
    return t0, t1


@njit
def kinetic_energy(pr: Arr, q1: float, qd0: float, qd1: float) -> float:
    """1/2 qd^T M(q) qd, J."""
    l1: float = pr[P_L1]
    mb: float = pr[P_MB]
    lcb: float = pr[P_LCB]
    c2 = math.cos(q1)
    m22 = pr[P_IB] + mb * lcb * lcb
    m12 = m22 + mb * l1 * lcb * c2
    m11 = pr[P_IA] + pr[P_MA] * pr[P_LCA] ** 2 + m22 + mb * (l1 * l1 + 2.0 * l1 * lcb * c2)
    out: float = 0.5 * (m11 * qd0 * qd0 + 2.0 * m12 * qd0 * qd1 + m22 * qd1 * qd1)
    return out


@njit
def potential_energy(pr: Arr, q0: float, q1: float) -> float:
    """Gravitational potential energy (J), zero with both links horizontal."""
    out: float = pr[P_G] * (
        (pr[P_MA] * pr[P_LCA] + pr[P_MB] * pr[P_L1]) * math.sin(q0)
        + pr[P_MB] * pr[P_LCB] * math.sin(q0 + q1)
    )
    return out
