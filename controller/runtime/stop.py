"""The protective-stop / e-stop output policy (docs/safety.md, "Stop policy").

Phase 1, HOLD: every valve closed for ``hold_time``. The muscles keep their air mass, so the
antagonist pair keeps its stiffness and holds the arm where it is (no drop, no motion).

Phase 2, VENT: exhaust both couples of each joint with a duty that ramps from 0 to
``vent_max_duty`` over ``vent_ramp_time``. As the pressures fall the arm settles under gravity;
whenever a joint's estimated speed exceeds ``vent_pause_speed`` the vent of that joint pauses
(its valves close, which stiffens it again) until the speed is back under
``vent_resume_speed``. When the sensors are implausible the speed cannot be trusted: the vent
then runs "blind" at ``blind_vent_factor`` x the duty.

The policy is a pure function of (time since the stop, speed estimate, sensor health) plus the
per-joint pause latch, so it is testable without a plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from controller.model import units

__all__ = ["StopConfig", "StopPhase", "StopPolicy"]

FloatArray = npt.NDArray[np.float64]


class StopPhase(StrEnum):
    HOLD = "hold"
    VENT = "vent"


@dataclass(frozen=True, slots=True)
class StopConfig:
    """hold_time s (math.inf: never vent); duties in [0, 1]; speeds rad/s."""

    hold_time: float = 3.0
    vent_ramp_time: float = 5.0
    vent_max_duty: float = 0.3
    vent_pause_speed: float = units.deg(10.0)
    vent_resume_speed: float = units.deg(5.0)
    blind_vent_factor: float = 0.5

    def __post_init__(self) -> None:
        if not self.hold_time >= 0:
            raise ValueError(f"stop hold_time must be >= 0, got {self.hold_time!r}")
        if not (math.isfinite(self.vent_ramp_time) and self.vent_ramp_time > 0):
            raise ValueError("stop vent_ramp_time must be positive")
        if not 0.0 <= self.vent_max_duty <= 1.0:
            raise ValueError("stop vent_max_duty must be in [0, 1]")
        if not 0.0 <= self.blind_vent_factor <= 1.0:
            raise ValueError("stop blind_vent_factor must be in [0, 1]")
        if not 0.0 < self.vent_resume_speed <= self.vent_pause_speed:
            raise ValueError("stop needs 0 < vent_resume_speed <= vent_pause_speed")


class StopPolicy:
    """Valve duties (8,) for a stop that began at ``t0``; one :meth:`duty` call per tick."""

    def __init__(self, config: StopConfig | None = None) -> None:
        self.config = config or StopConfig()
        self.t0 = 0.0
        self.paused = [False, False]
        self.phase = StopPhase.HOLD
        self._out = np.zeros(8)

    def begin(self, t0: float) -> None:
        """A stop starts at ``t0`` (s): back to the HOLD phase."""
        self.t0 = t0
        self.paused = [False, False]
        self.phase = StopPhase.HOLD

    def level(self, t: float) -> float:
        """Exhaust duty of the ramp at time ``t`` (0 during HOLD)."""
        cfg = self.config
        tv = t - self.t0 - cfg.hold_time
        if tv <= 0.0:
            return 0.0
        return cfg.vent_max_duty * min(1.0, tv / cfg.vent_ramp_time)

    def duty(self, t: float, qd: tuple[float, float], sensors_ok: bool = True) -> FloatArray:
        """Duties (8,) for this tick: hold (all closed) then the paced vent. The returned array
        is owned by the policy and overwritten next call."""
        cfg = self.config
        out = self._out
        out.fill(0.0)
        lv = self.level(t)
        if lv <= 0.0:
            self.phase = StopPhase.HOLD
            return out
        self.phase = StopPhase.VENT
        if not sensors_ok:
            lv *= cfg.blind_vent_factor
        for j in (0, 1):
            if sensors_ok:
                s = abs(qd[j])
                if not math.isfinite(s) or s > cfg.vent_pause_speed:
                    self.paused[j] = True
                elif s < cfg.vent_resume_speed:
                    self.paused[j] = False
            else:
                self.paused[j] = False
            if not self.paused[j]:
                out[4 * j + 1] = lv  # exhaust of the flexion couple of joint j
                out[4 * j + 3] = lv  # exhaust of the extension couple of joint j
        return out
