"""The potentiometer calibration procedure (see :mod:`controller.validation.calibration`).

Both joints are driven together, from (-60, 30) deg, through a grid of poses (37 poses:
shoulder every ~5.1 deg from -100 to 85 deg, elbow every ~4.0 deg from 5 to 150 deg; quick: 6)
with smooth minimum-jerk moves under the paper-fuzzy controller (any controller would do:
only where the arm ends up matters, not how well it got there). At each pose, after 2 s of
settling, the mean sensor reading over the last second is paired with one reading of the
external reference.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from controller.control import make_controller
from controller.model import units
from controller.model.params import RobotModel
from controller.validation.calibration import SensorCalibration, TwinInclinometer
from controller.validation.loop import run_reference
from controller.validation.references import hold_reference

__all__ = [
    "CALIBRATION_INTERVALS",
    "ELBOW_RANGE_DEG",
    "SHOULDER_RANGE_DEG",
    "measure_calibration",
]

#: Calibrated span (deg). The ends of the machine range are left out: near -110 deg the
#: extension muscles are at their free contraction and cannot hold the arm (the twin cannot
#: even start there), and the experiments stay inside this span.
SHOULDER_RANGE_DEG = (-100.0, 85.0)
ELBOW_RANGE_DEG = (5.0, 150.0)

FloatArray = npt.NDArray[np.float64]

#: Grid intervals of the full procedure (poses = intervals + 1). 36 rather than the former 12:
#: on seed 1 the table's residual (true - calibrated sensor) at the -90 deg shoulder hold was
#: 1.20 deg with 12 intervals, 0.24 with 24 and 0.09 with 36 (docs/controllers.md, "Sensor
#: calibration"); the procedure then takes 207 s of simulated time instead of 75 s.
CALIBRATION_INTERVALS = 36


def measure_calibration(
    factory: Any,
    model: RobotModel,
    rate_hz: float,
    quick: bool = False,
    seed: int = 777,
    intervals: int | None = None,
) -> tuple[SensorCalibration, dict[str, Any]]:
    """Run the procedure on a fresh plant from ``factory`` (a PlantFactory); returns the table
    and a summary (number of points, the largest correction applied, deg). ``intervals``: the
    number of grid intervals over each joint's span (``intervals + 1`` poses; default
    :data:`CALIBRATION_INTERVALS`, quick 5)."""
    n = intervals if intervals is not None else (5 if quick else CALIBRATION_INTERVALS)
    if n < 1:
        raise ValueError(f"calibration needs at least 1 interval, got {n}")
    sh = np.linspace(units.deg(SHOULDER_RANGE_DEG[0]), units.deg(SHOULDER_RANGE_DEG[1]), n + 1)
    el = np.linspace(units.deg(ELBOW_RANGE_DEG[0]), units.deg(ELBOW_RANGE_DEG[1]), n + 1)
    poses = [np.array([a, b]) for a, b in zip(sh, el, strict=True)]
    hold = 3.0
    start = np.array([units.deg(-60.0), units.deg(30.0)])
    ref = hold_reference(start, poses, rate_hz, move=2.5, hold=hold, settle=hold, name="cal")
    plant = factory(start)
    inclinometer = TwinInclinometer(plant.true_angles, seed=seed)
    pairs: tuple[list[tuple[float, float]], list[tuple[float, float]]] = ([], [])
    # one hold window per pose
    ends = [w.t1 for w in ref.windows]
    dt = 1.0 / rate_hz
    marks = {round(te * rate_hz) for te in ends}
    readings: list[FloatArray] = []

    def on_tick(k: int, t: float) -> None:
        if k in marks:
            readings.append(inclinometer.measure())

    try:
        rec = run_reference(
            plant.hardware,
            make_controller("paper-fuzzy", model),
            ref,
            rate_hz,
            None,
            on_tick=on_tick,
        )
    finally:
        plant.close()
    for te, r_ref in zip(ends, readings, strict=False):
        m = (rec.t > te - 1.0 - dt / 2) & (rec.t <= te + dt / 2)
        s = rec.q_sensor[m].mean(axis=0)
        for j in (0, 1):
            pairs[j].append((float(s[j]), float(r_ref[j])))
    cal = SensorCalibration.from_pairs(pairs)
    corr = [
        max(abs(r - s) for s, r in zip(cal.sensor[j], cal.reference[j], strict=True))
        for j in (0, 1)
    ]
    info = {
        "calibration_points": int(cal.sensor[0].size),
        "calibration_max_correction_deg": [round(units.to_deg(float(c)), 3) for c in corr],
    }
    return cal, info
