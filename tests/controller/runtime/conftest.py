"""Fixtures of the runtime tests (the builders live in controller.runtime.testing)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from controller.runtime.testing import Rig, build_rig

RigFactory = Callable[..., Rig[Any]]


@pytest.fixture
def make_rig() -> RigFactory:
    return build_rig
