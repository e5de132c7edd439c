"""Tenant isolation, walked over every operation of the app (part B's routes included).

For each operation with path parameters, clinic A's objects are created through the registered
samples and every principal of clinic B (admin, therapist, API key) calls it: the answer must be
404 (or 403/405/422 — never 2xx, never 401 for a valid login) and must not contain any id or
marker of clinic A. List operations (no path parameters) are read by clinic B before and after
the walk and must not contain clinic A's ids either. Finally clinic A still reads every object.
"""

from __future__ import annotations

import json
from typing import Any

import pytest
from backend_walker import SampleContext, fill, load_registry, operations
from fastapi import FastAPI

ALLOWED_CROSS_TENANT = {403, 404, 405}


def _body(reg: Any, ctx: SampleContext, method: str, path: str) -> Any:
    body = reg.bodies.get((method, path))
    return body(ctx) if callable(body) else body


def _a_markers(ctx: SampleContext, world: Any) -> set[str]:
    a = world.a
    return ctx.markers() | {
        str(a.id),
        str(a.admin.id),
        str(a.therapist.id),
        str(a.api_key_id),
        a.admin.email,
        a.therapist.email,
        a.api_key,
    }


def _assert_no_leak(text: str, markers: set[str], who: str, what: str) -> None:
    leaked = sorted(m for m in markers if m and m in text)
    assert not leaked, f"{who} {what} leaked clinic A data: {leaked}"


def test_every_route_has_a_tenant_sample(app: FastAPI) -> None:
    reg = load_registry()
    missing = sorted(
        {(p, op.path) for op in operations(app) for p in op.params if p not in reg.samples}
    )
    assert not missing, (
        f"path parameters without a tenant sample (add them to a tenant_samples.py): {missing}"
    )


def test_clinic_b_never_sees_clinic_a(app: FastAPI, world: Any, clients: Any) -> None:
    reg = load_registry()
    ctx = SampleContext(app, world, clients, reg)
    ops = [op for op in operations(app) if (op.method, op.path) not in reg.skip]
    for op in ops:
        for p in op.params:
            ctx.need(p)
    markers = _a_markers(ctx, world)
    b_clients = clients.of_clinic("b")
    lists = [op for op in ops if op.method == "GET" and not op.params]

    def read_lists(when: str) -> None:
        for op in lists:
            for c in b_clients:
                r = c.get(op.path)
                assert r.status_code < 500, (c.who, op.path, r.text)
                _assert_no_leak(r.text, markers, c.who, f"GET {op.path} ({when})")

    read_lists("before")
    weak: list[str] = []
    walked = 0
    for op in ops:
        if not op.params:
            continue
        url = fill(op.path, {p: ctx.samples[p].id for p in op.params})
        body = _body(reg, ctx, op.method, op.path)
        for c in b_clients:
            kwargs: dict[str, Any] = {}
            if op.has_body:
                kwargs["json"] = body if body is not None else {}
            r = c.request(op.method, url, **kwargs)
            walked += 1
            status = r.status_code
            if status == 422 and op.has_body and body is None:
                weak.append(f"{op.method} {op.path}")
            else:
                assert status in ALLOWED_CROSS_TENANT, (
                    f"{c.who} {op.method} {op.path} on clinic A's object answered {status}: "
                    f"{r.text[:300]}"
                )
            assert r.headers.get("content-type", "").startswith("application/problem+json"), (
                c.who,
                op.method,
                op.path,
                r.headers.get("content-type"),
            )
            # the ids B itself sent (echoed in `instance`/`detail`) are not a leak
            sent = {m for m in markers if m in url}
            _assert_no_leak(r.text, markers - sent, c.who, f"{op.method} {op.path}")
    read_lists("after")
    assert walked > 0
    # clinic A still has every object and can read it (so the samples were real, and clinic B's
    # DELETE/PATCH attempts changed nothing)
    a_admin = clients.a_admin
    for op in ops:
        if op.method == "GET" and op.params:
            url = fill(op.path, {p: ctx.samples[p].id for p in op.params})
            r = a_admin.get(url)
            assert r.status_code == 200, f"clinic A cannot read its own {op.path}: {r.text[:200]}"
            for (m, path), body in reg.bodies.items():
                if m == "PATCH" and path == op.path:
                    changed = {
                        k: v
                        for k, v in (body if isinstance(body, dict) else {}).items()
                        if r.json().get(k) == v
                    }
                    assert not changed, f"clinic B changed {op.path}: {changed}"
    if weak:
        print("walker: bodies missing for (422 before the lookup):", json.dumps(sorted(set(weak))))


def test_anonymous_gets_401_everywhere(app: FastAPI, world: Any, clients: Any) -> None:
    reg = load_registry()
    ctx = SampleContext(app, world, clients, reg)
    public = {("POST", "/api/v1/auth/login")}
    for op in operations(app):
        if (op.method, op.path) in public:
            continue
        for p in op.params:
            ctx.need(p)
        url = fill(op.path, {p: ctx.samples[p].id for p in op.params})
        kwargs: dict[str, Any] = {"json": {}} if op.has_body else {}
        r = clients.anon.request(op.method, url, **kwargs)
        assert r.status_code == 401, f"anonymous {op.method} {op.path}: {r.status_code} {r.text}"
        assert r.json()["type"].endswith("unauthenticated")


@pytest.mark.parametrize("who", ["a_therapist", "a_key"])
def test_admin_routes_refuse_non_admins_of_the_same_clinic(
    app: FastAPI, world: Any, clients: Any, who: str
) -> None:
    c = getattr(clients, who)
    for method, path in [
        ("GET", "/api/v1/users"),
        ("POST", "/api/v1/users"),
        ("GET", f"/api/v1/users/{world.a.admin.id}"),
        ("GET", "/api/v1/api-keys"),
        ("DELETE", f"/api/v1/api-keys/{world.a.api_key_id}"),
        ("POST", "/api/v1/robots"),
        ("GET", "/api/v1/audit"),
    ]:
        kwargs: dict[str, Any] = {"json": {}} if method == "POST" else {}
        r = c.request(method, path, **kwargs)
        assert r.status_code == 403, (who, method, path, r.status_code, r.text)
        assert world.a.admin.email not in r.text
