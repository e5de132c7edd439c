"""A patient's progress over sessions (pure: plain rows in, a JSON-serialisable dict out).

- metric trends: per metric of :data:`TREND_METRICS`, the session values (display units) by
  date, first / last / change and the least-squares slope per week; ``improving`` says whether
  the slope goes the metric's better way;
- standard tests (``backend.reports.standard_tests``): the same, only over sessions of one
  standard test with the same analysis version (the comparable series);
- clinical scales: FMA-UE totals, Modified Ashworth per joint (``1+`` plotted as 1.5) and pain
  (0-10) from sessions (before/after) and assessments;
- adherence to each therapy plan overlapping the period: per prescribed exercise, sessions
  done (completed sessions of that exercise) over sessions prescribed
  (``sessions_per_week`` x the weeks of the plan inside the period, up to today).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backend.reports.definitions import METRIC_BY_KEY, to_display

__all__ = ["TREND_METRICS", "PlanRow", "SessionRow", "build_progress", "mas_value"]

TREND_METRICS: tuple[str, ...] = (
    "rom_shoulder",
    "rom_elbow",
    "rms_error_shoulder",
    "rms_error_elbow",
    "rms_error_cartesian",
    "mean_speed",
    "movement_time",
    "path_length_ratio",
    "velocity_peaks",
    "sparc",
    "ldlj",
    "drive_share",
    "repetitions_completed",
    "time_protective_stop",
)
_MAS = {"0": 0.0, "1": 1.0, "1+": 1.5, "2": 2.0, "3": 3.0, "4": 4.0}


def mas_value(grade: str) -> float:
    """Modified Ashworth grade as a number for plotting (``1+`` = 1.5)."""
    return _MAS[grade]


@dataclass(frozen=True, slots=True)
class SessionRow:
    """One session of the patient with what the report needs (SI metrics)."""

    id: str
    when: dt.datetime
    status: str
    exercise_id: str
    exercise_name: str
    mode: str
    pain_before: int | None
    pain_after: int | None
    metrics: dict[str, float | None] = field(default_factory=dict)
    analysis_version: str | None = None
    standard_test: str | None = None


@dataclass(frozen=True, slots=True)
class PlanRow:
    id: str
    name: str
    status: str
    start: dt.date
    end: dt.date
    items: Sequence[tuple[str, str, int]]  # (exercise id, exercise name, sessions per week)


def _iso(t: dt.datetime) -> str:
    return t.astimezone(dt.UTC).isoformat().replace("+00:00", "Z")


def _trend(key: str, points: list[tuple[dt.datetime, float]]) -> dict[str, Any]:
    m = METRIC_BY_KEY[key]
    out: dict[str, Any] = {"key": key, "display": m.display, "unit": m.unit, "n": len(points),
                           "points": [{"date": _iso(d), "value": v} for d, v in points]}
    if not points:
        out.update(first=None, last=None, change=None, slope_per_week=None, improving=None)
        return out
    vals = np.array([v for _, v in points])
    out.update(first=float(vals[0]), last=float(vals[-1]), change=float(vals[-1] - vals[0]))
    slope = None
    if len(points) >= 2:
        days = np.array([(d - points[0][0]).total_seconds() / 86400.0 for d, _ in points])
        if float(np.ptp(days)) >= 1.0:  # a slope over less than a day is noise
            slope = float(np.polyfit(days, vals, 1)[0] * 7.0)
    out["slope_per_week"] = slope
    if slope is None or m.better is None or slope == 0:
        out["improving"] = None
    else:
        out["improving"] = (slope > 0) == (m.better == "higher")
    return out


def _series(rows: Sequence[SessionRow], key: str) -> list[tuple[dt.datetime, float]]:
    m = METRIC_BY_KEY[key]
    pts = []
    for r in rows:
        v = to_display(m, r.metrics.get(key))
        if v is not None:
            pts.append((r.when, v))
    return pts


def _adherence(
    plans: Sequence[PlanRow], rows: Sequence[SessionRow], start: dt.date | None, end: dt.date
) -> list[dict[str, Any]]:
    out = []
    for p in plans:
        lo = max(p.start, start) if start else p.start
        hi = min(p.end, end)
        if hi < lo:
            continue
        days = (hi - lo).days + 1
        items = []
        total_rx = total_done = 0
        for ex_id, ex_name, per_week in p.items:
            rx = round(per_week * days / 7.0)
            done = sum(
                1 for r in rows
                if r.exercise_id == ex_id and r.status == "completed" and lo <= r.when.date() <= hi
            )
            total_rx += rx
            total_done += done
            items.append({"exercise_id": ex_id, "exercise": ex_name, "sessions_per_week": per_week,
                          "prescribed": rx, "done": done,
                          "adherence": (done / rx) if rx else None})
        out.append({"plan_id": p.id, "name": p.name, "status": p.status,
                    "from": lo.isoformat(), "to": hi.isoformat(), "items": items,
                    "prescribed": total_rx, "done": total_done,
                    "adherence": (total_done / total_rx) if total_rx else None})
    return out


def build_progress(
    patient: dict[str, Any],
    rows: Sequence[SessionRow],
    assessments: Sequence[Any],
    plans: Sequence[PlanRow],
    date_from: dt.datetime | None,
    date_to: dt.datetime | None,
    today: dt.date | None = None,
) -> dict[str, Any]:
    """The progress report (see the module doc). ``rows`` by time; ``assessments`` are
    :class:`backend.models.clinical.Assessment` rows (or objects with the same attributes)."""
    today = today or dt.datetime.now(dt.UTC).date()
    end = min(date_to.date() - dt.timedelta(days=1), today) if date_to else today
    analysed = [r for r in rows if r.metrics]
    trends = [_trend(k, _series(analysed, k)) for k in TREND_METRICS]
    std: dict[tuple[str, str], list[SessionRow]] = {}
    for r in analysed:
        if r.standard_test and r.analysis_version:
            std.setdefault((r.standard_test, r.analysis_version), []).append(r)
    standard = [
        {"test": test, "analysis_version": ver, "sessions": len(rs),
         "trends": [_trend(k, _series(rs, k)) for k in TREND_METRICS]}
        for (test, ver), rs in sorted(std.items())
    ]
    fma = [{"date": _iso(a.assessed_at), "total": a.fma_ue_total}
           for a in assessments if a.fma_ue_total is not None]
    mas: dict[str, list[dict[str, Any]]] = {}
    for a in assessments:
        for joint, grade in (a.ashworth or {}).items():
            mas.setdefault(joint, []).append(
                {"date": _iso(a.assessed_at), "grade": grade, "value": mas_value(grade)}
            )
    pain: list[dict[str, Any]] = []
    for r in rows:
        if r.pain_before is not None or r.pain_after is not None:
            pain.append({"date": _iso(r.when), "source": "session", "session_id": r.id,
                         "before": r.pain_before, "after": r.pain_after})
    for a in assessments:
        if a.pain_before is not None or a.pain_after is not None:
            pain.append({"date": _iso(a.assessed_at), "source": "assessment",
                         "before": a.pain_before, "after": a.pain_after})
    pain.sort(key=lambda x: x["date"])
    start = date_from.date() if date_from else None
    by_status: dict[str, int] = {}
    for r in rows:
        by_status[r.status] = by_status.get(r.status, 0) + 1
    return {
        "kind": "progress-report",
        "patient": patient,
        "period": {"from": date_from.isoformat() if date_from else None,
                   "to": date_to.isoformat() if date_to else None,
                   "first_session": _iso(rows[0].when) if rows else None,
                   "last_session": _iso(rows[-1].when) if rows else None},
        "sessions": {"total": len(rows), "analysed": len(analysed), "by_status": by_status},
        "session_rows": [
            {"id": r.id, "date": _iso(r.when), "status": r.status, "exercise": r.exercise_name,
             "mode": r.mode, "standard_test": r.standard_test,
             "analysis_version": r.analysis_version, "pain_before": r.pain_before,
             "pain_after": r.pain_after,
             "metrics": {k: to_display(METRIC_BY_KEY[k], r.metrics.get(k))
                         for k in TREND_METRICS}}
            for r in rows
        ],
        "trends": trends,
        "standard_tests": standard,
        "clinical": {"fma_ue": fma, "ashworth": mas, "pain": pain},
        "adherence": _adherence(plans, rows, start, end),
        "units": {k: METRIC_BY_KEY[k].unit for k in TREND_METRICS},
    }
