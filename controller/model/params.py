"""Robot parameters loaded from a versioned, human-editable TOML file.

The file uses unit-suffixed keys (``_mm``, ``_deg``, ``_kg``, ``_mpa``, ``_n``, ``_mm_s``); this
module validates it (every missing or out-of-range value is reported with its dotted field name)
and converts it once to SI in :class:`RobotModel`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from controller.model import units

__all__ = [
    "DEFAULT_ROBOT_FILE",
    "ConfigError",
    "JointLimits",
    "MuscleSpec",
    "RobotModel",
    "default_robot",
    "load_robot",
    "robot_from_dict",
]

DEFAULT_ROBOT_FILE = Path(__file__).with_name("robots") / "pneumarm-2022.toml"
JOINT_NAMES = ("shoulder", "elbow")


class ConfigError(ValueError):
    """A robot or plant configuration file is missing a value or has one out of range.

    ``field`` is the dotted path of the first offending key (for example
    ``links.upper_arm_length_mm``); ``errors`` holds every problem found.
    """

    def __init__(self, source: str, errors: list[tuple[str, str]]) -> None:
        self.source = source
        self.errors = errors
        self.field = errors[0][0] if errors else ""
        lines = "; ".join(f"{loc}: {msg}" for loc, msg in errors)
        super().__init__(f"invalid robot configuration {source}: {lines}")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _Links(_Strict):
    upper_arm_length_mm: float = Field(gt=50, le=1000)
    forearm_length_mm: float = Field(gt=50, le=1000)
    upper_arm_mass_kg: float = Field(ge=0, le=50)
    forearm_mass_kg: float = Field(ge=0, le=50)
    elbow_joint_mass_kg: float = Field(ge=0, le=50)
    handle_mass_kg: float = Field(ge=0, le=20)


class _Joint(_Strict):
    min_deg: float = Field(ge=-180, le=180)
    max_deg: float = Field(ge=-180, le=180)

    @model_validator(mode="after")
    def _ordered(self) -> _Joint:
        if self.max_deg <= self.min_deg:
            raise ValueError("max_deg must be greater than min_deg")
        return self


class _Joints(_Strict):
    shoulder: _Joint
    elbow: _Joint


class _Transmission(_Strict):
    pulley_diameter_mm: float = Field(gt=5, le=500)
    muscles_per_couple: int = Field(ge=1, le=8)


class _Muscle(_Strict):
    length_mm: float = Field(gt=10, le=2000)
    rest_diameter_mm: float = Field(gt=1, le=500)
    max_diameter_mm: float = Field(gt=1, le=1000)
    max_force_n: float = Field(gt=0, le=20000)
    max_contraction_mm: float = Field(gt=0, le=1000)
    segments: int = Field(ge=1, le=20)

    @model_validator(mode="after")
    def _consistent(self) -> _Muscle:
        if self.max_diameter_mm <= self.rest_diameter_mm:
            raise ValueError("max_diameter_mm must exceed rest_diameter_mm")
        if self.max_contraction_mm >= self.length_mm:
            raise ValueError("max_contraction_mm must be shorter than length_mm")
        return self


class _Muscles(_Strict):
    shoulder: _Muscle
    elbow: _Muscle


class _Limits(_Strict):
    max_pressure_mpa: float = Field(gt=0, le=1.0)
    max_end_effector_speed_mm_s: float = Field(gt=0, le=1000)
    design_force_n: float = Field(ge=0, le=500)
    max_joint_speed_deg_s: float = Field(gt=0, le=360)


class _RobotFile(_Strict):
    schema_version: int = Field(ge=1, le=1)
    name: str = Field(min_length=1, max_length=100)
    config_version: str = Field(min_length=1, max_length=50)
    description: str = ""
    links: _Links
    joints: _Joints
    transmission: _Transmission
    muscles: _Muscles
    limits: _Limits


@dataclass(frozen=True, slots=True)
class JointLimits:
    """Machine range of one joint in radians."""

    name: str
    lower: float
    upper: float


@dataclass(frozen=True, slots=True)
class MuscleSpec:
    """One straight-fibre muscle (SI): lengths in m, force in N."""

    length: float
    rest_diameter: float
    max_diameter: float
    max_force: float
    max_contraction: float
    segments: int


@dataclass(frozen=True, slots=True)
class RobotModel:
    """The robot in SI units. Angles: theta1 absolute from the forward horizontal, theta2
    relative to link 1 (see docs/conventions.md). Pressures are gauge pascals."""

    name: str
    config_version: str
    l1: float
    l2: float
    m1: float
    m2: float
    mj2: float
    mh: float
    shoulder: JointLimits
    elbow: JointLimits
    pulley_radius: float
    muscles_per_couple: int
    shoulder_muscle: MuscleSpec
    elbow_muscle: MuscleSpec
    max_pressure: float
    max_ee_speed: float
    design_force: float
    max_joint_speed: float
    g: float = units.G

    @property
    def q_min(self) -> npt.NDArray[np.float64]:
        """Lower joint limits, shape (2,), rad."""
        return np.array([self.shoulder.lower, self.elbow.lower])

    @property
    def q_max(self) -> npt.NDArray[np.float64]:
        """Upper joint limits, shape (2,), rad."""
        return np.array([self.shoulder.upper, self.elbow.upper])

    @property
    def joints(self) -> tuple[JointLimits, JointLimits]:
        return (self.shoulder, self.elbow)

    @property
    def reach(self) -> float:
        """Maximum distance of the handle from the shoulder axis, m."""
        return self.l1 + self.l2

    def to_dict(self) -> dict[str, Any]:
        """Parameters in SI with unit-suffixed keys, for ``pneumarm model --json``."""
        return {
            "name": self.name,
            "config_version": self.config_version,
            "upper_arm_length_m": self.l1,
            "forearm_length_m": self.l2,
            "upper_arm_mass_kg": self.m1,
            "forearm_mass_kg": self.m2,
            "elbow_joint_mass_kg": self.mj2,
            "handle_mass_kg": self.mh,
            "shoulder_limits_rad": [self.shoulder.lower, self.shoulder.upper],
            "elbow_limits_rad": [self.elbow.lower, self.elbow.upper],
            "pulley_radius_m": self.pulley_radius,
            "muscles_per_couple": self.muscles_per_couple,
            "shoulder_muscle": _muscle_dict(self.shoulder_muscle),
            "elbow_muscle": _muscle_dict(self.elbow_muscle),
            "max_pressure_pa": self.max_pressure,
            "max_end_effector_speed_m_s": self.max_ee_speed,
            "design_force_n": self.design_force,
            "max_joint_speed_rad_s": self.max_joint_speed,
        }


def _muscle_dict(m: MuscleSpec) -> dict[str, float | int]:
    return {
        "length_m": m.length,
        "rest_diameter_m": m.rest_diameter,
        "max_diameter_m": m.max_diameter,
        "max_force_n": m.max_force,
        "max_contraction_m": m.max_contraction,
        "segments": m.segments,
    }


def _muscle(m: _Muscle) -> MuscleSpec:
    return MuscleSpec(
        length=units.mm(m.length_mm),
        rest_diameter=units.mm(m.rest_diameter_mm),
        max_diameter=units.mm(m.max_diameter_mm),
        max_force=m.max_force_n,
        max_contraction=units.mm(m.max_contraction_mm),
        segments=m.segments,
    )


def robot_from_dict(data: dict[str, Any], source: str = "<dict>") -> RobotModel:
    """Validate a parsed robot file and convert it to SI. Raises :class:`ConfigError`."""
    try:
        f = _RobotFile.model_validate(data)
    except ValidationError as exc:
        errors = [
            (".".join(str(p) for p in e["loc"]) or "<root>", e["msg"]) for e in exc.errors()
        ]
        raise ConfigError(source, errors) from None
    return RobotModel(
        name=f.name,
        config_version=f.config_version,
        l1=units.mm(f.links.upper_arm_length_mm),
        l2=units.mm(f.links.forearm_length_mm),
        m1=f.links.upper_arm_mass_kg,
        m2=f.links.forearm_mass_kg,
        mj2=f.links.elbow_joint_mass_kg,
        mh=f.links.handle_mass_kg,
        shoulder=JointLimits(
            "shoulder", units.deg(f.joints.shoulder.min_deg), units.deg(f.joints.shoulder.max_deg)
        ),
        elbow=JointLimits(
            "elbow", units.deg(f.joints.elbow.min_deg), units.deg(f.joints.elbow.max_deg)
        ),
        pulley_radius=units.mm(f.transmission.pulley_diameter_mm) / 2.0,
        muscles_per_couple=f.transmission.muscles_per_couple,
        shoulder_muscle=_muscle(f.muscles.shoulder),
        elbow_muscle=_muscle(f.muscles.elbow),
        max_pressure=units.mpa(f.limits.max_pressure_mpa),
        max_ee_speed=units.mm(f.limits.max_end_effector_speed_mm_s),
        design_force=f.limits.design_force_n,
        max_joint_speed=units.deg(f.limits.max_joint_speed_deg_s),
    )


def load_robot(path: Path | str | None = None) -> RobotModel:
    """Load a robot file (default: the paper's prototype). Raises :class:`ConfigError`."""
    p = Path(path) if path is not None else DEFAULT_ROBOT_FILE
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), [("<file>", f"cannot read: {exc.strerror}")]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), [("<file>", f"not valid TOML: {exc}")]) from None
    return robot_from_dict(data, source=str(p))


_DEFAULT: RobotModel | None = None


def default_robot() -> RobotModel:
    """The paper's prototype, loaded once."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_robot()
    return _DEFAULT
