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
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from controller.hardware.interface import ValveCommand
from controller.model import units
from controller.model.params import default_robot
from controller.validation.experiments import experiments
from controller.validation.references import Reference
from controller.validation.sweep import TRACK_GOAL_DEG
from controller.validation.twin import twin_factory

RATE_HZ = 200.0
SHOULDER_DEG = -90.0
STARTS_DEG = (12.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0)
DUTIES = (1.0, 0.3)
DITHER_START_DEG = 15.0
DITHER_FROM_S = 2.0
# (period s, pulse s, reversal duty)
DITHERS = tuple(
    (period, pulse, duty)
    for period in (0.5, 1.0, 2.0)
    for pulse in (0.05, 0.1, 0.2)
    for duty in (0.3, 1.0)
)
ELBOW = 1
FLEX, EXT = 2 * ELBOW, 2 * ELBOW + 1  # couples; valve 2c is c's supply, 2c + 1 its exhaust
N_VALVES = 8


@dataclass(frozen=True, slots=True)
class Push:
    """One run: the furthest (lowest) true elbow angle and where it ended, deg; the couples'
    true gauge pressures at the end, kPa."""

    start_deg: float
    duty: float
    period_s: float | None
    pulse_s: float | None
    reversal_duty: float | None
    furthest_deg: float
    end_deg: float
    flexion_kpa: float
    extension_kpa: float


def push(
    seed: int,
    patient: str,
    start_deg: float,
    duty: float = 1.0,
    hold: float = 6.0,
    dither: tuple[float, float, float] | None = None,
) -> Push:
    """Run the elbow's extension push from rest at ``start_deg`` (module docstring)."""
    plant = twin_factory(default_robot(), seed, patient)(
        np.array([units.deg(SHOULDER_DEG), units.deg(start_deg)])
    )
    sim = plant.sim
    dt = 1.0 / RATE_HZ
    cmd = np.zeros(N_VALVES)
    furthest = math.inf
    q = start_deg
    try:
        for k in range(round(hold * RATE_HZ)):
            t = k * dt
            cmd[:] = 0.0
            if dither is not None and t >= DITHER_FROM_S and t % dither[0] < dither[1] - 1e-9:
                cmd[2 * FLEX] = dither[2]
                cmd[2 * EXT + 1] = dither[2]
            else:
                cmd[2 * FLEX + 1] = duty
                cmd[2 * EXT] = duty
            sim.write(t, dt, ValveCommand(cmd.copy()))
            truth = sim.truth()
            q = units.to_deg(float(truth.q[ELBOW]))
            if t + dt > 1.0:  # the first second is the start's transient (it may rise first)
                furthest = min(furthest, q)
    finally:
        plant.close()
    return Push(
        start_deg=start_deg,
        duty=duty,
        period_s=None if dither is None else dither[0],
        pulse_s=None if dither is None else dither[1],
        reversal_duty=None if dither is None else dither[2],
        furthest_deg=furthest,
        end_deg=q,
        flexion_kpa=units.to_kpa(float(truth.pressure[FLEX])),
        extension_kpa=units.to_kpa(float(truth.pressure[EXT])),
    )


def track_elbow_rest() -> Reference:
    """The validate ``track_elbow`` reference from the rest pose."""
    return next(
        e.reference
        for e in experiments(default_robot(), RATE_HZ)
        if e.key == "track_elbow" and e.reference.name.endswith("_rest")
    )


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
    starts = (15.0, 30.0) if quick else STARTS_DEG
    duties = (1.0,) if quick else DUTIES
    dithers = ((1.0, 0.1, 1.0),) if quick else DITHERS
    hold = 4.0 if quick else 6.0
    steady = [push(seed, patient, s, d, hold) for s in starts for d in duties]
    # the arm arrives moving: a start a few degrees above the stall sets the muscles' state
    moving = [p for p in steady if p.start_deg >= DITHER_START_DEG]
    stall = min(p.furthest_deg for p in moving)
    dhold = 2.0 * hold if quick else 8.0
    dithered = [push(seed, patient, DITHER_START_DEG, 1.0, dhold, d) for d in dithers]
    base = next(p for p in steady if p.start_deg == DITHER_START_DEG and p.duty == 1.0)
    best = min(dithered, key=lambda p: p.furthest_deg)
    creep = max(0.0, base.furthest_deg - best.furthest_deg) / (dhold - DITHER_FROM_S)
    ref = track_elbow_rest()
    ref_low = units.to_deg(float(np.min(ref.q[:, ELBOW])))
    return {
        "seed": seed,
        "patient": patient,
        "quick": quick,
        "shoulder_deg": SHOULDER_DEG,
        "steady": [asdict(p) for p in steady],
        "dithered": [asdict(p) for p in dithered],
        "stall_deg": stall,
        "best_dither": asdict(best),
        "dither_creep_deg_per_s": creep,
        "reference_lowest_deg": ref_low,
        "error_at_stall_deg": stall - ref_low,
        "needed_beyond_stall_deg": stall - (ref_low + TRACK_GOAL_DEG),
        "tube_windows_s": tube_windows(ref, stall),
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
            f"{p['furthest_deg']:6.2f} deg, end {p['end_deg']:6.2f} deg"
        )
    w = ", ".join(f"{x:.2f}" for x in rep["tube_windows_s"]) or "none"
    lines += [
        f"stall of the steady push (arriving moving): {rep['stall_deg']:.2f} deg; the "
        f"reference goes down to {rep['reference_lowest_deg']:.2f} deg "
        f"({rep['error_at_stall_deg']:.2f} deg below the stall; goal {rep['goal_deg']:g} deg)",
        f"best dither: {rep['best_dither']['furthest_deg']:.2f} deg, creep "
        f"{rep['dither_creep_deg_per_s']:.3f} deg/s beyond the stall",
        f"time the {rep['goal_deg']:g} deg tube needs the arm below the stall, per return: {w} s "
        f"(at the lowest reference it must be {rep['needed_beyond_stall_deg']:.2f} deg below it)",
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
