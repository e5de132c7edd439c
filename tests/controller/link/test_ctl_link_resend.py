"""Events written into a link that died without a close are sent again on the next link."""

from __future__ import annotations

from pathlib import Path

from ctl_link_helpers import Robot

from controller.link.agent import RESEND_WINDOW_S


def _ev(robot: Robot, message: str) -> None:
    robot.agent.report.event("alarm", "high", message, "sess-1", {"rule": "heartbeat"})


def test_recently_sent_events_go_back_to_the_outbox_in_order(tmp_path: Path) -> None:
    robot = Robot("ws://127.0.0.1:9/never", tmp_path / "spool.db")
    a = robot.agent
    for m in ("old", "stop-1", "stop-2"):
        _ev(robot, m)
    sent = [a.report.outbox.popleft() for _ in range(3)]
    now = 1000.0
    a._sent_recent.extend([(now - RESEND_WINDOW_S - 1.0, sent[0]), (now - 0.3, sent[1]),
                           (now - 0.1, sent[2])])
    _ev(robot, "queued while down")
    a._requeue_recent(now)
    msgs = [b(i).message for i, b in enumerate(a.report.outbox)]  # type: ignore[attr-defined]
    assert msgs == ["stop-1", "stop-2", "queued while down"]  # "old" had its chance
    assert not a._sent_recent
    a._requeue_recent(now)  # nothing twice
    assert len(a.report.outbox) == 3
