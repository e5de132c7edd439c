"""Attack: oversized and malformed input on every JSON endpoint (issue 9).

Every operation with a JSON request body (taken from the app's OpenAPI document, so a new one
is covered at once) is sent, as clinic A's admin (allowed everywhere) on clinic A's real
objects, a battery of bad bodies:

- whole-body variants: over the route's body limit (declared length; ``make verify`` also
  chunked, no length) -> 413; malformed JSON, invalid UTF-8, nesting 5000 deep -> 400
  ``malformed-json``/``bad-request`` naming ``body``; a JSON array or string -> 422 naming
  ``body``;
- field variants, for every top-level field of the body schema: a value of the wrong type,
  and a field the schema does not have (mass assignment of ``clinic_id``...) -> 422 naming
  the field; in ``make verify`` also NaN / Infinity / 1e999 for numbers and, for strings, one
  character over ``maxLength`` (300 000 characters without one), NUL, an ANSI escape and a
  bidirectional override -> 4xx naming the field.

Never a 5xx, always problem+json, and nothing written: every table is compared before and
after. The number of variants tried is printed (``-s``) and reported in docs/safety.md.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from atk_kit import (
    all_operations,
    changed_tables,
    fingerprint,
    is_problem,
    real_url,
    registry_and_samples,
)
from fastapi import FastAPI


@dataclass
class Variant:
    name: str
    content: bytes | Iterator[bytes]
    statuses: tuple[int, ...]
    names: str | None  # the field the problem must name (``field`` or an ``errors[].loc``)


def _resolve(schema: dict[str, Any], doc: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        schema = doc["components"]["schemas"][name]
    for key in ("anyOf", "oneOf"):
        if key in schema:
            options = [_resolve(s, doc) for s in schema[key] if s.get("type") != "null"]
            if len(options) == 1:
                return {**options[0], **{k: v for k, v in schema.items() if k != key}}
            return {**schema, "_options": options}
    return schema


def body_schema(app: FastAPI, method: str, path: str) -> dict[str, Any] | None:
    doc = app.openapi()
    op = doc["paths"][path][method.lower()]
    content = op.get("requestBody", {}).get("content", {})
    schema = content.get("application/json", {}).get("schema")
    return _resolve(schema, doc) if schema else None


def _types(schema: dict[str, Any]) -> set[str]:
    if "_options" in schema:
        return {t for s in schema["_options"] for t in _types(s)}
    if "enum" in schema or "const" in schema:
        return {"enum"}
    t = schema.get("type")
    return {t} if isinstance(t, str) else set(t or [])


def wrong_value(schema: dict[str, Any]) -> Any:
    """A JSON value no schema of these types accepts."""
    types = _types(schema)
    if types & {"string", "enum"}:
        return {"not": "a string"} if "object" not in types else 12.5
    if types & {"integer", "number", "boolean"}:
        return {"not": "a number"}
    if "array" in types:
        return {"not": "a list"} if "object" not in types else "x"
    if "object" in types:
        return ["not", "an", "object"]
    return {"unexpected": ["value"]} if types else None


def _limit(app: FastAPI, path: str) -> int:
    from backend.main import _route_body_limits
    from backend.routers import API_PREFIX, ROUTERS

    url = path
    for pattern, limit in _route_body_limits(ROUTERS, API_PREFIX):
        if pattern.match(url):
            return limit
    return int(app.state.settings.max_body_bytes)


def _chunks(total: int) -> Iterator[bytes]:
    yield b'{"padding": "'
    sent = 13
    while sent < total:
        piece = b"x" * min(65536, total - sent)
        sent += len(piece)
        yield piece
    yield b'"}'


def variants(app: FastAPI, method: str, path: str, url: str, exhaustive: bool) -> list[Variant]:
    limit = _limit(app, url)
    out = [
        Variant("over the body limit", b'{"x": "' + b"y" * (limit + 1) + b'"}', (413,), None),
        Variant("malformed JSON", b'{"a": ', (400,), "body"),
        Variant("trailing garbage", b'{"a": 1} {"b": 2}', (400,), "body"),
        Variant("invalid UTF-8", b'{"a": "\xff\xfe"}', (400,), "body"),
        Variant("nested 5000 deep", b"[" * 5000 + b"]" * 5000, (400,), "body"),
        Variant("an array", b"[1, 2, 3]", (422,), "body"),
        Variant("a string", b'"just a string"', (422,), "body"),
    ]
    if exhaustive:
        out.append(Variant("chunked, over the limit", _chunks(limit + 10), (413,), None))
    schema = body_schema(app, method, path) or {}
    props: dict[str, Any] = schema.get("properties", {})
    doc = app.openapi()
    if props or schema.get("type") == "object":
        for extra in ("clinic_id", "id", "created_at", "__proto__"):
            if extra not in props:
                out.append(Variant(f"unknown field {extra}", json.dumps(
                    {extra: "00000000-0000-0000-0000-000000000000"}).encode(), (422,),
                    f"body.{extra}"))
    for field, raw in props.items():
        fs = _resolve(raw, doc)
        loc = f"body.{field}"
        out.append(Variant(f"{field}: wrong type", json.dumps({field: wrong_value(fs)}).encode(),
                           (422,), loc))
        if not exhaustive:
            continue
        types = _types(fs)
        if types & {"number", "integer"}:
            for lit in ("NaN", "Infinity", "-Infinity", "1e999"):
                out.append(Variant(f"{field}: {lit}", f'{{"{field}": {lit}}}'.encode(),
                                   (400, 422), loc))
        if types == {"string"} and not fs.get("format") and not fs.get("pattern"):
            n = int(fs.get("maxLength", 300_000 - 1)) + 1
            out.append(Variant(f"{field}: {n} characters", json.dumps({field: "a" * n}).encode(),
                               (422,), loc))
            if "password" in field or (method, path, field) in KNOWN_CONTROL_CHARS:
                continue  # a password may hold any character; known issues: see below
            for name, value in (("NUL", "a\x00b"), ("ANSI escape", "a\x1b[2Jb"),
                                ("bidi override", "abc\u202edef")):
                out.append(Variant(f"{field}: {name}", json.dumps({field: value}).encode(),
                                   (422,), loc))
    return out


KNOWN_CONTROL_CHARS: set[tuple[str, str, str]] = set()
"""String fields known to accept control characters (each would have an xfail test below)."""


def _names(body: dict[str, Any], loc: str) -> bool:
    locs = [str(body.get("field") or "")] + [str(e.get("loc", "")) for e in body.get("errors", [])]
    return any(x == loc or x.startswith(loc + ".") for x in locs)


def _run(app: FastAPI, world: Any, clients: Any, exhaustive: bool) -> None:
    _, ctx = registry_and_samples(app, world, clients)
    ops = [op for op in all_operations(app) if op.has_body]
    assert len(ops) > 30, len(ops)
    c = clients.a_admin
    before = fingerprint(app, skip=("login_attempts",))
    bad: list[str] = []
    tried: Counter[int] = Counter()
    for op in ops:
        url = real_url(op, ctx)
        for v in variants(app, op.method, op.path, url, exhaustive):
            r = c.request(op.method, url, content=v.content,
                          headers={"content-type": "application/json"})
            tried[r.status_code] += 1
            what = f"{op.method} {op.path} [{v.name}]"
            if r.status_code >= 500 or r.status_code not in v.statuses:
                bad.append(f"{what}: {r.status_code} (want {v.statuses}) {r.text[:200]}")
            elif not is_problem(r):
                bad.append(f"{what}: not problem+json")
            elif v.names and not _names(r.json(), v.names):
                bad.append(f"{what}: the problem does not name {v.names}: {r.text[:200]}")
    assert c.get("/api/v1/auth/me").status_code == 200  # the server and the session survived
    assert not bad, f"{len(bad)} of {sum(tried.values())} bad inputs mishandled:\n" + "\n".join(
        bad[:60])
    changed = changed_tables(before, fingerprint(app, skip=("login_attempts",)))
    assert not changed, f"bad input wrote to {changed}"
    print(f"malformed input: {sum(tried.values())} variants on {len(ops)} JSON operations, "
          f"statuses {dict(sorted(tried.items()))}, nothing written")


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_bad_input_on_every_json_endpoint(app: FastAPI, world: Any, clients: Any) -> None:
    _run(app, world, clients, exhaustive=False)


@pytest.mark.slow
def test_bad_input_on_every_json_endpoint_every_field(
        app: FastAPI, world: Any, clients: Any) -> None:
    _run(app, world, clients, exhaustive=True)


@pytest.mark.parametrize("email", ["a\x00b@clinic-a.example", "admin\x1b[2J@clinic-a.example"])
def test_login_email_with_control_characters_is_refused(app: FastAPI, email: str) -> None:
    from backend_testkit import make_client

    r = make_client(app).post("/api/v1/auth/login",
                              json={"email": email, "password": "wrong-password-12"})
    assert r.status_code == 422 and _names(r.json(), "body.email"), (r.status_code, r.text)
