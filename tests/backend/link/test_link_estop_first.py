"""The robot-level e-stop is dispatched before anything is written: while another connection
holds the database's write lock, the robot already has the e-stop; the API answers (with the
e-stop recorded) once the lock is released."""

from __future__ import annotations

import sqlite3
import threading
from typing import Any

import pytest

from controller.protocol import Command

pytestmark = pytest.mark.timeout(60)


def test_estop_reaches_the_robot_while_the_database_is_write_locked(lw: Any) -> None:
    from link_helpers import wait_until

    url = lw.app.state.db.engine.url
    if url.get_backend_name() != "sqlite":
        pytest.skip("the write lock is taken with sqlite3")
    r = lw.robot()
    f = lw.fake(r)
    c = lw.clients.a_therapist
    c.get("/api/v1/auth/me")  # a fresh login: no last-seen stamp is due during the e-stop
    lock = sqlite3.connect(url.database, timeout=5, isolation_level=None)
    lock.execute("BEGIN IMMEDIATE")  # every other writer waits now
    out: dict[str, Any] = {}
    t = threading.Thread(target=lambda: out.setdefault("r", c.post(f"/api/v1/robots/{r.id}/estop")))
    try:
        t.start()
        wait_until(
            lambda: any(isinstance(m, Command) and m.type == "estop" for _, m in f.received),
            what="the e-stop at the robot while the database is locked",
        )
        assert "r" not in out  # the record waits for the lock, the robot did not
    finally:
        lock.execute("ROLLBACK")
        lock.close()
    t.join(30)
    resp = out["r"]
    assert resp.status_code == 200, resp.text
    assert resp.json()["delivered"] is True and resp.json()["status"] == "acked"
    audit = lw.clients.a_admin.get(
        "/api/v1/audit", params={"action": "robot.estop", "entity_id": r.id}
    )
    assert audit.status_code == 200, audit.text
    (entry,) = audit.json()["items"]
    assert entry["detail"]["delivered"] is True
