"""Clinic A's clinical objects for the tenant-isolation walker (see
``tests/backend/security/tenant_samples.py`` for the format)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from backend_walker import Sample, SampleContext

if str(Path(__file__).parent) not in sys.path:  # loaded by the walker from another directory
    sys.path.insert(0, str(Path(__file__).parent))
from clinical_factories import batch, exercise_body, patient_body


def _post(ctx: SampleContext, url: str, body: dict[str, Any]) -> dict[str, Any]:
    r = ctx.clients.a_admin.post(url, json=body)
    assert r.status_code in (200, 201), r.text
    out: dict[str, Any] = r.json()
    return out


def _patient(ctx: SampleContext) -> Sample:
    body = patient_body(
        identifier="A-SECRET-MRN-1", family_name="Asecretfamily", given_name="Asecretgiven"
    )
    p = _post(ctx, "/api/v1/patients", body)
    return Sample(p["id"], markers=["A-SECRET-MRN-1", "Asecretfamily", "Asecretgiven"])


def _exercise(ctx: SampleContext) -> Sample:
    e = _post(ctx, "/api/v1/exercises", exercise_body(name="A secret exercise"))
    return Sample(e["id"], markers=["A secret exercise", e["current"]["id"]])


def _plan(ctx: SampleContext) -> Sample:
    body = {
        "patient_id": ctx.need("patient_id"),
        "name": "A secret plan",
        "start_date": "2026-01-05",
        "end_date": "2026-03-01",
        "goals": "A secret goal",
        "items": [{"exercise_id": ctx.need("exercise_id"), "sessions_per_week": 3}],
    }
    p = _post(ctx, "/api/v1/plans", body)
    return Sample(p["id"], markers=["A secret plan", "A secret goal"])


def _session(ctx: SampleContext) -> Sample:
    s = _post(
        ctx,
        "/api/v1/sessions",
        {
            "patient_id": ctx.need("patient_id"),
            "exercise_id": ctx.need("exercise_id"),
            "notes": "A secret session note",
        },
    )
    _post(ctx, f"/api/v1/sessions/{s['id']}/start", {})
    _post(ctx, f"/api/v1/sessions/{s['id']}/telemetry", batch(0, 50, q_shoulder=[-1.0] * 50))
    return Sample(s["id"], markers=["A secret session note"])


def _assessment(ctx: SampleContext) -> Sample:
    a = _post(
        ctx,
        "/api/v1/assessments",
        {
            "patient_id": ctx.need("patient_id"),
            "fma_ue": {"total": 41},
            "rom": {
                "shoulder_min_deg": -90,
                "shoulder_max_deg": 30,
                "elbow_min_deg": 5,
                "elbow_max_deg": 120,
            },
            "notes": "A secret assessment note",
        },
    )
    return Sample(a["id"], markers=["A secret assessment note"])


SAMPLES: dict[str, Any] = {
    "patient_id": _patient,
    "exercise_id": _exercise,
    "version": lambda ctx: "1",
    "plan_id": _plan,
    "session_id": _session,
    "assessment_id": _assessment,
}

BODIES: dict[tuple[str, str], Any] = {
    ("PATCH", "/api/v1/patients/{patient_id}"): {"notes": "changed by B"},
    ("PATCH", "/api/v1/exercises/{exercise_id}"): {"name": "changed by B"},
    ("PATCH", "/api/v1/plans/{plan_id}"): {"name": "changed by B"},
    ("PATCH", "/api/v1/sessions/{session_id}"): {"notes": "changed by B"},
    ("PATCH", "/api/v1/assessments/{assessment_id}"): {"notes": "changed by B"},
    ("POST", "/api/v1/sessions/{session_id}/events"): {"message": "event by B"},
    ("POST", "/api/v1/sessions/{session_id}/telemetry"): batch(1000, 10, q_shoulder=[0.5] * 10),
    ("POST", "/api/v1/assessments/{assessment_id}/apply-rom"): {"confirm": True},
}

SKIP: dict[tuple[str, str], str] = {
    ("GET", "/api/v1/exercises/{exercise_id}/versions/{version}"): (
        "the version number ('1') would be a leak marker matching any text; covered by "
        "tests/backend/clinical/test_clin_exercises.py::test_versions_of_other_clinic_404"
    ),
}
