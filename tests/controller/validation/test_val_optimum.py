"""The open-loop optimum (``python -m controller.validation.optimum``): the schedule replaces
exactly the named couples from t0 on, the errors are the validate's, a run branched from a
snapshot is the whole run, the search never reports worse than where it started."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.control.base import ControlInput, Controller
from controller.model import default_robot, units
from controller.validation.experiments import find_experiment
from controller.validation.optimum import (
    CASES,
    QUICK_CASE,
    SCHEDULES,
    OptimumCase,
    Schedule,
    _horizon,
    _horizon_end,
    _Problem,
    _smooth_max,
    _window,
    case_error,
    main,
    optimise,
    receding,
    replay,
    segment_starts,
    to_couples,
    to_variables,
)
from controller.validation.run import ValidationConfig
from controller.validation.scoring import score

MODEL = default_robot()


class _Const(Controller):
    name = "const"

    def __init__(self) -> None:
        self.resets = 0

    def reset(self, q: np.ndarray) -> None:
        self.resets += 1

    def update(self, inp: ControlInput) -> np.ndarray:
        return np.array([0.1, 0.2, 0.3, 0.4])


def _inp(t: float) -> ControlInput:
    z = np.zeros(2)
    return ControlInput(t=t, dt=0.005, q_ref=z, qd_ref=z, qdd_ref=z, q=z, qd=z)


def test_schedule_replaces_only_its_couples_from_t0() -> None:
    inner = _Const()
    vals = np.array([[0.5, -0.5, 2.0], [-1.0, 0.0, 1.0]])  # the elbow's two couples
    s = Schedule(inner, (1,), np.array([1.0, 1.5, 2.0]), vals)
    s.reset(np.zeros(2))
    assert inner.resets == 1
    assert s.update(_inp(0.99)).tolist() == [0.1, 0.2, 0.3, 0.4]
    assert s.update(_inp(1.0)).tolist() == [0.1, 0.2, 0.5, -1.0]
    assert s.update(_inp(1.6)).tolist() == [0.1, 0.2, -0.5, 0.0]
    assert s.update(_inp(1.4999999999999998)).tolist() == [0.1, 0.2, -0.5, 0.0]  # rounding
    # the last segment holds to the end, clipped to [-1, 1]
    assert s.update(_inp(9.0)).tolist() == [0.1, 0.2, 1.0, 1.0]
    with pytest.raises(ValueError, match="shape"):
        Schedule(inner, (0, 1), np.array([1.0, 1.5, 2.0]), vals)
    # additive: a correction of the inner commands, the sum clipped
    a = Schedule(inner, (1,), np.array([1.0, 1.5, 2.0]), vals, additive=True)
    assert a.update(_inp(0.5)).tolist() == [0.1, 0.2, 0.3, 0.4]
    assert a.update(_inp(1.0)).tolist() == pytest.approx([0.1, 0.2, 0.8, -0.6])
    assert a.update(_inp(9.0)).tolist() == pytest.approx([0.1, 0.2, 1.0, 1.0])


def test_segments_and_variables() -> None:
    case = CASES["step_shoulder"]
    st = segment_starts(case, 20.0)
    # 0.5 s in the hold from 6 s, 0.1 s from the step down at 12 s to 15 s, then one to the end
    assert st[0] == 6.0 and st[11] == pytest.approx(11.5) and st[12] == pytest.approx(12.0)
    assert np.allclose(np.diff(st[12:]), 0.1) and st[-2:].tolist() == pytest.approx([14.9, 15.0])
    assert segment_starts(QUICK_CASE, 9.0).tolist() == [2.0, 4.0, 6.0, 8.0]
    u = np.array([[0.5, -1.0, 0.2], [-0.5, 1.0, 0.6]])
    z = to_variables(u)
    assert z[:, 0].tolist() == [0.5, 0.0]  # pure differential (the mirror)
    assert z[:, 2].tolist() == pytest.approx([-0.2, 0.4])
    assert np.allclose(to_couples(z), u)
    assert to_couples(np.array([[1.0], [1.0]])).tolist() == [[1.0], [0.0]]  # clipped
    back = OptimumCase("b", "step_sh_30", (0,), 6.0, ((5.0, 0.5),), 1.0)
    with pytest.raises(ValueError, match="forward"):
        segment_starts(back, 20.0)


def test_case_error_is_the_validate_figure_and_the_step_windows() -> None:
    ex = find_experiment(MODEL, 200.0, "step_sh_30", quick=False)
    up, down = ex.reference.windows
    assert up.label.endswith("up") and down.label.endswith("down")
    case = CASES["step_shoulder"]
    # a synthetic record: 2 deg off each target until 2.5 s after its step, then 0.5 / 0.7 deg
    t = ex.reference.t
    q = ex.reference.q.copy()
    for w, late in ((down, 0.7), (up, 0.5)):  # the step instant is the up window's last
        m = (t >= w.t0) & (t <= w.t1)
        q[m, 0] = w.target + np.where(t[m] < w.t0 + 2.5, units.deg(2.0), units.deg(late))

    class _Rec:
        pass

    rec = _Rec()
    rec.t, rec.q_true, rec.q_ref = t, q, ex.reference.q  # type: ignore[attr-defined]
    e = case_error(case, ex, rec, MODEL)  # type: ignore[arg-type]
    assert float(np.max(e)) == pytest.approx(0.7)
    assert float(np.min(e)) == pytest.approx(0.5)
    # the step instant ends the up window: validate's time_to_target scores it, so do we
    q[t == up.t1, 0] = up.target + units.deg(1.5)
    e = case_error(case, ex, rec, MODEL)  # type: ignore[arg-type]
    assert float(np.max(e)) == pytest.approx(1.5)
    assert find_experiment(MODEL, 200.0, "sweep_circle_100", quick=False).kind == "cartesian"
    with pytest.raises(ValueError, match="no experiment"):
        find_experiment(MODEL, 200.0, "nothing", quick=False)


def test_case_error_is_what_validate_scores() -> None:
    """On real runs: the joint error and the hand error (also of a partial record) are the
    validate's max errors."""
    circle = OptimumCase("c", "circle_300mm", (0, 1), 2.0, ((None, 2.0),), 12.0)
    for case, key, field in (
        (QUICK_CASE, "track_shoulder", "max_abs_error_deg"),
        (circle, "circle_300mm", "max_abs_error_mm"),
    ):
        prob = _Problem(case, ValidationConfig(quick=True), MODEL, quick=True)
        rec = prob.run(None)
        want = score([prob.ex], [rec], MODEL)[key][field]
        assert float(np.max(case_error(case, prob.ex, rec, MODEL))) == pytest.approx(want)
    loop = prob.loop(None)  # the circle, half run
    n = rec.t.size // 2
    loop.advance(n)
    part = case_error(circle, prob.ex, loop.record(), MODEL)
    whole = case_error(circle, prob.ex, rec, MODEL)
    assert np.array_equal(part, whole[: part.size]) and 0 < part.size < whole.size


def test_the_schedule_drives_the_twin() -> None:
    """A different schedule changes the run; the same one gives the same figure."""
    cfg = ValidationConfig(quick=True)
    prob = _Problem(QUICK_CASE, cfg, MODEL, quick=True)
    closed = prob.run(None)
    avg = prob.averaged(closed)
    assert avg.shape == (2, prob.nseg) and np.all(np.abs(avg) <= 1.0)
    e_closed = case_error(QUICK_CASE, prob.ex, closed, MODEL)
    vented = -np.ones_like(avg)  # both shoulder couples vented: the arm drops, not tracks
    e_vent = prob.error(vented)
    assert float(np.max(e_vent)) > float(np.max(e_closed)) + 5.0
    assert np.array_equal(prob.error(avg), prob.error(avg))


def test_a_snapshot_branch_is_the_whole_run() -> None:
    """The receding search's runs from a deep-copied loop give what the whole run gives."""
    prob = _Problem(QUICK_CASE, ValidationConfig(quick=True), MODEL, quick=True)
    x = prob.averaged(prob.run(None)) * 0.5
    whole = prob.run(x)
    e = case_error(QUICK_CASE, prob.ex, whole, MODEL)
    idx = np.flatnonzero(_window(QUICK_CASE, prob.ex, whole.t))
    loop = prob.loop(x)
    loop.advance(prob.segment_end(0))
    k_end = prob.segment_end(2)
    got = _horizon(prob, loop, 1, 3, k_end, to_variables(x[:, 1:3]).ravel())
    assert got == pytest.approx(_smooth_max(e[(idx >= loop.k) & (idx < k_end)]), rel=1e-12)
    # a very different branch from the same snapshot leaves the snapshot untouched
    vented = _horizon(prob, loop, 1, 3, k_end, to_variables(-np.ones((2, 2))).ravel())
    assert vented > got + 1.0
    # and the loop advanced in pieces is the whole run, bit for bit
    loop.advance(whole.t.size)
    rec = loop.record()
    assert np.array_equal(rec.q_true, whole.q_true) and np.array_equal(rec.u, whole.u)


def test_receding_keeps_each_segment_no_worse_on_its_horizon() -> None:
    prob = _Problem(QUICK_CASE, ValidationConfig(quick=True), MODEL, quick=True)
    x0 = to_variables(prob.averaged(prob.run(None)))
    x1 = receding(prob, x0, horizon=1, maxfev=6)
    assert x1.shape == x0.shape and np.all(np.abs(x1) <= 1.0)
    # segment 0 was chosen on its horizon from the same snapshot: no worse than the start
    loop = prob.loop(x0)
    loop.advance(prob.tick(QUICK_CASE.t0))
    k1 = prob.segment_end(0)
    f0 = _horizon(prob, loop, 0, 1, k1, x0[:, :1].ravel())
    f1 = _horizon(prob, loop, 0, 1, k1, x1[:, :1].ravel())
    assert f1 <= f0


def test_a_horizon_before_the_scored_window_looks_into_it() -> None:
    """A step is scored from t_goal after it: the horizons before that end inside it."""
    case = OptimumCase("s", "step_sh_30", (0,), 2.0, ((None, 0.5),), 1.0, t_goal=2.5)
    prob = _Problem(case, ValidationConfig(quick=True), MODEL, quick=True)
    scored = np.flatnonzero(_window(case, prob.ex, prob.ex.reference.t))
    k0 = prob.tick(2.0)
    assert scored[0] == prob.tick(4.5)
    end = _horizon_end(prob, scored, k0, 1)  # segment 0 (2.0-2.5 s) alone: nothing scored
    assert end == scored[0] + (prob.segment_end(0) - k0)
    k5 = prob.tick(4.5)  # from 4.5 s the horizon is scored itself
    assert _horizon_end(prob, scored, k5, 6) == prob.segment_end(5)


@pytest.mark.parametrize("horizon", [0, 1])
def test_optimise_never_reports_worse_than_its_start(horizon: int) -> None:
    r = optimise(QUICK_CASE, seed=1, maxfev=8, quick=True, horizon=horizon, horizon_fev=6)
    assert r.evaluations >= 8 and (r.horizon_runs == 0) == (horizon == 0)
    assert r.parameters == 2 * len(r.schedule[0]) == 8
    assert r.best <= r.start
    assert r.unit == "deg" and r.goal == 1.5
    assert np.all(np.abs(np.asarray(r.schedule)) <= 1.0)


def test_an_additive_search_starts_from_the_closed_loop() -> None:
    case = OptimumCase("a", "track_shoulder_rest", (0,), 2.0, ((None, 2.0),), 1.5, additive=True)
    r = optimise(case, seed=1, maxfev=6, quick=True, horizon=0)
    assert r.start == r.closed_loop  # no correction: the same run, bit for bit
    assert r.best <= r.closed_loop


@pytest.mark.parametrize("case", ["step_shoulder", "step_shoulder_moderate"])
def test_the_kept_step_schedules_meet_the_goal_on_their_twin(case: str) -> None:
    """The open-loop evidence of docs/controllers.md, replayed: on seed 1 the valves can hold
    the arm within 1 deg from 2.5 s after each 30 deg shoulder step (passive and moderate)."""
    r = replay(SCHEDULES / f"{case}_seed1.json")
    assert r["case"] == case and r["unit"] == "deg"
    assert r["replay"] < r["goal"] == 1.0
    assert r["closed_loop"] > 0.0


def test_the_kept_circle_correction_replays_its_figure() -> None:
    """The circle at 100 mm/s: the kept correction of the closed loop (seed 1) replays the
    figure docs/controllers.md quotes, about a third of the closed loop's, above the goal."""
    r = replay(SCHEDULES / "circle_100_seed1.json")
    assert r["case"] == "circle_100" and r["unit"] == "mm"
    assert r["replay"] == pytest.approx(15.241, abs=0.01)
    assert r["replay"] < r["closed_loop"] / 2.0 and r["replay"] > r["goal"] == 12.0


def test_the_kept_circle_80_correction_meets_the_goal() -> None:
    """At a peak 80 mm/s the valves allow the 12 mm goal on seed 1: the kept correction of the
    closed loop replays within it (docs/controllers.md), where the closed loop misses it."""
    r = replay(SCHEDULES / "circle_80_seed1.json")
    assert r["case"] == "circle_80" and r["unit"] == "mm"
    assert r["replay"] == pytest.approx(8.215, abs=0.01)
    assert r["replay"] < r["goal"] == 12.0 < r["closed_loop"]


def test_a_search_continues_from_a_start_schedule(tmp_path: Path) -> None:
    """``start``: the search begins at the given schedule (its first run is that schedule's),
    so a continued search never reports worse than where the earlier one stopped."""
    first = optimise(QUICK_CASE, seed=1, maxfev=8, quick=True, horizon=0)
    again = optimise(
        QUICK_CASE, seed=1, maxfev=8, quick=True, horizon=0, start=np.asarray(first.schedule)
    )
    assert again.start == pytest.approx(first.best, abs=1e-12)
    assert again.best <= first.best
    with pytest.raises(ValueError, match="start schedule of shape"):
        optimise(QUICK_CASE, seed=1, maxfev=2, quick=True, horizon=0, start=np.zeros((2, 1)))
    kept = tmp_path / "kept.json"
    kept.write_text(json.dumps({"case": "circle_100", "seed": 2, "schedule": [[0.0]]}))
    with pytest.raises(SystemExit):  # a file of another seed is refused by the CLI
        main(["circle_100", "--start", str(kept)])


def test_replay_refuses_a_bad_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"case": "step_shoulder"}))
    with pytest.raises(ValueError, match="not a schedule file"):
        replay(bad)
    bad.write_text(json.dumps({"case": "step_shoulder", "seed": 1, "schedule": [[0.0]]}))
    with pytest.raises(ValueError, match="segments"):
        replay(bad)


def test_cli(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["no_such_case"])
    assert "unknown case" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--replay", "/nonexistent/schedule.json"])
    assert "schedule.json" in capsys.readouterr().err
    assert main(["--quick", "--maxfev", "3", "--horizon", "0", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["results"][0]["case"] == QUICK_CASE.name
    assert set(CASES) == {
        "track_shoulder_rest",
        "track_elbow_rest_moderate",
        "circle_100",
        "circle_80",
        "step_shoulder",
        "step_shoulder_moderate",
    }
