"""The read paths of GET /patients and GET /sessions/{id} (backend.core.readpath) answer exactly
what the ORM/pydantic path answers (service.list_patients + Page.build, service.get_session +
SessionRead.of, dumped as FastAPI dumps the response model), byte for byte, over filters, sorts
and pages; they write the same audit entries and keep tenant isolation and the problem answers.
"""

from __future__ import annotations

import json
import uuid
from typing import Any

import pytest
from clinical_factories import make_exercise, make_patient, make_session, ok, problem
from fastapi import FastAPI
from pydantic import TypeAdapter
from sqlalchemy import select

from backend.auth.cache import cache
from backend.core.pagination import Page, PageParams, SortSpec
from backend.core.security import Principal
from backend.models import AuditLog
from backend.patients import service as patients
from backend.patients.schemas import PatientRead
from backend.sessions import service as sessions
from backend.sessions.schemas import SessionRead

URL = "/api/v1/patients"
PAGE = TypeAdapter(Page[PatientRead])
SESSION = TypeAdapter(SessionRead)


def _therapist(world: Any) -> Principal:
    t = world.a.therapist
    return Principal(kind="user", id=t.id, clinic_id=world.a.id, label=t.email, role="therapist")


def _orm_patient_page(app: FastAPI, principal: Principal, params: dict[str, Any]) -> bytes:
    """The body the ORM path builds for ``params`` (as the router did before the read path)."""
    p = dict(params)
    page = PageParams(limit=int(p.pop("limit", 50)), offset=int(p.pop("offset", 0)))
    sort_arg = str(p.pop("sort", "name"))
    sort = SortSpec(field=sort_arg.lstrip("-"), descending=sort_arg.startswith("-"))
    filters = {
        "q": p.pop("q", None),
        "identifier": p.pop("identifier", None),
        "affected_side": p.pop("affected_side", None),
        "sex": p.pop("sex", None),
        "consent_given": p.pop("consent_given", None),
        "include_archived": p.pop("include_archived", False),
    }
    assert not p, p
    with app.state.db.reader() as s:
        items, total = patients.list_patients(s, principal, page, sort, None, **filters)
        value = Page.build(items, total, page, PatientRead)
        s.rollback()  # the ORM path's audit entry is not wanted here
    return PAGE.dump_json(value, by_alias=True)


def _audit(app: FastAPI, request_id: str) -> list[AuditLog]:
    with app.state.db.reader() as s:
        stmt = select(AuditLog).where(AuditLog.request_id == request_id)
        return list(s.scalars(stmt))


@pytest.fixture
def patient_set(clients: Any) -> list[dict[str, Any]]:
    """Patients of clinic A with varied fields (one archived, one with odd characters) and one
    of clinic B (never listed for A)."""
    c = clients.a_therapist
    made = [
        make_patient(c, given_name="Anna", family_name="Zeta", sex="female", affected_side="left"),
        make_patient(
            c, given_name="Bruno", family_name="Alpha", sex="male", birth_date="1940-01-01"
        ),
        make_patient(c, given_name="Chloé", family_name="Müller_%", sex="other", diagnosis=None),
        make_patient(
            c,
            given_name="Dario",
            family_name="Alpha",
            sex="unknown",
            affected_side="both",
            consent={"given": False},
            upper_arm_length_mm=287.3,
            notes="",
        ),
        make_patient(
            c,
            given_name="Eva",
            family_name="Rossi",
            rom={
                "shoulder_min_deg": -33.333333,
                "shoulder_max_deg": 12.5,
                "elbow_min_deg": 0.1,
                "elbow_max_deg": 159.9,
            },
        ),
    ]
    archived = make_patient(c, given_name="Fritz", family_name="Archiv")
    assert c.delete(f"{URL}/{archived['id']}").status_code == 204
    make_patient(clients.b_therapist, given_name="Other", family_name="Clinic")
    return made


QUERIES: list[dict[str, Any]] = [
    {},
    {"sort": "-name"},
    {"sort": "given_name"},
    {"sort": "-birth_date"},
    {"sort": "created_at"},
    {"sort": "-updated_at"},
    {"sort": "identifier"},
    {"limit": 2},  # a full page: the count query runs
    {"limit": 2, "offset": 2},
    {"limit": 2, "offset": 4},
    {"offset": 50},  # past the end: the count tells the total
    {"limit": 1, "offset": 3, "sort": "-name"},
    {"q": "alpha"},
    {"q": "ALP", "sort": "-given_name"},
    {"q": "_%"},  # LIKE wildcards are escaped
    {"q": "ü"},
    {"q": "nobody"},
    {"identifier": "does-not-exist"},
    {"affected_side": "left"},
    {"affected_side": "both", "sex": "unknown"},
    {"sex": "male"},
    {"consent_given": True},
    {"consent_given": False},
    {"include_archived": True},
    {"include_archived": True, "sort": "-created_at", "limit": 3},
    {"q": "a", "sex": "female", "consent_given": True, "include_archived": True, "limit": 1},
]


@pytest.mark.parametrize("params", QUERIES, ids=lambda p: json.dumps(p, sort_keys=True))
def test_patient_list_same_bytes_as_orm_path(
    app: FastAPI, clients: Any, world: Any, patient_set: list[dict[str, Any]], params: Any
) -> None:
    r = clients.a_therapist.get(URL, params=params)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/json"
    assert r.content == _orm_patient_page(app, _therapist(world), params)
    body = r.json()
    assert "Clinic" not in {p["family_name"] for p in body["items"]}  # never clinic B's


def test_patient_list_by_identifier_and_api_key(
    app: FastAPI, clients: Any, world: Any, patient_set: list[dict[str, Any]]
) -> None:
    mrn = patient_set[2]["identifier"]
    r = clients.a_therapist.get(URL, params={"identifier": mrn})
    assert [p["id"] for p in ok(r)["items"]] == [patient_set[2]["id"]]
    assert r.content == _orm_patient_page(app, _therapist(world), {"identifier": mrn})
    # an API key (Bearer) sees the same body as the therapist of its clinic
    assert clients.a_key.get(URL, params={"sort": "-name"}).content == (
        clients.a_therapist.get(URL, params={"sort": "-name"}).content
    )


def test_patient_list_audit_entry(
    app: FastAPI, clients: Any, world: Any, patient_set: list[dict[str, Any]]
) -> None:
    r = clients.a_therapist.get(URL, params={"limit": 2, "sort": "-name"})
    body = ok(r)
    [entry] = _audit(app, r.headers["x-request-id"])
    assert entry.action == "patient.list" and entry.entity_type == "patient"
    assert entry.entity_id is None
    assert entry.clinic_id == world.a.id
    assert (entry.actor_type, entry.actor_id) == ("user", str(world.a.therapist.id))
    assert entry.actor_label == world.a.therapist.email
    assert entry.detail == {
        "count": 2,
        "total": body["total"],
        "ids": [p["id"] for p in body["items"]],
    }
    assert entry.ip and entry.user_agent  # the test client's address and agent


def test_patient_list_problems(clients: Any, patient_set: list[dict[str, Any]]) -> None:
    p = problem(clients.anon.get(URL), 401)
    assert p["status"] == 401 and p["instance"] == URL
    for params, field in (
        ({"sort": "diagnosis"}, "query.sort"),
        ({"limit": 0}, "query.limit"),
        ({"limit": 201}, "query.limit"),
        ({"offset": -1}, "query.offset"),
        ({"sex": "robot"}, "query.sex"),
        ({"q": "x" * 101}, "query.q"),
    ):
        p = problem(clients.a_therapist.get(URL, params=params), 422)
        assert p["field"] == field, p


def test_patient_list_after_cache_miss(
    app: FastAPI, clients: Any, world: Any, patient_set: list[dict[str, Any]]
) -> None:
    """A caller not in the principal cache is looked up in the database (same answer)."""
    cache.clear()
    r = clients.a_therapist.get(URL)
    assert r.content == _orm_patient_page(app, _therapist(world), {})
    cache.clear()
    r = clients.a_key.get(URL)
    assert r.content == _orm_patient_page(app, _therapist(world), {})
    [entry] = _audit(app, r.headers["x-request-id"])
    assert entry.actor_type == "api_key"


def test_patient_list_after_changes(
    app: FastAPI, clients: Any, world: Any, patient_set: list[dict[str, Any]]
) -> None:
    """The items' JSON is memoised by the row's values: a change (or a change and its undo,
    updated_at moves on) is listed at once, as the ORM path lists it."""
    c = clients.a_therapist
    first = ok(c.get(URL))
    pid = patient_set[0]["id"]
    ok(c.patch(f"{URL}/{pid}", json={"notes": "changed", "body_mass_kg": 71.5}))
    r = c.get(URL)
    assert r.content == _orm_patient_page(app, _therapist(world), {}) != first
    listed = {p["id"]: p for p in r.json()["items"]}
    assert (listed[pid]["notes"], listed[pid]["body_mass_kg"]) == ("changed", 71.5)
    ok(c.patch(f"{URL}/{pid}", json={"notes": patient_set[0]["notes"], "body_mass_kg":
                                     patient_set[0]["body_mass_kg"]}))  # fmt: skip
    again = c.get(URL)
    assert again.content == _orm_patient_page(app, _therapist(world), {})
    assert again.json()["items"] != first["items"]  # updated_at moved on


def _session_world(clients: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    c = clients.a_therapist
    patient = make_patient(c)
    exercise = make_exercise(c)
    planned = make_session(c, patient["id"], exercise["id"], notes="first", pain_before=3)
    done = make_session(c, patient["id"], exercise["id"])
    for action in ("start", "complete"):
        ok(c.post(f"/api/v1/sessions/{done['id']}/{action}", json={}))
    return planned, done


def _orm_session(app: FastAPI, principal: Principal, session_id: str) -> bytes:
    with app.state.db.reader() as s:
        value = SessionRead.of(*sessions.get_session(s, principal, uuid.UUID(session_id), None))
        s.rollback()
    return SESSION.dump_json(value, by_alias=True)


def test_session_detail_same_bytes_as_orm_path_and_audited(
    app: FastAPI, clients: Any, world: Any
) -> None:
    for sess in _session_world(clients):
        r = clients.a_therapist.get(f"/api/v1/sessions/{sess['id']}")
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "application/json"
        assert r.content == _orm_session(app, _therapist(world), sess["id"])
        [entry] = _audit(app, r.headers["x-request-id"])
        assert (entry.action, entry.entity_type, entry.entity_id) == (
            "session.read",
            "session",
            sess["id"],
        )
        assert entry.clinic_id == world.a.id and entry.actor_id == str(world.a.therapist.id)
        assert entry.detail is None
    got = ok(clients.a_therapist.get(f"/api/v1/sessions/{sess['id']}"))
    assert got["status"] == "completed" and got["duration_s"] is not None


def test_session_detail_other_clinic_and_unknown_404(
    app: FastAPI, clients: Any, world: Any
) -> None:
    planned, _ = _session_world(clients)
    for c in clients.of_clinic("b"):
        r = c.get(f"/api/v1/sessions/{planned['id']}")
        p = problem(r, 404)
        assert p["detail"] == f"session {planned['id']} not found"
        assert r.headers["content-type"].startswith("application/problem+json")
        assert "session.read" not in {e.action for e in _audit(app, r.headers["x-request-id"])}
    missing = uuid.uuid4()
    problem(clients.a_therapist.get(f"/api/v1/sessions/{missing}"), 404)
    assert problem(clients.a_therapist.get("/api/v1/sessions/not-a-uuid"), 422)["field"] == (
        "path.session_id"
    )
    assert problem(clients.anon.get(f"/api/v1/sessions/{planned['id']}"), 401)["status"] == 401


SESSION_PAGE = TypeAdapter(Page[SessionRead])


def _orm_session_page(app: FastAPI, principal: Principal, params: dict[str, Any]) -> bytes:
    """The body the ORM path builds for ``params`` (as the router did before the read path)."""
    import datetime as dt

    p = dict(params)
    page = PageParams(limit=int(p.pop("limit", 50)), offset=int(p.pop("offset", 0)))
    sort = SortSpec.of(str(p.pop("sort", "-scheduled_at")))
    filters: dict[str, Any] = {k: p.pop(k, None) for k in (
        "patient_id", "robot_id", "therapist_id", "exercise_id", "plan_id")}  # fmt: skip
    filters = {k: uuid.UUID(v) if v else None for k, v in filters.items()}
    filters["status"] = p.pop("status", None)
    for k in ("date_from", "date_to"):
        v = p.pop(k, None)
        filters[k] = dt.datetime.fromisoformat(v).replace(tzinfo=dt.UTC) if v else None
    assert not p, p
    with app.state.db.reader() as s:
        rows, total = sessions.list_sessions(s, principal, page, sort, None, **filters)
        value = Page[SessionRead](items=[SessionRead.of(a, b) for a, b in rows], total=total,
                                  limit=page.limit, offset=page.offset)  # fmt: skip
        s.rollback()
    return SESSION_PAGE.dump_json(value, by_alias=True)


def test_session_list_same_bytes_as_orm_path_and_audited(
    app: FastAPI, clients: Any, world: Any
) -> None:
    c = clients.a_therapist
    planned, done = _session_world(clients)
    other = make_session(c, make_patient(c)["id"], make_exercise(c)["id"],
                         scheduled_at="2031-05-01T10:00:00Z")  # fmt: skip
    ok(c.post(f"/api/v1/sessions/{other['id']}/start", json={}))
    make_session(clients.b_therapist, make_patient(clients.b_therapist)["id"],
                 make_exercise(clients.b_therapist)["id"])  # clinic B: never listed  # fmt: skip
    queries: list[dict[str, Any]] = [
        {},
        {"sort": "status"},
        {"sort": "-created_at", "limit": 1},  # a full page: the count runs
        {"sort": "started_at", "limit": 2, "offset": 1},
        {"offset": 10},
        {"status": ["planned"]},
        {"status": ["running", "completed"]},
        {"status": ["completed", "completed", "aborted"]},
        {"patient_id": planned["patient_id"]},
        {"patient_id": planned["patient_id"], "status": ["completed"]},
        {"exercise_id": other["exercise_id"]},
        {"therapist_id": str(world.a.therapist.id), "sort": "scheduled_at"},
        {"robot_id": str(uuid.uuid4())},
        {"plan_id": str(uuid.uuid4())},
        {"date_from": "2030-01-01T00:00:00"},
        {"date_to": "2030-01-01T00:00:00", "sort": "-started_at"},
    ]
    for params in queries:
        r = c.get("/api/v1/sessions", params=params)
        assert r.status_code == 200, (params, r.text)
        assert r.headers["content-type"] == "application/json"
        assert r.content == _orm_session_page(app, _therapist(world), params), params
    body = ok(c.get("/api/v1/sessions"))
    assert {s["id"] for s in body["items"]} == {planned["id"], done["id"], other["id"]}
    r = c.get("/api/v1/sessions", params={"limit": 2})
    [entry] = _audit(app, r.headers["x-request-id"])
    ids = [s["id"] for s in r.json()["items"]]
    assert (entry.action, entry.entity_type, entry.entity_id) == ("session.list", "session", None)
    assert entry.detail == {"count": 2, "total": 3, "ids": ids}
    assert problem(c.get("/api/v1/sessions", params={"status": "nope"}), 422)["field"] == (
        "query.status.0"
    )
