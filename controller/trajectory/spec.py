"""The exercise trajectory specification: validated, JSON-serialisable data (pydantic v2).

This schema is stored by the console server and sent to the robot controller, so it is kept
small and stable. Everything is SI: metres, radians, seconds, m/s, rad/s. Cartesian points are
``[x, y]`` in the sagittal-plane frame of docs/conventions.md (origin on the shoulder axis, x
forward, y up); joint points are ``[theta1, theta2]`` (shoulder absolute from the forward
horizontal, elbow relative to the upper arm).

A path is one primitive, chosen by ``kind``:

=================== =========================================================================
``joint_step``      smooth step from ``start`` to ``target`` (joint space), then ``hold`` s
``joint_min_jerk``  point-to-point minimum-jerk move in joint space
``joint_waypoints`` several joint-space waypoints: stop at each, or a spline through them
``line``            straight hand path from ``start`` to ``end``
``circle``          full circle(s) from ``start_angle``, ``cw`` or ``ccw``, ``turns`` times
``arc``             circular arc from ``start_angle`` to ``end_angle`` (positive sweep = ccw)
``polyline``        straight segments through ``points``, corners optionally blended by arcs
``spline``          smooth curve through therapist-drawn ``waypoints``
``adl``             activities-of-daily-living preset scaled to the patient's range of motion
=================== =========================================================================

:class:`TimingSpec` holds the speed, acceleration and jerk caps and the repetitions. The
planner (:func:`controller.trajectory.plan`) never exceeds the robot's or the patient's limits:
the caps here can only lower them. :class:`ExerciseSpec` bundles a path with its timing under a
``schema_version`` for storage and the wire.

Validation errors carry the pydantic ``loc`` of the offending field, for example
``('path', 'circle', 'radius')``.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationInfo,
    field_validator,
)

__all__ = [
    "ADL_PRESETS",
    "MAX_WAYPOINTS",
    "MIN_SEGMENT_LENGTH",
    "Adl",
    "AdlPreset",
    "Arc",
    "Circle",
    "ExerciseSpec",
    "JointMinJerk",
    "JointPoint",
    "JointStep",
    "JointWaypoints",
    "Line",
    "PathSpec",
    "Point",
    "Polyline",
    "Spline",
    "TimingSpec",
    "parse_path",
]

#: Most points a polyline, spline or joint waypoint list may have.
MAX_WAYPOINTS = 2000
#: Shortest distance between consecutive Cartesian points, m (0.1 mm): anything shorter is a
#: duplicated click, not a path.
MIN_SEGMENT_LENGTH = 1e-4
#: Smallest joint-space move, rad (about 0.01 deg).
MIN_JOINT_MOVE = 2e-4
#: Sharpest turn a spline may take at a waypoint, rad (170 deg); beyond it the curve would
#: (nearly) double back on itself.
MAX_SPLINE_TURN = math.radians(170.0)
_MAX_COORD = 5.0  # m: anything farther from the shoulder is not this robot
_TWO_PI = 2.0 * math.pi

#: A Cartesian coordinate, m.
Coord = Annotated[float, Field(ge=-_MAX_COORD, le=_MAX_COORD, allow_inf_nan=False)]
#: A joint angle, rad.
Angle = Annotated[float, Field(ge=-_TWO_PI, le=_TWO_PI, allow_inf_nan=False)]
#: A Cartesian point ``[x, y]`` in m.
Point = tuple[Coord, Coord]
#: A joint-space point ``[theta1, theta2]`` in rad.
JointPoint = tuple[Angle, Angle]
Seconds = Annotated[float, Field(ge=0.0, le=3600.0, allow_inf_nan=False)]

AdlPreset = Literal[
    "hand_to_mouth",
    "forward_reach",
    "reach_up",
    "shoulder_flexion_sweep",
    "elbow_flexion_sweep",
]
ADL_PRESETS: tuple[str, ...] = (
    "hand_to_mouth",
    "forward_reach",
    "reach_up",
    "shoulder_flexion_sweep",
    "elbow_flexion_sweep",
)


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _check_spacing(
    points: tuple[tuple[float, float], ...], min_gap: float, unit: str, scale: float
) -> None:
    for i in range(1, len(points)):
        d = _dist(points[i - 1], points[i])
        if d < min_gap:
            raise ValueError(
                f"point {i} is only {d * scale:.4g} {unit} from point {i - 1}"
                f" (consecutive points must be at least {min_gap * scale:g} {unit} apart)"
            )


def _check_turns(points: tuple[tuple[float, float], ...], closed: bool, max_turn: float) -> None:
    """Reject waypoints where the path doubles back (a smooth curve would have a cusp)."""
    pts = list(points) + ([points[0], points[1]] if closed else [])
    for i in range(1, len(pts) - 1):
        ax, ay = pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]
        bx, by = pts[i + 1][0] - pts[i][0], pts[i + 1][1] - pts[i][1]
        turn = abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by))
        if turn > max_turn:
            raise ValueError(
                f"the path turns back by {math.degrees(turn):.0f} deg at waypoint"
                f" {i % len(points)} (at most {math.degrees(max_turn):.0f} deg): a smooth curve"
                " cannot reverse; use a polyline, which stops at its corners"
            )


# ----------------------------------------------------------------------------- joint space


class JointStep(_Spec):
    """Step test (the paper's Fig. 10): a smooth, limit-respecting move from ``start`` to
    ``target`` (both rad), then ``hold`` seconds at the target."""

    kind: Literal["joint_step"] = "joint_step"
    start: JointPoint
    target: JointPoint
    hold: Seconds = 2.0

    @field_validator("target")
    @classmethod
    def _moves(cls, v: JointPoint, info: ValidationInfo) -> JointPoint:
        start = info.data.get("start")
        if start is not None and _dist(start, v) < MIN_JOINT_MOVE:
            raise ValueError("target equals start: the step does not move")
        return v


class JointMinJerk(_Spec):
    """Point-to-point minimum-jerk move in joint space (zero velocity and acceleration at both
    ends). ``duration`` (s) is a wish: it is lengthened when the limits need more time; None
    means as fast as the limits allow."""

    kind: Literal["joint_min_jerk"] = "joint_min_jerk"
    start: JointPoint
    target: JointPoint
    duration: Annotated[float, Field(gt=0.0, le=3600.0, allow_inf_nan=False)] | None = None

    @field_validator("target")
    @classmethod
    def _moves(cls, v: JointPoint, info: ValidationInfo) -> JointPoint:
        start = info.data.get("start")
        if start is not None and _dist(start, v) < MIN_JOINT_MOVE:
            raise ValueError("target equals start: the move has zero length")
        return v


class JointWaypoints(_Spec):
    """Joint-space waypoints (rad). ``interpolation``: ``stop`` moves straight in joint space
    and stops at every waypoint (``dwell`` s there); ``catmull_rom`` (centripetal, C1, no
    overshoot loops) or ``natural_cubic`` (C2, chord-length parameterised) pass through them
    without stopping."""

    kind: Literal["joint_waypoints"] = "joint_waypoints"
    waypoints: Annotated[tuple[JointPoint, ...], Field(min_length=2, max_length=MAX_WAYPOINTS)]
    interpolation: Literal["stop", "catmull_rom", "natural_cubic"] = "stop"
    dwell: Seconds = 0.0

    @field_validator("waypoints")
    @classmethod
    def _spaced(cls, v: tuple[JointPoint, ...]) -> tuple[JointPoint, ...]:
        _check_spacing(v, MIN_JOINT_MOVE, "rad", 1.0)
        return v

    @field_validator("interpolation")
    @classmethod
    def _smooth_ok(cls, v: str, info: ValidationInfo) -> str:
        pts = info.data.get("waypoints")
        if v != "stop" and pts is not None:
            _check_turns(pts, False, MAX_SPLINE_TURN)
        return v


# ----------------------------------------------------------------------------- Cartesian


class Line(_Spec):
    """Straight hand path from ``start`` to ``end`` (m)."""

    kind: Literal["line"] = "line"
    start: Point
    end: Point

    @field_validator("end")
    @classmethod
    def _long_enough(cls, v: Point, info: ValidationInfo) -> Point:
        start = info.data.get("start")
        if start is not None and _dist(start, v) < MIN_SEGMENT_LENGTH:
            raise ValueError("end equals start: the line has zero length")
        return v


Radius = Annotated[float, Field(ge=0.005, le=1.0, allow_inf_nan=False)]


class Circle(_Spec):
    """Full circle(s): ``centre`` (m), ``radius`` (m; the paper's test circle is 0.15 m, i.e.
    300 mm diameter), starting at ``start_angle`` (rad from +x, ccw positive), travelled
    ``direction`` for ``turns`` turns (fractional turns allowed)."""

    kind: Literal["circle"] = "circle"
    centre: Point
    radius: Radius
    start_angle: Angle = 0.0
    direction: Literal["ccw", "cw"] = "ccw"
    turns: Annotated[float, Field(gt=0.0, le=20.0, allow_inf_nan=False)] = 1.0


class Arc(_Spec):
    """Circular arc about ``centre`` (m) of ``radius`` (m) from ``start_angle`` to
    ``end_angle`` (rad from +x); the sweep ``end_angle - start_angle`` is positive for ccw,
    negative for cw, at most one turn."""

    kind: Literal["arc"] = "arc"
    centre: Point
    radius: Radius
    start_angle: Angle
    end_angle: Angle

    @field_validator("end_angle")
    @classmethod
    def _sweep(cls, v: float, info: ValidationInfo) -> float:
        a0 = info.data.get("start_angle")
        if a0 is not None:
            sweep = v - a0
            if abs(sweep) < 1e-4:
                raise ValueError("end_angle equals start_angle: the arc has zero length")
            if abs(sweep) > _TWO_PI + 1e-12:
                raise ValueError("the sweep end_angle - start_angle exceeds one turn (2 pi)")
        return v


class Polyline(_Spec):
    """Straight segments through ``points`` (m). Corners are blended by circular arcs of at
    most ``corner_radius`` m (shrunk where the segments are too short); the hand stops at
    corners that are not blended (``corner_radius`` 0). ``closed`` adds the segment back to the
    first point."""

    kind: Literal["polyline"] = "polyline"
    points: Annotated[tuple[Point, ...], Field(min_length=2, max_length=MAX_WAYPOINTS)]
    corner_radius: Annotated[float, Field(ge=0.0, le=0.5, allow_inf_nan=False)] = 0.0
    closed: bool = False

    @field_validator("points")
    @classmethod
    def _spaced(cls, v: tuple[Point, ...]) -> tuple[Point, ...]:
        _check_spacing(v, MIN_SEGMENT_LENGTH, "mm", 1e3)
        return v

    @field_validator("closed")
    @classmethod
    def _closable(cls, v: bool, info: ValidationInfo) -> bool:
        pts = info.data.get("points")
        if v and pts is not None:
            if len(pts) < 3:
                raise ValueError("a closed polyline needs at least 3 points")
            if _dist(pts[0], pts[-1]) < MIN_SEGMENT_LENGTH:
                raise ValueError("closed is set but the last point already repeats the first")
        return v


class Spline(_Spec):
    """Smooth curve through ``waypoints`` (m), e.g. drawn by the therapist.

    ``catmull_rom``: centripetal Catmull-Rom, C1, never forms cusps or loops between
    waypoints. ``natural_cubic``: natural (or periodic when ``closed``) cubic spline
    parameterised by chord length, C2 but may bulge more between distant waypoints."""

    kind: Literal["spline"] = "spline"
    waypoints: Annotated[tuple[Point, ...], Field(min_length=2, max_length=MAX_WAYPOINTS)]
    method: Literal["catmull_rom", "natural_cubic"] = "catmull_rom"
    closed: bool = False

    @field_validator("waypoints")
    @classmethod
    def _spaced(cls, v: tuple[Point, ...]) -> tuple[Point, ...]:
        _check_spacing(v, MIN_SEGMENT_LENGTH, "mm", 1e3)
        _check_turns(v, False, MAX_SPLINE_TURN)
        return v

    @field_validator("closed")
    @classmethod
    def _closable(cls, v: bool, info: ValidationInfo) -> bool:
        pts = info.data.get("waypoints")
        if v and pts is not None:
            if len(pts) < 3:
                raise ValueError("a closed spline needs at least 3 waypoints")
            if _dist(pts[0], pts[-1]) < MIN_SEGMENT_LENGTH:
                raise ValueError("closed is set but the last waypoint already repeats the first")
        if v and pts is not None:
            _check_turns(pts, True, MAX_SPLINE_TURN)
        return v


class Adl(_Spec):
    """Activities-of-daily-living preset, laid out inside the patient's range of motion.

    ``rom_fraction`` of each joint's ROM (centred in it) is used; see
    :mod:`controller.trajectory.adl` for the postures."""

    kind: Literal["adl"] = "adl"
    preset: AdlPreset
    rom_fraction: Annotated[float, Field(ge=0.1, le=1.0, allow_inf_nan=False)] = 0.8


PathSpec = Annotated[
    JointStep | JointMinJerk | JointWaypoints | Line | Circle | Arc | Polyline | Spline | Adl,
    Field(discriminator="kind"),
]

_PATH_ADAPTER: TypeAdapter[PathSpec] = TypeAdapter(PathSpec)


def parse_path(data: object) -> PathSpec:
    """Validate a path given as a dict (or any mapping) or a JSON string/bytes."""
    if isinstance(data, str | bytes):
        return _PATH_ADAPTER.validate_json(data)
    return _PATH_ADAPTER.validate_python(data)


# ----------------------------------------------------------------------------- timing


class TimingSpec(_Spec):
    """Speed, acceleration and jerk caps (SI) and the repetition scheme.

    The planner uses the smaller of each cap and the robot's / patient's limit. Jerk caps bound
    the jerk along the path (the time law); curvature changes of C1 paths add normal jerk.

    ``profile``: ``s_curve`` (jerk-limited, constant speed in the middle), ``min_jerk``
    (bell-shaped, human-like), or ``auto`` (min-jerk for ``joint_min_jerk`` and ``adl``,
    S-curve otherwise). ``joint_min_jerk`` is always minimum-jerk.

    Repetitions: ``rest`` s between them. Open paths (end away from the start) with
    ``return_to_start`` come back along the same path before the rest; without it they go
    back and forth (every other repetition runs backwards).

    Lower bounds (1 mm/s, 1e-3 rad/s and the like) keep degenerate caps such as 5e-324 out:
    they would make the time law divide by zero or last forever.
    """

    max_ee_speed: Annotated[float, Field(ge=1e-3, le=1.0, allow_inf_nan=False)] = 0.1
    max_ee_acceleration: Annotated[float, Field(ge=1e-3, le=10.0, allow_inf_nan=False)] = 0.25
    max_ee_jerk: Annotated[float, Field(ge=1e-3, le=100.0, allow_inf_nan=False)] = 1.0
    max_joint_speed: Annotated[float, Field(ge=1e-3, le=_TWO_PI, allow_inf_nan=False)] | None = None
    max_joint_acceleration: Annotated[float, Field(ge=1e-3, le=50.0, allow_inf_nan=False)] = 1.0
    max_joint_jerk: Annotated[float, Field(ge=1e-3, le=1000.0, allow_inf_nan=False)] = 5.0
    profile: Literal["auto", "s_curve", "min_jerk"] = "auto"
    repetitions: Annotated[int, Field(ge=1, le=1000)] = 1
    rest: Seconds = 0.0
    return_to_start: bool = True


class ExerciseSpec(_Spec):
    """A path and its timing, as stored by the console and sent to the controller."""

    schema_version: Literal[1] = 1
    name: Annotated[str, Field(max_length=200)] = ""
    path: PathSpec
    timing: TimingSpec = TimingSpec()
