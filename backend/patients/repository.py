"""SQL for patients (always scoped by clinic through :class:`TenantRepository`)."""

from __future__ import annotations

from typing import Any, ClassVar

from sqlalchemy import ColumnElement, func, or_, select

from backend.core.repository import TenantRepository
from backend.models.clinical import Patient

__all__ = ["PatientRepository", "like_pattern"]


def like_pattern(text: str) -> str:
    """A case-insensitive ``LIKE`` pattern matching ``text`` anywhere (``%``/``_`` escaped)."""
    escaped = text.lower().replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
    return f"%{escaped}%"


class PatientRepository(TenantRepository[Patient]):
    model = Patient
    not_found_name = "patient"
    sort_fields: ClassVar[dict[str, Any]] = {
        "name": Patient.family_name,
        "given_name": Patient.given_name,
        "identifier": Patient.identifier,
        "birth_date": Patient.birth_date,
        "created_at": Patient.created_at,
        "updated_at": Patient.updated_at,
    }

    def filters(
        self,
        *,
        q: str | None = None,
        identifier: str | None = None,
        affected_side: str | None = None,
        sex: str | None = None,
        consent_given: bool | None = None,
        include_archived: bool = False,
    ) -> list[ColumnElement[bool]]:
        where: list[ColumnElement[bool]] = []
        if q:
            pat = like_pattern(q)
            where.append(
                or_(
                    func.lower(Patient.identifier).like(pat, escape="\\"),
                    func.lower(Patient.given_name).like(pat, escape="\\"),
                    func.lower(Patient.family_name).like(pat, escape="\\"),
                )
            )
        if identifier:
            where.append(Patient.identifier == identifier)
        if affected_side:
            where.append(Patient.affected_side == affected_side)
        if sex:
            where.append(Patient.sex == sex)
        if consent_given is not None:
            where.append(Patient.consent_given.is_(consent_given))
        if not include_archived:
            where.append(Patient.archived_at.is_(None))
        return where

    def identifier_taken(self, identifier: str, *, exclude: object = None) -> bool:
        stmt = self.select(Patient.identifier == identifier)
        if exclude is not None:
            stmt = stmt.where(Patient.id != exclude)
        return self.db.scalar(select(func.count()).select_from(stmt.subquery())) != 0
