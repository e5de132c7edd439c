"""SQL for assessments (scoped by clinic)."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any, ClassVar

from sqlalchemy import ColumnElement

from backend.core.repository import TenantRepository
from backend.models.clinical import Assessment

__all__ = ["AssessmentRepository"]


class AssessmentRepository(TenantRepository[Assessment]):
    model = Assessment
    not_found_name = "assessment"
    sort_fields: ClassVar[dict[str, Any]] = {
        "assessed_at": Assessment.assessed_at,
        "created_at": Assessment.created_at,
        "fma_ue": Assessment.fma_ue_total,
    }

    def filters(
        self,
        *,
        patient_id: uuid.UUID | None = None,
        session_id: uuid.UUID | None = None,
        date_from: dt.datetime | None = None,
        date_to: dt.datetime | None = None,
        has: str | None = None,
    ) -> list[ColumnElement[bool]]:
        where: list[ColumnElement[bool]] = []
        if patient_id is not None:
            where.append(Assessment.patient_id == patient_id)
        if session_id is not None:
            where.append(Assessment.session_id == session_id)
        if date_from is not None:
            where.append(Assessment.assessed_at >= date_from)
        if date_to is not None:
            where.append(Assessment.assessed_at < date_to)
        if has == "fma_ue":
            where.append(Assessment.fma_ue_total.is_not(None))
        elif has == "ashworth":
            where.append(Assessment.ashworth.is_not(None))
        elif has == "pain":
            where.append(
                (Assessment.pain_before.is_not(None)) | (Assessment.pain_after.is_not(None))
            )
        elif has == "rom":
            where.append(Assessment.rom.is_not(None))
        return where
