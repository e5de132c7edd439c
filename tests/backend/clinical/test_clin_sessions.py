"""Sessions API: create, list/filter/sort, update, delete, every transition endpoint with its
events and 409s, events API."""

from __future__ import annotations

from typing import Any

from clinical_factories import fields, make_exercise, make_patient, make_session, ok, problem

URL = "/api/v1/sessions"
ACTIONS = ("start", "pause", "resume", "complete", "stop", "estop", "abort")


def _setup(c: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    return make_patient(c), make_exercise(c)


def test_create_read_update_delete(clients: Any, world: Any) -> None:
    c = clients.a_therapist
    p, e = _setup(c)
    s = make_session(c, p["id"], e["id"], pain_before=3, notes="first")
    assert s["status"] == "planned" and s["allowed_actions"] == ["start", "abort"]
    assert s["therapist_id"] == str(world.a.therapist.id)
    assert s["exercise_id"] == e["id"] and s["exercise_version"] == 1
    assert s["pain_before"] == 3 and s["started_at"] is None
    assert ok(c.get(f"{URL}/{s['id']}")) == s
    upd = ok(
        c.patch(
            f"{URL}/{s['id']}",
            json={"notes": "n2", "pain_after": 1, "scheduled_at": "2026-02-01T09:00:00Z"},
        )
    )
    assert upd["notes"] == "n2" and upd["pain_after"] == 1
    assert upd["scheduled_at"].startswith("2026-02-01T09:00:00")
    assert c.delete(f"{URL}/{s['id']}").status_code == 204
    problem(c.get(f"{URL}/{s['id']}"), 404)


def test_references_must_be_in_the_clinic(clients: Any) -> None:
    c = clients.a_therapist
    p, e = _setup(c)
    bp, be = _setup(clients.b_admin)
    for body, field in (
        ({"patient_id": bp["id"], "exercise_id": e["id"]}, "body.patient_id"),
        ({"patient_id": p["id"], "exercise_id": be["id"]}, "body.exercise_id"),
        (
            {"patient_id": p["id"], "exercise_id": e["id"], "therapist_id": bp["id"]},
            "body.therapist_id",
        ),
        ({"patient_id": p["id"], "exercise_id": e["id"], "robot_id": bp["id"]}, "body.robot_id"),
        ({"patient_id": p["id"], "exercise_id": e["id"], "plan_id": bp["id"]}, "body.plan_id"),
        ({"patient_id": p["id"], "exercise_id": e["id"], "pain_before": 11}, "body.pain_before"),
        (
            {"patient_id": p["id"], "exercise_id": e["id"], "scheduled_at": "2026-02-01T09:00:00"},
            "body.scheduled_at",
        ),
    ):
        assert field in fields(problem(c.post(URL, json=body), 422)), body


def test_archived_patient_or_exercise_takes_no_new_session(clients: Any) -> None:
    c = clients.a_therapist
    p, e = _setup(c)
    c.delete(f"/api/v1/exercises/{e['id']}")
    body = {"patient_id": p["id"], "exercise_id": e["id"]}
    assert problem(c.post(URL, json=body), 422)["field"] == "body.exercise_id"
    e2 = make_exercise(c)
    c.delete(f"/api/v1/patients/{p['id']}")
    body = {"patient_id": p["id"], "exercise_id": e2["id"]}
    assert problem(c.post(URL, json=body), 422)["field"] == "body.patient_id"


def test_full_lifecycle_with_events(clients: Any) -> None:
    c = clients.a_therapist
    p, e = _setup(c)
    s = make_session(c, p["id"], e["id"])
    sid = s["id"]
    r = ok(c.post(f"{URL}/{sid}/start"))
    assert r["status"] == "running" and r["started_at"] is not None
    assert r["allowed_actions"] == ["pause", "complete", "stop", "estop", "abort"]
    assert ok(c.post(f"{URL}/{sid}/pause", json={"message": "patient asked"}))["status"] == "paused"
    assert ok(c.post(f"{URL}/{sid}/resume"))["status"] == "running"
    done = ok(c.post(f"{URL}/{sid}/complete", json={"outcome": "good", "pain_after": 2}))
    assert done["status"] == "completed" and done["ended_at"] is not None
    assert done["outcome"] == "good" and done["pain_after"] == 2
    assert done["duration_s"] is not None and done["duration_s"] >= 0
    assert done["allowed_actions"] == []
    events = ok(c.get(f"{URL}/{sid}/events", params={"sort": "at"}))["items"]
    changes = [ev["data"]["to"] for ev in events if ev["kind"] == "state_change"]
    assert changes == ["running", "paused", "running", "completed"]
    assert any("patient asked" in ev["message"] for ev in events)
    # terminal: every action is a 409 naming the state
    for action in ACTIONS:
        pr = problem(c.post(f"{URL}/{sid}/{action}"), 409)
        assert "completed" in pr["detail"], pr
    # a started session cannot be deleted, nor re-assigned to a robot
    assert "completed" in problem(c.delete(f"{URL}/{sid}"), 409)["detail"]
    pr = problem(c.patch(f"{URL}/{sid}", json={"scheduled_at": "2026-02-01T09:00:00Z"}), 409)
    assert pr["field"] == "body.scheduled_at"


def test_estop_and_stop_record_events(clients: Any) -> None:
    c = clients.a_therapist
    p, e = _setup(c)
    s1 = make_session(c, p["id"], e["id"])
    ok(c.post(f"{URL}/{s1['id']}/start"))
    r = ok(c.post(f"{URL}/{s1['id']}/estop", json={"message": "patient in pain"}))
    assert r["status"] == "stopped"
    ev = ok(c.get(f"{URL}/{s1['id']}/events", params={"kind": "estop"}))["items"]
    assert len(ev) == 1 and ev[0]["priority"] == "high" and ev[0]["message"] == "patient in pain"
    s2 = make_session(c, p["id"], e["id"])
    ok(c.post(f"{URL}/{s2['id']}/start"))
    ok(c.post(f"{URL}/{s2['id']}/pause"))
    assert ok(c.post(f"{URL}/{s2['id']}/stop"))["status"] == "stopped"
    ev = ok(c.get(f"{URL}/{s2['id']}/events", params={"kind": "stop"}))["items"]
    assert len(ev) == 1 and ev[0]["priority"] == "medium"
    s3 = make_session(c, p["id"], e["id"])
    # planned: only start and abort
    for action in ("pause", "resume", "complete", "stop", "estop"):
        pr = problem(c.post(f"{URL}/{s3['id']}/{action}"), 409)
        assert "planned" in pr["detail"] and pr["field"] == "status"
    assert ok(c.post(f"{URL}/{s3['id']}/abort"))["status"] == "aborted"
    s4 = make_session(c, p["id"], e["id"])
    ok(c.post(f"{URL}/{s4['id']}/start"))
    problem(c.post(f"{URL}/{s4['id']}/resume"), 409)  # running: resume is illegal
    problem(c.post(f"{URL}/{s4['id']}/start"), 409)
    ok(c.post(f"{URL}/{s4['id']}/pause"))
    for action in ("pause", "start", "complete"):
        assert "paused" in problem(c.post(f"{URL}/{s4['id']}/{action}"), 409)["detail"]
    assert ok(c.post(f"{URL}/{s4['id']}/abort"))["status"] == "aborted"


def test_events_api(clients: Any) -> None:
    c = clients.a_therapist
    p, e = _setup(c)
    s = make_session(c, p["id"], e["id"])
    ev = ok(
        c.post(
            f"{URL}/{s['id']}/events",
            json={
                "kind": "alarm",
                "priority": "medium",
                "message": "pressure low",
                "t": 12.5,
                "data": {"couple": 1},
            },
        ),
        201,
    )
    assert ev["kind"] == "alarm" and ev["t"] == 12.5 and ev["data"] == {"couple": 1}
    ok(c.post(f"{URL}/{s['id']}/events", json={"message": "a note"}), 201)
    assert ok(c.get(f"{URL}/{s['id']}/events", params={"priority": "medium"}))["total"] == 1
    assert ok(c.get(f"{URL}/{s['id']}/events"))["total"] == 2
    for body, field in (
        ({"kind": "estop", "message": "x"}, "body.kind"),
        ({"message": "bell\u0007"}, "body.message"),
        ({"message": "x", "data": {"blob": "y" * 9000}}, "body.data"),
        ({"message": "x", "t": -1}, "body.t"),
    ):
        assert field in fields(problem(c.post(f"{URL}/{s['id']}/events", json=body), 422))


def test_list_filters_and_sort(clients: Any) -> None:
    c = clients.a_therapist
    p1, e = _setup(c)
    p2 = make_patient(c)
    a = make_session(c, p1["id"], e["id"], scheduled_at="2026-01-10T08:00:00Z")
    b = make_session(c, p1["id"], e["id"], scheduled_at="2026-01-20T08:00:00Z")
    d = make_session(c, p2["id"], e["id"], scheduled_at="2026-01-15T08:00:00Z")
    ok(c.post(f"{URL}/{b['id']}/start"))
    ids = lambda page: [x["id"] for x in page["items"]]  # noqa: E731
    assert ids(ok(c.get(URL, params={"sort": "scheduled_at"}))) == [a["id"], d["id"], b["id"]]
    assert ids(ok(c.get(URL))) == [b["id"], d["id"], a["id"]]  # default: newest first
    assert set(ids(ok(c.get(URL, params={"patient_id": p1["id"]})))) == {a["id"], b["id"]}
    assert ids(ok(c.get(URL, params={"status": "running"}))) == [b["id"]]
    two = ok(c.get(URL, params=[("status", "running"), ("status", "planned")]))
    assert two["total"] == 3
    window = {"date_from": "2026-01-12T00:00:00Z", "date_to": "2026-01-16T00:00:00Z"}
    assert ids(ok(c.get(URL, params=window))) == [d["id"]]
    assert ok(c.get(URL, params={"exercise_id": e["id"]}))["total"] == 3
    assert "query.status.0" in fields(problem(c.get(URL, params={"status": "flying"}), 422))
    page = ok(c.get(URL, params={"limit": 1, "offset": 1, "sort": "scheduled_at"}))
    assert page["total"] == 3 and ids(page) == [d["id"]]
