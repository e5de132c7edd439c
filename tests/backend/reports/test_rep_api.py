"""Session and progress reports through the API: JSON values, the stored versioned analysis,
a real PDF (text and page images), HTML, date filters, tenant isolation and audit."""

from __future__ import annotations

import datetime as dt
import io
import shutil
import subprocess
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi import FastAPI
from report_helpers import drop, ok, run_session, scenario, with_holding
from sqlalchemy import select

from backend.reports.analysis import ANALYSIS_VERSION


def _metrics(report: dict[str, Any]) -> dict[str, Any]:
    return {m["key"]: m["value"] for m in report["metrics"]}


def test_session_report_json_values_and_stored_analysis(
    app: FastAPI, world: Any, clients: Any
) -> None:
    from backend.models.reports import SessionAnalysis
    from backend.telemetry.synthetic import synthetic_session

    c = clients.a_therapist
    sc = scenario(app, c, world.a.id)
    block = with_holding(synthetic_session(30.0, 500.0, seed=3), 12.0, 14.0)
    sid = run_session(app, c, sc, world.a.id, block=block)
    r = ok(c.get(f"/api/v1/sessions/{sid}/report.json"))
    assert r["analysis_version"] == ANALYSIS_VERSION
    assert r["patient"]["family_name"] == "Bianchi"
    assert r["session"]["exercise"]["mode"] == "passive"
    assert r["session"]["pain_before"] == 3 and r["session"]["pain_after"] == 2
    m = _metrics(r)
    # the holding state lasted 2 s (one tick of slack)
    assert abs(m["time_protective_stop"] - 2.0) < 0.01, m["time_protective_stop"]
    assert m["protective_stops"] == 1
    assert m["repetitions_prescribed"] == 3
    assert m["repetitions_completed"] == 2
    # degrees at the edge: the RMS error equals the direct computation on the running samples
    run = block.values["state"] == 2
    e = block.values["q_ref_shoulder"][run] - block.values["q_shoulder"][run]
    assert abs(m["rms_error_shoulder"] - np.degrees(np.sqrt(np.mean(e * e)))) < 1e-6
    assert 0.3 < m["rms_error_shoulder"] < 2.0  # about 0.6 deg of lag in the synthetic rig
    units = {x["key"]: x["unit"] for x in r["metrics"]}
    assert units["rms_error_shoulder"] == "deg" and units["mean_speed"] == "mm/s"
    assert 40 < m["mean_speed"] < 80  # the circle is traced at 60 mm/s
    twin = {x["key"] for x in r["metrics"] if x["twin_only"]}
    assert "sensor_error_rms_shoulder" in twin and "rms_error_shoulder" not in twin
    assert len(r["repetitions"]) >= 2 and r["repetitions"][0]["complete"]
    # stored once per (session, analysis version), and reused
    with app.state.db.reader() as s:
        rows = s.scalars(select(SessionAnalysis).where(
            SessionAnalysis.session_id == uuid.UUID(sid))).all()
        assert [x.analysis_version for x in rows] == [ANALYSIS_VERSION]
        first = rows[0].computed_at
    ok(c.get(f"/api/v1/sessions/{sid}/report.json"))
    with app.state.db.reader() as s:
        again = s.scalars(select(SessionAnalysis).where(
            SessionAnalysis.session_id == uuid.UUID(sid))).one()
        assert again.computed_at == first
    # recompute on request (after an analysis fix): replaced, same version key
    a = ok(c.post(f"/api/v1/sessions/{sid}/analyse"))
    assert a["stored"] and a["result"]["analysis_version"] == ANALYSIS_VERSION
    # audited, without patient data in the detail
    with app.state.db.reader() as s:
        from backend.models import AuditLog

        acts = s.scalars(select(AuditLog).where(AuditLog.action == "report.session.read",
                                                AuditLog.entity_id == sid)).all()
        assert acts and "Bianchi" not in str(acts[0].detail)
    # other clinics: 404 (problem+json), never the data
    for other in clients.of_clinic("b"):
        for fmt in ("json", "html", "pdf"):
            rr = other.get(f"/api/v1/sessions/{sid}/report.{fmt}")
            assert rr.status_code == 404, (other.who, fmt, rr.status_code)
            assert "Bianchi" not in rr.text


def test_twin_channels_absent_and_events_as_stop_source(
    app: FastAPI, world: Any, clients: Any
) -> None:
    from backend.telemetry.synthetic import synthetic_session

    c = clients.a_admin
    sc = scenario(app, c, world.a.id)
    block = drop(synthetic_session(20.0, 500.0, seed=4, with_truth=False), "state")
    sid = run_session(app, c, sc, world.a.id, block=block, complete=False)
    # what the robot link records for a protective stop (backend.link.mapping) and the resume
    from backend.models.clinical import SessionEvent

    with app.state.db.writer() as s:
        for t, kind, data in ((5.0, "stop", {"robot_state": "holding", "alarms": ["tracking"]}),
                              (7.5, "state_change", {"from": "paused", "to": "running"})):
            s.add(SessionEvent(clinic_id=world.a.id, session_id=uuid.UUID(sid), t=t, kind=kind,
                               priority="high", message="x", data=data, source="robot"))
        s.commit()
    ok(c.post(f"/api/v1/sessions/{sid}/complete", json={}))
    r = ok(c.get(f"/api/v1/sessions/{sid}/report.json"))
    assert r["info"]["stop_source"] == "events"
    assert not r["info"]["twin_only_present"]
    assert not any(m["twin_only"] for m in r["metrics"])
    m = _metrics(r)
    assert m["protective_stops"] == 1 and abs(m["time_protective_stop"] - 2.5) < 1e-9


def _pdf_text(data: bytes) -> tuple[str, int, int]:
    from pypdf import PdfReader

    reader = PdfReader(io.BytesIO(data))
    text = "\n".join(p.extract_text() or "" for p in reader.pages)
    images = sum(len(p.images) for p in reader.pages)
    return text, len(reader.pages), images


def _pages_pixels(data: bytes, tmp: Path) -> list[np.ndarray]:
    """Every page as an RGB array in [0, 1]: pdftoppm when installed, else pypdfium2 (the
    check is skipped, with the reason, when neither is available)."""
    if shutil.which("pdftoppm"):
        pdf = tmp / "r.pdf"
        pdf.write_bytes(data)
        subprocess.run(["pdftoppm", "-png", "-r", "60", str(pdf), str(tmp / "page")], check=True)
        from matplotlib.image import imread

        return [np.asarray(imread(png))[..., :3] for png in sorted(tmp.glob("page*.png"))]
    pdfium = pytest.importorskip("pypdfium2", reason="neither pdftoppm nor pypdfium2 available")
    doc = pdfium.PdfDocument(data)
    return [np.asarray(page.render(scale=60 / 72).to_pil().convert("RGB")) / 255.0
            for page in doc]


def _coloured(pages: list[np.ndarray]) -> float:
    """Largest share of coloured pixels (blue traces of the plots; text and tables are grey)."""
    return max(float(np.mean(np.abs(px[..., 2] - px[..., 0]) > 0.15)) for px in pages)


def test_session_pdf_and_html_content(app: FastAPI, world: Any, clients: Any,
                                      tmp_path: Path) -> None:
    c = clients.a_therapist
    sc = scenario(app, c, world.a.id, family_name="Pdftestfamily")
    sid = run_session(app, c, sc, world.a.id)
    rep = ok(c.get(f"/api/v1/sessions/{sid}/report.json"))
    r = c.get(f"/api/v1/sessions/{sid}/report.pdf")
    assert r.status_code == 200 and r.headers["content-type"] == "application/pdf"
    assert r.content.startswith(b"%PDF-")
    text, pages, images = _pdf_text(r.content)
    assert "Pdftestfamily" in text and sc.patient["identifier"] in text
    assert rep["session"]["started_at"][:10] in text
    m = _metrics(rep)
    assert f"{m['rms_error_shoulder']:.3g}" in text  # the value as the report prints it
    assert "Joint angles" in text and ANALYSIS_VERSION in text
    assert images >= 2  # the two plots
    shots = _pages_pixels(r.content, tmp_path)
    assert len(shots) == pages and shots[0].shape[0] > 300
    assert _coloured(shots) > 0.002  # the plots are drawn (blue traces on a page)
    h = c.get(f"/api/v1/sessions/{sid}/report.html")
    assert h.status_code == 200 and h.headers["content-type"].startswith("text/html")
    assert "Pdftestfamily" in h.text and h.text.count("data:image/png;base64,") == 2
    assert "<script" not in h.text


def test_progress_report_trends_scales_adherence_and_pdf(
    app: FastAPI, world: Any, clients: Any, tmp_path: Path
) -> None:
    c = clients.a_therapist
    sc = scenario(app, c, world.a.id, family_name="Progressfamily")
    today = dt.datetime.now(dt.UTC).date()
    ok(c.post("/api/v1/plans", json={
        "patient_id": sc.patient["id"], "name": "Four weeks",
        "start_date": (today - dt.timedelta(days=13)).isoformat(),
        "end_date": (today + dt.timedelta(days=14)).isoformat(),
        "items": [{"exercise_id": sc.exercise["id"], "sessions_per_week": 3}]}), 201)
    for k in range(3):
        run_session(app, c, sc, world.a.id, seconds=12.0, seed=10 + k, pain=(4 - k, 3 - k))
    for total, grade in ((30, "2"), (36, "1+")):
        ok(c.post("/api/v1/assessments", json={"patient_id": sc.patient["id"],
                                               "fma_ue": {"total": total},
                                               "ashworth": {"elbow": grade}}), 201)
    pid = sc.patient["id"]
    r = ok(c.get(f"/api/v1/patients/{pid}/report.json"))
    assert r["sessions"]["total"] == 3 and r["sessions"]["analysed"] == 3
    trends = {t["key"]: t for t in r["trends"]}
    assert trends["rom_shoulder"]["n"] == 3 and trends["rom_shoulder"]["unit"] == "deg"
    assert [x["total"] for x in r["clinical"]["fma_ue"]] == [30, 36]
    assert [x["value"] for x in r["clinical"]["ashworth"]["elbow"]] == [2.0, 1.5]
    assert [x["before"] for x in r["clinical"]["pain"] if x["source"] == "session"] == [4, 3, 2]
    (plan,) = r["adherence"]
    # 14 days of the plan up to today at 3 per week = 6 prescribed; 3 done
    assert plan["prescribed"] == 6 and plan["done"] == 3 and abs(plan["adherence"] - 0.5) < 1e-9
    # date filters: nothing before the sessions, everything in a window around today
    tomorrow = (today + dt.timedelta(days=1)).isoformat()
    r2 = ok(c.get(f"/api/v1/patients/{pid}/report.json", params={"date_from": tomorrow}))
    assert r2["sessions"]["total"] == 0
    r3 = ok(c.get(f"/api/v1/patients/{pid}/report.json",
                  params={"date_from": today.isoformat(), "date_to": tomorrow}))
    assert r3["sessions"]["total"] == 3
    bad = c.get(f"/api/v1/patients/{pid}/report.json",
                params={"date_from": tomorrow, "date_to": today.isoformat()})
    assert bad.status_code == 422 and bad.json()["field"] == "query.date_to"
    pdf = c.get(f"/api/v1/patients/{pid}/report.pdf")
    assert pdf.status_code == 200
    text, _, images = _pdf_text(pdf.content)
    assert "Progressfamily" in text and "Progress report" in text
    assert "3 of 6 sessions" in text and today.isoformat() in text
    assert images >= 3  # metric trends, clinical scales, adherence
    assert _coloured(_pages_pixels(pdf.content, tmp_path)) > 0.002
    html = c.get(f"/api/v1/patients/{pid}/report.html")
    assert html.status_code == 200 and "Progressfamily" in html.text
    for other in clients.of_clinic("b"):
        assert other.get(f"/api/v1/patients/{pid}/report.json").status_code == 404
