"""Offline detection: a closed TCP connection (kill -9) and a silent peer (heartbeat timeout)
both mark the robot offline and abort its running session with an alarm, keeping the data;
the consoles' live view gets the alarm. Server heartbeats flow to the robot."""

from __future__ import annotations

import time
from typing import Any

import pytest

from backend.link.fake_robot import telemetry_batch
from controller.protocol import Ack

pytestmark = pytest.mark.timeout(90)


@pytest.mark.parametrize("how", ["kill", "silent"])
def test_dead_controller_aborts_the_session(lw: Any, how: str) -> None:
    from link_helpers import wait_until

    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    sid = s["id"]
    assert lw.clients.a_therapist.post(f"/api/v1/sessions/{sid}/start").status_code == 200
    b = telemetry_batch(f.next_id(), sid, 0, 500)
    f.send(b)
    f.expect(Ack, ref_id=b.id)
    if how == "kill":
        f.kill()
    else:
        f.go_silent()
    wait_until(lambda: lw.status(sid) == "aborted", what="session aborted")
    assert lw.robot_status(r) == "offline"
    assert not lw.online(r)
    alarms = [e for e in lw.events(sid) if e["kind"] == "alarm" and e["priority"] == "high"]
    assert alarms and "lost the link" in alarms[0]["message"]
    assert lw.samples(sid) == 500
    if how == "silent":
        assert f.wait_closed(5) == 4408


def test_server_sends_heartbeats(lw: Any) -> None:
    from link_helpers import wait_until

    r = lw.robot()
    f = lw.fake(r)
    wait_until(lambda: f.robot.heartbeats_received >= 5, what="5 server heartbeats")


def test_newer_link_replaces_the_old_one(lw: Any) -> None:
    from link_helpers import wait_until

    r = lw.robot()
    f = lw.fake(r)
    s = lw.session(r)
    assert lw.clients.a_therapist.post(f"/api/v1/sessions/{s['id']}/start").status_code == 200
    g = lw.fake(r)  # the controller reconnected while the old TCP link still looks alive
    assert f.wait_closed(5) == 4000
    assert lw.online(r)
    time.sleep(0.3)
    assert lw.status(s["id"]) == "running"  # a takeover is not a lost robot
    out = lw.clients.a_therapist.post(f"/api/v1/robots/{r.id}/estop")
    assert out.json()["delivered"] is True
    assert any(getattr(m, "type", "") == "estop" for _, m in g.received)
    wait_until(lambda: lw.status(s["id"]) == "stopped")
