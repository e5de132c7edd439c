"""Robot schemas."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any, Literal

from pydantic import Field

from backend.core.schemas import InputSchema, ReadSchema

RobotStatus = Literal["offline", "idle", "running", "fault", "maintenance"]
#: The packaged robot description's identifier (its file's ``config_version``, also the file's
#: name): the default of a robot record, what a controller on the packaged file reports.
DEFAULT_CONFIG_VERSION = "pneumarm-2022"
SERIAL_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._\-]{0,99}$"


class RobotCreate(InputSchema):
    serial: str = Field(pattern=SERIAL_PATTERN, description="Letters, digits, . _ -")
    name: str = Field(default="", max_length=200, pattern=r"^[^\x00-\x1f\x7f]*$")
    config_version: str = Field(default=DEFAULT_CONFIG_VERSION, pattern=r"^[A-Za-z0-9._\-]{1,100}$")


class RobotUpdate(InputSchema):
    name: str | None = Field(default=None, max_length=200, pattern=r"^[^\x00-\x1f\x7f]*$")
    config_version: str | None = Field(default=None, pattern=r"^[A-Za-z0-9._\-]{1,100}$")
    calibration: dict[str, float] | None = Field(
        default=None, max_length=100, description="Calibration offsets/gains (SI units)"
    )
    status: Literal["offline", "maintenance"] | None = Field(
        default=None, description="Only offline/maintenance can be set by hand"
    )


class RobotRead(ReadSchema):
    id: uuid.UUID
    clinic_id: uuid.UUID
    serial: str
    name: str
    config_version: str
    calibration: dict[str, Any]
    status: RobotStatus
    has_token: bool = False
    token_created_at: dt.datetime | None
    last_seen_at: dt.datetime | None
    created_at: dt.datetime


class RobotCreated(RobotRead):
    token: str = Field(description="The controller token rt_<id>_<secret>: shown only this once")
