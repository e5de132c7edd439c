"""Per-session and per-repetition analysis of stored telemetry, versioned.

:func:`analyse_block` is pure (a :class:`~backend.telemetry.codec.SampleBlock` plus the
session's context in, a JSON-serialisable dict out, SI units); :func:`analyse_session` loads a
session's telemetry and context from the database. Results are stored per (session,
:data:`ANALYSIS_VERSION`) by ``backend.reports.service`` so that a fixed analysis can be re-run
over old sessions and old results stay reproducible (Kinarm's re-analysis advisory,
clinical.md section 1.2). Bump the version whenever a change can alter any number.

Signals (docs/reports.md has the full definitions):

- clinical metrics use the MEASURED angles ``q_*`` (and the commanded ``q_ref_*``); the true
  angles ``q_true_*`` appear only in ``twin_only`` metrics, and only when present;
- measured angles are low-pass filtered (zero-phase Butterworth, :data:`FILTER_FC` Hz) before
  any derivative or extreme; the hand position is their forward kinematics;
- the running state (``state`` channel = running) selects the samples of the exercise; the
  protective stop is the holding state (or, without a state channel, the stop events).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backend.reports import metrics as m
from backend.reports.definitions import METRIC_BY_KEY
from backend.reports.repetitions import (
    Segment,
    checkpoint_tolerance,
    checkpoints_from_spec,
    segment_by_checkpoints,
    segment_by_speed,
)
from backend.telemetry.codec import SampleBlock
from controller.kinematics.planar import fk_batch
from controller.model.params import RobotModel, default_robot

__all__ = [
    "ACTIVE_MODES",
    "ANALYSIS_VERSION",
    "FILTER_FC",
    "RUNTIME_STATE_CODES",
    "SessionContext",
    "StopEvent",
    "analyse_block",
    "stop_intervals_from_events",
]

ANALYSIS_VERSION = "1.0.0"
FILTER_FC = 6.0  # Hz, low-pass of the measured angles (reaching kinematics: 6-10 Hz is usual)
ACTIVE_MODES = frozenset({"active-constrained", "active-assistive"})
#: The ``state`` channel's codes (the order of ``controller.runtime.states.State``, as written by
#: ``controller.link.telemetry.STATE_CODES``; the backend may not import the runtime, a test
#: checks that both agree).
RUNTIME_STATE_CODES: dict[str, int] = {
    "idle": 0, "armed": 1, "running": 2, "paused": 3, "holding": 4, "estopped": 5, "fault": 6,
}
_JOINTS = ("shoulder", "elbow")


@dataclass(frozen=True, slots=True)
class StopEvent:
    """A session event relevant to stops: ``t`` s since the session start, ``kind`` (stop,
    estop, state_change, ...), ``data`` as stored."""

    t: float | None
    kind: str
    data: dict[str, Any] | None = None


@dataclass(frozen=True, slots=True)
class SessionContext:
    """What the analysis needs besides telemetry: the exercise ``mode`` and ``spec`` (JSON of
    ``controller.trajectory.ExerciseSpec``), the robot ``model``, the patient's ``envelope``
    (``controller.model.patient.PatientEnvelope``, ADL geometry only) and stop-related
    ``events``."""

    mode: str | None = None
    spec: dict[str, Any] | None = None
    model: RobotModel | None = None
    envelope: Any = None
    events: Sequence[StopEvent] = field(default_factory=tuple)


def _cols(block: SampleBlock, prefix: str) -> np.ndarray | None:
    cols = [block.values.get(f"{prefix}_{j}") for j in _JOINTS]
    if any(c is None for c in cols):
        return None
    out = np.column_stack(cols)  # type: ignore[arg-type]
    return out if bool(np.isfinite(out).any()) else None


def stop_intervals_from_events(
    events: Sequence[StopEvent], t_end: float
) -> list[tuple[float, float, str]]:
    """(t_start, t_end, "holding" | "estopped") intervals from session events: a ``stop`` (the
    controller's protective stop) or ``estop`` event with a time opens one; the next
    ``state_change`` to running (or the next stop) closes it; ``t_end`` closes the last."""
    timed = sorted((e for e in events if e.t is not None), key=lambda e: float(e.t or 0.0))
    out: list[tuple[float, float, str]] = []
    open_at: tuple[float, str] | None = None
    for e in timed:
        t = float(e.t or 0.0)
        if e.kind in ("stop", "estop"):
            if open_at is not None:
                out.append((open_at[0], t, open_at[1]))
            open_at = (t, "estopped" if e.kind == "estop" else "holding")
        elif (e.kind == "state_change" and open_at is not None
              and (e.data or {}).get("to") == "running"):
            out.append((open_at[0], t, open_at[1]))
            open_at = None
    if open_at is not None:
        out.append((open_at[0], max(t_end, open_at[0]), open_at[1]))
    return out


def _rate_of(t: np.ndarray) -> float:
    dt = np.diff(t)
    dt = dt[dt > 0]
    return float(1.0 / np.median(dt)) if dt.shape[0] else 0.0


def _median(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def _stops(block: SampleBlock, t: np.ndarray, ctx: SessionContext) -> dict[str, Any]:
    state = block.values.get("state")
    codes = RUNTIME_STATE_CODES
    if state is not None and bool(np.isfinite(state).all()):
        holding = state == codes["holding"]
        entries = int(np.count_nonzero(np.diff(holding.astype(np.int8)) == 1) + int(holding[0]))
        return {
            "source": "state_channel",
            "running": state == codes["running"],
            "time_running": m.time_in(state == codes["running"], t),
            "time_paused": m.time_in(state == codes["paused"], t),
            "time_protective_stop": m.time_in(holding, t),
            "time_estop": m.time_in(state == codes["estopped"], t),
            "protective_stops": entries,
        }
    intervals = stop_intervals_from_events(ctx.events, float(t[-1]) if t.shape[0] else 0.0)
    held = sum(b - a for a, b, k in intervals if k == "holding")
    est = sum(b - a for a, b, k in intervals if k == "estopped")
    stopped = np.zeros(t.shape[0], dtype=bool)
    for a, b, _ in intervals:
        stopped |= (t >= a) & (t < b)
    return {
        "source": "events" if intervals else "none",
        "running": ~stopped,
        "time_running": m.time_in(~stopped, t),
        "time_paused": None,
        "time_protective_stop": float(held),
        "time_estop": float(est),
        "protective_stops": sum(1 for *_, k in intervals if k == "holding"),
    }


def _segments(
    ctx: SessionContext,
    model: RobotModel,
    p_ref: np.ndarray | None,
    speed: np.ndarray,
    fs: float,
    running: np.ndarray,
    notes: list[str],
) -> tuple[list[Segment], str, int | None]:
    if ctx.spec is not None and p_ref is not None:
        try:
            cp = checkpoints_from_spec(ctx.spec, model, ctx.envelope)
        except (ValueError, TypeError) as exc:
            notes.append(f"the exercise could not be planned again ({exc!s:.200}); "
                         "movements found from the speed instead")
        else:
            if float(np.hypot(*(cp.far - cp.start))) > 2 * checkpoint_tolerance(cp):
                return segment_by_checkpoints(p_ref, running, cp), "spec", cp.repetitions
            notes.append("the exercise path is shorter than 1 cm: movements found from the speed")
    return segment_by_speed(speed, fs, running), "speed", None


def _window_metrics(
    sl: slice,
    t: np.ndarray,
    fs: float,
    q: np.ndarray,
    qf: np.ndarray,
    qd: np.ndarray,
    p: np.ndarray,
    speed: np.ndarray,
    q_ref: np.ndarray | None,
    p_ref: np.ndarray | None,
    active_mode: bool,
    per_rep: bool = True,
) -> dict[str, float | None]:
    """Metrics of the samples ``sl`` (a slice: one repetition; or an index array: the whole
    session's running samples, ``per_rep=False``, which skips the per-movement metrics)."""
    out: dict[str, float | None] = {}
    v = speed[sl]
    moving = v > 0.05 * float(v.max()) if v.shape[0] else v.astype(bool)
    out["mean_speed"] = float(v[moving].mean()) if bool(moving.any()) else None
    out["peak_speed"] = float(v.max()) if v.shape[0] else None
    out["path_length"] = length = m.path_length(p[sl])
    if per_rep:
        out["movement_time"] = m.movement_time(v, fs) if v.shape[0] else None
        out["velocity_peaks"] = float(m.velocity_peaks(v, fs)) if v.shape[0] else None
        ok = v.shape[0] >= 3 and float(v.max()) > 1e-4
        out["sparc"] = m.sparc(v, fs) if ok else None
        out["ldlj"] = m.log_dimensionless_jerk(v, fs) if ok else None
    lo, hi = m.rom_reached(qf[sl])
    for j, name in enumerate(_JOINTS):
        out[f"rom_{name}_min"], out[f"rom_{name}_max"] = float(lo[j]), float(hi[j])
        out[f"rom_{name}"] = float(hi[j] - lo[j])
    if q_ref is not None and p_ref is not None:
        rms, mx = m.tracking_errors(q_ref[sl], q[sl])
        for j, name in enumerate(_JOINTS):
            out[f"rms_error_{name}"], out[f"max_error_{name}"] = float(rms[j]), float(mx[j])
        out["rms_error_cartesian"], out["max_error_cartesian"] = m.cartesian_errors(
            p_ref[sl], p[sl]
        )
        if per_rep:
            ref_length = m.path_length(p_ref[sl])  # = metrics.path_length_ratio, one pass less
            out["path_length_ratio"] = length / ref_length if ref_length >= 1e-3 else None
            out["initial_direction_error"] = m.initial_direction_error(p[sl], p_ref[sl])
        if active_mode:
            # sample intervals; a jump across a pause or a gap counts as one nominal interval
            dt = np.minimum(np.diff(t[sl], append=t[sl][-1:]), 5.0 / fs)
            out["drive_share"] = m.drive_share(qf[sl], q_ref[sl], qd[sl], dt)
    return out


def analyse_block(block: SampleBlock, ctx: SessionContext | None = None) -> dict[str, Any]:
    """Analysis of one session's samples (sorted by seq). Returns ``{"analysis_version",
    "info": {samples, rate_hz, duration_s, segmentation, mode, stop_source, twin_only_present,
    notes}, "session": {metric key: SI value | None}, "repetitions": [{"index", "t_start",
    "t_end", "complete", "metrics": {...}}]}``; keys are those of
    :data:`backend.reports.definitions.METRICS`."""
    ctx = ctx or SessionContext()
    model = ctx.model or default_robot()
    notes: list[str] = []
    info: dict[str, Any] = {"samples": block.n, "mode": ctx.mode, "notes": notes}
    out: dict[str, Any] = {"analysis_version": ANALYSIS_VERSION, "info": info, "session": {},
                           "repetitions": []}
    q_all = _cols(block, "q")
    if block.n < 10 or q_all is None:
        notes.append("no joint-angle telemetry to analyse")
        info.update(rate_hz=None, duration_s=None, segmentation="none", stop_source="none",
                    twin_only_present=False)
        return out
    finite = np.isfinite(q_all).all(axis=1)
    if not bool(finite.all()):
        notes.append(f"{int((~finite).sum())} samples without a measured angle were skipped")
        block = block.select(finite)
        q_all = q_all[finite]
    t = block.t
    fs = _rate_of(t)
    info["rate_hz"] = fs
    info["duration_s"] = float(t[-1] - t[0])
    q = q_all
    qf = m.lowpass(q, fs, FILTER_FC) if fs > 2 * FILTER_FC else q.copy()
    # derivatives on the nominal uniform grid (timestamp jitter is ~1 % of a tick)
    qd = np.gradient(qf, 1.0 / fs, axis=0)
    p = fk_batch(qf, model.l1, model.l2)
    speed = m.speed_profile(p, 1.0 / fs)
    q_ref = _cols(block, "q_ref")
    if q_ref is not None and not bool(np.isfinite(q_ref).all()):
        notes.append("the commanded angles are incomplete: tracking metrics skipped")
        q_ref = None
    p_ref = fk_batch(q_ref, model.l1, model.l2) if q_ref is not None else None
    stops = _stops(block, t, ctx)
    running = np.asarray(stops.pop("running"), dtype=bool)
    info["stop_source"] = stops.pop("source")
    sess: dict[str, Any] = out["session"]
    sess.update(stops)
    if not bool(running.any()):
        notes.append("no sample in the running state")
        running = np.ones(block.n, dtype=bool)
    active_mode = ctx.mode in ACTIVE_MODES
    run: slice | np.ndarray = slice(None) if bool(running.all()) else np.flatnonzero(running)
    whole = _window_metrics(run, t, fs, q, qf, qd, p, speed, q_ref, p_ref, active_mode,  # type: ignore[arg-type]
                            per_rep=False)
    for k in ("rms_error_shoulder", "rms_error_elbow", "max_error_shoulder", "max_error_elbow",
              "rms_error_cartesian", "max_error_cartesian", "rom_shoulder_min", "rom_shoulder_max",
              "rom_shoulder", "rom_elbow_min", "rom_elbow_max", "rom_elbow", "mean_speed",
              "peak_speed", "path_length", "drive_share"):
        sess[k] = whole.get(k)
    segs, how, prescribed = _segments(ctx, model, p_ref, speed, fs, running, notes)
    info["segmentation"] = how
    reps: list[dict[str, Any]] = out["repetitions"]
    for idx, s in enumerate(segs):
        if s.end - s.start < 3:
            continue
        rm = _window_metrics(slice(s.start, s.end), t, fs, q, qf, qd, p, speed, q_ref, p_ref,
                             active_mode)
        reps.append({"index": idx, "t_start": float(t[s.start]), "t_end": float(t[s.end - 1]),
                     "complete": s.complete, "metrics": rm})
    done = [r for r in reps if r["complete"]]
    sess["repetitions_completed"] = len(done)
    sess["repetitions_prescribed"] = prescribed
    for k in ("movement_time", "path_length_ratio", "initial_direction_error", "velocity_peaks",
              "sparc", "ldlj"):
        sess[k] = _median([r["metrics"].get(k) for r in done])
    q_true = _cols(block, "q_true")
    info["twin_only_present"] = q_true is not None and bool(np.isfinite(q_true).all())
    if info["twin_only_present"]:
        assert q_true is not None
        for j, name in enumerate(_JOINTS):
            e = q[running, j] - q_true[running, j]
            sess[f"sensor_error_rms_{name}"] = float(np.sqrt(np.mean(e * e)))
            if q_ref is not None:
                e = q_ref[running, j] - q_true[running, j]
                sess[f"true_rms_error_{name}"] = float(np.sqrt(np.mean(e * e)))
    for k, v in list(sess.items()):
        if k not in METRIC_BY_KEY:
            raise KeyError(f"analysis produced {k!r}, which has no metric definition")
        if isinstance(v, float) and not math.isfinite(v):
            sess[k] = None
    return out
