"""Clinic interoperability: the FHIR R4B Bundle (fhir.resources + our checks), the published
CodeSystem, telemetry CSV/Parquet exports (streamed, filename checks) and the robot ROM
assessment that changes the patient only after the therapist's confirmation."""

from __future__ import annotations

import copy
import csv
import io
from typing import Any

import numpy as np
import pytest
from fastapi import FastAPI
from report_helpers import ok, run_session, scenario

from backend.reports.fhir import (
    CODE_SYSTEM_URL,
    SNOMED,
    FhirExportError,
    check_bundle,
    validated_bundle,
)


def _by_type(bundle: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for e in bundle["entry"]:
        out.setdefault(e["resource"]["resourceType"], []).append(e["resource"])
    return out


def test_fhir_bundle_content_and_checks(app: FastAPI, world: Any, clients: Any) -> None:
    import uuid

    from backend.models import Robot

    c = clients.a_therapist
    sc = scenario(app, c, world.a.id, family_name="Fhirfamily", affected_side="left")
    with app.state.db.writer() as s:  # what the robot's hello reported (backend.link)
        robot = s.get(Robot, uuid.UUID(sc.robot_id))
        assert robot is not None
        robot.reported_software_version = "controller-7.3.1"
        s.commit()
    for k in range(2):
        run_session(app, c, sc, world.a.id, seconds=12.0, seed=20 + k)
    ok(c.post("/api/v1/assessments", json={
        "patient_id": sc.patient["id"], "fma_ue": {"total": 40, "items": {"a1": 2, "a2": 1}},
        "rom": {"shoulder_min_deg": -90, "shoulder_max_deg": 30, "elbow_min_deg": 10,
                "elbow_max_deg": 120}}), 201)
    r = c.get(f"/api/v1/patients/{sc.patient['id']}/fhir")
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/fhir+json")
    b = r.json()
    assert b["resourceType"] == "Bundle" and b["type"] == "collection"
    res = _by_type(b)
    assert len(res["Patient"]) == 1 and res["Patient"][0]["name"][0]["family"] == "Fhirfamily"
    (dev,) = res["Device"]
    assert dev["serialNumber"].startswith("PA-")
    # the device's versions are the robot's (its controller software, its configuration),
    # never the console's release, which is the bundle's source
    vers = {v["type"]["text"]: v["value"] for v in dev["version"]}
    assert vers == {"firmware": "controller-7.3.1", "configuration": "pneumarm-2022"}, vers
    from importlib.metadata import version

    assert b["meta"]["source"] == f"urn:pneumarm:release:{version('pneumarm')}"
    assert version("pneumarm") not in vers.values()
    broken = copy.deepcopy(b)
    for e in broken["entry"]:
        if e["resource"]["resourceType"] == "Device":
            e["resource"]["version"] = [{"type": {"text": "software"},
                                         "value": version("pneumarm")}]
    assert any("firmware" in p for p in check_bundle(broken))
    assert any("release" in p for p in check_bundle(broken))
    assert len(res["Encounter"]) == 2 and {e["status"] for e in res["Encounter"]} == {"finished"}
    procs = res["Procedure"]
    assert len(procs) == 2 and all(p["status"] == "completed" for p in procs)
    assert procs[0]["code"]["coding"][0] == {"system": SNOMED, "code": "183311000",
                                             "display": "Passive exercise (regime/therapy)"}
    rom = [o for o in res["Observation"] if o["code"]["coding"][0]["code"] == "364564000"]
    assert len(rom) == 2 * 2 + 2  # two joints per session, plus the assessment's two
    for o in rom:
        assert o["valueQuantity"]["system"] == "http://unitsofmeasure.org"
        assert o["valueQuantity"]["code"] == "deg" and o["method"]
        site = o["bodySite"]
        assert site["coding"][0]["code"] in {"16982005", "16953009"}
        lat = site["extension"][0]["valueCodeableConcept"]["coding"][0]
        assert lat == {"system": SNOMED, "code": "7771000", "display": "Left"}
    assessed = [o for o in rom if "effectiveDateTime" in o
                and o["bodySite"]["coding"][0]["code"] == "16982005"]
    assert assessed[0]["valueQuantity"]["value"] == pytest.approx(120.0)
    panels = [o for o in res["Observation"] if o["code"]["coding"][0]["system"] == CODE_SYSTEM_URL]
    assert len(panels) == 2
    codes = {cmp["code"]["coding"][0]["code"] for cmp in panels[0]["component"]}
    assert {"sparc", "ldlj", "rms-error-shoulder", "velocity-peaks"} <= codes
    assert not any(k.startswith(("sensor-error", "true-rms")) for k in codes)  # twin only: out
    (qr,) = res["QuestionnaireResponse"]
    assert qr["status"] == "completed" and qr["item"][0]["answer"][0]["valueInteger"] == 40
    assert check_bundle(b) == []
    for other in clients.of_clinic("b"):
        assert other.get(f"/api/v1/patients/{sc.patient['id']}/fhir").status_code == 404


def test_our_checks_refuse_what_fhir_resources_accepts(app: FastAPI, world: Any,
                                                       clients: Any) -> None:
    from fhir.resources.R4B.bundle import Bundle

    c = clients.a_admin
    sc = scenario(app, c, world.a.id)
    run_session(app, c, sc, world.a.id, seconds=10.0, seed=30)
    good = c.get(f"/api/v1/patients/{sc.patient['id']}/fhir").json()
    bad = copy.deepcopy(good)
    obs = next(e["resource"] for e in bad["entry"]
               if e["resource"]["resourceType"] == "Observation")
    obs["status"] = "bogus"
    Bundle.model_validate(bad)  # fhir.resources: structural only, accepts the bad status
    with pytest.raises(FhirExportError, match="bogus"):
        validated_bundle(bad)
    nosite = copy.deepcopy(good)
    rom = next(e["resource"] for e in nosite["entry"] if e["resource"].get("bodySite"))
    del rom["bodySite"]
    rom["valueQuantity"]["code"] = "rad"
    problems = check_bundle(nosite)
    assert any("bodySite" in p for p in problems) and any("UCUM deg" in p for p in problems)
    enc = copy.deepcopy(good)
    e0 = next(e["resource"] for e in enc["entry"] if e["resource"]["resourceType"] == "Encounter")
    e0["status"] = "done"
    assert any("Encounter" in p and "'done'" in p for p in check_bundle(enc))
    dangling = copy.deepcopy(good)
    proc = next(e["resource"] for e in dangling["entry"]
                if e["resource"]["resourceType"] == "Procedure")
    proc["subject"] = {"reference": "urn:uuid:00000000-0000-0000-0000-000000000000"}
    assert any("does not resolve" in p for p in check_bundle(dangling))


def test_code_system_and_standard_tests(clients: Any) -> None:
    from fhir.resources.R4B.codesystem import CodeSystem

    cs = ok(clients.a_key.get("/api/v1/fhir/CodeSystem/pneumarm-metrics"))
    CodeSystem.model_validate(cs)
    assert cs["url"] == CODE_SYSTEM_URL and cs["status"] == "active"
    concepts = {x["code"]: x for x in cs["concept"]}
    assert "Balasubramanian" in concepts["sparc"]["definition"]
    assert {"session-metrics", "robot-measured", "mode-active-assistive"} <= set(concepts)
    assert "Digital twin only" in concepts["sensor-error-rms-shoulder"]["definition"]
    tests = ok(clients.a_therapist.get("/api/v1/reports/standard-tests"))
    assert {t["key"] for t in tests} == {"reach-v1", "circle-v1"}
    assert clients.anon.get("/api/v1/fhir/CodeSystem/pneumarm-metrics").status_code == 401


def test_telemetry_csv_and_parquet_exports(app: FastAPI, world: Any, clients: Any) -> None:
    import pyarrow.parquet as pq

    from backend.telemetry.synthetic import synthetic_session

    c = clients.a_key
    sc = scenario(app, clients.a_admin, world.a.id)
    block = synthetic_session(70.0, 500.0, seed=5)  # 35 000 samples: 18 chunks, 2 steps
    sid = run_session(app, clients.a_admin, sc, world.a.id, block=block)
    r = c.get(f"/api/v1/sessions/{sid}/telemetry.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f'filename="session-{sid}.csv"' in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text)))
    head, body = rows[0], rows[1:]
    assert head[:4] == ["seq", "t_s", "state", "safety"] and "q_shoulder_rad" in head
    assert "qd_shoulder_rad_per_s" in head and "p_sh_flex_Pa" in head
    assert len(body) == block.n
    col = head.index("q_shoulder_rad")
    got = np.array([float(x[col]) for x in body])
    assert np.max(np.abs(got - block.values["q_shoulder"])) <= 0.5e-5 + 1e-12  # the quantum
    assert [int(x[0]) for x in body[:3]] == [0, 1, 2]
    sel = c.get(f"/api/v1/sessions/{sid}/telemetry.csv",
                params={"channels": "q_elbow", "filename": "elbow-only.csv"})
    assert sel.text.splitlines()[0] == "seq,t_s,q_elbow_rad"
    assert 'filename="elbow-only.csv"' in sel.headers["content-disposition"]
    p = c.get(f"/api/v1/sessions/{sid}/telemetry.parquet")
    assert p.status_code == 200 and p.content[:4] == b"PAR1"
    table = pq.read_table(io.BytesIO(p.content))
    assert table.num_rows == block.n and table.num_columns == 2 + len(head) - 2
    assert pq.ParquetFile(io.BytesIO(p.content)).metadata.num_row_groups == 2
    assert table.schema.field("q_shoulder").metadata[b"unit"] == b"rad"
    assert table.schema.metadata[b"pneumarm.session_id"] == sid.encode()
    assert np.max(np.abs(table.column("t").to_numpy() - block.t)) < 1e-6
    for bad in ("../etc/passwd.csv", "a/b.csv", "x.csv\r\nSet-Cookie: a=b", ".hidden.csv",
                "report.exe", "..csv"):
        rr = c.get(f"/api/v1/sessions/{sid}/telemetry.csv", params={"filename": bad})
        assert rr.status_code == 422 and rr.json()["field"] == "query.filename", bad
    assert c.get(f"/api/v1/sessions/{sid}/telemetry.csv",
                 params={"channels": "nope"}).status_code == 422
    for other in clients.of_clinic("b"):
        assert other.get(f"/api/v1/sessions/{sid}/telemetry.parquet").status_code == 404


def test_rom_assessment_needs_explicit_confirmation(app: FastAPI, world: Any,
                                                   clients: Any) -> None:
    c = clients.a_therapist
    # only a ROM-assessment session (the robot's low-stiffness mode) measures a ROM
    other = scenario(app, c, world.a.id, mode="active-constrained")
    osid = run_session(app, c, other, world.a.id, seconds=6.0, seed=41)
    r409 = c.post(f"/api/v1/sessions/{osid}/rom-assessment", json={})
    assert r409.status_code == 409 and r409.json()["field"] == "mode", r409.text
    sc = scenario(app, c, world.a.id, mode="rom-assessment")
    sid = run_session(app, c, sc, world.a.id, seconds=15.0, seed=40)
    before = ok(c.get(f"/api/v1/patients/{sc.patient['id']}"))["rom"]
    r = ok(c.post(f"/api/v1/sessions/{sid}/rom-assessment", json={"notes": "low stiffness"}), 201)
    assert r["applied"] is False and r["assessment"]["rom_applied_at"] is None
    rom = r["assessment"]["rom"]
    # the synthetic circle spans about 28 deg of shoulder and 37 deg of elbow motion
    assert 20 < rom["shoulder_max_deg"] - rom["shoulder_min_deg"] < 40
    assert 25 < rom["elbow_max_deg"] - rom["elbow_min_deg"] < 50
    assert len(r["envelope"]["hull_deg"]) >= 3 and r["envelope"]["samples"] > 5000
    assert ok(c.get(f"/api/v1/patients/{sc.patient['id']}"))["rom"] == before  # unchanged
    aid = r["assessment"]["id"]
    assert c.post(f"/api/v1/assessments/{aid}/apply-rom", json={}).status_code == 422
    assert clients.a_key.post(f"/api/v1/assessments/{aid}/apply-rom",
                              json={"confirm": True}).status_code == 403  # users only
    ok(c.post(f"/api/v1/assessments/{aid}/apply-rom", json={"confirm": True}))
    after = ok(c.get(f"/api/v1/patients/{sc.patient['id']}"))["rom"]
    assert after["shoulder_min_deg"] == pytest.approx(rom["shoulder_min_deg"], abs=1e-3)
    assert after != before
    planned = ok(c.post("/api/v1/sessions", json={"patient_id": sc.patient["id"],
                                                   "exercise_id": sc.exercise["id"]}), 201)
    assert c.post(f"/api/v1/sessions/{planned['id']}/rom-assessment").status_code == 409
