"""Realistic synthetic telemetry for the demo seed, tests and size/speed measurements.

Not a plant model (that is ``controller.plant``, which the backend may not import): a cheap
stand-in with the statistical texture of the real rig, so that compression and downsampling
are measured on representative data:

- the reference is a circle in the sagittal plane traced at constant speed (IK of the path);
- the true angle follows the reference through a first-order lag with a slow disturbance;
- the measured angle is a 340 degree potentiometer read by a 14-bit ADC on +-10 V
  (0.042 degree LSB) with 1 LSB RMS white noise (reference/plant-model.md section 5);
- the velocity estimate is a 10 Hz low-passed difference of the measured angle;
- couple pressures follow the command through a 40 ms lag, read by a 0-1 MPa transducer on the
  same ADC (0.12 kPa LSB, 1 LSB RMS noise);
- couple commands come from a PD law on the measured error; valve duties follow from them
  (supply and exhaust of one couple never open together, docs/conventions.md);
- the loop timestamps carry 20 us RMS jitter.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from backend.telemetry.codec import SampleBlock
from controller.kinematics.planar import ik_batch
from controller.model.params import RobotModel, default_robot

__all__ = ["synthetic_session"]

_ANGLE_LSB = math.radians(0.042)
_PRESSURE_LSB = 120.0  # Pa


def _lowpass(x: np.ndarray, dt: float, tau: float) -> np.ndarray:
    a = dt / (tau + dt)
    out: np.ndarray = lfilter([a], [1.0, a - 1.0], x, axis=0, zi=(1 - a) * x[:1])[0]
    return out


def synthetic_session(
    duration: float = 60.0,
    rate: float = 500.0,
    *,
    seed: int = 0,
    seq_start: int = 0,
    t0: float = 0.0,
    centre: tuple[float, float] = (0.42, -0.30),
    radius: float = 0.10,
    speed: float = 0.06,
    with_truth: bool = True,
    with_duties: bool = True,
    model: RobotModel | None = None,
) -> SampleBlock:
    """Samples of a circle exercise: ``duration`` s at ``rate`` Hz, circle ``centre`` (m, shoulder
    frame) of ``radius`` m traced at ``speed`` m/s; ``seq`` counts from ``seq_start`` and ``t``
    from ``t0``. Returns every channel of :mod:`backend.telemetry.channels` (``q_true_*`` only
    if ``with_truth``, ``duty_*`` only if ``with_duties``)."""
    model = model or default_robot()
    rng = np.random.default_rng(seed)
    n = max(1, round(duration * rate))
    dt = 1.0 / rate
    seq = np.arange(seq_start, seq_start + n, dtype=np.int64)
    t = (seq - seq_start) * dt + rng.normal(0.0, 20e-6, n)
    t = t0 + np.maximum.accumulate(np.clip(t, 0.0, None))
    # Reference: smooth start (1 s ramp of the angular speed), then constant speed.
    omega = speed / radius
    ramp = np.clip((seq - seq_start) * dt, 0.0, 1.0)
    phase = np.cumsum(omega * ramp * ramp * (3 - 2 * ramp)) * dt
    path = np.column_stack((centre[0] + radius * np.cos(phase), centre[1] + radius * np.sin(phase)))
    q_ref = ik_batch(path, model).q
    if not bool(np.all(np.isfinite(q_ref))):
        raise ValueError("synthetic circle leaves the robot's workspace; move centre or radius")
    disturbance = 0.01 * np.sin(2 * np.pi * 0.3 * t)[:, None] * np.array([1.0, -0.6])
    q_true = _lowpass(q_ref, dt, 0.08) + disturbance
    noise = rng.normal(0.0, _ANGLE_LSB, q_true.shape)
    q = np.round((q_true + noise) / _ANGLE_LSB) * _ANGLE_LSB
    qd = _lowpass(np.gradient(q, dt, axis=0), dt, 1.0 / (2 * np.pi * 10.0))
    err = q_ref - q
    derr = np.gradient(q_ref, dt, axis=0) - qd
    u = np.clip(8.0 * err + 0.4 * derr, -1.0, 1.0)  # per joint, + = flexion
    names = ("shoulder", "elbow")
    short = ("sh", "el")
    values: dict[str, np.ndarray] = {"state": np.full(n, 2.0), "safety": np.zeros(n)}
    pressures = np.empty((n, 4))
    for j in range(2):
        base = 0.12e6
        pressures[:, 2 * j] = base + 0.1e6 * u[:, j]
        pressures[:, 2 * j + 1] = base - 0.1e6 * u[:, j]
    pressures = _lowpass(pressures, dt, 0.04)
    pressures += rng.normal(0.0, _PRESSURE_LSB, pressures.shape)
    pressures = np.clip(np.round(pressures / _PRESSURE_LSB) * _PRESSURE_LSB, 0.0, None)
    for j in range(2):
        values[f"q_ref_{names[j]}"] = q_ref[:, j]
        values[f"q_{names[j]}"] = q[:, j]
        values[f"qd_{names[j]}"] = qd[:, j]
        if with_truth:
            values[f"q_true_{names[j]}"] = q_true[:, j]
        # couple commands: flexion couple 2j gets +u, extension couple 2j+1 gets -u
        values[f"p_{short[j]}_flex"] = pressures[:, 2 * j]
        values[f"p_{short[j]}_ext"] = pressures[:, 2 * j + 1]
        values[f"u_{short[j]}_flex"] = u[:, j]
        values[f"u_{short[j]}_ext"] = -u[:, j]
        if with_duties:
            # couple c: valve 2c supply (positive command), 2c+1 exhaust (negative command)
            for c, cmd in ((2 * j, u[:, j]), (2 * j + 1, -u[:, j])):
                values[f"duty_{2 * c}"] = cmd.clip(0.0, None)
                values[f"duty_{2 * c + 1}"] = (-cmd).clip(0.0, None)
    return SampleBlock(seq, t, values)
