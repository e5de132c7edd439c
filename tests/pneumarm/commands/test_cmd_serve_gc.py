"""``pneumarm serve`` freezes the started app's heap out of the cyclic collector (the full
collections re-scanning it paused the event loop under load); the app still starts, serves and
stops normally."""

from __future__ import annotations

import gc
from pathlib import Path

from fastapi import FastAPI
from fastapi.testclient import TestClient

from pneumarm.commands.server import _freeze_heap_after_startup


def test_heap_frozen_after_startup_only() -> None:
    app = FastAPI()
    seen: list[int] = []

    @app.get("/ping")
    def ping() -> dict[str, int]:
        return {"frozen": gc.get_freeze_count()}

    _freeze_heap_after_startup(app)
    gc.unfreeze()
    try:
        assert gc.get_freeze_count() == 0
        with TestClient(app) as client:  # runs the lifespan
            seen.append(gc.get_freeze_count())
            assert client.get("/ping").json()["frozen"] > 0
        assert seen[0] > 1000  # the whole started app, not a handful of objects
    finally:
        gc.unfreeze()  # give the test process its collector back


def test_serve_app_with_frozen_heap_runs_its_lifespan(tmp_path: Path) -> None:
    from backend.core.settings import Settings
    from backend.main import create_app

    app = create_app(Settings(mode="dev", data_dir=tmp_path, log_level="WARNING"))
    _freeze_heap_after_startup(app)
    try:
        with TestClient(app) as client:  # migrations run in the wrapped lifespan
            assert client.get("/readyz").json() == {"status": "ready"}
            assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
        app.state.db.dispose()
