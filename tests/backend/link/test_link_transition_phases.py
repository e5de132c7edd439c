"""Session transitions that wait for the robot hold no write transaction meanwhile on SQLite
(backend.link.dispatch.transition_phased): other writes of the server go on while a slow
robot answers; transitions of one session still run one after the other; a refusal writes
nothing; a robot that reports the change first makes the record a note."""

from __future__ import annotations

import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest

from backend.link.fake_robot import telemetry_batch
from backend.models.clinical import TherapySession

pytestmark = pytest.mark.timeout(90)
URL = "/api/v1/sessions"


def _sqlite_only(lw: Any) -> None:
    if not lw.app.state.db.is_sqlite:
        pytest.skip("PostgreSQL keeps the one-transaction path (row lock, no process-wide turn)")


def test_other_writes_go_on_while_the_robot_answers_a_start(lw: Any) -> None:
    _sqlite_only(lw)
    r = lw.robot()
    lw.fake(r, answer_delay=0.5)  # each of job, arm, start answered 0.5 s late
    s = lw.session(r)
    c = lw.clients.a_therapist
    database = lw.app.state.db

    def start() -> int:
        return int(c.post(f"{URL}/{s['id']}/start").status_code)

    def other_write() -> str:
        with database.write_turn(), database.reader() as db:  # e.g. a read's audit entry
            return str(db.get(TherapySession, uuid.UUID(s["id"])).status)  # when the turn came

    with ThreadPoolExecutor(2) as pool:
        started = pool.submit(start)
        # once the robot is being asked (the job is out), write from elsewhere
        for _ in range(200):
            if any(type(m).__name__ == "Job" for _, m in lw.fakes[-1].received):
                break
            threading.Event().wait(0.01)
        seen = pool.submit(other_write).result(timeout=30)
        assert started.result(timeout=60) == 200
    # the other write got the turn while the robot was still being asked; before, the start
    # held the turn until it had committed "running"
    assert seen == "planned"
    assert lw.status(s["id"]) == "running"


def test_a_stop_pressed_during_a_start_waits_for_it(lw: Any) -> None:
    r = lw.robot()
    lw.fake(r, answer_delay=0.3)
    s = lw.session(r)
    c = lw.clients.a_therapist
    with ThreadPoolExecutor(2) as pool:
        start = pool.submit(lambda: c.post(f"{URL}/{s['id']}/start"))
        for _ in range(200):
            if any(type(m).__name__ == "Job" for _, m in lw.fakes[-1].received):
                break
            threading.Event().wait(0.01)
        stop = pool.submit(lambda: c.post(f"{URL}/{s['id']}/stop"))
        assert start.result(timeout=60).status_code == 200
        out = stop.result(timeout=60)
    assert out.status_code == 200, out.text  # not "cannot stop a planned session"
    assert lw.status(s["id"]) == "stopped"


def test_a_refused_start_writes_nothing(lw: Any) -> None:
    r = lw.robot()
    lw.fake(r, refuse=["start"])
    s = lw.session(r)
    before = len(lw.events(s["id"]))
    out = lw.clients.a_therapist.post(f"{URL}/{s['id']}/start")
    assert out.status_code == 409 and out.json()["type"].endswith("robot-rejected")
    assert lw.status(s["id"]) == "planned"
    assert len(lw.events(s["id"])) == before


def test_a_pause_the_robot_reported_first_is_recorded_as_a_note(lw: Any) -> None:
    _, s = lw.running()  # the fake reports "paused" right after its ack
    c = lw.clients.a_therapist
    out = c.post(f"{URL}/{s['id']}/pause")
    assert out.status_code == 200, out.text
    assert out.json()["status"] == "paused"
    changes = [e for e in lw.events(s["id"]) if e["kind"] == "state_change"]
    assert [e["message"].split(":")[0] for e in changes].count("running -> paused") == 1


def test_session_end_summaries_are_computed_off_the_write_turn(
    lw: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The telemetry summary a session's end stores is computed before the write transaction,
    for an end the robot reports (the link's mapping) and for one the console asks for, and
    it counts the robot's last samples."""
    _sqlite_only(lw)
    from link_helpers import wait_until

    import backend.telemetry.service as telemetry

    turn = lw.app.state.db._turn
    free_when_read: list[bool] = []
    real = telemetry.summarise_session

    def watched(*args: Any) -> Any:
        # the turn free within 0.2 s: not held by this end's own write (which would hold it
        # until after this call returns), though another writer (an audit entry's group commit,
        # a telemetry batch) may have it for a moment on a loaded machine
        deadline = time.monotonic() + 0.2
        while turn._free != 1 and time.monotonic() < deadline:
            time.sleep(0.005)
        free_when_read.append(turn._free == 1)
        return real(*args)

    monkeypatch.setattr(telemetry, "summarise_session", watched)
    r = lw.robot()
    f = lw.fake(r)
    c = lw.clients.a_therapist
    done = lw.session(r)  # ended by the robot, right after its last batch
    assert c.post(f"{URL}/{done['id']}/start").status_code == 200
    f.send(telemetry_batch(f.next_id(), done["id"], 0, 100))
    f.robot.session_id = None
    f.report("idle")
    wait_until(lambda: lw.status(done["id"]) == "completed", what="completed")
    summary = lw.clients.a_therapist.get(f"{URL}/{done['id']}").json()["summary"]
    assert summary["samples"] == 100 and not summary.get("stale")
    stopped = lw.session(r)  # ended from the console
    assert c.post(f"{URL}/{stopped['id']}/start").status_code == 200
    f.send(telemetry_batch(f.next_id(), stopped["id"], 0, 100))
    wait_until(lambda: lw.samples(stopped["id"]) == 100, what="stored")
    out = c.post(f"{URL}/{stopped['id']}/stop")
    assert out.status_code == 200 and out.json()["summary"]["samples"] == 100
    assert len(free_when_read) >= 2 and all(free_when_read), free_when_read


def test_an_estop_is_sent_at_once_during_a_slow_start(lw: Any) -> None:
    """A session's e-stop does not wait for a transition in flight: it reaches the robot
    while the robot is still being asked to start."""
    r = lw.robot()
    f = lw.fake(r, answer_delay=0.5)  # job, arm, start: 1.5 s of answers
    s = lw.session(r)
    c = lw.clients.a_therapist
    with ThreadPoolExecutor(2) as pool:
        start = pool.submit(lambda: c.post(f"{URL}/{s['id']}/start"))
        for _ in range(200):
            if any(type(m).__name__ == "Job" for _, m in f.received):
                break
            threading.Event().wait(0.01)
        estop = pool.submit(lambda: c.post(f"{URL}/{s['id']}/estop"))
        assert estop.result(timeout=60).status_code == 200
        start.result(timeout=60)
    kinds = [
        "job" if type(m).__name__ == "Job" else str(getattr(m, "type", "")) for _, m in f.received
    ]
    # sent while the start was between its job and its arm (before: after the whole start)
    assert "estop" in kinds
    assert "arm" not in kinds or kinds.index("estop") < kinds.index("arm"), kinds
    assert any(e["kind"] == "estop" for e in lw.events(s["id"]))
