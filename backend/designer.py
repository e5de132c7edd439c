"""``GET /api/v1/designer/workspace``: what the exercise designer draws (read-only).

The robot's sagittal-plane workspace (the FK image of the machine's joint rectangle,
:func:`controller.kinematics.workspace.workspace_boundary`) and, with ``patient_id``, the part
a patient may reach: the FK image of the patient's ROM rectangle intersected with the machine's
(the same envelope :func:`backend.patients.service.patient_envelope` gives the planner and the
controller), drawn with the robot's link lengths (the arm is strapped to the robot's links, so
the handle position is the robot's FK). Both are closed polygons, counter-clockwise.

API units at this edge: mm and degrees (``_mm``, ``_deg``), speeds mm/s; frame of
docs/conventions.md (origin on the shoulder axis, x forward, y up). Nothing is stored; reading
a patient's ROM writes a ``patient.read`` audit entry (``purpose: exercise.designer``).
"""

from __future__ import annotations

import dataclasses
import math
import uuid
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, Query, Request
from pydantic import BaseModel, Field

from backend.audit import record
from backend.core.deps import DbSession, require_scope
from backend.core.errors import PermissionDeniedError, problem_responses
from backend.core.security import Principal
from backend.patients.repository import PatientRepository
from backend.patients.service import patient_envelope
from controller.kinematics.workspace import workspace_bbox, workspace_boundary
from controller.model import units
from controller.model.params import JointLimits, RobotModel, default_robot
from controller.model.patient import PatientEnvelope
from controller.trajectory.spec import ADL_PRESETS

__all__ = ["WorkspaceRead", "router", "workspace_of"]

router = APIRouter(
    prefix="/designer", tags=["exercise designer"], responses=problem_responses(401, 403, 404, 422)
)
Reader = Annotated[Principal, Depends(require_scope("read:exercises"))]


class RangeDegRead(BaseModel):
    shoulder_min_deg: float
    shoulder_max_deg: float
    elbow_min_deg: float
    elbow_max_deg: float


class BBoxMm(BaseModel):
    x_min_mm: float
    x_max_mm: float
    y_min_mm: float
    y_max_mm: float


class RegionRead(BaseModel):
    """One reachable region: its joint ranges and its boundary polygon."""

    range: RangeDegRead
    boundary_mm: list[tuple[float, float]] = Field(
        description="Closed polygon [x, y], mm (last point = first), counter-clockwise"
    )
    bbox: BBoxMm
    max_ee_speed_mm_s: float


class WorkspaceRead(BaseModel):
    robot: str = Field(description="Robot configuration (config_version)")
    upper_arm_mm: float = Field(description="Link 1 (shoulder to elbow), mm")
    forearm_mm: float = Field(description="Link 2 (elbow to handle), mm")
    step_deg: float = Field(description="Joint step of the polygon vertices, deg")
    machine: RegionRead
    patient_id: uuid.UUID | None
    patient: RegionRead | None = Field(
        description="The part inside the patient's ROM (null without patient_id)"
    )
    adl_presets: list[str]


def _range(model: RobotModel) -> RangeDegRead:
    return RangeDegRead(
        shoulder_min_deg=units.to_deg(model.shoulder.lower),
        shoulder_max_deg=units.to_deg(model.shoulder.upper),
        elbow_min_deg=units.to_deg(model.elbow.lower),
        elbow_max_deg=units.to_deg(model.elbow.upper),
    )


def _region(model: RobotModel, step: float, max_ee_speed: float) -> RegionRead:
    poly = np.round(units.to_mm(workspace_boundary(model, step)), 2)
    box = workspace_bbox(model)
    return RegionRead(
        range=_range(model),
        boundary_mm=[(float(x), float(y)) for x, y in poly],
        bbox=BBoxMm(
            x_min_mm=units.to_mm(box.x_min),
            x_max_mm=units.to_mm(box.x_max),
            y_min_mm=units.to_mm(box.y_min),
            y_max_mm=units.to_mm(box.y_max),
        ),
        max_ee_speed_mm_s=units.to_mm(max_ee_speed),
    )


def _restricted(model: RobotModel, env: PatientEnvelope) -> RobotModel:
    """``model`` with its joint limits narrowed to ``env`` (already inside the machine's)."""
    return dataclasses.replace(
        model,
        shoulder=JointLimits(model.shoulder.name, env.shoulder_min, env.shoulder_max),
        elbow=JointLimits(model.elbow.name, env.elbow_min, env.elbow_max),
    )


def workspace_of(
    model: RobotModel, envelope: PatientEnvelope | None, step: float
) -> tuple[RegionRead, RegionRead | None]:
    """(machine region, patient region or None); ``step`` rad between polygon vertices."""
    machine = _region(model, step, model.max_ee_speed)
    if envelope is None:
        return machine, None
    return machine, _region(_restricted(model, envelope), step, envelope.max_ee_speed)


@router.get(
    "/workspace",
    response_model=WorkspaceRead,
    summary="The robot's workspace and the part inside a patient's ROM (for drawing)",
)
def get_workspace(
    db: DbSession,
    principal: Reader,
    request: Request,
    patient_id: Annotated[
        uuid.UUID | None, Query(description="Also the part inside this patient's ROM")
    ] = None,
    step_deg: Annotated[
        float, Query(ge=0.5, le=15.0, description="Joint step of the polygon vertices, deg")
    ] = 2.0,
) -> WorkspaceRead:
    model = default_robot()
    envelope: PatientEnvelope | None = None
    if patient_id is not None:
        if not principal.has_scope("read:patients"):
            raise PermissionDeniedError("the API key lacks the scope 'read:patients'")
        patient = PatientRepository(db, principal.clinic_id).get_or_404(patient_id)
        envelope = patient_envelope(patient, model)
        record(
            db, principal, "patient.read", "patient", patient.id, request,
            {"purpose": "exercise.designer"},
        )  # fmt: skip
    step = math.radians(step_deg)
    machine, region = workspace_of(model, envelope, step)
    return WorkspaceRead(
        robot=model.config_version,
        upper_arm_mm=units.to_mm(model.l1),
        forearm_mm=units.to_mm(model.l2),
        step_deg=step_deg,
        machine=machine,
        patient_id=patient_id,
        patient=region,
        adl_presets=list(ADL_PRESETS),
    )
