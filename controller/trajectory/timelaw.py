"""Time laws s(t): rest-to-rest profiles along a path of length L.

Both laws start and end at rest (zero speed and acceleration) and are evaluated in closed form,
so a trajectory can be sampled at any rate with identical results. Units follow the path: m
for Cartesian paths, rad for joint-space paths; t in s.

- :class:`DoubleS`: the jerk-limited "double S" (7-phase S-curve) of Biagiotti & Melchiorri,
  *Trajectory Planning for Automatic Machines and Robots* (2008) sec. 3.4, with speed <= v,
  acceleration <= a and jerk <= j along the path;
- :class:`MinJerk`: the minimum-jerk quintic s = L (10 u^3 - 15 u^4 + 6 u^5), u = t/T (Flash &
  Hogan 1985), bell-shaped like a human reach.

``scaled(k)`` returns the same law slowed down k times (duration k T): speed scales by 1/k,
acceleration by 1/k^2 and jerk by 1/k^3, which is how the planner fits every limit at once.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
import numpy.typing as npt

__all__ = ["DoubleS", "MinJerk", "TimeLaw"]

FloatArray = npt.NDArray[np.float64]


class TimeLaw(ABC):
    """s(t) on [0, duration]; ``length`` is s at the end."""

    length: float
    duration: float

    @abstractmethod
    def eval(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(s, ds/dt, d2s/dt2, d3s/dt3) at times ``t`` (N,), each (N,). ``t`` is clipped to
        [0, duration]; the derivatives are zero outside."""

    @abstractmethod
    def scaled(self, k: float) -> TimeLaw:
        """The same profile ``k`` times slower (k > 0)."""

    @property
    @abstractmethod
    def breakpoints(self) -> FloatArray:
        """Times (s) where the profile's speed or acceleration peaks or its pieces meet."""


class MinJerk(TimeLaw):
    """Minimum-jerk profile over ``length`` in ``duration`` s. Peak speed 1.875 L/T, peak
    acceleration 5.774 L/T^2, peak jerk 60 L/T^3."""

    def __init__(self, length: float, duration: float) -> None:
        if not (length > 0 and duration > 0 and math.isfinite(duration)):
            raise ValueError(
                f"min-jerk needs length > 0 and duration > 0 (got {length}, {duration})"
            )
        self.length, self.duration = float(length), float(duration)

    def eval(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        t = np.asarray(t, dtype=np.float64)
        inside = (t > 0.0) & (t < self.duration * (1.0 - 1e-12))
        u = np.clip(t / self.duration, 0.0, 1.0)
        big_l, big_t = self.length, self.duration
        s = big_l * u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        sd = big_l / big_t * 30.0 * u * u * (1.0 - u) ** 2
        sdd = big_l / big_t**2 * 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
        sddd = big_l / big_t**3 * 60.0 * (1.0 - 6.0 * u + 6.0 * u * u)
        zero = np.zeros_like(t)
        return (
            s,
            np.where(inside, sd, zero),
            np.where(inside, sdd, zero),
            np.where(inside, sddd, zero),
        )

    def scaled(self, k: float) -> MinJerk:
        return MinJerk(self.length, self.duration * k)

    @property
    def breakpoints(self) -> FloatArray:
        r = math.sqrt(3.0) / 6.0  # acceleration peaks at u = 1/2 -+ sqrt(3)/6
        return self.duration * np.array([0.0, 0.5 - r, 0.5, 0.5 + r, 1.0])


class DoubleS(TimeLaw):
    """Jerk-limited S-curve over ``length`` with speed <= ``v``, acceleration <= ``a`` and
    jerk <= ``j`` (all > 0). Reaches the cruise speed ``v`` when the path is long enough."""

    def __init__(self, length: float, v: float, a: float, j: float) -> None:
        if not (length > 0 and v > 0 and a > 0 and j > 0):
            raise ValueError(
                f"double-S needs positive length, v, a, j (got {length}, {v}, {a}, {j})"
            )
        self.length, self.v, self.a, self.j = float(length), float(v), float(a), float(j)
        big_l = self.length
        if v * j >= a * a:
            tj, ta = a / j, a / j + v / a
        else:
            tj = math.sqrt(v / j)
            ta = 2.0 * tj
        tv = big_l / v - ta
        if tv <= 0.0:
            tv = 0.0
            if big_l >= 2.0 * a**3 / j**2:
                tj = a / j
                ta = tj / 2.0 + math.sqrt((tj / 2.0) ** 2 + big_l / a)
            else:
                tj = (big_l / (2.0 * j)) ** (1.0 / 3.0)
                ta = 2.0 * tj
        durs = np.array([tj, ta - 2 * tj, tj, tv, tj, ta - 2 * tj, tj])
        durs = np.maximum(durs, 0.0)
        jerks = np.array([j, 0.0, -j, 0.0, -j, 0.0, j])
        # Integrate the piecewise-constant jerk exactly to get the state at each phase start.
        t0 = np.concatenate(([0.0], np.cumsum(durs)))
        s0 = np.zeros(8)
        v0 = np.zeros(8)
        a0 = np.zeros(8)
        for i in range(7):
            d, jj = durs[i], jerks[i]
            a0[i + 1] = a0[i] + jj * d
            v0[i + 1] = v0[i] + a0[i] * d + jj * d * d / 2.0
            s0[i + 1] = s0[i] + v0[i] * d + a0[i] * d * d / 2.0 + jj * d**3 / 6.0
        self._scale = big_l / s0[7]  # removes rounding so that s(T) == L exactly
        self._t0, self._s0, self._v0, self._a0, self._j = t0, s0, v0, a0, jerks
        self.duration = float(t0[7])

    def eval(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        i = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, 6)
        d = t - self._t0[i]
        jj, a0, v0, s0 = self._j[i], self._a0[i], self._v0[i], self._s0[i]
        k = self._scale
        s = k * (s0 + v0 * d + a0 * d * d / 2.0 + jj * d**3 / 6.0)
        sd = k * (v0 + a0 * d + jj * d * d / 2.0)
        sdd = k * (a0 + jj * d)
        sddd = k * jj
        at_end = t >= self.duration * (1.0 - 1e-12)
        s = np.where(at_end, self.length, s)
        return s, np.where(at_end, 0.0, sd), np.where(at_end, 0.0, sdd), np.where(at_end, 0.0, sddd)

    def scaled(self, k: float) -> DoubleS:
        return DoubleS(self.length, self.v / k, self.a / k**2, self.j / k**3)

    @property
    def breakpoints(self) -> FloatArray:
        out: FloatArray = self._t0.copy()
        return out
