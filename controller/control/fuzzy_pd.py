"""``fuzzy-pd``: a two-input fuzzy PD (error, error rate) in the torque cascade.

Per joint (e = q_ref - q rad, e_dot = qd_ref - qd rad/s, from the estimator)::

    y      = F_j(k_e e, k_d e_dot)                 the 2-input rule base (fuzzy_pd.toml), in [-1, 1]
    I     <- I + dt k_i e                           slow integral, frozen while the muscles lag
    tau_fb = tau_max,j y + I                       N m

and the cascade (:mod:`controller.control.cascade`) adds the feed-forward torque (kineto-static
gravity + inertia of the robot and the PROFILED patient's arm), maps the total torque to couple
pressures through the approximate muscle model with the requested co-contraction
(``ControlInput.stiffness``), and runs the inner pressure loop on the measured pressures when
the hardware has sensors, else on the open-loop pressure observer.

The integral is not part of a textbook fuzzy PD: it is there because the feed-forward's muscle
and load models are approximate by design, and a PD alone would leave a steady-state error of
(model error) / (loop stiffness). ``k_i = 0`` switches it off.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput
from controller.control.cascade import TorqueLaw, lagging

__all__ = ["FuzzyPdLaw", "pd_evaluators"]

FloatArray = npt.NDArray[np.float64]
PdEval = Callable[[float, float], float]


def pd_evaluators(rule_file: str | Path = "fuzzy-pd") -> tuple[PdEval, PdEval]:
    """Per joint, ``f(e, e_dot) -> y`` from a two-input rule file (compiled tables)."""
    from controller.fuzzy.config import load_compiled

    systems = load_compiled(rule_file)
    out: list[PdEval] = []
    for joint in ("shoulder", "elbow"):
        if joint not in systems:
            raise ValueError(f"rule file {rule_file!s} has no system for the {joint}")
        c = systems[joint]
        if len(c.input_names) != 2:
            raise ValueError(
                f"fuzzy-pd needs two inputs (error, error rate) per joint; the {joint} system "
                f"of {rule_file!s} has {len(c.input_names)}"
            )
        f = c.scalar(0)
        out.append(f)
    return out[0], out[1]


class FuzzyPdLaw(TorqueLaw):
    """Fuzzy PD + slow integral feedback torque (per joint gains as 2-tuples)."""

    def __init__(
        self,
        tau_max: tuple[float, float],
        k_e: tuple[float, float] = (1.0, 1.0),
        k_d: tuple[float, float] = (1.0, 1.0),
        k_i: tuple[float, float] = (0.0, 0.0),
        i_max: tuple[float, float] = (10.0, 3.0),
        lag_band: tuple[float, float] = (2.0, 0.5),
        rule_file: str | Path = "fuzzy-pd",
    ) -> None:
        for name, vals in (("tau_max", tau_max), ("k_e", k_e), ("k_d", k_d), ("k_i", k_i)):
            if len(vals) != 2 or not all(math.isfinite(v) and v >= 0.0 for v in vals):
                raise ValueError(f"fuzzy-pd {name} must be two finite numbers >= 0, got {vals}")
        self.eval = pd_evaluators(rule_file)
        self.tau_max = tau_max
        self.k_e = k_e
        self.k_d = k_d
        self.k_i = k_i
        self.i_max = i_max
        self.lag_band = lag_band
        self.i = np.zeros(2)
        self._excess = np.zeros(2)

    def reset(self) -> None:
        self.i = np.zeros(2)
        self._excess = np.zeros(2)

    def saturated(self, excess: FloatArray) -> None:
        self._excess = np.asarray(excess, dtype=np.float64).copy()

    def torque(self, inp: ControlInput, e: FloatArray, ed: FloatArray) -> FloatArray:
        out = np.empty(2)
        for j in (0, 1):
            y = self.eval[j](self.k_e[j] * float(e[j]), self.k_d[j] * float(ed[j]))
            ej = float(e[j])
            if not lagging(ej, float(self._excess[j]), self.lag_band[j]):
                i = self.i[j] + inp.dt * self.k_i[j] * ej
                self.i[j] = min(max(i, -self.i_max[j]), self.i_max[j])
            out[j] = self.tau_max[j] * y + self.i[j]
        return out
