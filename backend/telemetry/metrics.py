"""Per-session summary metrics computed from decoded telemetry (pure numpy).

Used for a session's ``summary`` (stored when it ends) and for the robot-measured range of
motion of an assessment. Angles in rad, positions in m, speeds in m/s, times in s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from backend.telemetry.codec import SampleBlock
from controller.kinematics.planar import fk_batch
from controller.model.params import RobotModel, default_robot

__all__ = ["SUMMARY_CHANNELS", "measured_rom", "session_summary"]

_JOINTS = ("shoulder", "elbow")
# every data channel session_summary reads (besides t): a caller may decode only these
SUMMARY_CHANNELS: tuple[str, ...] = tuple(f"{p}_{j}" for p in ("q", "q_ref") for j in _JOINTS)


def _joint_angles(block: SampleBlock, prefix: str) -> np.ndarray | None:
    """(n, 2) angles of ``prefix`` (NaN where not measured), or None if a joint is absent."""
    cols = [block.values.get(f"{prefix}_{joint}") for joint in _JOINTS]
    if any(c is None for c in cols):
        return None
    return np.column_stack(cols)  # type: ignore[arg-type]


def _clean(x: Any) -> Any:
    """Non-finite floats -> None, recursively (summaries are stored and served as JSON)."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def measured_rom(block: SampleBlock) -> dict[str, float] | None:
    """Observed range of the measured angles ``q_shoulder`` / ``q_elbow``: ``{"shoulder_min",
    "shoulder_max", "elbow_min", "elbow_max"}`` in rad, or None without angle samples.

    The 0.5th and 99.5th percentiles are used instead of the raw extremes so that isolated
    sensor spikes do not widen the range."""
    q = _joint_angles(block, "q")
    if q is None:
        return None
    q = q[np.all(np.isfinite(q), axis=1)]
    if q.shape[0] < 2:
        return None
    lo = np.percentile(q, 0.5, axis=0)
    hi = np.percentile(q, 99.5, axis=0)
    out: dict[str, float] = {}
    for j, name in enumerate(_JOINTS):
        out[f"{name}_min"] = float(lo[j])
        out[f"{name}_max"] = float(hi[j])
    return out


def session_summary(block: SampleBlock, model: RobotModel | None = None) -> dict[str, Any]:
    """Summary of a session's telemetry (JSON-serialisable, SI units in the key names).

    ``samples``, ``duration_s``, ``rate_hz`` always; with ``q`` and ``q_ref``:
    ``rms_error_rad`` / ``max_abs_error_rad`` per joint; with ``q``: ``rom_rad`` (see
    :func:`measured_rom`), ``path_length_m`` and ``peak_ee_speed_m_s`` of the handle (FK of the
    measured angles averaged over 20 ms windows)."""
    model = model or default_robot()
    n = block.n
    out: dict[str, Any] = {"samples": n}
    if n == 0:
        return out
    duration = float(block.t[-1] - block.t[0])
    out["duration_s"] = duration
    out["rate_hz"] = (n - 1) / duration if duration > 0 else None
    q = _joint_angles(block, "q")
    q_ref = _joint_angles(block, "q_ref")
    if q is not None and q_ref is not None:
        err = q_ref - q
        err = err[np.all(np.isfinite(err), axis=1)]
    if q is not None and q_ref is not None and err.shape[0]:
        out["rms_error_rad"] = {
            name: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, name in enumerate(_JOINTS)
        }
        out["max_abs_error_rad"] = {
            name: float(np.max(np.abs(err[:, j]))) for j, name in enumerate(_JOINTS)
        }
    if q is not None:
        out["rom_rad"] = measured_rom(block)
        ok = np.all(np.isfinite(q), axis=1)
        p = fk_batch(q[ok], model.l1, model.l2)
        t = block.t[ok]
        n = int(ok.sum())
        dt = np.diff(t)
        if n >= 2 and bool(np.all(dt >= 0)) and float(np.median(dt)) > 0:
            # 20 ms moving average, then one point per window: sensor noise (about 0.6 mm per
            # sample at the handle) would otherwise dominate the path length.
            width = max(1, round(0.02 / float(np.median(dt))))
            m = (n // width) * width
            if m >= 2 * width:
                ps = p[:m].reshape(-1, width, 2).mean(axis=1)
                ts = t[:m].reshape(-1, width).mean(axis=1)
                step = np.linalg.norm(np.diff(ps, axis=0), axis=1)
                out["path_length_m"] = float(np.sum(step))
                dts = np.diff(ts)
                good = dts > 0
                if bool(good.any()):
                    out["peak_ee_speed_m_s"] = float(np.max(step[good] / dts[good]))
    return dict(_clean(out))
