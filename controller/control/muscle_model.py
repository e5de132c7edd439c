"""The controller's APPROXIMATE muscle model: joint torque <-> couple pressures.

This is deliberately not the digital twin's force law (controller.plant is never imported by
controller.control). It uses only published design data from the robot file (pulley radius,
muscles per couple, the muscle's maximum contraction, the maximum pressure and the shoulder
muscle's rated force) and the generic textbook shape of a pneumatic muscle's isobaric curves:
an effective area that falls with contraction, and a bladder-elasticity threshold pressure
below which the muscle pulls nothing, rising so that the free contraction at the maximum
pressure is the rated maximum contraction::

    F(p, x) = A(x) * max(0, p - p_el(x))                 (N; p gauge Pa; x contraction m)
    A(x)    = A0 * (1 - x / x_max) ** gamma               (m^2)
    p_el(x) = p_max * (x / x_max) ** k                    (Pa)

A0 is set so that the SHOULDER muscle gives its Table 2 force (508 N) at mid-stroke at the
maximum pressure; both muscles have the same 100 mm segments and rest diameter, so the elbow
muscle uses the same law on its own x_max (the elbow's 142 N in Table 2 is a sizing
requirement, not a capacity: plant-model.md section 1). gamma = 1 and k = 1.5 are generic
guesses. Errors of tens of percent against the plant are expected: feedback (integral action,
the pressure loop) absorbs them.

Belt kinematics (docs/conventions.md): the flexion muscle's contraction grows with the angle,
x_flex = r (q - q_min) * c, x_ext = r (q_max - q) * c, with c = x_max / (r (q_max - q_min)) so
that each muscle sweeps 0 .. x_max over the joint range.

Torque of a joint: tau = n r (F_flex - F_ext), N m, positive = flexion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.model.params import MuscleSpec, RobotModel

__all__ = ["ApproxMuscleModel", "JointMuscles"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class JointMuscles:
    """Approximate muscle pair of one joint (SI)."""

    r: float  # pulley radius, m
    n: int  # muscles per couple
    q_min: float  # rad
    q_max: float  # rad
    x_max: float  # maximum contraction, m
    a0: float  # effective area at zero contraction, m^2
    gamma: float
    p_max: float  # gauge Pa
    k_el: float = 1.5  # exponent of the elastic threshold pressure
    slack_fraction: float = 0.7  # pressure of an unloaded muscle, fraction of its threshold

    def contractions(self, q: float) -> tuple[float, float]:
        """(x_flex, x_ext) in m at joint angle q rad, clipped to [0, x_max]."""
        k = self.x_max / (self.q_max - self.q_min)
        xf = min(max((q - self.q_min) * k, 0.0), self.x_max)
        xe = min(max((self.q_max - q) * k, 0.0), self.x_max)
        return xf, xe

    def area(self, x: float) -> float:
        """Effective area dF/dp of one muscle at contraction x, m^2 (>= 0)."""
        s = 1.0 - x / self.x_max
        return self.a0 * s**self.gamma if s > 0.0 else 0.0

    def threshold(self, x: float) -> float:
        """Elastic threshold pressure p_el(x), gauge Pa."""
        r = min(max(x / self.x_max, 0.0), 1.0)
        return float(self.p_max * r**self.k_el)

    def thresholds(self, q: float) -> tuple[float, float]:
        """(p_el flex, p_el ext) at joint angle q, Pa."""
        xf, xe = self.contractions(q)
        return self.threshold(xf), self.threshold(xe)

    def areas(self, q: float) -> tuple[float, float]:
        """(A_flex, A_ext) of one couple at q, m^2 per muscle times muscles per couple * r,
        i.e. the torque per pascal of each couple, N m / Pa."""
        xf, xe = self.contractions(q)
        k = self.n * self.r
        return k * self.area(xf), k * self.area(xe)

    def torque(self, q: float, p_flex: float, p_ext: float) -> float:
        """Joint torque, N m (positive = flexion) from couple gauge pressures in Pa."""
        af, ae = self.areas(q)
        ef, ee = self.thresholds(q)
        return af * max(0.0, p_flex - ef) - ae * max(0.0, p_ext - ee)

    def pressures_for_torque(
        self, q: float, tau: float, stiffness: float, p_floor: float = 0.0
    ) -> tuple[float, float, float]:
        """Couple pressures (p_flex, p_ext), Pa, that give torque ``tau`` N m at q with a
        co-contraction level ``stiffness`` in [0, 1], and the torque actually achievable.

        Solved on the EFFECTIVE pressures p' = p - p_el(x) (what makes force): each muscle's
        common mode is b = p_floor + stiffness * (cap - p_floor) / 2 with cap = p_max - p_el(x)
        its remaining range, and the difference d follows from
        tau = A_f (b_f + d) - A_e (b_e - d). A muscle whose effective pressure would be
        negative is unloaded (p' = 0) and kept between its threshold and ``slack_fraction`` of
        it (continuously, ready to pull again); the other then carries the whole torque.
        Pressures are capped at p_max, where the torque saturates (the third return value is
        then smaller than tau).
        """
        # areas(q) and thresholds(q) inlined on one contractions(q), and min/max written as
        # conditionals (the builtins cost ~0.1 us a call): the same arithmetic and the same
        # results as the helpers, NaN included (max(a, b) = b if b > a else a, min likewise).
        x_max = self.x_max
        kx = x_max / (self.q_max - self.q_min)
        xf = (q - self.q_min) * kx
        xf = 0.0 if xf < 0.0 else xf
        xf = x_max if x_max < xf else xf
        xe = (self.q_max - q) * kx
        xe = 0.0 if xe < 0.0 else xe
        xe = x_max if x_max < xe else xe
        nr = self.n * self.r
        sf = 1.0 - xf / x_max
        se = 1.0 - xe / x_max
        af = nr * (self.a0 * sf**self.gamma if sf > 0.0 else 0.0)
        ae = nr * (self.a0 * se**self.gamma if se > 0.0 else 0.0)
        af = 1e-9 if af < 1e-9 else af
        ae = 1e-9 if ae < 1e-9 else ae
        p_max = self.p_max
        rf = xf / x_max
        rf = 0.0 if rf < 0.0 else rf
        rf = 1.0 if rf > 1.0 else rf
        re = xe / x_max
        re = 0.0 if re < 0.0 else re
        re = 1.0 if re > 1.0 else re
        ef = float(p_max * rf**self.k_el)
        ee = float(p_max * re**self.k_el)
        cap_f = p_max - ef
        cap_f = 0.0 if cap_f < 0.0 else cap_f
        cap_e = p_max - ee
        cap_e = 0.0 if cap_e < 0.0 else cap_e
        s = 0.0 if stiffness < 0.0 else stiffness
        s = 1.0 if s > 1.0 else s
        # common mode per muscle: the floor plus a fraction of ITS OWN remaining range, so that a
        # muscle near its free contraction is not asked for an effective pressure it cannot make
        rest_f = cap_f - p_floor
        rest_e = cap_e - p_floor
        bf = (cap_f if cap_f < p_floor else p_floor) + s * 0.5 * (0.0 if rest_f < 0.0 else rest_f)
        be = (cap_e if cap_e < p_floor else p_floor) + s * 0.5 * (0.0 if rest_e < 0.0 else rest_e)
        d = (tau - (af * bf - ae * be)) / (af + ae)
        pf, pe = bf + d, be - d
        raw_f, raw_e = pf, pe
        if pe < 0.0:
            pe = 0.0
            pf = tau / af
        elif pf < 0.0:
            pf = 0.0
            pe = -tau / ae
        if pf > cap_f:
            pf = cap_f
            pe = (af * pf - tau) / ae
            pe = 0.0 if pe < 0.0 else pe
            pe = cap_e if cap_e < pe else pe
        elif pe > cap_e:
            pe = cap_e
            pf = (tau + ae * pe) / af
            pf = 0.0 if pf < 0.0 else pf
            pf = cap_f if cap_f < pf else pf
        pf = 0.0 if pf < 0.0 else pf
        pf = cap_f if cap_f < pf else pf
        pe = 0.0 if pe < 0.0 else pe
        pe = cap_e if cap_e < pe else pe
        ach = af * pf - ae * pe
        # An unloaded muscle goes below its threshold continuously (by how far its effective
        # pressure would have been negative), down to slack_fraction of the threshold: no jump
        # in the target when a muscle changes between loaded and unloaded.
        if pf > 0.0:
            p_f = ef + pf
        else:
            p_f = ef + (0.0 if raw_f > 0.0 else raw_f)
            lo = self.slack_fraction * ef
            p_f = lo if lo > p_f else p_f
        if pe > 0.0:
            p_e = ee + pe
        else:
            p_e = ee + (0.0 if raw_e > 0.0 else raw_e)
            lo = self.slack_fraction * ee
            p_e = lo if lo > p_e else p_e
        return (p_max if p_max < p_f else p_f), (p_max if p_max < p_e else p_e), ach

    def stiffness_at(self, q: float, p_flex: float, p_ext: float) -> float:
        """Passive joint stiffness -d tau / d q at constant pressures, N m / rad (>= 0 when the
        muscles behave as springs), by central differences."""
        h = 1e-4
        return -(self.torque(q + h, p_flex, p_ext) - self.torque(q - h, p_flex, p_ext)) / (2 * h)


@dataclass(frozen=True, slots=True)
class ApproxMuscleModel:
    """Both joints' approximate muscle pairs (index 0 shoulder, 1 elbow)."""

    joints: tuple[JointMuscles, JointMuscles]

    @classmethod
    def from_robot(
        cls,
        model: RobotModel,
        gamma: float = 1.0,
        force_scale: float = 1.0,
        k_el: float = 1.5,
        slack_fraction: float = 0.7,
    ) -> ApproxMuscleModel:
        """Build from the robot file only (see the module docstring).

        ``force_scale`` multiplies A0 (for robustness studies; 1.0 = the published sizing).
        """
        if not (math.isfinite(gamma) and 0.5 <= gamma <= 4.0):
            raise ValueError(f"gamma must be in [0.5, 4], got {gamma!r}")
        if not (math.isfinite(force_scale) and force_scale > 0.0):
            raise ValueError(f"force_scale must be a positive number, got {force_scale!r}")
        sh = model.shoulder_muscle
        if not (math.isfinite(k_el) and 0.5 <= k_el <= 5.0):
            raise ValueError(f"k_el must be in [0.5, 5], got {k_el!r}")
        # Calibrate on the shoulder muscle: F(p_max, x_max / 2) = its rated force.
        a0 = force_scale * sh.max_force / (model.max_pressure * 0.5**gamma * (1 - 0.5**k_el))
        out = []
        for lim, m in ((model.shoulder, sh), (model.elbow, model.elbow_muscle)):
            out.append(
                JointMuscles(
                    r=model.pulley_radius,
                    n=model.muscles_per_couple,
                    q_min=lim.lower,
                    q_max=lim.upper,
                    x_max=m.max_contraction,
                    a0=a0 * _segment_scale(m, sh),
                    gamma=gamma,
                    p_max=model.max_pressure,
                    k_el=k_el,
                    slack_fraction=slack_fraction,
                )
            )
        return cls((out[0], out[1]))

    def pressures(
        self, q: FloatArray, tau: FloatArray, stiffness: float, p_floor: float = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """Couple pressures (4,) Pa in couple order (sh-flex, sh-ext, el-flex, el-ext) for the
        joint torques ``tau`` (2,) N m at ``q`` (2,) rad, and the achievable torques (2,)."""
        p = np.empty(4)
        ach = np.empty(2)
        for j in range(2):
            pf, pe, t = self.joints[j].pressures_for_torque(
                float(q[j]), float(tau[j]), stiffness, p_floor
            )
            p[2 * j], p[2 * j + 1], ach[j] = pf, pe, t
        return p, ach

    def torques(self, q: FloatArray, p: FloatArray) -> FloatArray:
        """Joint torques (2,) N m from couple pressures (4,) Pa at q (2,) rad."""
        return np.array(
            [
                self.joints[j].torque(float(q[j]), float(p[2 * j]), float(p[2 * j + 1]))
                for j in (0, 1)
            ]
        )


def _segment_scale(m: MuscleSpec, ref: MuscleSpec) -> float:
    """Ratio of the cross-sections (rest diameter squared) of muscle m and the reference one.

    Same rest diameter -> 1; the per-segment contraction law is the same when the segments are."""
    return (m.rest_diameter / ref.rest_diameter) ** 2
