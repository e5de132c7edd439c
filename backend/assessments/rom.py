"""The robot ROM assessment (issue 8): the envelope of joint angles a patient reached while
moving in a low-stiffness (active) mode, from a session's telemetry. Pure numpy.

Only samples in the controller's running state count (not a protective stop's controlled
vent, nor paused holds); the measured angles are low-pass filtered (6 Hz, zero phase) and the
0.5th / 99.5th percentiles give each joint's range, so that single-sample sensor spikes do not
widen it. The joint-space envelope (convex hull of the reached (shoulder, elbow) points) is
returned for display.

The result is proposed, never applied: ``POST /api/v1/sessions/{id}/rom-assessment`` records it
as an assessment, and only the therapist's explicit ``POST /api/v1/assessments/{id}/apply-rom``
(``{"confirm": true}``) changes the patient's ROM.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError

from backend.reports.analysis import RUNTIME_STATE_CODES
from backend.reports.metrics import lowpass
from backend.telemetry.codec import SampleBlock

__all__ = ["RomEnvelope", "rom_envelope"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RomEnvelope:
    """Per-joint range (rad), the convex hull of reached joint points ``hull`` (M, 2) rad, the
    number of samples used and their duration (s)."""

    shoulder_min: float
    shoulder_max: float
    elbow_min: float
    elbow_max: float
    hull: FloatArray
    samples: int
    duration_s: float

    def rom(self) -> dict[str, float]:
        return {"shoulder_min": self.shoulder_min, "shoulder_max": self.shoulder_max,
                "elbow_min": self.elbow_min, "elbow_max": self.elbow_max}


def rom_envelope(block: SampleBlock, min_samples: int = 50) -> RomEnvelope | None:
    """The envelope of ``block`` (see the module doc), or None with fewer than ``min_samples``
    usable samples."""
    v = block.values
    if "q_shoulder" not in v or "q_elbow" not in v:
        return None
    q = np.column_stack([v["q_shoulder"], v["q_elbow"]])
    keep = np.isfinite(q).all(axis=1)
    state = v.get("state")
    if state is not None and bool(np.isfinite(state).all()):
        keep &= state == RUNTIME_STATE_CODES["running"]
    if int(keep.sum()) < min_samples:
        return None
    t = block.t[keep]
    q = q[keep]
    dt = np.diff(t)
    fs = float(1.0 / np.median(dt[dt > 0])) if bool((dt > 0).any()) else 0.0
    if fs > 12.0:
        q = lowpass(q, fs, 6.0)
    lo = np.percentile(q, 0.5, axis=0)
    hi = np.percentile(q, 99.5, axis=0)
    inside = q[((q >= lo) & (q <= hi)).all(axis=1)]
    step = max(1, inside.shape[0] // 20_000)
    pts = inside[::step]
    try:
        hull = pts[ConvexHull(pts).vertices] if pts.shape[0] >= 3 else pts
    except QhullError:  # all points on a line (one joint did not move)
        hull = pts[[int(np.argmin(pts[:, 0] + pts[:, 1])), int(np.argmax(pts[:, 0] + pts[:, 1]))]]
    return RomEnvelope(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]),
                       np.asarray(hull, dtype=np.float64), int(q.shape[0]),
                       float(t[-1] - t[0]))
