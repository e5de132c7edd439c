"""Session analyses computed in the background when a session ends (completed, stopped), stored
under the analysis version before any report asks; a rolled-back ending queues nothing; a
ROM-assessment session's envelope is proposed (never applied) when it ends; the parallel
fallback gives the same results as the inline computation."""

from __future__ import annotations

import json
import time
import uuid
from typing import Any

from fastapi import FastAPI
from fastapi.testclient import TestClient
from report_helpers import ok, run_session, scenario
from sqlalchemy import select

from backend.reports.analysis import ANALYSIS_VERSION


def _rows(app: FastAPI, sid: str) -> list[Any]:
    from backend.models.reports import SessionAnalysis

    with app.state.db.reader() as s:
        return list(s.scalars(select(SessionAnalysis).where(
            SessionAnalysis.session_id == uuid.UUID(sid))))


def _wait_rows(app: FastAPI, sids: list[str], timeout: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        got = {sid: _rows(app, sid) for sid in sids}
        if all(got.values()) or time.monotonic() > deadline:
            return got
        time.sleep(0.05)


def test_sessions_are_analysed_in_the_background_when_they_end(
    app: FastAPI, world: Any, clients: Any
) -> None:
    from backend.models.clinical import TherapySession

    c = clients.a_therapist
    with TestClient(app):  # runs the lifespan: the server's analysis queue
        queue = app.state.analysis_queue
        sc = scenario(app, c, world.a.id)
        done = run_session(app, c, sc, world.a.id, seconds=8.0, seed=1)
        stopped = run_session(app, c, sc, world.a.id, seconds=8.0, seed=2, complete=False)
        with app.state.db.writer() as s:  # as the robot link does (the robot is offline here)
            from backend.sessions.service import Actor, apply_action

            apply_action(s, Actor("system", None, world.a.id, "test"), uuid.UUID(stopped),
                         "stop", None, message="stopped on the robot")
            s.commit()
        running = run_session(app, c, sc, world.a.id, seconds=8.0, seed=3, complete=False)
        # an ending rolled back queues nothing
        with app.state.db.writer() as s:
            row = s.get(TherapySession, uuid.UUID(running))
            assert row is not None
            row.status = "completed"
            s.flush()
            s.rollback()
        got = _wait_rows(app, [done, stopped])
        for sid in (done, stopped):
            assert [r.analysis_version for r in got[sid]] == [ANALYSIS_VERSION], sid
            with app.state.db.reader() as s:
                ts = s.get(TherapySession, uuid.UUID(sid))
                assert ts is not None
                assert got[sid][0].telemetry_samples == ts.telemetry_samples == 4000
            assert got[sid][0].result["session"]["rom_shoulder"] is not None
        assert queue.failed == 0 and queue.done >= 2
        # the report reads the stored analysis (not recomputed: same computed_at)
        first = got[done][0].computed_at
        r = ok(c.get(f"/api/v1/sessions/{done}/report.json"))
        assert r["analysis_version"] == ANALYSIS_VERSION
        assert _rows(app, done)[0].computed_at == first
        time.sleep(0.3)  # a queued analysis of the rolled-back ending would have run by now
        assert _rows(app, running) == []
    assert app.state.analysis_queue.loop is not None


def test_a_rom_assessment_session_proposes_its_envelope_when_it_ends(
    app: FastAPI, world: Any, clients: Any
) -> None:
    from backend.models.clinical import Assessment

    c = clients.a_therapist
    with TestClient(app):
        sc = scenario(app, c, world.a.id, mode="rom-assessment")
        before = ok(c.get(f"/api/v1/patients/{sc.patient['id']}"))["rom"]
        sid = run_session(app, c, sc, world.a.id, seconds=12.0, seed=7)
        deadline = time.monotonic() + 60.0
        while True:
            with app.state.db.reader() as s:
                props = list(s.scalars(select(Assessment).where(
                    Assessment.session_id == uuid.UUID(sid))))
            if props or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert len(props) == 1 and props[0].rom_applied_at is None and props[0].rom
        assert props[0].assessor_id is None  # proposed by the system, for the therapist
        # the patient is unchanged until the therapist confirms
        assert ok(c.get(f"/api/v1/patients/{sc.patient['id']}"))["rom"] == before
        # asking for the assessment returns that proposal, not a second one
        r = ok(c.post(f"/api/v1/sessions/{sid}/rom-assessment", json={}), 201)
        assert r["assessment"]["id"] == str(props[0].id) and r["applied"] is False
        ok(c.post(f"/api/v1/assessments/{props[0].id}/apply-rom", json={"confirm": True}))
        assert ok(c.get(f"/api/v1/patients/{sc.patient['id']}"))["rom"] != before


def test_parallel_fallback_equals_inline() -> None:
    from backend.reports import analysis_queue as aq
    from backend.reports.analysis import SessionContext
    from backend.telemetry.codec import encode_chunk
    from backend.telemetry.synthetic import synthetic_session

    jobs = []
    for k in range(aq.PARALLEL_MIN):
        block = synthetic_session(4.0, 500.0, seed=k, with_duties=False)
        half = block.n // 2
        chunks = (block.select(slice(half, None)), block.select(slice(0, half)))  # unordered
        jobs.append(aq.AnalysisJob(uuid.uuid4(), uuid.uuid4(), block.n,
                                   tuple(encode_chunk(b) for b in chunks),
                                   SessionContext(mode="passive")))
    inline = [aq.run_job(j) for j in jobs]
    aq._pool_get().submit(aq._noop).result()  # a started pool: the feeder takes part at once
    parallel = aq.compute_many(jobs)
    aq.shutdown_pool()
    assert json.dumps(parallel, sort_keys=True) == json.dumps(inline, sort_keys=True)
    assert all(r["info"]["samples"] == 2000 for r in inline)
