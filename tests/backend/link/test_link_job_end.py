"""A real controller drops its job when the job ends: its ``idle`` report names no session.
The session it was running still completes (and one it was paused in is stopped)."""

from __future__ import annotations

from typing import Any

import pytest

URL = "/api/v1/sessions"


@pytest.mark.parametrize(("before", "status"), [("running", "completed"), ("paused", "stopped")])
def test_idle_without_a_session_ends_the_session_the_robot_was_running(
    lw: Any, before: str, status: str
) -> None:
    from link_helpers import wait_until

    f, s = lw.running()
    if before == "paused":
        f.report("paused")
        wait_until(lambda: lw.status(s["id"]) == "paused", what="paused")
    f.robot.session_id = None  # the job is dropped: like controller.link.report.state_msg
    f.report("idle")
    wait_until(lambda: lw.status(s["id"]) == status, what=status)
    assert any(e["kind"] == "state_change" for e in lw.events(s["id"]))
