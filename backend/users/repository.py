"""SQL for users and clinics."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.core.repository import TenantRepository
from backend.models import Clinic, User


class UserRepository(TenantRepository[User]):
    model = User
    not_found_name = "user"
    sort_fields: ClassVar[Mapping[str, Any]] = {
        "email": User.email,
        "full_name": User.full_name,
        "created_at": User.created_at,
    }

    def count_active_admins(self) -> int:
        return int(
            self.db.scalar(
                select(func.count()).where(
                    User.clinic_id == self.clinic_id, User.role == "admin", User.is_active.is_(True)
                )
            )
            or 0
        )


def email_taken(db: Session, email: str) -> bool:
    """Emails are unique across clinics (login is by email)."""
    return db.scalar(select(User.id).where(User.email == email)) is not None


def clinic_by_name(db: Session, name: str) -> Clinic | None:
    return db.scalars(select(Clinic).where(Clinic.name == name)).one_or_none()


def add_clinic(db: Session, clinic: Clinic) -> Clinic:
    db.add(clinic)
    db.flush()
    return clinic
