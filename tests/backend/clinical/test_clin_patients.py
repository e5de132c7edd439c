"""Patients API: CRUD, validation naming the field, search/filter/sort, audit, units."""

from __future__ import annotations

import math
from typing import Any

import pytest
from clinical_factories import fields, make_patient, ok, patient_body, problem

URL = "/api/v1/patients"


def test_create_read_update_archive(clients: Any) -> None:
    c = clients.a_therapist
    p = make_patient(c)
    assert p["upper_arm_length_mm"] == pytest.approx(300.0)
    assert p["rom"]["shoulder_min_deg"] == pytest.approx(-100.0)
    assert p["max_ee_speed_mm_s"] == pytest.approx(80.0)
    assert p["consent"] == {"given": True, "date": "2026-01-10", "scope": "treatment and research"}
    got = ok(c.get(f"{URL}/{p['id']}"))
    assert got == p
    upd = ok(c.patch(f"{URL}/{p['id']}", json={"body_mass_kg": 70.0, "notes": "new"}))
    assert upd["body_mass_kg"] == 70.0 and upd["notes"] == "new"
    assert upd["given_name"] == p["given_name"]
    r = c.delete(f"{URL}/{p['id']}")
    assert r.status_code == 204
    # archived: hidden from the list by default, still readable
    assert p["id"] not in {x["id"] for x in ok(c.get(URL))["items"]}
    assert p["id"] in {x["id"] for x in ok(c.get(URL, params={"include_archived": True}))["items"]}
    assert ok(c.get(f"{URL}/{p['id']}"))["archived_at"] is not None


def test_si_storage(clients: Any, app: Any) -> None:
    from backend.models.clinical import Patient

    p = make_patient(clients.a_admin)
    with app.state.db.reader() as s:
        row = s.get(Patient, __import__("uuid").UUID(p["id"]))
        assert row.upper_arm_length == pytest.approx(0.300)
        assert row.shoulder_min == pytest.approx(math.radians(-100.0))
        assert row.max_ee_speed == pytest.approx(0.080)


INVALID: list[tuple[dict[str, Any], str]] = [
    ({"body_mass_kg": -5}, "body.body_mass_kg"),
    ({"body_mass_kg": 1000}, "body.body_mass_kg"),
    ({"upper_arm_length_mm": 5}, "body.upper_arm_length_mm"),
    ({"forearm_length_mm": 4000}, "body.forearm_length_mm"),
    ({"given_name": "Ma\u0007ria"}, "body.given_name"),
    ({"family_name": "Ros\x00si"}, "body.family_name"),
    ({"family_name": ""}, "body.family_name"),
    ({"identifier": "bad id with spaces"}, "body.identifier"),
    ({"max_ee_speed_mm_s": 150.0}, "body.max_ee_speed_mm_s"),
    ({"birth_date": "2999-01-01"}, "body.birth_date"),
    ({"sex": "robot"}, "body.sex"),
    ({"affected_side": "up"}, "body.affected_side"),
    (
        {
            "rom": {
                "shoulder_min_deg": -120,
                "shoulder_max_deg": 40,
                "elbow_min_deg": 10,
                "elbow_max_deg": 130,
            }
        },
        "body.rom.shoulder_min_deg",
    ),
    (
        {
            "rom": {
                "shoulder_min_deg": -100,
                "shoulder_max_deg": 40,
                "elbow_min_deg": 10,
                "elbow_max_deg": 170,
            }
        },
        "body.rom.elbow_max_deg",
    ),
    (
        {
            "rom": {
                "shoulder_min_deg": 20,
                "shoulder_max_deg": 10,
                "elbow_min_deg": 10,
                "elbow_max_deg": 130,
            }
        },
        "body.rom.shoulder_max_deg",
    ),
    ({"consent": {"given": True}}, "body.consent"),
    ({"unexpected": 1}, "body.unexpected"),
]


def test_invalid_input_names_the_field(clients: Any) -> None:
    for over, field in INVALID:
        p = problem(clients.a_therapist.post(URL, json=patient_body(**over)), 422)
        assert field in fields(p), (over, p)


def test_non_finite_numbers_rejected(clients: Any) -> None:
    import json

    for literal in ("NaN", "Infinity", "-Infinity"):
        text = json.dumps(patient_body(body_mass_kg=1.5)).replace("1.5", literal)
        r = clients.a_therapist.post(
            URL, content=text.encode(), headers={"Content-Type": "application/json"}
        )
        p = problem(r, 422)
        assert "body.body_mass_kg" in fields(p), (literal, p)


def test_identifier_unique_per_clinic(clients: Any) -> None:
    make_patient(clients.a_admin, identifier="MRN-DUP")
    p = problem(clients.a_admin.post(URL, json=patient_body(identifier="MRN-DUP")), 409)
    assert p["field"] == "body.identifier"
    # another clinic may use the same MRN
    make_patient(clients.b_admin, identifier="MRN-DUP")


def test_patch_null_and_update_conflict(clients: Any) -> None:
    c = clients.a_admin
    p1 = make_patient(c, identifier="MRN-P1")
    make_patient(c, identifier="MRN-P2")
    bad = problem(c.patch(f"{URL}/{p1['id']}", json={"given_name": None}), 422)
    assert "body.given_name" in fields(bad)
    conflict = problem(c.patch(f"{URL}/{p1['id']}", json={"identifier": "MRN-P2"}), 409)
    assert conflict["field"] == "body.identifier"
    rom = {"shoulder_min_deg": -90, "shoulder_max_deg": 0, "elbow_min_deg": 5, "elbow_max_deg": 90}
    upd = ok(c.patch(f"{URL}/{p1['id']}", json={"rom": rom}))
    assert upd["rom"] == pytest.approx(rom)


def test_search_filter_sort_paginate(clients: Any) -> None:
    c = clients.a_therapist
    make_patient(c, identifier="MRN-A1", family_name="Bianchi", given_name="Luca", sex="male")
    make_patient(c, identifier="MRN-A2", family_name="Verdi", given_name="Anna")
    make_patient(
        c, identifier="MRN-A3", family_name="Ferrari", given_name="Giulia", affected_side="left"
    )
    page = ok(c.get(URL, params={"sort": "name"}))
    assert page["total"] == 3
    assert [p["family_name"] for p in page["items"]] == ["Bianchi", "Ferrari", "Verdi"]
    desc = ok(c.get(URL, params={"sort": "-name", "limit": 2}))
    assert [p["family_name"] for p in desc["items"]] == ["Verdi", "Ferrari"]
    assert desc["total"] == 3 and desc["limit"] == 2
    second = ok(c.get(URL, params={"sort": "-name", "limit": 2, "offset": 2}))
    assert [p["family_name"] for p in second["items"]] == ["Bianchi"]
    assert [p["identifier"] for p in ok(c.get(URL, params={"q": "ann"}))["items"]] == ["MRN-A2"]
    assert ok(c.get(URL, params={"q": "mrn-a"}))["total"] == 3
    assert ok(c.get(URL, params={"q": "%"}))["total"] == 0  # LIKE wildcards are escaped
    assert ok(c.get(URL, params={"sex": "male"}))["total"] == 1
    assert ok(c.get(URL, params={"affected_side": "left"}))["total"] == 1
    assert ok(c.get(URL, params={"identifier": "MRN-A3"}))["items"][0]["family_name"] == "Ferrari"
    bad = problem(c.get(URL, params={"sort": "password"}), 422)
    assert "query.sort" in fields(bad)


def test_every_read_and_change_is_audited(clients: Any) -> None:
    c = clients.a_therapist
    p = make_patient(c)
    c.get(f"{URL}/{p['id']}")
    c.get(URL)
    c.patch(f"{URL}/{p['id']}", json={"notes": "x"})
    entries = ok(
        clients.a_admin.get("/api/v1/audit", params={"entity_type": "patient", "limit": 200})
    )["items"]
    actions = [e["action"] for e in entries]
    for a in ("patient.create", "patient.read", "patient.list", "patient.update"):
        assert a in actions, actions
    mine = [e for e in entries if e["entity_id"] == p["id"]]
    assert all("Rossi" not in str(e) and "Maria" not in str(e) for e in entries)
    assert mine


def test_other_clinic_gets_404(clients: Any) -> None:
    p = make_patient(clients.a_admin)
    for c in (clients.b_admin, clients.b_therapist, clients.b_key):
        problem(c.get(f"{URL}/{p['id']}"), 404)
        problem(c.patch(f"{URL}/{p['id']}", json={"notes": "b"}), 404)
        problem(c.delete(f"{URL}/{p['id']}"), 404)
    assert ok(clients.b_admin.get(URL))["total"] == 0


def test_api_key_scopes(app: Any, world: Any) -> None:
    from backend_testkit import make_client

    from backend.api_keys.service import create_api_key

    with app.state.db.writer() as s:
        _, key = create_api_key(s, world.a.id, "read only", ["read:patients"])
        s.commit()
    c = make_client(app, "ro")
    c.headers["Authorization"] = f"Bearer {key}"
    assert ok(c.get(URL))["total"] == 0
    problem(c.post(URL, json=patient_body()), 403)
