"""Scale-out: two server processes (uvicorn subprocesses on random ports) share one fresh
PostgreSQL database and the machine's Redis. A fake robot holds its link on server A; a
therapist works on server B: start, stop, e-stop and live data cross between them, telemetry
lands in the shared database, and a lost robot is seen from B.

Needs PNEUMARM_TEST_POSTGRES_URL and PNEUMARM_TEST_REDIS_URL (CI sets both); skipped only when
they are absent."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.postgres, pytest.mark.redis, pytest.mark.timeout(240)]
PG_ENV, REDIS_ENV = "PNEUMARM_TEST_POSTGRES_URL", "PNEUMARM_TEST_REDIS_URL"
PASSWORD = "scale-out-password-1"


@pytest.fixture(scope="module")
def pg_url() -> Iterator[str]:
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    from backend.core.migrate import upgrade

    base = os.environ.get(PG_ENV)
    if not base or not os.environ.get(REDIS_ENV):
        pytest.skip(f"{PG_ENV} and {REDIS_ENV} are needed")
    url = make_url(base)
    name = f"pneumarm_scale_{os.getpid()}_{uuid.uuid4().hex[:6]}"
    admin = create_engine(url, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(text(f'CREATE DATABASE "{name}"'))
    test_url = url.set(database=name).render_as_string(hide_password=False)
    upgrade(test_url)
    yield test_url
    with admin.connect() as c:
        c.execute(
            text("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = :n"),
            {"n": name},
        )
        c.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
    admin.dispose()


def _seed(url: str) -> dict[str, str]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "backend" / "clinical"))
    from clinical_factories import CIRCLE_SPEC, patient_body

    from backend.core.db import Database
    from backend.core.security import Principal, make_password_hasher
    from backend.core.settings import Settings
    from backend.exercises.schemas import ExerciseCreate
    from backend.exercises.service import create_exercise
    from backend.patients.schemas import PatientCreate
    from backend.patients.service import create_patient
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot
    from backend.sessions.schemas import SessionCreate
    from backend.sessions.service import create_session
    from backend.users.schemas import UserCreate
    from backend.users.service import create_user, get_or_create_clinic

    database = Database(url)
    hasher = make_password_hasher(Settings(mode="dev", argon2_time_cost=1, argon2_memory_kib=64))
    out: dict[str, str] = {}
    with database.writer() as db:
        clinic = get_or_create_clinic(db, "Scale Clinic")
        email = "therapist@scale.example"
        user = create_user(
            db,
            hasher,
            clinic.id,
            UserCreate(email=email, full_name="T", role="therapist", password=PASSWORD),
        )
        who = Principal(kind="user", id=user.id, clinic_id=clinic.id, label=email, role="therapist")
        robot, token = create_robot(db, clinic.id, RobotCreate(serial="SCALE-1"))
        ex, _ = create_exercise(
            db, who, ExerciseCreate.model_validate({"name": "circle", "spec": CIRCLE_SPEC}), None
        )
        sessions = []
        for k in range(2):
            p = create_patient(
                db, who, PatientCreate.model_validate(patient_body(identifier=f"SC-{k}")), None
            )
            s, _ = create_session(
                db, who, SessionCreate(patient_id=p.id, exercise_id=ex.id, robot_id=robot.id), None
            )
            sessions.append(str(s.id))
        db.commit()
        out = {
            "email": email,
            "robot": str(robot.id),
            "token": token,
            "s1": sessions[0],
            "s2": sessions[1],
        }
    database.dispose()
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def servers(pg_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[str]]:
    import httpx

    data = tmp_path_factory.mktemp("scale")  # shared: both processes use one secret key
    env = {
        **os.environ,
        "PNEUMARM_DATABASE_URL": pg_url,
        "PNEUMARM_DATA_DIR": str(data),
        "PNEUMARM_REDIS_URL": os.environ[REDIS_ENV],
        "PNEUMARM_MODE": "dev",
        "PNEUMARM_AUTO_MIGRATE": "false",
        "PNEUMARM_ARGON2_TIME_COST": "1",
        "PNEUMARM_ARGON2_MEMORY_KIB": "64",
        "PNEUMARM_LINK_OFFLINE_TIMEOUT_S": "1.0",
    }
    from backend.core.settings import Settings

    Settings(data_dir=data).resolved_secret_key()  # created once, before both start
    procs, urls = [], []
    for _ in range(2):
        port = _free_port()
        procs.append(
            subprocess.Popen(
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
            )
        )
        urls.append(f"http://127.0.0.1:{port}")
    try:
        for url, proc in zip(urls, procs, strict=True):
            deadline = time.monotonic() + 60
            while True:
                assert proc.poll() is None, "a server process exited"
                try:
                    if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                assert time.monotonic() < deadline, "server not ready"
                time.sleep(0.2)
        yield urls
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


async def _until(pred: Any, timeout: float = 10.0) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        v = await pred()
        if v:
            return v
        assert time.monotonic() < deadline, f"not within {timeout} s"
        await asyncio.sleep(0.1)


def test_two_servers_one_robot(pg_url: str, servers: list[str]) -> None:
    import httpx
    from websockets.asyncio.client import connect

    from backend.link.fake_robot import FakeRobot, telemetry_batch
    from controller.protocol import Ack, Command, Job

    ids = _seed(pg_url)
    a, b = servers

    async def scenario() -> None:
        robot = FakeRobot(
            a.replace("http", "ws") + "/api/v1/robots/link", ids["token"], ids["robot"]
        )
        assert type(await robot.connect()).__name__ == "Welcome"
        async with httpx.AsyncClient(base_url=b, timeout=15) as c:
            r = await c.post(
                "/api/v1/auth/login", json={"email": ids["email"], "password": PASSWORD}
            )
            assert r.status_code == 200, r.text
            c.headers["X-CSRF-Token"] = c.cookies["pneumarm_csrf"]

            async def online() -> bool:
                return bool((await c.get(f"/api/v1/robots/{ids['robot']}/link")).json()["online"])

            await _until(online)
            cookie = {"Cookie": f"pneumarm_session={c.cookies['pneumarm_session']}"}
            live_url = b.replace("http", "ws") + f"/api/v1/live/robots/{ids['robot']}"
            async with connect(live_url, additional_headers=cookie) as viewer:
                hello = json.loads(await viewer.recv())
                assert hello["type"] == "hello" and hello["online"] is True
                # start on B -> the robot on A gets the job, arm, start
                s1 = ids["s1"]
                r = await c.post(f"/api/v1/sessions/{s1}/start")
                assert r.status_code == 200, r.text
                kinds = [
                    ("job" if isinstance(m, Job) else m.type)
                    for _, m in robot.received
                    if isinstance(m, Job | Command)
                ]
                assert kinds == ["job", "arm", "start"]
                # telemetry on A -> stored in the shared database, live on B
                for k in range(5):
                    bt = telemetry_batch(robot.next_id(), s1, k * 100, 100)
                    await robot.send(bt)
                    await robot.expect(Ack, ref_id=bt.id)
                got_tel = got_state = False
                deadline = time.monotonic() + 10
                while not (got_tel and got_state) and time.monotonic() < deadline:
                    msg = json.loads(await asyncio.wait_for(viewer.recv(), 10))
                    got_tel |= msg["type"] == "telemetry" and msg["session_id"] == s1
                    got_state |= msg["type"] == "state" and msg["state"] == "running"
                assert got_tel and got_state
                stats = (await c.get(f"/api/v1/sessions/{s1}/telemetry/stats")).json()
                assert stats["samples"] == 500
                # stop on B
                r = await c.post(f"/api/v1/sessions/{s1}/stop")
                assert r.status_code == 200 and r.json()["status"] == "stopped", r.text
                assert robot.received[-1][1].type == "stop"  # type: ignore[union-attr]
                # e-stop on B, robot-level and session-level
                r = await c.post(f"/api/v1/robots/{ids['robot']}/estop")
                assert r.status_code == 200 and r.json()["delivered"] is True, r.text
                s2 = ids["s2"]
                assert (await c.post(f"/api/v1/sessions/{s2}/start")).status_code == 409  # estopped
                assert (await c.post(f"/api/v1/sessions/{s2}/arm")).status_code == 200
                assert (await c.post(f"/api/v1/sessions/{s2}/start")).status_code == 200
                r = await c.post(f"/api/v1/sessions/{s2}/estop")
                assert r.status_code == 200 and r.json()["status"] == "stopped", r.text
                assert robot.received[-1][1].type == "estop"  # type: ignore[union-attr]
                # the robot dies on A: B's viewer gets the alarm, B's API sees it offline
                await robot.kill()
                deadline = time.monotonic() + 10
                seen_offline = False
                while not seen_offline and time.monotonic() < deadline:
                    msg = json.loads(await asyncio.wait_for(viewer.recv(), 10))
                    seen_offline = msg["type"] == "link" and msg["online"] is False
                assert seen_offline

            async def offline() -> bool:
                return not await online()

            await _until(offline)
            r = await c.post(f"/api/v1/robots/{ids['robot']}/rearm")
            assert r.status_code == 409 and r.json()["type"].endswith("robot-offline")

    asyncio.run(scenario())
