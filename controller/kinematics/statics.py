"""Kineto-static model of the arm (paper eq. 2-3): joint torques to hold a configuration.

Frame and angles as in docs/conventions.md: x forward, y up, theta1 absolute, theta2 relative;
torques are about +z (counter-clockwise seen from the patient's right = flexion), N m.

Model (links are uniform rods, joint and handle are point masses):

    tau = G(q) + J(q)^T F

    G1 = g [ (m1 L1/2 + mj2 L1) c1 + m2 (L1 c1 + L2/2 c12) + mh (L1 c1 + L2 c12)
             + ma_u d_u c1 + ma_f (L1 c1 + d_f c12) ]
    G2 = g [ m2 L2/2 c12 + mh L2 c12 + ma_f d_f c12 ]
    F  = force (cos theta_F, sin theta_F)

with c1 = cos theta1, c12 = cos(theta1 + theta2) and the optional patient segments (ma_u, d_u,
ma_f, d_f) from :mod:`controller.model.anthropometrics`.

Sign convention (one, used everywhere): ``tau`` is the torque the ACTUATORS must apply to the
links, positive = flexion; ``F`` is the force the HANDLE APPLIES ON THE PATIENT (the robot's
output force), in the sagittal frame, direction ``force_dir`` rad counter-clockwise from +x.
Static equilibrium of the robot is tau + J^T(-F) - G = 0 (the patient pushes back with -F,
gravity contributes -G), hence tau = G + J^T F. This is exactly the paper's eq. 2 (T1). The
paper's eq. 3 (T2) has the F sin(theta_F) term with the opposite sign, inconsistent with eq. 2
and with J^T F; we use J^T F for both joints. Reading the paper's ``theta2`` inside cos/sin of
eq. 2-3 as the forearm's absolute angle theta1 + theta2 (docs/conventions.md) reproduces the
paper's Table 1. Because the envelope sweeps force directions over the full circle, the sign of
one term does not change the envelope (the substitution theta_F -> -theta_F maps one onto the
other); see tests/controller/kinematics/test_kin_statics.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.kinematics.planar import jacobian_batch
from controller.model.anthropometrics import ArmSegments
from controller.model.params import RobotModel

__all__ = [
    "EnvelopePoint",
    "TorqueEnvelope",
    "actuator_torque_capacity",
    "gravity_torques",
    "joint_grid",
    "joint_torques",
    "muscle_requirements",
    "torque_envelope",
]

FloatArray = npt.NDArray[np.float64]
ArrayLike = float | npt.NDArray[np.float64]

_DEG = math.pi / 180.0


def joint_torques(
    q: FloatArray,
    model: RobotModel,
    force: ArrayLike = 0.0,
    force_dir: ArrayLike = 0.0,
    arm: ArmSegments | None = None,
) -> FloatArray:
    """Actuator torques (shoulder, elbow) holding configuration ``q`` against gravity while the
    handle applies ``force`` on the patient.

    Args:
        q: joint angles, shape (..., 2), rad.
        model: the robot (lengths m, masses kg, g m/s^2).
        force: magnitude, N (>= 0 expected; a negative value reverses the direction), scalar or
            broadcastable to q.shape[:-1].
        force_dir: direction of the force, rad counter-clockwise from +x, scalar or
            broadcastable to q.shape[:-1].
        arm: the patient's arm segments (rigidly attached to links 1 and 2), or None.

    Returns:
        shape (..., 2) N m: tau = G(q) + J(q)^T F (module docstring for the sign convention).
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (2,):
        raise ValueError(f"q must have shape (..., 2), got {q.shape}")
    tau = gravity_torques(q, model, arm)
    f = np.asarray(force, dtype=np.float64)
    if np.any(f != 0.0):
        d = np.asarray(force_dir, dtype=np.float64)
        fx = f * np.cos(d)
        fy = f * np.sin(d)
        jac = jacobian_batch(q, model.l1, model.l2)
        tau = tau + np.stack(
            (
                jac[..., 0, 0] * fx + jac[..., 1, 0] * fy,
                jac[..., 0, 1] * fx + jac[..., 1, 1] * fy,
            ),
            axis=-1,
        )
    return tau


def gravity_torques(q: FloatArray, model: RobotModel, arm: ArmSegments | None = None) -> FloatArray:
    """Actuator torques holding ``q`` (shape (..., 2), rad) against gravity only, shape (..., 2)
    N m: :func:`joint_torques` with force = 0."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (2,):
        raise ValueError(f"q must have shape (..., 2), got {q.shape}")
    l1, l2, g = model.l1, model.l2, model.g
    c1 = np.cos(q[..., 0])
    c12 = np.cos(q[..., 0] + q[..., 1])
    # First moments (kg m) about the elbow (of everything distal) and about the shoulder.
    distal = model.m2 * l2 / 2.0 + model.mh * l2
    distal_mass = model.m2 + model.mh
    prox = model.m1 * l1 / 2.0 + model.mj2 * l1
    if arm is not None:
        distal += arm.fore_mass * arm.fore_com
        distal_mass += arm.fore_mass
        prox += arm.upper_mass * arm.upper_com
    tau2 = g * distal * c12
    tau1 = g * (prox + distal_mass * l1) * c1 + tau2
    return np.stack((tau1, tau2), axis=-1)


def actuator_torque_capacity(model: RobotModel) -> FloatArray:
    """Design torque capacity per joint (shoulder, elbow), shape (2,), N m:
    muscles_per_couple * pulley_radius * rated max force of one muscle (one couple pulling)."""
    k = model.muscles_per_couple * model.pulley_radius
    return np.array([k * model.shoulder_muscle.max_force, k * model.elbow_muscle.max_force])


def joint_grid(lower: float, upper: float, step: float) -> FloatArray:
    """lower, lower + step, ... up to upper inclusive (upper appended if the step does not land
    on it), shape (n,), rad."""
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"step must be a positive finite angle in rad, got {step!r}")
    if not upper > lower:
        raise ValueError(f"upper ({upper!r}) must exceed lower ({lower!r})")
    n = math.floor((upper - lower) / step + 1e-9)
    vals = lower + np.arange(n + 1, dtype=np.float64) * step
    if vals[-1] < upper - 1e-12:
        vals = np.append(vals, upper)
    vals[-1] = min(vals[-1], upper)
    return vals


@dataclass(frozen=True, slots=True)
class EnvelopePoint:
    """Where an envelope extreme occurs: joint angles (rad) and force direction (rad)."""

    q1: float
    q2: float
    force_dir: float


@dataclass(frozen=True, slots=True)
class TorqueEnvelope:
    """Extremes of the holding torque over the joint rectangle and all force directions.

    Torques in N m, ``force`` in N, steps in rad. ``*_at`` say where each extreme occurs.
    """

    shoulder_max: float
    shoulder_min: float
    elbow_max: float
    elbow_min: float
    shoulder_max_at: EnvelopePoint
    shoulder_min_at: EnvelopePoint
    elbow_max_at: EnvelopePoint
    elbow_min_at: EnvelopePoint
    force: float
    joint_step: float
    dir_step: float

    @property
    def max_abs(self) -> FloatArray:
        """Largest |torque| per joint (shoulder, elbow), shape (2,), N m."""
        return np.array(
            [
                max(abs(self.shoulder_max), abs(self.shoulder_min)),
                max(abs(self.elbow_max), abs(self.elbow_min)),
            ]
        )


def torque_envelope(
    model: RobotModel,
    joint_step: float = _DEG,
    dir_step: float = _DEG,
    force: float | None = None,
    arm: ArmSegments | None = None,
) -> TorqueEnvelope:
    """Max/min actuator torque per joint over the joint grid (``joint_step`` rad, limits
    included) and force directions 0, dir_step, ... < 2 pi at magnitude ``force`` N (default:
    the robot's design force, 20 N for the paper's robot).

    Vectorised over the joint grid. Over directions it is exact without enumerating them:
    for each q and joint, tau(theta_F) = G + F (a cos theta_F + b sin theta_F) = G + F |(a, b)|
    cos(theta_F - phi) with phi = atan2(b, a), so the maximum over the direction grid is at the
    grid direction nearest phi and the minimum at the one nearest phi + pi.
    """
    f = model.design_force if force is None else float(force)
    if not (math.isfinite(f) and f >= 0.0):
        raise ValueError(f"force must be a finite magnitude >= 0 N, got {force!r}")
    if not (math.isfinite(dir_step) and dir_step > 0.0):
        raise ValueError(f"dir_step must be a positive finite angle in rad, got {dir_step!r}")
    g1 = joint_grid(model.shoulder.lower, model.shoulder.upper, joint_step)
    g2 = joint_grid(model.elbow.lower, model.elbow.upper, joint_step)
    q = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
    grav = gravity_torques(q, model, arm)  # (N, 2)
    jac = jacobian_batch(q, model.l1, model.l2)  # (N, 2, 2)
    n_dir = max(1, math.ceil(2.0 * math.pi / dir_step - 1e-9))

    def extreme(j: int, find_max: bool) -> tuple[float, EnvelopePoint]:
        a = jac[:, 0, j]  # tau_j = G_j + a Fx + b Fy
        b = jac[:, 1, j]
        phi = np.arctan2(b, a) + (0.0 if find_max else math.pi)
        th = np.mod(np.rint(phi / dir_step), n_dir) * dir_step
        tau = grav[:, j] + f * (a * np.cos(th) + b * np.sin(th))
        i = int(np.argmax(tau) if find_max else np.argmin(tau))
        return float(tau[i]), EnvelopePoint(float(q[i, 0]), float(q[i, 1]), float(th[i]))

    s_max, s_max_at = extreme(0, True)
    s_min, s_min_at = extreme(0, False)
    e_max, e_max_at = extreme(1, True)
    e_min, e_min_at = extreme(1, False)
    return TorqueEnvelope(
        shoulder_max=s_max,
        shoulder_min=s_min,
        elbow_max=e_max,
        elbow_min=e_min,
        shoulder_max_at=s_max_at,
        shoulder_min_at=s_min_at,
        elbow_max_at=e_max_at,
        elbow_min_at=e_min_at,
        force=f,
        joint_step=float(joint_step),
        dir_step=float(dir_step),
    )


def muscle_requirements(model: RobotModel, envelope: TorqueEnvelope) -> dict[str, dict[str, float]]:
    """Per-muscle force and stroke each joint needs (the paper's Table 2 sizing).

    Returns ``{"shoulder": {...}, "elbow": {...}}`` with
    ``required_force`` N per muscle = max |torque| / (muscles_per_couple * pulley_radius)
    (one couple pulls, its muscles share the load) and ``required_stroke`` m = joint range *
    pulley_radius (contraction from one joint limit to the other), plus the rated
    ``rated_force`` N and ``rated_contraction`` m of the configured muscle for comparison.
    """
    r = model.pulley_radius
    out: dict[str, dict[str, float]] = {}
    for i, (lim, muscle) in enumerate(
        ((model.shoulder, model.shoulder_muscle), (model.elbow, model.elbow_muscle))
    ):
        out[lim.name] = {
            "required_force": float(envelope.max_abs[i] / (model.muscles_per_couple * r)),
            "required_stroke": (lim.upper - lim.lower) * r,
            "rated_force": muscle.max_force,
            "rated_contraction": muscle.max_contraction,
        }
    return out
