"""Patient progress report over 100 sessions (JSON and PDF) and the analysis of a 30 min session.

Seeds a temporary SQLite database (migrated) with one clinic and three patients, each with a
therapy plan, N completed sessions (one a day, 20 s of synthetic 500 Hz telemetry each,
``backend.telemetry.synthetic``) and assessments, then drives the real app (``create_app``
with its lifespan, logged in as a therapist, through Starlette's TestClient: authentication,
audit and serialisation included):

- ``json_s`` / ``pdf_s`` (the normal path, goal < 3 s each): the progress report as JSON / PDF
  (with its plots) once the sessions' analyses are stored - which the server does in the
  background when each session ends (median of the repeats, after one untimed PDF that loads
  fonts and imports: ``pdf_first_s``);
- ``cold_json_s``: patient A's first report, every analysis missing (sessions finished while
  no server ran, or a new analysis version) and the analysis process pool not started: the
  request computes them itself while the pool starts (``analysis_queue.compute_many``);
  ``cold_json_pool_started_s``: the same for patient C once the pool runs (2 processes plus
  the request thread); ``cold_json_inline_s``: patient D, the request thread alone (the
  pool disabled: what the pool gains or, on a saturated machine, loses);
- ``background_s``: patient B's sessions end through the server (one commit) and its
  analysis queue computes and stores all of them (time until the queue is drained);
  ``json_after_background_s``: B's first report afterwards (nothing left to compute);
- ``metrics_30min_s`` (median wall) and ``metrics_30min_cpu_s``: ``analyse_block`` on one
  30 min session at 500 Hz (900 000 samples) already decoded in memory; goal < 1 s.

Peers: none (no open project produces these reports; the goals are absolute). Quick mode: 12
sessions of 6 s, a 2 min session, one repeat.
"""

from __future__ import annotations

import datetime as dt
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

PASSWORD = "bench-password-long-enough"


def _seed(url: str, sessions: int, seconds: float,
          patients: tuple[tuple[str, bool], ...] = (("BENCH-1", True),)) -> tuple[list[str], str]:
    """Patients (identifier, completed?) with ``sessions`` sessions each; sessions left
    running are completed later through the app (the background analysis)."""
    from backend.core.db import Database
    from backend.models.clinical import (
        Assessment,
        Exercise,
        ExerciseVersion,
        Patient,
        TherapyPlan,
        TherapyPlanItem,
        TherapySession,
    )
    from backend.telemetry.service import store_batch
    from backend.telemetry.synthetic import synthetic_session
    from backend.users.schemas import UserCreate
    from backend.users.service import create_user, get_or_create_clinic
    from controller.model import units
    from controller.trajectory import ExerciseSpec

    spec = {"path": {"kind": "circle", "centre": [0.42, -0.30], "radius": 0.10},
            "timing": {"max_ee_speed": 0.06, "repetitions": 3, "rest": 0.0}}
    db = Database(url)
    from backend.core.security import make_password_hasher
    from backend.core.settings import Settings

    hasher = make_password_hasher(Settings(argon2_time_cost=1, argon2_memory_kib=64))
    with db.writer() as s:
        clinic = get_or_create_clinic(s, "Bench Clinic")
        cid = clinic.id
        user = create_user(s, hasher, cid, UserCreate(email="bench@clinic.example",
                                                      full_name="Bench", role="therapist",
                                                      password=PASSWORD))
        pids = []
        for ident, complete in patients:
            p = Patient(clinic_id=cid, identifier=ident, given_name="Anna", family_name="Bench",
                        birth_date=dt.date(1955, 3, 1), sex="female", affected_side="right",
                        diagnosis="stroke", body_mass=70.0, upper_arm_length=0.30,
                        forearm_length=0.34, shoulder_min=units.deg(-105.0),
                        shoulder_max=units.deg(60.0), elbow_min=units.deg(5.0),
                        elbow_max=units.deg(150.0), max_ee_speed=0.1, consent_given=True)
            ex = Exercise(clinic_id=cid, name=f"Circle {ident}", current_version=1)
            s.add_all([p, ex])
            s.flush()
            v = ExerciseVersion(clinic_id=cid, exercise_id=ex.id, version=1, name="Circle",
                                spec=ExerciseSpec.model_validate(spec).model_dump(mode="json"),
                                mode="passive", controller="paper-fuzzy")
            today = dt.datetime.now(dt.UTC).replace(hour=9, minute=0, second=0, microsecond=0)
            first = today - dt.timedelta(days=sessions)
            plan = TherapyPlan(clinic_id=cid, patient_id=p.id, name="Daily circles",
                               start_date=first.date(), end_date=today.date())
            s.add_all([v, plan])
            s.flush()
            s.add(TherapyPlanItem(clinic_id=cid, plan_id=plan.id, exercise_id=ex.id,
                                  sessions_per_week=6))
            for k in range(sessions):
                start = first + dt.timedelta(days=k)
                ts = TherapySession(clinic_id=cid, patient_id=p.id, therapist_id=user.id,
                                    exercise_version_id=v.id, plan_id=plan.id, status="running",
                                    scheduled_at=start, started_at=start, pain_before=k % 4)
                s.add(ts)
                s.flush()
                block = synthetic_session(seconds, 500.0, seed=k, with_duties=False)
                store_batch(s, ts.id, block, clinic_id=cid)
                if complete:
                    ts.status, ts.ended_at, ts.pain_after = "completed", start + dt.timedelta(
                        seconds=seconds), max(0, k % 4 - 1)
                if k % max(1, sessions // 10) == 0:
                    s.add(Assessment(clinic_id=cid, patient_id=p.id, assessed_at=start,
                                     fma_ue_total=20 + k // 5, ashworth={"elbow": "1+"}))
                s.flush()
            pids.append(str(p.id))
        s.commit()
    db.dispose()
    return pids, "bench@clinic.example"


def _timed(fn: Any) -> tuple[float, float, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


def run(quick: bool = False) -> dict[str, Any]:
    from fastapi.testclient import TestClient

    from backend.core.migrate import upgrade
    from backend.core.settings import Settings
    from backend.main import create_app
    from backend.reports import analysis_queue
    from backend.reports.analysis import SessionContext, analyse_block
    from backend.telemetry.synthetic import synthetic_session

    n_sessions, seconds, repeats, long_s = (12, 6.0, 1, 120.0) if quick else (100, 20.0, 3, 1800.0)
    notes: list[str] = []
    with tempfile.TemporaryDirectory(prefix="pneumarm-bench-report-") as tmp:
        data = Path(tmp)
        url = f"sqlite:///{data / 'bench.db'}"
        t0 = time.perf_counter()
        upgrade(url)
        # A, C: sessions completed outside the server (never analysed: the cold path);
        # B: sessions left running, completed through the server (the background path)
        (pid, pid_c, pid_d, pid_b), email = _seed(url, n_sessions, seconds, (
            ("BENCH-A", True), ("BENCH-C", True), ("BENCH-D", True), ("BENCH-B", False)))
        seed_s = time.perf_counter() - t0
        settings = Settings(mode="dev", data_dir=data / "data", database_url=url,
                            argon2_time_cost=1, argon2_memory_kib=64, auto_migrate=False,
                            login_ip_per_minute=10_000)
        app = create_app(settings)
        analysis_queue.shutdown_pool()  # a cold pool (another bench in this process used one)
        with TestClient(app) as c:
            r = c.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD})
            assert r.status_code == 200, r.text
            path = f"/api/v1/patients/{pid}/report"
            # cold: every analysis missing, the process pool not started yet
            cold, cold_cpu, r = _timed(lambda: c.get(path + ".json"))
            assert r.status_code == 200, r.text[:500]
            body = r.json()
            assert body["sessions"]["analysed"] == n_sessions, body["sessions"]
            # cold again (patient C), the pool now started
            cold_pool, _, r = _timed(lambda: c.get(f"/api/v1/patients/{pid_c}/report.json"))
            assert r.status_code == 200 and r.json()["sessions"]["analysed"] == n_sessions
            # cold again (patient D) without the pool: the request thread alone (comparison)
            keep = analysis_queue.PARALLEL_MIN
            analysis_queue.PARALLEL_MIN = 10**9
            try:
                cold_inline, _, r = _timed(
                    lambda: c.get(f"/api/v1/patients/{pid_d}/report.json"))
            finally:
                analysis_queue.PARALLEL_MIN = keep
            assert r.status_code == 200 and r.json()["sessions"]["analysed"] == n_sessions
            # background: B's sessions end (one commit, as a console would end them one by
            # one), the server's queue analyses them; then B's first report
            from sqlalchemy import select

            from backend.models.clinical import TherapySession

            t0 = time.perf_counter()
            with app.state.db.writer() as w:
                for ts in w.scalars(select(TherapySession).where(
                        TherapySession.status == "running")):
                    ts.status = "completed"
                w.commit()
            c.portal.call(app.state.analysis_queue.drained)
            background = time.perf_counter() - t0
            assert app.state.analysis_queue.failed == 0
            after_bg, _, r = _timed(lambda: c.get(f"/api/v1/patients/{pid_b}/report.json"))
            assert r.status_code == 200 and r.json()["sessions"]["analysed"] == n_sessions
            first_pdf, _, r = _timed(lambda: c.get(path + ".pdf"))  # fonts, imports: once
            assert r.status_code == 200
            js, jc, ps, pc = [], [], [], []
            for _ in range(repeats):
                w_s, cpu, r = _timed(lambda: c.get(path + ".json"))
                assert r.status_code == 200
                js.append(w_s)
                jc.append(cpu)
                w_s, cpu, r = _timed(lambda: c.get(path + ".pdf"))
                assert r.status_code == 200 and r.content.startswith(b"%PDF")
                ps.append(w_s)
                pc.append(cpu)
            pdf_bytes = len(r.content)
        app.state.db.dispose()
    spec = {"path": {"kind": "circle", "centre": [0.42, -0.30], "radius": 0.10},
            "timing": {"max_ee_speed": 0.06, "repetitions": 1000, "rest": 0.0}}
    block = synthetic_session(long_s, 500.0, seed=1, with_duties=False)
    ctx = SessionContext(mode="active-assistive", spec=spec)
    analyse_block(block, ctx)  # warm imports and caches
    mw, mc = [], []
    for _ in range(repeats):
        w, cpu, res = _timed(lambda: analyse_block(block, ctx))
        mw.append(w)
        mc.append(cpu)
    notes.append(f"seeded {n_sessions} sessions x {seconds:g} s at 500 Hz in {seed_s:.1f} s; "
                 f"PDF {pdf_bytes // 1024} KiB; the long session has "
                 f"{len(res['repetitions'])} repetitions")
    notes.append("wall times on a shared 2-core machine; *_cpu_s is this process's CPU time "
                 "(includes the server thread handling the request, not the pool's processes)")
    notes.append("load average (1, 5, 15 min) at the end: "
                 + ", ".join(f"{x:.1f}" for x in os.getloadavg()))
    notes.append("peers: none (no open project produces these reports; goals are absolute: "
                 "< 3 s per report, < 1 s for the 30 min analysis)")
    if quick:
        notes.append(f"quick mode: {n_sessions} sessions, a {long_s / 60:g} min session; "
                     "metric names keep the full-run names")
    return {
        "name": "report",
        "metrics": {
            "json_s": round(statistics.median(js), 3),
            "pdf_s": round(statistics.median(ps), 3),
            "cold_json_s": round(cold, 3),
            "cold_json_pool_started_s": round(cold_pool, 3),
            "cold_json_inline_s": round(cold_inline, 3),
            "background_s": round(background, 3),
            "json_after_background_s": round(after_bg, 3),
            "pdf_first_s": round(first_pdf, 3),
            "metrics_30min_s": round(statistics.median(mw), 3),
            "json_cpu_s": round(statistics.median(jc), 3),
            "pdf_cpu_s": round(statistics.median(pc), 3),
            "cold_json_cpu_s": round(cold_cpu, 3),
            "metrics_30min_cpu_s": round(statistics.median(mc), 3),
            "sessions": n_sessions,
        },
        "peers": {},
        "notes": notes,
    }
