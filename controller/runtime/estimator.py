"""Joint angle and rate from the measured angle: a critically damped alpha-beta filter per joint.

Why not differentiate: the potentiometer is read through a 12-bit ADC (0.166 deg per LSB,
plant-model.md section 5.2) with wiper noise; a one-LSB step differentiated at 500 Hz is
83 deg/s of rate noise, larger than the machine's 60 deg/s speed cap.

The alpha-beta filter is the steady-state Kalman filter of a constant-velocity model::

    predict   x <- x + v dt
    correct   r = z - x;  x <- x + alpha r;  v <- v + (beta / dt) r

With both closed-loop poles at ``p = exp(-2 pi f_c dt)`` (critically damped, no overshoot):
``alpha = 1 - p^2``, ``beta = (1 - p)^2``. It has no steady-state lag on a constant-velocity
ramp (unlike a low-pass filter), so the position estimate stays usable for control.

Non-finite samples are not absorbed: the filter only predicts on that tick and counts the
sample as rejected (the safety supervisor flags the sensor separately).

Units: angles rad, rates rad/s, time s. Scalar Python arithmetic (two joints): cheaper than
numpy for arrays of two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["AlphaBetaEstimator", "EstimatorConfig"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    """cutoff_hz: bandwidth of the filter (both poles at this frequency). 8 Hz is well above
    rehabilitation motion (0.05-1.5 Hz, plant-model.md section 7.3) and low enough to suppress
    quantisation noise in the rate."""

    cutoff_hz: float = 8.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ValueError(f"estimator cutoff_hz must be positive, got {self.cutoff_hz!r}")


class AlphaBetaEstimator:
    """Filtered angle (2,) rad and rate (2,) rad/s from measured angles, one call per tick."""

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        self._x = [0.0, 0.0]
        self._v = [0.0, 0.0]
        self._dt_cached = -1.0
        self._alpha = 0.0
        self._beta = 0.0
        self.initialised = False
        self.rejected = 0
        self.q: FloatArray = np.zeros(2)
        self.qd: FloatArray = np.zeros(2)

    def gains(self, dt: float) -> tuple[float, float]:
        """(alpha, beta) for sample period ``dt`` (s)."""
        if dt != self._dt_cached:
            p = math.exp(-2.0 * math.pi * self.config.cutoff_hz * dt)
            self._alpha = 1.0 - p * p
            self._beta = (1.0 - p) ** 2
            self._dt_cached = dt
        return self._alpha, self._beta

    def reset(self, q: FloatArray | None = None, qd: FloatArray | None = None) -> None:
        """Start from angle ``q`` (2,) and rate ``qd`` (default 0); None waits for a sample."""
        if q is None:
            self.initialised = False
            return
        self._x = [float(q[0]), float(q[1])]
        self._v = [0.0, 0.0] if qd is None else [float(qd[0]), float(qd[1])]
        self.initialised = True
        self._publish()

    def update(self, z: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """Absorb one measurement ``z`` (2,) rad taken ``dt`` s after the previous one.

        Returns (q, qd); the arrays are owned by the estimator and overwritten next tick.
        """
        z0 = float(z[0])
        z1 = float(z[1])
        if not self.initialised:
            if math.isfinite(z0) and math.isfinite(z1):
                self._x = [z0, z1]
                self._v = [0.0, 0.0]
                self.initialised = True
            else:
                self.rejected += 1
            self._publish()
            return self.q, self.qd
        if not (dt > 0.0 and math.isfinite(dt)):
            self.rejected += 1
            return self.q, self.qd
        alpha, beta = self.gains(dt)
        k = beta / dt
        x, v = self._x, self._v
        for i, zi in ((0, z0), (1, z1)):
            xp = x[i] + v[i] * dt
            if math.isfinite(zi):
                r = zi - xp
                x[i] = xp + alpha * r
                v[i] = v[i] + k * r
            else:
                x[i] = xp
                self.rejected += 1
        self._publish()
        return self.q, self.qd

    def _publish(self) -> None:
        q, qd = self.q, self.qd
        q[0] = self._x[0]
        q[1] = self._x[1]
        qd[0] = self._v[0]
        qd[1] = self._v[1]
