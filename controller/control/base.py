"""The one interface every joint controller implements (paper-fuzzy, fuzzy-pd, pid, gpc ...).

A controller maps the reference and the estimated state to a command per muscle couple in
[-1, 1] (couple order of controller.hardware.interface: shoulder-flexion, shoulder-extension,
elbow-flexion, elbow-extension). ``controller.control.valves.couple_to_duty`` turns those into
the 8 valve duties with the paper's mapping (positive = supply duty, negative = exhaust duty,
never both on one couple). Controllers are pure computation: no I/O, no clocks, no safety logic
(the safety supervisor in controller.runtime owns that).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["ControlInput", "Controller"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ControlInput:
    """Everything a controller may use on one tick. Angles rad, rates rad/s, pressures Pa.

    stiffness: requested co-contraction level in [0, 1] (therapy modes use it; 0 = default).
    """

    t: float
    dt: float
    q_ref: FloatArray  # (2,)
    qd_ref: FloatArray  # (2,)
    qdd_ref: FloatArray  # (2,)
    q: FloatArray  # (2,) estimated (sensor frame)
    qd: FloatArray  # (2,) estimated rate
    pressure: FloatArray | None = None  # (4,) gauge, when the hardware has sensors
    stiffness: float = 0.0


class Controller(abc.ABC):
    """Computes couple commands; selectable per exercise by ``name``."""

    name: str = "abstract"

    @abc.abstractmethod
    def reset(self, q: FloatArray) -> None:
        """Forget internal state (integrators, filters); q is the current position."""

    @abc.abstractmethod
    def update(self, inp: ControlInput) -> FloatArray:
        """Couple commands (4,), each in [-1, 1]."""


def clip_commands(u: FloatArray) -> FloatArray:
    """Clip couple commands to [-1, 1] and replace non-finite values by 0 (valves closed)."""
    u = np.where(np.isfinite(u), u, 0.0)
    return np.clip(u, -1.0, 1.0)
