"""``pneumarm controller``: its help names every option; bad options exit 2 with the reason."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app

runner = CliRunner()


def test_help_explains_every_option() -> None:
    r = runner.invoke(app, ["controller", "--help"], env={"COLUMNS": "200"})
    assert r.exit_code == 0
    for opt in ("--server", "--robot-id", "--token", "PNEUMARM_ROBOT_TOKEN", "--sim",
                "--patient", "--seed", "--hardware", "--config", "--rate", "--spool",
                "--ca-file", "--robot-file", "--config-version", "--backoff-max"):  # fmt: skip
        assert opt in r.output, opt


@pytest.mark.parametrize(
    ("args", "env", "why"),
    [
        (["--sim", "--hardware", "nidaq"], {"PNEUMARM_ROBOT_TOKEN": "t"}, "exactly one of"),
        ([], {"PNEUMARM_ROBOT_TOKEN": "t"}, "exactly one of"),
        (["--hardware", "labjack"], {"PNEUMARM_ROBOT_TOKEN": "t"}, "unknown --hardware"),
        (["--sim"], {}, "no token"),
        (["--sim", "--rate", "100"], {"PNEUMARM_ROBOT_TOKEN": "t"}, "rate_hz must be in"),
        (["--sim", "--patient", "dragon"], {"PNEUMARM_ROBOT_TOKEN": "t"}, "unknown patient"),
    ],
)
def test_bad_options_exit_2_with_the_reason(
    args: list[str], env: dict[str, str], why: str, tmp_path: object
) -> None:
    base = ["controller", "--server", "ws://127.0.0.1:1", "--robot-id", "R-1",
            "--spool", f"{tmp_path}/s.db"]  # fmt: skip
    r = runner.invoke(app, [*base, *args], env={"PNEUMARM_ROBOT_TOKEN": "", **env})
    assert r.exit_code == 2, r.output
    assert why in r.output, r.output


def test_a_bad_server_url_exits_2(tmp_path: object) -> None:
    r = runner.invoke(
        app,
        ["controller", "--server", "ftp://x", "--robot-id", "R", "--token", "t", "--sim",
         "--spool", f"{tmp_path}/s.db"],
    )  # fmt: skip
    assert r.exit_code == 2 and "scheme must be" in r.output
