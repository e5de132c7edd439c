"""Scores of the paper's experiments, computed from recorded runs (pure functions of arrays).

Definitions (the paper gives none; these are ours, documented in docs/controllers.md):

- ``time_to_target_s``: time from the step until the joint enters the +-tol band (1 deg) around
  the target and STAYS in it until the end of the hold; None when it never settles.
- ``max_abs_error_deg`` of a step / hold: the largest |q_ref - q| over the last
  ``window`` seconds of the hold (the steady part: the paper's "position accuracy").
- ``steady_state_error_deg``: |mean(q_ref - q)| over the last ``ss_window`` seconds.
- ``overshoot_deg``: the largest excursion past the target in the step's direction.
- tracking: ``max_abs_error_deg`` = max |q_ref - q| over the whole trajectory, plus the RMS.
- Cartesian: ``max_abs_error_mm`` = max distance between the reference and the actual handle
  position (forward kinematics of the angles), plus the RMS.

Inputs: times (N,) s, angles (N,) or (N, 2) rad, positions (N, 2) m. Outputs in deg / mm / s.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.kinematics.planar import fk_batch
from controller.model import units

__all__ = [
    "cartesian_errors",
    "hold_errors",
    "step_metrics",
    "time_to_target",
    "tracking_errors",
]

FloatArray = npt.NDArray[np.float64]


def time_to_target(
    t: FloatArray, q: FloatArray, target: float, t_step: float, t_end: float, tol: float
) -> float | None:
    """Seconds after ``t_step`` at which |q - target| <= tol holds until ``t_end``, or None.

    t (N,) s; q (N,) rad; target, tol rad."""
    m = (t >= t_step) & (t <= t_end)
    tt, qq = t[m], q[m]
    if tt.size == 0:
        return None
    outside = np.abs(qq - target) > tol
    if not outside.any():
        return float(tt[0] - t_step)
    last_out = int(np.nonzero(outside)[0][-1])
    if last_out == tt.size - 1:
        return None
    return float(tt[last_out + 1] - t_step)


def step_metrics(
    t: FloatArray,
    q: FloatArray,
    target: float,
    start: float,
    t_step: float,
    t_end: float,
    tol: float = units.deg(1.0),
    window: float = 2.0,
    ss_window: float = 1.0,
) -> dict[str, float | None]:
    """Scores of one step of one joint from ``start`` to ``target`` (rad) at ``t_step``,
    held until ``t_end`` (s). Returns deg / s values (see the module docstring)."""
    ttt = time_to_target(t, q, target, t_step, t_end, tol)
    out = hold_errors(t, q, np.full_like(q, target), t_end, window, ss_window)
    m = (t >= t_step) & (t <= t_end)
    direction = math.copysign(1.0, target - start)
    over = float(np.max(direction * (q[m] - target))) if m.any() else 0.0
    return {
        "time_to_target_s": ttt,
        "max_abs_error_deg": out["max_abs_error_deg"],
        "steady_state_error_deg": out["steady_state_error_deg"],
        "overshoot_deg": max(0.0, units.to_deg(over)),
    }


def hold_errors(
    t: FloatArray,
    q: FloatArray,
    q_ref: FloatArray,
    t_end: float,
    window: float = 2.0,
    ss_window: float = 1.0,
) -> dict[str, float | None]:
    """Max |error| over the last ``window`` s before ``t_end`` and |mean error| over the last
    ``ss_window`` s, deg. q and q_ref (N,) rad."""
    e = q_ref - q
    w = (t > t_end - window) & (t <= t_end)
    s = (t > t_end - ss_window) & (t <= t_end)
    return {
        "max_abs_error_deg": units.to_deg(float(np.max(np.abs(e[w])))) if w.any() else None,
        "steady_state_error_deg": units.to_deg(float(abs(np.mean(e[s])))) if s.any() else None,
    }


def tracking_errors(
    t: FloatArray, q: FloatArray, q_ref: FloatArray, t0: float, t1: float
) -> dict[str, float]:
    """Max and RMS |q_ref - q| (deg) over [t0, t1] s of one joint (q, q_ref (N,) rad)."""
    m = (t >= t0) & (t <= t1)
    e = np.abs(q_ref[m] - q[m])
    return {
        "max_abs_error_deg": units.to_deg(float(np.max(e))),
        "rms_error_deg": units.to_deg(float(np.sqrt(np.mean(e * e)))),
    }


def cartesian_errors(
    t: FloatArray, q: FloatArray, p_ref: FloatArray, l1: float, l2: float, t0: float, t1: float
) -> dict[str, float]:
    """Max and RMS handle position error (mm) over [t0, t1] s: q (N, 2) rad -> fk vs p_ref
    (N, 2) m."""
    m = (t >= t0) & (t <= t1)
    p = fk_batch(q[m], l1, l2)
    d = np.linalg.norm(p - p_ref[m], axis=1)
    return {
        "max_abs_error_mm": units.to_mm(float(np.max(d))),
        "rms_error_mm": units.to_mm(float(np.sqrt(np.mean(d * d)))),
    }
