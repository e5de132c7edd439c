"""`pneumarm bench viz --json --quick` through the CLI: JSON shape, both cases, sane values."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app

pytestmark = pytest.mark.timeout(300)


def test_bench_viz_quick_json() -> None:
    res = CliRunner().invoke(app, ["bench", "viz", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "viz" and out["command"] == "pneumarm bench viz --json --quick"
    m = out["metrics"]
    assert m["robots"] == 4 and m["viewers_per_robot"] == 3
    for suffix in ("", "_1robot"):
        for key in ("rate_hz", "min_rate_hz", "median_delay_ms", "p95_delay_ms",
                    "median_first_delay_ms", "median_recv_delay_ms", "cpu_pct",
                    "kb_s_per_viewer", "samples_shown", "main_loop_cpu_pct",
                    "viz_loop_cpu_pct", "main_loop_lag_p99_ms", "main_loop_lag_max_ms",
                    "join_lag_max_ms"):  # fmt: skip
            assert isinstance(m[key + suffix], float), key + suffix
        # every viewer got poses, and more than one per 0.1 s burst (pacing works)
        assert m["min_rate_hz" + suffix] > 10.0
        assert 0.0 < m["samples_shown" + suffix] <= 1.0
        assert m["median_first_delay_ms" + suffix] <= m["p95_delay_ms" + suffix]
        # the view's work runs on its own loop thread, not on the one serving the robot links
        assert math.isfinite(m["viz_loop_cpu_pct" + suffix])  # the hub's thread was found
        assert m["main_loop_lag_p99_ms" + suffix] <= m["main_loop_lag_max_ms" + suffix]
    assert m["cpu_pct_unviewed"] >= 0.0 and m["runs"] == 1
    assert out["peers"] == {} and any("peers: none" in n for n in out["notes"])
