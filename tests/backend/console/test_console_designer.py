"""``GET /api/v1/designer/workspace`` (backend/designer.py): the machine workspace polygon, the
part inside a patient's ROM, tenancy, scopes and the audit entry."""

from __future__ import annotations

import itertools
import math

import numpy as np
from backend_testkit import Clients

from backend.designer import workspace_of
from controller.kinematics.planar import fk_batch
from controller.model.params import default_robot
from controller.model.patient import PatientEnvelope


def patient_body() -> dict[str, object]:
    return {
        "identifier": "DESIGNER-0001",
        "given_name": "Maria",
        "family_name": "Rossi",
        "birth_date": "1956-04-02",
        "sex": "female",
        "affected_side": "right",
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
    }


def fk(q: np.ndarray, l1: float, l2: float) -> np.ndarray:
    return fk_batch(np.asarray(q, dtype=float)[None, :], l1, l2)[0]


def _inside(poly: np.ndarray, p: tuple[float, float]) -> bool:
    """Even-odd ray casting."""
    x, y = p
    inside = False
    for (x0, y0), (x1, y1) in itertools.pairwise(poly):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def test_machine_workspace_matches_forward_kinematics(clients: Clients) -> None:
    r = clients.a_therapist.get("/api/v1/designer/workspace")
    assert r.status_code == 200, r.text
    body = r.json()
    model = default_robot()
    assert body["patient"] is None and body["patient_id"] is None
    assert math.isclose(body["upper_arm_mm"], model.l1 * 1000)
    poly = np.array(body["machine"]["boundary_mm"])
    assert np.allclose(poly[0], poly[-1])  # closed
    rng = body["machine"]["range"]
    assert rng["shoulder_min_deg"] == round(math.degrees(model.shoulder.lower), 9)
    # a corner of the joint rectangle lies on the polygon; the centre of the rectangle inside
    corner = fk(np.array([model.shoulder.lower, model.elbow.upper]), model.l1, model.l2) * 1000
    assert np.min(np.linalg.norm(poly - corner, axis=1)) < 1e-6 + 0.01
    mid = np.array([(model.shoulder.lower + model.shoulder.upper) / 2,
                    (model.elbow.lower + model.elbow.upper) / 2])  # fmt: skip
    assert _inside(poly, tuple(fk(mid, model.l1, model.l2) * 1000))
    assert not _inside(poly, (2000.0, 0.0))
    assert "hand_to_mouth" in body["adl_presets"]


def test_patient_region_is_the_rom_inside_the_machine(clients: Clients) -> None:
    c = clients.a_therapist
    p = c.post("/api/v1/patients", json=patient_body()).json()
    r = c.get("/api/v1/designer/workspace", params={"patient_id": p["id"], "step_deg": 5})
    assert r.status_code == 200, r.text
    body = r.json()
    region = body["patient"]
    assert region["range"] == {"shoulder_min_deg": -100.0, "shoulder_max_deg": 40.0,
                               "elbow_min_deg": 10.0, "elbow_max_deg": 130.0}  # fmt: skip
    assert region["max_ee_speed_mm_s"] == 80.0
    model = default_robot()
    poly = np.array(region["boundary_mm"])
    inside_rom = fk(np.radians([-30.0, 70.0]), model.l1, model.l2) * 1000
    outside_rom = fk(np.radians([80.0, 70.0]), model.l1, model.l2) * 1000  # shoulder 80 > 40
    assert _inside(poly, tuple(inside_rom))
    assert not _inside(poly, tuple(outside_rom))
    assert _inside(np.array(body["machine"]["boundary_mm"]), tuple(outside_rom))
    audit = clients.a_admin.get(
        "/api/v1/audit", params={"action": "patient.read", "entity_id": p["id"]}
    ).json()
    assert any((e["detail"] or {}).get("purpose") == "exercise.designer" for e in audit["items"])


def test_other_clinics_patient_is_404_and_bad_step_422(clients: Clients) -> None:
    p = clients.a_therapist.post("/api/v1/patients", json=patient_body()).json()
    r = clients.b_therapist.get("/api/v1/designer/workspace", params={"patient_id": p["id"]})
    assert r.status_code == 404
    r = clients.a_therapist.get("/api/v1/designer/workspace", params={"step_deg": 0})
    assert r.status_code == 422 and r.json()["field"] == "query.step_deg"
    assert clients.anon.get("/api/v1/designer/workspace").status_code == 401


def test_workspace_of_without_envelope_and_with_machine_envelope() -> None:
    model = default_robot()
    machine, none = workspace_of(model, None, math.radians(5))
    assert none is None
    _, same = workspace_of(model, PatientEnvelope.machine(model), math.radians(5))
    assert same is not None and same.boundary_mm == machine.boundary_mm
