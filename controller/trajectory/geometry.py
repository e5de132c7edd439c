"""From a path spec to its geometry: the curves travelled rest-to-rest, in which space.

Most primitives are one curve. A polyline whose corners are not blended and joint waypoints
with ``interpolation = "stop"`` are several curves, the hand stopping between them (and
dwelling ``dwell`` s there for joint waypoints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope
from controller.trajectory.adl import adl_postures
from controller.trajectory.paths import (
    Curve,
    FloatArray,
    LineArcCurve,
    SplineCurve,
    blended_polyline,
)
from controller.trajectory.spec import (
    Adl,
    Arc,
    Circle,
    JointMinJerk,
    JointStep,
    JointWaypoints,
    Line,
    PathSpec,
    Polyline,
    Spline,
)

__all__ = ["Geometry", "Profile", "Space", "build_geometry"]

Space = Literal["cartesian", "joint"]
Profile = Literal["s_curve", "min_jerk"]


@dataclass(frozen=True)
class Geometry:
    """``curves`` in ``space`` (Cartesian: m; joint: rad), travelled one after the other, each
    from rest to rest, with ``dwell`` s between them and ``hold`` s after the last.
    ``profile`` is the time law ``auto`` resolves to; ``forced`` means it cannot be changed;
    ``min_duration`` is a requested duration (s) for a single-curve move."""

    space: Space
    curves: tuple[Curve, ...]
    dwell: float = 0.0
    hold: float = 0.0
    profile: Profile = "s_curve"
    forced: bool = False
    min_duration: float | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def start(self) -> FloatArray:
        return self.curves[0].start

    @property
    def end(self) -> FloatArray:
        return self.curves[-1].end

    @property
    def closed(self) -> bool:
        return bool(np.linalg.norm(self.end - self.start) < 1e-6)


def _joint_line(a: object, b: object) -> LineArcCurve:
    return LineArcCurve([("line", np.asarray(a, float), np.asarray(b, float))])


def build_geometry(
    spec: PathSpec, model: RobotModel, envelope: PatientEnvelope | None = None
) -> Geometry:
    """The curves of ``spec``. ``envelope`` lays out ADL presets (None: the machine range).

    Raises :class:`~controller.trajectory.errors.TrajectoryError` when the geometry cannot be
    built (an ADL preset that does not move inside the given range)."""
    if isinstance(spec, JointStep):
        return Geometry("joint", (_joint_line(spec.start, spec.target),), hold=spec.hold)
    if isinstance(spec, JointMinJerk):
        return Geometry(
            "joint",
            (_joint_line(spec.start, spec.target),),
            profile="min_jerk",
            forced=True,
            min_duration=spec.duration,
        )
    if isinstance(spec, JointWaypoints):
        pts = np.asarray(spec.waypoints, dtype=np.float64)
        if spec.interpolation == "stop":
            curves = tuple(_joint_line(pts[i], pts[i + 1]) for i in range(len(pts) - 1))
            return Geometry("joint", curves, dwell=spec.dwell)
        return Geometry("joint", (SplineCurve(pts, spec.interpolation),))
    if isinstance(spec, Adl):
        a, b = adl_postures(spec, envelope, model)
        return Geometry("joint", (_joint_line(a, b),), profile="min_jerk")
    if isinstance(spec, Line):
        return Geometry("cartesian", (_joint_line(spec.start, spec.end),))
    if isinstance(spec, Circle):
        sweep = 2.0 * math.pi * spec.turns * (1.0 if spec.direction == "ccw" else -1.0)
        arc = ("arc", np.asarray(spec.centre, float), spec.radius, spec.start_angle, sweep)
        return Geometry("cartesian", (LineArcCurve([arc]),))
    if isinstance(spec, Arc):
        sweep = spec.end_angle - spec.start_angle
        arc = ("arc", np.asarray(spec.centre, float), spec.radius, spec.start_angle, sweep)
        return Geometry("cartesian", (LineArcCurve([arc]),))
    if isinstance(spec, Polyline):
        pts = np.asarray(spec.points, dtype=np.float64)
        if spec.closed:
            pts = np.vstack((pts, pts[:1]))
        if spec.corner_radius > 0.0:
            return Geometry("cartesian", tuple(blended_polyline(pts, spec.corner_radius)))
        # Unblended: one curve per run of collinear segments (the hand stops at real corners).
        return Geometry("cartesian", tuple(blended_polyline(pts, 0.0)))
    if isinstance(spec, Spline):
        pts = np.asarray(spec.waypoints, dtype=np.float64)
        return Geometry("cartesian", (SplineCurve(pts, spec.method, spec.closed),))
    raise TypeError(f"not a path spec: {type(spec).__name__}")  # pragma: no cover
