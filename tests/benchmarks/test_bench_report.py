"""`pneumarm bench report --json --quick` through the CLI: JSON shape, every metric measured
(warm, cold and background paths), the seeded sessions all analysed (the benchmark asserts
it), no peers."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from pneumarm.cli import app


def test_bench_report_quick_json() -> None:
    res = CliRunner().invoke(app, ["bench", "report", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "report" and out["command"] == "pneumarm bench report --json --quick"
    m = out["metrics"]
    for key in ("json_s", "pdf_s", "cold_json_s", "cold_json_pool_started_s", "background_s",
                "json_after_background_s", "pdf_first_s", "metrics_30min_s",
                "json_cpu_s", "pdf_cpu_s", "metrics_30min_cpu_s"):
        assert isinstance(m[key], float) and m[key] > 0, key
    assert m["sessions"] == 12
    assert out["peers"] == {}
    assert any("peers: none" in n for n in out["notes"])
