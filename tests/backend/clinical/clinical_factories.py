"""Request bodies and small helpers shared by the clinical API tests."""

from __future__ import annotations

import itertools
import uuid
from typing import Any

_counter = itertools.count(1)


def patient_body(**over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "identifier": f"MRN-{next(_counter):06d}",
        "given_name": "Maria",
        "family_name": "Rossi",
        "birth_date": "1956-04-02",
        "sex": "female",
        "affected_side": "right",
        "diagnosis": "Ischaemic stroke, left MCA, 3 months",
        "body_mass_kg": 68.5,
        "upper_arm_length_mm": 300.0,
        "forearm_length_mm": 340.0,
        "rom": {
            "shoulder_min_deg": -100.0,
            "shoulder_max_deg": 40.0,
            "elbow_min_deg": 10.0,
            "elbow_max_deg": 130.0,
        },
        "max_ee_speed_mm_s": 80.0,
        "consent": {"given": True, "date": "2026-01-10", "scope": "treatment and research"},
        "notes": "Prefers morning sessions.\nUses glasses.",
    }
    body.update(over)
    return body


CIRCLE_SPEC: dict[str, Any] = {
    "path": {"kind": "circle", "centre": [0.42, -0.30], "radius": 0.08},
    "timing": {"max_ee_speed": 0.06, "repetitions": 2, "rest": 1.0},
}

LINE_SPEC: dict[str, Any] = {
    "path": {"kind": "line", "start": [0.40, -0.35], "end": [0.50, -0.25]},
    "timing": {"max_ee_speed": 0.05, "repetitions": 3},
}


def exercise_body(**over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "name": "Forward circle",
        "description": "Small circle in front of the body",
        "spec": CIRCLE_SPEC,
        "mode": "passive",
        "controller": "paper-fuzzy",
    }
    body.update(over)
    return body


def ok(r: Any, status: int = 200) -> Any:
    assert r.status_code == status, f"{r.status_code}: {r.text[:800]}"
    return r.json() if r.content else None


def problem(r: Any, status: int) -> dict[str, Any]:
    assert r.status_code == status, f"{r.status_code}: {r.text[:800]}"
    assert r.headers["content-type"].startswith("application/problem+json"), r.headers
    body: dict[str, Any] = r.json()
    return body


def fields(p: dict[str, Any]) -> set[str]:
    """Every offending field a problem names."""
    out = {e["loc"] for e in p.get("errors", [])}
    if p.get("field"):
        out.add(p["field"])
    return out


def make_patient(client: Any, **over: Any) -> dict[str, Any]:
    return ok(client.post("/api/v1/patients", json=patient_body(**over)), 201)  # type: ignore[no-any-return]


def make_exercise(client: Any, **over: Any) -> dict[str, Any]:
    return ok(client.post("/api/v1/exercises", json=exercise_body(**over)), 201)  # type: ignore[no-any-return]


def make_session(client: Any, patient_id: str, exercise_id: str, **over: Any) -> dict[str, Any]:
    body = {"patient_id": patient_id, "exercise_id": exercise_id, **over}
    return ok(client.post("/api/v1/sessions", json=body), 201)  # type: ignore[no-any-return]


def started_session(app: Any, clients: Any) -> tuple[uuid.UUID, uuid.UUID]:
    """(session id, clinic id) of a new session of clinic A, started (telemetry accepted)."""
    from backend.models.clinical import TherapySession

    c = clients.a_admin
    p, e = make_patient(c), make_exercise(c)
    s = ok(c.post(f"/api/v1/sessions/{make_session(c, p['id'], e['id'])['id']}/start"))
    sid = uuid.UUID(s["id"])
    with app.state.db.reader() as db:
        return sid, db.get(TherapySession, sid).clinic_id


def batch(
    seq_start: int, n: int, *, rate: float = 500.0, **channels: list[float | None]
) -> dict[str, Any]:
    """A JSON telemetry batch with ``t = seq / rate``."""
    return {
        "seq_start": seq_start,
        "t": [(seq_start + i) / rate for i in range(n)],
        "channels": channels,
    }
