"""Helpers shared by the backend tests (import them from here, not from ``conftest``: several
test directories have a ``conftest.py`` and the name is ambiguous)."""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, inspect, text

from backend.core.security import CSRF_COOKIE, SCOPES
from backend.core.settings import Settings

PG_ENV = "PNEUMARM_TEST_POSTGRES_URL"
PASSWORD = "correct-horse-battery-staple"


def _truncate_all(url: str) -> None:
    eng = create_engine(url)
    with eng.begin() as conn:
        tables = [t for t in inspect(conn).get_table_names() if t != "alembic_version"]
        if tables:
            conn.execute(text("TRUNCATE " + ", ".join(f'"{t}"' for t in tables) + " CASCADE"))
    eng.dispose()


def test_settings(data_dir: Path, database_url: str | None = None, **overrides: Any) -> Settings:
    """Settings for tests: dev mode, cheap argon2, no auto-migration, generous IP limit."""
    values: dict[str, Any] = {
        "mode": "dev",
        "data_dir": data_dir,
        "database_url": database_url,
        "argon2_time_cost": 1,
        "argon2_memory_kib": 64,
        "auto_migrate": False,
        "login_ip_per_minute": 10_000,
    }
    values.update(overrides)
    return Settings(**values)


test_settings.__test__ = False  # type: ignore[attr-defined]


@dataclass
class Person:
    id: uuid.UUID
    email: str
    role: str


@dataclass
class ClinicWorld:
    name: str
    id: uuid.UUID
    admin: Person
    therapist: Person
    api_key: str
    api_key_id: uuid.UUID


@dataclass
class World:
    a: ClinicWorld
    b: ClinicWorld


def make_clinic(app: FastAPI, name: str, tag: str) -> ClinicWorld:
    from backend.api_keys.service import create_api_key
    from backend.users.schemas import UserCreate
    from backend.users.service import create_user, get_or_create_clinic

    with app.state.db.writer() as s:
        clinic = get_or_create_clinic(s, name)
        people = {}
        for role in ("admin", "therapist"):
            email = f"{role}.{tag}@clinic-{tag}.example"
            user = create_user(
                s,
                app.state.hasher,
                clinic.id,
                UserCreate(
                    email=email,
                    full_name=f"{role.title()} {tag.upper()}",
                    role=role,
                    password=PASSWORD,
                ),
            )
            people[role] = Person(user.id, email, role)
        key_row, key = create_api_key(s, clinic.id, f"integration {tag}", sorted(SCOPES))
        s.commit()
        return ClinicWorld(name, clinic.id, people["admin"], people["therapist"], key, key_row.id)


class ApiClient(TestClient):
    """A TestClient that remembers who it is (``who``) and sends the CSRF header after login."""

    who: str = "anonymous"

    def login(self, email: str, password: str = PASSWORD) -> dict[str, Any]:
        r = self.post("/api/v1/auth/login", json={"email": email, "password": password})
        assert r.status_code == 200, r.text
        self.headers["X-CSRF-Token"] = self.cookies[CSRF_COOKIE]
        body: dict[str, Any] = r.json()
        return body


def make_client(app: FastAPI, who: str = "anonymous") -> ApiClient:
    c = ApiClient(app, raise_server_exceptions=False)
    c.who = who
    return c


@dataclass
class Clients:
    anon: ApiClient
    a_admin: ApiClient
    a_therapist: ApiClient
    a_key: ApiClient
    b_admin: ApiClient
    b_therapist: ApiClient
    b_key: ApiClient

    def of_clinic(self, tag: str) -> list[ApiClient]:
        return [getattr(self, f"{tag}_{r}") for r in ("admin", "therapist", "key")]
