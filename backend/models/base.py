"""Declarative base, naming convention and column types shared by every table.

- Primary keys are UUIDs (``uuid.UUID``; native ``uuid`` on PostgreSQL, ``CHAR(32)`` on SQLite)
  so ids leak neither counts nor creation order across clinics.
- Times are timezone-aware UTC (:class:`UTCDateTime`): stored naive-UTC on SQLite, ``timestamptz``
  on PostgreSQL, always returned aware.
- Tenant-owned tables mix in :class:`TenantMixin` (a ``clinic_id`` foreign key, indexed) and are
  read and written only through :class:`backend.core.repository.TenantRepository`.
"""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any, ClassVar

from sqlalchemy import DateTime, ForeignKey, MetaData, Uuid
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, declared_attr, mapped_column
from sqlalchemy.types import TypeDecorator

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> dt.datetime:
    """Now, timezone-aware UTC."""
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """A timezone-aware UTC datetime on every backend (naive values are refused)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> Any:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: pass a timezone-aware (UTC) datetime")
        value = value.astimezone(dt.UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: Any, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        assert isinstance(value, dt.datetime)
        if value.tzinfo is None:
            return value.replace(tzinfo=dt.UTC)
        return value.astimezone(dt.UTC)


class Base(DeclarativeBase):
    """Base of every table; ``Base.metadata`` is what Alembic compares against."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map: ClassVar[dict[Any, Any]] = {uuid.UUID: Uuid(), dt.datetime: UTCDateTime()}


class UUIDPk:
    """``id``: a random UUID primary key."""

    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=uuid.uuid4)


class Timestamps:
    """``created_at`` / ``updated_at`` (UTC, set by the ORM)."""

    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow, onupdate=utcnow)


class TenantMixin:
    """Marks a tenant-owned table: ``clinic_id`` (FK to ``clinics.id``, cascade, indexed).

    Every query of such a table goes through a repository built with a clinic id
    (:class:`backend.core.repository.TenantRepository`); the tenant-isolation tests enumerate the
    subclasses of this mixin.
    """

    @declared_attr
    def clinic_id(cls) -> Mapped[uuid.UUID]:  # noqa: N805
        return mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)


__all__ = [
    "NAMING_CONVENTION",
    "Base",
    "DateTime",
    "TenantMixin",
    "Timestamps",
    "UTCDateTime",
    "UUIDPk",
    "utcnow",
]
