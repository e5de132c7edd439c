"""Durability on SQLite: an online backup taken under concurrent writes is consistent, and a
server killed with SIGKILL mid-writes keeps every write it acknowledged."""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import httpx
import pytest
from backend_testkit import PASSWORD, make_clinic, test_settings
from typer.testing import CliRunner

from backend.core.db import Database
from backend.core.migrate import upgrade
from backend.models import AuditLog

REPO = Path(__file__).resolve().parents[3]


def _integrity(path: Path) -> str:
    con = sqlite3.connect(path)
    try:
        return str(con.execute("PRAGMA integrity_check").fetchone()[0])
    finally:
        con.close()


def test_backup_under_concurrent_writes_is_consistent(tmp_path: Path) -> None:
    from pneumarm.cli import app as cli

    data = tmp_path / "data"
    url = f"sqlite:///{data / 'pneumarm.db'}"
    upgrade(url)
    db = Database(url)
    stop = threading.Event()
    written = [0]
    errors: list[BaseException] = []

    def writer() -> None:  # pairs of rows per transaction: a consistent copy has whole pairs
        try:
            while not stop.is_set():
                with db.writer() as s:
                    tag = uuid.uuid4().hex
                    for half in ("a", "b"):
                        s.add(AuditLog(actor_type="test", action=f"pair.{half}", request_id=tag))
                    s.commit()
                written[0] += 1
        except BaseException as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=writer) for _ in range(2)]
    for t in threads:
        t.start()
    try:
        runner = CliRunner()
        backups = []
        for i in range(3):
            while written[0] < 30 * (i + 1):
                time.sleep(0.01)
            dest = tmp_path / f"backup-{i}.db"
            result = runner.invoke(cli, ["db", "backup", str(dest), "--data-dir", str(data)])
            assert result.exit_code == 0, result.output
            backups.append(dest)
        again = runner.invoke(cli, ["db", "backup", str(backups[0]), "--data-dir", str(data)])
        assert again.exit_code != 0  # never overwrites
    finally:
        stop.set()
        for t in threads:
            t.join()
        db.dispose()
    assert not errors, errors
    counts = []
    for b in backups:
        assert _integrity(b) == "ok"
        con = sqlite3.connect(b)
        a = con.execute("SELECT count(*) FROM audit_log WHERE action = 'pair.a'").fetchone()[0]
        bb = con.execute("SELECT count(*) FROM audit_log WHERE action = 'pair.b'").fetchone()[0]
        unpaired = con.execute(
            "SELECT count(*) FROM (SELECT request_id FROM audit_log WHERE action LIKE 'pair.%' "
            "GROUP BY request_id HAVING count(*) != 2)"
        ).fetchone()[0]
        con.close()
        assert a == bb and unpaired == 0, (b, a, bb, unpaired)
        counts.append(a)
    assert counts == sorted(counts) and counts[-1] >= 90 - 10 and counts[-1] <= written[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_kill_9_keeps_every_acknowledged_write(tmp_path: Path) -> None:
    data = tmp_path / "data"
    url = f"sqlite:///{data / 'pneumarm.db'}"
    upgrade(url)
    from backend.main import create_app

    seed_app = create_app(test_settings(data, url))
    clinic = make_clinic(seed_app, "Crash Clinic", "cr")
    seed_app.state.db.dispose()

    port = _free_port()
    errlog = (tmp_path / "server.log").open("wb")  # a file, never a pipe nobody drains
    env = {
        **os.environ,
        "PNEUMARM_DATA_DIR": str(data),
        "PNEUMARM_ARGON2_TIME_COST": "1",
        "PNEUMARM_ARGON2_MEMORY_KIB": "64",
    }
    server = subprocess.Popen(
        [sys.executable, "-m", "pneumarm.cli", "serve", "--host", "127.0.0.1",
         "--port", str(port), "--log-level", "warning"],
        cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=errlog,
    )  # fmt: skip
    acked: list[str] = []
    lock = threading.Lock()
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{base}/readyz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        else:
            pytest.fail("server did not start: " + (tmp_path / "server.log").read_text()[-2000:])
        with httpx.Client(base_url=base, timeout=5) as login:
            r = login.post(
                "/api/v1/auth/login", json={"email": clinic.admin.email, "password": PASSWORD}
            )
            assert r.status_code == 200, r.text
            cookies = dict(login.cookies)
        headers = {"X-CSRF-Token": cookies["pneumarm_csrf"]}

        def post_loop(worker: int) -> None:
            with httpx.Client(base_url=base, timeout=5, cookies=cookies, headers=headers) as c:
                for i in range(100_000):
                    try:
                        r = c.post("/api/v1/robots", json={"serial": f"W{worker}-{i}"})
                    except httpx.TransportError:
                        return  # the server died: this request was never acknowledged
                    if r.status_code == 201:
                        with lock:
                            acked.append(r.json()["id"])
                    else:
                        return

        workers = [threading.Thread(target=post_loop, args=(w,)) for w in range(4)]
        for w in workers:
            w.start()
        t0 = time.monotonic()
        while len(acked) < 150 and time.monotonic() - t0 < 60:
            time.sleep(0.005)
        os.kill(server.pid, signal.SIGKILL)  # mid-write
        server.wait(timeout=10)
        for w in workers:
            w.join(timeout=10)
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()
        errlog.close()
    assert len(acked) >= 150
    db_path = data / "pneumarm.db"
    assert _integrity(db_path) == "ok"
    con = sqlite3.connect(db_path)
    stored = {
        uuid.UUID(hex=row[0]) if len(row[0]) == 32 else uuid.UUID(row[0])
        for row in con.execute("SELECT id FROM robots")
    }
    con.close()
    missing = [a for a in acked if uuid.UUID(a) not in stored]
    assert not missing, f"{len(missing)} acknowledged rows lost of {len(acked)}"
