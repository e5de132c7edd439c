"""REST controls of the view: preview (play, pause, scrub, speed), replay of stored telemetry
(1x / 2x / 4x), the patient's arm, the view's state; clinic scoping and auth; a live session
draws its patient and reference path from the database."""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np
import pytest
from clinical_factories import CIRCLE_SPEC, make_exercise, make_patient, make_session
from viz_helpers import wait_until

from backend.telemetry.service import store_batch
from backend.telemetry.synthetic import synthetic_session
from backend.viz.style import NODES

pytestmark = pytest.mark.timeout(90)


def _url(rid: str, tail: str) -> str:
    return f"/api/v1/robots/{rid}/viewer/{tail}"


def test_preview_play_pause_scrub_speed(vw: Any) -> None:
    rid = vw.robot()
    c = vw.clients.a_therapist
    r = c.post(_url(rid, "preview"), json={"spec": CIRCLE_SPEC, "max_points": 200})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["loaded"] and body["kind"] == "preview" and body["feasible"] is True
    assert body["speeds"] == [0.25, 0.5, 1.0, 2.0, 4.0] and not body["playing"]
    assert body["duration_s"] > 1.0
    rv = vw.hub.get(rid)
    assert rv.scene.ghost_root.visible is True
    assert np.asarray(rv.scene.nodes[NODES["ghost_path"]].points).shape[0] > 100
    play = c.post(_url(rid, "playback"), json={"action": "play"}).json()
    assert play["playing"] is True
    r = c.post(_url(rid, "playback"), json={"action": "seek", "position_s": 1.5})
    assert r.json()["position_s"] >= 1.5
    assert c.post(_url(rid, "playback"), json={"action": "speed", "speed": 4}).json()["speed"] == 4
    bad = c.post(_url(rid, "playback"), json={"action": "speed", "speed": 3})
    assert bad.status_code == 422 and "speed must be one of" in bad.json()["detail"]
    assert c.post(_url(rid, "playback"), json={"action": "seek"}).status_code == 422
    paused = c.post(_url(rid, "playback"), json={"action": "pause"}).json()
    assert paused["playing"] is False
    later = c.get(_url(rid, "playback")).json()
    assert later["position_s"] == paused["position_s"]  # paused stays put
    state = c.get(_url(rid, "state")).json()
    assert state["running"] is True and state["playback"]["kind"] == "preview"
    assert c.post(_url(rid, "playback"), json={"action": "close"}).json() == {
        "loaded": False, "kind": None, "title": None, "playing": False, "position_s": None,
        "duration_s": None, "speed": None, "speeds": [],
    }  # fmt: skip
    assert rv.scene.ghost_root.visible is False
    nothing = c.post(_url(rid, "playback"), json={"action": "play"})
    assert nothing.status_code == 422


def test_preview_of_an_infeasible_exercise(vw: Any) -> None:
    rid = vw.robot()
    spec = {"path": {"kind": "circle", "centre": [3.0, 3.0], "radius": 0.05}}
    r = vw.clients.a_therapist.post(_url(rid, "preview"), json={"spec": spec})
    assert r.status_code == 200, r.text  # planned, outside the workspace: shown, flagged
    body = r.json()
    assert body["feasible"] is False and body["violations"] >= 1
    assert "NOT feasible" in body["title"]


def test_replay_of_stored_telemetry(vw: Any) -> None:
    rid = vw.robot()
    c = vw.clients.a_therapist
    p, e = make_patient(c), make_exercise(c)
    s = make_session(c, p["id"], e["id"])
    assert c.post(f"/api/v1/sessions/{s['id']}/start").status_code == 200
    with vw.app.state.db.writer() as db:
        store_batch(db, uuid.UUID(s["id"]), synthetic_session(duration=6.0, rate=100.0),
                    clinic_id=vw.world.a.id)  # fmt: skip
        db.commit()
    r = c.post(_url(rid, "replay"), json={"session_id": s["id"], "speed": 4})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["kind"] == "replay" and body["speed"] == 4 and body["playing"] is True
    assert body["speeds"] == [1.0, 2.0, 4.0]
    assert body["duration_s"] == pytest.approx(6.0, abs=0.05)
    rv = vw.hub.get(rid)
    wait_until(lambda: rv.player.status()["position_s"] > 0.5, what="replay advancing")
    assert c.post(_url(rid, "replay"), json={"session_id": s["id"], "speed": 3}).status_code == 422
    s2 = make_session(c, p["id"], e["id"])  # no telemetry
    r = c.post(_url(rid, "replay"), json={"session_id": s2["id"]})
    assert r.status_code == 422 and "no stored telemetry" in r.json()["detail"]
    # another clinic's session is not found, even on a robot of ours
    b = vw.clients.b_therapist
    sb = make_session(b, make_patient(b)["id"], make_exercise(b)["id"])
    assert c.post(_url(rid, "replay"), json={"session_id": sb["id"]}).status_code == 404


def test_patient_arm_and_scoping(vw: Any) -> None:
    rid, rid_b = vw.robot("a"), vw.robot("b")
    c, b = vw.clients.a_therapist, vw.clients.b_therapist
    p = make_patient(c)
    assert c.put(_url(rid, "patient"), json={"patient_id": p["id"]}).status_code == 204
    rv = vw.hub.get(rid)
    assert rv.scene.patient is not None
    assert rv.scene.patient.upper_arm_length == pytest.approx(0.300)
    pb = make_patient(b)
    assert c.put(_url(rid, "patient"), json={"patient_id": pb["id"]}).status_code == 404
    assert c.put(_url(rid, "patient"), json={"patient_id": None}).status_code == 204
    assert rv.scene.patient is None
    # scoping and auth on every control
    assert b.get(_url(rid, "state")).status_code == 404
    assert b.post(_url(rid, "playback"), json={"action": "play"}).status_code == 404
    assert c.get(_url(rid_b, "playback")).status_code == 404
    assert vw.clients.anon.get(_url(rid, "state")).status_code == 401
    assert vw.clients.a_key.get(_url(rid, "state")).status_code == 403
    no_csrf = vw.clients.a_therapist.headers.pop("X-CSRF-Token")
    try:
        assert c.post(_url(rid, "playback"), json={"action": "play"}).status_code == 403
    finally:
        vw.clients.a_therapist.headers["X-CSRF-Token"] = no_csrf


def test_live_session_draws_patient_and_reference(vw: Any) -> None:
    rid = vw.robot()
    c = vw.clients.a_therapist
    s = make_session(c, make_patient(c)["id"], make_exercise(c)["id"])
    assert c.get(_url(rid, "state")).json()["running"] is False
    c.put(_url(rid, "patient"), json={"patient_id": None})  # starts the view
    vw.stream(rid, s["id"], 3)
    rv = vw.hub.get(rid)
    wait_until(lambda: rv.scene.nodes[NODES["reference"]].visible, what="reference drawn")
    ref = np.asarray(rv.scene.nodes[NODES["reference"]].points)
    centre = ref[:, 0, :2].mean(axis=0)
    assert centre == pytest.approx(CIRCLE_SPEC["path"]["centre"], abs=0.01)
    assert rv.scene.patient is not None and rv.scene.patient.forearm_length == pytest.approx(0.34)
    state = c.get(_url(rid, "state")).json()
    assert state["session_id"] == s["id"] and state["state"] == "running"
