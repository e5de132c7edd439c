"""No patient data and no secrets in the logs: a full create/read/update run over every
registered sample (patients included) with every log record captured at DEBUG."""

from __future__ import annotations

import logging
from typing import Any

import pytest
from backend_testkit import PASSWORD
from backend_walker import SampleContext, fill, load_registry, operations
from fastapi import FastAPI

from backend.core.logging import RedactingFilter, redact
from backend.core.security import SESSION_COOKIE


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)  # logging is DB-independent
def test_full_crud_run_logs_no_patient_data_or_secrets(
    app: FastAPI, world: Any, clients: Any, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.DEBUG)
    reg = load_registry()
    ctx = SampleContext(app, world, clients, reg)
    ops = [op for op in operations(app) if (op.method, op.path) not in reg.skip]
    for op in ops:  # create (through the samples: patients, sessions, ...)
        for p in op.params:
            ctx.need(p)
    ids = {p: s.id for p, s in ctx.samples.items()}
    for op in ops:  # read everything, update what has a registered body, also as clinic B
        url = fill(op.path, ids)
        if op.method == "GET":
            for c in (clients.a_admin, clients.a_key, clients.b_admin):
                c.get(url, params={"search": "Asecretfamily"} if not op.params else None)
        body = reg.bodies.get((op.method, op.path))
        if body is not None:
            clients.a_admin.request(op.method, url, json=body(ctx) if callable(body) else body)
    r = clients.a_admin.get(f"/api/v1/nope/{'Asecretfamily'}")
    assert r.status_code == 404
    secrets = {
        world.a.api_key,
        world.b.api_key,
        PASSWORD,
        clients.a_admin.cookies[SESSION_COOKIE],
        clients.a_admin.headers["X-CSRF-Token"],
    }
    patient_markers = {m for s in ctx.samples.values() for m in s.markers}
    assert any("Asecret" in m for m in patient_markers), "no patient sample registered?"
    text = caplog.text + "\n".join(r.getMessage() for r in caplog.records)
    assert len(caplog.records) > 20  # the run did log (access lines)
    for m in patient_markers | secrets:
        assert m not in text, f"{m!r} appeared in the logs"


def test_redaction_of_credentials() -> None:
    line = (
        "Authorization: Bearer pk_0123abcd_SeCrEt-value password='hunter2-hunter2' "
        "cookie pneumarm_session=abc.def token rt_" + "a" * 32 + "_XyZ "
        "$argon2id$v=19$m=65536,t=3,p=1$c2FsdA$aGFzaA"
    )
    out = redact(line)
    for secret in ("SeCrEt-value", "hunter2", "abc.def", "_XyZ", "aGFzaA"):
        assert secret not in out, out
    rec = logging.LogRecord("pneumarm.x", logging.INFO, __file__, 1, "key %s", ("pk_a1_zz",), None)
    RedactingFilter().filter(rec)
    assert "zz" not in rec.getMessage()
