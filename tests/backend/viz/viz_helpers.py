"""Helpers for the 3D-view tests: a uvicorn server thread and a :class:`VizWorld` that makes
robots and sessions, publishes live telemetry on the app's bus and opens viewers."""

from __future__ import annotations

import asyncio
import math
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any

import uvicorn
from fastapi import FastAPI

from backend.core.security import SESSION_COOKIE
from backend.viz.wire import live_telemetry

SHORT_WAIT = 10.0  # s: generous bound for "eventually" on a loaded 2-core machine


class ServerThread:
    """``app`` served by uvicorn on 127.0.0.1, an OS-assigned port, in a daemon thread."""

    def __init__(self, app: FastAPI) -> None:
        self.app = app
        config = uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning", lifespan="on")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.port = 0
        self.loop: asyncio.AbstractEventLoop | None = None

    def _run(self) -> None:
        async def main() -> None:
            self.loop = asyncio.get_running_loop()
            await self.server.serve()

        asyncio.run(main())

    def start(self) -> None:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.02)
        self.port = self.server.servers[0].sockets[0].getsockname()[1]

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(15)


def wait_until(pred: Callable[[], Any], timeout: float = SHORT_WAIT, what: str = "") -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what or pred}")
        time.sleep(0.02)


def pose_q(k: int) -> tuple[float, float]:
    """The synthetic pose of sample ``k``: unique angles on a 1 mrad grid (decodable)."""
    return (-1.2 + 0.001 * (k % 1500), 0.3 + 0.0005 * (k % 1500))


def sample_of_angle(a: float) -> int:
    """Inverse of :func:`pose_q` for the shoulder angle (mod 1500)."""
    return round((a + 1.2) / 0.001) % 1500


class VizWorld:
    """Robots, viewers and a live-telemetry publisher for one test."""

    def __init__(self, app: FastAPI, server: ServerThread, clients: Any, world: Any) -> None:
        self.app, self.server, self.clients, self.world = app, server, clients, world
        self._n = 0

    def robot(self, clinic: str = "a") -> str:
        from backend.robots.schemas import RobotCreate
        from backend.robots.service import create_robot

        self._n += 1
        cw = getattr(self.world, clinic)
        with self.app.state.db.writer() as s:
            r, _ = create_robot(s, cw.id, RobotCreate(serial=f"{clinic.upper()}-VIZ-{self._n}"))
            rid = str(r.id)
            s.commit()
        return rid

    def ws_url(self, robot_id: str) -> str:
        return f"ws://127.0.0.1:{self.server.port}/api/v1/robots/{robot_id}/viewer"

    def page_url(self, robot_id: str) -> str:
        return f"http://127.0.0.1:{self.server.port}/api/v1/robots/{robot_id}/viewer/"

    @staticmethod
    def cookie(client: Any) -> str:
        return f"{SESSION_COOKIE}={client.cookies[SESSION_COOKIE]}"

    @property
    def hub(self) -> Any:
        from backend.viz.server import get_viz

        return get_viz(self.app)

    def publish(self, robot_id: str, msg: dict[str, Any]) -> None:
        """Publish on the app's live bus from the server's loop (as the link does)."""
        from backend.link.hub import get_link

        bus = get_link(self.app).bus
        assert self.server.loop is not None
        asyncio.run_coroutine_threadsafe(bus.publish(robot_id, msg), self.server.loop).result(5)

    def stream(
        self,
        robot_id: str,
        session_id: str,
        bursts: int,
        *,
        per_burst: int = 3,
        rate: float = 30.0,
        start: int = 0,
    ) -> list[float]:
        """Publish ``bursts`` telemetry messages of ``per_burst`` samples at ``rate`` Hz, one
        burst every ``per_burst / rate`` s (the link's pattern: 30 Hz in 0.1 s batches).
        Returns the publish time (monotonic) of each burst."""
        period = per_burst / rate
        times = []
        t_next = time.monotonic()
        for b in range(bursts):
            ks = [start + b * per_burst + i for i in range(per_burst)]
            msg = live_telemetry(
                robot_id, session_id, ks, [k / rate for k in ks], [pose_q(k) for k in ks]
            )
            delay = t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            times.append(time.monotonic())
            self.publish(robot_id, msg)
            t_next += period
        return times


def new_session_id() -> str:
    return str(uuid.uuid4())


def angle_close(a: float, b: float, tol: float = 1e-4) -> bool:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi) < tol
