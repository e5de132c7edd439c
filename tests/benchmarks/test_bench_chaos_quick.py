"""`pneumarm bench chaos --json --quick`: one kill -9 of the server, one kill -9 of the
controller and one link cut during running sessions of a real controller. Checks the
invariants (the protective stop happened and was reported, nothing acknowledged lost, every
session ends in a truthful state); the safe-state times are measured, not asserted."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_bench_chaos_quick_keeps_every_invariant() -> None:
    res = CliRunner().invoke(app, ["bench", "chaos", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "chaos" and out["command"] == "pneumarm bench chaos --json --quick"
    m = out["metrics"]
    assert m["faults_by_kind"] == {"controller_kill": 1, "link_cut": 1, "server_kill": 1}
    assert m["server_restarts"] == 1
    assert m["lost_acked_samples"] == 0 and m["gaps_or_overlaps"] == 0
    assert m["untruthful_sessions"] == 0, m["untruthful"]
    assert m["missing_safe_stop"] == 0, out["faults"]
    assert m["samples_total"] > 0
    for f in out["faults"]:
        if f["kind"] == "controller_kill":
            assert f["status_after"] == "aborted" and f["spool_replayed"] and f["lost_acked"] == 0
        else:
            for r in f["robots"]:
                assert r["state_when_back"] == "holding" and r["safe_state_ms"] is not None
                assert r["session_left_running"]
    assert m["goal_all_invariants"] is True
