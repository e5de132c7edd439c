"""Apply the Alembic migrations programmatically (``pneumarm db upgrade``, server start, tests).

The migration scripts live in the ``migrations`` package (``migrations/alembic.ini``,
``migrations/env.py``, ``migrations/versions/``)."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config


def migrations_dir() -> Path:
    import migrations

    if getattr(migrations, "__file__", None):
        return Path(str(migrations.__file__)).parent
    return Path(next(iter(migrations.__path__)))


def alembic_config(database_url: str) -> Config:
    d = migrations_dir()
    cfg = Config(str(d / "alembic.ini"))
    cfg.set_main_option("script_location", str(d))
    cfg.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    cfg.attributes["configure_logging"] = False
    return cfg


def upgrade(database_url: str, revision: str = "head") -> None:
    """Bring the database at ``database_url`` to ``revision`` (default: the newest)."""
    command.upgrade(alembic_config(database_url), revision)


def current_heads(database_url: str) -> set[str]:
    """The revisions the database is at (empty for a fresh database)."""
    from alembic.runtime.migration import MigrationContext

    from backend.core.db import make_engine

    engine = make_engine(database_url)
    try:
        with engine.connect() as conn:
            return set(MigrationContext.configure(conn).get_current_heads())
    finally:
        engine.dispose()


def script_heads() -> set[str]:
    from alembic.script import ScriptDirectory

    return set(ScriptDirectory.from_config(alembic_config("sqlite://")).get_heads())
