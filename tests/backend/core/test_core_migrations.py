"""Migrations run on a fresh SQLite and PostgreSQL database and match the models."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text

import backend.models
from backend.core.db import make_engine
from backend.core.migrate import current_heads, script_heads, upgrade


def test_fresh_sqlite_upgrade_reaches_head_and_matches_models(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    assert current_heads(url) == set()
    upgrade(url)
    assert current_heads(url) == script_heads()
    engine = make_engine(url)
    with engine.connect() as conn:
        tables = set(inspect(conn).get_table_names())
        assert set(backend.models.Base.metadata.tables) <= tables
        diff = compare_metadata(MigrationContext.configure(conn), backend.models.Base.metadata)
        assert diff == [], f"models and migrations differ: {diff}"
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
        assert conn.execute(text("PRAGMA integrity_check")).scalar() == "ok"
    engine.dispose()
    upgrade(url)  # idempotent


def test_single_head() -> None:
    assert len(script_heads()) == 1, f"several migration heads: {script_heads()}"


@pytest.mark.postgres
def test_postgres_upgrade_matches_models(postgres_url: str) -> None:
    assert current_heads(postgres_url) == script_heads()
    engine = make_engine(postgres_url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), backend.models.Base.metadata)
        assert diff == [], f"models and migrations differ: {diff}"
    engine.dispose()
