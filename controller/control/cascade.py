"""Torque cascade shared by the model-based controllers (fuzzy-pd, gpc, pid in cascade mode).

One tick::

    tau_ff  = Feedforward(q_ref, qd_ref, qdd_ref)          robot + the PROFILED patient's arm
    tau_fb  = law(e, e_dot, ...)                            the controller proper (per joint)
    p_des   = ApproxMuscleModel.pressures(q_ref, tau_ff + tau_fb, stiffness)   (4,) Pa
    p       = measured couple pressures if the hardware has them (and ``inner`` allows),
              else the PressureObserver's open-loop estimate
    u       = PressureLoop.command(p_des, p, q)             (4,) couple commands in [-1, 1]

``stiffness`` (ControlInput.stiffness in [0, 1]) raises the common-mode pressure of both
couples of a joint (co-contraction), which stiffens the joint without changing the torque.
The law is told how far the muscles lag behind the request (model torque at the present
pressures) so it can stop integrating while the valves are still filling or the request is
beyond the muscles' capacity (conditional-integration anti-windup).
"""

from __future__ import annotations

import abc
from typing import Literal

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller, clip_commands
from controller.control.feedforward import Feedforward
from controller.control.muscle_model import ApproxMuscleModel
from controller.control.pressure import PneumaticGuess, PressureLoop, PressureObserver
from controller.model.params import RobotModel
from controller.model.patient import PatientProfile

__all__ = ["CascadeController", "InnerMode", "TorqueLaw", "lagging"]

FloatArray = npt.NDArray[np.float64]
InnerMode = Literal["auto", "measured", "observer"]


class TorqueLaw(abc.ABC):
    """Feedback torque (2,) N m from the joint errors; per-joint state lives here."""

    @abc.abstractmethod
    def reset(self) -> None: ...

    @abc.abstractmethod
    def torque(self, inp: ControlInput, e: FloatArray, ed: FloatArray) -> FloatArray:
        """tau_fb (2,) N m. e = q_ref - q (rad), ed = qd_ref - qd (rad/s)."""

    def saturated(self, excess: FloatArray) -> None:  # noqa: B027 - optional hook
        """Told after each tick how far (2,) N m the actuators lag behind the request: the
        requested torque minus the torque the model gives at the present (measured or
        estimated) pressures. Large while the valves are still filling or emptying, and when
        the request is beyond the muscles' capacity: a law should not integrate then."""


def lagging(e: float, lag: float, band: float) -> bool:
    """True when integrating the error e would push further in the direction in which the
    actuator already lags by more than ``band`` N m (conditional-integration anti-windup)."""
    return abs(lag) > band and e * lag > 0.0


class CascadeController(Controller):
    """Feed-forward + feedback torque -> couple pressures -> inner pressure loop."""

    name = "cascade"

    def __init__(
        self,
        model: RobotModel,
        law: TorqueLaw,
        profile: PatientProfile | None = None,
        *,
        inner: InnerMode = "auto",
        feedforward: bool = True,
        inertia_ff: bool = True,
        p_floor: float = 0.01e6,
        tau_p: float = 0.08,
        hold_band: float = 3000.0,
        hold_band_observer: float = 0.0,
        guess: PneumaticGuess | None = None,
        muscle_gamma: float = 1.0,
        muscle_k_el: float = 1.5,
        lead: float = 0.0,
    ) -> None:
        if inner not in ("auto", "measured", "observer"):
            raise ValueError(f"inner must be 'auto', 'measured' or 'observer', got {inner!r}")
        if not 0.0 <= p_floor <= model.max_pressure / 2:
            raise ValueError(f"p_floor must be in [0, max_pressure / 2] Pa, got {p_floor!r}")
        self.model = model
        self.law = law
        self.inner = inner
        self.use_ff = feedforward
        self.ff = Feedforward(model, profile, inertia=inertia_ff)
        self.muscles = ApproxMuscleModel.from_robot(model, gamma=muscle_gamma, k_el=muscle_k_el)
        g = guess or PneumaticGuess(supply=model.max_pressure)
        self.observer = PressureObserver(model, g)
        self.loop = PressureLoop(model, g, tau_p=tau_p, hold_band=hold_band)
        self.hold_band = hold_band
        self.hold_band_observer = hold_band_observer
        self.p_floor = p_floor
        if not (0.0 <= lead <= 2.0):
            raise ValueError(f"lead must be in [0, 2] s, got {lead!r}")
        self.lead = lead
        self._u = np.zeros(4)
        self._started = False
        # Last tick's internals, for telemetry and tests.
        self.last_tau_ff = np.zeros(2)
        self.last_tau_fb = np.zeros(2)
        self.last_p_des = np.zeros(4)
        self.last_p = np.zeros(4)

    def reset(self, q: FloatArray) -> None:
        """Forget the feedback state. Without pressure sensors the observer starts from the
        pressures the model says hold the arm at rest at q (the arm is assumed at rest when a
        controller is started)."""
        self.law.reset()
        qa = np.asarray(q, dtype=np.float64)
        tau0 = self.ff.gravity(qa) if self.use_ff else np.zeros(2)
        p0, _ = self.muscles.pressures(qa, tau0, 0.0, self.p_floor)
        self.observer.reset(qa, p0)
        self._u = np.zeros(4)
        self._started = False

    def _pressures(self, inp: ControlInput) -> FloatArray:
        """Present couple pressures (4,) Pa: measured, or the observer's estimate. Sets the
        inner loop's hold band: with noisy measurements a band keeps the valves quiet; on the
        noise-free estimate none is needed."""
        meas = inp.pressure
        self.loop.hold_band = self.hold_band_observer
        if self.inner == "measured" and meas is None:
            raise ValueError("inner='measured' but the hardware reports no pressures")
        if meas is not None and self.inner != "observer" and np.all(np.isfinite(meas)):
            p = np.asarray(meas, dtype=np.float64)
            self.observer.p = p.copy()  # keep the estimate synchronised
            self.loop.hold_band = self.hold_band
            return p
        if self._started:
            return self.observer.predict(self._u, inp.q, inp.dt)
        return self.observer.p.copy()

    def update(self, inp: ControlInput) -> FloatArray:
        p = self._pressures(inp)
        self._started = True
        e = inp.q_ref - inp.q
        ed = inp.qd_ref - inp.qd
        # Preview: the pressures take time to change (the valves are flow-limited), so the
        # feed-forward and the pressure targets are those of the reference ``lead`` s ahead.
        q_ff, qd_ff = inp.q_ref, inp.qd_ref
        if self.lead > 0.0:
            q_ff = inp.q_ref + self.lead * (inp.qd_ref + 0.5 * self.lead * inp.qdd_ref)
            qd_ff = inp.qd_ref + self.lead * inp.qdd_ref
        tau_ff = self.ff.torque(q_ff, qd_ff, inp.qdd_ref) if self.use_ff else np.zeros(2)
        tau_fb = self.law.torque(inp, e, ed)
        tau = tau_ff + tau_fb
        # Pressures for the REFERENCE pose: computing them at the measured pose would cancel
        # the muscles' own spring (and more, where the model's spring is stiffer than the
        # plant's), a positive feedback that can run the joint to its stop.
        p_des, _ = self.muscles.pressures(q_ff, tau, inp.stiffness, self.p_floor)
        self.law.saturated(tau - self.muscles.torques(q_ff, p))
        u = clip_commands(self.loop.command(p_des, p, inp.q))
        self._u = u
        self.last_tau_ff, self.last_tau_fb, self.last_p_des, self.last_p = tau_ff, tau_fb, p_des, p
        return u
