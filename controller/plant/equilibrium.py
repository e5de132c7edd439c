"""Static equilibrium: couple pressures that hold the arm still in a pose.

At rest (qd = 0, relaxed hysteresis z = 0, no reflex activation) the belt torque must balance
gravity and the patient's passive torque: r (F_flex - F_ext) = G_i(q) + tau_pass_i(q). The
less loaded couple of each joint is set to ``base_pressure`` (the co-contraction level) and
the other couple's pressure is solved from the force law (controller.plant.muscle). Uses the
PLANT's own parameters: it sets the twin's initial state, it is not a controller model.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.plant import layout as lay
from controller.plant.human import passive_torque
from controller.plant.muscle import couple_volume, elastic_pressure
from controller.plant.pack import Packed

__all__ = ["EquilibriumError", "couple_static_force", "equilibrium_pressures", "gravity_torque"]

Arr = npt.NDArray[np.float64]


class EquilibriumError(ValueError):
    """The pose cannot be held with the available supply pressure (or lies beyond a stop)."""


def gravity_torque(packed: Packed, q: Arr) -> Arr:
    """G(q) (2,), N m: the torque gravity demands at each joint (M qdd + ... + G = tau)."""
    p = packed.p
    g12 = p[lay.P_MB] * p[lay.P_LCB] * p[lay.P_G] * math.cos(q[0] + q[1])
    g0 = (p[lay.P_MA] * p[lay.P_LCA] + p[lay.P_MB] * p[lay.P_L1]) * p[lay.P_G] * math.cos(
        q[0]
    ) + g12
    return np.array([g0, g12])


def _x(p: Arr, c: int, qj: float) -> float:
    return float(p[lay.P_X0 + c] + p[lay.P_XSIGN + c] * p[lay.P_R] * qj)


def couple_static_force(packed: Packed, c: int, x: float, p_gauge: float) -> float:
    """Static couple force (N) at contraction x (m) and gauge pressure (Pa), z = 0, xd = 0."""
    p = packed.p
    _, a = couple_volume(p, packed.tab, c, x)
    f = p[lay.P_ETA + c] * a * (p_gauge - elastic_pressure(p, c, x))
    return float(p[lay.P_NMC] * max(f, 0.0))


def equilibrium_pressures(
    packed: Packed, q: Arr, base_pressure: float = 0.08e6, supply_pressure: float | None = None
) -> Arr:
    """Gauge pressures (4,) Pa, couple order, that hold pose q (rad) still.

    Raises EquilibriumError when a pose lies beyond the end stops or needs more than the
    supply pressure (``supply_pressure`` gauge Pa; default the regulated supply).
    """
    p = packed.p
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (2,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q must be 2 finite angles in rad, got {q!r}")
    if not base_pressure >= 0.0:
        raise ValueError(f"base_pressure must be >= 0 Pa, got {base_pressure!r}")
    ps = supply_pressure if supply_pressure is not None else p[lay.P_PREG] - p[lay.P_PATM]
    need = gravity_torque(packed, q)
    if p[lay.P_HON] > 0.5:
        need = need + np.array([passive_torque(p, i, float(q[i]), 0.0) for i in range(2)])
    out = np.zeros(4)
    r = p[lay.P_R]
    for j in range(2):
        if not p[lay.P_QLO + j] <= q[j] <= p[lay.P_QHI + j]:
            raise EquilibriumError(f"q[{j}] = {q[j]!r} rad lies beyond the end stops")
        f_need = need[j] / r
        heavy, light = (2 * j, 2 * j + 1) if f_need >= 0.0 else (2 * j + 1, 2 * j)
        x_l = _x(p, light, float(q[j]))
        x_h = _x(p, heavy, float(q[j]))
        f_h = couple_static_force(packed, light, x_l, base_pressure) + abs(f_need)
        _, a_h = couple_volume(p, packed.tab, heavy, x_h)
        p_h = f_h / (p[lay.P_NMC] * p[lay.P_ETA + heavy] * a_h) + elastic_pressure(p, heavy, x_h)
        if p_h > ps:
            raise EquilibriumError(
                f"holding q[{j}] = {math.degrees(q[j]):.1f} deg needs {p_h / 1e6:.3f} MPa in"
                f" couple {heavy}, above the {ps / 1e6:.3f} MPa supply"
            )
        out[light] = base_pressure
        out[heavy] = p_h
    return out
