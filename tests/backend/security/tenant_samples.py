"""Samples of the core objects for the tenant-isolation walker.

Every module named ``tenant_samples.py`` under ``tests/backend/`` may define:

- ``SAMPLES``: ``{path_param_name: factory}``; ``factory(ctx: SampleContext) -> str | Sample``
  creates one object *in clinic A* and returns its id (or a :class:`Sample` with extra marker
  strings that must never appear in clinic B's answers). A factory needing another object calls
  ``ctx.need("patient_id")``.
- ``BODIES``: ``{("PATCH", "/api/v1/patients/{patient_id}"): body_or_callable(ctx)}`` — a valid
  request body so that clinic B's request reaches the lookup (and must get 404, not 422).
- ``SKIP``: ``{("POST", "/api/v1/auth/logout"): "why"}`` — operations the walker must not send.
"""

from __future__ import annotations

from typing import Any

from backend_walker import Sample, SampleContext


def _user(ctx: SampleContext) -> Sample:
    return Sample(str(ctx.world.a.therapist.id), markers=[ctx.world.a.therapist.email])


def _key(ctx: SampleContext) -> str:
    return str(ctx.world.a.api_key_id)


def _robot(ctx: SampleContext) -> Sample:
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot

    with ctx.app.state.db.writer() as s:
        robot, _ = create_robot(s, ctx.world.a.id, RobotCreate(serial="A-SECRET-ROBOT-7"))
        s.commit()
        return Sample(str(robot.id), markers=["A-SECRET-ROBOT-7"])


SAMPLES: dict[str, Any] = {"user_id": _user, "key_id": _key, "robot_id": _robot}

BODIES: dict[tuple[str, str], Any] = {
    ("PATCH", "/api/v1/users/{user_id}"): {"full_name": "Renamed By B"},
    ("PATCH", "/api/v1/robots/{robot_id}"): {"name": "renamed by B"},
}

SKIP: dict[tuple[str, str], str] = {
    ("POST", "/api/v1/auth/logout"): "ends the walker's own session",
    ("POST", "/api/v1/auth/login"): "public; no tenant object",
}
