"""`pneumarm bench tick --json --quick` through the CLI: JSON shape, both controllers timed."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from pneumarm.cli import app


def test_bench_tick_quick_json() -> None:
    res = CliRunner().invoke(app, ["bench", "tick", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "tick"
    assert out["command"] == "pneumarm bench tick --json --quick"
    m = out["metrics"]
    for key in ("median_us", "p99_us", "runtime_only_median_us", "runtime_only_p99_us"):
        assert isinstance(m[key], float) and m[key] > 0, key
    assert m["p99_us"] >= m["median_us"]
    assert m["ticks"] == 1000 and m["rate_hz"] == 500.0
    assert isinstance(m["meets_goal"], bool)
    assert out["peers"] == {}
    assert any("controller:" in n for n in out["notes"])
    assert any("no external peer" in n for n in out["notes"])
