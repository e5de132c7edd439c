"""The telemetry channel registry: names, SI units and the quantum each channel is stored at.

A sample is one control tick. ``seq`` (the controller's monotonically increasing tick number)
and ``t`` (seconds since the session start, docs/conventions.md) are always present; every
other channel is optional per chunk (a real robot has no ``q_true_*``, the digital twin has).

Index suffixes follow the array conventions: ``*_0`` is the shoulder (theta1, absolute),
``*_1`` the elbow (theta2, relative); ``p_i`` is the pressure of couple i and ``duty_v`` the
duty cycle of valve v (couple c: valve 2c supply, 2c+1 exhaust), see docs/conventions.md.

The ids and quanta are part of the stored format: never renumber or change a quantum;
add new channels with new ids (and bump the codec version if the layout changes).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CHANNELS", "CHANNEL_BY_ID", "CHANNEL_BY_NAME", "DATA_CHANNELS", "Channel"]


@dataclass(frozen=True, slots=True)
class Channel:
    """One stored channel: ``value_si = integer * quantum``."""

    id: int
    name: str
    unit: str
    quantum: float
    description: str
    integer: bool = False


def _build() -> tuple[Channel, ...]:
    out: list[Channel] = [
        Channel(0, "seq", "1", 1.0, "controller tick sequence number", integer=True),
        Channel(1, "t", "s", 1e-6, "time since session start"),
        Channel(2, "state", "1", 1.0, "controller state code", integer=True),
    ]
    joints = ("shoulder", "elbow")
    nid = 3
    for prefix, unit, quantum, what in (
        ("q_ref", "rad", 1e-5, "reference angle"),
        ("q", "rad", 1e-5, "measured angle"),
        ("qd", "rad/s", 1e-4, "estimated angular velocity"),
    ):
        for j, joint in enumerate(joints):
            out.append(Channel(nid, f"{prefix}_{j}", unit, quantum, f"{joint} {what}"))
            nid += 1
    couples = ("shoulder flexion", "shoulder extension", "elbow flexion", "elbow extension")
    for c, couple in enumerate(couples):
        out.append(Channel(nid, f"p_{c}", "Pa", 10.0, f"{couple} couple gauge pressure"))
        nid += 1
    for v in range(8):
        side = "supply" if v % 2 == 0 else "exhaust"
        out.append(Channel(nid, f"duty_{v}", "1", 1e-4, f"{couples[v // 2]} {side} valve duty"))
        nid += 1
    for j, joint in enumerate(joints):
        out.append(Channel(nid, f"q_true_{j}", "rad", 1e-5, f"{joint} true angle (twin only)"))
        nid += 1
    return tuple(out)


CHANNELS: tuple[Channel, ...] = _build()
CHANNEL_BY_NAME: dict[str, Channel] = {c.name: c for c in CHANNELS}
CHANNEL_BY_ID: dict[int, Channel] = {c.id: c for c in CHANNELS}
# Channels a client may request for plots (everything but the bookkeeping ``seq``/``t``).
DATA_CHANNELS: tuple[str, ...] = tuple(c.name for c in CHANNELS if c.name not in ("seq", "t"))
