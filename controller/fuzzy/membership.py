"""Membership functions of linguistic terms.

Every function maps a crisp value (in the variable's SI unit) to a degree in [0, 1]:

- :class:`Triangle` ``(a, b, c)``, :class:`Trapezoid` ``(a, b, c, d)``, :class:`ShoulderLeft`
  ``(c, d)`` (1 up to c, falling to 0 at d, 1 for every value below c) and :class:`ShoulderRight`
  ``(a, b)`` are piecewise linear (:class:`PiecewiseLinear`). Coincident points give vertical
  edges (``Triangle(-1, -1, -2/3)`` is a right-angled triangle); the sets are closed, so the
  value on a vertical edge is the upper one (1 at the peak).
- :class:`Gaussian` ``(mean, sigma)`` and the generalised :class:`Bell` ``(width, slope, center)``,
  ``1 / (1 + |(x - center) / width| ** (2 slope))`` (scikit-fuzzy's ``gbellmf(x, a, b, c)``), are
  smooth.

Scalar calls (``mu``) are pure Python (the control loop never calls them: it uses the compiled
table, see :mod:`controller.fuzzy.compiled`); ``mu_array`` is the numpy version, shape-preserving.
"""

from __future__ import annotations

import abc
import itertools
import math

import numpy as np
import numpy.typing as npt

from controller.fuzzy.errors import FuzzyDefinitionError

__all__ = [
    "Bell",
    "Gaussian",
    "MembershipFunction",
    "PiecewiseLinear",
    "ShoulderLeft",
    "ShoulderRight",
    "Trapezoid",
    "Triangle",
]

FloatArray = npt.NDArray[np.float64]


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise FuzzyDefinitionError(f"{name}: parameter {v!r} is not a finite number")


class MembershipFunction(abc.ABC):
    """A membership function of one crisp variable. Immutable."""

    shape: str = "abstract"
    piecewise_linear: bool = False

    @abc.abstractmethod
    def mu(self, x: float) -> float:
        """Degree of membership of the scalar ``x`` (pure Python float in, float out)."""

    @abc.abstractmethod
    def mu_array(self, x: FloatArray) -> FloatArray:
        """Degree of membership of every element of ``x`` (any shape)."""

    @abc.abstractmethod
    def points(self) -> tuple[float, ...]:
        """The finite defining abscissae (corners, or the centre of a smooth set)."""

    @abc.abstractmethod
    def params(self) -> dict[str, float | list[float]]:
        """Parameters as written in a rule file (same unit as the variable)."""

    @abc.abstractmethod
    def scaled(self, k: float) -> MembershipFunction:
        """The same set on an axis multiplied by ``k > 0`` (unit conversion)."""

    @abc.abstractmethod
    def level_crossings(self, level: float) -> tuple[float, ...]:
        """Abscissae where the membership equals ``level`` in (0, 1) (the cut's corners)."""

    @abc.abstractmethod
    def hints(self) -> tuple[float, ...]:
        """Abscissae where the shape changes (corners; centre and +-k widths of smooth sets),
        used to seed the quadrature of smooth aggregates."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params()})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MembershipFunction) or type(other) is not type(self):
            return NotImplemented
        return self.params() == other.params()

    def __hash__(self) -> int:
        return hash((type(self).__name__, repr(self.params())))


class PiecewiseLinear(MembershipFunction):
    """Polyline through ``(xs[i], ys[i])``, constant beyond the first and last point.

    ``xs`` non-decreasing (equal neighbours make a vertical edge), ``ys`` in [0, 1].
    """

    piecewise_linear = True
    shape = "polyline"

    def __init__(self, xs: tuple[float, ...], ys: tuple[float, ...]) -> None:
        name = type(self).__name__
        if len(xs) != len(ys) or len(xs) < 2:
            raise FuzzyDefinitionError(f"{name}: needs >= 2 points, got {len(xs)}")
        _finite(name, *xs, *ys)
        if any(b < a for a, b in itertools.pairwise(xs)):
            raise FuzzyDefinitionError(f"{name}: points {list(xs)} must be non-decreasing")
        if any(not 0.0 <= y <= 1.0 for y in ys):
            raise FuzzyDefinitionError(f"{name}: degrees {list(ys)} must lie in [0, 1]")
        self.xs = tuple(float(v) for v in xs)
        self.ys = tuple(float(v) for v in ys)

    def mu(self, x: float) -> float:
        xs, ys = self.xs, self.ys
        if x < xs[0]:
            return ys[0]
        if x > xs[-1]:
            return ys[-1]
        best = 0.0
        for k in range(len(xs) - 1):
            x0 = xs[k]
            x1 = xs[k + 1]
            if x0 <= x <= x1:
                if x1 == x0:
                    v = max(ys[k], ys[k + 1])
                else:
                    v = ys[k] + (ys[k + 1] - ys[k]) * (x - x0) / (x1 - x0)
                if v > best:
                    best = v
        return best

    def mu_array(self, x: FloatArray) -> FloatArray:
        xs, ys = self.xs, self.ys
        x = np.asarray(x, dtype=np.float64)
        out = np.where(x < xs[0], ys[0], np.where(x > xs[-1], ys[-1], 0.0))
        for k in range(len(xs) - 1):
            x0, x1, y0, y1 = xs[k], xs[k + 1], ys[k], ys[k + 1]
            inside = (x >= x0) & (x <= x1)
            if x1 == x0:
                v: FloatArray | float = max(y0, y1)
            else:
                v = y0 + (y1 - y0) * (x - x0) / (x1 - x0)
            out = np.where(inside, np.maximum(out, v), out)
        return np.asarray(out, dtype=np.float64)

    def points(self) -> tuple[float, ...]:
        return self.xs

    def params(self) -> dict[str, float | list[float]]:
        return {"xs": list(self.xs), "ys": list(self.ys)}

    def scaled(self, k: float) -> MembershipFunction:
        return PiecewiseLinear(tuple(k * v for v in self.xs), self.ys)

    def hints(self) -> tuple[float, ...]:
        return self.xs

    def level_crossings(self, level: float) -> tuple[float, ...]:
        out = []
        xs, ys = self.xs, self.ys
        for k in range(len(xs) - 1):
            y0, y1 = ys[k], ys[k + 1]
            if y0 != y1 and min(y0, y1) <= level <= max(y0, y1):
                out.append(xs[k] + (level - y0) * (xs[k + 1] - xs[k]) / (y1 - y0))
        return tuple(out)

    def ramped(self, delta: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The polyline with every vertical edge replaced by a ramp of width ``delta`` laid
        outside the set's core (so strictly increasing abscissae, usable by ``np.interp``).
        The centroid changes by O(delta); the engine uses delta = 1e-12 x universe width."""
        xs, ys = list(self.xs), list(self.ys)
        for k in range(len(xs) - 1):
            if xs[k + 1] == xs[k]:
                if ys[k] < ys[k + 1]:
                    xs[k] -= delta
                else:
                    xs[k + 1] += delta
        if any(b <= a for a, b in itertools.pairwise(xs)):
            raise FuzzyDefinitionError(
                f"{self!r}: two vertical edges closer than {delta:g}; widen the set"
            )
        return tuple(xs), tuple(ys)


class Triangle(PiecewiseLinear):
    """0 at a, 1 at b, 0 at c (a <= b <= c, a < c); 0 outside [a, c]."""

    shape = "triangle"

    def __init__(self, a: float, b: float, c: float) -> None:
        _finite("Triangle", a, b, c)
        if not (a <= b <= c and a < c):
            raise FuzzyDefinitionError(
                f"Triangle points {[a, b, c]} must satisfy a <= b <= c, a < c"
            )
        super().__init__((a, b, c), (0.0, 1.0, 0.0))

    def params(self) -> dict[str, float | list[float]]:
        return {"points": list(self.xs)}

    def scaled(self, k: float) -> MembershipFunction:
        return Triangle(*(k * v for v in self.xs))


class Trapezoid(PiecewiseLinear):
    """0 at a, 1 on [b, c], 0 at d (a <= b <= c <= d, a < d); 0 outside [a, d]."""

    shape = "trapezoid"

    def __init__(self, a: float, b: float, c: float, d: float) -> None:
        _finite("Trapezoid", a, b, c, d)
        if not (a <= b <= c <= d and a < d):
            raise FuzzyDefinitionError(
                f"Trapezoid points {[a, b, c, d]} must satisfy a <= b <= c <= d, a < d"
            )
        super().__init__((a, b, c, d), (0.0, 1.0, 1.0, 0.0))

    def params(self) -> dict[str, float | list[float]]:
        return {"points": list(self.xs)}

    def scaled(self, k: float) -> MembershipFunction:
        return Trapezoid(*(k * v for v in self.xs))


class ShoulderLeft(PiecewiseLinear):
    """1 for x <= c, linear down to 0 at d (c <= d), 0 beyond: an open left shoulder."""

    shape = "shoulder_left"

    def __init__(self, c: float, d: float) -> None:
        _finite("ShoulderLeft", c, d)
        if not c <= d:
            raise FuzzyDefinitionError(f"ShoulderLeft points {[c, d]} must satisfy c <= d")
        super().__init__((c, d), (1.0, 0.0))

    def params(self) -> dict[str, float | list[float]]:
        return {"points": list(self.xs)}

    def scaled(self, k: float) -> MembershipFunction:
        return ShoulderLeft(k * self.xs[0], k * self.xs[1])


class ShoulderRight(PiecewiseLinear):
    """0 for x <= a, linear up to 1 at b (a <= b), 1 beyond: an open right shoulder."""

    shape = "shoulder_right"

    def __init__(self, a: float, b: float) -> None:
        _finite("ShoulderRight", a, b)
        if not a <= b:
            raise FuzzyDefinitionError(f"ShoulderRight points {[a, b]} must satisfy a <= b")
        super().__init__((a, b), (0.0, 1.0))

    def params(self) -> dict[str, float | list[float]]:
        return {"points": list(self.xs)}

    def scaled(self, k: float) -> MembershipFunction:
        return ShoulderRight(k * self.xs[0], k * self.xs[1])


class Gaussian(MembershipFunction):
    """exp(-((x - mean) / sigma)**2 / 2), sigma > 0."""

    shape = "gaussian"

    def __init__(self, mean: float, sigma: float) -> None:
        _finite("Gaussian", mean, sigma)
        if not sigma > 0:
            raise FuzzyDefinitionError(f"Gaussian sigma {sigma!r} must be > 0")
        self.mean = float(mean)
        self.sigma = float(sigma)
        self._k = -0.5 / (self.sigma * self.sigma)

    def mu(self, x: float) -> float:
        d = x - self.mean
        return math.exp(self._k * d * d)

    def mu_array(self, x: FloatArray) -> FloatArray:
        d = np.asarray(x, dtype=np.float64) - self.mean
        return np.asarray(np.exp(self._k * d * d), dtype=np.float64)

    def points(self) -> tuple[float, ...]:
        return (self.mean,)

    def params(self) -> dict[str, float | list[float]]:
        return {"mean": self.mean, "sigma": self.sigma}

    def scaled(self, k: float) -> MembershipFunction:
        return Gaussian(k * self.mean, k * self.sigma)

    def level_crossings(self, level: float) -> tuple[float, ...]:
        if not 0.0 < level < 1.0:
            return (self.mean,) if level == 1.0 else ()
        h = self.sigma * math.sqrt(-2.0 * math.log(level))
        return (self.mean - h, self.mean + h)

    def hints(self) -> tuple[float, ...]:
        return tuple(self.mean + j * self.sigma for j in range(-5, 6))


class Bell(MembershipFunction):
    """Generalised bell 1 / (1 + |(x - center) / width| ** (2 slope)); width, slope > 0."""

    shape = "bell"

    def __init__(self, width: float, slope: float, center: float) -> None:
        _finite("Bell", width, slope, center)
        if not (width > 0 and slope > 0):
            raise FuzzyDefinitionError(f"Bell width {width!r} and slope {slope!r} must be > 0")
        self.width = float(width)
        self.slope = float(slope)
        self.center = float(center)

    def mu(self, x: float) -> float:
        r = abs((x - self.center) / self.width)
        return 1.0 / (1.0 + float(r ** (2.0 * self.slope)))

    def mu_array(self, x: FloatArray) -> FloatArray:
        r = np.abs((np.asarray(x, dtype=np.float64) - self.center) / self.width)
        return np.asarray(1.0 / (1.0 + r ** (2.0 * self.slope)), dtype=np.float64)

    def points(self) -> tuple[float, ...]:
        return (self.center,)

    def params(self) -> dict[str, float | list[float]]:
        return {"width": self.width, "slope": self.slope, "center": self.center}

    def scaled(self, k: float) -> MembershipFunction:
        return Bell(k * self.width, self.slope, k * self.center)

    def level_crossings(self, level: float) -> tuple[float, ...]:
        if not 0.0 < level < 1.0:
            return (self.center,) if level == 1.0 else ()
        h = self.width * (1.0 / level - 1.0) ** (1.0 / (2.0 * self.slope))
        return (self.center - h, self.center + h)

    def hints(self) -> tuple[float, ...]:
        w = self.width
        return tuple(self.center + j * w for j in (-8, -4, -2, -1, -0.5, 0, 0.5, 1, 2, 4, 8))
