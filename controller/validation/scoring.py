"""Score recorded runs into the ``pneumarm validate --json`` result shape.

Every figure is computed twice: on the twin's hidden TRUE angle (the plain key) and on the
angle the controller was given (the ``*_sensor`` key: the potentiometer reading, after the
sensor calibration table when one is used).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from controller.model.params import RobotModel
from controller.validation.experiments import Experiment
from controller.validation.loop import Record
from controller.validation.metrics import (
    cartesian_errors,
    hold_errors,
    step_metrics,
    tracking_errors,
)

__all__ = ["score"]

FloatArray = npt.NDArray[np.float64]
Scores = dict[str, Any]


def _worst(vals: list[float | None]) -> float | None:
    if any(v is None for v in vals):
        return None
    return max(v for v in vals if v is not None) if vals else None


def _merge_worst(parts: list[dict[str, float | None]]) -> dict[str, float | None]:
    keys = parts[0].keys()
    return {k: _worst([p[k] for p in parts]) for k in keys}


def _frames(rec: Record) -> list[tuple[str, FloatArray]]:
    out = [("", rec.q_true)] if np.all(np.isfinite(rec.q_true)) else []
    out.append(("_sensor", rec.q_sensor))
    return out


def _score_step(rec: Record) -> dict[str, Any]:
    res: dict[str, Any] = {}
    for suffix, q in _frames(rec):
        parts = []
        for w in rec.reference.windows:
            parts.append(step_metrics(rec.t, q[:, w.joint], w.target, w.start, w.t0, w.t1))
        for k, v in _merge_worst(parts).items():
            res[k + suffix] = v
    res["directions"] = len(rec.reference.windows)
    return res


def _score_hold(rec: Record) -> dict[str, Any]:
    res: dict[str, Any] = {}
    for suffix, q in _frames(rec):
        parts = []
        for w in rec.reference.windows:
            for j in (0, 1):
                parts.append(hold_errors(rec.t, q[:, j], rec.q_ref[:, j], w.t1))
        for k, v in _merge_worst(parts).items():
            res[k + suffix] = v
    res["poses"] = len(rec.reference.windows)
    return res


def _score_track(rec: Record) -> dict[str, Any]:
    res: dict[str, Any] = {}
    w = rec.reference.windows[0]
    for suffix, q in _frames(rec):
        e = tracking_errors(rec.t, q[:, w.joint], rec.q_ref[:, w.joint], w.t0, w.t1)
        other = tracking_errors(rec.t, q[:, 1 - w.joint], rec.q_ref[:, 1 - w.joint], w.t0, w.t1)
        res["max_abs_error_deg" + suffix] = e["max_abs_error_deg"]
        res["rms_error_deg" + suffix] = e["rms_error_deg"]
        res["other_joint_max_abs_error_deg" + suffix] = other["max_abs_error_deg"]
    return res


def _score_cartesian(rec: Record, model: RobotModel) -> dict[str, Any]:
    res: dict[str, Any] = {}
    w = rec.reference.windows[0]
    p_ref = rec.reference.p
    assert p_ref is not None
    for suffix, q in _frames(rec):
        e = cartesian_errors(rec.t, q, p_ref, model.l1, model.l2, w.t0, w.t1)
        res["max_abs_error_mm" + suffix] = e["max_abs_error_mm"]
        res["rms_error_mm" + suffix] = e["rms_error_mm"]
        for j, name in ((0, "shoulder"), (1, "elbow")):
            te = tracking_errors(rec.t, q[:, j], rec.q_ref[:, j], w.t0, w.t1)
            res[f"{name}_max_abs_error_deg{suffix}"] = te["max_abs_error_deg"]
    return res


def _combine(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Worst case over several runs of one key (None, i.e. never settled, dominates)."""
    keys = [k for k in runs[0] if isinstance(runs[0][k], float | int) or runs[0][k] is None]
    out: dict[str, Any] = {}
    for k in keys:
        vals = [r.get(k) for r in runs]
        if k in ("directions", "poses"):
            out[k] = sum(int(v) for v in vals if v is not None)
        else:
            out[k] = _worst([None if v is None else float(v) for v in vals])
    return out


def score(
    experiments: list[Experiment], records: list[Record], model: RobotModel
) -> dict[str, dict[str, Any]]:
    """Results per key: step_* (the 30 deg figures at top level, each amplitude under
    ``by_amplitude``), accuracy_*, track_*, line_*, circle_300mm; worst case over the runs of
    a key (directions, start poses)."""
    grouped: dict[str, list[tuple[Experiment, dict[str, Any]]]] = {}
    for ex, rec in zip(experiments, records, strict=True):
        if ex.kind == "step":
            s = _score_step(rec)
        elif ex.kind == "hold":
            s = _score_hold(rec)
        elif ex.kind == "track":
            s = _score_track(rec)
        else:
            s = _score_cartesian(rec, model)
        grouped.setdefault(ex.key, []).append((ex, s))
    results: dict[str, dict[str, Any]] = {}
    for key, items in grouped.items():
        if items[0][0].kind == "step":
            by_amp = {f"{ex.amplitude_deg:g}": s for ex, s in items}
            main = by_amp.get("30", next(iter(by_amp.values())))
            results[key] = {**main, "amplitude_deg": 30.0 if "30" in by_amp else None}
            results[key]["by_amplitude"] = by_amp
        else:
            results[key] = _combine([s for _, s in items])
            results[key]["runs"] = [ex.detail for ex, _ in items]
    return results
