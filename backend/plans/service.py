"""Therapy plan use cases (patient data: every read and change is audited). No commits."""

from __future__ import annotations

import uuid
from collections.abc import Sequence

from fastapi import Request
from sqlalchemy.orm import Session

from backend.audit import record
from backend.core.errors import FieldError, ValidationProblem
from backend.core.pagination import PageParams, SortSpec
from backend.core.security import Principal
from backend.models.base import utcnow
from backend.models.clinical import TherapyPlan, TherapyPlanItem
from backend.patients.repository import PatientRepository
from backend.plans.repository import PlanItemRepository, PlanRepository
from backend.plans.schemas import PlanCreate, PlanItemIn, PlanUpdate

__all__ = ["create_plan", "delete_plan", "get_plan", "list_plans", "update_plan"]

WithItems = tuple[TherapyPlan, list[TherapyPlanItem]]


def _check_items(db: Session, principal: Principal, items: Sequence[PlanItemIn]) -> None:
    known = PlanItemRepository(db, principal.clinic_id).existing_exercises(
        i.exercise_id for i in items
    )
    errors = [
        FieldError(
            loc=f"body.items.{n}.exercise_id",
            message="no exercise with this id in your clinic",
            type="not_found",
        )
        for n, it in enumerate(items)
        if it.exercise_id not in known
    ]
    if errors:
        raise ValidationProblem("unknown exercise in the plan", errors=errors)


def _rows(items: Sequence[PlanItemIn]) -> list[TherapyPlanItem]:
    return [
        TherapyPlanItem(
            exercise_id=i.exercise_id, sessions_per_week=i.sessions_per_week, notes=i.notes
        )
        for i in items
    ]


def create_plan(
    db: Session, principal: Principal, data: PlanCreate, request: Request | None
) -> WithItems:
    if PatientRepository(db, principal.clinic_id).get(data.patient_id) is None:
        raise ValidationProblem("no patient with this id in your clinic", field="body.patient_id")
    _check_items(db, principal, data.items)
    plan = PlanRepository(db, principal.clinic_id).add(
        TherapyPlan(
            patient_id=data.patient_id,
            name=data.name,
            start_date=data.start_date,
            end_date=data.end_date,
            goals=data.goals,
            status=data.status,
            created_by_id=principal.id if principal.kind == "user" else None,
        )
    )
    items = _rows(data.items)
    PlanItemRepository(db, principal.clinic_id).replace(plan.id, items)
    record(
        db,
        principal,
        "plan.create",
        "therapy_plan",
        plan.id,
        request,
        {"patient_id": str(plan.patient_id)},
    )
    return plan, items


def get_plan(
    db: Session, principal: Principal, plan_id: uuid.UUID, request: Request | None
) -> WithItems:
    plan = PlanRepository(db, principal.clinic_id).get_or_404(plan_id)
    items = PlanItemRepository(db, principal.clinic_id).items_of([plan.id])[plan.id]
    record(db, principal, "plan.read", "therapy_plan", plan.id, request)
    return plan, items


def list_plans(
    db: Session,
    principal: Principal,
    page: PageParams,
    sort: SortSpec,
    request: Request | None,
    *,
    patient_id: uuid.UUID | None = None,
    status: str | None = None,
    active_on: object = None,
) -> tuple[list[WithItems], int]:
    repo = PlanRepository(db, principal.clinic_id)
    plans, total = repo.list(
        page, sort, *repo.filters(patient_id=patient_id, status=status, active_on=active_on)
    )
    items = PlanItemRepository(db, principal.clinic_id).items_of(p.id for p in plans)
    record(
        db,
        principal,
        "plan.list",
        "therapy_plan",
        None,
        request,
        {"count": len(plans), "total": total, "ids": [str(p.id) for p in plans]},
    )
    return [(p, items[p.id]) for p in plans], total


def update_plan(
    db: Session,
    principal: Principal,
    plan_id: uuid.UUID,
    data: PlanUpdate,
    request: Request | None,
) -> WithItems:
    repo = PlanRepository(db, principal.clinic_id)
    irepo = PlanItemRepository(db, principal.clinic_id)
    plan = repo.get_or_404(plan_id)
    start = data.start_date or plan.start_date
    end = data.end_date or plan.end_date
    if end < start:
        raise ValidationProblem(
            "end_date is before start_date",
            field="body.end_date" if data.end_date else "body.start_date",
        )
    for name in ("name", "goals", "status"):
        value = getattr(data, name)
        if value is not None:
            setattr(plan, name, value)
    plan.start_date, plan.end_date = start, end
    if data.items is not None:
        _check_items(db, principal, data.items)
        irepo.replace(plan.id, _rows(data.items))
    plan.updated_at = utcnow()
    db.flush()
    record(
        db,
        principal,
        "plan.update",
        "therapy_plan",
        plan.id,
        request,
        {"fields": sorted(data.model_fields_set)},
    )
    return plan, irepo.items_of([plan.id])[plan.id]


def delete_plan(
    db: Session, principal: Principal, plan_id: uuid.UUID, request: Request | None
) -> None:
    """Delete a plan (its sessions stay, unlinked from it)."""
    repo = PlanRepository(db, principal.clinic_id)
    plan = repo.get_or_404(plan_id)
    record(db, principal, "plan.delete", "therapy_plan", plan.id, request)
    repo.delete(plan)
