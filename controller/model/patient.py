"""The patient's envelope and anthropometrics as the controller sees them (from the console).

The envelope is a hard cap: the controller re-validates every job against it. Angles in rad,
speeds in m/s, masses in kg, lengths in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.model.params import RobotModel

__all__ = ["PatientEnvelope", "PatientProfile"]


@dataclass(frozen=True, slots=True)
class PatientEnvelope:
    """Range of motion per joint (rad, same convention as the robot) and speed caps."""

    shoulder_min: float
    shoulder_max: float
    elbow_min: float
    elbow_max: float
    max_ee_speed: float  # m/s, <= the robot's limit
    max_joint_speed: float | None = None  # rad/s, None = the robot's limit

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("shoulder", self.shoulder_min, self.shoulder_max),
            ("elbow", self.elbow_min, self.elbow_max),
        ):
            if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
                raise ValueError(f"patient ROM for {name}: max must exceed min and be finite")
        if not np.isfinite(self.max_ee_speed) or self.max_ee_speed <= 0:
            raise ValueError("patient max_ee_speed must be a positive finite number")

    @property
    def q_min(self) -> npt.NDArray[np.float64]:
        return np.array([self.shoulder_min, self.elbow_min])

    @property
    def q_max(self) -> npt.NDArray[np.float64]:
        return np.array([self.shoulder_max, self.elbow_max])

    @classmethod
    def machine(cls, model: RobotModel) -> PatientEnvelope:
        """The whole machine range (no patient restriction)."""
        return cls(
            model.shoulder.lower,
            model.shoulder.upper,
            model.elbow.lower,
            model.elbow.upper,
            model.max_ee_speed,
            model.max_joint_speed,
        )

    def violations_vs_machine(self, model: RobotModel) -> list[str]:
        """Human-readable reasons this envelope is not inside the machine limits."""
        out: list[str] = []
        if self.shoulder_min < model.shoulder.lower - 1e-9:
            out.append("shoulder_min below the machine's shoulder limit")
        if self.shoulder_max > model.shoulder.upper + 1e-9:
            out.append("shoulder_max above the machine's shoulder limit")
        if self.elbow_min < model.elbow.lower - 1e-9:
            out.append("elbow_min below the machine's elbow limit")
        if self.elbow_max > model.elbow.upper + 1e-9:
            out.append("elbow_max above the machine's elbow limit")
        if self.max_ee_speed > model.max_ee_speed + 1e-12:
            out.append("max_ee_speed above the machine's end-effector speed limit")
        return out


@dataclass(frozen=True, slots=True)
class PatientProfile:
    """What the controller knows of the patient: anthropometrics (for feed-forward) and ROM."""

    body_mass: float  # kg
    upper_arm_length: float  # m
    forearm_length: float  # m
    envelope: PatientEnvelope
