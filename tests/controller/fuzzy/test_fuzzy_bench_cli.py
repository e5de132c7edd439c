"""`pneumarm bench fuzzy --json --quick` through the CLI: JSON shape, accuracy figures, peers."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app


@pytest.mark.filterwarnings("ignore:Passing more than 2 positional arguments:DeprecationWarning")
def test_bench_fuzzy_quick_json() -> None:
    res = CliRunner().invoke(app, ["bench", "fuzzy", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "fuzzy"
    assert out["command"] == "pneumarm bench fuzzy --json --quick"
    m = out["metrics"]
    for key in ("eval_us", "eval_flex_only_us", "exact_eval_us", "speedup_vs_fastest_peer"):
        assert isinstance(m[key], float) and m[key] > 0, key
    assert m["eval_n_calls"] == 3000
    assert m["table_points"] == 2049
    # accuracy is deterministic (timings are not asserted)
    assert m["max_abs_dev"] < 2e-5
    assert m["compiled_vs_exact_max_abs_dev"] < 2e-5
    assert m["exact_max_abs_dev"] < 1e-7  # vs a 20 001-point brute-force grid in quick mode
    assert m["max_abs_dev_vs_skfuzzy_cs"] < 2e-4
    assert m["max_abs_dev_vs_skfuzzy_functional"] < 2e-4
    assert m["antagonist_max_abs"] < 1e-12
    assert abs(m["saturation"] - 8 / 9) < 1e-12
    peers = out["peers"]
    assert set(peers) == {"skfuzzy ControlSystemSimulation", "skfuzzy functional"}  # quick
    for p in peers.values():
        assert p["eval_us"] > 0 and p["n_calls"] > 0
        assert p["max_abs_dev"] < 2e-4
        assert p["antagonist_max_abs"] < 1e-12
    fastest = min(p["eval_us"] for p in peers.values())
    assert abs(m["speedup_vs_fastest_peer"] - fastest / m["eval_us"]) < 1e-9 * fastest
    assert m["fastest_peer"] in peers
    assert any("quick mode" in n for n in out["notes"])
