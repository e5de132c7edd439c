"""`pneumarm bench api --json --quick` through the CLI: both servers start, every request is
answered 200, and the JSON has the metrics and the bare-FastAPI peer (no timing asserted)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app


@pytest.mark.slow
def test_bench_api_quick_json() -> None:
    res = CliRunner().invoke(app, ["bench", "api", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "api" and out["command"] == "pneumarm bench api --json --quick"
    m = out["metrics"]
    for key in ("p50_ms", "p99_ms", "rps", "rps_ratio_vs_bare", "session_p99_ms", "session_rps"):
        assert isinstance(m[key], float) and m[key] > 0, key
    assert m["p99_ms"] >= m["p50_ms"]
    assert m["requests_per_endpoint"] > 0 and m["concurrency"] == 50
    assert m["patients_listed"] == 5  # the demo seed
    peer = out["peers"]["bare-fastapi"]
    assert set(peer) == {"rps", "p50_ms", "p99_ms"} and peer["rps"] > 0
    assert m["rps_ratio_vs_bare"] == pytest.approx(m["rps"] / peer["rps"], rel=0.01)
