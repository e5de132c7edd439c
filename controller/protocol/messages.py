"""Typed, versioned wire messages between the console server and a robot controller.

This module is a LEAF: pydantic and the standard library only (import-linter enforces it), so the
server and the controller share it without sharing anything else. Every message carries
``type`` (the discriminator) and ``id`` (a per-sender, strictly increasing message number).

Units are SI (rad, m, s, Pa), like everywhere else. Telemetry travels columnar: one
little-endian array (as bytes) per channel of :data:`TELEMETRY_CHANNELS`, of the channel's
:data:`TELEMETRY_DTYPES`: float64 for the time ``t`` (exact to far below a microsecond over any
session; float32 has a 122 us step at 30 min, comparable to the 2 ms tick), float32 for the
rest (sensor resolution is coarser than float32's).

Versions: v2 (``t`` as float64) replaced v1 (``t`` as float32); peers of different versions
refuse each other at the handshake (:func:`controller.protocol.codec.check_compatible`).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

__all__ = [
    "COMMAND_TYPES",
    "MAX_TELEMETRY_SAMPLES",
    "PROTOCOL_VERSION",
    "TELEMETRY_CHANNELS",
    "TELEMETRY_DTYPES",
    "Ack",
    "Capabilities",
    "Command",
    "Envelope",
    "ErrorMsg",
    "Event",
    "Heartbeat",
    "Hello",
    "Job",
    "Message",
    "PatientInfo",
    "SpoolStatus",
    "StateMsg",
    "TelemetryBatch",
    "Welcome",
]

PROTOCOL_VERSION = 2
"""Major version: peers with a different major version refuse each other (see codec.handshake).
Bumped for every change an older peer would misread (v2: ``t`` is float64)."""

MAX_TELEMETRY_SAMPLES = 5000

TELEMETRY_CHANNELS: tuple[str, ...] = (
    "t",  # s since session start
    "q_ref_shoulder",
    "q_ref_elbow",  # rad
    "q_shoulder",
    "q_elbow",  # rad, measured (sensor frame)
    "qd_shoulder",
    "qd_elbow",  # rad/s, estimated
    "p_sh_flex",
    "p_sh_ext",
    "p_el_flex",
    "p_el_ext",  # Pa gauge (NaN without sensors)
    "u_sh_flex",
    "u_sh_ext",
    "u_el_flex",
    "u_el_ext",  # couple commands in [-1, 1]
    "state",  # runtime state code (see controller.runtime.states)
    "safety",  # bit field of active safety rules
    "q_true_shoulder",
    "q_true_elbow",  # rad, the twin's hidden truth (NaN on real hardware)
)

#: Wire dtype of each telemetry channel (numpy notation, little endian): ``t`` float64, the
#: others float32.
TELEMETRY_DTYPES: dict[str, str] = {
    name: ("<f8" if name == "t" else "<f4") for name in TELEMETRY_CHANNELS
}


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    id: int = Field(ge=0, le=2**62)


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


class Capabilities(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    hardware: Literal["sim", "nidaq"]
    has_pressure_sensors: bool
    control_rate_hz: float = Field(ge=50, le=5000)
    controllers: tuple[str, ...] = Field(max_length=32)
    modes: tuple[str, ...] = Field(max_length=16)


class SpoolStatus(BaseModel):
    """Telemetry a controller still holds for a session (not yet acknowledged)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    session_id: str = Field(min_length=1, max_length=64)
    first_unacked_seq: int = Field(ge=0)
    last_seq: int = Field(ge=-1)


class Hello(_Msg):
    type: Literal["hello"] = "hello"
    protocol_version: int = Field(ge=0, le=1000)
    software_version: str = Field(max_length=64)
    robot_id: str = Field(min_length=1, max_length=64)
    robot_config_version: str = Field(min_length=1, max_length=64)
    capabilities: Capabilities
    spool: tuple[SpoolStatus, ...] = Field(default=(), max_length=1000)


class Welcome(_Msg):
    type: Literal["welcome"] = "welcome"
    protocol_version: int
    server_version: str = Field(max_length=64)
    heartbeat_interval_s: float = Field(gt=0, le=10)
    heartbeat_timeout_s: float = Field(gt=0, le=30)


class Envelope(BaseModel):
    """The patient's hard caps, SI (rad, m/s)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    shoulder_min: float
    shoulder_max: float
    elbow_min: float
    elbow_max: float
    max_ee_speed: float = Field(gt=0)

    @field_validator("*")
    @classmethod
    def _all_finite(cls, v: float) -> float:
        return _finite(v)

    @model_validator(mode="after")
    def _ordered(self) -> Envelope:
        if self.shoulder_max <= self.shoulder_min or self.elbow_max <= self.elbow_min:
            raise ValueError("envelope max must exceed min on both joints")
        return self


class PatientInfo(BaseModel):
    """What the controller may know of the patient: no name, no identifier."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    body_mass: float = Field(ge=20, le=250)
    upper_arm_length: float = Field(ge=0.15, le=0.6)
    forearm_length: float = Field(ge=0.15, le=0.6)


class Job(_Msg):
    """An exercise to run. The controller re-validates it against its own limits."""

    type: Literal["job"] = "job"
    job_id: str = Field(min_length=1, max_length=64)
    session_id: str = Field(min_length=1, max_length=64)
    # controller.trajectory spec in JSON form; the controller validates it again
    trajectory: dict[str, Any]
    timing: dict[str, Any]
    mode: Literal["passive", "active-constrained", "active-assistive", "rom-assessment"]
    controller: str = Field(min_length=1, max_length=32)
    envelope: Envelope
    patient: PatientInfo | None = None
    issued_at: float = Field(ge=0)  # unix time, s
    expires_at: float = Field(ge=0)


COMMAND_TYPES = ("arm", "start", "pause", "resume", "stop", "estop", "rearm")


class Command(_Msg):
    type: Literal["arm", "start", "pause", "resume", "stop", "estop", "rearm"]
    command_id: str = Field(min_length=1, max_length=64)
    session_id: str | None = Field(default=None, max_length=64)
    issued_at: float = Field(ge=0)


class Heartbeat(_Msg):
    type: Literal["heartbeat"] = "heartbeat"
    seq: int = Field(ge=0)
    t_sent: float  # sender's monotonic clock, s


class StateMsg(_Msg):
    type: Literal["state"] = "state"
    state: str = Field(max_length=32)
    session_id: str | None = Field(default=None, max_length=64)
    job_id: str | None = Field(default=None, max_length=64)
    t: float  # s since session start (or controller uptime when idle)
    alarms: tuple[str, ...] = Field(default=(), max_length=64)
    q: tuple[float, float] | None = None  # None when the estimate is not finite

    @field_validator("t")
    @classmethod
    def _t_finite(cls, v: float) -> float:
        return _finite(v)

    @field_validator("q")
    @classmethod
    def _q_finite(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None:
            _finite(v[0])
            _finite(v[1])
        return v


class TelemetryBatch(_Msg):
    """Samples seq_start .. seq_start + n - 1 of a session, one LE array per channel (``t``
    float64 s since the session start, the others float32; :data:`TELEMETRY_DTYPES`)."""

    type: Literal["telemetry"] = "telemetry"
    session_id: str = Field(min_length=1, max_length=64)
    seq_start: int = Field(ge=0)
    n: int = Field(ge=1, le=MAX_TELEMETRY_SAMPLES)
    channels: dict[str, bytes]

    @model_validator(mode="after")
    def _shape(self) -> TelemetryBatch:
        if set(self.channels) != set(TELEMETRY_CHANNELS):
            missing = sorted(set(TELEMETRY_CHANNELS) - set(self.channels))
            extra = sorted(set(self.channels) - set(TELEMETRY_CHANNELS))
            raise ValueError(f"channels mismatch: missing {missing}, unknown {extra}")
        for name, data in self.channels.items():
            size = 8 if name == "t" else 4
            if len(data) != size * self.n:
                raise ValueError(
                    f"channel {name}: {len(data)} bytes, expected {size * self.n}"
                    f" ({self.n} samples of {TELEMETRY_DTYPES[name]})"
                )
        return self


class Event(_Msg):
    type: Literal["event"] = "event"
    session_id: str | None = Field(default=None, max_length=64)
    kind: Literal["stop", "estop", "limit_hit", "fault", "alarm", "note", "state_change"]
    priority: Literal["high", "medium", "low", "info"]
    message: str = Field(max_length=1000)
    t: float
    data: dict[str, Any] = Field(default_factory=dict)


class Ack(_Msg):
    """Acknowledges message ``ref_id``; for telemetry, every sample up to ``through_seq``."""

    type: Literal["ack"] = "ack"
    ref_id: int = Field(ge=0)
    session_id: str | None = Field(default=None, max_length=64)
    through_seq: int | None = Field(default=None, ge=-1)


class ErrorMsg(_Msg):
    type: Literal["error"] = "error"
    code: Literal[
        "incompatible",
        "unauthenticated",
        "malformed",
        "oversized",
        "out_of_order",
        "replayed",
        "rejected",
        "internal",
    ]
    message: str = Field(max_length=2000)
    ref_id: int | None = None


Message = Annotated[
    Hello
    | Welcome
    | Job
    | Command
    | Heartbeat
    | StateMsg
    | TelemetryBatch
    | Event
    | Ack
    | ErrorMsg,
    Field(discriminator="type"),
]
