"""Faults the twin can inject (plant-model.md section 6.3 "other disturbances"), each from a
start time ``at`` (s of simulated time):

- :class:`ValveStuck`: valve k's spool stuck fully open or closed whatever the coil does;
- :class:`SensorDropout`: joint j's wiper open: the DAQ reads 0 V;
- :class:`SensorJump`: joint j's potentiometer shaft slips by ``offset`` rad (a step);
- :class:`SupplyLoss`: the supply pressure decays to atmospheric (time constant from the
  twin file);
- :class:`DeviceLost`: the DAQ disappears: ``read``/``write`` raise HardwareFault as the real
  driver would (the valves, normally closed, lose power: they close).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from controller.plant import layout as lay

__all__ = [
    "DeviceLost",
    "Fault",
    "SensorDropout",
    "SensorJump",
    "SupplyLoss",
    "ValveStuck",
    "fault_array",
]


def _check_time(at: float) -> None:
    if not isinstance(at, int | float) or not math.isfinite(at) or at < 0.0:
        raise ValueError(f"fault start time must be a finite time >= 0 s, got {at!r}")


def _check_index(name: str, value: int, n: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < n:
        raise ValueError(f"{name} must be an int in 0..{n - 1}, got {value!r}")


@dataclass(frozen=True, slots=True)
class ValveStuck:
    valve: int  # 0..7 (2c supply, 2c+1 exhaust of couple c)
    mode: Literal["open", "closed"]
    at: float = 0.0

    def __post_init__(self) -> None:
        _check_index("valve", self.valve, 8)
        if self.mode not in ("open", "closed"):
            raise ValueError(f"mode must be 'open' or 'closed', got {self.mode!r}")
        _check_time(self.at)


@dataclass(frozen=True, slots=True)
class SensorDropout:
    joint: int  # 0 shoulder, 1 elbow
    at: float = 0.0

    def __post_init__(self) -> None:
        _check_index("joint", self.joint, 2)
        _check_time(self.at)


@dataclass(frozen=True, slots=True)
class SensorJump:
    joint: int
    offset: float  # rad of shaft angle
    at: float = 0.0

    def __post_init__(self) -> None:
        _check_index("joint", self.joint, 2)
        if not math.isfinite(self.offset):
            raise ValueError(f"offset must be finite (rad), got {self.offset!r}")
        _check_time(self.at)


@dataclass(frozen=True, slots=True)
class SupplyLoss:
    at: float = 0.0

    def __post_init__(self) -> None:
        _check_time(self.at)


@dataclass(frozen=True, slots=True)
class DeviceLost:
    at: float = 0.0

    def __post_init__(self) -> None:
        _check_time(self.at)


Fault = ValveStuck | SensorDropout | SensorJump | SupplyLoss | DeviceLost


def fault_array(faults: list[Fault]) -> npt.NDArray[np.float64]:
    """The kernels' fault array (layout F_*); later faults on the same item win."""
    f = np.zeros(lay.F_SIZE)
    f[lay.F_VT : lay.F_VT + 8] = math.inf
    f[lay.F_SUPT] = math.inf
    f[lay.F_DROPT : lay.F_DROPT + 2] = math.inf
    f[lay.F_JUMPT : lay.F_JUMPT + 2] = math.inf
    for x in faults:
        if isinstance(x, ValveStuck):
            f[lay.F_VMODE + x.valve] = 1.0 if x.mode == "open" else 2.0
            f[lay.F_VT + x.valve] = x.at
        elif isinstance(x, SensorDropout):
            f[lay.F_DROPT + x.joint] = x.at
        elif isinstance(x, SensorJump):
            f[lay.F_JUMPT + x.joint] = x.at
            f[lay.F_JUMP + x.joint] = x.offset
        elif isinstance(x, SupplyLoss):
            f[lay.F_SUPT] = min(f[lay.F_SUPT], x.at)
    return f
