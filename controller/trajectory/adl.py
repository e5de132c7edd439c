"""Activities-of-daily-living (ADL) presets, laid out in joint space inside the patient's ROM.

Each preset is a straight joint-space move between two postures (theta1 absolute from the
forward horizontal, theta2 relative; docs/conventions.md). The postures are anatomical targets
clamped into the *used box*: the central ``rom_fraction`` of each joint's range of motion
(the patient's envelope intersected with the machine range), with the elbow kept at least
:data:`ADL_MIN_ELBOW` from straight (the straight arm is the kinematic singularity and an
uncomfortable, locked elbow). The box is convex, so the whole move stays inside it.

============================ ===================================== ===========================
preset                       from                                  to
============================ ===================================== ===========================
``hand_to_mouth``            arm down, elbow nearly straight        upper arm ~40 deg forward,
                             (-80 deg, 15 deg)                      elbow flexed (-50, 140)
``forward_reach``            hand at the waist (-75, 100)           arm forward, ~straight (-5, 10)
``reach_up``                 hand at the waist (-75, 100)           arm raised (75, 10)
``shoulder_flexion_sweep``   lowest shoulder angle of the box       highest, elbow at 15 deg
``elbow_flexion_sweep``      lowest elbow angle of the box          highest, shoulder at -70
============================ ===================================== ===========================
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope
from controller.trajectory.errors import TrajectoryError
from controller.trajectory.spec import MIN_JOINT_MOVE, Adl

__all__ = ["ADL_MIN_ELBOW", "adl_box", "adl_postures"]

FloatArray = npt.NDArray[np.float64]

#: The presets keep the elbow at least this far from straight, rad (10 deg).
ADL_MIN_ELBOW = math.radians(10.0)

_D = math.radians
# (start, end) anatomical postures, rad; "lo" / "hi" = the box's lower / upper edge on that joint.
_POSTURES: dict[str, tuple[tuple[float | str, float | str], tuple[float | str, float | str]]] = {
    "hand_to_mouth": ((_D(-80.0), _D(15.0)), (_D(-50.0), _D(140.0))),
    "forward_reach": ((_D(-75.0), _D(100.0)), (_D(-5.0), _D(10.0))),
    "reach_up": ((_D(-75.0), _D(100.0)), (_D(75.0), _D(10.0))),
    "shoulder_flexion_sweep": (("lo", _D(15.0)), ("hi", _D(15.0))),
    "elbow_flexion_sweep": ((_D(-70.0), "lo"), (_D(-70.0), "hi")),
}


def adl_box(
    envelope: PatientEnvelope | None, model: RobotModel, fraction: float
) -> tuple[FloatArray, FloatArray]:
    """(lower, upper) corners, shape (2,) rad, of the box the presets use: the central
    ``fraction`` of the envelope (intersected with the machine range), elbow >= ADL_MIN_ELBOW.
    Raises :class:`TrajectoryError` when the envelope and the machine range do not overlap."""
    lo = model.q_min.copy()
    hi = model.q_max.copy()
    if envelope is not None:
        lo = np.maximum(lo, envelope.q_min)
        hi = np.minimum(hi, envelope.q_max)
    for i, name in enumerate(("shoulder", "elbow")):
        if hi[i] <= lo[i]:
            raise TrajectoryError(
                f"the patient's {name} range does not overlap the robot's", "envelope"
            )
    centre = 0.5 * (lo + hi)
    half = 0.5 * fraction * (hi - lo)
    blo, bhi = centre - half, centre + half
    blo[1] = min(max(blo[1], ADL_MIN_ELBOW), bhi[1])
    return blo, bhi


def adl_postures(
    spec: Adl, envelope: PatientEnvelope | None, model: RobotModel
) -> tuple[FloatArray, FloatArray]:
    """Start and end postures (2,) rad of an ADL preset for this envelope.

    Raises :class:`TrajectoryError` when the used box is so narrow that the move vanishes."""
    blo, bhi = adl_box(envelope, model, spec.rom_fraction)
    ends: list[FloatArray] = []
    for posture in _POSTURES[spec.preset]:
        q = np.empty(2)
        for i, v in enumerate(posture):
            if v == "lo":
                q[i] = blo[i]
            elif v == "hi":
                q[i] = bhi[i]
            else:
                q[i] = min(max(float(v), blo[i]), bhi[i])
        ends.append(q)
    if float(np.linalg.norm(ends[1] - ends[0])) < MIN_JOINT_MOVE:
        raise TrajectoryError(
            f"the preset {spec.preset!r} does not move inside this range of motion"
            f" (rom_fraction {spec.rom_fraction:g}): widen the ROM or the fraction",
            "preset",
        )
    return ends[0], ends[1]
