"""Workspace of the 2-link arm: joint-grid sampling, exact bounding box, boundary polygon,
membership test and distance from singularities.

Frame (docs/conventions.md): origin on the shoulder axis, x forward, y up, m; q = (theta1
absolute, theta2 relative), rad.

On this robot's joint rectangle [q1_min, q1_max] x [q2_min, q2_max] with 0 <= q2_min and
q2_max < pi and a shoulder span below 2 pi, FK is one-to-one: two configurations with the same
handle position are either the two elbow branches (q2, -q2), of which only q2 >= 0 is in the
rectangle (they coincide at q2 = 0), or differ by 2 pi in q1. So the FK image of the
rectangle's boundary is a simple closed curve, and it is the boundary of the workspace.
The only singular configurations in the rectangle are on its edge q2 = 0 (arm straight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.kinematics.planar import fk_batch, ik_batch
from controller.kinematics.statics import joint_grid
from controller.model.params import RobotModel

__all__ = [
    "WorkspaceBBox",
    "manipulability",
    "point_in_workspace",
    "sample_workspace",
    "singularity_distance",
    "workspace_bbox",
    "workspace_boundary",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


def singularity_distance(q: FloatArray) -> FloatArray:
    """Joint-space margin to the nearest singular configuration, shape q.shape[:-1], rad.

    The arm is singular where det J = l1 l2 sin(q2) = 0, i.e. q2 = k pi (arm straight or
    folded), whatever q1. The margin is the distance of q2 from the nearest multiple of pi:
    min(|q2|, |pi - q2|) for q2 in [0, pi]; in general min_k |q2 - k pi| in [0, pi/2].
    It relates to the normalised manipulability by sin(margin) = |sin q2| =
    |det J| / (l1 l2) (see :func:`manipulability`).

    Args:
        q: joint angles, shape (..., 2), rad.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (2,):
        raise ValueError(f"q must have shape (..., 2), got {q.shape}")
    r = np.mod(q[..., 1], math.pi)
    out: FloatArray = np.minimum(r, math.pi - r)
    return out


def manipulability(
    q: FloatArray, model: RobotModel | None = None, normalised: bool = True
) -> FloatArray:
    """Yoshikawa manipulability |det J(q)| = l1 l2 |sin q2| (m^2), shape q.shape[:-1].

    With ``normalised`` (default) it is divided by its maximum l1 l2 and is |sin q2| in [0, 1]
    (then ``model`` is not needed); otherwise ``model`` gives l1, l2.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (2,):
        raise ValueError(f"q must have shape (..., 2), got {q.shape}")
    s: FloatArray = np.abs(np.sin(q[..., 1]))
    if normalised:
        return s
    if model is None:
        raise ValueError("model is required when normalised=False")
    out: FloatArray = model.l1 * model.l2 * s
    return out


def sample_workspace(model: RobotModel, step: float) -> tuple[FloatArray, FloatArray]:
    """Handle positions on the joint grid (both limits included, ``step`` rad).

    Returns (q, p): q shape (N, 2) rad, q1-major (q1 varies slowest), p = FK(q) shape (N, 2) m.
    At 5 deg this robot gives 41 x 33 = 1353 points (tests/controller/kinematics explains the
    paper's 1435).
    """
    g1 = joint_grid(model.shoulder.lower, model.shoulder.upper, step)
    g2 = joint_grid(model.elbow.lower, model.elbow.upper, step)
    q = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
    return q, fk_batch(q, model.l1, model.l2)


@dataclass(frozen=True, slots=True)
class WorkspaceBBox:
    """Axis-aligned bounding box of the workspace, m (sagittal frame)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def to_dict(self) -> dict[str, float]:
        return {"x_min": self.x_min, "x_max": self.x_max, "y_min": self.y_min, "y_max": self.y_max}


def _arc_extremes(
    cx: float, cy: float, radius: float, a0: float, a1: float
) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the arc centre (cx, cy), radius, angles a0 <= a1 rad."""
    angles = [a0, a1]
    k0, k1 = math.ceil(a0 / (math.pi / 2)), math.floor(a1 / (math.pi / 2))
    angles += [k * math.pi / 2 for k in range(k0, k1 + 1)]
    xs = [cx + radius * math.cos(a) for a in angles]
    ys = [cy + radius * math.sin(a) for a in angles]
    return min(xs), max(xs), min(ys), max(ys)


def workspace_bbox(model: RobotModel) -> WorkspaceBBox:
    """Exact bounding box of the workspace (the FK image of the joint rectangle).

    Extremes of x and y lie on the boundary (inside the rectangle the map is a local
    diffeomorphism, and grad x = 0 or grad y = 0 would need sin(q2) = 0). Each boundary edge is
    a circular arc: q2 fixed -> centre the shoulder, radius |l1 + l2 e^{i q2}|; q1 fixed ->
    centre the elbow, radius l2. The extremes of an arc are at its ends or where it crosses an
    angle k pi/2.
    """
    l1, l2 = model.l1, model.l2
    lo1, hi1 = model.shoulder.lower, model.shoulder.upper
    boxes = []
    for q2 in (model.elbow.lower, model.elbow.upper):
        alpha = math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        rho = math.hypot(l1 + l2 * math.cos(q2), l2 * math.sin(q2))
        boxes.append(_arc_extremes(0.0, 0.0, rho, lo1 + alpha, hi1 + alpha))
    for q1 in (lo1, hi1):
        boxes.append(
            _arc_extremes(
                l1 * math.cos(q1),
                l1 * math.sin(q1),
                l2,
                q1 + model.elbow.lower,
                q1 + model.elbow.upper,
            )
        )
    return WorkspaceBBox(
        x_min=min(b[0] for b in boxes),
        x_max=max(b[1] for b in boxes),
        y_min=min(b[2] for b in boxes),
        y_max=max(b[3] for b in boxes),
    )


def _refine_ends(grid: FloatArray, levels: int = 4) -> FloatArray:
    """``grid`` (sorted, >= 2 values) plus vertices at 1/2, 1/4, ... 1/2^levels of the first
    and last grid intervals from each end."""
    k = 2.0 ** -np.arange(1, levels + 1)
    lo = grid[0] + (grid[1] - grid[0]) * k
    hi = grid[-1] - (grid[-1] - grid[-2]) * k
    return np.concatenate((grid[:1], lo[::-1], grid[1:-1], hi, grid[-1:]))


def workspace_boundary(model: RobotModel, step: float) -> FloatArray:
    """Boundary polygon of the workspace, shape (M, 2) m, explicitly closed (last = first).

    The FK image of the joint rectangle's boundary walked counter-clockwise in joint space
    (and so counter-clockwise in the plane, FK preserving orientation): q2 = q2_min with q1
    rising, q1 = q1_max with q2 rising, q2 = q2_max with q1 falling, q1 = q1_min with q2
    falling; vertices on the joint grid of ``step`` rad (corners always included). Chords
    replace the arcs between vertices, so near convex arcs the polygon cuts slightly inside the
    true workspace and near concave ones slightly outside it (by at most
    radius * (1 - cos(step/2))).

    Where an edge lies on a singularity (q2 = 0 here: the arm straight), the boundary has a
    cusp at the corner q1 = q1_min: the outer circle (radius l1 + l2) and the elbow circle
    (radius l2) are tangent there and the workspace is a thin horn between them. A chord of the
    outer arc one ``step`` long leaves that horn exactly at the first elbow-arc vertex, so for
    some steps it crossed the next elbow chord. The singular edge therefore gets extra vertices
    at 1/2, ..., 1/16 of its end intervals from both ends, which keeps the polygon simple
    (tests/controller/kinematics/test_kin_workspace.py sweeps steps of 1..30 deg).
    """
    g1 = joint_grid(model.shoulder.lower, model.shoulder.upper, step)
    g2 = joint_grid(model.elbow.lower, model.elbow.upper, step)
    lo1, hi1 = g1[0], g1[-1]
    lo2, hi2 = g2[0], g2[-1]
    bottom = _refine_ends(g1) if abs(math.sin(lo2)) < 1e-9 else g1
    top = _refine_ends(g1) if abs(math.sin(hi2)) < 1e-9 else g1
    q = np.concatenate(
        [
            np.stack((bottom, np.full_like(bottom, lo2)), axis=-1),
            np.stack((np.full_like(g2[1:], hi1), g2[1:]), axis=-1),
            np.stack((top[::-1][1:], np.full_like(top[1:], hi2)), axis=-1),
            np.stack((np.full_like(g2[1:], lo1), g2[::-1][1:]), axis=-1),
        ]
    )
    return fk_batch(q, model.l1, model.l2)


def point_in_workspace(p: FloatArray, model: RobotModel) -> BoolArray:
    """Whether each target (shape (..., 2), m) is reachable with the joints inside their limits,
    shape p.shape[:-1]. Exact (closed-form IK), vectorised; NaN targets are False."""
    p = np.asarray(p, dtype=np.float64)
    if p.shape[-1:] != (2,):
        raise ValueError(f"p must have shape (..., 2), got {p.shape}")
    flat = p.reshape(-1, 2)
    res = ik_batch(flat, model)
    ok: BoolArray = (res.ok & np.all(np.isfinite(flat), axis=-1)).reshape(p.shape[:-1])
    return ok
