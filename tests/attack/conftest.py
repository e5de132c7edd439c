"""Fixtures of the attack suite: the backend tests' fixtures (``app``, ``world``, ``clients``,
``db_url`` ...) loaded from ``tests/backend/conftest.py`` under another module name, so the
attack suite runs on the same real app, databases and people. The fast part runs on SQLite;
``make verify`` (``-m slow``) adds a PostgreSQL run of every test."""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
BACKEND_TESTS = HERE.parent / "backend"
for extra in (BACKEND_TESTS, BACKEND_TESTS / "clinical", BACKEND_TESTS / "link", HERE):
    if str(extra) not in sys.path:
        sys.path.insert(0, str(extra))


def _load(name: str, path: Path) -> object:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


_backend = _load("atk_backend_conftest", BACKEND_TESTS / "conftest.py")
_link = _load("atk_link_conftest", BACKEND_TESTS / "link" / "conftest.py")

sqlite_template = _backend.sqlite_template  # type: ignore[attr-defined]
postgres_url = _backend.postgres_url  # type: ignore[attr-defined]
settings = _backend.settings  # type: ignore[attr-defined]
app = _backend.app  # type: ignore[attr-defined]
db_session = _backend.db_session  # type: ignore[attr-defined]
world = _backend.world  # type: ignore[attr-defined]
clients = _backend.clients  # type: ignore[attr-defined]
link_app = _link.link_app  # type: ignore[attr-defined]
server = _link.server  # type: ignore[attr-defined]
lw = _link.lw  # type: ignore[attr-defined]


@pytest.fixture(
    params=["sqlite", pytest.param("postgres", marks=[pytest.mark.postgres, pytest.mark.slow])]
)
def db_url(request: pytest.FixtureRequest, tmp_path: Path, sqlite_template: Path) -> str:
    """SQLite in ``make test``; PostgreSQL too in ``make verify`` (slow)."""
    if request.param == "sqlite":
        path = tmp_path / "pneumarm.db"
        shutil.copyfile(sqlite_template, path)
        return f"sqlite:///{path}"
    url: str = request.getfixturevalue("postgres_url")
    _backend._truncate_all(url)  # type: ignore[attr-defined]
    return url


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The exhaustive parts (marked ``slow``) run only when slow tests are asked for
    (``make verify``: ``pytest -m slow``; or ``PNEUMARM_ATTACK_FULL=1``): in this repository
    ``make test`` runs slow-marked tests too, and the exhaustive walks would cost it minutes."""
    import os

    if "slow" in (config.option.markexpr or "") or os.environ.get("PNEUMARM_ATTACK_FULL"):
        return
    skip = pytest.mark.skip(reason="exhaustive attack part: make verify (pytest -m slow)")
    for item in items:
        if item.get_closest_marker("slow") and HERE in Path(str(item.path)).parents:
            item.add_marker(skip)
