"""Closed-loop runs of one reference on one hardware, recorded for scoring.

The tick order is the runtime's: read -> estimate -> control -> (safety) -> write, at a fixed
rate in simulated time. :func:`run_reference` drives the loop directly (read -> alpha-beta
estimator of controller.runtime -> controller -> the paper's valve mapping -> write) so that
validation has no dependency on the runtime's job machinery; the safety supervisor is not in
this path (validation measures the controllers, the runtime's own tests cover safety).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller
from controller.control.valves import couple_to_duty
from controller.hardware.interface import HardwareInterface, ValveCommand
from controller.runtime.estimator import AlphaBetaEstimator, EstimatorConfig
from controller.validation.references import Reference

__all__ = ["ClosedLoop", "Record", "run_reference"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Record:
    """One run. t (N,) s; q_ref, q_sensor (what the controller was given, after any
    calibration), q_est (filtered), q_true (hidden truth; NaN without it): (N, 2) rad;
    u (N, 4) couple commands; pressure (N, 4) Pa measured (NaN without sensors)."""

    reference: Reference
    t: FloatArray
    q_ref: FloatArray
    q_sensor: FloatArray
    q_est: FloatArray
    q_true: FloatArray
    u: FloatArray
    pressure: FloatArray


class ClosedLoop:
    """The loop of :func:`run_reference`, advanced tick by tick (:meth:`advance`) and
    recorded so far (:meth:`record`). It holds the hardware, the controller and the estimator,
    so a deep copy is a snapshot of the whole run (the receding-horizon search of
    :mod:`controller.validation.optimum` branches from one)."""

    def __init__(
        self,
        hw: HardwareInterface,
        controller: Controller,
        ref: Reference,
        rate_hz: float,
        true_angles: Callable[[], FloatArray] | None = None,
        stiffness: float = 0.0,
        estimator_cutoff_hz: float = 8.0,
    ) -> None:
        self.hw, self.controller, self.ref = hw, controller, ref
        self.dt = 1.0 / rate_hz
        self.true_angles = true_angles
        self.stiffness = stiffness
        self.est = AlphaBetaEstimator(EstimatorConfig(cutoff_hz=estimator_cutoff_hz))
        n = ref.t.size
        self.k = 0  # the next tick
        self.q_sensor = np.empty((n, 2))
        self.q_est = np.empty((n, 2))
        self.q_true = np.full((n, 2), np.nan)
        self.u = np.empty((n, 4))
        self.pressure = np.full((n, 4), np.nan)
        self._duty = np.zeros(8)

    def advance(self, k_end: int, on_tick: Callable[[int, float], None] | None = None) -> None:
        """Run ticks up to (not including) ``k_end`` (clipped to the reference's end)."""
        ref, dt, hw, controller, duty = self.ref, self.dt, self.hw, self.controller, self._duty
        for k in range(self.k, min(k_end, ref.t.size)):
            t = float(ref.t[k])
            reading = hw.read(t, dt)
            q, qd = self.est.update(reading.q, dt)
            if k == 0:
                controller.reset(q.copy())
            inp = ControlInput(
                t=t,
                dt=dt,
                q_ref=ref.q[k],
                qd_ref=ref.qd[k],
                qdd_ref=ref.qdd[k],
                q=q.copy(),
                qd=qd.copy(),
                pressure=reading.pressure,
                stiffness=self.stiffness,
            )
            u = controller.update(inp)
            couple_to_duty(u, out=duty)
            hw.write(t, dt, ValveCommand(duty.copy()))
            self.q_sensor[k] = reading.q
            self.q_est[k] = q
            if self.true_angles is not None:
                self.q_true[k] = self.true_angles()
            self.u[k] = u
            if reading.pressure is not None:
                self.pressure[k] = reading.pressure
            self.k = k + 1
            if on_tick is not None:
                on_tick(k, t)

    def record(self) -> Record:
        """The ticks run so far (all of them once the loop has reached the end)."""
        n, ref = self.k, self.ref
        return Record(
            ref,
            ref.t[:n].copy(),
            ref.q[:n].copy(),
            self.q_sensor[:n].copy(),
            self.q_est[:n].copy(),
            self.q_true[:n].copy(),
            self.u[:n].copy(),
            self.pressure[:n].copy(),
        )


def run_reference(
    hw: HardwareInterface,
    controller: Controller,
    ref: Reference,
    rate_hz: float,
    true_angles: Callable[[], FloatArray] | None = None,
    stiffness: float = 0.0,
    estimator_cutoff_hz: float = 8.0,
    on_tick: Callable[[int, float], None] | None = None,
) -> Record:
    """Run ``ref`` (sampled at ``rate_hz``) in closed loop; the hardware must be configured and
    active. ``true_angles`` returns the hidden true angles (2,) rad after each read (scoring)."""
    loop = ClosedLoop(hw, controller, ref, rate_hz, true_angles, stiffness, estimator_cutoff_hz)
    loop.advance(ref.t.size, on_tick)
    return loop.record()
