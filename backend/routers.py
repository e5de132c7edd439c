"""THE list of API routers that :func:`backend.main.create_app` mounts under ``/api/v1``.

Each domain's ``router.py`` defines ``router = APIRouter(prefix="/<resource>", ...)``; add one
line per router below (part B: append yours in the marked section, keep one line each)."""

from __future__ import annotations

from fastapi import APIRouter

from backend.api_keys.router import router as api_keys_router
from backend.audit.router import router as audit_router
from backend.auth.router import router as auth_router
from backend.robots.router import router as robots_router
from backend.users.router import router as users_router

API_PREFIX = "/api/v1"

ROUTERS: list[APIRouter] = [
    auth_router,
    users_router,
    api_keys_router,
    robots_router,
    audit_router,
]

# --- part B (clinical domains): one line per router, e.g. ---------------------------------------
# from backend.patients.router import router as patients_router
# ROUTERS.append(patients_router)
from backend.assessments.router import router as assessments_router  # noqa: E402
from backend.exercises.router import router as exercises_router  # noqa: E402
from backend.patients.router import router as patients_router  # noqa: E402
from backend.plans.router import router as plans_router  # noqa: E402
from backend.sessions.router import router as sessions_router  # noqa: E402
from backend.telemetry.router import router as telemetry_router  # noqa: E402

ROUTERS.append(patients_router)
ROUTERS.append(exercises_router)
ROUTERS.append(plans_router)
ROUTERS.append(sessions_router)
ROUTERS.append(telemetry_router)
ROUTERS.append(assessments_router)

# --- issue 5: robot link (controllers' WebSocket, robot commands) and consoles' live views ------
from backend.link.router import router as link_router  # noqa: E402
from backend.link.router import sessions_router as link_sessions_router  # noqa: E402
from backend.live.router import router as live_router  # noqa: E402

ROUTERS.append(link_router)
ROUTERS.append(link_sessions_router)
ROUTERS.append(live_router)

# --- issue 6: the robots' 3D view (viser page + WebSocket proxy, preview / replay controls) -----
from backend.viz.router import router as viz_router  # noqa: E402

ROUTERS.append(viz_router)

# --- issue 8: reports, exports, FHIR, ROM assessment, clinic webhooks ---------------------------
from backend.reports.router import router as reports_router  # noqa: E402
from backend.reports.router import webhooks_router  # noqa: E402

ROUTERS.append(reports_router)
ROUTERS.append(webhooks_router)

# --- issue 7: the therapist console's exercise designer (read-only workspace drawing) ----------
from backend.designer import router as designer_router  # noqa: E402

ROUTERS.append(designer_router)
