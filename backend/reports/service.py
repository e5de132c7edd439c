"""Report use cases: stored, versioned session analyses; session and progress reports; FHIR
export; the ROM assessment from a session. Services never commit.

Analyses of finished sessions (completed, stopped, aborted) are stored per analysis version,
computed in the background when the session ends (``backend.reports.analysis_queue``); one is
recomputed when the session received telemetry since (``telemetry_samples`` differs) or on
request (``POST /sessions/{id}/analyse``). A report computes the missing ones (in parallel on
a process pool when there are several). A GET request stores what it computed through
``independent_session`` (its own transaction is read-only on SQLite); storing a new analysis
queues ``report.ready`` for the clinic's webhooks.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from fastapi import Request
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.audit import record
from backend.core.errors import NotFoundError
from backend.core.security import Principal
from backend.models.base import utcnow
from backend.models.clinical import ExerciseVersion, Patient, TherapySession
from backend.models.reports import SessionAnalysis
from backend.reports.analysis import ANALYSIS_VERSION, SessionContext, StopEvent, analyse_block
from backend.reports.analysis_queue import FINISHED, PARALLEL_MIN, AnalysisJob, compute_many
from backend.reports.definitions import METRIC_BY_KEY, METRICS, to_display
from backend.reports.progress import PlanRow, SessionRow, build_progress
from backend.reports.repository import AnalysisRepository, ReportRepository
from backend.reports.standard_tests import match_standard_test
from backend.reports.webhooks import enqueue
from backend.telemetry.codec import SampleBlock
from backend.telemetry.service import load_block
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope

__all__ = [
    "FINISHED",
    "SessionBundle",
    "analyses_for",
    "ensure_analysis",
    "patient_header",
    "progress_report",
    "session_report",
]

Writer = Callable[[], contextlib.AbstractContextManager[Session]]


def _iso(t: dt.datetime | None) -> str | None:
    return t.astimezone(dt.UTC).isoformat().replace("+00:00", "Z") if t else None


def model_for(_robot: Any = None) -> RobotModel:
    """The robot model of a session's robot (one robot configuration exists so far)."""
    return default_robot()


def envelope_of(p: Patient, model: RobotModel) -> PatientEnvelope | None:
    try:
        return PatientEnvelope(p.shoulder_min, p.shoulder_max, p.elbow_min, p.elbow_max,
                               min(p.max_ee_speed, model.max_ee_speed))
    except ValueError:
        return None


def patient_header(p: Patient) -> dict[str, Any]:
    """The patient lines of a report (patient data: the caller audits)."""
    return {"id": str(p.id), "identifier": p.identifier, "given_name": p.given_name,
            "family_name": p.family_name, "birth_date": p.birth_date.isoformat(), "sex": p.sex,
            "affected_side": p.affected_side, "diagnosis": p.diagnosis}


def context_for(s: TherapySession, v: ExerciseVersion, p: Patient,
                events: Sequence[Any]) -> SessionContext:
    """The analysis context of a session (exercise, robot model, patient envelope, stops)."""
    model = model_for()
    return SessionContext(mode=v.mode, spec=v.spec, model=model, envelope=envelope_of(p, model),
                          events=[StopEvent(e.t, e.kind, e.data) for e in events])


def _compute(
    db: Session, clinic_id: uuid.UUID, s: TherapySession, v: ExerciseVersion, p: Patient,
    events: Sequence[Any], block: SampleBlock | None = None,
) -> tuple[dict[str, Any], SampleBlock]:
    ctx = context_for(s, v, p, events)
    if block is None:
        block = load_block(db, clinic_id, s.id)
    return analyse_block(block, ctx), block


def _job(db: Session, clinic_id: uuid.UUID, s: TherapySession, v: ExerciseVersion, p: Patient,
         events: Sequence[Any]) -> AnalysisJob:
    from backend.telemetry.repository import ChunkRepository

    blobs = tuple(bytes(r[4]) for r in ChunkRepository(db, clinic_id).in_window(s.id, None, None))
    return AnalysisJob(clinic_id, s.id, int(s.telemetry_samples or 0), blobs,
                       context_for(s, v, p, events))


def prepare_job(db: Session, clinic_id: uuid.UUID, session_id: uuid.UUID) -> AnalysisJob | None:
    """The analysis job of a finished session whose stored analysis (this version) is missing
    or stale; None if it is fresh, unfinished or not found (the background queue)."""
    s = db.get(TherapySession, session_id)
    if s is None or s.clinic_id != clinic_id or s.status not in FINISHED or s.started_at is None:
        return None
    row = AnalysisRepository(db, clinic_id).of(s.id, ANALYSIS_VERSION)
    if row is not None and row.telemetry_samples == s.telemetry_samples:
        return None
    rr = ReportRepository(db, clinic_id)
    v = rr.versions([s.exercise_version_id]).get(s.exercise_version_id)
    p = rr.patient(s.patient_id)
    if v is None or p is None:
        return None
    return _job(db, clinic_id, s, v, p, rr.events_of([s.id])[s.id])


def store_result(db: Session, job: AnalysisJob, result: dict[str, Any]) -> bool:
    """Store a background result unless the session changed since it was read (new telemetry:
    another job follows); True if stored."""
    s = db.get(TherapySession, job.session_id)
    if s is None or s.status not in FINISHED or int(s.telemetry_samples or 0) != job.samples:
        return False
    try:
        with db.begin_nested():
            return _store(db, job.clinic_id, s, result, job.samples)
    except IntegrityError:  # a report request stored it at the same moment
        return False


def _ready_payload(s: TherapySession, result: dict[str, Any]) -> dict[str, Any]:
    base = f"/api/v1/sessions/{s.id}/report"
    return {"session_id": str(s.id), "patient_id": str(s.patient_id),
            "analysis_version": result["analysis_version"],
            "report": {"json": base + ".json", "html": base + ".html", "pdf": base + ".pdf"},
            "metrics_si": result["session"],
            "units_si": {k: METRIC_BY_KEY[k].si_unit for k in result["session"]}}


def _store(db: Session, clinic_id: uuid.UUID, s: TherapySession, result: dict[str, Any],
           samples: int, force: bool = False) -> bool:
    """Insert or replace the stored analysis of ``s`` (this version) and queue report.ready;
    an analysis stored meanwhile at the same sample count is kept unless ``force`` (the
    background queue and a report request may both have computed it). True if stored."""
    repo = AnalysisRepository(db, clinic_id)
    row = repo.of(s.id, ANALYSIS_VERSION)
    if row is not None and not force and row.telemetry_samples == samples:
        return False
    if row is None:
        repo.add(SessionAnalysis(session_id=s.id, analysis_version=ANALYSIS_VERSION,
                                 telemetry_samples=samples, result=result))
    else:
        row.result, row.telemetry_samples, row.computed_at = result, samples, utcnow()
        db.flush()
    enqueue(db, clinic_id, "report.ready", _ready_payload(s, result))
    return True


@dataclass
class SessionBundle:
    """A session with its context rows and analysis (``block``: telemetry if it was loaded)."""

    session: TherapySession
    version: ExerciseVersion
    result: dict[str, Any] | None
    block: SampleBlock | None = None


def analyses_for(
    db: Session,
    clinic_id: uuid.UUID,
    sessions: Sequence[TherapySession],
    patient: Patient,
    writer: Writer | None,
    *,
    force: bool = False,
    keep_blocks: bool = False,
) -> list[SessionBundle]:
    """Analyses of ``sessions`` (one patient's): stored ones when fresh, the others computed;
    finished sessions' new results are stored through ``writer`` (None: into ``db``)."""
    rr = ReportRepository(db, clinic_id)
    versions = rr.versions([s.exercise_version_id for s in sessions])
    stored = AnalysisRepository(db, clinic_id).of_sessions([s.id for s in sessions],
                                                           ANALYSIS_VERSION)
    todo = [s for s in sessions if s.started_at is not None and (
        force or s.id not in stored or stored[s.id].telemetry_samples != s.telemetry_samples)]
    events = rr.events_of([s.id for s in todo]) if todo else {}
    out: dict[uuid.UUID, SessionBundle] = {}
    if keep_blocks or len(todo) < PARALLEL_MIN:
        for s in todo:
            result, block = _compute(db, clinic_id, s, versions[s.exercise_version_id], patient,
                                     events.get(s.id, []))
            out[s.id] = SessionBundle(s, versions[s.exercise_version_id], result,
                                      block if keep_blocks else None)
    else:  # the fallback for many missing analyses: in parallel on the process pool
        jobs = [_job(db, clinic_id, s, versions[s.exercise_version_id], patient,
                     events.get(s.id, [])) for s in todo]
        for s, result in zip(todo, compute_many(jobs), strict=True):
            out[s.id] = SessionBundle(s, versions[s.exercise_version_id], result)
    to_store = [(s, out[s.id].result or {}) for s in todo if s.status in FINISHED]
    if to_store:
        with writer() if writer is not None else contextlib.nullcontext(db) as w:
            for s, result in to_store:
                try:
                    with w.begin_nested():
                        _store(w, clinic_id, s, result, int(s.telemetry_samples or 0), force)
                except IntegrityError:  # another request stored it at the same moment
                    continue
    return [out.get(s.id) or SessionBundle(
        s, versions[s.exercise_version_id], stored[s.id].result if s.id in stored else None)
        for s in sessions]


def ensure_analysis(db: Session, clinic_id: uuid.UUID, session_id: uuid.UUID,
                    force: bool = False) -> dict[str, Any] | None:
    """Analyse a session (stored if finished) in a writable ``db``; the webhook dispatcher and
    ``POST /sessions/{id}/analyse`` call this."""
    rr = ReportRepository(db, clinic_id)
    from backend.sessions.repository import SessionRepository

    s = SessionRepository(db, clinic_id).get_or_404(session_id)
    patient = rr.patient(s.patient_id)
    if patient is None:
        raise NotFoundError(f"session {session_id} not found")
    return analyses_for(db, clinic_id, [s], patient, None, force=force)[0].result


def _metric_list(values: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    for m in METRICS:
        if m.key in values:
            out.append({"key": m.key, "code": m.code, "display": m.display, "unit": m.unit,
                        "value": to_display(m, values[m.key]), "twin_only": m.twin_only})
    return out


def _reps(result: dict[str, Any]) -> list[dict[str, Any]]:
    return [{"index": r["index"], "t_start_s": r["t_start"], "t_end_s": r["t_end"],
             "complete": r["complete"],
             "metrics": {k: to_display(METRIC_BY_KEY[k], v) for k, v in r["metrics"].items()}}
            for r in result.get("repetitions", [])]


def session_report(
    db: Session, principal: Principal, session_id: uuid.UUID, request: Request | None,
    writer: Writer | None, *, with_block: bool = False, fmt: str = "json",
) -> tuple[dict[str, Any], SessionBundle]:
    """The session report (display units) and the bundle behind it (its telemetry block when
    ``with_block``, for plots)."""
    from backend.sessions.repository import SessionRepository

    cid = principal.clinic_id
    s = SessionRepository(db, cid).get_or_404(session_id)
    rr = ReportRepository(db, cid)
    patient = rr.patient(s.patient_id)
    if patient is None:
        raise NotFoundError(f"session {session_id} not found")
    bundle = analyses_for(db, cid, [s], patient, writer, keep_blocks=with_block)[0]
    if with_block and bundle.block is None:
        bundle.block = load_block(db, cid, s.id, ["state", "q_ref_shoulder", "q_ref_elbow",
                                                  "q_shoulder", "q_elbow"])
    v = bundle.version
    robot = rr.robots([s.robot_id]).get(s.robot_id) if s.robot_id else None
    ex = rr.exercises([v.exercise_id]).get(v.exercise_id)
    std = match_standard_test(v.spec, v.mode)
    kinds: dict[str, int] = {}
    for e in rr.events_of([s.id])[s.id]:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    result = bundle.result or {}
    report = {
        "kind": "session-report",
        "generated_at": _iso(utcnow()),
        "analysis_version": result.get("analysis_version"),
        "patient": patient_header(patient),
        "session": {
            "id": str(s.id), "status": s.status, "scheduled_at": _iso(s.scheduled_at),
            "started_at": _iso(s.started_at), "ended_at": _iso(s.ended_at),
            "exercise": {"id": str(v.exercise_id), "name": ex.name if ex else v.name,
                         "version": v.version, "mode": v.mode, "controller": v.controller},
            "robot": {"id": str(robot.id), "serial": robot.serial, "name": robot.name}
            if robot else None,
            "pain_before": s.pain_before, "pain_after": s.pain_after,
            "telemetry_samples": int(s.telemetry_samples or 0),
            "standard_test": std.key if std else None,
        },
        "metrics": _metric_list(result.get("session", {})),
        "repetitions": _reps(result),
        "events": kinds,
        "info": result.get("info", {"notes": ["the session has not started"]}),
    }
    record(db, principal, "report.session.read", "session", s.id, request,
           {"format": fmt, "patient_id": str(patient.id)})
    return report, bundle


def progress_report(
    db: Session, principal: Principal, patient_id: uuid.UUID, request: Request | None,
    writer: Writer | None, date_from: dt.datetime | None, date_to: dt.datetime | None,
    fmt: str = "json",
) -> dict[str, Any]:
    """The patient's progress report over ``[date_from, date_to)`` (display units)."""
    from backend.patients.repository import PatientRepository

    cid = principal.clinic_id
    patient = PatientRepository(db, cid).get_or_404(patient_id)
    rr = ReportRepository(db, cid)
    sessions = rr.sessions_of(patient.id, date_from, date_to)
    bundles = analyses_for(db, cid, sessions, patient, writer)
    exercises = rr.exercises([b.version.exercise_id for b in bundles])
    rows = []
    for b in bundles:
        s, v = b.session, b.version
        std = match_standard_test(v.spec, v.mode)
        ex = exercises.get(v.exercise_id)
        rows.append(SessionRow(
            id=str(s.id), when=s.started_at or s.scheduled_at, status=s.status,
            exercise_id=str(v.exercise_id), exercise_name=ex.name if ex else v.name,
            mode=v.mode, pain_before=s.pain_before, pain_after=s.pain_after,
            metrics=(b.result or {}).get("session", {}),
            analysis_version=(b.result or {}).get("analysis_version"),
            standard_test=std.key if std else None))
    rows.sort(key=lambda r: r.when)
    plans = []
    for plan, items in rr.plans_of(patient.id):
        names = rr.exercises([i.exercise_id for i in items])
        plans.append(PlanRow(str(plan.id), plan.name, plan.status, plan.start_date,
                             plan.end_date, [(str(i.exercise_id),
                                              names[i.exercise_id].name if i.exercise_id in names
                                              else "?", i.sessions_per_week) for i in items]))
    assessments = rr.assessments_of(patient.id, date_from, date_to)
    report = build_progress(patient_header(patient), rows, assessments, plans, date_from, date_to)
    report["generated_at"] = _iso(utcnow())
    report["analysis_version"] = ANALYSIS_VERSION
    record(db, principal, "report.patient.read", "patient", patient.id, request,
           {"format": fmt, "sessions": len(rows)})
    return report
