"""Attack: brute-force login and user enumeration (issue 9).

- N wrong passwords lock the account: 429 problem (``login-locked``) with ``Retry-After``; the
  right password is refused during the lockout; spelling the email differently (case, blanks)
  does not get around it; every failure, the lockout and every refused attempt are audited.
- An unknown email and a wrong password answer the same (status, type, detail, headers) and
  both lock the same way: no user enumeration.
- Many logins from one address hit the per-address rate limit: 429 with ``Retry-After``,
  audited.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from atk_kit import SECURITY_ACTION, audit_entries, is_problem
from backend_testkit import PASSWORD, make_client, make_clinic, test_settings
from fastapi import FastAPI

from backend.core.security import SESSION_COOKIE

LOGIN = "/api/v1/auth/login"

pytestmark = pytest.mark.parametrize("db_url", ["sqlite", pytest.param(
    "postgres", marks=[pytest.mark.postgres, pytest.mark.slow])], indirect=True)


def _login(c: Any, email: str, password: str) -> Any:
    return c.post(LOGIN, json={"email": email, "password": password})


def _denied(app: FastAPI, status: int) -> list[Any]:
    return [e for e in audit_entries(app, SECURITY_ACTION)
            if (e.detail or {}).get("status") == status
            and (e.detail or {}).get("route") == LOGIN]


def test_lockout_holds_against_the_right_password_and_respellings(
        app: FastAPI, world: Any) -> None:
    n = app.state.settings.login_max_failures
    c = make_client(app)
    email = world.a.therapist.email
    for i in range(n):
        r = _login(c, email, f"wrong-password-{i:03d}")
        assert r.status_code == 401 and r.json()["type"].endswith(":login-failed"), r.text
    for spelled in (email, email.upper(), f"  {email} ", email.title()):
        r = _login(c, spelled, PASSWORD)
        assert r.status_code == 429, (spelled, r.status_code, r.text)
        assert is_problem(r) and r.json()["type"].endswith(":login-locked")
        retry = int(r.headers["retry-after"])
        assert 0 < retry <= app.state.settings.login_lockout_minutes * 60 + 1
        assert SESSION_COOKIE not in r.cookies
    failed = [e for e in audit_entries(app, "login.failed") if e.actor_label == email]
    assert len(failed) == n
    assert len(audit_entries(app, "login.lockout")) == 1
    locked = _denied(app, 429)
    assert locked and locked[0].detail["reason"] == "login-locked"
    assert PASSWORD not in str([e.detail for e in audit_entries(app)])


def test_no_user_enumeration(app: FastAPI, world: Any) -> None:
    n = app.state.settings.login_max_failures
    c = make_client(app)
    known, ghost = world.a.admin.email, "nobody.here@clinic-a.example"

    def shape(r: Any) -> tuple[Any, ...]:
        body = dict(r.json())
        body.pop("request_id", None)
        headers = sorted(k for k in r.headers if k not in ("x-request-id", "content-length"))
        return r.status_code, body, headers, r.headers.get("retry-after") is not None

    for i in range(n + 1):  # the answers match before, at and after the lockout
        a = _login(c, known, f"not-the-password-{i}")
        b = _login(c, ghost, f"not-the-password-{i}")
        assert shape(a) == shape(b), (i, a.text, b.text)
    assert a.status_code == 429
    # a login with a malformed but plausible email answers like any other failure
    r = _login(c, "no-at-sign-here", "not-the-password-x")
    assert r.status_code in (401, 422) and is_problem(r)


def test_per_address_rate_limit(tmp_path: Path, db_url: str) -> None:
    from backend.main import create_app

    app = create_app(test_settings(tmp_path, db_url, login_ip_per_minute=5))
    try:
        cw = make_clinic(app, "Clinic R", "r")
        c = make_client(app)
        statuses = [_login(c, f"user{i}@clinic-r.example", "whatever-password-1").status_code
                    for i in range(5)]
        assert statuses == [401] * 5
        r = _login(c, cw.admin.email, PASSWORD)  # the right password, over the address limit
        assert r.status_code == 429 and is_problem(r), r.text
        assert int(r.headers["retry-after"]) >= 1
        assert SESSION_COOKIE not in r.cookies
        assert _denied(app, 429) and _denied(app, 429)[0].detail["reason"] == "rate-limited"
    finally:
        app.state.db.dispose()
