"""The login's two phases (backend.auth.router.checked_credentials, service.login): the argon2
check holds no SQLite write turn (before, every write of the server waited behind a login's
hashing), concurrent checks are bounded by the app's hashing gate, and a lockout reached
between a login's check and its record refuses even the right password."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest
from backend_testkit import PASSWORD, make_client
from fastapi import FastAPI

from backend.auth import service
from backend.core.gate import Gate
from backend.models import LoginAttempt, utcnow

LOGIN = "/api/v1/auth/login"


class _SlowHasher:
    """The app's hasher, with ``verify`` slowed down and watched."""

    def __init__(self, real: Any, on_verify: Any) -> None:
        self._real = real
        self._on_verify = on_verify

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)

    def verify(self, hash_: str, password: str) -> bool:
        self._on_verify()
        return bool(self._real.verify(hash_, password))


def test_the_password_check_holds_no_write_turn(app: FastAPI, world: Any) -> None:
    database = app.state.db
    if not database.is_sqlite:
        pytest.skip("the write turn is SQLite's")
    seen: list[bool] = []

    def during_verify() -> None:  # another writer of the server while the login hashes
        done = threading.Event()

        def write() -> None:
            with database.write_turn():
                done.set()

        t = threading.Thread(target=write)
        t.start()
        seen.append(done.wait(5.0))  # before: blocked until the login's request ended
        t.join()

    app.state.hasher = _SlowHasher(app.state.hasher, during_verify)
    r = make_client(app).post(LOGIN, json={"email": world.a.therapist.email, "password": PASSWORD})
    assert r.status_code == 200, r.text
    assert seen == [True]


def test_concurrent_password_checks_are_bounded_by_the_hashing_gate(
    app: FastAPI, world: Any
) -> None:
    app.state.hash_gate = Gate(1)
    lock = threading.Lock()
    active = [0, 0]  # now, most at once

    def during_verify() -> None:
        with lock:
            active[0] += 1
            active[1] = max(active[1], active[0])
        time.sleep(0.05)  # long enough for the other logins to arrive
        with lock:
            active[0] -= 1

    app.state.hasher = _SlowHasher(app.state.hasher, during_verify)
    email = world.a.therapist.email

    def one(_: int) -> int:
        c = make_client(app)
        return int(c.post(LOGIN, json={"email": email, "password": PASSWORD}).status_code)

    with ThreadPoolExecutor(4) as pool:
        codes = list(pool.map(one, range(4)))
    assert codes == [200] * 4
    assert active[1] == 1


def test_a_lockout_reached_after_the_check_refuses_the_right_password(
    app: FastAPI, world: Any
) -> None:
    settings = app.state.settings
    email = world.a.therapist.email
    with app.state.db.reader() as s:
        check = service.check_credentials(s, settings, app.state.hasher, email, PASSWORD)
    assert isinstance(check, service.CredentialCheck) and check.password_ok
    # meanwhile, concurrent wrong guesses lock the account
    with app.state.db.writer() as s:
        for _ in range(settings.login_max_failures):
            s.add(LoginAttempt(at=utcnow(), email=email, ip="203.0.113.9", success=False))
        s.commit()
    request: Any = type("R", (), {"headers": {}, "cookies": {}, "client": None, "state": None})()
    with app.state.db.writer() as s:
        result = service.login(s, request, settings, app.state.secret_key, check)
        s.rollback()
    assert isinstance(result, service.LoginRefused)
    assert result.error.status == 429
