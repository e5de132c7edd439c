"""Path derivatives between Cartesian and joint space, on a fixed elbow branch.

For a path point with derivatives along the path parameter s, these give the other space's
point and derivatives: q' = J^-1 p' and q'' = J^-1 (p'' - h(q, q')) for Cartesian paths,
p' = J q' and p'' = J q'' + h(q, q') for joint paths, where h = dJ/ds q' is the velocity
product term of the 2-link arm. Time derivatives follow as qd = q' sd, qdd = q'' sd^2 + q' sdd.

Conventions of docs/conventions.md: q = (theta1 absolute, theta2 relative) rad, p = (x fwd, y up) m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.kinematics.planar import fk_batch, jacobian_batch
from controller.model.params import RobotModel

__all__ = ["PathPoints", "cartesian_path", "ik_on_branch", "joint_path", "shoulder_window"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# Below this |sin q2| the Jacobian is treated as singular: joint derivatives are set to zero.
_SINGULAR_SIN = 1e-9
_REACH_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class PathPoints:
    """Both spaces at N path points: q, dq/ds, d2q/ds2 (N, 2) rad; p, dp/ds, d2p/ds2 (N, 2) m;
    ``reachable`` (N,) bool (False: p is outside the annulus and q is the nearest straight-arm
    configuration, with zero derivatives)."""

    q: FloatArray
    q1: FloatArray
    q2: FloatArray
    p: FloatArray
    p1: FloatArray
    p2: FloatArray
    reachable: BoolArray


def shoulder_window(model: RobotModel) -> float:
    """Lower end of the 2 pi window shoulder angles are wrapped into: centred on the machine
    range, so that no path inside the machine range ever wraps."""
    return 0.5 * (model.shoulder.lower + model.shoulder.upper) - math.pi


def ik_on_branch(p: FloatArray, model: RobotModel, branch: int) -> tuple[FloatArray, BoolArray]:
    """Joint angles (N, 2) rad for targets p (N, 2) m on elbow branch ``branch`` (+1: q2 >= 0,
    -1: q2 <= 0), never switching branch; and the reachable mask (N,). Unreachable targets get
    the straight (or folded) arm pointing at them."""
    p = np.asarray(p, dtype=np.float64)
    l1, l2 = model.l1, model.l2
    x, y = p[:, 0], p[:, 1]
    r = np.hypot(x, y)
    reachable = (r <= l1 + l2 + _REACH_EPS) & (r >= abs(l1 - l2) - _REACH_EPS)
    c = np.clip((r * r - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1.0, 1.0)
    s = (1.0 if branch >= 0 else -1.0) * np.sqrt(np.maximum(0.0, 1.0 - c * c))
    q2 = np.arctan2(s, c)
    q1 = np.arctan2(y, x) - np.arctan2(l2 * s, l1 + l2 * c)
    lo = shoulder_window(model)
    q1 = np.mod(q1 - lo, 2.0 * math.pi) + lo
    return np.stack((q1, q2), axis=-1), reachable


def _h(q: FloatArray, q1: FloatArray, model: RobotModel) -> FloatArray:
    """dJ/ds q' (N, 2): the velocity-product term of d2p/ds2."""
    a = q[:, 0] + q[:, 1]
    w1 = q1[:, 0]
    w12 = q1[:, 0] + q1[:, 1]
    l1, l2 = model.l1, model.l2
    hx = -l1 * np.cos(q[:, 0]) * w1**2 - l2 * np.cos(a) * w12**2
    hy = -l1 * np.sin(q[:, 0]) * w1**2 - l2 * np.sin(a) * w12**2
    return np.stack((hx, hy), axis=-1)


def _solve(jac: FloatArray, b: FloatArray, ok: BoolArray) -> FloatArray:
    """J^-1 b for (N, 2, 2) J and (N, 2) b; zero where not ``ok``."""
    det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
    det = np.where(ok, det, 1.0)
    x0 = (jac[:, 1, 1] * b[:, 0] - jac[:, 0, 1] * b[:, 1]) / det
    x1 = (-jac[:, 1, 0] * b[:, 0] + jac[:, 0, 0] * b[:, 1]) / det
    return np.where(ok[:, None], np.stack((x0, x1), axis=-1), 0.0)


def cartesian_path(
    p: FloatArray, p1: FloatArray, p2: FloatArray, model: RobotModel, branch: int
) -> PathPoints:
    """Joint-space view of Cartesian path points p (N, 2) m with d/ds p1 and d2/ds2 p2."""
    q, reachable = ik_on_branch(p, model, branch)
    ok = reachable & (np.abs(np.sin(q[:, 1])) > _SINGULAR_SIN)
    jac = jacobian_batch(q, model.l1, model.l2)
    q1 = _solve(jac, p1, ok)
    q2 = _solve(jac, p2 - _h(q, q1, model), ok)
    return PathPoints(q, q1, q2, p, p1, p2, reachable)


def joint_path(q: FloatArray, q1: FloatArray, q2: FloatArray, model: RobotModel) -> PathPoints:
    """Cartesian view of joint-space path points q (N, 2) rad with d/ds q1 and d2/ds2 q2."""
    jac = jacobian_batch(q, model.l1, model.l2)
    p = fk_batch(q, model.l1, model.l2)
    p1 = np.einsum("nij,nj->ni", jac, q1)
    p2 = np.einsum("nij,nj->ni", jac, q2) + _h(q, q1, model)
    return PathPoints(q, q1, q2, p, p1, p2, np.ones(len(q), dtype=bool))
