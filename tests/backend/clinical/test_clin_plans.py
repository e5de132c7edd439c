"""Therapy plans API: CRUD, items, validation, filters."""

from __future__ import annotations

from typing import Any

from clinical_factories import LINE_SPEC, fields, make_exercise, make_patient, ok, problem

URL = "/api/v1/plans"


def test_crud_items_and_filters(clients: Any) -> None:
    c = clients.a_therapist
    p = make_patient(c)
    e1, e2 = make_exercise(c), make_exercise(c, name="Line", spec=LINE_SPEC)
    body = {
        "patient_id": p["id"],
        "name": "6-week upper limb",
        "start_date": "2026-01-05",
        "end_date": "2026-02-15",
        "goals": "FMA-UE +5",
        "items": [
            {"exercise_id": e1["id"], "sessions_per_week": 3},
            {"exercise_id": e2["id"], "sessions_per_week": 2, "notes": "slow"},
        ],
    }
    plan = ok(c.post(URL, json=body), 201)
    assert plan["weeks"] == 6.0 and plan["prescribed_sessions"] == 30.0
    assert [i["exercise_id"] for i in plan["items"]] == [e1["id"], e2["id"]]
    assert ok(c.get(f"{URL}/{plan['id']}")) == plan
    upd = ok(
        c.patch(
            f"{URL}/{plan['id']}",
            json={
                "items": [{"exercise_id": e2["id"], "sessions_per_week": 5}],
                "status": "completed",
            },
        )
    )
    assert [(i["exercise_id"], i["sessions_per_week"]) for i in upd["items"]] == [(e2["id"], 5)]
    assert upd["status"] == "completed" and upd["name"] == body["name"]
    assert ok(c.get(URL, params={"patient_id": p["id"]}))["total"] == 1
    assert ok(c.get(URL, params={"status": "active"}))["total"] == 0
    assert ok(c.get(URL, params={"active_on": "2026-01-20"}))["total"] == 1
    assert ok(c.get(URL, params={"active_on": "2026-03-20"}))["total"] == 0
    bad = problem(c.patch(f"{URL}/{plan['id']}", json={"end_date": "2025-12-01"}), 422)
    assert bad["field"] == "body.end_date"
    assert c.delete(f"{URL}/{plan['id']}").status_code == 204
    problem(c.get(f"{URL}/{plan['id']}"), 404)


def test_validation(clients: Any) -> None:
    c = clients.a_therapist
    p, e = make_patient(c), make_exercise(c)
    other = make_exercise(clients.b_admin)
    base = {
        "patient_id": p["id"],
        "name": "Plan",
        "start_date": "2026-01-05",
        "end_date": "2026-02-15",
    }
    for over, field in (
        ({"end_date": "2026-01-01"}, "body.end_date"),
        ({"end_date": "2030-01-01"}, "body.end_date"),
        (
            {"items": [{"exercise_id": e["id"], "sessions_per_week": 0}]},
            "body.items.0.sessions_per_week",
        ),
        ({"items": [{"exercise_id": e["id"], "sessions_per_week": 2}] * 2}, "body.items"),
        (
            {"items": [{"exercise_id": other["id"], "sessions_per_week": 2}]},
            "body.items.0.exercise_id",
        ),
        ({"patient_id": other["id"]}, "body.patient_id"),
        ({"name": "tab\x0bname"}, "body.name"),
    ):
        assert field in fields(problem(c.post(URL, json={**base, **over}), 422)), over
