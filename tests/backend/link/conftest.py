"""Fixtures for the robot-link tests: the conftest ``app`` served by a real uvicorn on a random
loopback port (so the fake robot speaks real WebSocket over TCP), short link timeouts, and
factories for robots and sessions."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "clinical"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from link_helpers import LinkWorld, ServerThread, fast_link_settings


@pytest.fixture(params=["sqlite"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path, sqlite_template: Path) -> str:
    """SQLite only here (the scale-out integration test covers PostgreSQL)."""
    import shutil

    path = tmp_path / "pneumarm.db"
    shutil.copyfile(sqlite_template, path)
    return f"sqlite:///{path}"


@pytest.fixture
def link_app(app: FastAPI) -> FastAPI:
    app.state.link_settings = fast_link_settings()
    return app


@pytest.fixture
def server(link_app: FastAPI) -> Iterator[ServerThread]:
    srv = ServerThread(link_app)
    srv.start()
    yield srv
    srv.stop()


@pytest.fixture
def lw(link_app: FastAPI, server: ServerThread, clients: Any, world: Any) -> Iterator[LinkWorld]:
    w = LinkWorld(link_app, server, clients, world)
    yield w
    w.close()
