"""The paper's experiments (section 3, Figures 10-12) as references plus how each is scored.

The paper's figures are not in its text, so poses, amplitudes and paths are our choice
(docs/controllers.md, "Validation experiments"):

- steps per joint, raw steps of 15, 30 and 45 deg up and back down, 8 s holds. Shoulder steps
  from theta1 = -60 deg with the elbow at 30 deg; elbow steps from theta2 = 30 deg with the
  shoulder at -60 deg (the forearm then rises towards the horizontal: growing gravity load);
- position accuracy: holds at four angles per joint (shoulder -90 .. -10 deg: above about
  -5 deg the flexion muscles, then past mid-stroke, cannot hold an 80 kg patient's arm);
- joint trajectories per joint: a raised-cosine excursion of 40 deg, period 10 s, two cycles,
  once from the rest position (upper arm hanging, theta1 = -90 deg / elbow 10 deg) and once
  far from it (theta1 = -65 deg, elbow 60 deg); plus the far one at half the speed
  (``track_*_slow``, period 20 s);
- Cartesian: a 300 mm horizontal line at shoulder height (y = 0, x 0.35..0.65 m), a 300 mm
  vertical line at x = 0.5 m (y -0.15..0.15 m), each there and back, and the 300 mm circle
  centred at (0.5, 0.0) m, all at a peak hand speed of 80 mm/s (the machine's cap is 100).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.model import units
from controller.model.params import RobotModel
from controller.validation.references import (
    Reference,
    cartesian_reference,
    circle_path,
    hold_reference,
    joint_track_reference,
    line_path,
    step_reference,
)

__all__ = [
    "SWEEP_CIRCLE_SPEEDS",
    "SWEEP_TRACK_PERIODS",
    "Experiment",
    "experiments",
    "find_experiment",
    "sweep_experiments",
]

FloatArray = npt.NDArray[np.float64]
D = units.deg


@dataclass(frozen=True, slots=True)
class Experiment:
    """One run: ``key`` groups runs in the results (step_shoulder, track_elbow, ...).
    ``peak_speed``: the reference's peak speed where a sweep varies it (mm/s of the hand for
    "cartesian", deg/s of the joint for "track"), else NaN."""

    key: str
    kind: str  # "step", "hold", "track", "cartesian"
    reference: Reference
    detail: str
    amplitude_deg: float = float("nan")
    peak_speed: float = float("nan")


def _q(a: float, b: float) -> FloatArray:
    return np.array([D(a), D(b)])


def experiments(model: RobotModel, rate_hz: float, quick: bool = False) -> list[Experiment]:
    """All experiments (``quick``: a 30 deg step per joint, one short trajectory per joint
    and short Cartesian paths, for tests)."""
    out: list[Experiment] = []
    amps = (30.0,) if quick else (15.0, 30.0, 45.0)
    hold = 5.0 if quick else 8.0
    settle = 2.0 if quick else 4.0
    for amp in amps:
        out.append(
            Experiment(
                "step_shoulder",
                "step",
                step_reference(
                    _q(-60, 30), 0, D(amp), rate_hz, settle, hold, not quick, f"step_sh_{amp:g}"
                ),
                f"shoulder {amp:g} deg from -60 deg (elbow 30 deg)",
                amp,
            )
        )
        out.append(
            Experiment(
                "step_elbow",
                "step",
                step_reference(
                    _q(-60, 30), 1, D(amp), rate_hz, settle, hold, not quick, f"step_el_{amp:g}"
                ),
                f"elbow {amp:g} deg from 30 deg (shoulder -60 deg)",
                amp,
            )
        )
    if not quick:
        out.append(
            Experiment(
                "accuracy_shoulder",
                "hold",
                hold_reference(
                    _q(-60, 30),
                    [_q(-90, 30), _q(-60, 30), _q(-30, 30), _q(-10, 30)],
                    rate_hz,
                    name="acc_sh",
                ),
                "shoulder held at -90, -60, -30, -10 deg (elbow 30 deg)",
            )
        )
        out.append(
            Experiment(
                "accuracy_elbow",
                "hold",
                hold_reference(
                    _q(-60, 30),
                    [_q(-60, 10), _q(-60, 60), _q(-60, 100), _q(-60, 140)],
                    rate_hz,
                    name="acc_el",
                ),
                "elbow held at 10, 60, 100, 140 deg (shoulder -60 deg)",
            )
        )
    period = 8.0 if quick else 10.0
    cycles = 1 if quick else 2
    starts = [("rest", _q(-90, 10))] + ([] if quick else [("far", _q(-65, 60))])
    for joint, key in ((0, "track_shoulder"), (1, "track_elbow")):
        for tag, q0 in starts:
            out.append(
                Experiment(
                    key,
                    "track",
                    joint_track_reference(
                        q0, joint, D(40.0), period, cycles, rate_hz, settle, f"{key}_{tag}"
                    ),
                    f"{'shoulder' if joint == 0 else 'elbow'} 40 deg raised cosine, "
                    f"T = {period:g} s x {cycles}, from the {tag} pose",
                    40.0,
                )
            )
    if not quick:
        # the same excursion at half the speed (period 20 s), from the far pose: how much of
        # the error above is the valves' flow limit
        for joint, key in ((0, "track_shoulder_slow"), (1, "track_elbow_slow")):
            out.append(
                Experiment(
                    key,
                    "track",
                    joint_track_reference(
                        _q(-65, 60), joint, D(40.0), 20.0, 1, rate_hz, settle, f"{key}_far"
                    ),
                    f"{'shoulder' if joint == 0 else 'elbow'} 40 deg raised cosine, "
                    "T = 20 s x 1, from the far pose",
                    40.0,
                )
            )
    speed = 0.08
    accel = 0.1
    span = 0.10 if quick else 0.15
    paths: list[tuple[str, str, tuple[float, Callable[[FloatArray], FloatArray]], bool]] = [
        (
            "line_horizontal",
            f"horizontal line y = 0, x {0.5 - span:.2f}..{0.5 + span:.2f} m and back",
            line_path(np.array([0.5 - span, 0.0]), np.array([0.5 + span, 0.0])),
            True,
        ),
        (
            "line_vertical",
            f"vertical line x = 0.5 m, y {-span:.2f}..{span:.2f} m and back",
            line_path(np.array([0.5, -span]), np.array([0.5, span])),
            True,
        ),
    ]
    if quick:
        paths.append(
            (
                "circle_300mm",
                "quarter of the 300 mm circle about (0.5, 0) m",
                (np.pi * 0.15 / 2, circle_path(np.array([0.5, 0.0]), 0.15, -np.pi / 2)[1]),
                False,
            )
        )
    else:
        paths.append(
            (
                "circle_300mm",
                "300 mm circle about (0.5, 0) m, ccw from its lowest point",
                circle_path(np.array([0.5, 0.0]), 0.15, -np.pi / 2),
                False,
            )
        )
    for key, detail, (length, fn), back in paths:
        out.append(
            Experiment(
                key,
                "cartesian",
                cartesian_reference(
                    model, length, fn, speed, accel, rate_hz, settle, back, name=key
                ),
                detail + f", peak {units.to_mm(speed):g} mm/s",
            )
        )
    return out


#: The speed sweep (``pneumarm validate --sweep``): peak hand speeds of the 300 mm circle, m/s,
#: and periods of the 40 deg joint raised cosine, s (peak joint speed = 40 deg * pi / T).
SWEEP_CIRCLE_SPEEDS: tuple[float, ...] = (0.01, 0.02, 0.03, 0.04, 0.06, 0.08, 0.10)
SWEEP_TRACK_PERIODS: tuple[float, ...] = (10.0, 20.0, 30.0, 40.0)
SWEEP_QUICK_CIRCLE_SPEEDS: tuple[float, ...] = (0.03, 0.10)
SWEEP_QUICK_TRACK_PERIODS: tuple[float, ...] = (8.0, 16.0)


def sweep_experiments(
    model: RobotModel,
    rate_hz: float,
    speeds: tuple[float, ...] | None = None,
    periods: tuple[float, ...] | None = None,
    quick: bool = False,
) -> list[Experiment]:
    """The speed sweep: the 300 mm circle (ccw from its lowest point, 0.1 m/s^2 cosine ramps)
    at each peak hand speed in ``speeds`` (m/s), and the 40 deg raised cosine of each joint,
    one cycle, at each period in ``periods`` (s), from the rest pose (-90, 10) deg and from
    the far pose (-65, 60) deg, as in :func:`experiments`.

    Keys: ``sweep_circle_<mm/s>``, ``sweep_track_<joint>_<period>_<pose>`` (one run each);
    ``peak_speed``: mm/s for the circle, deg/s (40 deg * pi / T) for tracking.
    ``quick``: a quarter circle and the rest pose only, 2 s settling (tests)."""
    if speeds is None:
        speeds = SWEEP_QUICK_CIRCLE_SPEEDS if quick else SWEEP_CIRCLE_SPEEDS
    if periods is None:
        periods = SWEEP_QUICK_TRACK_PERIODS if quick else SWEEP_TRACK_PERIODS
    if any(v <= 0.0 for v in speeds) or any(p <= 0.0 for p in periods):
        raise ValueError("sweep speeds and periods must be positive")
    settle = 2.0 if quick else 4.0
    accel = 0.1
    out: list[Experiment] = []
    length, fn = circle_path(np.array([0.5, 0.0]), 0.15, -np.pi / 2)
    what = "300 mm circle about (0.5, 0) m, ccw from its lowest point"
    if quick:
        length = np.pi * 0.15 / 2
        what = "quarter of the 300 mm circle about (0.5, 0) m"
    for v in sorted(speeds):
        mm_s = units.to_mm(v)
        key = f"sweep_circle_{mm_s:g}"
        out.append(
            Experiment(
                key,
                "cartesian",
                cartesian_reference(model, length, fn, v, accel, rate_hz, settle, False, key),
                f"{what}, peak {mm_s:g} mm/s",
                peak_speed=mm_s,
            )
        )
    starts = [("rest", _q(-90, 10))] + ([] if quick else [("far", _q(-65, 60))])
    amp = 40.0
    for joint, name in ((0, "shoulder"), (1, "elbow")):
        for period in sorted(periods, reverse=True):
            for tag, q0 in starts:
                key = f"sweep_track_{name}_{period:g}_{tag}"
                out.append(
                    Experiment(
                        key,
                        "track",
                        joint_track_reference(q0, joint, D(amp), period, 1, rate_hz, settle, key),
                        f"{name} {amp:g} deg raised cosine, T = {period:g} s x 1, "
                        f"from the {tag} pose",
                        amp,
                        amp * math.pi / period,
                    )
                )
    return out


def find_experiment(
    model: RobotModel, rate_hz: float, name: str, quick: bool = False
) -> Experiment:
    """The experiment whose reference is named ``name``: one of :func:`experiments` (``quick``:
    of the quick set), or ``sweep_circle_<speed>``, the sweep's full circle at that peak speed
    (mm/s)."""
    speed = name.removeprefix("sweep_circle_")
    if speed != name:
        pool = sweep_experiments(model, rate_hz, speeds=(units.mm(float(speed)),), periods=())
    else:
        pool = experiments(model, rate_hz, quick=quick)
    for ex in pool:
        if ex.reference.name == name:
            return ex
    raise ValueError(f"no experiment named {name!r}")
