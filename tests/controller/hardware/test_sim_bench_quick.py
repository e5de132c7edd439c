"""`pneumarm bench twin --quick` runs (so the benchmark cannot rot); no timing assertions."""

from __future__ import annotations

from benchmarks import twin


def test_twin_benchmark_quick_mode() -> None:
    res = twin.run(quick=True)
    m = res["metrics"]
    assert res["name"] == "twin" and res["peers"] == {}
    for key in ("realtime_factor", "substep_us", "tick_us", "pure_python_substep_us"):
        assert m[key] > 0.0
    assert m["substeps_per_tick"] == 20.0
    assert any("no external peer" in n for n in res["notes"])
