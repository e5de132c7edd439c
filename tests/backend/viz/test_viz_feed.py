"""The live feed with a fake clock: bursts paced out at the samples' spacing (30 Hz from 0.1 s
bursts, 50 Hz from the link's default), the newest due sample per frame (coalesced, never a
backlog) and superseded samples kept for the trail, frames capped at pose_hz, the trail window,
the tracking error, badge states from telemetry, state reports and the link, sessions."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import viser

from backend.viz.config import VizSettings
from backend.viz.feed import TRAIL_POINTS, LiveFeed, Playout, Sample, samples_of
from backend.viz.scene import ArmScene
from backend.viz.style import NODES
from backend.viz.wire import live_telemetry
from controller.model.params import default_robot


def _s(t: float, arrived: float = 0.0) -> Sample:
    return Sample(t=t, q=(t, 0.5), q_ref=(t, 0.5), state="running", arrived=arrived)


def test_playout_paces_a_burst_from_its_arrival() -> None:
    p = Playout()
    assert p.push(10.0, [_s(1.0), _s(1.0 + 1 / 30), _s(1.0 + 2 / 30)]) == []
    assert p.next_due() == pytest.approx(10.0)
    first = p.pop(10.0)
    assert first is not None and first.t == 1.0
    assert p.pop(10.0 + 1 / 30 - 1e-6) is None
    assert p.pop(10.0 + 1 / 30) is not None
    assert p.pop(10.2) is not None and len(p) == 0


def test_playout_coalesces_late_samples() -> None:
    p = Playout()
    p.push(0.0, [_s(0.0), _s(0.01), _s(0.02)])
    late = 0.5  # a tick half a second late: all three are due; only the newest is shown
    latest, older = p.pop_latest(late)
    assert latest is not None and latest.t == 0.02
    assert [s.t for s in older] == [0.0, 0.01] and len(p) == 0  # no backlog left
    assert p.pop_latest(late + 1.0) == (None, [])


def test_playout_early_burst_merges_without_lag() -> None:
    p = Playout(min_gap=1 / 60)
    p.push(0.0, [_s(0.0), _s(1 / 30), _s(2 / 30)])
    p.pop(0.0)
    p.pop(0.04)
    # the next burst comes 40 ms early (jitter): the leftover goes first and all three are
    # spread over the new burst's span, the newest due when it would have been alone
    assert p.push(0.06, [_s(0.1), _s(0.1 + 1 / 30)]) == []
    dues = [d for d, _ in p._queue]
    assert [s.t for _, s in p._queue] == pytest.approx([2 / 30, 0.1, 0.1 + 1 / 30])
    assert dues == pytest.approx([0.06, 0.06 + 1 / 60, 0.06 + 1 / 30])


def test_playout_supersedes_only_what_would_exceed_60hz() -> None:
    p = Playout(min_gap=1 / 60)
    p.push(0.0, [_s(0.0), _s(0.1), _s(0.2)])  # three samples, 0.1 s apart
    p.pop(0.0)
    # a burst spanning 1/30 s has room for 3 samples at 60 Hz: the oldest leftover goes
    left = p.push(0.01, [_s(0.3), _s(0.3 + 1 / 30)])
    assert [s.t for s in left] == [0.1]
    assert [s.t for _, s in p._queue] == pytest.approx([0.2, 0.3, 0.3 + 1 / 30])
    assert p._queue[-1][0] == pytest.approx(0.01 + 1 / 30)


def test_playout_drops_old_and_restarts_on_a_new_clock() -> None:
    p = Playout()
    p.push(0.0, [_s(5.0), _s(5.1)])
    p.pop(1.0)
    p.pop(1.0)
    p.push(1.0, [_s(5.0), _s(5.1)])  # a replayed burst
    assert len(p) == 0
    p.push(2.0, [_s(0.0)])  # clock went back by > 1 s: a new session
    assert len(p) == 1


def test_playout_squeezes_a_long_burst() -> None:
    p = Playout(max_span=0.3)
    p.push(0.0, [_s(0.0), _s(3.0)])  # a 3 s backlog
    p.pop(0.0)
    assert p.next_due() == pytest.approx(0.3)


def test_samples_of_the_link_message() -> None:
    msg = live_telemetry("r", "s", [1, 2], [0.1, 0.2], [(0.1, 0.2), (0.3, 0.4)])
    msg["channels"]["q_elbow"][1] = None
    out = samples_of(msg, arrived=7.0)
    assert out[0].q == (0.1, 0.2) and out[0].state == "running" and out[0].arrived == 7.0
    assert out[1].q is None and out[1].q_ref == (0.3, 0.4)


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.fixture
def rig(server: viser.ViserServer, monkeypatch: pytest.MonkeyPatch) -> tuple[Any, ...]:
    server.scene.reset()
    scene = ArmScene(server, default_robot())
    scene.build()
    clock = Clock()
    poses: list[tuple[float, float]] = []
    original = scene.set_pose

    def record(q1: float, q2: float) -> None:
        poses.append((clock.t, q1))
        original(q1, q2)

    monkeypatch.setattr(scene, "set_pose", record)
    sessions: list[str | None] = []
    feed = LiveFeed(scene, VizSettings(trail_s=1.0), on_session=sessions.append, clock=clock)
    return feed, scene, clock, poses, sessions


def _run(feed: LiveFeed, clock: Clock, until: float, msgs: dict[float, dict[str, Any]]) -> None:
    """Drive the feed like LiveFeed.run: deliver messages at their times, tick when due."""
    pending = sorted(msgs.items())
    while clock.t < until:
        wake = feed.next_wake()
        nxt = pending[0][0] if pending else math.inf
        step = min(wake if wake is not None else math.inf, nxt, until)
        clock.t = max(clock.t, step)
        while pending and pending[0][0] <= clock.t:
            feed.handle(pending.pop(0)[1], clock.t)
        feed.tick(clock.t)
        if step == until:
            break


def _bursts(start: float, n: int, per: int = 3, rate: float = 30.0) -> dict[float, Any]:
    out = {}
    for b in range(n):
        ks = [b * per + i for i in range(per)]
        q = [(-1.0 + 0.001 * k, 0.5) for k in ks]
        ref = [(-1.0 + 0.001 * k + 0.01, 0.5) for k in ks]
        out[start + b * per / rate] = live_telemetry("r", "S1", ks, [k / rate for k in ks], q, ref)
    return out


def test_feed_shows_every_sample_at_30hz(rig: tuple[Any, ...]) -> None:
    feed, scene, clock, poses, sessions = rig
    _run(feed, clock, 102.0, _bursts(100.0, 20))  # 2 s of 0.1 s bursts
    assert len(poses) == 60  # 30 Hz, not 10 Hz
    gaps = np.diff([t for t, _ in poses])
    assert gaps.max() == pytest.approx(1 / 30, abs=1e-9)
    assert sessions == ["S1"]
    assert scene.state == "running"
    assert scene.nodes[NODES["target"]].visible is True
    err = scene.nodes[NODES["error"]]
    assert err.visible and "tracking error" in err.text
    # reference 0.01 rad ahead on the shoulder: 0.6 deg
    assert "shoulder 0.6°" in err.text
    trail = np.asarray(scene.nodes[NODES["trail"]].points)
    assert 25 <= trail.shape[0] + 1 <= 32  # the last 1 s (trail_s) at 30 Hz


def test_feed_shows_every_sample_at_50hz(rig: tuple[Any, ...]) -> None:
    feed, _, clock, poses, _ = rig
    # the link's default: 50 samples/s in 0.1 s bursts of 5; pose_hz 50 shows each of them
    _run(feed, clock, 102.0, _bursts(100.0, 20, per=5, rate=50.0))
    assert len(poses) == 100 and feed.superseded == 0
    assert np.diff([t for t, _ in poses]).max() == pytest.approx(1 / 50, abs=1e-9)


def test_a_late_tick_coalesces_to_the_newest_sample(rig: tuple[Any, ...]) -> None:
    feed, _, clock, poses, _ = rig
    feed.handle(_bursts(100.0, 1, per=5, rate=50.0)[100.0], clock.t)
    feed.tick(clock.t)
    clock.t += 0.07  # the loop was busy for 70 ms: three more samples are due
    feed.tick(clock.t)
    assert [q for _, q in poses] == pytest.approx([-1.0, -1.0 + 0.003])  # newest, no backlog
    assert feed.superseded == 2 and len(feed.trail) == 4  # the skipped ones made the trail
    assert feed.next_wake() == pytest.approx(clock.t + 0.5 / 50)  # the last one follows soon


def test_feed_coalesces_above_pose_hz(rig: tuple[Any, ...]) -> None:
    feed, _, clock, poses, _ = rig
    # 200 Hz samples in 0.1 s bursts: at most 50 poses per second (pose_hz); each frame shows
    # the newest due sample; the last burst plays out to its end
    _run(feed, clock, 101.5, _bursts(100.0, 10, per=20, rate=200.0))
    during = [t for t, _ in poses if t < 101.0]
    assert 45 <= len(during) <= 51
    assert min(np.diff([t for t, _ in poses])) >= 0.5 / 50 - 1e-9
    assert poses[-1][1] == pytest.approx(-1.0 + 0.001 * 199)  # the newest sample shown last
    assert len(feed.trail) >= 150  # superseded samples still made the 1 s trail
    trail = np.asarray(feed.scene.nodes[NODES["trail"]].points)
    assert trail.shape[0] + 1 == TRAIL_POINTS  # drawn decimated


def test_state_reports_move_an_idle_arm_and_set_the_badge(rig: tuple[Any, ...]) -> None:
    feed, scene, clock, poses, sessions = rig
    feed.handle({"type": "state", "state": "idle", "q": [-1.5, 0.2], "alarms": []}, clock.t)
    assert poses[-1][1] == -1.5 and scene.state == "idle"
    feed.handle({"type": "state", "state": "holding", "alarms": ["ee_speed"]}, clock.t)
    assert scene.state == "holding"
    assert "ee_speed" in scene.nodes[NODES["status_label"]].text
    feed.handle({"type": "link", "online": False}, clock.t)
    assert scene.state == "offline"
    feed.handle({"type": "state", "state": "estopped", "session_id": "S2"}, clock.t)
    assert scene.state == "estopped" and sessions == ["S2"]
    # during telemetry, state reports do not move the arm (the paced samples do)
    _run(feed, clock, clock.t + 0.5, _bursts(clock.t, 3))
    n = len(poses)
    feed.handle({"type": "state", "state": "running", "q": [0.0, 0.0]}, clock.t)
    assert len(poses) == n


def test_events_and_session_end(rig: tuple[Any, ...]) -> None:
    feed, scene, clock, _, _ = rig
    _run(feed, clock, 100.5, _bursts(100.0, 3))
    feed.handle({"type": "event", "kind": "fault", "priority": "high", "message": "sensor lost"},
                clock.t)  # fmt: skip
    assert "sensor lost" in scene.nodes[NODES["status_label"]].text
    feed.handle({"type": "session", "session_id": "S1", "status": "aborted"}, clock.t)
    assert scene.nodes[NODES["target"]].visible is False
