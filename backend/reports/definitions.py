"""The robot-metric registry: one definition per metric (key, local code, display name,
definition, SI unit, display unit and its UCUM code, whether it is per repetition, twin-only).

The same table drives the stored analysis (SI values under these keys), the reports (display
units at the edge, through ``controller.model.units``), the FHIR Observations and the published
local CodeSystem (:data:`CODE_SYSTEM_URL`, ``GET /api/v1/fhir/CodeSystem/pneumarm-metrics``).
Codes are stable: never reuse or redefine one; add new codes and bump
:data:`CODE_SYSTEM_VERSION`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from controller.model import units

__all__ = [
    "CODE_SYSTEM_NAME",
    "CODE_SYSTEM_URL",
    "CODE_SYSTEM_VERSION",
    "METRICS",
    "METRIC_BY_KEY",
    "MetricDef",
    "to_display",
]

CODE_SYSTEM_URL = "https://pneumarm.org/fhir/CodeSystem/pneumarm-metrics"
CODE_SYSTEM_NAME = "PneumarmRobotMetrics"
CODE_SYSTEM_VERSION = "1.1.0"  # 1.1.0: mode-rom-assessment

Kind = Literal["angle", "length", "speed", "time", "count", "ratio"]

_DISPLAY: dict[Kind, tuple[str, str]] = {  # kind -> (display unit, UCUM)
    "angle": ("deg", "deg"),
    "length": ("mm", "mm"),
    "speed": ("mm/s", "mm/s"),
    "time": ("s", "s"),
    "count": ("1", "{count}"),
    "ratio": ("1", "1"),
}


@dataclass(frozen=True, slots=True)
class MetricDef:
    """One metric. ``key`` is the name in stored analyses (SI value), ``code`` its code in the
    local CodeSystem. ``per_rep``: also computed per repetition. ``twin_only``: needs the
    digital twin's true-angle channels (never a clinical value). ``better``: which direction is
    an improvement (for trend arrows), or None."""

    key: str
    display: str
    definition: str
    kind: Kind
    per_rep: bool = True
    twin_only: bool = False
    better: Literal["higher", "lower"] | None = None

    @property
    def code(self) -> str:
        return self.key.replace("_", "-")

    @property
    def si_unit(self) -> str:
        return {"angle": "rad", "length": "m", "speed": "m/s", "time": "s"}.get(self.kind, "1")

    @property
    def unit(self) -> str:
        """Display unit (reports, API edges)."""
        return _DISPLAY[self.kind][0]

    @property
    def ucum(self) -> str:
        return _DISPLAY[self.kind][1]


def to_display(m: MetricDef, value: float | None) -> float | None:
    """``value`` (SI) in the metric's display unit (deg, mm, mm/s, s, 1)."""
    if value is None:
        return None
    if m.kind == "angle":
        return float(units.to_deg(value))
    if m.kind in ("length", "speed"):
        return float(units.to_mm(value))
    return float(value)


_J = {"shoulder": "shoulder (absolute angle of the upper arm)", "elbow": "elbow (relative)"}


def _joint_defs() -> list[MetricDef]:
    out: list[MetricDef] = []
    for j, what in _J.items():
        out += [
            MetricDef(f"rms_error_{j}", f"RMS tracking error, {j}",
                      f"Root mean square of commanded minus measured {what} joint angle over the "
                      "samples in the running state.", "angle", better="lower"),
            MetricDef(f"max_error_{j}", f"Maximum tracking error, {j}",
                      f"Largest absolute commanded minus measured {what} joint angle in the "
                      "running state.", "angle", better="lower"),
        ]
    for j in _J:
        out += [
            MetricDef(f"rom_{j}_min", f"Lowest {j} angle reached",
                      f"Minimum of the low-pass filtered (6 Hz) measured {j} angle in the running "
                      "state.", "angle"),
            MetricDef(f"rom_{j}_max", f"Highest {j} angle reached",
                      f"Maximum of the low-pass filtered (6 Hz) measured {j} angle in the running "
                      "state.", "angle"),
            MetricDef(f"rom_{j}", f"Range of motion reached, {j}",
                      f"Highest minus lowest {j} angle reached.", "angle", better="higher"),
        ]
    return out


METRICS: tuple[MetricDef, ...] = (
    *_joint_defs(),
    MetricDef("rms_error_cartesian", "RMS hand tracking error",
              "Root mean square distance between the commanded and the measured hand position "
              "(forward kinematics of the joint angles) in the running state.", "length",
              better="lower"),
    MetricDef("max_error_cartesian", "Maximum hand tracking error",
              "Largest distance between the commanded and the measured hand position in the "
              "running state.", "length", better="lower"),
    MetricDef("movement_time", "Movement time",
              "Time from the first to the last sample whose hand speed exceeds 5 % of the "
              "repetition's peak speed (session: median over repetitions).", "time",
              better="lower"),
    MetricDef("mean_speed", "Mean hand speed",
              "Mean hand speed while moving (speed above 5 % of the peak); session: over every "
              "running sample that is moving.", "speed", better="higher"),
    MetricDef("peak_speed", "Peak hand speed",
              "Maximum of the hand speed (6 Hz zero-phase low-pass of the measured angles, "
              "forward kinematics, central differences).", "speed"),
    MetricDef("path_length", "Hand path length",
              "Length of the measured (filtered) hand path.", "length"),
    MetricDef("path_length_ratio", "Path-length ratio",
              "Measured hand path length divided by the commanded hand path length over the "
              "same interval (1 = as prescribed; session: median over repetitions).", "ratio",
              better="lower"),
    MetricDef("initial_direction_error", "Initial direction error",
              "Angle between the hand's and the reference's displacement from the repetition "
              "start to the first point 20 mm away from it (session: median).", "angle",
              better="lower"),
    MetricDef("velocity_peaks", "Number of velocity peaks",
              "Speed maxima with a prominence of at least 10 % of the peak speed, at least "
              "0.1 s apart (session: median over repetitions).", "count", better="lower"),
    MetricDef("sparc", "Spectral arc length (SPARC)",
              "Negative arc length of the normalised magnitude spectrum of the speed profile "
              "(zero padding 4 levels, cut-off 10 Hz, amplitude threshold 0.05; Balasubramanian "
              "2015). Closer to 0 is smoother (session: median over repetitions).", "ratio",
              better="higher"),
    MetricDef("ldlj", "Log dimensionless jerk (LDLJ)",
              "-ln of |(T^3 / v_peak^2) * integral of the squared second derivative of the speed "
              "profile| (Balasubramanian 2015). Higher is smoother (session: median).", "ratio",
              better="higher"),
    MetricDef("drive_share", "Patient-driven share of the movement (estimate)",
              "Share of the joint-space movement during which the measured arm was at or ahead "
              "of the commanded reference along its direction of motion; active modes only. A "
              "kinematic estimate: no interaction force is measured.", "ratio", better="higher"),
    MetricDef("time_running", "Time running", "Time in the controller's running state.",
              "time", per_rep=False),
    MetricDef("time_paused", "Time paused", "Time in the controller's paused state.", "time",
              per_rep=False),
    MetricDef("time_protective_stop", "Time in protective stop",
              "Time in the controller's holding state (protective stop), from the state "
              "channel, or from the session's stop events when the channel is missing.", "time",
              per_rep=False, better="lower"),
    MetricDef("time_estop", "Time in emergency stop",
              "Time in the controller's e-stopped state.", "time", per_rep=False, better="lower"),
    MetricDef("protective_stops", "Protective stops",
              "Number of entries into the holding state (or stop events).", "count",
              per_rep=False, better="lower"),
    MetricDef("repetitions_completed", "Repetitions completed",
              "Repetitions whose reference went from the start point through the path's far "
              "point to its end point.", "count", per_rep=False, better="higher"),
    MetricDef("repetitions_prescribed", "Repetitions prescribed",
              "Repetitions of the exercise specification.", "count", per_rep=False),
    MetricDef("sensor_error_rms_shoulder", "Sensor error RMS, shoulder (twin only)",
              "RMS of measured minus true shoulder angle. Digital twin only: real hardware has "
              "no true-angle channel.", "angle", per_rep=False, twin_only=True),
    MetricDef("sensor_error_rms_elbow", "Sensor error RMS, elbow (twin only)",
              "RMS of measured minus true elbow angle (digital twin only).", "angle",
              per_rep=False, twin_only=True),
    MetricDef("true_rms_error_shoulder", "True tracking error RMS, shoulder (twin only)",
              "RMS of commanded minus TRUE shoulder angle (digital twin only).", "angle",
              per_rep=False, twin_only=True),
    MetricDef("true_rms_error_elbow", "True tracking error RMS, elbow (twin only)",
              "RMS of commanded minus TRUE elbow angle (digital twin only).", "angle",
              per_rep=False, twin_only=True),
)
METRIC_BY_KEY: dict[str, MetricDef] = {m.key: m for m in METRICS}
