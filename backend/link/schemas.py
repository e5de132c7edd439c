"""API schemas of the robot-link endpoints."""

from __future__ import annotations

import uuid

from pydantic import BaseModel, Field


class RobotCommandRead(BaseModel):
    """What became of a command sent to a robot."""

    robot_id: uuid.UUID
    session_id: uuid.UUID | None = None
    status: str = Field(description="acked | rejected | offline | timeout | not_delivered")
    delivered: bool = Field(description="the robot acknowledged the command")
    detail: str | None = None
    round_trip_ms: float | None = Field(default=None, description="API -> robot ack, ms")
    steps: list[str] = Field(default_factory=list, description="messages sent, in order")


class RobotLinkRead(BaseModel):
    """Whether a controller is connected for the robot (on any server process) and its state."""

    robot_id: uuid.UUID
    online: bool
    state: str | None = Field(default=None, description="the controller's last reported state")
    session_id: str | None = None
