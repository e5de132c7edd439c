"""One truth for versions on the robot link: the packaged robot file's config_version is the
identifier the console's records default to and the controller reports; the server stores
what a robot reports and refuses a mismatch naming both; a protocol v1 peer (float32 time) is
refused at the handshake."""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

import pytest

from controller.protocol import PROTOCOL_VERSION, ErrorMsg, Welcome

pytestmark = pytest.mark.timeout(60)


def _reported(lw: Any, r: Any) -> tuple[str, str | None]:
    from backend.models import Robot

    with lw.app.state.db.reader() as s:
        row = s.get(Robot, uuid.UUID(r.id))
        assert row is not None
        return row.config_version, row.reported_config_version


def test_the_packaged_robot_file_and_the_console_agree(tmp_path: Path) -> None:
    from backend.models import Robot
    from backend.robots.schemas import DEFAULT_CONFIG_VERSION, RobotCreate
    from controller.link.build import ControllerOptions, build_agent
    from controller.link.config import LinkConfig
    from controller.model.params import DEFAULT_ROBOT_FILE, default_robot

    model = default_robot()
    assert model.config_version == DEFAULT_ROBOT_FILE.stem == DEFAULT_CONFIG_VERSION
    assert RobotCreate(serial="X").config_version == DEFAULT_CONFIG_VERSION
    assert Robot.__table__.c.config_version.default.arg == DEFAULT_CONFIG_VERSION
    # the controller reports its robot file's config_version unless told otherwise
    link = LinkConfig(server="ws://127.0.0.1:1", robot_id="R", token="t")
    agent = build_agent(ControllerOptions(link=link, spool=tmp_path / "s.db"))
    try:
        assert agent.hello(1).robot_config_version == DEFAULT_CONFIG_VERSION
        assert agent.hello(2).protocol_version == PROTOCOL_VERSION == 2
    finally:
        agent.spool.close()
    other = tmp_path / "rebuilt.toml"
    other.write_text(
        DEFAULT_ROBOT_FILE.read_text().replace(
            'config_version = "pneumarm-2022"', 'config_version = "pneumarm-2022-rebuilt-1"'
        )
    )
    agent = build_agent(ControllerOptions(link=link, spool=tmp_path / "t.db", robot_file=other))
    try:
        assert agent.hello(1).robot_config_version == "pneumarm-2022-rebuilt-1"
    finally:
        agent.spool.close()


def test_reported_config_is_stored_and_a_mismatch_refused_with_both_named(lw: Any) -> None:
    r = lw.robot()
    assert _reported(lw, r) == ("pneumarm-2022", None)
    f = lw.fake(r)  # the fake reports pneumarm-2022 like the packaged file
    assert isinstance(f.welcome, Welcome)
    assert _reported(lw, r) == ("pneumarm-2022", "pneumarm-2022")
    f.close()
    # the robot was rebuilt, its controller runs another file: refused, and it is on record
    g = lw.fake(r, connect=False, config_version="pneumarm-2022-rebuilt-1")
    out = g.connect()
    assert isinstance(out, ErrorMsg) and out.code == "rejected"
    assert g.robot.close_code == 4409
    assert "'pneumarm-2022-rebuilt-1'" in out.message and "'pneumarm-2022'" in out.message
    assert r.serial in out.message and "PATCH /api/v1/robots/" in out.message
    assert _reported(lw, r) == ("pneumarm-2022", "pneumarm-2022-rebuilt-1")
    assert not lw.online(r)
    # the admin updates the record: the same controller is accepted
    resp = lw.clients.a_admin.patch(
        f"/api/v1/robots/{r.id}", json={"config_version": "pneumarm-2022-rebuilt-1"}
    )
    assert resp.status_code == 200, resp.text
    h = lw.fake(r, config_version="pneumarm-2022-rebuilt-1")
    assert isinstance(h.welcome, Welcome)
    h.close()


def test_a_protocol_v1_peer_is_refused_at_the_handshake(lw: Any) -> None:
    r = lw.robot()
    f = lw.fake(r, connect=False, protocol_version=1)
    out = f.connect()
    assert isinstance(out, ErrorMsg) and out.code == "incompatible"
    assert f.robot.close_code == 4426
    assert "v1" in out.message and f"v{PROTOCOL_VERSION}" in out.message
    assert not lw.online(r)
