"""Exercise use cases: versioned, immutable once used by a session. Services never commit."""

from __future__ import annotations

import uuid
from collections.abc import Sequence

from fastapi import Request
from sqlalchemy.orm import Session

from backend.audit import record
from backend.core.pagination import PageParams, SortSpec
from backend.core.security import Principal
from backend.exercises.repository import ExerciseRepository, ExerciseVersionRepository
from backend.exercises.schemas import ExerciseCreate, ExerciseUpdate
from backend.models.base import utcnow
from backend.models.clinical import Exercise, ExerciseVersion

__all__ = [
    "archive_exercise",
    "create_exercise",
    "get_exercise",
    "get_version",
    "list_exercises",
    "list_versions",
    "mark_used",
    "update_exercise",
]

Pair = tuple[Exercise, ExerciseVersion]


def _user_id(principal: Principal) -> uuid.UUID | None:
    return principal.id if principal.kind == "user" else None


def create_exercise(
    db: Session, principal: Principal, data: ExerciseCreate, request: Request | None
) -> Pair:
    ex = ExerciseRepository(db, principal.clinic_id).add(
        Exercise(name=data.name, current_version=1, created_by_id=_user_id(principal))
    )
    v = ExerciseVersionRepository(db, principal.clinic_id).add(
        ExerciseVersion(
            exercise_id=ex.id,
            version=1,
            name=data.name,
            description=data.description,
            spec=data.spec.model_dump(mode="json"),
            mode=data.mode,
            controller=data.controller,
            created_by_id=_user_id(principal),
        )
    )
    record(db, principal, "exercise.create", "exercise", ex.id, request, {"version": 1})
    return ex, v


def get_exercise(db: Session, principal: Principal, exercise_id: uuid.UUID) -> Pair:
    ex = ExerciseRepository(db, principal.clinic_id).get_or_404(exercise_id)
    v = ExerciseVersionRepository(db, principal.clinic_id).get_version(ex.id, ex.current_version)
    return ex, v


def list_exercises(
    db: Session,
    principal: Principal,
    page: PageParams,
    sort: SortSpec,
    *,
    q: str | None = None,
    mode: str | None = None,
    controller: str | None = None,
    include_archived: bool = False,
) -> tuple[Sequence[Pair], int]:
    repo = ExerciseRepository(db, principal.clinic_id)
    where = repo.filters(q=q, mode=mode, controller=controller, include_archived=include_archived)
    return repo.list_with_current(page, sort, *where)


def update_exercise(
    db: Session,
    principal: Principal,
    exercise_id: uuid.UUID,
    data: ExerciseUpdate,
    request: Request | None,
) -> Pair:
    """Change the current version in place while no session used it; otherwise create the
    next version (the used one stays as it was)."""
    ex = ExerciseRepository(db, principal.clinic_id).get_or_404(exercise_id)
    vrepo = ExerciseVersionRepository(db, principal.clinic_id)
    cur = vrepo.get_version(ex.id, ex.current_version, for_update=True)
    fields = sorted(data.model_fields_set)
    if not fields:
        return ex, cur
    changes = {
        "name": data.name if data.name is not None else cur.name,
        "description": data.description if data.description is not None else cur.description,
        "spec": data.spec.model_dump(mode="json") if data.spec is not None else cur.spec,
        "mode": data.mode or cur.mode,
        "controller": data.controller or cur.controller,
    }
    if cur.used_at is None:
        for key, value in changes.items():
            setattr(cur, key, value)
        target = cur
        new_version = False
    else:
        target = vrepo.add(
            ExerciseVersion(
                exercise_id=ex.id,
                version=cur.version + 1,
                created_by_id=_user_id(principal),
                **changes,
            )
        )
        ex.current_version = target.version
        new_version = True
    ex.name = target.name
    ex.updated_at = utcnow()
    db.flush()
    record(
        db,
        principal,
        "exercise.update",
        "exercise",
        ex.id,
        request,
        {"fields": fields, "version": target.version, "new_version": new_version},
    )
    return ex, target


def archive_exercise(
    db: Session, principal: Principal, exercise_id: uuid.UUID, request: Request | None
) -> None:
    """Archive (hidden from lists; versions stay readable for the sessions that used them)."""
    ex = ExerciseRepository(db, principal.clinic_id).get_or_404(exercise_id)
    if ex.archived_at is None:
        ex.archived_at = utcnow()
        db.flush()
    record(db, principal, "exercise.archive", "exercise", ex.id, request)


def list_versions(
    db: Session, principal: Principal, exercise_id: uuid.UUID, page: PageParams
) -> tuple[Sequence[ExerciseVersion], int]:
    ExerciseRepository(db, principal.clinic_id).get_or_404(exercise_id)
    return ExerciseVersionRepository(db, principal.clinic_id).versions(exercise_id, page)


def get_version(
    db: Session, principal: Principal, exercise_id: uuid.UUID, version: int
) -> ExerciseVersion:
    ExerciseRepository(db, principal.clinic_id).get_or_404(exercise_id)
    return ExerciseVersionRepository(db, principal.clinic_id).get_version(exercise_id, version)


def mark_used(version: ExerciseVersion) -> None:
    """Freeze ``version`` (a session references it)."""
    if version.used_at is None:
        version.used_at = utcnow()
