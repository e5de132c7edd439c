"""`pneumarm bench ingest|estop --json --quick` through the CLI: JSON shape, nothing lost, every
e-stop delivered (no timing assertions: the machine is shared)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app


def _run(name: str) -> dict:  # type: ignore[type-arg]
    res = CliRunner().invoke(app, ["bench", name, "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out: dict = json.loads(res.stdout.strip().splitlines()[-1])  # type: ignore[type-arg]
    assert out["name"] == name
    assert out["command"] == f"pneumarm bench {name} --json --quick"
    assert out["peers"] == {} and any("no peer" in n for n in out["notes"])
    return out


@pytest.mark.timeout(300)
def test_bench_ingest_quick() -> None:
    m = _run("ingest")["metrics"]
    assert m["lost"] == 0
    assert m["samples_sent"] == 2 * 10 * 500 and m["batches_acked"] == 100
    for key in ("samples_per_s", "bytes_per_sample", "fetch_30min_ms", "db_bytes_per_sample"):
        assert isinstance(m[key], float) and m[key] > 0, key
    # the small-batch phase: 4 robots x 5 s in 50-sample batches, one ack per batch
    assert m["small_lost"] == 0 and m["small_samples_sent"] == 4 * 5 * 500
    assert m["small_batches_acked"] == 4 * 5 * 500 // 50
    for key in ("small_samples_per_s", "small_cpu_s_per_1e6", "small_bytes_per_sample"):
        assert isinstance(m[key], float) and m[key] > 0, key


@pytest.mark.timeout(300)
def test_bench_estop_quick() -> None:
    m = _run("estop")["metrics"]
    assert m["n"] == 30
    assert 0 < m["p50_ms"] <= m["p99_ms"] <= m["max_ms"]
    assert m["answer_p50_ms"] > 0
