"""Force of one couple of straight-fibre muscles (plant-model.md sections 2.2, 2.3).

Per muscle, at contraction x (m), gauge pressure p (Pa), contraction rate xd (m/s) and
hysteresis state z:

    F = max(0, eta A_g(x) (p - p_el(x))) - F_c(p) z - c_v xd  [+ k_f (-x) for x < 0],  F >= 0
    p_el(x) = P_th + (P_max - P_th) (max(x, 0) / x_max)^m
    F_c(p) = mu_h eta A_g(x) max(p, 0)

The friction/hysteresis term is a Dahl model (plant-model section 8 lists "optional hysteresis
state z_j"): dz/dx = (1 - z sign(dx)) / delta, so the force-length loop has a half-width
F_c (the Coulomb-like, rate-independent loop of section 2.1) and, unlike tanh(xd / v_s), a
standing muscle holds a force imbalance below F_c (pre-sliding displacement ~ delta) instead of
creeping. :func:`dahl_update` integrates z exactly for a displacement step. The belt cannot
push: the total is clamped at 0. The couple force is ``muscles`` times the muscle force; the
couple volume is ``muscles`` V(x) + V_dead.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.plant._jit import njit
from controller.plant.geometry import hermite_va
from controller.plant.layout import (
    P_CV,
    P_ETA,
    P_KF,
    P_MUH,
    P_NMC,
    P_PEXP,
    P_PMAX,
    P_PTH,
    P_TDX,
    P_TN,
    P_TX0,
    P_VDEAD,
    P_XMAX,
)

__all__ = ["couple_force", "couple_volume", "dahl_update", "elastic_pressure"]

Arr = npt.NDArray[np.float64]


@njit
def elastic_pressure(pr: Arr, c: int, x: float) -> float:
    """Bladder pressure p_el(x) (Pa) of couple c's muscles at contraction x (m)."""
    xe = max(x, 0.0) / pr[P_XMAX + c]
    pth: float = pr[P_PTH + c]
    m: float = pr[P_PEXP + c]
    out: float = pth + (pr[P_PMAX + c] - pth) * (xe * xe if m == 2.0 else xe**m)
    return out


@njit
def couple_volume(pr: Arr, tab: Arr, c: int, x: float) -> tuple[float, float]:
    """(couple volume m^3 incl. dead volume, one muscle's A_g m^2) at contraction x (m)."""
    v, a = hermite_va(tab, 2 * c, pr[P_TX0 + c], pr[P_TDX + c], int(pr[P_TN + c]), x)
    vc: float = pr[P_NMC] * v + pr[P_VDEAD + c]
    return vc, a


@njit
def couple_force(
    pr: Arr, c: int, x: float, xd: float, p_gauge: float, z: float, area: float
) -> float:
    """Couple force on the belt (N) of couple c at contraction x (m), contraction rate xd
    (m/s), gauge pressure (Pa) and Dahl state z; ``area`` is one muscle's A_g(x) (m^2, from
    :func:`couple_volume`)."""
    ea: float = pr[P_ETA + c] * area
    f = ea * (p_gauge - elastic_pressure(pr, c, x))
    if f < 0.0:
        f = 0.0
    f -= pr[P_MUH + c] * ea * max(p_gauge, 0.0) * z + pr[P_CV + c] * xd
    if x < 0.0:
        f -= pr[P_KF + c] * x
    if f < 0.0:
        f = 0.0
    fc: float = pr[P_NMC] * f
    return fc


@njit
def dahl_update(z: float, dx: float, delta: float) -> float:
    """Dahl state after a contraction step dx (m): exact solution of dz/dx = (1 - z s)/delta
    for constant s = sign(dx)."""
    if dx == 0.0:
        return z
    s = 1.0 if dx > 0.0 else -1.0
    return s + (z - s) * math.exp(-abs(dx) / delta)
