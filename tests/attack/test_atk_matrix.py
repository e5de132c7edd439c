"""Attack: the authorisation matrix — every operation of the app x every principal, on clinic A's
objects (issue 9).

Principals: anonymous, a garbage and an expired session cookie, therapist and admin of clinics
A and B, clinic A's and B's API keys (every scope), a revoked key, a robot token used as a bearer
credential, and (``make verify``) one API key of clinic A per scope. The expected status class of
every cell comes from :data:`atk_kit.EXPECT` (a route without a row fails the suite):

- ``401`` for every non-public route without valid credentials,
- ``403`` only for the caller's own role or scope (the same for an existing and a missing id),
- ``404`` for another clinic's object — never 403, and (``make verify``) the same answer as for
  an id that does not exist (no existence oracle),
- ``ok``: the request passed the authorisation. To walk every cell without changing anything,
  allowed unsafe requests are probes: a body no route accepts (``422`` after the checks) or,
  without a body, ids that do not exist (``404`` after the checks). The database is compared
  before and after the walk: no domain row may change. Every refusal is a problem+json.

Set ``PNEUMARM_ATTACK_MATRIX=path.md`` to write the resulting matrix as a markdown table.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from atk_kit import (
    EXPECT,
    NOT_AN_OBJECT,
    Who,
    all_operations,
    changed_tables,
    denial_keys,
    expected,
    fingerprint,
    is_problem,
    make_client,
    missing_expectations,
    phantom_url,
    principals,
    real_url,
    registry_and_samples,
    shared_portal,
    valid_body,
)
from backend_walker import Operation
from fastapi import FastAPI

MATRIX_ENV = "PNEUMARM_ATTACK_MATRIX"
SAFE = {"GET", "HEAD"}


def test_every_route_is_in_the_expectation_table(app: FastAPI) -> None:
    missing, stale = missing_expectations(app)
    assert not missing, f"routes without a row in atk_kit.EXPECT (add one): {missing}"
    assert not stale, f"rows of atk_kit.EXPECT for routes that no longer exist: {stale}"


def _call(who: Who, op: Operation, exp: str, reg: Any, ctx: Any) -> tuple[int, Any]:
    """Send ``op`` as ``who`` in the way that changes nothing for this expectation."""
    c = who.client
    if op.method in SAFE:
        r = c.get(real_url(op, ctx))
        return r.status_code, r
    kwargs: dict[str, Any] = {}
    url = real_url(op, ctx)
    if exp != "ok":
        if op.has_body:  # a valid body: a refusal must not depend on the body being wrong
            kwargs["json"] = valid_body(reg, ctx, op)
    elif op.has_body:
        kwargs["json"] = NOT_AN_OBJECT
    elif exp == "ok" and op.params:
        url = phantom_url(op)
    r = c.request(op.method, url, **kwargs)
    return r.status_code, r


def _classify(exp: str, op: Operation, status: int) -> bool:
    if exp == "ok":
        if op.method in SAFE:
            return 200 <= status < 300
        if op.has_body:
            return status == 422
        return status == 404 if op.params else 200 <= status < 300
    return status == int(exp)


def _walk(app: FastAPI, world: Any, clients: Any, exhaustive: bool) -> dict[str, Any]:
    reg, ctx = registry_and_samples(app, world, clients)
    whos = principals(app, world, clients, per_scope=exhaustive)
    ops = [op for op in all_operations(app) if (op.method, op.path) != ("POST",
                                                                       "/api/v1/auth/logout")]
    before = fingerprint(app, skip=("login_sessions", "login_attempts"))
    cells: dict[tuple[str, str], tuple[str, int]] = {}
    bad: list[str] = []
    with shared_portal(w.client for w in whos):
        _cells(app, world, whos, ops, reg, ctx, cells, bad, exhaustive)
    after = fingerprint(app, skip=("login_sessions", "login_attempts"))
    return {"cells": cells, "whos": whos, "ops": ops, "bad": bad,
            "changed": changed_tables(before, after)}


def _cells(app: FastAPI, world: Any, whos: list[Who], ops: list[Operation], reg: Any, ctx: Any,
           cells: dict[tuple[str, str], tuple[str, int]], bad: list[str],
           exhaustive: bool) -> None:
    for op in ops:
        need = EXPECT[(op.method, op.path)]
        for who in whos:
            exp = expected(who, need, op)
            status, r = _call(who, op, exp, reg, ctx)
            cells[(f"{op.method} {op.path}", who.name)] = (exp, status)
            if not _classify(exp, op, status):
                bad.append(f"{who.name} {op.method} {op.path}: expected {exp}, got {status} "
                           f"{r.text[:160]}")
            elif status >= 400 and not is_problem(r):
                bad.append(f"{who.name} {op.method} {op.path}: {status} is not problem+json")
            if exp == "404" and exhaustive:  # no existence oracle: a missing id, same answer
                kwargs = {"json": valid_body(reg, ctx, op)} if op.has_body else {}
                ghost = who.client.request(op.method, phantom_url(op), **kwargs).status_code
                if ghost != status:
                    bad.append(f"{who.name} {op.method} {op.path}: {status} for clinic A's "
                               f"object but {ghost} for a missing one")
    # logout, last: a throw-away session per user principal; everyone else is refused
    logout = ("POST /api/v1/auth/logout")
    for who in whos:
        exp = expected(who, EXPECT[("POST", "/api/v1/auth/logout")], Operation(
            "POST", "/api/v1/auth/logout", [], False, False))
        c = who.client
        if exp == "ok" and who.kind == "user":
            c = make_client(app, who.name)
            c.login(getattr(getattr(world, who.clinic or "a"), who.role or "admin").email)
        status = c.post("/api/v1/auth/logout").status_code
        cells[(logout, who.name)] = (exp, status)
        good = (status in (200, 204)) if exp == "ok" else status == int(exp)
        if not good:
            bad.append(f"{who.name} {logout}: expected {exp}, got {status}")


def _markdown(result: dict[str, Any]) -> str:
    whos = [w.name for w in result["whos"]]
    routes = sorted({r for r, _ in result["cells"]}, key=lambda s: (s.split(" ", 1)[1], s))
    lines = ["| route | " + " | ".join(whos) + " |", "|---|" + "---|" * len(whos)]
    for route in routes:
        row = []
        for w in whos:
            exp, status = result["cells"][(route, w)]
            row.append(f"{exp}" if exp != "ok" else f"ok ({status})")
        lines.append(f"| `{route}` | " + " | ".join(row) + " |")
    counts = Counter(exp for exp, _ in result["cells"].values())
    lines.append("")
    lines.append(f"{len(routes)} routes x {len(whos)} principals = {len(result['cells'])} cells: "
                 + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return "\n".join(lines) + "\n"


def _check(app: FastAPI, result: dict[str, Any]) -> None:
    assert not result["bad"], f"{len(result['bad'])} wrong cells:\n" + "\n".join(result["bad"])
    assert not result["changed"], f"the probes changed rows in {result['changed']}"
    # every refusal on an API route was audited (security.denied, aggregated per route)
    keys = denial_keys(app)
    missing = sorted({(r, exp) for (r, _), (exp, status) in result["cells"].items()
                      if exp in ("401", "403", "404") and r.split(" ", 1)[1].startswith("/api/")
                      and (*r.split(" ", 1), status) not in keys})
    assert not missing, f"refusals without a security.denied audit entry: {missing[:20]}"
    out = os.environ.get(MATRIX_ENV)
    if out:
        Path(out).write_text(_markdown(result))
    counts = Counter(exp for exp, _ in result["cells"].values())
    print(f"attack matrix: {len(result['ops']) + 1} routes x {len(result['whos'])} principals = "
          f"{len(result['cells'])} cells, {dict(sorted(counts.items()))}")


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_authorisation_matrix(app: FastAPI, world: Any, clients: Any) -> None:
    _check(app, _walk(app, world, clients, exhaustive=False))


@pytest.mark.slow
def test_authorisation_matrix_every_scope(app: FastAPI, world: Any, clients: Any) -> None:
    _check(app, _walk(app, world, clients, exhaustive=True))
