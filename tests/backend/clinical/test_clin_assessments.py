"""Assessments API: instruments and their validation, robot-measured ROM, the explicit
confirmation that applies it to the patient."""

from __future__ import annotations

import uuid
from typing import Any

import pytest
from clinical_factories import fields, make_exercise, make_patient, make_session, ok, problem

from backend.telemetry.service import store_batch
from backend.telemetry.synthetic import synthetic_session

URL = "/api/v1/assessments"
ROM = {
    "shoulder_min_deg": -95.0,
    "shoulder_max_deg": 35.0,
    "elbow_min_deg": 5.0,
    "elbow_max_deg": 125.0,
}


def test_crud(clients: Any, world: Any) -> None:
    c = clients.a_therapist
    p = make_patient(c)
    items = {f"A{i}": 2 for i in range(20)} | {f"B{i}": 1 for i in range(13)}  # 33 items
    a = ok(
        c.post(
            URL,
            json={
                "patient_id": p["id"],
                "assessed_at": "2026-01-12T10:00:00Z",
                "fma_ue": {"items": items},
                "ashworth": {"elbow": "1+", "shoulder": "0"},
                "pain": {"before": 4, "after": 2},
                "notes": "baseline",
            },
        ),
        201,
    )
    assert a["fma_ue"]["total"] == 53 and a["fma_ue"]["items"]["B0"] == 1
    assert a["ashworth"] == {"shoulder": "0", "elbow": "1+", "wrist": None}
    assert a["pain"] == {"before": 4, "after": 2}
    assert a["assessor_id"] == str(world.a.therapist.id) and a["rom"] is None
    assert ok(c.get(f"{URL}/{a['id']}")) == a
    upd = ok(c.patch(f"{URL}/{a['id']}", json={"pain": None, "fma_ue": {"total": 55}}))
    assert upd["pain"] is None and upd["fma_ue"] == {"total": 55, "items": None}
    assert ok(c.get(URL, params={"has": "ashworth"}))["total"] == 1
    assert ok(c.get(URL, params={"has": "pain"}))["total"] == 0
    assert ok(c.get(URL, params={"patient_id": p["id"]}))["total"] == 1
    only = {"ashworth": None, "fma_ue": None}
    assert "body" in fields(problem(c.patch(f"{URL}/{a['id']}", json=only), 422))
    assert c.delete(f"{URL}/{a['id']}").status_code == 204
    problem(c.get(f"{URL}/{a['id']}"), 404)


def test_validation(clients: Any) -> None:
    c = clients.a_therapist
    p = make_patient(c)
    pid = p["id"]
    for body, field in (
        ({"patient_id": pid}, "body"),
        ({"patient_id": pid, "fma_ue": {"total": 67}}, "body.fma_ue.total"),
        ({"patient_id": pid, "fma_ue": {"total": -1}}, "body.fma_ue.total"),
        ({"patient_id": pid, "fma_ue": {"items": {"A1": 3}}}, "body.fma_ue.items.A1"),
        ({"patient_id": pid, "fma_ue": {"total": 1, "items": {"A1": 2}}}, "body.fma_ue"),
        (
            {"patient_id": pid, "fma_ue": {"items": {f"I{i}": 2 for i in range(34)}}},
            "body.fma_ue.items",
        ),
        ({"patient_id": pid, "ashworth": {"elbow": "5"}}, "body.ashworth.elbow"),
        ({"patient_id": pid, "ashworth": {"knee": "1"}}, "body.ashworth.knee"),
        ({"patient_id": pid, "ashworth": {}}, "body.ashworth"),
        ({"patient_id": pid, "pain": {"before": 11}}, "body.pain.before"),
        ({"patient_id": pid, "pain": {"after": 2.5}}, "body.pain.after"),
        ({"patient_id": pid, "rom": {**ROM, "elbow_max_deg": 200}}, "body.rom.elbow_max_deg"),
        ({"patient_id": pid, "rom_from_session": True}, "body"),
        (
            {"patient_id": pid, "pain": {"before": 1}, "assessed_at": "2999-01-01T00:00:00Z"},
            "body.assessed_at",
        ),
        ({"patient_id": str(uuid.uuid4()), "pain": {"before": 1}}, "body.patient_id"),
        (
            {"patient_id": pid, "pain": {"before": 1}, "session_id": str(uuid.uuid4())},
            "body.session_id",
        ),
    ):
        assert field in fields(problem(c.post(URL, json=body), 422)), body


def test_rom_is_applied_only_after_confirmation(clients: Any) -> None:
    c = clients.a_therapist
    p = make_patient(c)
    a = ok(c.post(URL, json={"patient_id": p["id"], "rom": ROM}), 201)
    # recording it changed nothing on the patient
    assert ok(c.get(f"/api/v1/patients/{p['id']}"))["rom"] == p["rom"]
    assert "body.confirm" in fields(problem(c.post(f"{URL}/{a['id']}/apply-rom", json={}), 422))
    problem(clients.a_key.post(f"{URL}/{a['id']}/apply-rom", json={"confirm": True}), 403)
    problem(clients.b_therapist.post(f"{URL}/{a['id']}/apply-rom", json={"confirm": True}), 404)
    patient = ok(c.post(f"{URL}/{a['id']}/apply-rom", json={"confirm": True}))
    assert patient["rom"] == pytest.approx(ROM)
    assert ok(c.get(f"{URL}/{a['id']}"))["rom_applied_at"] is not None
    problem(c.post(f"{URL}/{a['id']}/apply-rom", json={"confirm": True}), 409)
    assert problem(c.patch(f"{URL}/{a['id']}", json={"rom": ROM}), 409)["field"] == "body.rom"
    no_rom = ok(c.post(URL, json={"patient_id": p["id"], "pain": {"before": 3}}), 201)
    problem(c.post(f"{URL}/{no_rom['id']}/apply-rom", json={"confirm": True}), 409)


def test_rom_measured_from_session_telemetry(app: Any, clients: Any) -> None:
    c = clients.a_admin
    p, e = make_patient(c), make_exercise(c)
    s = make_session(c, p["id"], e["id"])
    empty = {"patient_id": p["id"], "session_id": s["id"], "rom_from_session": True}
    assert problem(c.post(URL, json=empty), 422)["field"] == "body.rom_from_session"
    ok(c.post(f"/api/v1/sessions/{s['id']}/start"))
    from backend.models.clinical import TherapySession

    block = synthetic_session(20.0, seed=8)
    with app.state.db.writer() as db:
        cid = db.get(TherapySession, uuid.UUID(s["id"])).clinic_id
        store_batch(db, uuid.UUID(s["id"]), block, clinic_id=cid)
        db.commit()
    a = ok(c.post(URL, json=empty), 201)
    import math

    rom = a["rom"]
    q = block.values["q_shoulder"]
    assert math.degrees(q.min()) - 0.01 <= rom["shoulder_min_deg"] < rom["shoulder_max_deg"]
    assert rom["shoulder_max_deg"] <= math.degrees(q.max()) + 0.01
    assert a["session_id"] == s["id"]
    patient = ok(c.post(f"{URL}/{a['id']}/apply-rom", json={"confirm": True}))
    assert patient["rom"] == pytest.approx(rom)
    audit = ok(c.get("/api/v1/audit", params={"entity_id": p["id"], "action": "patient.update"}))
    assert audit["total"] >= 1
