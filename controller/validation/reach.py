"""How far the strongest push of the elbow's valves extends the arm against the patient.

``python -m controller.validation.reach [--seed N] [--patient P] [--json] [--quick]``

With the moderate patient the elbow misses the 1.5 deg tracking goal from the rest pose at the
end of each return to 10 deg (docs/controllers.md, "What is physically limited"). This asks the
twin (its own parameters: an analysis, never a controller model) how far extension can go at
all, with the shoulder at rest at -90 deg:

* **steady push**: from rest at each start angle, the elbow's two extension valves (the
  extension couple's supply, the flexion couple's exhaust) at a fixed duty for ``hold`` s,
  every other valve closed. Full duty is the largest extension torque the couples can give at
  every angle; lower duties approach more slowly (less velocity reflex). The figure is the
  furthest (lowest) TRUE elbow angle reached. A fresh twin starts with relaxed muscle
  hysteresis; after a few degrees of travel the extension couple is in its contracting state,
  which is how the arm arrives at the end of a tracking descent.
* **dithered push**: from rest at ``DITHER_START_DEG``, the same push at full duty with reversal
  pulses (flexion supply and extension exhaust at ``duty`` for ``pulse`` s every ``period`` s
  after 2 s). Each reversal re-sets the muscles' hysteresis and the joint's friction, and the
  arm creeps further than with the steady push. The figure is the furthest angle reached and
  the creep per second beyond the steady push's stall.
* **the tube**: for the validate trajectory (``track_elbow`` from the rest pose, a 40 deg
  raised cosine from 10 deg), the time around each return to 10 deg during which staying within
  the 1.5 deg goal needs the arm below the steady push's stall angle.

The figures are runs of the twin: what the strongest push and the dither patterns tried achieve,
not a bound over every valve command (the ``optimum`` search and the ``tracking_bound``
argument are the other two views).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.model import units
from controller.model.params import default_robot
from controller.validation.experiments import find_experiment
from controller.validation.references import Reference
from controller.validation.sweep import TRACK_GOAL_DEG
from controller.validation.twin import run_duties, twin_factory

RATE_HZ = 200.0
SHOULDER_DEG = -90.0
STARTS_DEG = (12.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0)
DUTIES = (1.0, 0.3)
DITHER_START_DEG = 15.0
MOVING_FROM_DEG = 15.0  # steady starts from here up count as arriving moving
DITHER_FROM_S = 2.0
COUNT_FROM_S = 1.0  # the first second of a push (the start's transient) is not counted
# (period s, pulse s, reversal duty)
DITHERS = tuple(
    (period, pulse, duty)
    for period in (0.5, 1.0, 2.0)
    for pulse in (0.05, 0.1, 0.2)
    for duty in (0.3, 1.0)
)
ELBOW = 1
FLEX, EXT = 2 * ELBOW, 2 * ELBOW + 1  # couples; valve 2c is c's supply, 2c + 1 its exhaust
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Push:
    """One run: the furthest (lowest) true elbow angle after the first second and where it
    ended, deg; the couples' true gauge pressures at the end, kPa; for a dithered run, the
    largest extension beyond the furthest angle reached so far that any ``window_s`` s of it
    gained (deg), counted from the first reversal."""

    start_deg: float
    duty: float
    period_s: float | None
    pulse_s: float | None
    reversal_duty: float | None
    furthest_deg: float
    end_deg: float
    flexion_kpa: float
    extension_kpa: float
    window_s: float | None = None
    gain_deg: float | None = None


def push(
    seed: int,
    patient: str,
    start_deg: float,
    duty: float = 1.0,
    hold: float = 6.0,
    dither: tuple[float, float, float] | None = None,
    window_s: float = 1.0,
) -> Push:
    """Run the elbow's extension push from rest at ``start_deg`` (module docstring) for
    ``hold`` s (more than 1 s: the first second, the start's transient, is not counted)."""
    if not hold > COUNT_FROM_S + 1.0 / RATE_HZ:
        raise ValueError(f"reach: hold must be more than 1 s, not {hold!r}")
    if dither is not None and not hold > DITHER_FROM_S + window_s:
        raise ValueError(f"reach: a dithered hold must be more than {DITHER_FROM_S + window_s} s")

    def duties(t: float, cmd: FloatArray) -> None:
        if dither is not None and t >= DITHER_FROM_S and t % dither[0] < dither[1] - 1e-9:
            cmd[2 * FLEX] = dither[2]  # reversal: flexion supply, extension exhaust
            cmd[2 * EXT + 1] = dither[2]
        else:
            cmd[2 * FLEX + 1] = duty  # the push: flexion exhaust, extension supply
            cmd[2 * EXT] = duty

    plant = twin_factory(default_robot(), seed, patient)(
        np.array([units.deg(SHOULDER_DEG), units.deg(start_deg)])
    )
    try:
        t, q2, pr = run_duties(plant.sim, duties, hold, RATE_HZ)
    finally:
        plant.close()
    q = units.to_deg(q2[:, ELBOW])
    counted = t > COUNT_FROM_S
    gain = None if dither is None else new_extension(t, q, COUNT_FROM_S, DITHER_FROM_S, window_s)
    return Push(
        start_deg=start_deg,
        duty=duty,
        period_s=None if dither is None else dither[0],
        pulse_s=None if dither is None else dither[1],
        reversal_duty=None if dither is None else dither[2],
        furthest_deg=float(np.min(q[counted])),
        end_deg=float(q[-1]),
        flexion_kpa=units.to_kpa(float(pr[-1, FLEX])),
        extension_kpa=units.to_kpa(float(pr[-1, EXT])),
        window_s=None if dither is None else window_s,
        gain_deg=gain,
    )


def new_extension(
    t: FloatArray, q_deg: FloatArray, t_count: float, t_from: float, window_s: float
) -> float:
    """The most extension (deg, q decreasing) beyond the furthest angle reached so far that
    any ``window_s`` s starting at or after ``t_from`` gained; samples before ``t_count`` are
    not counted. t (N,) s on a uniform grid."""
    reached = np.minimum.accumulate(np.where(t > t_count, q_deg, np.inf))  # furthest so far
    k0 = int(np.searchsorted(t, t_from))
    w = round(window_s / float(t[1] - t[0]))
    if k0 + w >= t.size:
        raise ValueError(f"reach: no {window_s} s window after {t_from} s in the run")
    a, b = reached[k0 : t.size - w], reached[k0 + w :]
    return float(np.max(np.where(np.isfinite(a), a - b, 0.0)))


def track_elbow_rest() -> Reference:
    """The validate ``track_elbow`` reference from the rest pose."""
    return find_experiment(default_robot(), RATE_HZ, "track_elbow_rest").reference


def tube_windows(ref: Reference, stall_deg: float, goal_deg: float = TRACK_GOAL_DEG) -> list[float]:
    """For each return of ``ref`` towards its lowest elbow angle: how long (s) the arm must be
    below ``stall_deg`` to stay within ``goal_deg`` of it (the reference below
    ``stall_deg - goal_deg``). The start's own window, if any, is not a return and is left out."""
    need = units.to_deg(ref.q[:, ELBOW]) < stall_deg - goal_deg
    out: list[float] = []
    run = 0
    skip = bool(need[0])  # the start: the arm begins there at rest, not arriving from above
    for flag in need:
        if skip:
            skip = bool(flag)
            continue
        if flag:
            run += 1
        elif run:
            out.append(run / RATE_HZ)
            run = 0
    if run:
        out.append(run / RATE_HZ)
    return out


def reach_report(
    seed: int = 1, patient: str = "spastic-moderate", quick: bool = False
) -> dict[str, Any]:
    """Every run of the module docstring and the figures drawn from them."""
    starts = (12.0, 15.0, 30.0) if quick else STARTS_DEG
    duties = (1.0,) if quick else DUTIES
    dithers = ((1.0, 0.1, 1.0),) if quick else DITHERS
    hold = 4.0 if quick else 6.0
    steady = [push(seed, patient, s, d, hold) for s in starts for d in duties]
    # arriving moving (as at the end of a tracking descent): from MOVING_FROM_DEG up, the few
    # degrees of travel before the stall set the muscles' hysteresis; a start just above the
    # stall begins with it relaxed, a state the arm reaches in tracking only by a reversal
    stall = min(p.furthest_deg for p in steady if p.start_deg >= MOVING_FROM_DEG)
    ref = track_elbow_rest()
    ref_low = units.to_deg(float(np.min(ref.q[:, ELBOW])))
    tube = ref_low + TRACK_GOAL_DEG
    windows = tube_windows(ref, stall)
    window = max(windows, default=1.0)
    dhold = 2.0 * hold if quick else 8.0
    dithered = [
        push(seed, patient, DITHER_START_DEG, 1.0, dhold, d, window_s=window) for d in dithers
    ]
    best = min(dithered, key=lambda p: p.furthest_deg)
    gain = max(p.gain_deg or 0.0 for p in dithered)
    return {
        "seed": seed,
        "patient": patient,
        "quick": quick,
        "shoulder_deg": SHOULDER_DEG,
        "steady": [asdict(p) for p in steady],
        "dithered": [asdict(p) for p in dithered],
        "stall_deg": stall,
        "steady_in_tube": [p.start_deg for p in steady if p.furthest_deg < tube],
        "best_dither": asdict(best),
        "dither_in_tube": best.furthest_deg < tube,
        "dither_gain_in_window_deg": gain,
        "reference_lowest_deg": ref_low,
        "tube_edge_deg": tube,
        "error_at_stall_deg": stall - ref_low,
        "needed_beyond_stall_deg": stall - tube,
        "tube_windows_s": windows,
        "goal_deg": TRACK_GOAL_DEG,
    }


def render_reach(rep: dict[str, Any]) -> str:
    """The report as text."""
    lines = [
        f"elbow extension reach, seed {rep['seed']}, {rep['patient']}, shoulder at "
        f"{rep['shoulder_deg']:g} deg{' (quick)' if rep['quick'] else ''}",
        "steady push (extension supply + flexion exhaust at duty d), from rest:",
    ]
    for p in rep["steady"]:
        lines.append(
            f"  start {p['start_deg']:5.1f} deg, d {p['duty']:.2f}: furthest "
            f"{p['furthest_deg']:6.2f} deg, end {p['end_deg']:6.2f} deg "
            f"({p['flexion_kpa']:.0f} / {p['extension_kpa']:.0f} kPa)"
        )
    lines.append(f"dithered push from rest at {DITHER_START_DEG:g} deg (period, pulse, duty):")
    for p in rep["dithered"]:
        lines.append(
            f"  {p['period_s']:.2f} s, {p['pulse_s']:.2f} s, {p['reversal_duty']:.1f}: furthest "
            f"{p['furthest_deg']:6.2f} deg, end {p['end_deg']:6.2f} deg, gain in "
            f"{p['window_s']:.2f} s {p['gain_deg']:.2f} deg"
        )
    w = ", ".join(f"{x:.2f}" for x in rep["tube_windows_s"]) or "none"
    inside = ", ".join(f"{x:g}" for x in rep["steady_in_tube"]) or "none"
    lines += [
        f"stall of the steady push arriving moving (starts from {MOVING_FROM_DEG:g} deg): "
        f"{rep['stall_deg']:.2f} deg; the reference goes down to "
        f"{rep['reference_lowest_deg']:.2f} deg, the {rep['goal_deg']:g} deg tube to "
        f"{rep['tube_edge_deg']:.2f} deg",
        f"steady starts that reach into the tube (relaxed hysteresis): {inside}",
        f"best dither: {rep['best_dither']['furthest_deg']:.2f} deg "
        f"({'inside' if rep['dither_in_tube'] else 'outside'} the tube); the most any dither "
        f"gained beyond its furthest so far in {rep['best_dither']['window_s']:.2f} s: "
        f"{rep['dither_gain_in_window_deg']:.2f} deg",
        f"time the tube needs the arm below the stall, per return: {w} s (at the lowest "
        f"reference {rep['needed_beyond_stall_deg']:.2f} deg below it)"
        if rep["needed_beyond_stall_deg"] > 0.0
        else "the stall is inside the tube: the push reaches every reference angle",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controller.validation.reach", description=__doc__)
    ap.add_argument("--seed", type=int, default=1, help="twin draw; 0 = nominal")
    ap.add_argument("--patient", default="spastic-moderate", help="twin patient preset")
    ap.add_argument("--quick", action="store_true", help="a few runs (tests)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rep = reach_report(a.seed, a.patient, a.quick)
    print(json.dumps(rep) if a.json else render_reach(rep))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
