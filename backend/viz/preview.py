"""Exercise preview on the ghost arm, from the samples of ``POST /api/v1/exercises/preview``.

:func:`track_from_preview` turns a :class:`backend.exercises.preview.PreviewResult` (API units:
``t`` s, ``q_deg`` degrees, ``path_mm`` millimetres) into a :class:`backend.viz.playback.Track`
in SI; :func:`run_preview` computes the preview with the exercises service (same feasibility
checks, same audit of a patient read) and returns it with the track. The player's preview
speeds are 0.25x, 0.5x, 1x, 2x and 4x.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import Request
from sqlalchemy.orm import Session

from backend.core.security import Principal
from backend.exercises.preview import PreviewRequest, PreviewResult, preview
from backend.viz.playback import PlaybackError, Track
from controller.model import units
from controller.model.params import RobotModel

__all__ = ["run_preview", "track_from_preview"]


def track_from_preview(result: PreviewResult | dict[str, Any], model: RobotModel) -> Track:
    """The ghost-arm track of a preview result (the planned joint angles; the path drawn is
    the planned hand path). Raises :class:`PlaybackError` when the preview has no samples
    (an exercise that could not be planned)."""
    data = result.model_dump() if isinstance(result, PreviewResult) else dict(result)
    t = np.asarray(data.get("t") or [], dtype=np.float64)
    q_deg = np.asarray(data.get("q_deg") or [], dtype=np.float64).reshape(-1, 2)
    path_mm = np.asarray(data.get("path_mm") or [], dtype=np.float64).reshape(-1, 2)
    if t.shape[0] < 2 or q_deg.shape[0] != t.shape[0]:
        notes = "; ".join(str(n) for n in data.get("notes") or []) or "no samples"
        raise PlaybackError(f"the exercise cannot be previewed: {notes}")
    q = units.deg(q_deg)
    title = f"{data.get('space') or 'exercise'} path, {t[-1] - t[0]:.1f} s"
    if not data.get("feasible", True):
        title += " (NOT feasible: see the violations)"
    return Track(
        kind="preview", title=title, t=t - t[0], q=q, q_ref=q, path=units.mm(path_mm),
        l1=model.l1, l2=model.l2,
    )  # fmt: skip


def run_preview(
    db: Session,
    principal: Principal,
    req: PreviewRequest,
    request: Request | None,
    model: RobotModel,
) -> tuple[PreviewResult, Track]:
    """Plan ``req`` as ``POST /exercises/preview`` does and build its track (blocking)."""
    result = preview(db, principal, req, request)
    return result, track_from_preview(result, model)
