"""Alembic environment: compares against ``backend.models.Base.metadata``; the URL comes from
the config (``backend.core.migrate``) or else from the settings (``PNEUMARM_DATABASE_URL`` /
``PNEUMARM_DATA_DIR``)."""

from __future__ import annotations

from logging.config import fileConfig

from alembic import context
from sqlalchemy import text

import backend.models
from backend.core.db import make_engine

config = context.config
if config.config_file_name and config.attributes.get("configure_logging", True):
    fileConfig(config.config_file_name, disable_existing_loggers=False)

target_metadata = backend.models.Base.metadata


def _url() -> str:
    url = config.get_main_option("sqlalchemy.url")
    if url:
        return url
    from backend.core.settings import Settings

    return Settings().resolved_database_url


def _include_object(
    obj: object, name: str | None, type_: str, reflected: bool, compare_to: object
) -> bool:
    """Autogenerate for a subset of tables when ``config.attributes["only_tables"]`` is set
    (used to write one domain's revision while other domains' tables exist in the metadata)."""
    only = config.attributes.get("only_tables")
    if only is None or type_ != "table":
        return True
    return name in only


def run_offline() -> None:
    url = _url()
    context.configure(
        url=url,
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=url.startswith("sqlite"),
    )
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    url = _url()
    is_sqlite = url.startswith("sqlite")
    engine = make_engine(url, sqlite_foreign_keys=False)
    try:
        with engine.connect() as connection:
            context.configure(
                connection=connection,
                target_metadata=target_metadata,
                render_as_batch=is_sqlite,
                compare_type=True,
                include_object=_include_object,
            )
            with context.begin_transaction():
                context.run_migrations()
            if is_sqlite:
                bad = connection.execute(text("PRAGMA foreign_key_check")).fetchall()
                if bad:
                    raise RuntimeError(f"foreign key violations after migration: {bad[:5]}")
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
