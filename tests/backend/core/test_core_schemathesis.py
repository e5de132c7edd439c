"""Schemathesis over the whole OpenAPI document (part B's operations included automatically):
valid and invalid generated requests, logged in as clinic A's admin, must never get a 5xx and
every answer must match its documented schema, status and content type."""

from __future__ import annotations

import shutil
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from backend_testkit import make_client, make_clinic, test_settings
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

MAX_EXAMPLES = {GenerationMode.POSITIVE: 5, GenerationMode.NEGATIVE: 3}
EXCLUDED = {("POST", "/api/v1/auth/logout")}  # would end the session the run logs in with
CHECKS = [
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
    content_type_conformance,
]


@pytest.fixture(
    scope="module", params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]
)
def fuzz_app(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, sqlite_template: Path
) -> Iterator[Any]:
    from backend.main import create_app

    d = tmp_path_factory.mktemp("fuzz")
    if request.param == "sqlite":
        shutil.copyfile(sqlite_template, d / "fuzz.db")
        url = f"sqlite:///{d / 'fuzz.db'}"
    else:
        from backend_testkit import _truncate_all

        url = request.getfixturevalue("postgres_url")
        _truncate_all(url)
    app = create_app(test_settings(d / "data", url))
    yield app
    app.state.db.dispose()


def test_no_server_errors_and_no_schema_violations(fuzz_app: Any) -> None:
    clinic = make_clinic(fuzz_app, "Fuzz Clinic", "fz")
    client = make_client(fuzz_app)
    client.login(clinic.admin.email)
    headers = {
        "Cookie": "; ".join(f"{k}={v}" for k, v in client.cookies.items()),
        "X-CSRF-Token": client.headers["X-CSRF-Token"],
    }
    schema = schemathesis.openapi.from_asgi("/openapi.json", fuzz_app)
    failures: list[str] = []
    ran = 0
    for result in schema.get_all_operations():
        op = result.ok()
        if (op.method.upper(), op.path) in EXCLUDED:
            continue
        for mode, n in MAX_EXAMPLES.items():

            @given(case=op.as_strategy(generation_mode=mode))
            @settings(
                max_examples=n,
                deadline=None,
                database=None,
                derandomize=True,
                suppress_health_check=list(HealthCheck),
            )
            def run(case: Any) -> None:
                case.call_and_validate(headers=headers, checks=CHECKS)

            try:
                run()
                ran += 1
            except Unsatisfiable:  # nothing to make invalid (no parameters, no body)
                assert mode == GenerationMode.NEGATIVE, (op.method, op.path)
            except Exception as exc:  # collect every operation's failure, then report all
                text = "".join(traceback.format_exception_only(type(exc), exc))
                failures.append(f"{op.method.upper()} {op.path} [{mode}]: {text[:1500]}")
    assert ran > 20, f"only {ran} operation runs"
    assert not failures, "\n\n".join(failures)
    assert client.get("/api/v1/auth/me").status_code == 200  # the session survived the run
