"""The real system under a fault: the console (``pneumarm serve``, SQLite) and a simulated robot
(``pneumarm controller --sim``, the twin at 500 Hz) as separate OS processes, a session started
through the API, then ``kill -9`` of the server in the middle of it and a restart.

Proven: the controller went to its protective stop (state ``holding`` reported after the
reconnect, with the heartbeat alarm it raised while the link was down), it reconnected by
itself, and after the session 100 % of the samples the controller recorded are in the
server's database, counted by sequence number (telemetry chunks cover 0 .. N-1 exactly once,
N from the controller's own count at exit).

Loaded shared machines: the controller may also stop for loop overruns (its own safety rule)
before the kill; that changes nothing here (a stop is a stop; telemetry keeps flowing).
"""

from __future__ import annotations

import os
import re
import socket
import sqlite3
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

httpx = pytest.importorskip("httpx")

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
PNEUMARM = [sys.executable, "-m", "pneumarm.cli"]
WAIT = 60.0  # s: process starts on a loaded 2-core machine are slow; not a timing assertion
SERIAL = "R-IT-LINK"


def wait_until(pred: Callable[[], Any], timeout: float = WAIT, what: str = "") -> Any:
    deadline = time.monotonic() + timeout
    while True:
        try:
            v = pred()
        except (httpx.HTTPError, sqlite3.Error):
            v = None
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what}")
        time.sleep(0.1)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _prepare(data_dir: Path) -> tuple[str, str, str]:
    """Migrated SQLite with a clinic, a robot and an API key: (robot id, token, api key)."""
    from backend.api_keys.service import create_api_key
    from backend.core.db import Database
    from backend.core.migrate import upgrade
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot
    from backend.users.service import get_or_create_clinic

    url = f"sqlite:///{data_dir / 'pneumarm.db'}"
    upgrade(url)
    database = Database(url)
    scopes = ["read:patients", "write:patients", "read:exercises", "write:exercises",
              "read:sessions", "write:sessions", "read:robots"]  # fmt: skip
    with database.writer() as db:
        clinic = get_or_create_clinic(db, "Link Faults Clinic")
        robot, token = create_robot(db, clinic.id, RobotCreate(serial=SERIAL))
        _row, key = create_api_key(db, clinic.id, "link faults test", scopes)
        rid = str(robot.id)
        db.commit()
    database.dispose()
    return rid, token, key


class Procs:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[subprocess.Popen[bytes]] = []

    def spawn(self, args: list[str], log: str, env: dict[str, str] | None = None) -> Any:
        out = open(self.tmp / log, "ab")  # noqa: SIM115 - closed with the process
        p = subprocess.Popen(
            [*PNEUMARM, *args], stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
            env={**os.environ, **(env or {})},
        )  # fmt: skip
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Procs]:
    ps = Procs(tmp_path)
    yield ps
    ps.close()


def _chunks(db_path: Path, session_id: str) -> list[tuple[int, int, int]]:
    con = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
    try:
        rows = con.execute(
            "SELECT seq_start, seq_end, n FROM telemetry_chunks WHERE session_id IN (?, ?)"
            " ORDER BY seq_start",
            (uuid.UUID(session_id).hex, session_id),
        ).fetchall()
    finally:
        con.close()
    return [(int(a), int(b), int(n)) for a, b, n in rows]


def _spooled(spool: Path) -> int:
    if not spool.exists():
        return 0
    con = sqlite3.connect(f"file:{spool}?mode=ro", uri=True)
    try:
        return int(con.execute("SELECT COALESCE(SUM(n), 0) FROM batch").fetchone()[0])
    finally:
        con.close()


def test_kill_9_of_the_server_mid_session_loses_no_sample(tmp_path: Path, procs: Procs) -> None:
    sys.path.insert(0, str(ROOT / "tests" / "backend" / "clinical"))
    from clinical_factories import exercise_body, patient_body

    data = tmp_path / "data"
    data.mkdir()
    rid, token, key = _prepare(data)
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    serve = ["serve", "--data-dir", str(data), "--port", str(port), "--log-level", "warning"]
    server = procs.spawn(serve, "server.log")
    api = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {key}"}, timeout=30)
    wait_until(lambda: api.get("/api/v1/robots").status_code == 200, what="server up")
    spool = tmp_path / "robot.spool.db"
    ctl_args = ["controller", "--server", base, "--robot-id", SERIAL, "--sim", "--spool",
                str(spool), "--backoff-max", "1.0"]  # fmt: skip
    ctl = procs.spawn(ctl_args, "controller.log", {"PNEUMARM_ROBOT_TOKEN": token})

    def link() -> dict[str, Any]:
        out: dict[str, Any] = api.get(f"/api/v1/robots/{rid}/link").json()
        return out

    wait_until(lambda: link().get("online"), what="robot online")
    p = api.post("/api/v1/patients", json=patient_body()).json()
    e = api.post("/api/v1/exercises", json=exercise_body()).json()
    s = api.post("/api/v1/sessions", json={"patient_id": p["id"], "exercise_id": e["id"],
                                           "robot_id": rid}).json()  # fmt: skip
    sid = s["id"]
    r = api.post(f"/api/v1/sessions/{sid}/start")
    assert r.status_code == 200, r.text
    db_path = data / "pneumarm.db"
    wait_until(lambda: sum(c[2] for c in _chunks(db_path, sid)) > 1000, what="samples stored")

    server.kill()  # SIGKILL, mid-session
    server.wait(10)
    time.sleep(1.0)
    procs.spawn(serve, "server.log")
    wait_until(lambda: api.get("/api/v1/robots").status_code == 200, what="server back")
    wait_until(lambda: link().get("online"), what="controller reconnected by itself")
    wait_until(lambda: link().get("state") == "holding", what="robot reports its stop")

    def robot_rules() -> set[str]:
        r = api.get(f"/api/v1/sessions/{sid}/events", params={"limit": 200, "kind": "alarm"})
        items = r.json()["items"]
        return {(ev.get("data") or {}).get("rule") for ev in items if ev["source"] == "robot"}

    # the link-loss alarm raised while offline reaches the console after the reconnect
    wait_until(lambda: "heartbeat" in robot_rules(), what=f"heartbeat alarm ({robot_rules()})")

    ctl.terminate()  # graceful: valves closed, spool delivered within the grace period
    ctl.wait(30)
    log = (tmp_path / "controller.log").read_text()
    m = re.search(rf"telemetry of session {sid}: (\d+) samples recorded", log)
    assert m, log[-2000:]
    recorded = int(m.group(1))
    if _spooled(spool):  # what the grace period did not deliver: the next start replays it
        ctl = procs.spawn(ctl_args, "controller2.log", {"PNEUMARM_ROBOT_TOKEN": token})
        wait_until(lambda: _spooled(spool) == 0, what="spool replayed and acknowledged")
        ctl.terminate()
        ctl.wait(30)
    chunks = _chunks(db_path, sid)
    assert sum(n for _, _, n in chunks) == recorded, "every recorded sample stored"
    expect = 0
    for a, b, n in chunks:
        assert a == expect and n == b - a + 1, "chunks cover 0 .. N-1 without gap or overlap"
        expect = b + 1
    assert expect == recorded
