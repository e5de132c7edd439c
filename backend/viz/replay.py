"""Replay of a recorded session on the ghost arm, from its stored telemetry, at 1x, 2x or 4x.

:func:`track_from_block` turns a :class:`backend.telemetry.codec.SampleBlock` (the stored
samples: ``t`` s since session start, SI channels) into a :class:`backend.viz.playback.Track`:
the measured angles move the ghost, the reference angles the target, the ``state`` channel the
label; the drawn path is the reference's hand path. Long sessions are decimated to at most
:data:`MAX_RATE_HZ` (the player interpolates between samples, so 4x still moves smoothly).
:func:`load_replay` reads the session (404 for another clinic's) in a worker thread's DB
session.
"""

from __future__ import annotations

import uuid

import numpy as np
from sqlalchemy.orm import Session

from backend.core.errors import ValidationProblem
from backend.telemetry.codec import SampleBlock
from backend.telemetry.service import load_block, session_is
from backend.viz.playback import PlaybackError, Track
from controller.kinematics.planar import fk_batch
from controller.model.params import RobotModel

__all__ = ["MAX_RATE_HZ", "REPLAY_CHANNELS", "REPLAY_SPEEDS", "load_replay", "track_from_block"]

REPLAY_SPEEDS = (1.0, 2.0, 4.0)
REPLAY_CHANNELS = ("q_shoulder", "q_elbow", "q_ref_shoulder", "q_ref_elbow", "state")
MAX_RATE_HZ = 100.0
MAX_PATH_POINTS = 2000


def _decimate(t: np.ndarray, rate: float) -> np.ndarray:
    """Indices keeping at most one sample per 1/rate s (first and last kept)."""
    if t.shape[0] < 3:
        return np.arange(t.shape[0])
    bins = np.floor((t - t[0]) * rate).astype(np.int64)
    keep = np.flatnonzero(np.diff(bins, prepend=bins[0] - 1) != 0)
    if keep[-1] != t.shape[0] - 1:
        keep = np.append(keep, t.shape[0] - 1)
    return keep


def track_from_block(block: SampleBlock, model: RobotModel, title: str) -> Track:
    """The replay track of ``block`` (see the module doc). Raises :class:`PlaybackError` when
    no sample has measured joint angles."""
    v = block.values
    if block.n == 0 or "q_shoulder" not in v or "q_elbow" not in v:
        raise PlaybackError("the session has no stored telemetry with joint angles to replay")
    q = np.column_stack((v["q_shoulder"], v["q_elbow"])).astype(np.float64)
    ok = np.all(np.isfinite(q), axis=1)
    if not bool(ok.any()):
        raise PlaybackError("the session's stored joint angles are all missing (NaN)")
    idx = np.flatnonzero(ok)
    t = np.asarray(block.t, dtype=np.float64)[idx]
    order = np.argsort(t, kind="stable")
    idx, t = idx[order], t[order]
    keep = _decimate(t, MAX_RATE_HZ)
    idx, t = idx[keep], t[keep]
    q_ref = None
    if "q_ref_shoulder" in v and "q_ref_elbow" in v:
        q_ref = np.column_stack((v["q_ref_shoulder"][idx], v["q_ref_elbow"][idx]))
    state = np.asarray(v["state"], dtype=np.float64)[idx] if "state" in v else None
    src = q_ref if q_ref is not None and bool(np.isfinite(q_ref).all(axis=1).any()) else q[idx]
    path = fk_batch(src, model.l1, model.l2)
    if path.shape[0] > MAX_PATH_POINTS:
        path = path[np.linspace(0, path.shape[0] - 1, MAX_PATH_POINTS).astype(int)]
    return Track(
        kind="replay", title=title, t=t - t[0], q=q[idx], q_ref=q_ref, state=state, path=path,
        l1=model.l1, l2=model.l2,
    )  # fmt: skip


def load_replay(
    db: Session, clinic_id: uuid.UUID, session_id: uuid.UUID, model: RobotModel
) -> Track:
    """The replay track of a stored session of ``clinic_id`` (blocking; 404 for others')."""
    s = session_is(db, clinic_id, session_id)
    block = load_block(db, clinic_id, session_id, REPLAY_CHANNELS)
    try:
        when = s.started_at.strftime("%Y-%m-%d %H:%M") if s.started_at else "not started"
        return track_from_block(block, model, f"session of {when} ({s.status})")
    except PlaybackError as exc:
        raise ValidationProblem(str(exc), field="session_id") from None
