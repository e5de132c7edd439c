"""Geometry helpers of the 3D view: quaternions about z, line segments for viser (float32,
shape (N, 2, 3)), the patient's two-segment reach pose, angle labels. Frames and units as in
:mod:`backend.viz.scene` (the robot's sagittal frame, metres, radians)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.model import units

__all__ = [
    "ALONG_X",
    "EMPTY_SEGMENTS",
    "arc_segments",
    "deg_text",
    "polyline_segments",
    "reach_pose",
    "rot_z",
    "show",
]

FloatArray = npt.NDArray[np.float64]


def rot_z(angle: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation by ``angle`` rad about +z."""
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


# A cylinder's axis is its local +z: this rotation (+90 deg about y) lays it along +x.
ALONG_X = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)
EMPTY_SEGMENTS = np.zeros((1, 2, 3), dtype=np.float32)


def polyline_segments(points: FloatArray | Sequence[Sequence[float]], z: float = 0.0) -> Any:
    """Line segments (M-1, 2, 3) float32 joining consecutive planar points (M, 2) m at depth z;
    NaN points break the line. A single degenerate segment when fewer than 2 points."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 2:
        return EMPTY_SEGMENTS.copy()
    seg = np.empty((p.shape[0] - 1, 2, 3), dtype=np.float32)
    seg[:, 0, :2], seg[:, 1, :2] = p[:-1], p[1:]
    seg[:, :, 2] = z
    ok = np.all(np.isfinite(seg.reshape(seg.shape[0], -1)), axis=1)
    return seg[ok] if bool(ok.any()) else EMPTY_SEGMENTS.copy()


def arc_segments(
    radius: float, a0: float, a1: float, z: float = 0.0, step: float = math.radians(3.0)
) -> Any:
    """An arc of ``radius`` m from angle ``a0`` to ``a1`` rad (counter-clockwise from +x) about the
    local origin, plus a radial tick at each end: segments (N, 2, 3) float32 at depth z."""
    n = max(2, math.ceil(abs(a1 - a0) / step) + 1)
    a = np.linspace(a0, a1, n)
    arc = polyline_segments(np.column_stack((radius * np.cos(a), radius * np.sin(a))), z)
    ticks = np.zeros((2, 2, 3), dtype=np.float32)
    for k, ang in enumerate((a0, a1)):
        ticks[k, 0] = (0.55 * radius * math.cos(ang), 0.55 * radius * math.sin(ang), z)
        ticks[k, 1] = (1.15 * radius * math.cos(ang), 1.15 * radius * math.sin(ang), z)
    return np.concatenate((arc, ticks))


def show(node: Any, visible: bool) -> None:
    """Set ``visible`` only when it changes (each set is a message to every viewer)."""
    if bool(node.visible) != visible:
        node.visible = visible


def reach_pose(x: float, y: float, l1: float, l2: float) -> tuple[float, float]:
    """Joint angles (rad) of a two-segment arm (lengths l1, l2 m, shoulder at the origin)
    whose hand is at (x, y) m, elbow-flexion branch (q2 >= 0); out of reach, the arm points at
    the target, straight or folded. Drawing only (the controller's IK is
    :func:`controller.kinematics.ik`)."""
    r2 = x * x + y * y
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q2 = math.acos(min(1.0, max(-1.0, c2)))
    q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return q1, q2


def deg_text(angle: float) -> str:
    return f"{units.to_deg(angle):.0f}°".replace("-", "−")
