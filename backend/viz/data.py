"""Database reads of the 3D view (blocking: call them in a worker thread). Everything is scoped
to one clinic: another clinic's robot, session or patient is "not found".

- :func:`viewer_robot`: the logged-in user (session cookie) allowed to view a robot, for the
  WebSocket proxy (raises :class:`Denied` with 401 / 404);
- :func:`robot_ref` / :func:`robot_model`: the robot and its geometry (from its config file);
- :func:`session_context`: a session's patient (arm, ROM) and reference hand path;
- :func:`patient_arm`: a patient as the scene draws it.
"""

from __future__ import annotations

import logging
import re
import uuid
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from sqlalchemy.orm import Session

from backend.core.db import Database
from backend.core.security import Principal
from backend.models.core import Robot
from backend.patients.repository import PatientRepository
from backend.patients.service import patient_envelope, patient_profile
from backend.robots.repository import RobotRepository
from backend.sessions.repository import SessionRepository
from backend.viz.scene import PatientArm
from controller.model.params import DEFAULT_ROBOT_FILE, ConfigError, RobotModel, load_robot
from controller.trajectory import ExerciseSpec, TrajectoryError, plan

__all__ = [
    "Denied",
    "RobotRef",
    "SessionContext",
    "patient_arm",
    "robot_model",
    "robot_ref",
    "session_context",
    "viewer_robot",
]

log = logging.getLogger("pneumarm.viz")
REFERENCE_POINTS = 400
_CONFIG_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


class Denied(Exception):
    """A viewer refused: ``status`` 401 (no or ended login) or 404 (no such robot here)."""

    def __init__(self, status: int, detail: str) -> None:
        super().__init__(detail)
        self.status, self.detail = status, detail


@dataclass(frozen=True, slots=True)
class RobotRef:
    """A robot as the view needs it (no token, no calibration)."""

    id: uuid.UUID
    clinic_id: uuid.UUID
    serial: str
    name: str
    config_version: str

    @property
    def key(self) -> str:
        return str(self.id)

    @property
    def label(self) -> str:
        return f"{self.name} ({self.serial})" if self.name else self.serial

    @classmethod
    def of(cls, r: Robot) -> RobotRef:
        return cls(r.id, r.clinic_id, r.serial, r.name or "", r.config_version or "")


@dataclass(frozen=True)
class SessionContext:
    """What a running session adds to the scene: the patient and the reference hand path
    (M, 2) m (one pass of the planned exercise; None if it cannot be planned)."""

    session_id: str
    patient: PatientArm | None
    reference: npt.NDArray[np.float64] | None


@lru_cache(maxsize=32)
def robot_model(config_version: str) -> RobotModel:
    """The geometry of a robot from ``controller/model/robots/<config_version>.toml``; the
    default robot (logged) when the name is unknown or its file is invalid."""
    if _CONFIG_NAME.match(config_version or ""):
        path = DEFAULT_ROBOT_FILE.with_name(f"{config_version}.toml")
        if path.is_file():
            try:
                return load_robot(path)
            except ConfigError as exc:
                log.warning("viz: robot config %s is invalid (%s); drawing the default", path, exc)
    if config_version != DEFAULT_ROBOT_FILE.stem:
        log.warning("viz: no robot config %r; drawing the default robot", config_version)
    return load_robot(DEFAULT_ROBOT_FILE)


def robot_ref(db: Session, clinic_id: uuid.UUID, robot_id: uuid.UUID) -> RobotRef:
    """The robot of ``clinic_id`` (NotFoundError -> 404 otherwise)."""
    return RobotRef.of(RobotRepository(db, clinic_id).get_or_404(robot_id))


def viewer_robot(
    database: Database, token: str | None, robot_id: str
) -> tuple[Principal, RobotRef]:
    """The user logged in with session ``token`` and the robot ``robot_id`` of their clinic.
    Raises :class:`Denied` (401 without a valid login, 404 for a robot not in the clinic)."""
    from backend.auth.service import session_principal

    if not token:
        raise Denied(401, "log in first (no session cookie)")
    with database.reader() as db:
        principal = session_principal(db, token)
        if principal is None:
            raise Denied(401, "the session is unknown or has ended")
        try:
            rid = uuid.UUID(robot_id)
        except ValueError:
            raise Denied(404, f"robot {robot_id} not found") from None
        robot = RobotRepository(db, principal.clinic_id).get(rid)
        if robot is None:
            raise Denied(404, f"robot {robot_id} not found")
        return principal, RobotRef.of(robot)


def patient_arm(
    db: Session, clinic_id: uuid.UUID, patient_id: uuid.UUID, model: RobotModel
) -> PatientArm:
    """A patient of ``clinic_id`` as drawn (404 otherwise): segment lengths and ROM."""
    p = PatientRepository(db, clinic_id).get_or_404(patient_id)
    return PatientArm(p.upper_arm_length, p.forearm_length, patient_envelope(p, model))


def session_context(
    database: Database, clinic_id: uuid.UUID, session_id: str, model: RobotModel
) -> SessionContext | None:
    """The patient and reference path of session ``session_id`` (None if not in the clinic)."""
    try:
        sid = uuid.UUID(str(session_id))
    except ValueError:
        return None
    with database.reader() as db:
        repo = SessionRepository(db, clinic_id)
        s = repo.get(sid)
        if s is None:
            return None
        patient = PatientRepository(db, clinic_id).get(s.patient_id)
        version = repo.versions_of([s.exercise_version_id]).get(s.exercise_version_id)
        arm = profile = None
        if patient is not None:
            profile = patient_profile(patient, model)
            arm = PatientArm(patient.upper_arm_length, patient.forearm_length, profile.envelope)
        ref = None
        if version is not None:
            try:
                spec = ExerciseSpec.model_validate(version.spec)
                planned = plan(spec, None, model, None, profile)
                t = np.linspace(0.0, max(planned.pass_duration, 1e-6), REFERENCE_POINTS)
                ref = np.asarray(planned.evaluate(t).p, dtype=np.float64)
            except (TrajectoryError, ValueError) as exc:
                log.info("viz: session %s reference not drawn: %s", sid, exc)
        return SessionContext(str(sid), arm, ref)
