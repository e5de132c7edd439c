"""A robot event re-sent after a link loss is stored once."""

from __future__ import annotations

from typing import Any

URL = "/api/v1/sessions"


def test_identical_robot_event_is_stored_once(lw: Any) -> None:
    from link_helpers import wait_until

    from controller.protocol import Event

    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    assert lw.clients.a_therapist.post(f"{URL}/{s['id']}/start").status_code == 200

    def ev(message: str, t: float) -> Event:
        return Event(id=f.next_id(), session_id=s["id"], kind="alarm", priority="high",
                     message=message, t=t, data={"rule": "heartbeat"})

    f.send(ev("no heartbeat for 201 ms", 3.5))
    f.send(ev("no heartbeat for 201 ms", 3.5))  # the resend: same time and text
    f.send(ev("no heartbeat for 201 ms", 9.0))  # a second stop later: a new event
    f.send(ev("marker", 9.5))
    wait_until(lambda: any(e["message"] == "marker" for e in lw.events(s["id"])))
    hb = [e for e in lw.events(s["id"]) if e["message"] == "no heartbeat for 201 ms"]
    assert sorted(e["t"] for e in hb) == [3.5, 9.0]
