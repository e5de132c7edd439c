"""`pneumarm bench ik --json --quick` through the CLI: JSON shape and 100 % success."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from pneumarm.cli import app


def test_bench_ik_quick_json() -> None:
    res = CliRunner().invoke(app, ["bench", "ik", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "ik"
    assert out["command"] == "pneumarm bench ik --json --quick"
    m = out["metrics"]
    for key in ("scalar_us", "vector_ns_per_point", "success_rate", "speedup_vs_fastest_peer"):
        assert isinstance(m[key], float) and m[key] > 0, key
    assert m["targets"] == 100 and m["vector_points"] == 10_000
    assert m["success_rate"] == 1.0
    assert m["vector_success_rate"] == 1.0
    assert m["max_err_m"] < 1e-9
    peers = out["peers"]
    assert set(peers) == {
        "ikpy inverse_kinematics, default initial guess",
        "ikpy inverse_kinematics, mid-range initial guess",
    }
    for p in peers.values():
        assert p["n"] == 100
        assert 0.0 <= p["success_rate"] <= 1.0
        assert p["scalar_us"] > 0
    fastest = min(p["scalar_us"] for p in peers.values())
    worst_ours = max(m["scalar_us"], m["scalar_us_after_peers"])
    assert abs(m["speedup_vs_fastest_peer"] - fastest / worst_ours) < 1e-9 * fastest
    assert out["notes"]
