"""SQL for patients (always scoped by clinic through :class:`TenantRepository`)."""

from __future__ import annotations

import functools
import uuid
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from sqlalchemy import ColumnElement, Connection, Row, String, bindparam, func, or_, select

from backend.core.pagination import PageParams, SortSpec
from backend.core.readpath import PageStatements, tenant_page
from backend.core.repository import TenantRepository
from backend.models.clinical import Patient

__all__ = ["PatientRepository", "filter_values", "like_pattern", "where_of"]

_C = Patient.__table__.c  # table columns: usable by ORM queries and by Core reads alike
_NOT_ARCHIVED = _C.archived_at.is_(None)  # immutable: built once, not per request


def like_pattern(text: str) -> str:
    """A case-insensitive ``LIKE`` pattern matching ``text`` anywhere (``%``/``_`` escaped)."""
    escaped = text.lower().replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
    return f"%{escaped}%"


def filter_values(
    *,
    q: str | None = None,
    identifier: str | None = None,
    affected_side: str | None = None,
    sex: str | None = None,
) -> dict[str, Any]:
    """The value filters of a patient list that are set, by bind parameter name."""
    values: dict[str, Any] = {}
    if q:
        values["q"] = like_pattern(q)
    if identifier:
        values["identifier"] = identifier
    if affected_side:
        values["affected_side"] = affected_side
    if sex:
        values["sex"] = sex
    return values


def where_of(
    values: Mapping[str, Any], consent_given: bool | None, include_archived: bool
) -> list[ColumnElement[bool]]:
    """The WHERE clauses for the value filters in ``values`` (bound parameters named by their
    keys, holding their values) and the two flag filters."""
    where: list[ColumnElement[bool]] = []
    if "q" in values:
        pat = bindparam("q", values["q"], type_=String)
        where.append(
            or_(
                func.lower(_C.identifier).like(pat, escape="\\"),
                func.lower(_C.given_name).like(pat, escape="\\"),
                func.lower(_C.family_name).like(pat, escape="\\"),
            )
        )
    for name in ("identifier", "affected_side", "sex"):
        if name in values:
            where.append(_C[name] == bindparam(name, values[name], type_=String))
    if consent_given is not None:  # a literal: PostgreSQL takes no parameter after IS
        where.append(_C.consent_given.is_(consent_given))
    if not include_archived:
        where.append(_NOT_ARCHIVED)
    return where


@functools.lru_cache(maxsize=512)
def _page_statements(
    value_keys: tuple[str, ...],
    consent_given: bool | None,
    include_archived: bool,
    sort_field: str,
    descending: bool,
) -> PageStatements:
    """The list and count statements of one shape of patient list (at most 16 x 3 x 2 x 12)."""
    where = where_of(dict.fromkeys(value_keys), consent_given, include_archived)
    return PageStatements.build(
        Patient, where, SortSpec(sort_field, descending), PatientRepository.sort_fields
    )


class PatientRepository(TenantRepository[Patient]):
    model = Patient
    not_found_name = "patient"
    sort_fields: ClassVar[dict[str, Any]] = {
        "name": _C.family_name,
        "given_name": _C.given_name,
        "identifier": _C.identifier,
        "birth_date": _C.birth_date,
        "created_at": _C.created_at,
        "updated_at": _C.updated_at,
    }

    @staticmethod
    def filters(
        *,
        q: str | None = None,
        identifier: str | None = None,
        affected_side: str | None = None,
        sex: str | None = None,
        consent_given: bool | None = None,
        include_archived: bool = False,
    ) -> list[ColumnElement[bool]]:
        """The WHERE clauses of a patient list (for :meth:`list`; the read path of
        ``GET /patients`` builds the same clauses once per shape, see :meth:`page_rows`)."""
        values = filter_values(q=q, identifier=identifier, affected_side=affected_side, sex=sex)
        return where_of(values, consent_given, include_archived)

    @staticmethod
    def page_rows(
        conn: Connection,
        clinic_id: uuid.UUID,
        page: PageParams,
        sort: SortSpec,
        *,
        q: str | None = None,
        identifier: str | None = None,
        affected_side: str | None = None,
        sex: str | None = None,
        consent_given: bool | None = None,
        include_archived: bool = False,
    ) -> tuple[Sequence[Row[Any]], int]:
        """One page of the clinic's patients as Core rows and the total: the statements of
        :meth:`list` over :meth:`filters`, without ORM objects, built once per combination of
        filters and sort (the values are bound at execution)."""
        values = filter_values(q=q, identifier=identifier, affected_side=affected_side, sex=sex)
        stmts = _page_statements(
            tuple(sorted(values)), consent_given, include_archived, sort.field, sort.descending
        )
        return tenant_page(conn, stmts, clinic_id, page, values)

    def identifier_taken(self, identifier: str, *, exclude: object = None) -> bool:
        stmt = self.select(Patient.identifier == identifier)
        if exclude is not None:
            stmt = stmt.where(Patient.id != exclude)
        return self.db.scalar(select(func.count()).select_from(stmt.subquery())) != 0
