"""The best open-loop valve schedule found on the exact twin, for each missed goal (issue 3).

``python -m controller.validation.optimum [CASE ...] [--maxfev N] [--horizon H]
[--horizon-fev N] [--start FILE] [--replay FILE] [--json] [--quick]`` asks, for a validation
experiment whose goal the controller misses: how well could ANY valve command do on this very
twin, knowing its exact dynamics and the whole reference in advance? It answers with the best
schedule a local search finds, not a bound (the bound is
:mod:`controller.validation.tracking_bound`): a figure far above the goal says that the goal is
out of reach in practice on this unit; one within the goal says that the controller, not the
plant, misses it (docs/controllers.md, "The best open-loop schedule found"). ``--start``
continues a search from a kept schedule; ``--replay`` runs one.

The method (:func:`optimise`):

1. The experiment runs in closed loop with the default controller (measured pot calibration,
   as ``pneumarm validate``) up to ``t0``; from there, the couples of the case's joints get a
   schedule instead of the controller's commands (or, for an ``additive`` case, added to
   them, the sum clipped): one command in [-1, 1] per couple and
   segment (the case's ``blocks``), searched as a differential and a common-mode part per
   joint (:func:`to_couples`). The other joint stays under the controller. The run is the
   validate's loop (:class:`~controller.validation.loop.ClosedLoop`) on a fresh twin of the
   same seed, so the part before ``t0`` is the same every time.
2. The objective is a smooth maximum (the ``P_NORM``-norm) of the case's error over its
   scored window: the joint's |q_ref - q| (deg), the hand's distance to its reference point at
   that instant (mm, as validate), or for
   a step the distance to the target from ``t_goal`` s after each step (deg): the arm within
   1 deg from then on means the step meets the 2.5 s goal.
3. The search starts from the controller's own commands averaged per segment (an additive
   case: from no correction, i.e. the closed loop). A
   receding-horizon pass (:func:`receding`) chooses the segments in turn, each from a deep
   copy of the run at its start over the next ``horizon`` segments; then Powell's method
   (scipy, bounded) refines the whole schedule for at most ``maxfev`` whole runs. Of all the
   whole runs (the start's included), the one with the lowest TRUE max error (the hidden
   angle, as validate scores it) is reported, beside the closed loop's and the start's. The
   receding pass is myopic: a segment is chosen for the error of its own horizon, so what a
   hold does for a step several seconds later is left to the final search.

Everything is the twin's truth: this is the most a controller with a perfect model and
perfect preview could get from these valves by a schedule of this resolution, as far as a
local search finds it. A finer schedule or a global optimiser could do better; a figure here
is an upper bound on the optimum, never a lower one.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import Bounds, minimize

from controller.control.base import ControlInput, Controller
from controller.kinematics.planar import fk_batch
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.validation.calibration import CalibratedHardware, SensorCalibration
from controller.validation.experiments import Experiment, find_experiment
from controller.validation.loop import ClosedLoop, Record
from controller.validation.run import (
    ValidationConfig,
    calibrate,
    controller_for,
    identify,
    plant_factory,
)

__all__ = [
    "CASES",
    "QUICK_CASE",
    "OptimumCase",
    "OptimumResult",
    "Schedule",
    "case_error",
    "couples_of",
    "load_schedule",
    "optimise",
    "optimum_report",
    "receding",
    "replay",
    "segment_starts",
    "to_couples",
    "to_variables",
]

FloatArray = npt.NDArray[np.float64]

#: The receding-horizon pass: segments chosen together, runs per segment (plus one of the
#: start); the final search's whole runs.
HORIZON = 4
HORIZON_FEV = 60
MAXFEV = 1500

#: Schedules found by the search, kept so that their figure can be replayed (``--replay``).
SCHEDULES = Path(__file__).with_name("schedules")

#: The smooth maximum's exponent (the objective is (mean |e|^P)^(1/P) over the window).
P_NORM = 16.0


@dataclass(frozen=True, slots=True)
class OptimumCase:
    """One experiment and what is optimised. ``experiment``: the reference's name in
    :func:`~controller.validation.experiments.experiments` or ``sweep_experiments``;
    ``joints``: whose couples get the schedule; ``t0``: when the schedule starts (s);
    ``blocks``: its segments, (until s, segment length s) in order (until None: the end),
    then one last segment to the end; ``t_goal``: for a step, the time after each step from
    which the arm must stay within 1 deg (s); ``goal``: the figure's goal (deg or mm);
    ``additive``: the schedule is added to the controller's commands (a correction on top of
    the closed loop, which is then the search's start) instead of replacing them."""

    name: str
    experiment: str
    joints: tuple[int, ...]
    t0: float
    blocks: tuple[tuple[float | None, float], ...]
    goal: float
    patient: str = "passive"
    t_goal: float | None = None
    additive: bool = False
    detail: str = ""


#: The missed goals of docs/controllers.md, on seed 1.
CASES: dict[str, OptimumCase] = {
    c.name: c
    for c in (
        OptimumCase(
            "track_shoulder_rest",
            "track_shoulder_rest",
            (0,),
            4.0,
            ((None, 0.5),),
            1.5,
            detail="shoulder 40 deg raised cosine, T = 10 s x 2, from the rest pose (deg)",
        ),
        OptimumCase(
            "track_elbow_rest_moderate",
            "track_elbow_rest",
            (1,),
            4.0,
            ((None, 0.5),),
            1.5,
            patient="spastic-moderate",
            detail="elbow 40 deg raised cosine, T = 10 s x 2, from the rest pose, "
            "moderate spasticity (deg)",
        ),
        *(
            OptimumCase(
                f"circle_{speed}",
                f"sweep_circle_{speed}",
                (0, 1),
                4.0,
                ((None, 0.5),),
                12.0,
                additive=True,
                detail=f"300 mm circle at a peak {speed} mm/s (mm); the schedule corrects the "
                "closed loop's commands (replacing them, the search did not get below the "
                "closed loop at 100 mm/s)",
            )
            for speed in (100, 80)
        ),
        *(
            OptimumCase(
                name,
                "step_sh_30",
                (0,),
                6.0,
                ((12.0, 0.5), (15.0, 0.1)),
                1.0,
                patient=patient,
                t_goal=2.5,
                detail="shoulder 30 deg step, up and back down: max |e| from 2.5 s after each "
                "step to the end of its hold (deg; within 1 deg meets the 2.5 s goal); the "
                f"schedule from 2 s into the first hold; {patient} patient",
            )
            for name, patient in (
                ("step_shoulder", "passive"),
                ("step_shoulder_moderate", "spastic-moderate"),
            )
        ),
    )
}

#: The test's case: the quick validate's shoulder trajectory, 2 s segments.
QUICK_CASE = OptimumCase(
    "quick_track_shoulder",
    "track_shoulder_rest",
    (0,),
    2.0,
    ((None, 2.0),),
    1.5,
    detail="quick: shoulder raised cosine, T = 8 s x 1, from the rest pose (deg)",
)


def segment_starts(case: OptimumCase, t_end: float) -> FloatArray:
    """The start times (s) of the case's segments on a reference ending at ``t_end``."""
    out: list[float] = []
    t = case.t0
    for until, seg in case.blocks:
        if seg <= 0.0 or (until is not None and until < t):
            raise ValueError(f"{case.name}: blocks must run forward from t0 with segments > 0")
        stop = t_end if until is None else min(until, t_end)
        n = max(0, math.ceil((stop - t) / seg - 1e-9))
        out.extend(t + i * seg for i in range(n))
        t = stop
    if t < t_end - 1e-9:
        out.append(t)  # the last segment, to the end
    return np.asarray(out)


def couples_of(joints: Sequence[int]) -> list[int]:
    """The couples (flexion, extension) of ``joints``, in order."""
    return [c for j in joints for c in (2 * j, 2 * j + 1)]


class Schedule(Controller):
    """``inner``'s commands, with the couples of ``joints`` replaced from ``starts[0]`` on by
    ``values`` (couples x segments; segment k covers [starts[k], starts[k + 1]), the last one
    to the end), or with ``additive`` corrected by them (the sum clipped to [-1, 1])."""

    name = "schedule"

    def __init__(
        self,
        inner: Controller,
        joints: Sequence[int],
        starts: FloatArray,
        values: FloatArray,
        additive: bool = False,
    ) -> None:
        self.inner = inner
        self.additive = additive
        self.couples = couples_of(joints)
        self.starts = np.asarray(starts, dtype=np.float64)
        self.values = np.clip(np.asarray(values, dtype=np.float64), -1.0, 1.0)
        if self.values.shape != (len(self.couples), self.starts.size):
            raise ValueError(
                f"schedule: values of shape {self.values.shape} for couples {self.couples} "
                f"and {self.starts.size} segments"
            )

    def reset(self, q: FloatArray) -> None:
        self.inner.reset(q)

    def update(self, inp: ControlInput) -> FloatArray:
        u = self.inner.update(inp)
        k = int(np.searchsorted(self.starts, inp.t + 1e-9, side="right")) - 1
        if k < 0:
            return u
        out = np.array(u, dtype=np.float64)
        if self.additive:
            out[self.couples] = np.clip(out[self.couples] + self.values[:, k], -1.0, 1.0)
        else:
            out[self.couples] = self.values[:, k]
        return out


def to_couples(z: FloatArray) -> FloatArray:
    """Couple commands (flexion, extension per joint) from the search's variables (the
    differential d and the common mode c per joint and segment): u_f = d + c, u_e = c - d,
    clipped to [-1, 1]. Along d the two couples move the joint the same way (the paper's
    mirror); along c both fill or vent together (co-contraction)."""
    z = np.asarray(z, dtype=np.float64)
    out = np.empty_like(z)
    out[0::2] = z[0::2] + z[1::2]
    out[1::2] = z[1::2] - z[0::2]
    return np.clip(out, -1.0, 1.0)


def to_variables(u: FloatArray) -> FloatArray:
    """The inverse of :func:`to_couples` (within the clip): d = (u_f - u_e) / 2, c = mean."""
    u = np.asarray(u, dtype=np.float64)
    out = np.empty_like(u)
    out[0::2] = 0.5 * (u[0::2] - u[1::2])
    out[1::2] = 0.5 * (u[0::2] + u[1::2])
    return out


@dataclass(frozen=True, slots=True)
class OptimumResult:
    """One case: the TRUE max error (deg or mm) of the closed loop, of the start schedule (the
    closed loop's commands averaged per segment, run open-loop), and the lowest of any whole
    run (``best``: never above ``start``); the objective (smooth maximum) of the start and of
    that run; the whole runs (``evaluations``, the start's included) and the horizon runs of
    the receding pass; the wall time; the best schedule (couples x segments)."""

    case: str
    unit: str
    goal: float
    closed_loop: float
    start: float
    best: float
    start_objective: float
    best_objective: float
    evaluations: int
    horizon_runs: int
    parameters: int
    wall_s: float
    schedule: list[list[float]]
    detail: str


def case_error(case: OptimumCase, ex: Experiment, rec: Record, model: RobotModel) -> FloatArray:
    """The case's error per sample of its scored window (deg or mm), on the TRUE angle."""
    t = rec.t
    m = _window(case, ex, t)
    if case.t_goal is not None:  # steps: the distance to each step's own target
        j = ex.reference.windows[0].joint
        return np.asarray(units.to_deg(np.abs(rec.q_true[m, j] - _step_targets(case, ex, t)[m])))
    if ex.kind == "cartesian":
        assert ex.reference.p is not None
        p = fk_batch(rec.q_true[m], model.l1, model.l2)
        return np.asarray(units.to_mm(np.linalg.norm(p - ex.reference.p[: t.size][m], axis=1)))
    j = ex.reference.windows[0].joint
    return np.asarray(units.to_deg(np.abs(rec.q_ref[m, j] - rec.q_true[m, j])))


class _Problem:
    def __init__(
        self, case: OptimumCase, cfg: ValidationConfig, model: RobotModel, quick: bool
    ) -> None:
        self.case, self.cfg, self.model = case, cfg, model
        self.ex = find_experiment(model, cfg.rate_hz, case.experiment, quick)
        self.factory = plant_factory(cfg, model)
        cal: SensorCalibration | None
        cal, _ = calibrate(cfg, self.factory, model)
        self.cal = cal
        self.starts = segment_starts(case, float(self.ex.reference.t[-1]))
        self.nseg = int(self.starts.size)
        self.evals = 0

    def loop(self, values: FloatArray | None) -> ClosedLoop:
        """A fresh run of the experiment (not started), the couple schedule ``values``."""
        plant = self.factory(self.ex.reference.q[0])
        hw = plant.hardware if self.cal is None else CalibratedHardware(plant.hardware, self.cal)
        ctl = controller_for(self.cfg, self.model)
        if values is not None:
            ctl = Schedule(ctl, self.case.joints, self.starts, values, self.case.additive)
        return ClosedLoop(hw, ctl, self.ex.reference, self.cfg.rate_hz, plant.true_angles)

    def run(self, values: FloatArray | None) -> Record:
        loop = self.loop(values)
        loop.advance(self.ex.reference.t.size)
        return loop.record()

    def tick(self, t: float) -> int:
        """The first tick at or after t (s)."""
        return int(np.searchsorted(self.ex.reference.t, t - 1e-9))

    def segment_end(self, s: int) -> int:
        """The tick after segment s (the reference's end for the last one)."""
        if s >= self.nseg - 1:
            return int(self.ex.reference.t.size)
        return self.tick(float(self.starts[s + 1]))

    def error(self, values: FloatArray | None) -> FloatArray:
        return case_error(self.case, self.ex, self.run(values), self.model)

    def averaged(self, rec: Record) -> FloatArray:
        """The closed loop's commands of the case's couples averaged per segment."""
        couples = couples_of(self.case.joints)
        out = np.zeros((len(couples), self.nseg))
        k = np.searchsorted(self.starts, rec.t + 1e-9, side="right") - 1
        for s in range(self.nseg):
            m = k == s
            if m.any():
                out[:, s] = rec.u[m][:, couples].mean(axis=0)
        return out


def _smooth_max(e: FloatArray) -> float:
    return float(np.mean(e**P_NORM) ** (1.0 / P_NORM)) if e.size else 0.0


def _window(case: OptimumCase, ex: Experiment, t: FloatArray) -> npt.NDArray[np.bool_]:
    """The samples of ``t`` that the case scores."""
    if case.t_goal is not None:  # steps: from t_goal after each step to the end of its hold
        return ~np.isnan(_step_targets(case, ex, t))
    w = ex.reference.windows[0]
    return (t >= w.t0) & (t <= w.t1)


def _step_targets(case: OptimumCase, ex: Experiment, t: FloatArray) -> FloatArray:
    """Per sample of ``t``, the target of the step window that scores it (NaN: unscored): from
    t_goal after each step to the window's end, inclusive as validate's time_to_target (with
    t_goal > 0 the windows' scored parts do not overlap)."""
    assert case.t_goal is not None and case.t_goal > 0.0
    target = np.full(t.size, np.nan)
    for w in ex.reference.windows:
        target[(t >= w.t0 + case.t_goal - 1e-9) & (t <= w.t1)] = w.target
    return target


def _horizon(prob: _Problem, snap: ClosedLoop, s: int, hi: int, k_end: int, y: FloatArray) -> float:
    """The smooth maximum of the case's error over ticks snap.k .. k_end - 1 with segments
    s .. hi - 1 of the schedule set to the variables ``y`` (:func:`to_couples`), run from the
    snapshot ``snap``."""
    prob.evals += 1
    trial = copy.deepcopy(snap, {id(snap.ref): snap.ref})  # the reference is never written
    assert isinstance(trial.controller, Schedule)
    trial.controller.values[:, s:hi] = to_couples(np.asarray(y).reshape(-1, hi - s))
    trial.advance(k_end)
    rec = trial.record()
    e = case_error(prob.case, prob.ex, rec, prob.model)
    idx = np.flatnonzero(_window(prob.case, prob.ex, rec.t))
    return _smooth_max(e[idx >= snap.k])


def _horizon_end(prob: _Problem, scored: npt.NDArray[np.intp], k: int, hi: int) -> int:
    """The tick (exclusive) where a horizon from tick k ends: after segment hi - 1, or, when
    no scored sample (``scored``: their ticks) falls before that, as far past the next scored
    one as the horizon is long (a step's window opens t_goal after the step)."""
    k_end = prob.segment_end(hi - 1)
    ahead = scored[scored >= k]
    if ahead.size and ahead[0] >= k_end:
        k_end = min(int(ahead[0]) + (k_end - k), int(prob.ex.reference.t.size))
    return k_end


def receding(
    prob: _Problem,
    z: FloatArray,
    horizon: int,
    maxfev: int,
    progress: Callable[[str], None] | None = None,
) -> FloatArray:
    """A receding-horizon pass over the schedule's variables ``z`` (:func:`to_couples`; rows
    per joint d, c; one column per segment): for each segment s in turn, the run is
    snapshotted at its start and segments s .. s + horizon - 1 are chosen by Powell's method
    (at most ``maxfev`` runs of those segments from the snapshot, the later segments as they
    are) to minimise the smooth maximum of the error over them (extended to the next scored
    samples where they have none); segment s is then kept. Each run from a snapshot covers
    only the horizon, so a pass costs about as much as a few hundred whole runs. Returns the
    new variables."""
    z = np.array(z, dtype=np.float64)
    case = prob.case
    loop = prob.loop(to_couples(z))
    assert isinstance(loop.controller, Schedule)
    loop.advance(prob.tick(case.t0))
    scored = np.flatnonzero(_window(case, prob.ex, prob.ex.reference.t))
    for s in range(prob.nseg):
        hi = min(s + horizon, prob.nseg)
        k_end = _horizon_end(prob, scored, loop.k, hi)
        f = partial(_horizon, prob, loop, s, hi, k_end)  # loop is not advanced meanwhile
        y0 = z[:, s:hi].ravel()
        f0 = f(y0)
        res = minimize(f, y0, method="Powell", bounds=Bounds(-1.0, 1.0), options=_powell(maxfev))
        yb = np.asarray(res.x) if float(res.fun) < f0 else y0  # ties keep the start
        z[:, s:hi] = yb.reshape(-1, hi - s)
        loop.controller.values[:, s] = to_couples(z[:, s : s + 1])[:, 0]
        loop.advance(prob.segment_end(s))
        if progress:
            progress(f"{case.name}: receding segment {s + 1}/{prob.nseg}, {prob.evals} runs")
    return z


def _powell(maxfev: int) -> dict[str, float]:
    return {"maxfev": maxfev, "xtol": 1e-3, "ftol": 1e-5}


class _Best:
    """The whole run with the lowest TRUE max error seen (its variables and objective)."""

    def __init__(self) -> None:
        self.max = math.inf
        self.objective = math.inf
        self.z: FloatArray = np.zeros(0)

    def offer(self, z: FloatArray, objective: float, max_error: float) -> bool:
        if max_error >= self.max:
            return False
        self.max, self.objective, self.z = max_error, objective, np.array(z, dtype=np.float64)
        return True


def optimise(
    case: OptimumCase,
    seed: int | None = 1,
    maxfev: int = MAXFEV,
    quick: bool = False,
    valve_identification: bool = False,
    model: RobotModel | None = None,
    progress: Callable[[str], None] | None = None,
    horizon: int = HORIZON,
    horizon_fev: int = HORIZON_FEV,
    start: FloatArray | None = None,
) -> OptimumResult:
    """The best open-loop schedule found for ``case`` on the twin of ``seed`` (module
    docstring): a receding-horizon pass (``horizon`` segments, at most ``horizon_fev`` runs
    each; 0: none), then Powell's method on the whole schedule (at most ``maxfev`` whole
    runs). ``quick``: the validate's quick experiments and calibration (tests). ``start``: a
    schedule (couples x segments, e.g. a kept one) to start from instead of the controller's
    averaged commands, to continue an earlier search."""
    model = model or default_robot()
    cfg = ValidationConfig(
        seed=seed, patient=case.patient, quick=quick, valve_identification=valve_identification
    )
    cfg, _ = identify(cfg, model)
    prob = _Problem(case, cfg, model, quick)
    wall0 = time.perf_counter()
    closed = prob.run(None)
    closed_max = float(np.max(case_error(case, prob.ex, closed, model)))
    z0 = to_variables(prob.averaged(closed))
    if start is not None:
        x0 = np.asarray(start, dtype=np.float64)
        if x0.shape != z0.shape:
            raise ValueError(
                f"optimum: a start schedule of shape {x0.shape}, the case has {z0.shape}"
            )
        z0 = to_variables(x0)
    elif case.additive:  # no correction: the start is the closed loop itself
        z0 = np.zeros_like(z0)
    shape = z0.shape
    seen = _Best()

    def f(z: FloatArray) -> float:
        prob.evals += 1
        e = prob.error(to_couples(z.reshape(shape)))
        val = _smooth_max(e)
        if seen.offer(z, val, float(np.max(e))) and progress:
            progress(f"{case.name}: run {prob.evals}, max {seen.max:.3f} (smooth {val:.3f})")
        return val

    start_obj = f(z0.ravel())
    start_max = seen.max
    z1 = z0
    if horizon > 0:
        z1 = receding(prob, z0, horizon, horizon_fev, progress)
    horizon_runs = prob.evals - 1
    f(z1.ravel())
    minimize(f, z1.ravel(), method="Powell", bounds=Bounds(-1.0, 1.0), options=_powell(maxfev))
    xb = to_couples(seen.z.reshape(shape))
    return OptimumResult(
        case=case.name,
        unit="mm" if prob.ex.kind == "cartesian" else "deg",
        goal=case.goal,
        closed_loop=closed_max,
        start=start_max,
        best=seen.max,
        start_objective=start_obj,
        best_objective=seen.objective,
        evaluations=prob.evals - horizon_runs,
        horizon_runs=horizon_runs,
        parameters=int(xb.size),
        wall_s=time.perf_counter() - wall0,
        schedule=xb.tolist(),
        detail=case.detail,
    )


def optimum_report(
    names: Sequence[str],
    seed: int | None = 1,
    maxfev: int = MAXFEV,
    quick: bool = False,
    valve_identification: bool = False,
    progress: Callable[[str], None] | None = None,
    horizon: int = HORIZON,
    horizon_fev: int = HORIZON_FEV,
    starts: dict[str, FloatArray] | None = None,
) -> dict[str, Any]:
    """:func:`optimise` for each named case (``quick``: the test's case only), from the
    schedule in ``starts`` where it names the case."""
    cases = [QUICK_CASE] if quick else [CASES[n] for n in names]
    out = []
    for c in cases:
        r = optimise(
            c,
            seed=seed,
            maxfev=maxfev,
            quick=quick,
            valve_identification=valve_identification,
            progress=progress,
            horizon=horizon,
            horizon_fev=horizon_fev,
            start=(starts or {}).get(c.name),
        )
        out.append(asdict(r))
    return {
        "seed": seed,
        "maxfev": maxfev,
        "horizon": horizon,
        "horizon_fev": horizon_fev,
        "valve_identification": valve_identification,
        "results": out,
    }


def load_schedule(path: Path | str) -> tuple[OptimumCase, int | None, FloatArray]:
    """A kept schedule file (JSON with ``case``, ``seed`` and ``schedule``): its case, seed
    and couple commands per segment."""
    data = json.loads(Path(path).read_text())
    try:
        case = CASES[data["case"]]
        seed = data["seed"]
        x = np.asarray(data["schedule"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a schedule file (case, seed, schedule): {exc}") from exc
    return case, seed, x


def replay(path: Path | str, model: RobotModel | None = None) -> dict[str, Any]:
    """Run a kept schedule (a JSON file with ``case``, ``seed`` and ``schedule``, couple
    commands per segment, as in :data:`SCHEDULES`) on its case's twin: its TRUE max error
    beside the closed loop's."""
    case, seed, x = load_schedule(path)
    model = model or default_robot()
    cfg = ValidationConfig(seed=seed or None, patient=case.patient)
    prob = _Problem(case, cfg, model, quick=False)
    if x.shape != (2 * len(case.joints), prob.nseg):
        raise ValueError(f"{path}: schedule of shape {x.shape}, the case has {prob.nseg} segments")
    closed = float(np.max(prob.error(None)))
    return {
        "case": case.name,
        "seed": seed,
        "unit": "mm" if prob.ex.kind == "cartesian" else "deg",
        "goal": case.goal,
        "closed_loop": closed,
        "replay": float(np.max(prob.error(x))),
        "detail": case.detail,
    }


def _render(rep: dict[str, Any]) -> str:
    lines = [
        f"open-loop optimum on the exact twin (seed {rep['seed']}; receding horizon "
        f"{rep['horizon']} segments x {rep['horizon_fev']} runs, then at most {rep['maxfev']} "
        "whole runs per case; not a bound)",
    ]
    for r in rep["results"]:
        u = r["unit"]
        lines.append(
            f"  {r['case']}: closed loop {r['closed_loop']:.2f} {u}, start schedule "
            f"{r['start']:.2f}, best found {r['best']:.2f} (goal {r['goal']:g}; "
            f"{r['parameters']} commands, {r['horizon_runs']} horizon + {r['evaluations']} whole "
            f"runs, {r['wall_s']:.0f} s)"
        )
        lines.append(f"    {r['detail']}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controller.validation.optimum")
    ap.add_argument("cases", nargs="*", help=f"cases (default all): {', '.join(CASES)}")
    ap.add_argument("--seed", type=int, default=1, help="twin draw; 0 = nominal")
    ap.add_argument(
        "--maxfev", type=int, default=MAXFEV, help="whole runs of the final search per case"
    )
    ap.add_argument("--horizon", type=int, default=HORIZON, help="segments per receding step")
    ap.add_argument("--horizon-fev", type=int, default=HORIZON_FEV, help="runs per segment")
    ap.add_argument("--valve-id", action="store_true", help="the controller gets measured valves")
    ap.add_argument("--quick", action="store_true", help="the test's short case")
    ap.add_argument("--replay", metavar="FILE", help="run a kept schedule (JSON) instead")
    ap.add_argument(
        "--start",
        metavar="FILE",
        action="append",
        default=[],
        help="continue from a kept schedule (JSON) of a named case and the same seed",
    )
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.replay:
        try:
            r = replay(a.replay)
        except (OSError, ValueError) as exc:
            ap.error(str(exc))
        print(
            json.dumps(r)
            if a.json
            else f"{r['case']} (seed {r['seed']}): schedule {r['replay']:.3f} {r['unit']}, "
            f"closed loop {r['closed_loop']:.3f} (goal {r['goal']:g})"
        )
        return 0
    names = a.cases or list(CASES)
    bad = [n for n in names if n not in CASES]
    if bad:
        ap.error(f"unknown case(s) {', '.join(bad)}: choose from {', '.join(CASES)}")
    starts: dict[str, FloatArray] = {}
    for path in a.start:
        try:
            case, seed, x = load_schedule(path)
        except (OSError, ValueError) as exc:
            ap.error(str(exc))
        if case.name not in names or (seed or None) != (a.seed or None):
            ap.error(f"{path}: a schedule of {case.name} on seed {seed}, not of the cases run")
        starts[case.name] = x
    rep = optimum_report(
        names,
        seed=a.seed or None,
        maxfev=a.maxfev,
        quick=a.quick,
        valve_identification=a.valve_id,
        progress=lambda s: print(s, file=sys.stderr, flush=True),
        horizon=a.horizon,
        horizon_fev=a.horizon_fev,
        starts=starts,
    )
    print(json.dumps(rep) if a.json else _render(rep))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
