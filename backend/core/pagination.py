"""Pagination and sorting for list endpoints.

- ``limit`` (default 50, 1..200) and ``offset`` (>= 0) query parameters: :data:`Pagination`.
- ``sort``: one whitelisted field, ``-field`` for descending: :func:`sort_param`.
- The answer is a :class:`Page` envelope ``{items, total, limit, offset}``.

Router usage::

    PatientSort = sort_param(["name", "created_at"], default="name")

    @router.get("", response_model=Page[PatientRead])
    def list_patients(db: DbSession, p: CurrentPrincipal, page: Pagination, sort: PatientSort):
        items, total = PatientRepository(db, p.clinic_id).list(page, sort)
        return Page.build(items, total, page, PatientRead)
"""

# (no "from __future__ import annotations": sort_param builds annotations at run time)

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Depends, Query
from pydantic import BaseModel, Field
from sqlalchemy import Select

DEFAULT_LIMIT = 50
MAX_LIMIT = 200
MAX_OFFSET = 10_000_000

T = TypeVar("T")


class Page(BaseModel, Generic[T]):
    """One page of a list: ``items``, the ``total`` matching the filters, ``limit``, ``offset``."""

    items: list[T]
    total: int = Field(ge=0)
    limit: int = Field(ge=1, le=MAX_LIMIT)
    offset: int = Field(ge=0)

    @classmethod
    def build(
        cls, items: Iterable[Any], total: int, page: "PageParams", read_model: type[BaseModel]
    ) -> "Page[Any]":
        """Validate ORM ``items`` into ``read_model`` (``from_attributes``) and wrap them."""
        return cls(
            items=[read_model.model_validate(i, from_attributes=True) for i in items],
            total=total,
            limit=page.limit,
            offset=page.offset,
        )


@dataclass(frozen=True, slots=True)
class PageParams:
    limit: int = DEFAULT_LIMIT
    offset: int = 0


async def _page_params(
    limit: Annotated[
        int, Query(ge=1, le=MAX_LIMIT, description=f"Page size (max {MAX_LIMIT})")
    ] = DEFAULT_LIMIT,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET, description="Items to skip")] = 0,
) -> PageParams:
    return PageParams(limit=limit, offset=offset)


Pagination = Annotated[PageParams, Depends(_page_params)]
"""``limit``/``offset`` query parameters as a :class:`PageParams`."""

Limit = Annotated[int, Field(ge=1, le=MAX_LIMIT, description=f"Page size (max {MAX_LIMIT})")]
Offset = Annotated[int, Field(ge=0, le=MAX_OFFSET, description="Items to skip")]
"""``limit`` / ``offset`` as fields of a :class:`backend.core.query.QueryModel` (the same
constraints as :data:`Pagination`)."""


@dataclass(frozen=True, slots=True)
class SortSpec:
    field: str
    descending: bool = False

    @classmethod
    def of(cls, sort: str) -> "SortSpec":
        """``"-name"`` -> ``SortSpec("name", descending=True)``."""
        return cls(field=sort.lstrip("-"), descending=sort.startswith("-"))


def _sort_rule(allowed: Sequence[str], default: str) -> tuple[str, str]:
    """The pattern and the description of a ``sort`` parameter over ``allowed``."""
    if default.lstrip("-") not in allowed:
        raise ValueError(f"default sort {default!r} not in allowed {list(allowed)}")
    pattern = "^-?(" + "|".join(re.escape(a) for a in allowed) + ")$"
    return pattern, "Sort field, '-' prefix for descending; one of: " + ", ".join(allowed)


def sort_param(allowed: Sequence[str], default: str) -> Any:
    """An ``Annotated[SortSpec, Depends(...)]`` for a ``sort`` query parameter accepting one of
    ``allowed`` (``-name`` = descending); anything else is a 422 naming ``query.sort``."""
    pattern, desc = _sort_rule(allowed, default)

    async def _sort(
        sort: Annotated[str, Query(pattern=pattern, description=desc)] = default,
    ) -> SortSpec:
        return SortSpec.of(sort)

    return Annotated[SortSpec, Depends(_sort)]


def sort_field(allowed: Sequence[str], default: str) -> Any:
    """The ``sort`` field of a :class:`backend.core.query.QueryModel`: the constraint of
    :func:`sort_param` (give the model field the default; read it with :meth:`SortSpec.of`)."""
    pattern, desc = _sort_rule(allowed, default)
    return Annotated[str, Field(pattern=pattern, description=desc)]


def apply_sort(
    stmt: Select[Any], sort: SortSpec | None, columns: Mapping[str, Any], *, default: Any
) -> Select[Any]:
    """Order ``stmt`` by the column that ``sort`` names (then by ``default`` for a stable
    order). A field missing from ``columns`` is a programming error (the query pattern only lets
    whitelisted names through)."""
    if sort is None:
        return stmt.order_by(default)
    if sort.field not in columns:
        raise KeyError(f"sort field {sort.field!r} has no column; known: {sorted(columns)}")
    col = columns[sort.field]
    return stmt.order_by(col.desc() if sort.descending else col.asc(), default)
