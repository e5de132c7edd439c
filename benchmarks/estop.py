"""E-stop: click-to-robot latency on loopback, from the console's POST to the e-stop command
arriving at the robot's end of the link.

Setup: the console server runs as its own process (``pneumarm serve``, SQLite, the embedded
in-process bus); a fake controller (``backend.link.fake_robot.FakeRobot``) holds the robot's
link; a logged-in therapist's HTTP client (httpx, keep-alive) runs in the same benchmark process
as the fake controller so both timestamps come from one clock (``time.perf_counter_ns``).

Each sample: t0 just before ``POST /api/v1/robots/{id}/estop`` is written; t1 when the fake
controller's reader has decoded the ``Command(type="estop")`` frame. Included: HTTP parsing,
cookie authentication + CSRF check (a database read), the robot lookup, the bus, the
WebSocket frame over loopback and its decode at the robot. Not included: the controller's own
reaction from receipt to valves closed (measured by the controller's benchmark), and the
browser. The API answers only after the robot's Ack (``answer_p50_ms`` is that full round
trip). Estops follow each other without pause (the robot accepts estop in every state).

Metrics: ``p50_ms``, ``p99_ms`` (goal p99 <= 50 ms), ``max_ms``, ``answer_p50_ms``,
``answer_p99_ms``, ``n``. No peer: no open rehabilitation-robot console with a comparable
e-stop path exists to run beside it.
"""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

NAME = "estop"
PASSWORD = "bench-password-123"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _prepare(data_dir: Path) -> tuple[str, str, str]:
    """Migrated SQLite DB with a clinic, a therapist and a robot: (email, robot id, token)."""
    from backend.core.db import Database
    from backend.core.migrate import upgrade
    from backend.core.security import make_password_hasher
    from backend.core.settings import Settings
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot
    from backend.users.schemas import UserCreate
    from backend.users.service import create_user, get_or_create_clinic

    url = f"sqlite:///{data_dir / 'pneumarm.db'}"
    upgrade(url)
    database = Database(url)
    settings = Settings(mode="dev", data_dir=data_dir, argon2_time_cost=1, argon2_memory_kib=64)
    with database.writer() as db:
        clinic = get_or_create_clinic(db, "Bench Clinic")
        email = "therapist@bench.example"
        create_user(
            db,
            make_password_hasher(settings),
            clinic.id,
            UserCreate(email=email, full_name="Bench", role="therapist", password=PASSWORD),
        )
        robot, token = create_robot(db, clinic.id, RobotCreate(serial="BENCH-ESTOP"))
        rid = str(robot.id)
        db.commit()
    database.dispose()
    return email, rid, token


async def _measure(base: str, email: str, rid: str, token: str, n: int) -> dict[str, Any]:
    import httpx

    from backend.link.fake_robot import FakeRobot
    from controller.protocol import Command

    robot = FakeRobot(base.replace("http", "ws") + "/api/v1/robots/link", token, rid)
    welcome = await robot.connect()
    assert type(welcome).__name__ == "Welcome", welcome
    async with httpx.AsyncClient(base_url=base, timeout=10) as client:
        r = await client.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD})
        r.raise_for_status()
        client.headers["X-CSRF-Token"] = client.cookies["pneumarm_csrf"]
        lat, answer = [], []
        for i in range(n + 10):  # 10 warm-up clicks
            seen = len(robot.received)
            t0 = time.perf_counter_ns()
            resp = await client.post(f"/api/v1/robots/{rid}/estop")
            t2 = time.perf_counter_ns()
            assert resp.status_code == 200 and resp.json()["delivered"], resp.text
            got = [
                t for t, m in robot.received[seen:] if isinstance(m, Command) and m.type == "estop"
            ]
            assert got, "the robot did not receive the e-stop"
            if i >= 10:
                lat.append((got[0] - t0) / 1e6)
                answer.append((t2 - t0) / 1e6)
    await robot.close()
    a, b = np.asarray(lat), np.asarray(answer)
    return {
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
        "answer_p50_ms": float(np.percentile(b, 50)),
        "answer_p99_ms": float(np.percentile(b, 99)),
        "n": len(lat),
    }


def run(quick: bool = False) -> dict[str, Any]:
    n = 30 if quick else 300
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        email, rid, token = _prepare(data)
        port = _free_port()
        env = {
            **os.environ,
            "PNEUMARM_DATA_DIR": str(data),
            "PNEUMARM_MODE": "dev",
            "PNEUMARM_ARGON2_TIME_COST": "1",
            "PNEUMARM_ARGON2_MEMORY_KIB": "64",
            "PNEUMARM_LOG_LEVEL": "WARNING",
        }
        env.pop("PNEUMARM_DATABASE_URL", None)
        env.pop("PNEUMARM_REDIS_URL", None)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "pneumarm.cli",
                "serve",
                "--port",
                str(port),
                "--log-level",
                "warning",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        base = f"http://127.0.0.1:{port}"
        try:
            _wait_ready(base, proc)
            metrics = asyncio.run(_measure(base, email, rid, token, n))
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    notes = [
        f"{metrics['n']} e-stops in a row (after 10 warm-up ones): POST /api/v1/robots/{{id}}"
        "/estop by a logged-in therapist -> server process (SQLite, in-process bus) -> robot"
        " WebSocket -> fake controller's decoded Command; loopback, one clock",
        "server path (backend.link.dispatch.robot_estop_fast, a worker thread): auth + robot"
        " lookup in one short read that writes nothing, the command sent, then the record in"
        " its own write transaction; the same on the event loop (an async endpoint) measured"
        " worse on this loaded machine (p50 11-22 ms vs 3 ms) and is not used",
        "not included: the controller's reaction to valves-safe (its own benchmark), the browser",
        "goal: p99_ms <= 50",
        "no peer: no comparable open console/robot e-stop path to run beside it",
    ]
    return {"name": NAME, "metrics": metrics, "peers": {}, "notes": notes}


def _wait_ready(base: str, proc: subprocess.Popen[bytes]) -> None:
    import httpx

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
            raise RuntimeError(f"the server exited ({proc.returncode}): {err[-2000:]}")
        try:
            if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError("the server did not become ready within 60 s")
