"""The paper's valve mapping (Durante et al. 2022, section 2.2.2) and the stop commands.

Couple commands ``u`` (4,) are in [-1, 1], couple order of controller.hardware.interface
(0 shoulder-flexion, 1 shoulder-extension, 2 elbow-flexion, 3 elbow-extension). Valve duties
(8,) are in [0, 1]: valve ``2c`` is the supply valve of couple ``c``, ``2c + 1`` its exhaust valve
(docs/conventions.md).

- ``u[c] > 0`` drives the supply valve of couple c at duty ``u[c]`` (the exhaust stays closed);
- ``u[c] < 0`` drives the exhaust valve at duty ``|u[c]|`` (the supply stays closed);
- ``u[c] == 0`` or a non-finite value closes both valves.

So the supply and exhaust valves of one couple are never open together, by construction.

The stop commands used by the safety supervisor:

- :func:`hold_duty`: every valve closed. The muscles keep their air mass, so the antagonist pair
  keeps its stiffness and holds the arm (a pneumatic "brake").
- :func:`vent_duty`: exhaust valves only, at a given duty per couple (the controlled vent of a
  protective stop or e-stop, docs/safety.md).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "N_COUPLES",
    "N_VALVES",
    "couple_to_duty",
    "exhaust_index",
    "hold_duty",
    "paper_mapping",
    "supply_index",
    "vent_duty",
]

FloatArray = npt.NDArray[np.float64]

N_COUPLES = 4
N_VALVES = 8


def supply_index(couple: int) -> int:
    """Valve index of the supply valve of ``couple`` (0..3)."""
    return 2 * couple


def exhaust_index(couple: int) -> int:
    """Valve index of the exhaust valve of ``couple`` (0..3)."""
    return 2 * couple + 1


def _clean(x: float) -> float:
    """Clip to [-1, 1]; NaN and +-inf give 0 (closed)."""
    if x != x or x == _INF or x == -_INF:
        return 0.0
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


_INF = float("inf")


def couple_to_duty(u: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """Valve duties (8,) in [0, 1] for couple commands ``u`` (4,) in [-1, 1].

    Values outside [-1, 1] are clipped; non-finite values close both valves of their couple.
    ``out`` (8,) may be given to avoid an allocation (it is overwritten and returned).
    Raises ValueError if ``u`` does not have shape (4,).
    """
    a = np.asarray(u, dtype=np.float64)
    if a.shape != (N_COUPLES,):
        raise ValueError(f"couple commands must have shape (4,), got {a.shape}")
    if out is None:
        out = np.empty(N_VALVES, dtype=np.float64)
    # scalar Python: for 4 values this is several times cheaper than numpy's ufunc calls
    for c, x in enumerate(a.tolist()):
        x = _clean(x)
        if x > 0.0:
            out[2 * c] = x
            out[2 * c + 1] = 0.0
        elif x < 0.0:
            out[2 * c] = 0.0
            out[2 * c + 1] = -x
        else:
            out[2 * c] = 0.0
            out[2 * c + 1] = 0.0
    return out


def paper_mapping(u_joint: FloatArray) -> FloatArray:
    """Couple commands (4,) from one command per joint (2,) in [-1, 1] (the paper's rule).

    The antagonist couple gets the opposite command: for joint j the flexion couple gets
    ``u_joint[j]`` and the extension couple ``-u_joint[j]``, so when one couple is supplied the
    other is exhausted. Non-finite values give 0 (both couples closed); values are clipped.
    """
    a = np.asarray(u_joint, dtype=np.float64)
    if a.shape != (2,):
        raise ValueError(f"joint commands must have shape (2,), got {a.shape}")
    s, e = a.tolist()
    s = _clean(s) + 0.0
    e = _clean(e) + 0.0
    return np.array([s, 0.0 - s, e, 0.0 - e], dtype=np.float64)


def hold_duty(out: FloatArray | None = None) -> FloatArray:
    """All 8 valves closed (duty 0): the muscles keep their air and hold the arm."""
    if out is None:
        return np.zeros(N_VALVES, dtype=np.float64)
    out.fill(0.0)
    return out


def vent_duty(level: float | FloatArray, out: FloatArray | None = None) -> FloatArray:
    """Exhaust-only duties (8,): exhaust valve of couple c at ``level`` (scalar or (4,)) in
    [0, 1], every supply valve closed. Non-finite or negative levels close the valve."""
    lv = np.broadcast_to(np.asarray(level, dtype=np.float64), (N_COUPLES,))
    lv = np.where(np.isfinite(lv), lv, 0.0)
    if out is None:
        out = np.empty(N_VALVES, dtype=np.float64)
    out[0::2] = 0.0
    out[1::2] = np.clip(lv, 0.0, 1.0)
    return out
