"""Helpers for the robot-link tests: a uvicorn server thread, short link settings, and a
:class:`LinkWorld` that makes robots, sessions and connected fake robots."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import uvicorn
from fastapi import FastAPI

from backend.link.config import LinkSettings
from backend.link.fake_robot import SyncFakeRobot

SHORT_WAIT = 8.0  # s: generous upper bound for "eventually" on a loaded 2-core machine


def fast_link_settings(**over: Any) -> LinkSettings:
    values: dict[str, Any] = {
        "heartbeat_interval_s": 0.1,
        "heartbeat_timeout_s": 1.0,
        "offline_timeout_s": 1.5,
        "hello_timeout_s": 2.0,
        "command_timeout_s": 2.0,
        "max_errors": 20,
        "error_window_s": 30.0,
    }
    values.update(over)
    return LinkSettings(**values)


class ServerThread:
    """``app`` served by uvicorn on 127.0.0.1, a random free port, in a daemon thread."""

    def __init__(self, app: FastAPI) -> None:
        self.app = app
        config = uvicorn.Config(
            app,
            host="127.0.0.1",
            port=0,
            log_level="warning",
            lifespan="on",
            ws_max_size=16 * 1024 * 1024,
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.port = 0

    def _run(self) -> None:
        asyncio.run(self.server.serve())

    def start(self) -> None:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.02)
        self.port = self.server.servers[0].sockets[0].getsockname()[1]

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/api/v1/robots/link"

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(10)


def wait_until(pred: Callable[[], Any], timeout: float = SHORT_WAIT, what: str = "") -> Any:
    """Poll ``pred`` until it returns something truthy (no wall-clock assertion beyond the
    bound)."""
    deadline = time.monotonic() + timeout
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what or pred}")
        time.sleep(0.02)


@dataclass
class RobotInfo:
    id: str
    serial: str
    token: str
    clinic_id: Any


class LinkWorld:
    """Robots, sessions and fake robots for one test."""

    def __init__(self, app: FastAPI, server: ServerThread, clients: Any, world: Any) -> None:
        self.app, self.server, self.clients, self.world = app, server, clients, world
        self.fakes: list[SyncFakeRobot] = []
        self._n = 0

    def robot(self, clinic: str = "a", config_version: str = "pneumarm-2022") -> RobotInfo:
        from backend.robots.schemas import RobotCreate
        from backend.robots.service import create_robot

        self._n += 1
        cw = getattr(self.world, clinic)
        serial = f"{clinic.upper()}-LINK-{self._n}"
        with self.app.state.db.writer() as s:
            r, token = create_robot(
                s, cw.id, RobotCreate(serial=serial, config_version=config_version)
            )
            rid = str(r.id)
            s.commit()
        return RobotInfo(rid, serial, token, cw.id)

    def session(self, robot: RobotInfo | None, client: Any = None) -> dict[str, Any]:
        from clinical_factories import make_exercise, make_patient, make_session

        c = client or self.clients.a_therapist
        p, e = make_patient(c), make_exercise(c)
        over = {"robot_id": robot.id} if robot else {}
        return make_session(c, p["id"], e["id"], **over)

    def running(self, **fake_kw: Any) -> tuple[SyncFakeRobot, dict[str, Any]]:
        """A new robot with a connected fake, and a session of it started by the therapist."""
        r = self.robot()
        f = self.fake(r, **fake_kw)
        s = self.session(r)
        out = self.clients.a_therapist.post(f"/api/v1/sessions/{s['id']}/start")
        assert out.status_code == 200, out.text
        assert f.robot.state == "running"
        return f, s

    def fake(self, robot: RobotInfo, connect: bool = True, **kw: Any) -> SyncFakeRobot:
        kw.setdefault("robot_id", robot.id)
        f = SyncFakeRobot(
            self.server.ws_url, kw.pop("token", robot.token), kw.pop("robot_id"), **kw
        )
        self.fakes.append(f)
        if connect:
            out = f.connect()
            assert type(out).__name__ == "Welcome", out
            wait_until(lambda: self.online(robot), what="robot online")
        return f

    def online(self, robot: RobotInfo) -> bool:
        r = self.clients.a_admin.get(f"/api/v1/robots/{robot.id}/link")
        return r.status_code == 200 and bool(r.json()["online"])

    def robot_status(self, robot: RobotInfo) -> str:
        c = self.clients.a_admin if robot.clinic_id == self.world.a.id else self.clients.b_admin
        return str(c.get(f"/api/v1/robots/{robot.id}").json()["status"])

    def status(self, session_id: str) -> str:
        return str(self.clients.a_admin.get(f"/api/v1/sessions/{session_id}").json()["status"])

    def events(self, session_id: str) -> list[dict[str, Any]]:
        r = self.clients.a_admin.get(f"/api/v1/sessions/{session_id}/events", params={"limit": 200})
        return list(r.json()["items"])

    def samples(self, session_id: str) -> int:
        r = self.clients.a_admin.get(f"/api/v1/sessions/{session_id}/telemetry/stats")
        return int(r.json()["samples"])

    def close(self) -> None:
        for f in self.fakes:
            f.stop()
