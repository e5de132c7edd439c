"""Model-based feed-forward torque: kineto-static gravity (paper eq. 2-3) plus inertia.

The patient's arm comes from the PATIENT PROFILE (body mass and segment lengths entered by the
clinic) through the Dempster/Winter tables (:func:`controller.model.anthropometrics.arm_segments`),
never from the digital twin's parameters. Robot masses and lengths come from the robot file.

    tau_ff(q, qd, qdd) = G(q) + M(q) qdd + C(q, qd) qd                       (N m, (2,))

G from :func:`controller.kinematics.statics.gravity_torques` (actuator torque holding q), M and
C from the standard two-link formulas (plant-model.md section 4.3) with the robot links as
uniform rods, the elbow joint and the handle as point masses and the patient's segments attached
rigidly. Angles as in docs/conventions.md (theta1 absolute, theta2 relative), which is exactly the
form of those formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.kinematics.statics import gravity_torques
from controller.model.anthropometrics import ArmSegments, SegmentTable, arm_segments
from controller.model.params import RobotModel
from controller.model.patient import PatientProfile

__all__ = ["ArmDynamics", "Feedforward"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ArmDynamics:
    """Lumped two-link rigid-body parameters (SI) of robot + patient arm.

    ma, mb: link masses (kg) including the patient's segment; lca, lcb: CoM distance from the
    proximal joint (m); ia, ib: inertia about the own CoM (kg m^2); mj2 at the elbow; l1.
    The handle mass is lumped into link b.
    """

    l1: float
    ma: float
    lca: float
    ia: float
    mb: float
    lcb: float
    ib: float
    mj2: float

    @classmethod
    def build(cls, model: RobotModel, arm: ArmSegments | None) -> ArmDynamics:
        l1, l2 = model.l1, model.l2
        # Link a: robot rod m1 (CoM L1/2, I = m L^2/12) + patient upper arm.
        parts_a = [(model.m1, l1 / 2.0, model.m1 * l1 * l1 / 12.0)]
        parts_b = [(model.m2, l2 / 2.0, model.m2 * l2 * l2 / 12.0), (model.mh, l2, 0.0)]
        if arm is not None:
            parts_a.append((arm.upper_mass, arm.upper_com, arm.upper_inertia))
            parts_b.append((arm.fore_mass, arm.fore_com, arm.fore_inertia))
        ma, lca, ia = _combine(parts_a)
        mb, lcb, ib = _combine(parts_b)
        return cls(l1=l1, ma=ma, lca=lca, ia=ia, mb=mb, lcb=lcb, ib=ib, mj2=model.mj2)

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q), shape (2, 2), kg m^2."""
        c2 = math.cos(float(q[1]))
        m11 = (
            self.ia
            + self.ib
            + self.ma * self.lca**2
            + self.mb * (self.l1**2 + self.lcb**2 + 2.0 * self.l1 * self.lcb * c2)
            + self.mj2 * self.l1**2
        )
        m12 = self.ib + self.mb * (self.lcb**2 + self.l1 * self.lcb * c2)
        m22 = self.ib + self.mb * self.lcb**2
        return np.array([[m11, m12], [m12, m22]])

    def coriolis(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """C(q, qd) qd, shape (2,), N m."""
        h = self.mb * self.l1 * self.lcb * math.sin(float(q[1]))
        w1, w2 = float(qd[0]), float(qd[1])
        return np.array([-h * (2.0 * w1 * w2 + w2 * w2), h * w1 * w1])


def _combine(parts: list[tuple[float, float, float]]) -> tuple[float, float, float]:
    """Mass, CoM and inertia about the CoM of rigidly joined point/rod parts on one line."""
    m = sum(p[0] for p in parts)
    if m <= 0.0:
        return 0.0, 0.0, 0.0
    c = sum(p[0] * p[1] for p in parts) / m
    i = sum(p[2] + p[0] * (p[1] - c) ** 2 for p in parts)
    return m, c, i


class Feedforward:
    """tau_ff for the robot carrying the profiled patient's arm (or the robot alone)."""

    def __init__(
        self,
        model: RobotModel,
        profile: PatientProfile | None = None,
        table: SegmentTable = "dempster_winter",
        inertia: bool = True,
    ) -> None:
        self.model = model
        self.arm: ArmSegments | None = None
        if profile is not None:
            self.arm = arm_segments(
                profile.body_mass, profile.upper_arm_length, profile.forearm_length, table
            )
        self.dyn = ArmDynamics.build(model, self.arm)
        self.inertia = inertia
        # first moments (kg m) times g, as in statics.gravity_torques
        distal = model.m2 * model.l2 / 2.0 + model.mh * model.l2
        distal_mass = model.m2 + model.mh
        prox = model.m1 * model.l1 / 2.0 + model.mj2 * model.l1
        if self.arm is not None:
            distal += self.arm.fore_mass * self.arm.fore_com
            distal_mass += self.arm.fore_mass
            prox += self.arm.upper_mass * self.arm.upper_com
        self._g_distal = model.g * distal
        self._g_prox = model.g * (prox + distal_mass * model.l1)

    def gravity(self, q: FloatArray) -> FloatArray:
        """Holding torque (2,) N m at q (2,) rad (the kineto-static model of
        :func:`controller.kinematics.statics.gravity_torques`, scalar fast path for one pose;
        tests check that the two agree)."""
        qa = np.asarray(q, dtype=np.float64)
        if qa.shape != (2,):
            return gravity_torques(qa, self.model, self.arm)
        c1 = math.cos(float(qa[0]))
        c12 = math.cos(float(qa[0] + qa[1]))
        tau2 = self._g_distal * c12
        return np.array([self._g_prox * c1 + tau2, tau2])

    def torque(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """tau_ff (2,) N m at the reference state (rad, rad/s, rad/s^2)."""
        tau = self.gravity(q)
        if self.inertia:
            tau = tau + self.dyn.mass_matrix(q) @ qdd + self.dyn.coriolis(q, qd)
        return tau
