"""`pneumarm bench estop_controller --json --quick` through the CLI: JSON shape and every e-stop
reached the valves (no timing assertions: the machine is shared)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_bench_estop_controller_quick() -> None:
    res = CliRunner().invoke(app, ["bench", "estop_controller", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "estop_controller"
    assert out["command"] == "pneumarm bench estop_controller --json --quick"
    m = out["metrics"]
    assert m["n"] == 20 and m["rate_hz"] == 500.0
    assert 0 < m["p50_ms"] <= m["p99_ms"] <= m["max_ms"]
    assert m["send_p50_ms"] > 0
    assert out["peers"] == {} and any("no peer" in n for n in out["notes"])
