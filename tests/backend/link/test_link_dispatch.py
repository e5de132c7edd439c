"""Session actions reach the robot as protocol messages; robot states map back onto the
session; commands to an offline robot."""

from __future__ import annotations

from typing import Any

import pytest

from controller.protocol import Command, Job

pytestmark = pytest.mark.timeout(90)
URL = "/api/v1/sessions"


def _commands(f: Any) -> list[str]:
    return [
        ("job" if isinstance(m, Job) else m.type)
        for _, m in f.received
        if isinstance(m, Job | Command)
    ]


def test_start_sends_job_then_commands(lw: Any) -> None:
    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    c = lw.clients.a_therapist
    out = c.post(f"{URL}/{s['id']}/start")
    assert out.status_code == 200, out.text
    assert out.json()["status"] == "running"
    assert _commands(f) == ["job", "arm", "start"]
    job = next(m for _, m in f.received if isinstance(m, Job))
    assert job.session_id == s["id"]
    assert job.trajectory["path"]["kind"] == "circle"
    assert job.mode == "passive" and job.controller == "paper-fuzzy"
    # the patient's envelope in SI (rad), the patient without identity
    assert job.envelope.shoulder_max == pytest.approx(0.6981, abs=1e-3)  # 40 deg
    assert job.patient is not None and job.patient.upper_arm_length == pytest.approx(0.30)
    assert "Rossi" not in job.model_dump_json() and "MRN" not in job.model_dump_json()
    for action, expect in (("pause", "pause"), ("resume", "resume"), ("stop", "stop")):
        out = c.post(f"{URL}/{s['id']}/{action}")
        assert out.status_code == 200, out.text
        assert _commands(f)[-1] == expect
    assert lw.status(s["id"]) == "stopped"


def test_robot_refusal_rolls_back(lw: Any) -> None:
    r = lw.robot()
    f = lw.fake(r, refuse=["job"])
    s = lw.session(r)
    out = lw.clients.a_therapist.post(f"{URL}/{s['id']}/start")
    assert out.status_code == 409
    assert out.json()["type"].endswith("robot-rejected")
    assert "refused" in out.json()["detail"]
    assert lw.status(s["id"]) == "planned"
    assert _commands(f) == ["job"]


def test_commands_to_an_offline_robot(lw: Any) -> None:
    r = lw.robot()
    s = lw.session(r)
    c = lw.clients.a_therapist
    out = c.post(f"{URL}/{s['id']}/start")
    assert out.status_code == 409
    assert out.json()["type"].endswith("robot-offline")
    assert lw.status(s["id"]) == "planned"
    assert c.post(f"{URL}/{s['id']}/arm").status_code == 409
    assert c.post(f"/api/v1/robots/{r.id}/rearm").status_code == 409
    # estop is never refused: recorded, reported as not delivered
    out = c.post(f"/api/v1/robots/{r.id}/estop")
    assert out.status_code == 200
    assert out.json()["delivered"] is False and out.json()["status"] == "offline"
    # a console-only session (no robot) still works as before
    plain = lw.session(None)
    assert c.post(f"{URL}/{plain['id']}/start").status_code == 200


def test_session_estop_when_the_robot_goes_away(lw: Any) -> None:
    from link_helpers import wait_until

    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    c = lw.clients.a_therapist
    assert c.post(f"{URL}/{s['id']}/start").status_code == 200
    f.go_silent()  # answers nothing: the estop is not confirmed
    out = c.post(f"{URL}/{s['id']}/estop")
    assert out.status_code == 200 and out.json()["status"] in ("stopped", "aborted")
    kinds = {(e["kind"], e["priority"]) for e in lw.events(s["id"])}
    assert ("estop", "high") in kinds or ("alarm", "high") in kinds
    wait_until(lambda: not lw.online(r), what="silent robot offline")


def test_estop_delivered_and_state_mapping(lw: Any) -> None:
    from link_helpers import wait_until

    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    c = lw.clients.a_therapist
    assert c.post(f"{URL}/{s['id']}/start").status_code == 200
    out = c.post(f"/api/v1/robots/{r.id}/estop")
    assert out.json()["delivered"] is True
    assert out.json()["session_id"] == s["id"]
    assert _commands(f)[-1] == "estop"
    wait_until(lambda: lw.status(s["id"]) == "stopped", what="stopped")
    assert any(e["kind"] == "estop" and e["priority"] == "high" for e in lw.events(s["id"]))


@pytest.mark.parametrize(
    ("robot_state", "session_status", "event"),
    [
        ("holding", "paused", ("stop", "high")),
        ("estopped", "stopped", ("estop", "high")),
        ("fault", "aborted", ("fault", "high")),
        ("paused", "paused", None),
        ("idle", "completed", None),
    ],
)
def test_robot_state_maps_onto_the_session(
    lw: Any, robot_state: str, session_status: str, event: tuple[str, str] | None
) -> None:
    from link_helpers import wait_until

    f, s = lw.running()
    f.report(robot_state, ["tracking_error"])
    wait_until(lambda: lw.status(s["id"]) == session_status, what=session_status)
    evs = lw.events(s["id"])
    if event is not None:
        assert any((e["kind"], e["priority"]) == event and e["source"] == "robot" for e in evs)
    assert any(e["kind"] == "state_change" for e in evs)
    if robot_state == "holding":  # resuming needs an explicit arm first
        c = lw.clients.a_therapist
        f.robot.state = "holding"
        out = c.post(f"{URL}/{s['id']}/resume")
        assert out.status_code == 409 and "arm" in out.json()["detail"]
        assert c.post(f"{URL}/{s['id']}/arm").status_code == 200
        assert _commands(f)[-1] == "rearm"
        assert c.post(f"{URL}/{s['id']}/resume").status_code == 200
        assert _commands(f)[-1] == "start"
        assert lw.status(s["id"]) == "running"


def test_an_id_taken_on_the_test_thread_is_not_overtaken_by_the_fakes_own_sends(lw: Any) -> None:
    # the race that once lost an event here: the test takes an id, the fake's loop sends a
    # message with a higher id (an answer, a heartbeat) before the test's message goes out;
    # the server refuses ids that do not grow, so the fake re-stamps the overtaken one
    from link_helpers import wait_until

    from controller.protocol import Event, Heartbeat

    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    assert lw.clients.a_therapist.post(f"{URL}/{s['id']}/start").status_code == 200
    taken = f.next_id()
    f.send(Heartbeat(id=f.robot.next_id(), seq=99, t_sent=0.0))  # overtakes it
    f.send(Event(id=taken, session_id=s["id"], kind="note", priority="info", message="late", t=1.0))
    hit = wait_until(lambda: [e for e in lw.events(s["id"]) if e["message"] == "late"])
    assert hit[0]["source"] == "robot"


def test_robot_events_are_session_events(lw: Any) -> None:
    from link_helpers import wait_until

    from controller.protocol import Event

    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    assert lw.clients.a_therapist.post(f"{URL}/{s['id']}/start").status_code == 200
    f.send(
        Event(
            id=f.next_id(),
            session_id=s["id"],
            kind="limit_hit",
            priority="medium",
            message="elbow at the patient's limit",
            t=3.5,
            data={"joint": "elbow"},
        )
    )
    hit = wait_until(lambda: [e for e in lw.events(s["id"]) if e["kind"] == "limit_hit"])
    assert hit[0]["source"] == "robot" and hit[0]["t"] == 3.5
    # an event naming another robot's session is not stored there
    other = lw.robot()
    s2 = lw.session(other)
    f.send(
        Event(
            id=f.next_id(),
            session_id=s2["id"],
            kind="note",
            priority="info",
            message="not yours",
            t=0.0,
        )
    )
    f.send(
        Event(
            id=f.next_id(),
            session_id=s["id"],
            kind="note",
            priority="info",
            message="marker",
            t=4.0,
        )
    )
    wait_until(lambda: any(e["message"] == "marker" for e in lw.events(s["id"])))
    assert not [e for e in lw.events(s2["id"]) if e["message"] == "not yours"]
