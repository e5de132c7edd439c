"""Multi-point potentiometer calibration, as a lab would do it, and its use at the hardware edge.

Why: the potentiometers' linearity error (2 % of 340 deg: up to +-6.8 deg, plant-model.md
section 5.1) is smooth and repeatable, so a lookup table measured against an independent
reference removes most of it, while no controller can: it only sees the sensor.

Procedure (:func:`measure_calibration`): the robot is driven, one joint at a time, to a grid of
poses over the joint's range; at each pose, once settled, the mean potentiometer reading over
``average`` seconds is paired with one reading of an EXTERNAL REFERENCE instrument (on the rig:
a digital inclinometer on the link, 0.1 deg resolution; on the twin: :class:`TwinInclinometer`,
which reads the twin's true link angle through the same resolution plus a 0.05 deg RMS
instrument noise). The table maps a sensor reading to the reference angle, piecewise linearly,
with linear extrapolation beyond the end points.

The controller never sees the twin's hidden parameters: it sees the calibrated reading only
(:class:`CalibratedHardware` applies the table to every :class:`SensorReading`, exactly where the
real rig's NI-DAQmx driver applies its per-robot table).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from controller.hardware.interface import (
    HardwareInterface,
    HardwareWrapper,
    SensorReading,
)
from controller.model import units

__all__ = [
    "CalibratedHardware",
    "SensorCalibration",
    "TwinInclinometer",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SensorCalibration:
    """Per joint: sensor readings (K,) rad (strictly increasing) -> reference angles (K,) rad."""

    sensor: tuple[FloatArray, FloatArray]
    reference: tuple[FloatArray, FloatArray]

    def __post_init__(self) -> None:
        for j in (0, 1):
            s, r = self.sensor[j], self.reference[j]
            if s.shape != r.shape or s.ndim != 1 or s.size < 2:
                raise ValueError(f"calibration of joint {j}: need >= 2 matching points")
            if not np.all(np.diff(s) > 0.0):
                raise ValueError(f"calibration of joint {j}: sensor points must increase")

    def apply(self, q: FloatArray) -> FloatArray:
        """Calibrated angles (2,) rad from sensor angles (2,) rad."""
        out = np.empty(2)
        for j in (0, 1):
            out[j] = _interp_extrap(float(q[j]), self.sensor[j], self.reference[j])
        return out

    def to_dict(self) -> dict[str, list[list[float]]]:
        """Degrees, for the robot file / JSON: {joint: [[sensor_deg, reference_deg], ...]}."""
        names = ("shoulder", "elbow")
        return {
            names[j]: [
                [round(units.to_deg(float(s)), 4), round(units.to_deg(float(r)), 4)]
                for s, r in zip(self.sensor[j], self.reference[j], strict=True)
            ]
            for j in (0, 1)
        }

    @classmethod
    def from_pairs(
        cls,
        pairs: tuple[list[tuple[float, float]], list[tuple[float, float]]],
        min_spacing: float = units.deg(1.0),
    ) -> SensorCalibration:
        """From per-joint lists of (sensor rad, reference rad), in any order.

        Points closer than ``min_spacing`` (sensor) to a kept neighbour are merged (averaged):
        two poses the arm could not tell apart (e.g. both against a limit it cannot leave)
        would otherwise make a steep, noise-driven segment. A potentiometer is monotonic, so a
        point whose reference does not increase with the sensor reading is dropped."""
        sens: list[FloatArray] = []
        refs: list[FloatArray] = []
        for j in (0, 1):
            pts = sorted(pairs[j])
            merged: list[list[float]] = []
            for sv, rv in pts:
                if merged and sv - merged[-1][0] / merged[-1][2] < min_spacing:
                    merged[-1][0] += sv
                    merged[-1][1] += rv
                    merged[-1][2] += 1.0
                else:
                    merged.append([sv, rv, 1.0])
            s_list: list[float] = []
            r_list: list[float] = []
            for sv, rv, n in merged:
                sm, rm = sv / n, rv / n
                if r_list and rm <= r_list[-1]:
                    continue
                s_list.append(sm)
                r_list.append(rm)
            if len(s_list) < 2:
                raise ValueError(
                    f"calibration of joint {j}: fewer than 2 distinct poses were reached"
                )
            sens.append(np.array(s_list))
            refs.append(np.array(r_list))
        return cls((sens[0], sens[1]), (refs[0], refs[1]))


#: Slope bounds used beyond the table's ends: a potentiometer's local gain is close to 1 (the
#: 2 % linearity allows a few per cent), so an end segment steeper or flatter than this is noise.
_SLOPE_BOUNDS = (0.8, 1.25)


def _interp_extrap(x: float, xs: FloatArray, ys: FloatArray) -> float:
    """Piecewise-linear inside the table; beyond its ends, the end segment's slope (clamped to
    _SLOPE_BOUNDS)."""
    lo, hi = _SLOPE_BOUNDS
    if x <= xs[0]:
        k = min(max((ys[1] - ys[0]) / (xs[1] - xs[0]), lo), hi)
        return float(ys[0] + k * (x - xs[0]))
    if x >= xs[-1]:
        k = min(max((ys[-1] - ys[-2]) / (xs[-1] - xs[-2]), lo), hi)
        return float(ys[-1] + k * (x - xs[-1]))
    return float(np.interp(x, xs, ys))


class TwinInclinometer:
    """The lab's external angle reference, on the twin: the true link angles (from the twin's
    scoring output, read ONLY during the calibration procedure) through a 0.1 deg display and
    a 0.05 deg RMS instrument noise. The shoulder reads link 1's absolute angle; the elbow is
    the difference of the two links' inclinations, so it carries both instruments' errors."""

    def __init__(
        self,
        true_angles: Callable[[], FloatArray],
        resolution: float = units.deg(0.1),
        noise: float = units.deg(0.05),
        seed: int = 12345,
    ) -> None:
        self._truth = true_angles
        self.resolution = resolution
        self.noise = noise
        self._rng = np.random.default_rng(seed)

    def _incl(self, angle: float) -> float:
        v = angle + self.noise * float(self._rng.standard_normal())
        return round(v / self.resolution) * self.resolution

    def measure(self) -> FloatArray:
        """(theta1, theta2) rad as the two inclinometers give them."""
        q = self._truth()
        a1 = self._incl(float(q[0]))
        a2 = self._incl(float(q[0] + q[1]))
        return np.array([a1, a2 - a1])


class CalibratedHardware(HardwareWrapper):
    """Wraps any hardware and maps each reading's angles through a :class:`SensorCalibration`
    (raw voltages and pressures pass unchanged)."""

    def __init__(self, inner: HardwareInterface, calibration: SensorCalibration) -> None:
        super().__init__(inner)
        self.calibration = calibration

    def read(self, t: float, dt: float) -> SensorReading:
        r = self.inner.read(t, dt)
        q = np.asarray(r.q, dtype=np.float64)
        if not np.all(np.isfinite(q)):
            return r
        return replace(r, q=self.calibration.apply(q))

    def __getattr__(self, name: str) -> object:
        # Everything else (the twin's truth() for scoring, fault injection) passes through.
        if name in ("inner", "calibration"):
            raise AttributeError(name)
        return getattr(self.inner, name)
