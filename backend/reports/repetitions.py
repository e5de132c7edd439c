"""Splitting a session's samples into repetitions (pure numpy, no database).

Primary method, ``"spec"``: the exercise specification is planned again
(``controller.trajectory.plan``) only to learn its geometry: the point where a repetition starts,
the point of the pass farthest from it ("far point") and where it ends (the start again for
closed paths and paths that return; the far end for paths that go back and forth, whose odd
repetitions run backwards). A repetition is then read off the COMMANDED hand path: it begins at
the last sample near its start point before the reference heads for the far point, and it is
complete when the reference, having been near the far point, reaches its end point. "Near" is
within :func:`checkpoint_tolerance`. The commanded path is used because it is what progresses in
every mode (the plan in passive mode, the arm-dragged reference in the active modes).

Fallback, ``"speed"`` (no specification, or one that cannot be planned): movements are the runs
of measured hand speed above 10 % of the session's 99th percentile speed, runs closer than
0.25 s merged, runs shorter than 0.3 s dropped. They are movements, not checked repetitions.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "Checkpoints",
    "Segment",
    "checkpoint_tolerance",
    "checkpoints_from_spec",
    "segment_by_checkpoints",
    "segment_by_speed",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class Segment:
    """Samples ``[start, end)`` of one repetition; ``complete`` when it reached its end."""

    start: int
    end: int
    complete: bool


@dataclass(frozen=True, slots=True)
class Checkpoints:
    """Hand points (m, (2,) each) of a repetition: ``start``, ``far``, ``end``; ``alternate``:
    odd repetitions swap start and end (back-and-forth open paths); ``repetitions`` prescribed."""

    start: FloatArray
    far: FloatArray
    end: FloatArray
    alternate: bool
    repetitions: int

    def of(self, k: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(start, far, end) of repetition ``k`` (from 0)."""
        if self.alternate and k % 2 == 1:
            return self.end, self.start, self.start
        return self.start, self.far, self.end


def checkpoints_from_spec(spec: Any, model: Any, envelope: Any = None) -> Checkpoints:
    """Checkpoints of an ``ExerciseSpec`` (or its JSON dict) for ``model`` (RobotModel) and the
    patient's ``envelope`` (only ADL presets depend on it). Raises ValueError (pydantic's, or
    the planner's TrajectoryError) when the spec cannot be planned. Planning costs ~15 ms, so
    results are cached per (canonical spec, model, envelope)."""
    from controller.trajectory import ExerciseSpec

    es = spec if isinstance(spec, ExerciseSpec) else ExerciseSpec.model_validate(spec)
    key = json.dumps(es.model_dump(mode="json"), sort_keys=True)
    return _planned_checkpoints(key, _Key(model, str(id(model))), _Key(envelope, repr(envelope)))


class _Key:
    """A cache key for an object: compared by ``key`` (a string), carrying the object."""

    __slots__ = ("key", "obj")

    def __init__(self, obj: Any, key: str) -> None:
        self.obj, self.key = obj, key

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Key) and other.key == self.key


@functools.lru_cache(maxsize=256)
def _planned_checkpoints(spec_json: str, model: _Key, envelope: _Key) -> Checkpoints:
    from controller.trajectory import ExerciseSpec, plan

    planned = plan(ExerciseSpec.model_validate_json(spec_json), None, model.obj, envelope.obj)
    n = max(2, int(planned.pass_duration * 50.0) + 1)
    x = planned.evaluate(np.linspace(0.0, planned.pass_duration, n))
    p = np.asarray(x.p, dtype=np.float64)
    start = p[0]
    far = p[int(np.argmax(np.hypot(*(p - start).T)))]
    return Checkpoints(start, far, p[-1], planned.alternates, int(planned.repetitions))


def checkpoint_tolerance(cp: Checkpoints) -> float:
    """Radius (m) of "near a checkpoint": 15 % of the start-to-far distance, within 5..20 mm."""
    d = float(np.hypot(*(cp.far - cp.start)))
    return float(np.clip(0.15 * d, 0.005, 0.02))


def _runs(mask: BoolArray) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Start indices and (exclusive) end indices of the runs of True in ``mask``."""
    m = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(m)
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def segment_by_checkpoints(
    p_ref: FloatArray, active: BoolArray, cp: Checkpoints, tol: float | None = None
) -> list[Segment]:
    """Repetitions of the commanded hand path ``p_ref`` (N, 2) m, using only samples where
    ``active`` (N,) (the running state). At most ``cp.repetitions`` repetitions; the last may be
    incomplete (the reference left its start but never reached the end)."""
    tol = checkpoint_tolerance(cp) if tol is None else tol
    n = p_ref.shape[0]
    cache: dict[bytes, tuple[FloatArray, npt.NDArray[np.intp], npt.NDArray[np.intp]]] = {}

    def near(point: FloatArray) -> tuple[FloatArray, npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        key = point.tobytes()
        if key not in cache:
            d = np.hypot(p_ref[:, 0] - point[0], p_ref[:, 1] - point[1])
            cache[key] = (d, *_runs((d <= tol) & active))
        return cache[key]

    def closest(d: FloatArray, a: int, b: int, last: bool) -> int:
        """In run [a, b): the last (or first) sample within 0.1 mm of the run's closest one
        (a rest at the point is a plateau: its last sample starts, its first ends)."""
        seg = d[a:b]
        idx = np.flatnonzero(seg <= float(seg.min()) + 1e-4)
        return a + int(idx[-1] if last else idx[0])

    out: list[Segment] = []
    i = 0
    for k in range(cp.repetitions):
        s_pt, f_pt, e_pt = cp.of(k)
        s_d, s_on, s_off = near(s_pt)
        _, f_on, _ = near(f_pt)
        e_d, e_on, e_off = near(e_pt)
        later = f_on[f_on >= i]
        if later.shape[0] == 0:  # never reached the far point again: an attempt at most
            moved = _left_start(p_ref, active, i, s_pt, tol)
            if moved is not None:
                out.append(Segment(moved, n, False))
            break
        far_at = int(later[0])
        # the start region's last run that still covers i or later and ends before far_at
        left = np.flatnonzero((s_off > i) & (s_off <= far_at))
        if left.shape[0]:
            r = int(left[-1])
            start = closest(s_d, max(int(s_on[r]), i), int(s_off[r]), last=True)
        else:
            start = i
        ends = np.flatnonzero(e_on >= far_at)
        if ends.shape[0] == 0:
            out.append(Segment(start, n, False))
            break
        r = int(ends[0])
        end = closest(e_d, int(e_on[r]), int(e_off[r]), last=False) if e_on[r] > far_at else far_at
        end = max(end, start + 1)
        out.append(Segment(start, end + 1, True))
        i = end
    return out


def _left_start(
    p_ref: FloatArray, active: BoolArray, i: int, start: FloatArray, tol: float
) -> int | None:
    """Index where the reference, after ``i``, first got farther than 2 x ``tol`` from the
    start point while active (an attempted repetition), or None."""
    d = np.hypot(p_ref[i:, 0] - start[0], p_ref[i:, 1] - start[1])
    away = np.flatnonzero((d > 2 * tol) & active[i:])
    if away.shape[0] == 0:
        return None
    near = np.flatnonzero(d[: away[0]] <= tol)
    return i + (int(near[-1]) if near.shape[0] else int(away[0]))


def segment_by_speed(
    speed: FloatArray,
    fs: float,
    active: BoolArray,
    threshold: float = 0.1,
    merge_gap: float = 0.25,
    min_duration: float = 0.3,
) -> list[Segment]:
    """Movements: runs of ``speed`` (N,) m/s (at ``fs`` Hz, ``active`` samples only) above
    ``threshold`` x the 99th percentile speed; see the module doc."""
    if speed.shape[0] == 0 or not bool(active.any()):
        return []
    ref = float(np.percentile(speed[active], 99))
    if ref <= 1e-4:
        return []
    on, off = _runs((speed > threshold * ref) & active)
    if on.shape[0] == 0:
        return []
    gap = max(1, round(merge_gap * fs))
    keep_on, keep_off = [int(on[0])], [int(off[0])]
    for a, b in zip(on[1:].tolist(), off[1:].tolist(), strict=True):
        if a - keep_off[-1] < gap:
            keep_off[-1] = b
        else:
            keep_on.append(a)
            keep_off.append(b)
    shortest = round(min_duration * fs)
    return [
        Segment(a, b, True) for a, b in zip(keep_on, keep_off, strict=True) if b - a >= shortest
    ]
