"""Fixtures for the trajectory tests."""

from __future__ import annotations

import pytest

from controller.model.params import RobotModel, default_robot


@pytest.fixture(scope="session")
def model() -> RobotModel:
    return default_robot()
