"""SQL for robots."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from backend.core.repository import TenantRepository
from backend.models import Robot


class RobotRepository(TenantRepository[Robot]):
    model = Robot
    not_found_name = "robot"
    sort_fields: ClassVar[Mapping[str, Any]] = {
        "serial": Robot.serial,
        "name": Robot.name,
        "created_at": Robot.created_at,
    }

    def serial_taken(self, serial: str) -> bool:
        return self.db.scalars(self.select(Robot.serial == serial)).first() is not None
