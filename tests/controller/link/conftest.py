"""Fixtures of the controller link tests: a FakeServer in a thread, robots that stop at the end."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from ctl_link_helpers import Robot

from controller.link.testing import ServerThread


@pytest.fixture
def srv(tmp_path: Path) -> Iterator[ServerThread]:
    s = ServerThread(tmp_path / "server.db")
    s.start()
    yield s
    s.close()


@pytest.fixture
def make_robot(tmp_path: Path) -> Iterator[Callable[..., Robot]]:
    robots: list[Robot] = []

    def make(url: str, **kw: Any) -> Robot:
        r = Robot(url, tmp_path / f"spool-{len(robots)}.db", **kw)
        robots.append(r)
        return r.start()

    yield make
    for r in robots:
        r.stop()
        r.spool.close()
