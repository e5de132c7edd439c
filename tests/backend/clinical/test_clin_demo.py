"""The demo seed: complete, consistent, idempotent, and the printed login works."""

from __future__ import annotations

from typing import Any

from clinical_factories import ok

from backend.demo import DEMO_PATIENTS, seed


def test_demo_seed_is_complete_and_idempotent(app: Any) -> None:
    from backend_testkit import make_client

    with app.state.db.writer() as s:
        first = seed(s, "Demo Clinic", hasher=app.state.hasher)
        s.commit()
    assert first["patients_created"] == 5 and first["sessions_created"] == 20
    assert first["admin"]["password"] and first["robot"]["token"].startswith("rt_")
    with app.state.db.writer() as s:
        again = seed(s, "Demo Clinic", hasher=app.state.hasher)
        s.commit()
    assert again["patients_created"] == 0 and again["sessions_created"] == 0
    assert again["admin"]["password"] is None and again["clinic_id"] == first["clinic_id"]
    c = make_client(app, "demo")
    c.login(first["therapist"]["email"], first["therapist"]["password"])
    patients = ok(c.get("/api/v1/patients", params={"limit": 200}))
    assert patients["total"] == len(DEMO_PATIENTS) == 5
    assert {p["identifier"] for p in patients["items"]} == {d["identifier"] for d in DEMO_PATIENTS}
    sessions = ok(c.get("/api/v1/sessions", params={"limit": 200}))
    assert sessions["total"] == 20
    statuses = sorted(s["status"] for s in sessions["items"])
    assert statuses.count("planned") == 5 and statuses.count("stopped") == 1
    done = [s for s in sessions["items"] if s["status"] in ("completed", "stopped")]
    assert all(s["telemetry_samples"] == 15_000 and s["summary"]["samples"] == 15_000 for s in done)
    stopped = next(s for s in done if s["status"] == "stopped")
    estops = ok(c.get(f"/api/v1/sessions/{stopped['id']}/events", params={"kind": "estop"}))
    assert estops["total"] == 1
    w = ok(c.get(f"/api/v1/sessions/{done[0]['id']}/telemetry", params={"max_points": 200}))
    assert w["samples"] == 15_000 and all(len(ch["t"]) <= 200 for ch in w["channels"])
    assessments = ok(c.get("/api/v1/assessments", params={"limit": 200}))
    assert assessments["total"] == 20  # 3 per patient + 1 robot-measured ROM
    assert ok(c.get("/api/v1/assessments", params={"has": "rom"}))["total"] == 5
    assert ok(c.get("/api/v1/plans"))["total"] == 5
    assert ok(c.get("/api/v1/exercises"))["total"] == 4
    # every demo exercise is feasible on the robot
    for ex in ok(c.get("/api/v1/exercises"))["items"]:
        r = ok(c.post("/api/v1/exercises/preview", json={"spec": ex["current"]["spec"]}))
        assert r["feasible"], (ex["name"], r["violations"])
