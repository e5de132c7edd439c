"""Lobe geometry of a straight-fibre muscle (plant-model.md section 2.2, [D]) and its tables.

Assumptions: inextensible fibres of length l0 between rings; the rings hold the radius at r0;
each lobe's meridian is a circular arc of half-angle alpha; hoop stiffness neglected.

    R = l0 / (2 alpha),  l = l0 sin(alpha) / alpha,  c = r0 - R cos(alpha)
    V_seg = pi [c^2 l + 2 c R^2 (alpha + sin(alpha) cos(alpha)) + R^2 l - l^3 / 12]
    x = N (l0 - l),      A_g = dV/dx

One muscle of N segments: V(x) = N V_seg, A_g(x) = dV/dx (m^3, m^2; x contraction in m).

The kernels interpolate V and A_g from a uniform table in x with a cubic Hermite patch whose
nodes carry the exact V and dV/dx: the interpolated A_g is the exact derivative of the
interpolated V, so the pneumatic work p dV and the ideal force work p A_g dx agree to rounding
(the energy test relies on it). Below ``x_min`` (numerical guard, 2 mm) and above the last
node (alpha = pi/2) A_g is held and V continues linearly with that slope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.plant._jit import njit

__all__ = [
    "LobeTable",
    "build_table",
    "contraction_of_alpha",
    "hermite_va",
    "lobe_alpha",
    "lobe_area",
    "lobe_volume",
]

FloatArray = npt.NDArray[np.float64]

ALPHA_MAX = math.pi / 2  # lobe half-angle at the last table node
TABLE_NODES = 1024


def _seg_volume(
    alpha: npt.NDArray[np.complex128], l0: float, r0: float
) -> npt.NDArray[np.complex128]:
    big_r = l0 / (2.0 * alpha)
    length = l0 * np.sin(alpha) / alpha
    c = r0 - big_r * np.cos(alpha)
    out: npt.NDArray[np.complex128] = np.pi * (
        c**2 * length
        + 2.0 * c * big_r**2 * (alpha + np.sin(alpha) * np.cos(alpha))
        + big_r**2 * length
        - length**3 / 12.0
    )
    return out


def contraction_of_alpha(alpha: FloatArray, l0: float, segments: int) -> FloatArray:
    """Contraction x (m) of an N-segment muscle at lobe half-angle alpha (rad), shape of alpha."""
    a = np.asarray(alpha, dtype=np.float64)
    return np.asarray(segments * l0 * (1.0 - np.sin(a) / a), dtype=np.float64)


def lobe_alpha(x: FloatArray, l0: float, segments: int) -> FloatArray:
    """Inverse of :func:`contraction_of_alpha` by bisection (alpha in (0, pi/2])."""
    x = np.asarray(x, dtype=np.float64)
    lo = np.full_like(x, 1e-9)
    hi = np.full_like(x, ALPHA_MAX)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        big = contraction_of_alpha(mid, l0, segments) > x
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    return np.asarray(0.5 * (lo + hi), dtype=np.float64)


def lobe_volume(alpha: FloatArray, l0: float, r0: float, segments: int) -> FloatArray:
    """Volume (m^3) of one N-segment muscle at half-angle alpha (closed form, no dead volume)."""
    a = np.asarray(alpha, dtype=np.float64).astype(np.complex128)
    return np.asarray(segments * _seg_volume(a, l0, r0).real, dtype=np.float64)


def lobe_area(alpha: FloatArray, l0: float, r0: float) -> FloatArray:
    """Geometric effective area A_g = dV/dx (m^2) at half-angle alpha, by complex-step
    differentiation of the closed forms (exact to rounding): (dV_seg/da) / (-dl/da)."""
    a = np.asarray(alpha, dtype=np.float64)
    step = 1e-30
    ac = np.asarray(a + 1j * step, dtype=np.complex128)
    dv = _seg_volume(ac, l0, r0).imag / step
    dl = (l0 * np.sin(ac) / ac).imag / step
    return np.asarray(dv / (-dl), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class LobeTable:
    """Uniform table of one muscle: nodes x0 + i dx (m), V (m^3) and A_g (m^2)."""

    x0: float
    dx: float
    volume: FloatArray
    area: FloatArray

    @property
    def x_last(self) -> float:
        return self.x0 + self.dx * (len(self.volume) - 1)


def build_table(
    l0: float, r0: float, segments: int, x_min: float, nodes: int = TABLE_NODES
) -> LobeTable:
    """Table of V and A_g of one muscle (segment fibre length l0, ring radius r0, m) from the
    clamp ``x_min`` (m) to the contraction at alpha = pi/2."""
    x_last = float(contraction_of_alpha(np.array([ALPHA_MAX]), l0, segments)[0])
    if not 0.0 < x_min < x_last:
        raise ValueError(f"x_min = {x_min!r} m must lie in (0, {x_last:.4f}) m")
    xs = np.linspace(x_min, x_last, nodes)
    alpha = lobe_alpha(xs, l0, segments)
    alpha[-1] = ALPHA_MAX
    return LobeTable(
        x0=float(xs[0]),
        dx=float(xs[1] - xs[0]),
        volume=lobe_volume(alpha, l0, r0, segments),
        area=lobe_area(alpha, l0, r0),
    )


@njit
def hermite_va(
    tab: npt.NDArray[np.float64], row: int, x0: float, dx: float, n: int, x: float
) -> tuple[float, float]:
    """(V, A_g) of the muscle whose table is ``tab[row]`` (V) and ``tab[row + 1]`` (A_g) at
    contraction x (m); see the module docstring for the behaviour outside the table."""
    if x <= x0:
        v0: float = tab[row, 0]
        a0: float = tab[row + 1, 0]
        return v0 + a0 * (x - x0), a0
    u = (x - x0) / dx
    j = int(u)
    if j >= n - 1:
        vl: float = tab[row, n - 1]
        al: float = tab[row + 1, n - 1]
        return vl + al * (x - (x0 + dx * (n - 1))), al
    t = u - j
    t2 = t * t
    t3 = t2 * t
    va: float = tab[row, j]
    vb: float = tab[row, j + 1]
    aa: float = tab[row + 1, j] * dx
    ab: float = tab[row + 1, j + 1] * dx
    v = (2 * t3 - 3 * t2 + 1) * va + (t3 - 2 * t2 + t) * aa + (-2 * t3 + 3 * t2) * vb
    v += (t3 - t2) * ab
    dv = (6 * t2 - 6 * t) * va + (3 * t2 - 4 * t + 1) * aa + (-6 * t2 + 6 * t) * vb
    dv += (3 * t2 - 2 * t) * ab
    return v, dv / dx
