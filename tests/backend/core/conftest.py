"""Fixtures of the core tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from backend.core.db import Database
from backend.core.migrate import upgrade


@pytest.fixture
def database(tmp_path: Path) -> Iterator[Database]:
    """A migrated SQLite database of its own (no app)."""
    url = f"sqlite:///{tmp_path / 'core.db'}"
    upgrade(url)
    db = Database(url)
    yield db
    db.dispose()
