"""SQL for therapy plans and their items (scoped by clinic)."""

from __future__ import annotations

import uuid
from collections.abc import Iterable, Sequence
from typing import Any, ClassVar

from sqlalchemy import ColumnElement, delete, select

from backend.core.repository import TenantRepository
from backend.models.clinical import Exercise, TherapyPlan, TherapyPlanItem

__all__ = ["PlanItemRepository", "PlanRepository"]


class PlanRepository(TenantRepository[TherapyPlan]):
    model = TherapyPlan
    not_found_name = "therapy plan"
    sort_fields: ClassVar[dict[str, Any]] = {
        "start_date": TherapyPlan.start_date,
        "end_date": TherapyPlan.end_date,
        "name": TherapyPlan.name,
        "created_at": TherapyPlan.created_at,
    }

    def filters(
        self,
        *,
        patient_id: uuid.UUID | None = None,
        status: str | None = None,
        active_on: Any = None,
    ) -> list[ColumnElement[bool]]:
        where: list[ColumnElement[bool]] = []
        if patient_id is not None:
            where.append(TherapyPlan.patient_id == patient_id)
        if status:
            where.append(TherapyPlan.status == status)
        if active_on is not None:
            where.append(TherapyPlan.start_date <= active_on)
            where.append(TherapyPlan.end_date >= active_on)
        return where


class PlanItemRepository(TenantRepository[TherapyPlanItem]):
    model = TherapyPlanItem
    not_found_name = "plan item"

    def items_of(self, plan_ids: Iterable[uuid.UUID]) -> dict[uuid.UUID, list[TherapyPlanItem]]:
        ids = list(plan_ids)
        out: dict[uuid.UUID, list[TherapyPlanItem]] = {i: [] for i in ids}
        if not ids:
            return out
        stmt = self.select(TherapyPlanItem.plan_id.in_(ids)).order_by(TherapyPlanItem.position)
        for item in self.db.scalars(stmt):
            out[item.plan_id].append(item)
        return out

    def replace(self, plan_id: uuid.UUID, items: Sequence[TherapyPlanItem]) -> None:
        self.db.execute(
            delete(TherapyPlanItem).where(
                TherapyPlanItem.clinic_id == self.clinic_id, TherapyPlanItem.plan_id == plan_id
            )
        )
        for pos, item in enumerate(items):
            item.plan_id = plan_id
            item.position = pos
            self.add(item)

    def existing_exercises(self, exercise_ids: Iterable[uuid.UUID]) -> set[uuid.UUID]:
        ids = list(exercise_ids)
        if not ids:
            return set()
        stmt = select(Exercise.id).where(Exercise.clinic_id == self.clinic_id, Exercise.id.in_(ids))
        return set(self.db.scalars(stmt))
