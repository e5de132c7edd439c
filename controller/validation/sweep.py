"""Speed sweep: the goals' trajectory figures at several speeds (``pneumarm validate --sweep``).

The goals ask for joint tracking within 1.5 deg and the 300 mm circle within 12 mm "at <= 100
mm/s"; :mod:`controller.validation.experiments` runs one speed of each. The sweep runs the
circle at several peak hand speeds and the 40 deg joint raised cosine at several periods
(:func:`controller.validation.experiments.sweep_experiments`) on one twin, through one
measured calibration table, and reports the max error per speed and the highest speed at
which each goal is met.

"Highest speed meeting the goal" is the highest swept speed such that it AND every slower
swept speed meet the goal (None when the slowest does not): a goal met at one fast speed but
missed below it is not "met up to" that speed. Tracking is scored per period as the worst of
the two start poses (rest and far).

Also ``python -m controller.validation.sweep [--quick] [--patient P] [--seed N]`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from typing import Any

from controller.model.params import RobotModel, default_robot
from controller.validation.experiments import Experiment, sweep_experiments
from controller.validation.report import valve_lines
from controller.validation.run import (
    PlantFactory,
    ValidationConfig,
    calibrate,
    identify,
    plant_factory,
    report_header,
    run_experiments,
)
from controller.validation.scoring import score

__all__ = ["CIRCLE_GOAL_MM", "TRACK_GOAL_DEG", "highest_meeting", "render_sweep", "run_sweep"]

#: The goals (issue 3): the 300 mm circle within 12 mm, joint tracking within 1.5 deg.
CIRCLE_GOAL_MM = 12.0
TRACK_GOAL_DEG = 1.5


def highest_meeting(rows: Sequence[dict[str, Any]], speed_key: str) -> float | None:
    """The highest ``row[speed_key]`` such that this row and every slower one have
    ``meets_goal``; None when the slowest misses (or there are no rows)."""
    best: float | None = None
    for row in sorted(rows, key=lambda r: float(r[speed_key])):
        if not row["meets_goal"]:
            break
        best = float(row[speed_key])
    return best


def _r(v: Any, nd: int = 3) -> Any:
    return None if v is None else round(float(v), nd)


def _summarise(
    exps: list[Experiment], results: dict[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    circle: list[dict[str, Any]] = []
    track: dict[str, list[dict[str, Any]]] = {"shoulder": [], "elbow": []}
    for ex in exps:
        res = results[ex.key]
        if ex.kind == "cartesian":
            err = res["max_abs_error_mm"]
            circle.append(
                {
                    "peak_speed_mm_s": ex.peak_speed,
                    "duration_s": _r(ex.reference.duration, 2),
                    "max_abs_error_mm": _r(err),
                    "max_abs_error_mm_sensor": _r(res["max_abs_error_mm_sensor"]),
                    "rms_error_mm": _r(res["rms_error_mm"]),
                    "shoulder_max_abs_error_deg": _r(res["shoulder_max_abs_error_deg"]),
                    "elbow_max_abs_error_deg": _r(res["elbow_max_abs_error_deg"]),
                    "meets_goal": bool(err <= CIRCLE_GOAL_MM),
                }
            )
        else:
            # key: sweep_track_<joint>_<period>_<pose>
            _, _, joint, period, start = ex.key.split("_")
            err = res["max_abs_error_deg"]
            track[joint].append(
                {
                    "period_s": float(period),
                    "peak_speed_deg_s": _r(ex.peak_speed, 3),
                    "start": start,
                    "max_abs_error_deg": _r(err),
                    "max_abs_error_deg_sensor": _r(res["max_abs_error_deg_sensor"]),
                    "rms_error_deg": _r(res["rms_error_deg"]),
                    "meets_goal": bool(err <= TRACK_GOAL_DEG),
                }
            )
    out: dict[str, dict[str, Any]] = {
        "circle": {
            "goal_max_error_mm": CIRCLE_GOAL_MM,
            "runs": circle,
            "highest_speed_meeting_goal_mm_s": highest_meeting(circle, "peak_speed_mm_s"),
        }
    }
    for joint, runs in track.items():
        periods: dict[float, list[dict[str, Any]]] = {}
        for row in runs:
            periods.setdefault(row["period_s"], []).append(row)
        by_period = [
            {
                "period_s": p,
                "peak_speed_deg_s": rows[0]["peak_speed_deg_s"],
                "max_abs_error_deg": max(r["max_abs_error_deg"] for r in rows),
                "worst_start": max(rows, key=lambda r: r["max_abs_error_deg"])["start"],
                "meets_goal": all(r["meets_goal"] for r in rows),
            }
            for p, rows in sorted(periods.items(), reverse=True)
        ]
        out[f"track_{joint}"] = {
            "goal_max_error_deg": TRACK_GOAL_DEG,
            "amplitude_deg": 40.0,
            "runs": runs,
            "by_period": by_period,
            "highest_speed_meeting_goal_deg_s": highest_meeting(by_period, "peak_speed_deg_s"),
        }
    return out


def run_sweep(
    cfg: ValidationConfig,
    speeds: tuple[float, ...] | None = None,
    periods: tuple[float, ...] | None = None,
    factory: PlantFactory | None = None,
    model: RobotModel | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the sweep for ``cfg`` (controller, patient, seed, calibration, options; quick: the
    short sweep of :func:`sweep_experiments`). ``speeds`` m/s, ``periods`` s (None: the
    defaults). Returns the JSON report (``circle``, ``track_shoulder``, ``track_elbow``)."""
    model = model or default_robot()
    if factory is None:
        factory = plant_factory(cfg, model)
    wall0 = time.perf_counter()
    exps = sweep_experiments(model, cfg.rate_hz, speeds, periods, quick=cfg.quick)
    cfg, valve_info = identify(cfg, model, progress)
    cal, cal_info = calibrate(cfg, factory, model, progress)
    records, simulated = run_experiments(cfg, exps, factory, model, cal, progress)
    results = score(exps, records, model)
    report = report_header(cfg, cal is not None)
    report.update(
        sweep=_summarise(exps, results), simulated_s=simulated, wall_s=time.perf_counter() - wall0
    )
    report.update(valve_info)
    report.update(cal_info)
    return report


def render_sweep(report: dict[str, Any]) -> str:
    """Plain-text tables of a sweep report."""
    sw = report["sweep"]
    lines = [
        f"speed sweep: {report['controller']}, patient {report['patient']}, seed "
        f"{report['seed'] if report['seed'] is not None else 'nominal'}, calibration "
        f"{report['calibration']}; true angle (sensor frame)",
        "",
        f"300 mm circle (goal <= {CIRCLE_GOAL_MM:g} mm):",
        "  peak mm/s   max error mm        shoulder deg  elbow deg",
    ]
    for r in sw["circle"]["runs"]:
        lines.append(
            f"  {r['peak_speed_mm_s']:9g}   {r['max_abs_error_mm']:7.2f}"
            f" ({r['max_abs_error_mm_sensor']:7.2f})"
            f"   {r['shoulder_max_abs_error_deg']:10.2f}  {r['elbow_max_abs_error_deg']:9.2f}"
            f"{'  met' if r['meets_goal'] else ''}"
        )
    v = sw["circle"]["highest_speed_meeting_goal_mm_s"]
    lines.append(f"  goal met up to: {'no swept speed' if v is None else f'{v:g} mm/s'}")
    for joint in ("shoulder", "elbow"):
        tr = sw[f"track_{joint}"]
        lines += ["", f"{joint} tracking, 40 deg raised cosine (goal <= {TRACK_GOAL_DEG:g} deg):"]
        lines.append("  period s  peak deg/s  start  max error deg")
        for r in sorted(tr["runs"], key=lambda r: (-r["period_s"], r["start"])):
            lines.append(
                f"  {r['period_s']:8g}  {r['peak_speed_deg_s']:10.2f}  {r['start']:5s}"
                f"  {r['max_abs_error_deg']:6.2f} ({r['max_abs_error_deg_sensor']:6.2f})"
                f"{'  met' if r['meets_goal'] else ''}"
            )
        v = tr["highest_speed_meeting_goal_deg_s"]
        lines.append(f"  goal met up to: {'no swept speed' if v is None else f'{v:.2f} deg/s'}")
    lines.append("")
    lines.extend(valve_lines(report))
    lines.append(f"simulated {report['simulated_s']:.0f} s in {report['wall_s']:.1f} s wall")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controller.validation.sweep")
    ap.add_argument("--controller", default="fuzzy-pd")
    ap.add_argument("--patient", default="passive")
    ap.add_argument("--seed", type=int, default=1, help="0 = the nominal twin")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cfg = ValidationConfig(
        controller=a.controller,
        patient=a.patient,
        seed=None if a.seed == 0 else a.seed,
        quick=a.quick,
    )
    report = run_sweep(cfg)
    print(json.dumps(report, indent=2) if a.json else render_sweep(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
