"""Feasibility of a planned trajectory against the robot and the patient, sample by sample.

:func:`check_feasibility` samples the trajectory at ``rate_hz`` and reports EVERY problem, one
:class:`Violation` per *region*: a run of consecutive violating samples of one kind (and joint,
and bound) becomes one entry with its first sample, its worst value and its length, so a
circle that leaves the range of motion twice gives two entries, not thousands. Messages are
plain English for a therapist (degrees, millimetres); the numeric fields are SI.

Kinds:

``unreachable``    the hand path leaves the annulus the two links can reach
``machine_limit``  a joint beyond the robot's range
``rom_limit``      a joint beyond the patient's range of motion
``branch_flip``    the path needs the elbow bent the other way (the robot never flips)
``speed``          hand or joint speed above its limit
``acceleration``   hand or joint acceleration above its limit
``torque``         holding the robot and the patient's arm (Dempster/Winter segments) there
                   needs more static torque than the muscles can give
``singularity``    the elbow within ``singularity_margin`` of straight (or fully folded)
``geometry``       the path could not be built at all (only when a spec is given)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict

from controller.kinematics.statics import actuator_torque_capacity, gravity_torques
from controller.kinematics.workspace import singularity_distance
from controller.model import units
from controller.model.anthropometrics import ArmSegments, arm_segments
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.trajectory.errors import TrajectoryError
from controller.trajectory.mapping import ik_on_branch
from controller.trajectory.spec import ExerciseSpec, PathSpec, TimingSpec
from controller.trajectory.timing import JointSamples, PlannedTrajectory, effective_limits, plan

__all__ = ["FeasibilityReport", "Violation", "ViolationKind", "check_feasibility"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

ViolationKind = Literal[
    "unreachable",
    "machine_limit",
    "rom_limit",
    "branch_flip",
    "speed",
    "acceleration",
    "torque",
    "singularity",
    "geometry",
]
Joint = Literal["shoulder", "elbow"]
JOINTS: tuple[Joint, Joint] = ("shoulder", "elbow")

_ANGLE_EPS = 1e-9  # rad
_REACH_EPS = 1e-9  # m


class Violation(BaseModel):
    """One region of consecutive violating samples.

    ``sample_index`` / ``time`` (s): the region's first sample; ``end_index`` / ``end_time``:
    its last; ``count``: samples in it; ``worst_index``: where ``value`` (the worst value, SI
    ``unit``) was seen; ``limit``: the bound it crossed (both None for ``geometry``);
    ``joint``: the joint concerned, or None for hand (end-effector) quantities.
    """

    model_config = ConfigDict(frozen=True)

    kind: ViolationKind
    message: str
    sample_index: int
    time: float
    value: float | None
    limit: float | None
    joint: Joint | None = None
    count: int = 1
    end_index: int = 0
    end_time: float = 0.0
    worst_index: int = 0
    unit: str = ""


class FeasibilityReport(BaseModel):
    """``feasible`` is True when there is no violation; ``samples_checked`` samples at
    ``rate_hz`` over ``duration`` s were checked."""

    model_config = ConfigDict(frozen=True)

    feasible: bool
    violations: list[Violation]
    samples_checked: int
    rate_hz: float
    duration: float

    def of_kind(self, kind: str, joint: str | None = None) -> list[Violation]:
        """Violations of one kind (and joint, when given)."""
        return [
            v for v in self.violations if v.kind == kind and (joint is None or v.joint == joint)
        ]

    def flagged(self, kind: str, joint: str | None = None) -> set[int]:
        """Indices of every sample inside a region of this kind (and joint)."""
        out: set[int] = set()
        for v in self.of_kind(kind, joint):
            out.update(range(v.sample_index, v.end_index + 1))
        return out


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """(first, last) inclusive index pairs of the runs of True in ``mask``."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


class _Collector:
    def __init__(self, x: JointSamples, rate_hz: float) -> None:
        self.x, self.dt, self.out = x, 1.0 / rate_hz, list[Violation]()

    def add(
        self,
        kind: ViolationKind,
        mask: BoolArray,
        excess: FloatArray,
        values: FloatArray,
        limit: float,
        unit: str,
        joint: Joint | None,
        message: Callable[[float, float, float, float], str],
    ) -> None:
        """One violation per run of ``mask``; ``excess`` ranks samples (larger = worse),
        ``message(value, limit, t0, span)`` words it."""
        t = self.x.t
        for a, b in _runs(mask):
            w = a + int(np.argmax(excess[a : b + 1]))
            val = float(values[w])
            span = float(t[b] - t[a]) + self.dt
            text = message(val, limit, float(t[a]), span)
            self.out.append(
                Violation(
                    kind=kind, message=text, sample_index=a, time=float(t[a]), value=val,
                    limit=float(limit), joint=joint, count=b - a + 1, end_index=b,
                    end_time=float(t[b]), worst_index=w, unit=unit,
                )
            )  # fmt: skip


def _when(t0: float, span: float) -> str:
    return f"at {t0:.2f} s (for {span:.2f} s)"


def _deg(x: float) -> str:
    return f"{units.to_deg(x):.1f}°"


_MOTION = {
    ("shoulder", "upper"): "raise the upper arm",
    ("shoulder", "lower"): "lower the upper arm",
    ("elbow", "upper"): "bend the elbow",
    ("elbow", "lower"): "straighten the elbow",
}


def _limit_checks(c: _Collector, q: FloatArray, lo: FloatArray, hi: FloatArray, rom: bool) -> None:
    kind: ViolationKind = "rom_limit" if rom else "machine_limit"
    whose = "the patient's range of motion" if rom else "the robot's range"
    for i, joint in enumerate(JOINTS):
        for bound, excess in (("upper", q[:, i] - hi[i]), ("lower", lo[i] - q[:, i])):
            lim = float(hi[i] if bound == "upper" else lo[i])

            def msg(
                v: float, lim: float, t0: float, span: float, j: str = joint, b: str = bound
            ) -> str:
                return (
                    f"The exercise would {_MOTION[(j, b)]} to {_deg(v)} "
                    f"{_when(t0, span)}, beyond {whose} ({'max' if b == 'upper' else 'min'} "
                    f"{_deg(lim)}) by {_deg(abs(v - lim))}."
                )

            c.add(kind, excess > _ANGLE_EPS, excess, q[:, i], lim, "rad", joint, msg)


def check_feasibility(
    planned_or_spec: PlannedTrajectory | PathSpec | ExerciseSpec,
    model: RobotModel,
    envelope: PatientEnvelope | None = None,
    profile: PatientProfile | None = None,
    rate_hz: float = 100.0,
    *,
    singularity_margin: float = math.radians(5.0),
    min_manipulability: float | None = None,
    tolerance: float = 1e-3,
    timing: TimingSpec | None = None,
) -> FeasibilityReport:
    """Check every sample of a trajectory against the robot and the patient.

    Args:
        planned_or_spec: a plan, or a spec (planned here with ``envelope`` / ``profile``; an
            :class:`ExerciseSpec` with its own timing, a bare path with the default timing).
        model: the robot (joint range, reach, speed caps, torque capacity).
        envelope: the patient's range of motion and speed caps; defaults to
            ``profile.envelope``; None = no ROM check.
        profile: the patient; its body mass and segment lengths add the arm's weight to the
            torque check (Dempster/Winter). None = the robot's own weight only.
        rate_hz: sampling rate of the check, Hz.
        singularity_margin: flag samples whose elbow is closer than this to straight (or fully
            folded), rad.
        min_manipulability: also flag normalised manipulability |sin q2| below this (None: off).
        tolerance: relative slack on speed, acceleration and torque limits.
        timing: the speed / acceleration caps to check against (default: the plan's own),
            always lowered to the robot's and the patient's limits.
    """
    if envelope is None and profile is not None:
        envelope = profile.envelope
    if isinstance(planned_or_spec, PlannedTrajectory):
        planned = planned_or_spec
    else:
        try:
            planned = plan(planned_or_spec, None, model, envelope, profile)
        except TrajectoryError as exc:
            v = Violation(
                kind="geometry", message=f"The exercise cannot be built: {exc}",
                sample_index=0, time=0.0, value=None, limit=None,
            )  # fmt: skip
            return FeasibilityReport(
                feasible=False, violations=[v], samples_checked=0, rate_hz=rate_hz, duration=0.0
            )
    x = planned.sample(rate_hz)
    c = _Collector(x, rate_hz)
    q = x.q

    if planned.space == "cartesian":
        r = np.hypot(x.p[:, 0], x.p[:, 1])
        r_max, r_min = model.l1 + model.l2, abs(model.l1 - model.l2)

        def far(v: float, lim: float, t0: float, span: float) -> str:
            return (
                f"The hand path goes out of the robot's reach {_when(t0, span)}: the hand would"
                f" be {units.to_mm(v):.0f} mm from the shoulder, the arm reaches"
                f" {units.to_mm(lim):.0f} mm (too far by {units.to_mm(v - lim):.0f} mm)."
            )

        def near(v: float, lim: float, t0: float, span: float) -> str:
            return (
                f"The hand path comes too close to the shoulder {_when(t0, span)}:"
                f" {units.to_mm(v):.0f} mm, the arm cannot fold closer than"
                f" {units.to_mm(lim):.0f} mm."
            )

        c.add("unreachable", r > r_max + _REACH_EPS, r - r_max, r, r_max, "m", None, far)
        c.add("unreachable", r < r_min - _REACH_EPS, r_min - r, r, r_min, "m", None, near)

    _limit_checks(c, q, model.q_min, model.q_max, rom=False)
    if envelope is not None:
        _limit_checks(c, q, envelope.q_min, envelope.q_max, rom=True)

    if planned.space == "cartesian":
        lo, hi = model.q_min - _ANGLE_EPS, model.q_max + _ANGLE_EPS
        q_other, reach = ik_on_branch(x.p, model, -planned.branch)
        inside = np.all((q >= lo) & (q <= hi), axis=1)
        other_inside = np.all((q_other >= lo) & (q_other <= hi), axis=1)
        flip = reach & ~inside & other_inside

        def flip_msg(v: float, lim: float, t0: float, span: float) -> str:
            return (
                f"This part of the path {_when(t0, span)} can only be reached with the elbow bent"
                " the other way; the robot never flips its elbow during an exercise. Move the"
                " path so the elbow can stay on the same side."
            )

        c.add("branch_flip", flip, flip.astype(float), q_other[:, 1], 0.0, "rad", "elbow", flip_msg)

    lim = effective_limits(timing if timing is not None else planned.timing, model, envelope)
    tol = 1.0 + tolerance
    v_ee = np.linalg.norm(x.pd, axis=1)
    a_ee = np.linalg.norm(x.pdd, axis=1)

    def ee_speed(v: float, lim: float, t0: float, span: float) -> str:
        return (
            f"The hand moves at {units.to_mm(v):.0f} mm/s {_when(t0, span)}, faster than the"
            f" allowed {units.to_mm(lim):.0f} mm/s."
        )

    def ee_acc(v: float, lim: float, t0: float, span: float) -> str:
        return (
            f"The hand accelerates at {units.to_mm(v):.0f} mm/s² {_when(t0, span)}, more than"
            f" the allowed {units.to_mm(lim):.0f} mm/s²."
        )

    c.add("speed", v_ee > lim.ee_speed * tol, v_ee, v_ee, lim.ee_speed, "m/s", None, ee_speed)
    c.add(
        "acceleration", a_ee > lim.ee_acceleration * tol, a_ee, a_ee, lim.ee_acceleration,
        "m/s^2", None, ee_acc,
    )  # fmt: skip
    for i, joint in enumerate(JOINTS):
        sp = np.abs(x.qd[:, i])
        ac = np.abs(x.qdd[:, i])

        def j_speed(v: float, lim: float, t0: float, span: float, j: str = joint) -> str:
            return (
                f"The {j} turns at {_deg(v)}/s {_when(t0, span)}, faster than the allowed"
                f" {_deg(lim)}/s."
            )

        def j_acc(v: float, lim: float, t0: float, span: float, j: str = joint) -> str:
            return (
                f"The {j} accelerates at {_deg(v)}/s² {_when(t0, span)}, more than the allowed"
                f" {_deg(lim)}/s²."
            )

        c.add("speed", sp > lim.joint_speed * tol, sp, sp, lim.joint_speed, "rad/s", joint, j_speed)
        c.add(
            "acceleration", ac > lim.joint_acceleration * tol, ac, ac, lim.joint_acceleration,
            "rad/s^2", joint, j_acc,
        )  # fmt: skip

    arm: ArmSegments | None = None
    if profile is not None:
        arm = arm_segments(profile.body_mass, profile.upper_arm_length, profile.forearm_length)
    tau = np.abs(gravity_torques(q, model, arm))
    cap = actuator_torque_capacity(model)
    who = "the robot and the patient's arm" if arm is not None else "the robot's arm"
    for i, joint in enumerate(JOINTS):

        def torque_msg(v: float, lim: float, t0: float, span: float, j: str = joint) -> str:
            return (
                f"Holding {who} in this position {_when(t0, span)} needs {v:.1f} N·m at the {j},"
                f" more than its muscles can give ({lim:.1f} N·m)."
            )

        c.add(
            "torque", tau[:, i] > cap[i] * tol, tau[:, i], tau[:, i], float(cap[i]), "N m",
            joint, torque_msg,
        )  # fmt: skip

    margin = singularity_distance(q)
    folded = np.abs(np.mod(q[:, 1], 2.0 * math.pi) - math.pi) < math.pi / 2.0
    sing = margin < singularity_margin - _ANGLE_EPS
    if min_manipulability is not None:
        sing |= np.abs(np.sin(q[:, 1])) < min_manipulability
    for is_folded in (False, True):

        def sing_msg(v: float, lim: float, t0: float, span: float, f: bool = is_folded) -> str:
            if f:
                return (
                    f"The elbow folds to within {_deg(v)} of fully bent {_when(t0, span)}: near"
                    f" the folded-arm singularity. Keep at least {_deg(lim)} from it."
                )
            return (
                f"The arm comes within {_deg(v)} of fully straight {_when(t0, span)}: near the"
                " straight-arm singularity, where the robot cannot steer the hand along the"
                f" arm's direction. Keep the elbow bent at least {_deg(lim)}."
            )

        mask = sing & (folded if is_folded else ~folded)
        c.add("singularity", mask, -margin, margin, singularity_margin, "rad", "elbow", sing_msg)

    violations = sorted(c.out, key=lambda v: (v.sample_index, v.kind, v.joint or ""))
    return FeasibilityReport(
        feasible=not violations,
        violations=violations,
        samples_checked=len(x),
        rate_hz=rate_hz,
        duration=planned.duration,
    )
