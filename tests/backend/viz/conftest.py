"""Fixtures for the 3D-view tests: the conftest ``app`` (SQLite only) with short viz settings,
served by a real uvicorn on a random loopback port (viewers speak real WebSocket through the
proxy), robots of clinics A and B, and cookie headers of logged-in users."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "clinical"))

from viz_helpers import ServerThread, VizWorld

from backend.viz.config import VizSettings


@pytest.fixture(params=["sqlite"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path, sqlite_template: Path) -> str:
    """SQLite only: the view reads robots, sessions and telemetry like every other domain."""
    path = tmp_path / "pneumarm.db"
    shutil.copyfile(sqlite_template, path)
    return f"sqlite:///{path}"


@pytest.fixture
def viz_app(app: FastAPI) -> FastAPI:
    app.state.viz_settings = VizSettings(recheck_s=0.5, idle_stop_s=600.0)
    return app


@pytest.fixture
def server(viz_app: FastAPI) -> Iterator[ServerThread]:
    srv = ServerThread(viz_app)
    srv.start()
    yield srv
    srv.stop()


@pytest.fixture
def vw(viz_app: FastAPI, server: ServerThread, clients: Any, world: Any) -> VizWorld:
    return VizWorld(viz_app, server, clients, world)
