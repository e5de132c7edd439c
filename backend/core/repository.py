"""Repositories: the only place with SQL. Tenant-owned tables go through
:class:`TenantRepository`, which cannot be built without a clinic id and adds
``WHERE clinic_id = :clinic`` to every statement it makes.

Usage (part B)::

    class PatientRepository(TenantRepository[Patient]):
        model = Patient
        sort_fields = {"name": Patient.family_name, "created_at": Patient.created_at}

    repo = PatientRepository(db, principal.clinic_id)
    patient = repo.get_or_404(patient_id)          # 404 for other clinics' ids too
    items, total = repo.list(page, sort, Patient.active.is_(True))
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Generic, TypeVar

from sqlalchemy import ColumnElement, Select, func, select
from sqlalchemy.orm import Session

from backend.core.errors import NotFoundError
from backend.core.pagination import PageParams, SortSpec, apply_sort

M = TypeVar("M")


class TenantRepository(Generic[M]):
    """Base repository for a table with ``clinic_id`` (see :class:`backend.models.TenantMixin`).

    Subclasses set ``model`` and optionally ``sort_fields`` (API sort name -> column) and
    ``not_found_name`` (used in 404 messages)."""

    model: ClassVar[type[Any]]
    sort_fields: ClassVar[Mapping[str, Any]] = {}
    not_found_name: ClassVar[str] = ""

    def __init__(self, db: Session, clinic_id: uuid.UUID) -> None:
        if not isinstance(clinic_id, uuid.UUID):
            raise TypeError(f"clinic_id must be a uuid.UUID, got {type(clinic_id).__name__}")
        if not hasattr(self.model, "clinic_id"):
            raise TypeError(f"{self.model.__name__} has no clinic_id: not a tenant table")
        self.db = db
        self.clinic_id = clinic_id

    # --- statements -------------------------------------------------------------------------

    def select(self, *where: ColumnElement[bool]) -> Select[tuple[M]]:
        """``SELECT model WHERE clinic_id = <this clinic> AND <where...>``."""
        return select(self.model).where(self.model.clinic_id == self.clinic_id, *where)

    # --- reads ------------------------------------------------------------------------------

    def get(self, obj_id: uuid.UUID) -> M | None:
        """The object with ``obj_id`` in this clinic, or ``None`` (also for other clinics)."""
        return self.db.scalars(self.select(self.model.id == obj_id)).one_or_none()

    def get_or_404(self, obj_id: uuid.UUID) -> M:
        obj = self.get(obj_id)
        if obj is None:
            name = self.not_found_name or self.model.__tablename__.rstrip("s").replace("_", " ")
            raise NotFoundError(f"{name} {obj_id} not found")
        return obj

    def list(
        self,
        page: PageParams,
        sort: SortSpec | None = None,
        *where: ColumnElement[bool],
        stmt: Select[tuple[M]] | None = None,
    ) -> tuple[Sequence[M], int]:
        """One page of objects and the total count matching ``where`` (or ``stmt``, which must
        come from :meth:`select`). The count query runs only when the page does not tell the
        total (a short, non-empty page, or any page of an empty first offset, does)."""
        base = stmt if stmt is not None else self.select(*where)
        ordered = apply_sort(base, sort, self.sort_fields, default=self.model.id)
        items = self.db.scalars(ordered.limit(page.limit).offset(page.offset)).all()
        if len(items) < page.limit and (items or page.offset == 0):
            return items, page.offset + len(items)  # same read transaction: exact
        total = self.db.scalar(select(func.count()).select_from(base.order_by(None).subquery()))
        return items, int(total or 0)

    # --- writes -----------------------------------------------------------------------------

    def add(self, obj: M) -> M:
        """Add ``obj`` to this clinic (sets its ``clinic_id``) and flush so ids and constraint
        errors appear now."""
        obj.clinic_id = self.clinic_id  # type: ignore[attr-defined]
        self.db.add(obj)
        self.db.flush()
        return obj

    def delete(self, obj: M) -> None:
        if obj.clinic_id != self.clinic_id:  # type: ignore[attr-defined]
            raise NotFoundError("not found")
        self.db.delete(obj)
        self.db.flush()
