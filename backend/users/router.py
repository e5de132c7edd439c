"""``/api/v1/users``: the clinic's users (admins only)."""

from __future__ import annotations

import uuid

from fastapi import APIRouter, Request

from backend.core.deps import AdminUser, DbSession
from backend.core.errors import problem_responses
from backend.core.pagination import Page, Pagination, sort_param
from backend.users import service
from backend.users.repository import UserRepository
from backend.users.schemas import UserCreate, UserRead, UserUpdate

router = APIRouter(
    prefix="/users", tags=["users"], responses=problem_responses(401, 403, 404, 409, 422)
)
UserSort = sort_param(["email", "full_name", "created_at"], default="email")


@router.get("", response_model=Page[UserRead], summary="List the clinic's users (admin)")
def list_users(db: DbSession, admin: AdminUser, page: Pagination, sort: UserSort) -> Page[UserRead]:
    items, total = UserRepository(db, admin.clinic_id).list(page, sort)
    return Page.build(items, total, page, UserRead)


@router.post("", response_model=UserRead, status_code=201, summary="Create a user (admin)")
def create_user(body: UserCreate, request: Request, db: DbSession, admin: AdminUser) -> UserRead:
    user = service.create_user(
        db, request.app.state.hasher, admin.clinic_id, body, actor=admin, request=request
    )
    return UserRead.model_validate(user)


@router.get("/{user_id}", response_model=UserRead, summary="Get a user (admin)")
def get_user(user_id: uuid.UUID, db: DbSession, admin: AdminUser) -> UserRead:
    return UserRead.model_validate(UserRepository(db, admin.clinic_id).get_or_404(user_id))


@router.patch("/{user_id}", response_model=UserRead, summary="Change a user (admin)")
def update_user(
    user_id: uuid.UUID, body: UserUpdate, request: Request, db: DbSession, admin: AdminUser
) -> UserRead:
    user = service.update_user(db, request.app.state.hasher, admin, user_id, body, request)
    return UserRead.model_validate(user)
