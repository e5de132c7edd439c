"""backend.core.readpath: a credential missing from the principal cache is looked up once at a
time; concurrent requests with the same credential share the answer (or the refusal), other
credentials get their own lookup."""

from __future__ import annotations

import asyncio
import threading
import time
import uuid
from typing import Any

import pytest
from starlette.requests import Request

from backend.core import readpath
from backend.core.errors import AuthenticationError
from backend.core.security import SESSION_COOKIE, Principal


class _Db:
    async def acquire_slot(self) -> bool:
        return False

    def release_slot(self) -> None:  # pragma: no cover - no slot taken
        raise AssertionError


def _request(token: str) -> Request:
    cookie = f"{SESSION_COOKIE}={token}".encode()
    return Request({"type": "http", "method": "GET", "path": "/api/v1/patients",
                    "headers": [(b"cookie", cookie)], "query_string": b""})  # fmt: skip


def _principal(token: str) -> Principal:
    return Principal(kind="user", id=uuid.uuid5(uuid.NAMESPACE_OID, token),
                     clinic_id=uuid.uuid4(), label=token, role="therapist")  # fmt: skip


def test_one_lookup_per_credential_at_a_time(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    lock = threading.Lock()

    def lookup(request: Request, database: Any) -> tuple[Principal, list[Any]]:
        token = request.cookies[SESSION_COOKIE]
        with lock:
            calls.append(token)
        time.sleep(0.05)
        return _principal(token), [f"stamp-{token}"]

    monkeypatch.setattr(readpath, "_authenticate_blocking", lookup)

    async def main() -> list[tuple[Principal, list[Any]]]:
        reqs = [_request("tok-a") for _ in range(6)] + [_request("tok-b") for _ in range(3)]
        return await asyncio.gather(*(readpath._authenticate(r, _Db()) for r in reqs))  # type: ignore[arg-type]

    results = asyncio.run(main())
    assert sorted(calls) == ["tok-a", "tok-b"]
    assert [p.label for p, _ in results] == ["tok-a"] * 6 + ["tok-b"] * 3
    stamps = [w for _, writes in results for w in writes]
    assert sorted(stamps) == ["stamp-tok-a", "stamp-tok-b"]  # written by the first only
    assert readpath._lookups == {}


def test_a_refusal_is_shared_and_not_remembered(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []

    def refuse(request: Request, database: Any) -> tuple[Principal, list[Any]]:
        calls.append(request.cookies[SESSION_COOKIE])
        time.sleep(0.05)
        raise AuthenticationError("the session is unknown or has ended")

    monkeypatch.setattr(readpath, "_authenticate_blocking", refuse)

    async def main() -> list[Any]:
        reqs = [_request("tok-x") for _ in range(4)]
        return await asyncio.gather(  # type: ignore[no-any-return]
            *(readpath._authenticate(r, _Db()) for r in reqs),
            return_exceptions=True,  # type: ignore[arg-type]
        )

    results = asyncio.run(main())
    assert calls == ["tok-x"]
    assert all(isinstance(r, AuthenticationError) for r in results)
    assert readpath._lookups == {}
    asyncio.run(main())  # nothing cached: the next burst asks the database again
    assert calls == ["tok-x", "tok-x"]
