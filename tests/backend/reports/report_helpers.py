"""Helpers for the report tests: a patient with a robot, an exercise, sessions with realistic
synthetic telemetry (stored through the telemetry service), assessments and a plan."""

from __future__ import annotations

import datetime as dt
import itertools
import uuid
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from fastapi import FastAPI

_counter = itertools.count(1)

# The circle of backend.telemetry.synthetic's defaults, traced at 60 mm/s: 1 repetition takes
# 2*pi*0.1/0.06 = 10.5 s; 30 s of telemetry hold 2 complete repetitions of 3 prescribed.
CIRCLE_SPEC: dict[str, Any] = {
    "path": {"kind": "circle", "centre": [0.42, -0.30], "radius": 0.10},
    "timing": {"max_ee_speed": 0.06, "repetitions": 3, "rest": 0.0},
}


def ok(r: Any, status: int = 200) -> Any:
    assert r.status_code == status, f"{r.status_code}: {r.text[:800]}"
    return r.json() if r.headers.get("content-type", "").startswith("application/") and \
        "json" in r.headers.get("content-type", "") else r


def patient_body(**over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "identifier": f"REP-{next(_counter):06d}",
        "given_name": "Giulia",
        "family_name": "Bianchi",
        "birth_date": "1958-07-14",
        "sex": "female",
        "affected_side": "right",
        "diagnosis": "Ischaemic stroke, 4 months",
        "body_mass_kg": 64.0,
        "upper_arm_length_mm": 300.0,
        "forearm_length_mm": 340.0,
        "rom": {"shoulder_min_deg": -105.0, "shoulder_max_deg": 60.0,
                "elbow_min_deg": 5.0, "elbow_max_deg": 150.0},
        "max_ee_speed_mm_s": 100.0,
        "consent": {"given": True, "date": "2026-01-10", "scope": "treatment"},
    }
    body.update(over)
    return body


@dataclass
class Scenario:
    patient: dict[str, Any]
    exercise: dict[str, Any]
    robot_id: str
    sessions: list[str] = field(default_factory=list)


def make_robot(app: FastAPI, clinic_id: uuid.UUID, serial: str | None = None) -> str:
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot

    with app.state.db.writer() as s:
        serial = serial or f"PA-{uuid.uuid4().hex[:8]}"
        robot, _ = create_robot(s, clinic_id, RobotCreate(serial=serial))
        s.commit()
        return str(robot.id)


def scenario(app: FastAPI, client: Any, clinic_id: uuid.UUID, *, mode: str = "passive",
             spec: dict[str, Any] | None = None, **patient: Any) -> Scenario:
    p = ok(client.post("/api/v1/patients", json=patient_body(**patient)), 201)
    e = ok(client.post("/api/v1/exercises", json={
        "name": f"Circle {next(_counter)}", "description": "", "spec": spec or CIRCLE_SPEC,
        "mode": mode, "controller": "paper-fuzzy"}), 201)
    return Scenario(p, e, make_robot(app, clinic_id))


def store(app: FastAPI, clinic_id: uuid.UUID, session_id: str, block: Any) -> None:
    from backend.telemetry.service import store_batch

    with app.state.db.writer() as s:
        store_batch(s, uuid.UUID(session_id), block, clinic_id=clinic_id)
        s.commit()


def run_session(app: FastAPI, client: Any, sc: Scenario, clinic_id: uuid.UUID, *,
                seconds: float = 30.0, seed: int = 0, complete: bool = True,
                pain: tuple[int, int] | None = (3, 2), block: Any = None,
                scheduled_at: dt.datetime | None = None) -> str:
    """A session of ``sc`` with synthetic telemetry, started (and completed) via the API."""
    from backend.telemetry.synthetic import synthetic_session

    # without a robot: starting a robot's session needs its controller online (issue 5); the
    # robot is attached afterwards (the FHIR Device needs it)
    body: dict[str, Any] = {"patient_id": sc.patient["id"], "exercise_id": sc.exercise["id"]}
    if pain:
        body["pain_before"] = pain[0]
    if scheduled_at is not None:
        body["scheduled_at"] = scheduled_at.isoformat()
    s = ok(client.post("/api/v1/sessions", json=body), 201)
    ok(client.post(f"/api/v1/sessions/{s['id']}/start", json={}))
    if block is None:
        block = synthetic_session(seconds, 500.0, seed=seed)
    store(app, clinic_id, s["id"], block)
    if complete:
        extra = {"pain_after": pain[1]} if pain else {}
        ok(client.post(f"/api/v1/sessions/{s['id']}/complete", json=extra))
    attach_robot(app, s["id"], sc.robot_id)
    sc.sessions.append(s["id"])
    return str(s["id"])


def attach_robot(app: FastAPI, session_id: str, robot_id: str) -> None:
    from backend.models.clinical import TherapySession

    with app.state.db.writer() as s:
        row = s.get(TherapySession, uuid.UUID(session_id))
        assert row is not None
        row.robot_id = uuid.UUID(robot_id)
        s.commit()


def with_holding(block: Any, t0: float, t1: float) -> Any:
    """A copy of ``block`` whose state is holding (4) for t0 <= t < t1."""
    from backend.telemetry.codec import SampleBlock

    values = {k: v.copy() for k, v in block.values.items()}
    values["state"][(block.t >= t0) & (block.t < t1)] = 4.0
    return SampleBlock(block.seq.copy(), block.t.copy(), values)


def drop(block: Any, *names: str) -> Any:
    from backend.telemetry.codec import SampleBlock

    return SampleBlock(block.seq, block.t, {k: v for k, v in block.values.items()
                                            if k not in names})


def near(a: float, b: float, tol: float) -> bool:
    return bool(np.isfinite(a) and abs(a - b) <= tol)
