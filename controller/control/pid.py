"""PID baseline, per joint, with anti-windup and the derivative on the filtered measurement.

Two structures (option ``mode``):

- ``"direct"`` (default, the baseline): the PID output is the joint command in [-1, 1] mapped
  to the couples like the paper's fuzzy output (flexion couple = v, extension couple = -v).
  Because a valve duty sets the pressure RATE, this loop already integrates: P acts like an
  integral on torque. Gains are per radian of error.
- ``"cascade"``: the PID output is a feedback torque (N m) in the
  :class:`~controller.control.cascade.CascadeController` (feed-forward + muscle model + inner
  pressure loop). Gains are N m per radian.

Discrete law (sample time dt, error e = q_ref - q)::

    y_f   <- y_f + dt / (T_f + dt) (q - y_f)                 filtered measurement
    D     =  Kd (qd_ref - (y_f - y_f,prev) / dt)             derivative on the measurement only
    v     =  Kp e + I + D
    v_sat =  clip(v)
    I     <- I + dt (Ki e + (v_sat - v) / T_t)               back-calculation anti-windup

The integrator is also clamped to +-i_max. In cascade mode the error is not integrated while
the muscles lag behind the requested torque (conditional integration, see
:func:`controller.control.cascade.lagging`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller
from controller.control.cascade import TorqueLaw, lagging
from controller.control.valves import paper_mapping

__all__ = ["PidController", "PidGains", "PidLaw", "PidState"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PidGains:
    """One joint's gains. Units: output per rad, per (rad s), per (rad/s)."""

    kp: float
    ki: float
    kd: float
    t_f: float = 0.02  # derivative filter time constant, s
    t_t: float = 0.2  # anti-windup tracking time constant, s
    u_max: float = 1.0  # output limit (symmetric)
    i_max: float = 1.0  # integrator clamp (symmetric)

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "t_f", "i_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"PID gain {name} must be a finite number >= 0, got {v!r}")
        for name in ("t_t", "u_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"PID parameter {name} must be > 0, got {v!r}")


class PidState:
    """Integrator and derivative filter of one joint."""

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains
        self.i = 0.0
        self.y_f = math.nan
        self.y_prev = math.nan

    def reset(self, y: float = math.nan) -> None:
        self.i = 0.0
        self.y_f = y
        self.y_prev = y

    def step(self, e: float, y: float, yd_ref: float, dt: float, freeze: bool = False) -> float:
        """Output for error e (rad), measurement y (rad), reference rate yd_ref (rad/s).

        ``freeze``: do not integrate the error this tick (the actuator downstream lags)."""
        g = self.gains
        if not math.isfinite(self.y_f):
            self.y_f = y
            self.y_prev = y
        self.y_prev = self.y_f
        self.y_f += dt / (g.t_f + dt) * (y - self.y_f)
        yd = (self.y_f - self.y_prev) / dt if dt > 0.0 else 0.0
        v = g.kp * e + self.i + g.kd * (yd_ref - yd)
        v_sat = min(max(v, -g.u_max), g.u_max)
        back = (v_sat - v) / g.t_t
        self.i += dt * ((0.0 if freeze else g.ki * e) + back)
        self.i = min(max(self.i, -g.i_max), g.i_max)
        return v_sat


class PidController(Controller):
    """``pid`` in direct mode: per-joint PID on the couple command (paper's valve mapping)."""

    name = "pid"

    def __init__(self, shoulder: PidGains, elbow: PidGains) -> None:
        self.states = (PidState(shoulder), PidState(elbow))

    def reset(self, q: FloatArray) -> None:
        for j, s in enumerate(self.states):
            s.reset(float(q[j]))

    def update(self, inp: ControlInput) -> FloatArray:
        v = np.empty(2)
        for j, s in enumerate(self.states):
            v[j] = s.step(
                float(inp.q_ref[j] - inp.q[j]), float(inp.q[j]), float(inp.qd_ref[j]), inp.dt
            )
        return paper_mapping(v)


class PidLaw(TorqueLaw):
    """PID feedback torque for the cascade (gains in N m per rad)."""

    def __init__(
        self, shoulder: PidGains, elbow: PidGains, lag_band: tuple[float, float] = (2.0, 0.5)
    ) -> None:
        self.states = (PidState(shoulder), PidState(elbow))
        self.lag_band = lag_band
        self._excess = np.zeros(2)

    def reset(self) -> None:
        for s in self.states:
            s.reset()
        self._excess = np.zeros(2)

    def torque(self, inp: ControlInput, e: FloatArray, ed: FloatArray) -> FloatArray:
        out = np.empty(2)
        for j, s in enumerate(self.states):
            ej = float(e[j])
            freeze = lagging(ej, float(self._excess[j]), self.lag_band[j])
            out[j] = s.step(ej, float(inp.q[j]), float(inp.qd_ref[j]), inp.dt, freeze)
        return out

    def saturated(self, excess: FloatArray) -> None:
        self._excess = np.asarray(excess, dtype=np.float64).copy()
