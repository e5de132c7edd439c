"""The physical-limits analysis (``python -m controller.validation.limits``): its quick report
keeps the invariants a lower bound and an achieved run must keep, and the bound is computed
from the twin's own parameters (it moves when they do)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from controller.model import default_robot, units
from controller.plant import layout as lay
from controller.plant.pack import pack
from controller.plant.params import TwinParams
from controller.plant.patient import patient_preset
from controller.plant.valves import chamber_update, mass_flow
from controller.validation.limits import (
    ChamberBound,
    limits_report,
    render_limits,
    step_bound,
)

ROBOT = default_robot()
D = units.deg
SHOULDER_START = np.array([D(-60.0), D(30.0)])


@pytest.fixture(scope="module")
def report() -> dict[str, Any]:
    return limits_report(seed=1, patient="passive", quick=True)


def test_bounds_never_exceed_what_was_achieved(report: dict[str, Any]) -> None:
    steps = {(s["joint"], s["direction"]): s for s in report["steps"]}
    assert set(steps) == {("shoulder", "up"), ("elbow", "up")}
    for s in steps.values():
        assert 0.0 < s["bound_any_path_s"] <= s["bound_s"] <= s["bound_twin_start_s"]
        bb = s["bang_bang_s"]
        assert bb is not None, s
        # the bang-bang run starts from the twin's start pair: its bound applies to it
        assert s["bound_twin_start_s"] <= bb
        # the controller may overshoot: only the path-free bound applies to it
        if s["closed_loop_s"] is not None:
            assert s["bound_any_path_s"] <= s["closed_loop_s"]
        assert s["bound_over_goal"] == (s["bound_s"] > s["goal_s"])
        assert s["achieved_meets_goal"] == (bb <= s["goal_s"])
        # the achieved run really ended inside the band, at pressures the supply can give
        assert abs(s["bang_bang"]["final_deg"] - s["target_deg"]) <= 1.0
        assert 0.0 <= s["bang_bang"]["final_kpa"][0] <= report["supply_kpa"] + 1.0
        # the bound's end pair lies within the supply
        assert all(0.0 <= p <= report["supply_kpa"] + 1e-6 for p in s["end_kpa"])


def test_saturation_figures_are_consistent(report: dict[str, Any]) -> None:
    kinds = [t["kind"] for t in report["tracking"]]
    assert kinds == ["track", "cartesian"]
    for tr in report["tracking"]:
        assert tr["max_error"] > 0.0
        assert len(tr["at_worst"]) == (2 if tr["kind"] == "cartesian" else 1)
        for a in tr["at_worst"]:
            shares = [a[k] for k in a if k.startswith("share_")]
            assert len(shares) == 3
            assert all(0.0 <= v <= 1.0 for v in shares)
            assert a["share_both_full_duty"] <= min(
                a["share_flexion_full_duty"], a["share_extension_full_duty"]
            )
            both = a["both_full_duty_before_s"]
            assert 0.0 <= both <= a["flexion_full_duty_before_s"]
            assert both <= a["extension_full_duty_before_s"]
            assert both <= a["t_s"]
            assert all(abs(u) <= 1.0 for u in a["u"])
            # full duty before the instant means |u| = 1 at the instant
            if a["flexion_full_duty_before_s"] > 0.0:
                assert abs(a["u"][0]) >= 0.999
            assert all(p is None or -5.0 <= p <= report["supply_kpa"] + 5.0
                       for p in a["pressure_kpa"])  # fmt: skip
    track = report["tracking"][0]["at_worst"][0]
    assert abs(track["error_deg"]) == pytest.approx(report["tracking"][0]["max_error"], abs=0.01)
    text = render_limits(report)
    assert "bound" in text and "bang-bang" in text and track["needs"] in text


def test_bound_follows_the_twin_parameters() -> None:
    params = TwinParams.sample(1, ROBOT)
    base = step_bound(params, "passive-80kg", 0, SHOULDER_START, D(-30.0))
    hi = replace(params, gas=replace(params.gas, supply_pressure=0.30e6))
    lo = replace(params, gas=replace(params.gas, supply_pressure=0.21e6))
    b_hi = step_bound(hi, "passive-80kg", 0, SHOULDER_START, D(-30.0))
    b_lo = step_bound(lo, "passive-80kg", 0, SHOULDER_START, D(-30.0))
    assert b_hi.bound_s < base.bound_s < b_lo.bound_s
    # smaller supply valves (flexion couple's) make the fill-limited step slower
    valves = list(params.valves)
    valves[0] = replace(valves[0], conductance=valves[0].conductance / 2.0)
    slow = replace(params, valves=tuple(valves))
    b_slow = step_bound(slow, "passive-80kg", 0, SHOULDER_START, D(-30.0))
    assert base.limiting == "flexion couple"
    assert b_slow.bound_s > base.bound_s
    # a heavier arm needs more pressure at the target: a longer bound
    heavy = step_bound(params, "passive-100kg", 0, SHOULDER_START, D(-30.0))
    assert heavy.end_kpa[0] > base.end_kpa[0]


def test_chamber_bound_is_below_and_close_to_the_twins_fill() -> None:
    """At constant volume the bound is the twin's own fill law: the twin's chamber update with
    the supply valve fully open takes no less, and barely more."""
    params = TwinParams.nominal(ROBOT)
    pk = pack(params, patient_preset("passive-80kg"))
    p = pk.p
    v = 2.0e-3
    ch = ChamberBound(pk, 0, v, v)
    p0, p1 = 90e3, 200e3
    patm, ps = float(p[lay.P_PATM]), float(p[lay.P_PREG])
    kt = math.sqrt(float(p[lay.P_T0] / p[lay.P_TS]))
    rt = float(p[lay.P_RGAS] * p[lay.P_TS])
    h = 1e-4
    pa, t = p0 + patm, 0.0
    while pa < p1 + patm:
        m_in = mass_flow(float(p[lay.P_VC]), float(p[lay.P_VB]), float(p[lay.P_BLAM]),
                         float(p[lay.P_VM]), ps, pa, float(p[lay.P_RHO0]), kt)  # fmt: skip
        pa = chamber_update(pa, v, v, m_in, 0.0, float(p[lay.P_AIN]), 1.0, 1.0, rt, h)
        t += h
    bound = ch.time(p0, v, p1, v)
    assert bound <= t
    assert bound > 0.97 * t
    # venting back down is bounded the same way
    assert ch.time(p1, v, p0, v) > 0.0
    assert ch.time(p0, v, p0, v) == 0.0
