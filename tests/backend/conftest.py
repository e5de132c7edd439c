"""Shared fixtures for the console-server tests.

Databases
- ``db_url``: a fresh, fully migrated database per test. Parametrised over ``sqlite`` (a copy of
  a template migrated once per session) and ``postgres`` (marked ``postgres``; one fresh
  database per test session on ``PNEUMARM_TEST_POSTGRES_URL``, tables truncated per test; skipped
  only when that variable is absent). Every test that uses the app runs on both.
- ``settings`` / ``app``: :func:`backend.main.create_app` on that database (dev mode, cheap
  argon2, generous login rate limit, no auto-migration since the database is migrated).
- ``db_session``: a write session on the app's database; commit explicitly.

People
- ``world``: clinics A and B, each with an admin, a therapist and an API key holding every scope
  (:class:`World`, :class:`ClinicWorld`).
- ``clients``: logged-in :class:`ApiClient` per role and clinic (CSRF header set), API-key
  clients, and ``anon``: ``clients.a_admin``, ``clients.a_therapist``, ``clients.a_key``,
  ``clients.b_admin``, ``clients.b_therapist``, ``clients.b_key``, ``clients.anon``.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from backend_testkit import (  # noqa: F401  (re-exported for older imports)
    PASSWORD,
    PG_ENV,
    ApiClient,
    Clients,
    ClinicWorld,
    Person,
    World,
    _truncate_all,
    make_client,
    make_clinic,
    test_settings,
)
from fastapi import FastAPI
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

from backend.core.migrate import upgrade
from backend.core.settings import Settings

# --- databases -------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("dbtemplate") / "template.db"
    upgrade(f"sqlite:///{path}")
    return path


@pytest.fixture(scope="session")
def postgres_url() -> Iterator[str]:
    """A fresh database for this test session (and xdist worker), migrated; dropped at the end."""
    base = os.environ.get(PG_ENV)
    if not base:
        pytest.skip(f"{PG_ENV} is not set")
    url = make_url(base)
    name = f"pneumarm_t_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    # the maintenance database, so the URL's own database need not exist
    admin = create_engine(url.set(database="postgres"), isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    test_url = url.set(database=name).render_as_string(hide_password=False)
    upgrade(test_url)
    yield test_url
    with admin.connect() as conn:
        conn.execute(
            text(
                "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                "WHERE datname = :n AND pid <> pg_backend_pid()"
            ),
            {"n": name},
        )
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
    admin.dispose()


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest, tmp_path: Path, sqlite_template: Path) -> str:
    if request.param == "sqlite":
        path = tmp_path / "pneumarm.db"
        shutil.copyfile(sqlite_template, path)
        return f"sqlite:///{path}"
    url: str = request.getfixturevalue("postgres_url")
    _truncate_all(url)
    return url


@pytest.fixture
def settings(tmp_path: Path, db_url: str) -> Settings:
    return test_settings(tmp_path / "data", db_url)


@pytest.fixture
def app(settings: Settings) -> Iterator[FastAPI]:
    from backend.main import create_app

    application = create_app(settings)
    yield application
    application.state.db.dispose()


@pytest.fixture
def db_session(app: FastAPI) -> Iterator[Session]:
    session: Session = app.state.db.writer()
    try:
        yield session
    finally:
        session.rollback()
        session.close()


# --- people ----------------------------------------------------------------------------------


@pytest.fixture
def world(app: FastAPI) -> World:
    return World(a=make_clinic(app, "Clinic A", "a"), b=make_clinic(app, "Clinic B", "b"))


@pytest.fixture
def clients(app: FastAPI, world: World) -> Iterator[Clients]:
    made: dict[str, ApiClient] = {"anon": make_client(app)}
    for tag, cw in (("a", world.a), ("b", world.b)):
        for role in ("admin", "therapist"):
            c = make_client(app, f"{tag}_{role}")
            c.login(getattr(cw, role).email)
            made[f"{tag}_{role}"] = c
        k = make_client(app, f"{tag}_key")
        k.headers["Authorization"] = f"Bearer {cw.api_key}"
        made[f"{tag}_key"] = k
    yield Clients(**made)
    for c in made.values():
        c.close()
