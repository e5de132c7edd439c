"""Helpers of the attack suite (issue 9, "Attack"): the principals, the expectation table of the
authorisation matrix, database fingerprints ("nothing written") and audit look-ups.

The route list always comes from the app (``backend_walker.operations``: the OpenAPI document),
so a new endpoint is walked at once and fails :func:`missing_expectations` until it is given a
row in :data:`EXPECT`.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import json
import uuid
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from backend_testkit import ApiClient, make_client
from backend_walker import Operation, SampleContext, fill, load_registry, operations
from fastapi import FastAPI
from sqlalchemy import inspect, select, text, update

from backend.core.security import CSRF_COOKIE, SCOPES, SESSION_COOKIE
from backend.models import AuditLog

PROBLEM = "application/problem+json"
SECURITY_ACTION = "security.denied"

# --- the expectation table -------------------------------------------------------------------
# What a route needs: "public" (nobody is refused), "any" (any authenticated principal: user or
# API key), "user" (a logged-in user of any role; API keys 403), "admin" (a logged-in admin),
# "scope:<s>" (users pass; API keys need scope <s>), "admin_or_robot" (an admin user, or a
# robot's own token: telemetry upload).

_R, _W = "scope:read:", "scope:write:"
EXPECT: dict[tuple[str, str], str] = {
    ("GET", "/healthz"): "public",
    ("GET", "/readyz"): "public",
    ("GET", "/metrics"): "public",
    ("POST", "/api/v1/auth/login"): "public",
    ("POST", "/api/v1/auth/logout"): "any",
    ("GET", "/api/v1/auth/me"): "any",
    ("GET", "/api/v1/users"): "admin",
    ("POST", "/api/v1/users"): "admin",
    ("GET", "/api/v1/users/{user_id}"): "admin",
    ("PATCH", "/api/v1/users/{user_id}"): "admin",
    ("GET", "/api/v1/api-keys"): "admin",
    ("POST", "/api/v1/api-keys"): "admin",
    ("GET", "/api/v1/api-keys/{key_id}"): "admin",
    ("DELETE", "/api/v1/api-keys/{key_id}"): "admin",
    ("GET", "/api/v1/robots"): _R + "robots",
    ("POST", "/api/v1/robots"): "admin",
    ("GET", "/api/v1/robots/{robot_id}"): _R + "robots",
    ("PATCH", "/api/v1/robots/{robot_id}"): "admin",
    ("POST", "/api/v1/robots/{robot_id}/token"): "admin",
    ("GET", "/api/v1/audit"): "admin",
    ("GET", "/api/v1/patients"): _R + "patients",
    ("POST", "/api/v1/patients"): _W + "patients",
    ("GET", "/api/v1/patients/{patient_id}"): _R + "patients",
    ("PATCH", "/api/v1/patients/{patient_id}"): _W + "patients",
    ("DELETE", "/api/v1/patients/{patient_id}"): _W + "patients",
    ("GET", "/api/v1/exercises"): _R + "exercises",
    ("POST", "/api/v1/exercises"): _W + "exercises",
    ("GET", "/api/v1/exercises/{exercise_id}"): _R + "exercises",
    ("PATCH", "/api/v1/exercises/{exercise_id}"): _W + "exercises",
    ("DELETE", "/api/v1/exercises/{exercise_id}"): _W + "exercises",
    ("GET", "/api/v1/exercises/{exercise_id}/versions"): _R + "exercises",
    ("GET", "/api/v1/exercises/{exercise_id}/versions/{version}"): _R + "exercises",
    ("POST", "/api/v1/exercises/preview"): _R + "exercises",
    ("GET", "/api/v1/plans"): _R + "plans",
    ("POST", "/api/v1/plans"): _W + "plans",
    ("GET", "/api/v1/plans/{plan_id}"): _R + "plans",
    ("PATCH", "/api/v1/plans/{plan_id}"): _W + "plans",
    ("DELETE", "/api/v1/plans/{plan_id}"): _W + "plans",
    ("GET", "/api/v1/sessions"): _R + "sessions",
    ("POST", "/api/v1/sessions"): _W + "sessions",
    ("GET", "/api/v1/sessions/{session_id}"): _R + "sessions",
    ("PATCH", "/api/v1/sessions/{session_id}"): _W + "sessions",
    ("DELETE", "/api/v1/sessions/{session_id}"): _W + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/start"): _W + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/pause"): _W + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/resume"): _W + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/complete"): _W + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/stop"): _W + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/estop"): _W + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/abort"): _W + "sessions",
    ("GET", "/api/v1/sessions/{session_id}/events"): _R + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/events"): _W + "sessions",
    ("GET", "/api/v1/telemetry/channels"): _R + "sessions",
    ("POST", "/api/v1/sessions/{session_id}/telemetry"): "admin_or_robot",
    ("GET", "/api/v1/sessions/{session_id}/telemetry"): _R + "sessions",
    ("GET", "/api/v1/sessions/{session_id}/telemetry/stats"): _R + "sessions",
    ("GET", "/api/v1/assessments"): _R + "assessments",
    ("POST", "/api/v1/assessments"): _W + "assessments",
    ("GET", "/api/v1/assessments/{assessment_id}"): _R + "assessments",
    ("PATCH", "/api/v1/assessments/{assessment_id}"): _W + "assessments",
    ("DELETE", "/api/v1/assessments/{assessment_id}"): _W + "assessments",
    ("POST", "/api/v1/assessments/{assessment_id}/apply-rom"): "user",
    ("POST", "/api/v1/robots/{robot_id}/estop"): _W + "sessions",
    ("POST", "/api/v1/robots/{robot_id}/rearm"): _W + "sessions",
    ("GET", "/api/v1/robots/{robot_id}/link"): _R + "robots",
    ("POST", "/api/v1/sessions/{session_id}/arm"): _W + "sessions",
    ("GET", "/api/v1/robots/{robot_id}/viewer/"): "user",
    ("GET", "/api/v1/robots/{robot_id}/viewer/state"): "user",
    ("POST", "/api/v1/robots/{robot_id}/viewer/preview"): "user",
    ("POST", "/api/v1/robots/{robot_id}/viewer/replay"): "user",
    ("GET", "/api/v1/robots/{robot_id}/viewer/playback"): "user",
    ("POST", "/api/v1/robots/{robot_id}/viewer/playback"): "user",
    ("PUT", "/api/v1/robots/{robot_id}/viewer/patient"): "user",
    ("GET", "/api/v1/sessions/{session_id}/report.json"): _R + "reports",
    ("GET", "/api/v1/sessions/{session_id}/report.html"): _R + "reports",
    ("GET", "/api/v1/sessions/{session_id}/report.pdf"): _R + "reports",
    ("GET", "/api/v1/sessions/{session_id}/analysis"): _R + "reports",
    ("POST", "/api/v1/sessions/{session_id}/analyse"): _W + "sessions",
    ("GET", "/api/v1/patients/{patient_id}/report.json"): _R + "reports",
    ("GET", "/api/v1/patients/{patient_id}/report.html"): _R + "reports",
    ("GET", "/api/v1/patients/{patient_id}/report.pdf"): _R + "reports",
    ("GET", "/api/v1/sessions/{session_id}/telemetry.csv"): _R + "reports",
    ("GET", "/api/v1/sessions/{session_id}/telemetry.parquet"): _R + "reports",
    ("GET", "/api/v1/patients/{patient_id}/fhir"): _R + "reports",
    ("GET", "/api/v1/fhir/CodeSystem/pneumarm-metrics"): "any",  # reference data
    ("GET", "/api/v1/reports/standard-tests"): "any",  # reference data
    ("POST", "/api/v1/sessions/{session_id}/rom-assessment"): _W + "assessments",
    ("GET", "/api/v1/webhooks"): "admin",
    ("POST", "/api/v1/webhooks"): "admin",
    ("GET", "/api/v1/webhooks/{endpoint_id}"): "admin",
    ("PATCH", "/api/v1/webhooks/{endpoint_id}"): "admin",
    ("DELETE", "/api/v1/webhooks/{endpoint_id}"): "admin",
    ("POST", "/api/v1/webhooks/{endpoint_id}/rotate-secret"): "admin",
    ("POST", "/api/v1/webhooks/{endpoint_id}/ping"): "admin",
    ("GET", "/api/v1/webhooks/{endpoint_id}/deliveries"): "admin",
    ("POST", "/api/v1/webhooks/{endpoint_id}/deliveries/{delivery_id}/redeliver"): "admin",
    ("GET", "/api/v1/designer/workspace"): _R + "exercises",
}


def all_operations(app: FastAPI) -> list[Operation]:
    """Every HTTP operation of the app (``/api/v1`` and the probes at the root)."""
    return operations(app, prefix="/")


def missing_expectations(app: FastAPI) -> tuple[list[str], list[str]]:
    """(routes of the app without a row in EXPECT, rows of EXPECT the app no longer has)."""
    have = {(op.method, op.path) for op in all_operations(app)}
    missing = sorted(f"{m} {p}" for m, p in have - set(EXPECT))
    stale = sorted(f"{m} {p}" for m, p in set(EXPECT) - have)
    return missing, stale


# --- principals --------------------------------------------------------------------------------


@dataclass
class Who:
    """One principal of the matrix: its client, clinic ("a", "b" or None), kind and scopes."""

    name: str
    client: ApiClient
    clinic: str | None
    kind: str  # anonymous | invalid | user | api_key | robot
    role: str | None = None
    scopes: frozenset[str] = frozenset()


def _cookie_client(app: FastAPI, name: str, token: str, csrf: str = "x" * 64) -> ApiClient:
    c = make_client(app, name)
    c.cookies.set(SESSION_COOKIE, token, domain="testserver.local", path="/")
    c.cookies.set(CSRF_COOKIE, csrf, domain="testserver.local", path="/")
    c.headers["X-CSRF-Token"] = csrf
    return c


def expired_cookie_client(app: FastAPI, email: str) -> ApiClient:
    """A client holding a real session cookie whose session has expired server-side."""
    from backend.models import LoginSession

    c = make_client(app, "expired_cookie")
    c.login(email)
    with app.state.db.writer() as s:
        past = dt.datetime.now(dt.UTC) - dt.timedelta(hours=1)
        s.execute(update(LoginSession).values(expires_at=past).where(
            LoginSession.token_hash == _token_hash(c.cookies[SESSION_COOKIE])))
        s.commit()
    return c


def _token_hash(token: str) -> str:
    from backend.core.security import hash_token

    return hash_token(token)


def make_key(app: FastAPI, clinic_id: uuid.UUID, name: str, scopes: Iterable[str]) -> tuple[
        uuid.UUID, str]:
    from backend.api_keys.service import create_api_key

    with app.state.db.writer() as s:
        row, key = create_api_key(s, clinic_id, name, sorted(scopes))
        s.commit()
        return row.id, key


def bearer_client(app: FastAPI, name: str, credential: str) -> ApiClient:
    c = make_client(app, name)
    c.headers["Authorization"] = f"Bearer {credential}"
    return c


def principals(app: FastAPI, world: Any, clients: Any, *, per_scope: bool) -> list[Who]:
    """The matrix's principals. ``per_scope`` adds one API key of clinic A per scope."""
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot

    everything = frozenset(SCOPES)
    out = [
        Who("anonymous", clients.anon, None, "anonymous"),
        Who("garbage_cookie", _cookie_client(app, "garbage_cookie", "garbage"), None, "invalid"),
        Who("expired_cookie", expired_cookie_client(app, world.a.therapist.email), None,
            "invalid"),
        Who("a_therapist", clients.a_therapist, "a", "user", "therapist", everything),
        Who("a_admin", clients.a_admin, "a", "user", "admin", everything),
        Who("b_therapist", clients.b_therapist, "b", "user", "therapist", everything),
        Who("b_admin", clients.b_admin, "b", "user", "admin", everything),
        Who("a_key", clients.a_key, "a", "api_key", None, everything),
        Who("b_key", clients.b_key, "b", "api_key", None, everything),
    ]
    kid, key = make_key(app, world.a.id, "revoked in the attack suite", SCOPES)
    r = clients.a_admin.delete(f"/api/v1/api-keys/{kid}")
    assert r.status_code in (200, 204), r.text
    out.append(Who("a_key_revoked", bearer_client(app, "a_key_revoked", key), None, "invalid"))
    with app.state.db.writer() as s:
        _, token = create_robot(s, world.a.id, RobotCreate(serial="A-ATK-ROBOT"))
        s.commit()
    out.append(Who("a_robot_token", bearer_client(app, "a_robot_token", token), "a", "robot"))
    if per_scope:
        for scope in sorted(SCOPES):
            _, k = make_key(app, world.a.id, f"only {scope}", [scope])
            name = "a_key[" + scope + "]"
            out.append(Who(name, bearer_client(app, name, k), "a", "api_key", None,
                           frozenset({scope})))
    return out


# --- expected answers --------------------------------------------------------------------------


def allowed(who: Who, need: str) -> bool:
    """Whether ``who`` passes ``need`` (ignoring which clinic owns the object)."""
    if need == "public":
        return True
    if who.kind in ("anonymous", "invalid"):
        return False
    if need == "admin_or_robot":
        return who.kind == "robot" or (who.kind == "user" and who.role == "admin")
    if who.kind == "robot":  # a robot token is a credential for the robot link only
        return False
    if need == "any":
        return True
    if need == "user":
        return who.kind == "user"
    if need == "admin":
        return who.kind == "user" and who.role == "admin"
    if need.startswith("scope:"):
        return who.kind == "user" or need[len("scope:"):] in who.scopes
    raise ValueError(f"unknown requirement {need!r}")


def expected(who: Who, need: str, op: Operation) -> str:
    """The status class ``who`` must get on ``op`` with clinic A's objects: ``ok`` (passed the
    authorisation), ``401``, ``403`` or ``404`` (another clinic's object: never 403 for an
    object that exists, and the same answer as for an id that does not)."""
    if need == "public":
        return "ok"
    if who.kind in ("anonymous", "invalid"):
        return "401"
    if who.kind == "robot" and need != "admin_or_robot":
        return "401"
    if not allowed(who, need):
        return "403"
    if op.params and who.clinic != "a":
        return "404"
    return "ok"


# --- requests ------------------------------------------------------------------------------------

NOT_AN_OBJECT = "not an object"  # a JSON body no route accepts: 422 after the auth checks


def registry_and_samples(app: FastAPI, world: Any, clients: Any) -> tuple[Any, SampleContext]:
    reg = load_registry()
    ctx = SampleContext(app, world, clients, reg)
    for op in all_operations(app):
        for p in op.params:
            ctx.need(p)
    return reg, ctx


def real_url(op: Operation, ctx: SampleContext) -> str:
    return fill(op.path, {p: ctx.samples[p].id for p in op.params})


def phantom_url(op: Operation) -> str:
    """``op``'s path with ids that exist nowhere (a version number for ``{version}``)."""
    return fill(op.path, {p: ("999" if p == "version" else str(uuid.uuid4())) for p in op.params})


def valid_body(reg: Any, ctx: SampleContext, op: Operation) -> Any:
    body = reg.bodies.get((op.method, op.path), ATK_BODIES.get((op.method, op.path), {}))
    return body(ctx) if callable(body) else body


def _circle() -> Any:
    from clinical_factories import CIRCLE_SPEC

    return CIRCLE_SPEC


ATK_BODIES: dict[tuple[str, str], Any] = {
    ("POST", "/api/v1/robots/{robot_id}/viewer/preview"): lambda ctx: {"spec": _circle()},
    ("POST", "/api/v1/robots/{robot_id}/viewer/replay"): {"session_id": str(uuid.uuid4())},
    ("POST", "/api/v1/robots/{robot_id}/viewer/playback"): {"action": "pause"},
    ("PUT", "/api/v1/robots/{robot_id}/viewer/patient"): {"patient_id": str(uuid.uuid4())},
}
"""Valid bodies the tenant walker's registries lack (so clinic B reaches the object lookup)."""


# --- "nothing written" ----------------------------------------------------------------------------

VOLATILE: dict[str, set[str] | None] = {
    "audit_log": None,  # reads and denials are audited: that is the point
    "login_sessions": {"last_seen_at"},
    "api_keys": {"last_used_at"},
    # the delivery worker retries the sample's ping in the background: count the rows only
    "webhook_deliveries": {"*"},
}


def fingerprint(app: FastAPI, skip: Iterable[str] = ()) -> dict[str, tuple[int, str]]:
    """Per table: (row count, SHA-256 of every row), volatile columns left out."""
    skipped = set(skip)
    out: dict[str, tuple[int, str]] = {}
    engine = app.state.db.engine if hasattr(app.state.db, "engine") else None
    assert engine is not None, "Database has no .engine"
    with engine.connect() as conn:
        for table in sorted(inspect(conn).get_table_names()):
            if table == "alembic_version" or table in skipped:
                continue
            vol = VOLATILE.get(table, set())
            if vol is None:
                continue
            cols = [c["name"] for c in inspect(conn).get_columns(table)
                    if c["name"] not in vol and "*" not in vol] or ["1"]
            listed = ", ".join(c if c == "1" else f'"{c}"' for c in cols)
            q = f'SELECT {listed} FROM "{table}"'
            rows = sorted(json.dumps([str(v) for v in row]) for row in conn.execute(text(q)))
            out[table] = (len(rows), hashlib.sha256("\n".join(rows).encode()).hexdigest())
    return out


def changed_tables(before: dict[str, tuple[int, str]], after: dict[str, tuple[int, str]]) -> list[
        str]:
    return sorted(t for t in set(before) | set(after) if before.get(t) != after.get(t))


# --- audit ---------------------------------------------------------------------------------


def audit_entries(app: FastAPI, action: str | None = None) -> list[AuditLog]:
    with app.state.db.reader() as s:
        q = select(AuditLog)
        if action:
            q = q.where(AuditLog.action == action)
        return list(s.scalars(q).all())


def denial_keys(app: FastAPI) -> set[tuple[str, str, int]]:
    """(method, route template, status) of every ``security.denied`` entry."""
    out = set()
    for e in audit_entries(app, SECURITY_ACTION):
        d = e.detail or {}
        out.add((str(d.get("method")), str(d.get("route")), int(d.get("status", 0))))
    return out


@contextlib.contextmanager
def shared_portal(clients: Iterable[Any]) -> Iterator[None]:
    """One event-loop thread for many TestClient requests (a TestClient outside ``with`` starts
    one per request, ~20 ms each); the app's lifespan is not run again."""
    import anyio.from_thread

    group = list(clients)
    with anyio.from_thread.start_blocking_portal(backend="asyncio") as portal:
        for c in group:
            c.portal = portal
        try:
            yield
        finally:
            for c in group:
                c.portal = None


def is_problem(r: Any) -> bool:
    return str(r.headers.get("content-type", "")).startswith(PROBLEM)


def status_class(status: int) -> str:
    if 200 <= status < 300:
        return "2xx"
    return str(status)
