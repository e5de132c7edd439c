"""Inner pressure loop and a model-based pressure observer, per muscle couple.

Both use the controller's OWN rough guess of the pneumatics (:class:`PneumaticGuess`): a valve
sonic conductance and critical ratio of the right order for a small fast on/off valve, a duty
dead zone for the PWM lost time, a polytropic exponent, and a muscle volume from the published
geometry (Table 2: length, rest and maximum diameter) with Kepler's barrel formula. None of it is
read from the digital twin.

Flow through an open valve (ISO 6358, the standard form; plant-model.md section 3.1):

    q_m = s C rho0 p_up,abs phi(p_dn / p_up),  phi = 1 if r <= b else sqrt(1 - ((r - b)/(1 - b))^2)

with s the time-averaged opening of the PWM valve, s = max(0, |u| - d0) / (1 - d0) for a couple
command u (positive: supply valve, negative: exhaust valve). Pressure of one couple (gauge p,
absolute P = p + p_atm, volume V of all its muscles):

    dp/dt = (n R T / V) (q_in - q_out) - n P / V dV/dt

:class:`PressureObserver` integrates this open loop from the commands the controller sent (used
when the hardware has no pressure sensors). :class:`PressureLoop` inverts it: it asks for the
pressure rate (p_des - p) / tau_p, divides by the rate a fully open valve would give now, and
adds the dead zone back, with a small hold band in which both valves stay closed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.control.muscle_model import ApproxMuscleModel
from controller.model.params import MuscleSpec, RobotModel

__all__ = ["PneumaticGuess", "PressureLoop", "PressureObserver", "couple_volumes"]

FloatArray = npt.NDArray[np.float64]

P_ATM = 101_325.0  # Pa
R_AIR = 287.0  # J/(kg K)
RHO0 = 1.185  # kg/m^3 at the ANR reference state (20 degC, 100 kPa)


@dataclass(frozen=True, slots=True)
class PneumaticGuess:
    """The controller's rough pneumatic parameters (SI). Not the twin's: round catalogue-style
    numbers for a small fast solenoid valve and the regulated supply."""

    supply: float = 0.24e6  # gauge Pa (the paper's regulated working pressure)
    conductance: float = 0.5e-8  # m^3/(s Pa) = 0.5 dm^3/(s bar)
    critical_ratio: float = 0.3
    dead_duty: float = 0.05  # duty fraction lost per PWM pulse (about 1 ms of a 20 ms period)
    polytropic: float = 1.2
    temperature: float = 293.0  # K
    dead_volume: float = 15e-6  # m^3 of tubing per couple
    #: per-valve sonic conductances, m^3/(s Pa), in the twin's valve order (couple c: supply
    #: 2 c, exhaust 2 c + 1), e.g. from a commissioning measurement
    #: (:mod:`controller.validation.valve_id`); empty: ``conductance`` for every valve
    valves: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if len(self.valves) not in (0, 8) or not all(
            math.isfinite(c) and 1e-10 <= c <= 1e-6 for c in self.valves
        ):
            raise ValueError(
                "valves must be 8 sonic conductances in [1e-10, 1e-6] m^3/(s Pa) (supply, "
                f"exhaust per couple), got {self.valves!r}"
            )

    def valve_conductance(self, c: int, supply: bool) -> float:
        """Sonic conductance, m^3/(s Pa), of couple c's supply (``supply``) or exhaust valve."""
        if self.valves:
            return float(self.valves[2 * c + (0 if supply else 1)])
        return self.conductance


def _muscle_volume(m: MuscleSpec, x: float) -> float:
    """Approximate volume of one muscle at contraction x (m), m^3: each of the N segments is a
    barrel (Kepler: V = pi h / 12 (2 D^2 + d^2)) of height l_seg - x/N whose bulge diameter grows
    from the rest to the maximum diameter as sqrt(x / x_max)."""
    xr = min(max(x / m.max_contraction, 0.0), 1.0)
    h = m.length / m.segments - x / m.segments
    d0 = m.rest_diameter
    dmax = d0 + (m.max_diameter - d0) * math.sqrt(xr)
    return m.segments * math.pi * h / 12.0 * (2.0 * dmax * dmax + d0 * d0)


def couple_volumes(
    model: RobotModel, muscles: ApproxMuscleModel, q: FloatArray, guess: PneumaticGuess
) -> FloatArray:
    """Volume (4,) m^3 of each couple (all its muscles + dead volume) at q (2,) rad."""
    out = np.empty(4)
    for j, spec in enumerate((model.shoulder_muscle, model.elbow_muscle)):
        xf, xe = muscles.joints[j].contractions(float(q[j]))
        n = model.muscles_per_couple
        out[2 * j] = n * _muscle_volume(spec, xf) + guess.dead_volume
        out[2 * j + 1] = n * _muscle_volume(spec, xe) + guess.dead_volume
    return out


def _phi(r: float, b: float) -> float:
    if r <= b:
        return 1.0
    if r >= 1.0:
        return 0.0
    z = (r - b) / (1.0 - b)
    w = 1.0 - z * z
    return math.sqrt(w if w > 0.0 else 0.0)  # = max(0.0, w), without the builtin's call


class _Pneumatics:
    """Shared rate model: full-open pressure rates and volume terms of the four couples."""

    def __init__(self, model: RobotModel, guess: PneumaticGuess) -> None:
        self.model = model
        self.guess = guess
        self.muscles = ApproxMuscleModel.from_robot(model)
        self._v_prev: FloatArray | None = None

    def volumes(self, q: FloatArray) -> FloatArray:
        return couple_volumes(self.model, self.muscles, q, self.guess)

    def full_rates(self, p: float, v: float, c: int) -> tuple[float, float]:
        """(fill rate, exhaust rate) in Pa/s (both >= 0) of couple c at gauge p with volume v
        and its valve fully open."""
        g = self.guess
        ps = g.supply + P_ATM
        pa = max(p + P_ATM, P_ATM)
        k = g.polytropic * R_AIR * g.temperature / v
        c_in, c_out = g.valve_conductance(c, True), g.valve_conductance(c, False)
        q_in = c_in * RHO0 * ps * _phi(pa / ps, g.critical_ratio) if pa < ps else 0.0
        q_out = c_out * RHO0 * pa * _phi(P_ATM / pa, g.critical_ratio)
        return k * q_in, k * q_out

    def opening(self, u: float) -> float:
        """Time-averaged valve opening for a couple command magnitude |u| in [0, 1]."""
        d0 = self.guess.dead_duty
        return max(0.0, abs(u) - d0) / (1.0 - d0)


class PressureObserver:
    """Open-loop estimate of the four couple pressures (gauge Pa) from the commands sent."""

    def __init__(self, model: RobotModel, guess: PneumaticGuess | None = None) -> None:
        self._pn = _Pneumatics(model, guess or PneumaticGuess())
        self.p = np.zeros(4)
        self._v: FloatArray | None = None

    def reset(self, q: FloatArray, p0: FloatArray | None = None) -> None:
        """Start from pressures p0 (4,) Pa (default: vented, 0) at the joint angles q (2,)."""
        self.p = np.zeros(4) if p0 is None else np.array(p0, dtype=np.float64)
        self._v = self._pn.volumes(q)

    def predict(self, u: FloatArray, q: FloatArray, dt: float) -> FloatArray:
        """Advance the estimate over dt s with the couple commands u (4,) applied during it and
        the joint angles q (2,) rad now; returns the pressures (4,) Pa at the end."""
        v = self._pn.volumes(q)
        v_prev = v if self._v is None else self._v
        g = self._pn.guess
        n_sub = max(1, math.ceil(dt / 0.002))
        h = dt / n_sub
        for c in range(4):
            p = float(self.p[c])
            s = self._pn.opening(float(u[c]))
            dv = (v[c] - v_prev[c]) / n_sub
            for _ in range(n_sub):
                fill, exhaust = self._pn.full_rates(p, v[c], c)
                rate = s * (fill if u[c] > 0.0 else -exhaust)
                p += h * rate - g.polytropic * (p + P_ATM) * dv / v[c]
                p = min(max(p, 0.0), g.supply)
            self.p[c] = p
        self._v = v
        return self.p.copy()

    @property
    def volumes(self) -> FloatArray | None:
        """Couple volumes (4,) m^3 at the last predict/reset, or None before."""
        return self._v


class PressureLoop:
    """Couple commands (4,) in [-1, 1] that drive the couple pressures to p_des.

    tau_p: desired first-order time constant of the pressure response, s.
    hold_band: |p_des - p| below which both valves of the couple stay closed, Pa.
    """

    def __init__(
        self,
        model: RobotModel,
        guess: PneumaticGuess | None = None,
        tau_p: float = 0.04,
        hold_band: float = 1500.0,
    ) -> None:
        if not (tau_p > 0.0 and math.isfinite(tau_p)):
            raise ValueError(f"tau_p must be a positive time in s, got {tau_p!r}")
        if not (hold_band >= 0.0 and math.isfinite(hold_band)):
            raise ValueError(f"hold_band must be a pressure >= 0 Pa, got {hold_band!r}")
        self._pn = _Pneumatics(model, guess or PneumaticGuess())
        self.tau_p = tau_p
        self.hold_band = hold_band

    def command(self, p_des: FloatArray, p: FloatArray, q: FloatArray) -> FloatArray:
        """Couple commands (4,) for the desired pressures p_des (4,) and the present (measured
        or estimated) pressures p (4,), gauge Pa, at joint angles q (2,) rad."""
        v = self._pn.volumes(q)
        d0 = self._pn.guess.dead_duty
        u = np.zeros(4)
        for c in range(4):
            err = float(p_des[c] - p[c])
            if abs(err) <= self.hold_band:
                continue
            fill, exhaust = self._pn.full_rates(float(p[c]), float(v[c]), c)
            want = err / self.tau_p
            full = fill if want > 0.0 else exhaust
            s = min(abs(want) / max(full, 1.0), 1.0)
            u[c] = math.copysign(d0 + (1.0 - d0) * s, want)
        return np.clip(u, -1.0, 1.0)
