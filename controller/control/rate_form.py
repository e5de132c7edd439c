"""Rate form for hardware WITHOUT pressure sensors: the valve duty is the pressure rate.

A valve duty sets the RATE of a couple's pressure, so a law that drives the valves with a PD of
the position error acts on the joint torque like a PI: no separate integrator is needed (the
paper's controller is the P-only case). Without pressure sensors, an absolute pressure estimate
(:class:`~controller.control.pressure.PressureObserver`) drifts with every valve-model error,
and a torque cascade built on it inherits that drift as a torque error; the rate form uses the
model only for INCREMENTS:

    p_ff(t) = ApproxMuscleModel.pressures(q_ref(t + lead), tau_ff(t + lead), stiffness)
    Q      += p_ff(t) - p_ff(t - dt)          pressure still to be delivered per couple, Pa
    u_ff    = valve-model inverse of Q / t_q  (flow at the estimated pressure), Q -= delivered
    u_fb    = +-g F(k_e e, k_d e_dot)          flexion +, extension - (the paper's mirror)
    u       = clip(u_ff + dead-zone-compensated u_fb)

A wrong valve or muscle model changes how much of an increment arrives, never accumulates:
the position feedback integrates whatever is missing. The pressure estimate only sets the
flow-inversion gain (and is clipped to [0, supply]).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller, clip_commands
from controller.control.feedforward import Feedforward
from controller.control.muscle_model import ApproxMuscleModel
from controller.control.pressure import PneumaticGuess, PressureObserver, _Pneumatics
from controller.model.params import RobotModel
from controller.model.patient import PatientProfile

__all__ = ["RateFormController", "RateLaw"]

FloatArray = npt.NDArray[np.float64]
JointLaw = Callable[[int, float, float], float]


class RateLaw:
    """A whole-tick feedback law for the rate form: ``__call__(inp) -> (2,)`` joint commands
    in [-1, 1] (flexion couple +v, extension couple -v); ``reset()`` forgets its state."""

    def reset(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def __call__(self, inp: ControlInput) -> FloatArray:  # pragma: no cover - interface
        raise NotImplementedError


class RateFormController(Controller):
    """Position feedback on the valve duty + pressure-increment feed-forward.

    ``law(j, e, e_dot) -> v`` in [-1, 1] is the per-joint feedback (the flexion couple gets
    +v, the extension couple -v), or a :class:`RateLaw` that sees the whole tick. ``gain``
    (per joint) scales it; ``min_duty`` is the duty at which a valve starts to pass air
    (dead-zone compensation of the feedback, applied only when |e| > ``e_deadband`` rad so the
    valves rest at the target).
    """

    name = "rate-form"

    def __init__(
        self,
        model: RobotModel,
        law: JointLaw | RateLaw,
        profile: PatientProfile | None = None,
        *,
        gain: tuple[float, float] = (1.0, 1.0),
        feedforward: bool = True,
        inertia_ff: bool = True,
        lead: float = 0.3,
        t_q: float = 0.05,
        p_floor: float = 0.01e6,
        min_duty: float = 0.05,
        e_deadband: float = math.radians(0.15),
        guess: PneumaticGuess | None = None,
        muscle_gamma: float = 1.0,
        muscle_k_el: float = 1.5,
    ) -> None:
        for name, v, lo, hi in (
            ("lead", lead, 0.0, 2.0),
            ("t_q", t_q, 1e-3, 2.0),
            ("min_duty", min_duty, 0.0, 0.5),
            ("e_deadband", e_deadband, 0.0, 0.2),
        ):
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {v!r}")
        self.model = model
        self.law = law
        self.gain = gain
        self.use_ff = feedforward
        self.ff = Feedforward(model, profile, inertia=inertia_ff)
        self.muscles = ApproxMuscleModel.from_robot(model, gamma=muscle_gamma, k_el=muscle_k_el)
        g = guess or PneumaticGuess(supply=model.max_pressure)
        self._pn = _Pneumatics(model, g)
        self.observer = PressureObserver(model, g)
        self.lead = lead
        self.t_q = t_q
        self.p_floor = p_floor
        self.min_duty = min_duty
        self.e_deadband = e_deadband
        self.queue = np.zeros(4)
        self._p_ff_prev: FloatArray | None = None
        self._u = np.zeros(4)
        self._started = False
        self.last_p_ff = np.zeros(4)
        self.last_u_fb = np.zeros(4)

    def reset(self, q: FloatArray) -> None:
        qa = np.asarray(q, dtype=np.float64)
        tau0 = self.ff.gravity(qa) if self.use_ff else np.zeros(2)
        p0, _ = self.muscles.pressures(qa, tau0, 0.0, self.p_floor)
        self.observer.reset(qa, p0)
        if isinstance(self.law, RateLaw):
            self.law.reset()
        self.queue = np.zeros(4)
        self._p_ff_prev = None
        self._u = np.zeros(4)
        self._started = False

    def _p_ff(self, inp: ControlInput) -> FloatArray:
        q_ff, qd_ff = inp.q_ref, inp.qd_ref
        if self.lead > 0.0:
            q_ff = inp.q_ref + self.lead * (inp.qd_ref + 0.5 * self.lead * inp.qdd_ref)
            qd_ff = inp.qd_ref + self.lead * inp.qdd_ref
        tau = self.ff.torque(q_ff, qd_ff, inp.qdd_ref)
        p, _ = self.muscles.pressures(q_ff, tau, inp.stiffness, self.p_floor)
        return p

    def update(self, inp: ControlInput) -> FloatArray:
        # present pressures: measured when available, else the (drifting) estimate
        if inp.pressure is not None and np.all(np.isfinite(inp.pressure)):
            p = np.asarray(inp.pressure, dtype=np.float64)
            self.observer.p = p.copy()
        elif self._started:
            p = self.observer.predict(self._u, inp.q, inp.dt)
        else:
            p = self.observer.p.copy()
        self._started = True
        u_ff = np.zeros(4)
        if self.use_ff:
            p_ff = self._p_ff(inp)
            if self._p_ff_prev is not None:
                self.queue += p_ff - self._p_ff_prev
            self._p_ff_prev = p_ff
            self.last_p_ff = p_ff
            u_ff = self._deliver(p, inp.q, inp.dt)
        u_fb = np.zeros(4)
        whole = self.law(inp) if isinstance(self.law, RateLaw) else None
        for j in (0, 1):
            e = float(inp.q_ref[j] - inp.q[j])
            if whole is not None:
                v = self.gain[j] * float(whole[j])
            else:
                assert not isinstance(self.law, RateLaw)
                v = self.gain[j] * self.law(j, e, float(inp.qd_ref[j] - inp.qd[j]))
            if v != 0.0 and abs(e) > self.e_deadband:
                v = math.copysign(self.min_duty + (1.0 - self.min_duty) * min(abs(v), 1.0), v)
            u_fb[2 * j] = v
            u_fb[2 * j + 1] = -v
        self.last_u_fb = u_fb
        u = clip_commands(u_ff + u_fb)
        self._u = u
        return u

    def _deliver(self, p: FloatArray, q: FloatArray, dt: float) -> FloatArray:
        """Feed-forward duties that deliver the queued pressure increments; empties the queue
        by the amount the valve model says will arrive this tick."""
        v = self.observer.volumes if self.observer.volumes is not None else self._pn.volumes(q)
        d0 = self._pn.guess.dead_duty
        out = np.zeros(4)
        for c in range(4):
            qc = float(self.queue[c])
            if abs(qc) < 50.0:  # Pa: nothing worth a valve pulse
                continue
            fill, exhaust = self._pn.full_rates(float(p[c]), float(v[c]))
            full = max(fill if qc > 0.0 else exhaust, 1.0)
            want = abs(qc) / self.t_q
            s = min(want / full, 1.0)
            out[c] = math.copysign(d0 + (1.0 - d0) * s, qc)
            delivered = min(s * full * dt, abs(qc))
            self.queue[c] = qc - math.copysign(delivered, qc)
            if (qc > 0.0 and fill < 1.0) or (qc < 0.0 and exhaust < 1.0):
                self.queue[c] = 0.0  # at the supply / at atmosphere: nothing more to deliver
        return out
