"""Colours, drawing constants, node names and the runtime state table of the 3D view.

Colours are mid-saturation RGB (0-255) chosen to read on both viser's light and dark
backgrounds. Lengths are metres in the robot's sagittal frame (see :mod:`backend.viz.scene`).
"""

from __future__ import annotations

import math

__all__ = ["NODES", "STATE_COLOURS", "STATE_NAMES", "Rgb", "state_name"]

Rgb = tuple[int, int, int]
#: Runtime state codes of the ``state`` telemetry channel (code = index): the order of
#: ``controller.runtime.states.State`` as numbered by the controller's link (the backend may
#: not import the runtime; tests/backend/viz checks this table against it).
STATE_NAMES: tuple[str, ...] = (
    "idle", "armed", "running", "paused", "holding", "estopped", "fault"
)  # fmt: skip
STATE_COLOURS: dict[str, Rgb] = {
    "idle": (140, 140, 140),
    "armed": (60, 120, 220),
    "running": (40, 170, 70),
    "paused": (230, 170, 30),
    "holding": (240, 110, 20),
    "estopped": (220, 40, 40),
    "fault": (170, 30, 130),
    "offline": (90, 90, 90),
    "unknown": (140, 140, 140),
}

# Drawing constants (m); the lengths and limits come from the robot config.
FLOOR_Y = -0.95  # the base plate (the robot's real mounting height is not in its config)
ROD_X, ROD_Z = -0.20, -0.07  # the vertical rod, behind the shoulder
LINK_R, JOINT_R = 0.018, 0.034
HANDLE_LEN, HANDLE_R = 0.12, 0.016
ARC_Z = 0.03
PATIENT_Z = -0.16
SHOULDER_ARC_R, ELBOW_ARC_R = 0.11, 0.085
ROM_ARC_R_FACTOR = 0.82

ROBOT_LINK: Rgb = (70, 110, 160)
ROBOT_JOINT: Rgb = (200, 160, 60)
HANDLE: Rgb = (230, 120, 40)
FRAME_RGB: Rgb = (120, 125, 135)
PATIENT_RGB: Rgb = (225, 175, 145)
MACHINE_LIMIT: Rgb = (110, 120, 230)
ROM_LIMIT: Rgb = (240, 150, 40)
WS_MACHINE: Rgb = (150, 150, 150)
WS_PATIENT: Rgb = (80, 180, 90)
REFERENCE: Rgb = (60, 130, 230)
TARGET: Rgb = (225, 50, 160)
TRAIL: Rgb = (20, 170, 170)
GHOST: Rgb = (150, 100, 210)

NODES: dict[str, str] = {
    "base": "/robot/base",
    "rod": "/robot/rod",
    "bracket": "/robot/bracket",
    "shoulder": "/robot/arm/shoulder",
    "shoulder_joint": "/robot/arm/shoulder/joint",
    "upper_link": "/robot/arm/shoulder/link",
    "elbow": "/robot/arm/shoulder/elbow",
    "elbow_joint": "/robot/arm/shoulder/elbow/joint",
    "forearm_link": "/robot/arm/shoulder/elbow/link",
    "handle": "/robot/arm/shoulder/elbow/handle",
    "shoulder_limits": "/limits/shoulder",
    "elbow_limits": "/robot/arm/shoulder/elbow_limits",
    "shoulder_rom": "/rom/shoulder",
    "elbow_rom": "/robot/arm/shoulder/elbow_rom",
    "workspace": "/workspace/machine",
    "workspace_boundary": "/workspace/boundary",
    "workspace_rom": "/workspace/patient",
    "patient": "/patient",
    "patient_shoulder": "/patient/arm/shoulder",
    "reference": "/session/reference",
    "target": "/session/target",
    "trail": "/session/trail",
    "error": "/session/error",
    "status_lamp": "/status/lamp",
    "status_label": "/status/label",
    "ghost": "/playback",
    "ghost_shoulder": "/playback/arm/shoulder",
    "ghost_path": "/playback/path",
    "ghost_target": "/playback/target",
    "ghost_trail": "/playback/trail",
    "ghost_label": "/playback/label",
}


def state_name(code: float | int | None) -> str | None:
    """The state name of a ``state`` channel value (None for NaN / unknown codes)."""
    if code is None or not math.isfinite(code):
        return None
    i = round(code)
    return STATE_NAMES[i] if 0 <= i < len(STATE_NAMES) else None
