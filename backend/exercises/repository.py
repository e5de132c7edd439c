"""SQL for exercises and their versions (scoped by clinic)."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from typing import Any, ClassVar

from sqlalchemy import ColumnElement, and_, func, select

from backend.core.errors import NotFoundError
from backend.core.pagination import PageParams, SortSpec, apply_sort
from backend.core.repository import TenantRepository
from backend.models.clinical import Exercise, ExerciseVersion
from backend.patients.repository import like_pattern

__all__ = ["ExerciseRepository", "ExerciseVersionRepository"]


class ExerciseRepository(TenantRepository[Exercise]):
    model = Exercise
    not_found_name = "exercise"
    sort_fields: ClassVar[dict[str, Any]] = {
        "name": Exercise.name,
        "created_at": Exercise.created_at,
        "updated_at": Exercise.updated_at,
    }

    def filters(
        self,
        *,
        q: str | None = None,
        mode: str | None = None,
        controller: str | None = None,
        include_archived: bool = False,
    ) -> list[ColumnElement[bool]]:
        where: list[ColumnElement[bool]] = []
        if q:
            where.append(func.lower(Exercise.name).like(like_pattern(q), escape="\\"))
        if mode:
            where.append(ExerciseVersion.mode == mode)
        if controller:
            where.append(ExerciseVersion.controller == controller)
        if not include_archived:
            where.append(Exercise.archived_at.is_(None))
        return where

    def list_with_current(
        self, page: PageParams, sort: SortSpec | None, *where: ColumnElement[bool]
    ) -> tuple[Sequence[tuple[Exercise, ExerciseVersion]], int]:
        """Exercises with their current version, one page, and the total."""
        base = (
            select(Exercise, ExerciseVersion)
            .join(
                ExerciseVersion,
                and_(
                    ExerciseVersion.exercise_id == Exercise.id,
                    ExerciseVersion.version == Exercise.current_version,
                ),
            )
            .where(Exercise.clinic_id == self.clinic_id, *where)
        )
        total = self.db.scalar(select(func.count()).select_from(base.subquery()))
        ordered = apply_sort(base, sort, self.sort_fields, default=Exercise.id)
        rows = self.db.execute(ordered.limit(page.limit).offset(page.offset)).all()
        return rows, int(total or 0)


class ExerciseVersionRepository(TenantRepository[ExerciseVersion]):
    model = ExerciseVersion
    not_found_name = "exercise version"

    def get_version(
        self, exercise_id: uuid.UUID, version: int, *, for_update: bool = False
    ) -> ExerciseVersion:
        stmt = self.select(
            ExerciseVersion.exercise_id == exercise_id, ExerciseVersion.version == version
        )
        if for_update:
            stmt = stmt.with_for_update()
        v = self.db.scalars(stmt).one_or_none()
        if v is None:
            raise NotFoundError(f"exercise {exercise_id} has no version {version}")
        return v

    def versions(
        self, exercise_id: uuid.UUID, page: PageParams
    ) -> tuple[Sequence[ExerciseVersion], int]:
        return self.list(
            page,
            SortSpec("version", descending=True),
            ExerciseVersion.exercise_id == exercise_id,
        )

    sort_fields: ClassVar[dict[str, Any]] = {"version": ExerciseVersion.version}
