"""``pneumarm run`` starts the server with SQLite in the data dir, seeds the demo clinic, makes
the demo robots, prints the URL and the demo login, and stops cleanly (``--once``); a second
run finds the same data and still prints the login."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.timeout(300)
def test_run_once(tmp_path: Path) -> None:
    def run() -> str:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "pneumarm.cli",
                "run",
                "--robots",
                "2",
                "--port",
                "0",
                "--data-dir",
                str(tmp_path),
                "--once",
            ],
            capture_output=True,
            text=True,
            timeout=240,
            check=False,
        )
        assert out.returncode == 0, out.stderr[-2000:]
        return out.stdout

    first = run()
    assert re.search(r"Pneumarm console: http://127\.0\.0\.1:\d+/", first)
    login = re.search(r"login:\s+(\S+@\S+) / (\S+)", first)
    assert login, first
    assert len(re.findall(r"robot:\s+PNEUMARM-DEMO-CLINIC-0[12]", first)) == 2
    assert (tmp_path / "pneumarm.db").exists()
    assert (tmp_path / "demo-login.json").stat().st_mode & 0o077 == 0
    second = run()
    assert f"{login.group(1)} / {login.group(2)}" in second
