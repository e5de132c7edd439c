"""The safety supervisor's types: breaches, thresholds, caps, the per-tick context and the
rules' memory (SI units: rad, rad/s, m/s, Pa, s, V). See controller.runtime.safety."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from controller.hardware.interface import SensorReading
from controller.model import units
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope

__all__ = [
    "Breach",
    "SafetyConfig",
    "SafetyContext",
    "SafetyLimits",
    "SafetyMemory",
    "Severity",
    "limits_for",
]

FloatArray = npt.NDArray[np.float64]


class Severity(StrEnum):
    """IEC 60601-1-8 alarm priority. high/medium stop motion, low only warns."""

    HIGH = "high"
    MEDIUM = "medium"
    LOW = "low"


@dataclass(frozen=True, slots=True)
class Breach:
    """One rule's finding on one tick: ``value`` against ``limit`` in the rule's SI unit."""

    rule: str
    message: str
    value: float
    limit: float
    severity: Severity

    @property
    def stops(self) -> bool:
        """True if this breach disables motion (high or medium priority)."""
        return self.severity is not Severity.LOW


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Thresholds of every rule (SI). Defaults and rationale: docs/safety.md."""

    machine_warn_margin: float = units.deg(5.0)  # rad inside a machine limit -> warn
    machine_stop_tolerance: float = units.deg(2.0)  # rad beyond a machine limit -> stop
    rom_stop_margin: float = units.deg(4.0)  # rad beyond the patient ROM -> stop (0..: warn)
    speed_stop_factor: float = 1.5  # x the speed cap -> stop (above 1x: warn)
    speed_filter_time: float = 0.1  # s, first-order filter on the speeds (sensor noise)
    speed_dwell: float = 0.05  # s above the stop factor before stopping
    tracking_error_bound: float = units.deg(10.0)  # rad |q_ref - q| per joint
    tracking_dwell: float = 1.0  # s
    pressure_tolerance: float = units.kpa(10.0)  # Pa above the pressure cap -> stop
    pressure_near_cap: float = units.kpa(5.0)  # Pa below the cap -> supply valve blocked
    supply_min: float = units.kpa(120.0)  # Pa supply below this -> supply loss
    volts_min: float = 0.1  # V below -> potentiometer open circuit / short
    volts_max: float = 9.9  # V above -> open wiper / short to the reference
    jump_floor: float = units.deg(1.0)  # rad always allowed per tick (noise, LSBs)
    jump_speed: float = units.deg(600.0)  # rad/s physically impossible joint speed
    jump_immediate: float = units.deg(10.0)  # rad: a step this large trips without confirmation
    stale_timeout: float = 0.05  # s without a fresh sample
    response_duty: float = 0.5  # supply duty considered "commanded"
    response_time: float = 0.5  # s of commanded supply before checking
    response_min_rise: float = units.kpa(5.0)  # Pa the pressure must rise in that time
    reverse_command: float = 0.5  # |net joint command| considered "driving"
    reverse_speed: float = units.deg(10.0)  # rad/s against the command
    reverse_time: float = 0.5  # s
    compute_budget: float = 0.8  # x period: compute time beyond -> overrun
    period_tolerance: float = 0.5  # period beyond (1 + this) x nominal -> overrun
    overrun_count: int = 5  # consecutive overrun ticks -> stop
    heartbeat_timeout: float | None = 0.2  # s; None disables the watchdog (offline runs)

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if v is None:
                continue
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"safety config {name} must be a finite number >= 0, got {v!r}")
        if self.volts_max <= self.volts_min:
            raise ValueError("safety config volts_max must exceed volts_min")
        if self.speed_stop_factor < 1.0:
            raise ValueError("safety config speed_stop_factor must be >= 1")
        if self.overrun_count < 1:
            raise ValueError("safety config overrun_count must be >= 1")


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    """The caps in force: machine limits, the patient's ROM, speed caps, pressure cap (SI)."""

    q_min: tuple[float, float]
    q_max: tuple[float, float]
    rom_min: tuple[float, float]
    rom_max: tuple[float, float]
    max_joint_speed: float  # rad/s
    max_ee_speed: float  # m/s
    max_pressure: float  # Pa gauge
    l1: float  # m
    l2: float  # m


@dataclass(slots=True)
class SafetyContext:
    """Everything the rules see on one tick (filled in place by the runtime each tick).

    q: measured angles (raw sensor), qh/qdh: estimate; q_ref: reference (None when no
    controller runs); u: couple commands (4,) or None; duty: the valve duties about to be
    written (8,), modified in place by the pressure-cap limiter.
    """

    t: float = 0.0
    dt: float = 0.002
    motion: bool = False
    reading_t: float = 0.0
    q: tuple[float, float] = (0.0, 0.0)
    volts: tuple[float, float] = (5.0, 5.0)
    pressure: tuple[float, float, float, float] | None = None
    supply: float | None = None
    qh: tuple[float, float] = (0.0, 0.0)
    qdh: tuple[float, float] = (0.0, 0.0)
    q_ref: tuple[float, float] | None = None
    u: tuple[float, float, float, float] | None = None
    duty: FloatArray = field(default_factory=lambda: np.zeros(8))
    compute_s: float = 0.0
    period_s: float = 0.002
    last_heartbeat: float | None = None

    def load(
        self,
        t: float,
        motion: bool,
        reading: SensorReading,
        qh: FloatArray,
        qdh: FloatArray,
        q_ref: FloatArray | None,
        u: FloatArray,
        last_heartbeat: float | None,
    ) -> None:
        """Fill the context for one tick (q_ref and u are kept only when ``motion``).
        One tolist() per array is cheaper than per-element float()."""
        self.t = t
        self.motion = motion
        self.reading_t = reading.t
        a = reading.q.tolist()
        self.q = (a[0], a[1])
        a = reading.volts.tolist()
        self.volts = (a[0], a[1])
        if reading.pressure is None:
            self.pressure = None
        else:
            a = reading.pressure.tolist()
            self.pressure = (a[0], a[1], a[2], a[3])
        self.supply = reading.supply_pressure
        a = qh.tolist()
        self.qh = (a[0], a[1])
        a = qdh.tolist()
        self.qdh = (a[0], a[1])
        if not motion or q_ref is None:
            self.q_ref = self.u = None
        else:
            a = q_ref.tolist()
            self.q_ref = (a[0], a[1])
            a = u.tolist()
            self.u = (a[0], a[1], a[2], a[3])
        self.last_heartbeat = last_heartbeat


@dataclass(slots=True)
class SafetyMemory:
    """Dwell timers and previous samples the rules keep between ticks."""

    speed_since: float | None = None
    ee_since: float | None = None
    qd_abs: list[float] = field(default_factory=lambda: [0.0, 0.0])  # filtered |qd|, rad/s
    ee_f: float = 0.0  # filtered hand speed, m/s
    track_since: float | None = None
    prev_q: tuple[float, float] | None = None
    jump_ref: tuple[float, float] | None = None  # pre-step angle awaiting confirmation
    prev_reading_t: float | None = None
    fresh_t: float | None = None
    supply_since: list[float | None] = field(default_factory=lambda: [None] * 4)
    supply_p0: list[float] = field(default_factory=lambda: [0.0] * 4)
    reverse_since: list[float | None] = field(default_factory=lambda: [None, None])
    overruns: int = 0


def limits_for(
    model: RobotModel, envelope: PatientEnvelope, max_joint_speed: float, max_ee_speed: float
) -> SafetyLimits:
    """The caps in force for ``envelope`` on ``model`` with the given speed caps."""
    return SafetyLimits(
        q_min=(model.shoulder.lower, model.elbow.lower),
        q_max=(model.shoulder.upper, model.elbow.upper),
        rom_min=(envelope.shoulder_min, envelope.elbow_min),
        rom_max=(envelope.shoulder_max, envelope.elbow_max),
        max_joint_speed=max_joint_speed,
        max_ee_speed=max_ee_speed,
        max_pressure=model.max_pressure,
        l1=model.l1,
        l2=model.l2,
    )
