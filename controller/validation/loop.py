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

__all__ = ["Record", "run_reference"]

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
    dt = 1.0 / rate_hz
    n = ref.t.size
    est = AlphaBetaEstimator(EstimatorConfig(cutoff_hz=estimator_cutoff_hz))
    q_sensor = np.empty((n, 2))
    q_est = np.empty((n, 2))
    q_true = np.full((n, 2), np.nan)
    u_rec = np.empty((n, 4))
    p_rec = np.full((n, 4), np.nan)
    duty = np.zeros(8)
    for k in range(n):
        t = float(ref.t[k])
        reading = hw.read(t, dt)
        q, qd = est.update(reading.q, dt)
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
            stiffness=stiffness,
        )
        u = controller.update(inp)
        couple_to_duty(u, out=duty)
        hw.write(t, dt, ValveCommand(duty.copy()))
        q_sensor[k] = reading.q
        q_est[k] = q
        if true_angles is not None:
            q_true[k] = true_angles()
        u_rec[k] = u
        if reading.pressure is not None:
            p_rec[k] = reading.pressure
        if on_tick is not None:
            on_tick(k, t)
    return Record(ref, ref.t.copy(), ref.q.copy(), q_sensor, q_est, q_true, u_rec, p_rec)
