"""User management (admins of a clinic) and clinic bootstrap (CLI). No commits here."""

from __future__ import annotations

import uuid

from argon2 import PasswordHasher
from fastapi import Request
from sqlalchemy.orm import Session

from backend import audit
from backend.auth.repository import revoke_user_sessions
from backend.core.errors import ConflictError
from backend.core.security import Principal, check_password_policy
from backend.models import Clinic, User, utcnow
from backend.users.repository import UserRepository, add_clinic, clinic_by_name, email_taken
from backend.users.schemas import UserCreate, UserUpdate


def get_or_create_clinic(db: Session, name: str) -> Clinic:
    clinic = clinic_by_name(db, name)
    return clinic if clinic is not None else add_clinic(db, Clinic(name=name))


def create_user(
    db: Session,
    hasher: PasswordHasher,
    clinic_id: uuid.UUID,
    data: UserCreate,
    *,
    actor: Principal | None = None,
    request: Request | None = None,
) -> User:
    """Create a user in ``clinic_id`` (password policy checked, email unique)."""
    email = data.email.strip().lower()
    check_password_policy(data.password, email)
    if email_taken(db, email):
        raise ConflictError(f"a user with the email {email!r} exists already", field="body.email")
    user = UserRepository(db, clinic_id).add(
        User(
            email=email,
            full_name=data.full_name,
            role=data.role,
            password_hash=hasher.hash(data.password),
        )
    )
    audit.record(
        db, actor, "user.create", "user", user.id, request, {"role": user.role},
        clinic_id=clinic_id,
    )
    return user


def update_user(
    db: Session,
    hasher: PasswordHasher,
    actor: Principal,
    user_id: uuid.UUID,
    data: UserUpdate,
    request: Request | None,
) -> User:
    repo = UserRepository(db, actor.clinic_id)
    user = repo.get_or_404(user_id)
    changes = data.model_dump(exclude_unset=True)
    demote = changes.get("role") == "therapist" or changes.get("is_active") is False
    if demote and user.role == "admin" and user.is_active and repo.count_active_admins() <= 1:
        raise ConflictError("the clinic must keep at least one active admin", field="body.role")
    if "full_name" in changes and data.full_name is not None:
        user.full_name = data.full_name
    if "role" in changes and data.role is not None:
        user.role = data.role
    if "is_active" in changes and data.is_active is not None:
        user.is_active = data.is_active
        if not data.is_active:
            revoke_user_sessions(db, user.id, utcnow())
    if data.password is not None:
        check_password_policy(data.password, user.email)
        user.password_hash = hasher.hash(data.password)
        user.password_changed_at = utcnow()
        revoke_user_sessions(db, user.id, utcnow())
    db.flush()
    fields = sorted(k for k in changes if k != "password") + (["password"] if data.password else [])
    audit.record(db, actor, "user.update", "user", user.id, request, {"fields": fields})
    return user
