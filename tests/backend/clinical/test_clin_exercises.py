"""Exercises API: CRUD, versioning and immutability once used, preview feasibility."""

from __future__ import annotations

import json
import uuid
from typing import Any

import pytest
from clinical_factories import (
    LINE_SPEC,
    exercise_body,
    fields,
    make_exercise,
    make_patient,
    make_session,
    ok,
    patient_body,
    problem,
)

URL = "/api/v1/exercises"


def test_crud_and_list(clients: Any) -> None:
    c = clients.a_therapist
    e = make_exercise(c)
    assert e["current_version"] == 1 and e["current"]["version"] == 1
    assert e["current"]["spec"]["path"]["kind"] == "circle"
    assert e["current"]["used"] is False
    make_exercise(
        c, name="Reach forward", spec=LINE_SPEC, mode="active-assistive", controller="pid"
    )
    assert ok(c.get(f"{URL}/{e['id']}")) == e
    page = ok(c.get(URL, params={"sort": "name"}))
    assert [x["name"] for x in page["items"]] == ["Forward circle", "Reach forward"]
    assert ok(c.get(URL, params={"mode": "active-assistive"}))["total"] == 1
    assert ok(c.get(URL, params={"controller": "pid"}))["items"][0]["name"] == "Reach forward"
    assert ok(c.get(URL, params={"q": "CIRC"}))["total"] == 1
    assert c.delete(f"{URL}/{e['id']}").status_code == 204
    assert ok(c.get(URL))["total"] == 1
    assert ok(c.get(URL, params={"include_archived": True}))["total"] == 2


def test_invalid_spec_names_the_field(clients: Any) -> None:
    c = clients.a_therapist
    bad = exercise_body(spec={"path": {"kind": "circle", "centre": [0.4, -0.3], "radius": -1}})
    assert any("radius" in f for f in fields(problem(c.post(URL, json=bad), 422)))
    bad = exercise_body(spec={"path": {"kind": "spiral"}})
    problem(c.post(URL, json=bad), 422)
    assert "body.mode" in fields(problem(c.post(URL, json=exercise_body(mode="free")), 422))
    bad = exercise_body(controller="magic")
    assert "body.controller" in fields(problem(c.post(URL, json=bad), 422))
    assert "body.name" in fields(problem(c.post(URL, json=exercise_body(name="a\x1bb")), 422))


def test_unused_version_changes_in_place_used_one_is_frozen(clients: Any) -> None:
    c = clients.a_therapist
    e = make_exercise(c)
    v1 = e["current"]
    upd = ok(c.patch(f"{URL}/{e['id']}", json={"description": "edited before use"}))
    assert upd["current_version"] == 1 and upd["current"]["id"] == v1["id"]
    assert upd["current"]["description"] == "edited before use"
    # a session uses version 1: it freezes
    p = make_patient(c)
    s = make_session(c, p["id"], e["id"])
    assert s["exercise_version"] == 1 and s["exercise_version_id"] == v1["id"]
    assert ok(c.get(f"{URL}/{e['id']}/versions/1"))["used"] is True
    upd = ok(c.patch(f"{URL}/{e['id']}", json={"spec": LINE_SPEC, "name": "Line now"}))
    assert upd["current_version"] == 2 and upd["name"] == "Line now"
    assert upd["current"]["spec"]["path"]["kind"] == "line"
    old = ok(c.get(f"{URL}/{e['id']}/versions/1"))
    assert old["spec"]["path"]["kind"] == "circle" and old["description"] == "edited before use"
    versions = ok(c.get(f"{URL}/{e['id']}/versions"))
    assert [v["version"] for v in versions["items"]] == [2, 1] and versions["total"] == 2
    # version 2 is unused: edits stay in version 2
    upd = ok(c.patch(f"{URL}/{e['id']}", json={"mode": "active-constrained"}))
    assert upd["current_version"] == 2
    # the session still points at version 1
    assert ok(c.get(f"/api/v1/sessions/{s['id']}"))["exercise_version"] == 1
    # a session may pick an older version explicitly
    s2 = make_session(c, p["id"], e["id"], exercise_version=1)
    assert s2["exercise_version_id"] == v1["id"]
    problem(c.get(f"{URL}/{e['id']}/versions/9"), 404)
    bad = problem(
        c.post(
            "/api/v1/sessions",
            json={"patient_id": p["id"], "exercise_id": e["id"], "exercise_version": 9},
        ),
        422,
    )
    assert bad["field"] == "body.exercise_version"


def test_versions_of_other_clinic_404(clients: Any) -> None:
    e = make_exercise(clients.a_admin)
    for c in (clients.b_admin, clients.b_therapist, clients.b_key):
        problem(c.get(f"{URL}/{e['id']}/versions/1"), 404)
        problem(c.get(f"{URL}/{e['id']}/versions"), 404)
    assert ok(clients.a_key.get(f"{URL}/{e['id']}/versions/1"))["version"] == 1


def test_preview_feasible_circle(clients: Any) -> None:
    body = {"spec": exercise_body()["spec"], "max_points": 200}
    r = ok(clients.a_therapist.post(f"{URL}/preview", json=body))
    assert r["feasible"] is True and r["violations"] == []
    assert len(r["path_mm"]) == len(r["q_deg"]) == len(r["t"]) == 200
    assert r["space"] == "cartesian" and r["patient_range"] is None
    x, y = zip(*r["path_mm"], strict=True)
    assert min(x) > 330 and max(x) < 510 and min(y) > -390 and max(y) < -210  # mm
    assert r["duration_s"] > 0 and r["t"][-1] == round(r["duration_s"], 4)
    assert max(r["ee_speed_mm_s"]) <= 60.0 + 1e-6  # the spec's cap, 0.06 m/s


def test_preview_300mm_circle_outside_narrow_rom_is_rejected(clients: Any) -> None:
    c = clients.a_therapist
    narrow = {
        "shoulder_min_deg": -60.0,
        "shoulder_max_deg": -20.0,
        "elbow_min_deg": 30.0,
        "elbow_max_deg": 80.0,
    }
    p = make_patient(c, rom=narrow)
    spec = {"path": {"kind": "circle", "centre": [0.45, -0.20], "radius": 0.15}}
    free = ok(c.post(f"{URL}/preview", json={"spec": spec}))
    assert free["feasible"] is True, free["violations"]
    r = ok(c.post(f"{URL}/preview", json={"spec": spec, "patient_id": p["id"]}))
    assert r["feasible"] is False
    rom = [v for v in r["violations"] if v["kind"] == "rom_limit"]
    assert rom, r["violations"]
    assert {v["joint"] for v in rom} == {"shoulder", "elbow"}
    for v in rom:
        assert "range of motion" in v["message"] and "°" in v["message"]
        assert 0 <= v["sample_index"] <= v["end_index"] and v["time"] >= 0
        assert v["unit"] == "rad" and v["value"] is not None and v["limit"] is not None
    assert r["patient_range"]["shoulder_max_deg"] == -20.0
    assert len(r["path_mm"]) == 500  # still drawable


def test_preview_errors(clients: Any) -> None:
    c = clients.a_therapist
    spec = exercise_body()["spec"]
    missing = str(uuid.uuid4())
    problem(c.post(f"{URL}/preview", json={"spec": spec, "patient_id": missing}), 404)
    other = make_patient(clients.b_admin, **{k: v for k, v in patient_body().items() if k == "rom"})
    problem(c.post(f"{URL}/preview", json={"spec": spec, "patient_id": other["id"]}), 404)
    assert "body.max_points" in fields(
        problem(c.post(f"{URL}/preview", json={"spec": spec, "max_points": 1}), 422)
    )
    crawl = {"path": LINE_SPEC["path"], "timing": {"max_ee_speed": 1e-9}}  # ~6 years long
    assert (
        problem(c.post(f"{URL}/preview", json={"spec": crawl}), 422)["field"]
        == "body.spec.timing.max_ee_speed"
    )
    for caps in ({"max_ee_jerk": 5e-324}, {"max_ee_acceleration": 5e-324},
                 {"max_joint_speed": 5e-324}):  # fmt: skip
        degenerate = {"path": LINE_SPEC["path"], "timing": caps}
        p = problem(c.post(f"{URL}/preview", json={"spec": degenerate}), 422)
        # TimingSpec's lower bounds name the exact cap (the spec is refused before planning)
        assert p["field"] == f"body.spec.timing.{next(iter(caps))}", (caps, p)
    unreachable = {"path": {"kind": "line", "start": [0.5, 0.0], "end": [1.2, 0.0]}}
    resp = c.post(f"{URL}/preview", json={"spec": unreachable})
    r = json.loads(resp.text, parse_constant=lambda k: pytest.fail(f"{k} in JSON"))
    assert r["feasible"] is False
    assert any(v["kind"] == "unreachable" for v in r["violations"])
