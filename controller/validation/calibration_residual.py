"""How much of the accuracy holds' true-angle error is the calibration table's residual.

``python -m controller.validation.calibration_residual [--patient P] [--seed N]
[--intervals 12,24,36]``: for each calibration grid, measure the table
(:func:`controller.validation.calibrate.measure_calibration`), run the two 4-pose accuracy
experiments of ``pneumarm validate`` through it with the best controller, and print per pose
the mean over the last 1 s of the hold of: the true-angle error (q_ref - q_true), the
sensor-frame error (q_ref - calibrated reading) and the table's residual (q_true - calibrated
reading), deg, one JSON line per grid (docs/controllers.md, "Sensor calibration").
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from controller.model import default_robot, units
from controller.validation.calibrate import measure_calibration
from controller.validation.experiments import experiments
from controller.validation.run import ValidationConfig, plant_factory, run_experiments

__all__ = ["residual_study"]


def _deg(x: Any) -> list[float]:
    return [round(units.to_deg(float(v)), 3) for v in np.asarray(x)]


def residual_study(cfg: ValidationConfig, intervals: int) -> dict[str, Any]:
    """One grid: the table's size and, per accuracy experiment and pose, the errors (deg)."""
    model = default_robot()
    factory = plant_factory(cfg, model)
    cal, info = measure_calibration(factory, model, cfg.rate_hz, intervals=intervals)
    exps = [e for e in experiments(model, cfg.rate_hz) if e.kind == "hold"]
    records, _ = run_experiments(cfg, exps, factory, model, cal)
    out: dict[str, Any] = {"intervals": intervals, "points": info["calibration_points"]}
    worst = {"true": 0.0, "residual": 0.0}
    for ex, rec in zip(exps, records, strict=True):
        rows = []
        for w in ex.reference.windows:
            s = (rec.t > w.t1 - 1.0) & (rec.t <= w.t1)
            true_err = (rec.q_ref[s] - rec.q_true[s]).mean(axis=0)
            resid = (rec.q_true[s] - rec.q_sensor[s]).mean(axis=0)
            rows.append(
                {
                    "pose_deg": [round(v, 1) for v in _deg(rec.q_ref[s].mean(axis=0))],
                    "true_error_deg": _deg(true_err),
                    "sensor_error_deg": _deg((rec.q_ref[s] - rec.q_sensor[s]).mean(axis=0)),
                    "residual_true_minus_calibrated_deg": _deg(resid),
                }
            )
            worst["true"] = max(worst["true"], units.to_deg(float(np.abs(true_err).max())))
            worst["residual"] = max(worst["residual"], units.to_deg(float(np.abs(resid).max())))
        out[ex.key] = rows
    out["worst_true_error_deg"] = round(worst["true"], 3)
    out["worst_residual_deg"] = round(worst["residual"], 3)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controller.validation.calibration_residual")
    ap.add_argument("--patient", default="passive")
    ap.add_argument("--seed", type=int, default=1, help="0 = the nominal twin")
    ap.add_argument("--intervals", default="12,24,36")
    a = ap.parse_args(argv)
    cfg = ValidationConfig(patient=a.patient, seed=None if a.seed == 0 else a.seed)
    for n in (int(x) for x in a.intervals.split(",")):
        print(json.dumps(residual_study(cfg, n)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
