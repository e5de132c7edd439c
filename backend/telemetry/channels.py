"""The telemetry channel registry: names, SI units and the quantum each channel is stored at.

Names follow the wire protocol (``controller.protocol.TELEMETRY_CHANNELS``) so a
``TelemetryBatch`` maps onto storage one to one; ``duty_0`` .. ``duty_7`` (valve duty cycles,
valve ``2c`` = supply and ``2c+1`` = exhaust of couple ``c``, docs/conventions.md) are extra
optional channels for rigs that report them.

A sample is one control tick. ``seq`` (the controller's tick number) and ``t`` (seconds since
the session start) are always present; every other channel is optional per chunk, and NaN is
a valid "not measured" value (no pressure sensors; ``q_true_*`` on real hardware).

The ids and quanta are part of the stored format: never renumber or change a quantum; add new
channels with new ids (bump the codec version if the layout changes).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CHANNELS",
    "CHANNEL_BY_ID",
    "CHANNEL_BY_NAME",
    "DATA_CHANNELS",
    "DEFAULT_PLOT_CHANNELS",
    "Channel",
]


@dataclass(frozen=True, slots=True)
class Channel:
    """One stored channel: ``value_si = integer * quantum``."""

    id: int
    name: str
    unit: str
    quantum: float
    description: str


_RAD = 1e-5  # 0.00057 deg, well below the 14-bit potentiometer LSB of 0.042 deg
_RAD_S = 1e-4
_PA = 10.0
_CMD = 1e-4

CHANNELS: tuple[Channel, ...] = (
    Channel(0, "seq", "1", 1.0, "controller tick sequence number"),
    Channel(1, "t", "s", 1e-6, "time since session start"),
    Channel(2, "state", "1", 1.0, "controller runtime state code"),
    Channel(3, "safety", "1", 1.0, "bit field of active safety rules"),
    Channel(4, "q_ref_shoulder", "rad", _RAD, "shoulder reference angle (absolute)"),
    Channel(5, "q_ref_elbow", "rad", _RAD, "elbow reference angle (relative)"),
    Channel(6, "q_shoulder", "rad", _RAD, "shoulder measured angle (sensor frame)"),
    Channel(7, "q_elbow", "rad", _RAD, "elbow measured angle (sensor frame)"),
    Channel(8, "qd_shoulder", "rad/s", _RAD_S, "shoulder estimated angular velocity"),
    Channel(9, "qd_elbow", "rad/s", _RAD_S, "elbow estimated angular velocity"),
    Channel(10, "p_sh_flex", "Pa", _PA, "shoulder flexion couple gauge pressure"),
    Channel(11, "p_sh_ext", "Pa", _PA, "shoulder extension couple gauge pressure"),
    Channel(12, "p_el_flex", "Pa", _PA, "elbow flexion couple gauge pressure"),
    Channel(13, "p_el_ext", "Pa", _PA, "elbow extension couple gauge pressure"),
    Channel(14, "u_sh_flex", "1", _CMD, "shoulder flexion couple command in [-1, 1]"),
    Channel(15, "u_sh_ext", "1", _CMD, "shoulder extension couple command in [-1, 1]"),
    Channel(16, "u_el_flex", "1", _CMD, "elbow flexion couple command in [-1, 1]"),
    Channel(17, "u_el_ext", "1", _CMD, "elbow extension couple command in [-1, 1]"),
    Channel(18, "q_true_shoulder", "rad", _RAD, "shoulder true angle (digital twin only)"),
    Channel(19, "q_true_elbow", "rad", _RAD, "elbow true angle (digital twin only)"),
    *(Channel(20 + v, f"duty_{v}", "1", _CMD, f"valve {v} duty cycle in [0, 1]") for v in range(8)),
)
CHANNEL_BY_NAME: dict[str, Channel] = {c.name: c for c in CHANNELS}
CHANNEL_BY_ID: dict[int, Channel] = {c.id: c for c in CHANNELS}
# Channels a client may request (everything but the bookkeeping ``seq`` and ``t``).
DATA_CHANNELS: tuple[str, ...] = tuple(c.name for c in CHANNELS if c.id >= 2)
DEFAULT_PLOT_CHANNELS: tuple[str, ...] = (
    "q_ref_shoulder",
    "q_shoulder",
    "q_ref_elbow",
    "q_elbow",
)
