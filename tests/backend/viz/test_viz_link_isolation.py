"""The 3D view must never starve the robot link: a simulated robot (the link's fake robot over
real WebSocket) runs a session and streams 500 Hz telemetry while three viewers watch it
through the console's proxy (one joining mid-session). The server's heartbeats keep reaching
the robot (no gap beyond half the server's offline timeout, 6 s here as in the e2e suite: the
stall this guards against was over 3 s, and the controller protective-stops on a lost link),
the robot stays online, and the viewers receive the robot's poses. A safety invariant with a
generous bound (the shared 2-core test machine alone shows gaps near 1 s under load), not a
timing measurement: ``pneumarm bench viz`` measures the loop's lag."""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from typing import Any

import pytest
from viz_helpers import wait_until

from backend.link.config import LinkSettings
from backend.link.fake_robot import SyncFakeRobot, telemetry_batch
from backend.viz.style import NODES
from backend.viz.wire import ViewerClient

pytestmark = pytest.mark.timeout(120)
SHOULDER = NODES["shoulder"]
OFFLINE_S = 6.0  # the server's offline timeout here (as in the e2e suite, for a shared machine)
BATCHES = 40  # 4 s of telemetry: 0.1 s controller batches of 50 samples (500 Hz)


@pytest.fixture
def viz_app(viz_app: Any) -> Any:
    """The conftest's app with this test's link settings, set before the server (which
    depends on this fixture) builds the app's link service from them on first use."""
    viz_app.state.link_settings = LinkSettings(
        heartbeat_interval_s=0.05,
        heartbeat_timeout_s=1.0,
        offline_timeout_s=OFFLINE_S,
        hello_timeout_s=5.0,
    )
    return viz_app


@pytest.fixture
def link_settings(viz_app: Any) -> LinkSettings:
    s: LinkSettings = viz_app.state.link_settings
    return s


class _Beats:
    """Receipt times of the server's heartbeats at the robot, sampled on the robot's loop."""

    def __init__(self, robot: SyncFakeRobot) -> None:
        self.robot = robot
        self.times: list[float] = []
        self._stop = threading.Event()
        self._fut: Any = None

    async def _watch(self) -> None:
        last = self.robot.robot.heartbeats_received
        while not self._stop.is_set():
            n = self.robot.robot.heartbeats_received
            if n != last:
                last = n
                self.times.append(time.monotonic())
            await asyncio.sleep(0.005)

    def start(self) -> None:
        self._fut = asyncio.run_coroutine_threadsafe(self._watch(), self.robot.loop)

    def stop(self) -> None:
        self._stop.set()
        with contextlib.suppress(Exception):
            self._fut.result(5)

    def gaps(self) -> list[float]:
        return [b - a for a, b in zip(self.times, self.times[1:], strict=False)]


def _session(vw: Any, robot_id: str) -> dict[str, Any]:
    from clinical_factories import make_exercise, make_patient, make_session

    c = vw.clients.a_therapist
    p, e = make_patient(c), make_exercise(c)
    return make_session(c, p["id"], e["id"], robot_id=robot_id)


def _robot(vw: Any) -> tuple[str, str]:
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot

    with vw.app.state.db.writer() as s:
        r, token = create_robot(s, vw.world.a.id, RobotCreate(serial="A-VIZ-LINK-1"))
        rid = str(r.id)
        s.commit()
    return rid, token


def _online(vw: Any, robot_id: str) -> bool:
    r = vw.clients.a_admin.get(f"/api/v1/robots/{robot_id}/link")
    return r.status_code == 200 and bool(r.json()["online"])


def test_viewers_do_not_starve_the_robot_link(vw: Any, link_settings: LinkSettings) -> None:
    # the app's link service is built once, on first use, from app.state.link_settings: set
    # after the server had started, the defaults (a 1 s offline timeout) were in force instead
    # of this test's 6 s, and a 1.04 s gap failed it once in CI
    from backend.link.hub import get_link

    assert get_link(vw.app).settings is link_settings
    rid, token = _robot(vw)
    fake = SyncFakeRobot(f"ws://127.0.0.1:{vw.server.port}/api/v1/robots/link", token, rid)
    beats = _Beats(fake)
    try:
        assert type(fake.connect()).__name__ == "Welcome"
        wait_until(lambda: _online(vw, rid), what="robot online")
        s = _session(vw, rid)
        start = vw.clients.a_therapist.post(f"/api/v1/sessions/{s['id']}/start")
        assert start.status_code == 200, start.text
        cookie = vw.cookie(vw.clients.a_therapist)
        poses: list[list[Any]] = [[], [], []]
        streaming = threading.Event()

        async def viewer(i: int, ready: asyncio.Event) -> None:
            if i == 2:  # the third viewer joins mid-session (its replay is the big frame)
                await asyncio.to_thread(streaming.wait, 30)
                await asyncio.sleep(1.0)
            async with ViewerClient(vw.ws_url(rid), cookie) as c:
                await c.replay(timeout=30)
                ready.set()
                while True:
                    f = await c.frame(timeout=30)
                    for m in f.messages:
                        if m["type"] == "SetOrientationMessage" and m["name"] == SHOULDER:
                            poses[i].append(m["wxyz"])

        def stream() -> None:
            streaming.set()
            t_next = time.monotonic()
            for k in range(BATCHES):
                delay = t_next - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                fake.send(telemetry_batch(fake.next_id(), s["id"], k * 50, 50))
                t_next += 0.1

        async def go() -> None:
            beats.start()  # before the first viewer starts the robot's view server
            await asyncio.sleep(0.3)
            ready = [asyncio.Event() for _ in range(3)]
            tasks = [asyncio.create_task(viewer(i, ready[i])) for i in range(3)]
            await asyncio.wait_for(asyncio.gather(ready[0].wait(), ready[1].wait()), 60)
            await asyncio.to_thread(stream)
            await asyncio.wait_for(ready[2].wait(), 30)
            await asyncio.sleep(0.5)
            beats.stop()
            for t in tasks:
                t.cancel()
            for t in tasks:
                with contextlib.suppress(BaseException):
                    await t

        asyncio.run(go())
        gaps = beats.gaps()
        # heartbeats every 50 ms for >= 4 s: they flowed all along, none went missing long
        assert len(beats.times) >= 20, len(beats.times)
        assert max(gaps) < OFFLINE_S / 2, (max(gaps), sorted(gaps)[-5:])
        assert _online(vw, rid)
        assert fake.close_code is None  # the server never dropped the link
        # the two early viewers saw the session move the arm, the late joiner too
        assert len(poses[0]) >= BATCHES and len(poses[1]) >= BATCHES, [len(p) for p in poses]
        assert poses[2], "the late joiner got no pose"
        # the view ran on its own loop, not on the one serving the robot's link
        rv = vw.hub.get(rid)
        assert rv is not None and rv.feed.poses_applied >= BATCHES
        assert vw.hub.loop is not vw.server.loop
        print(f"heartbeat gaps: max {max(gaps):.3f} s over {len(gaps)}")
    finally:
        beats.stop()
        fake.stop()
