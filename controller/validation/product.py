"""The validate trajectories through the product's own job path, beside validate's loop.

``python -m controller.validation.product [--seed N] [--patient P] [--speeds MM_S,...]
[--periods S,...] [--set KEY=VALUE ...] [--valve-id] [--quick] [--json]``

``pneumarm validate`` runs the controller in :class:`~controller.validation.loop.ClosedLoop`
at 200 Hz: the runtime's estimator and valve mapping, but not the runtime itself
(docs/controllers.md, "What is missing or weak"). A therapist's exercise runs through
:class:`~controller.runtime.loop.Runtime`, which adds the following:

* the job's validation against the machine and the patient's envelope;
* the approach from where the arm is;
* the product's loop rate (500 Hz by default);
* the safety supervisor with the product's limits (a breach stops the job).

This runs each joint trajectory, line and circle of the validate experiment set as a passive
job through a ``Runtime`` on the same twin, with the same measured pot calibration, and scores
its TRUE angles the way validate does. Validate's own figure from the same run of this
command sits beside it. A job the runtime refuses, or stops, is reported with its reasons:
those are findings about the product, not failures of this command.

The steps and the 4-pose holds are not run: their references jump, which ``validate_job``
refuses by design (docs/controllers.md).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.control import make_controller
from controller.control.base import Controller
from controller.hardware.interface import HardwareInterface, HardwareWrapper, ValveCommand
from controller.kinematics.planar import fk_batch
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.plant.equilibrium import EquilibriumError
from controller.runtime.config import RuntimeConfig
from controller.runtime.job import Job
from controller.runtime.loop import Runtime
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import Command, State
from controller.runtime.telemetry import TelemetryRecord
from controller.validation.calibration import CalibratedHardware, SensorCalibration
from controller.validation.experiments import Experiment, experiments, sweep_experiments
from controller.validation.metrics import cartesian_errors, tracking_errors
from controller.validation.run import (
    PATIENT_ALIASES,
    PlantFactory,
    ValidationConfig,
    calibrate,
    identify,
    parse_option,
    plant_factory,
    profile_for,
    report_header,
    run_experiment,
)
from controller.validation.stickslip import hand_speed

__all__ = [
    "ProductRun",
    "TruthTap",
    "product_report",
    "run_through_runtime",
    "score_job",
]

FloatArray = npt.NDArray[np.float64]

#: settle time of the estimator on the resting arm before the job is submitted, s
SETTLE_S = 0.3
#: how long past the reference's end (and its approach) a job may run before it is abandoned, s
SLACK_S = 5.0


class TruthTap(HardwareWrapper):
    """Wraps the hardware and keeps the twin's TRUE angles after each write, as validate's
    loop reads them (:class:`~controller.validation.loop.ClosedLoop`: the twin has then
    integrated the tick's period, so the reference at t is paired with the truth at t + dt)."""

    def __init__(self, inner: HardwareInterface, truth: Callable[[], FloatArray]) -> None:
        super().__init__(inner)
        self._truth = truth
        self.q_true = np.full(2, np.nan)

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        self.inner.write(t, dt, command)
        self.q_true = np.array(self._truth(), dtype=np.float64)


@dataclass
class ProductRun:
    """One experiment through the runtime. ``status``: "completed" (the job ran to its end and
    the runtime went back to idle), "stopped" (the supervisor or the stop policy took it out of
    Running: ``reasons`` names the rules), "rejected" (``validate_job`` refused it: ``reasons``
    lists why), "unfinished" (still running ``SLACK_S`` after its end) or "no start" (the twin
    cannot hold the arm at rest at the reference's start, e.g. with a low supply). ``figure`` is the
    max TRUE error over the experiment's scored window (deg for a joint trajectory, mm for a
    line or circle), None unless completed; ``validate`` is validate's figure of the same
    experiment in this run. ``rate_hz``: the runtime's loop rate. ``true_hand_speed_mm_s`` /
    ``reference_hand_speed_mm_s``: the peak hand speed of the twin's TRUE angles and of the
    runtime's reference during the job (to its end or its stop), both through the supervisor's
    first-order speed filter (what the ee_speed rule compares, but on the truth)."""

    name: str
    kind: str
    unit: str
    status: str
    reasons: list[str] = field(default_factory=list)
    figure: float | None = None
    validate: float | None = None
    rate_hz: float = 0.0
    true_hand_speed_mm_s: float | None = None
    reference_hand_speed_mm_s: float | None = None
    detail: str = ""


@dataclass
class _JobTrace:
    """The job phase's ticks: time from the job's first tick (``start``, session time, None
    until the job begins), the runtime's reference and the twin's true angles."""

    start: float | None = None
    t: list[float] = field(default_factory=list)
    q_ref: list[FloatArray] = field(default_factory=list)
    q_true: list[FloatArray] = field(default_factory=list)


def score_job(
    ex: Experiment, t: FloatArray, q_ref: FloatArray, q_true: FloatArray, model: RobotModel
) -> float:
    """Validate's figure of ``ex`` on a job's trace: ``t`` (N,) s from the job's start (the
    reference's own time), ``q_ref`` the runtime's reference and ``q_true`` the twin's true
    angles (N, 2) rad. A joint trajectory: its joint's max |q_ref - q| (deg) over the scored
    window; a line or circle: the hand's max distance (mm) from the reference's point at that
    instant (the forward kinematics of the runtime's reference)."""
    w = ex.reference.windows[0]
    if ex.kind == "cartesian":
        p_ref = fk_batch(q_ref, model.l1, model.l2)
        return cartesian_errors(t, q_true, p_ref, model.l1, model.l2, w.t0, w.t1)[
            "max_abs_error_mm"
        ]
    j = w.joint
    return tracking_errors(t, q_true[:, j], q_ref[:, j], w.t0, w.t1)["max_abs_error_deg"]


def _validate_figure(
    cfg: ValidationConfig,
    ex: Experiment,
    factory: PlantFactory,
    model: RobotModel,
    cal: SensorCalibration | None,
) -> float | None:
    """Validate's figure of ``ex`` (None when the twin cannot rest at its start)."""
    try:
        rec = run_experiment(cfg, ex, factory, model, cal)
    except EquilibriumError:
        return None
    return score_job(ex, rec.t, rec.q_ref, rec.q_true, model)


def run_through_runtime(
    cfg: ValidationConfig,
    ex: Experiment,
    factory: PlantFactory,
    model: RobotModel,
    cal: SensorCalibration | None,
    runtime: RuntimeConfig | None = None,
) -> ProductRun:
    """``ex`` as a passive job of ``cfg``'s controller (and options) through a fresh
    :class:`Runtime` on a fresh twin at rest at the reference's start (through ``cal`` when
    given). ``runtime``: the runtime's configuration (default: the product's, without the
    console heartbeat, which no console sends here)."""
    rcfg = runtime or RuntimeConfig(safety=SafetyConfig(heartbeat_timeout=None))
    unit = "mm" if ex.kind == "cartesian" else "deg"
    out = ProductRun(ex.reference.name, ex.kind, unit, "unfinished", rate_hz=rcfg.rate_hz)
    out.detail = ex.detail
    try:
        plant = factory(ex.reference.q[0])
    except EquilibriumError as exc:
        out.status, out.reasons = "no start", [f"the twin cannot rest at the start: {exc}"]
        return out
    inner: HardwareInterface = plant.hardware
    if cal is not None:
        inner = CalibratedHardware(inner, cal)
    tap = TruthTap(inner, plant.true_angles)
    trace = _JobTrace()

    def sink(r: TelemetryRecord) -> None:
        if r.phase != "job":
            return
        if trace.start is None:
            trace.start = r.t
        trace.t.append(r.t - trace.start)
        trace.q_ref.append(r.q_ref.copy())
        trace.q_true.append(tap.q_true.copy())

    def controllers(name: str, m: RobotModel, profile: PatientProfile | None) -> Controller:
        return make_controller(name, m, profile, **cfg.options)

    rt = Runtime(tap, model, controllers, config=rcfg, sink=sink)
    try:
        ack = rt.activate()
        if not ack.accepted:
            out.status, out.reasons = "rejected", [ack.message]
            return out
        rt.run(duration=SETTLE_S)
        job = Job(
            ex.reference.name,
            ex.reference,
            cfg.controller,
            PatientEnvelope.machine(model),
            profile=profile_for(model, cfg.body_mass),
        )
        ack = rt.submit(job)
        if not ack.accepted:
            out.status, out.reasons = "rejected", [ack.message]
            return out
        for command in ("arm", "start"):
            ack = rt.command(command)
            if not ack.accepted:
                out.status, out.reasons = "rejected", [f"{command}: {ack.message}"]
                return out
        horizon = ex.reference.duration + rcfg.approach_min_time + SLACK_S
        rt.run(duration=horizon, until=lambda r: r.state is not State.RUNNING)
        if len(trace.t) > 1:
            tf = rcfg.safety.speed_filter_time
            for attr, q in (
                ("true_hand_speed_mm_s", trace.q_true),
                ("reference_hand_speed_mm_s", trace.q_ref),
            ):
                v = hand_speed(model, np.asarray(q), rt.dt, tf)
                setattr(out, attr, units.to_mm(float(np.max(v))))
        if rt.state is State.IDLE and trace.t:
            out.status = "completed"
            out.figure = score_job(
                ex, np.asarray(trace.t), np.asarray(trace.q_ref), np.asarray(trace.q_true), model
            )
        elif rt.state is not State.RUNNING:
            out.status = "stopped"
            out.reasons = _stop_reasons(rt, trace.start)
    finally:
        rt.shutdown()
        plant.close()
    return out


def _stop_reasons(rt: Runtime, job_start: float | None) -> list[str]:
    """Why ``rt`` left Running on its last tick: the supervisor's stopping rules when its
    protective stop fired on that tick, else the transition's own reason (a hardware fault,
    a controller error); with when, from the job's start or during the approach."""
    when = (
        "during the approach" if job_start is None else f"at {rt.t - job_start:.2f} s into the job"
    )
    last = rt.sm.history[-1] if rt.sm.history else None
    if last is None:
        return [f"{rt.state.value} {when}"]
    stopping = rt.supervisor.stopping()
    if last.command is Command.PROTECTIVE_STOP and last.t == rt.t and stopping:
        return [f"{b.rule} {when}: {b.message}" for b in stopping]
    return [f"{last.command.value} {when}: {last.reason}"]


def product_experiments(
    model: RobotModel,
    rate_hz: float,
    quick: bool,
    speeds_mm_s: Sequence[float] = (),
    periods_s: Sequence[float] = (),
) -> list[Experiment]:
    """The validate experiments that the runtime can run (joint trajectories, lines, circle),
    plus the sweep's full circle at each of ``speeds_mm_s`` and its 40 deg joint trajectories
    (both joints, both start poses) at each of ``periods_s``; a sweep run whose reference is
    already in the set is not repeated."""
    exps = [
        ex for ex in experiments(model, rate_hz, quick=quick) if ex.kind in ("track", "cartesian")
    ]
    if speeds_mm_s or periods_s:
        speeds = tuple(units.mm(float(s)) for s in speeds_mm_s)
        for ex in sweep_experiments(model, rate_hz, speeds=speeds, periods=tuple(periods_s)):
            # the validate circle is the sweep's at 80 mm/s, the slow far runs its 20 s ones
            if not any(_same_reference(ex, seen) for seen in exps):
                exps.append(ex)
    return exps


def _same_reference(a: Experiment, b: Experiment) -> bool:
    ra, rb = a.reference, b.reference
    return ra.t.shape == rb.t.shape and bool(np.array_equal(ra.q, rb.q))


def product_report(
    cfg: ValidationConfig,
    speeds_mm_s: Sequence[float] = (),
    periods_s: Sequence[float] = (),
    model: RobotModel | None = None,
    runtime: RuntimeConfig | None = None,
) -> dict[str, Any]:
    """Every product experiment of ``cfg`` through the runtime, validate's figure beside."""
    model = model or default_robot()
    cfg, valve_info = identify(cfg, model)
    factory = plant_factory(cfg, model)
    cal, _ = calibrate(cfg, factory, model)
    runs: list[ProductRun] = []
    for ex in product_experiments(model, cfg.rate_hz, cfg.quick, speeds_mm_s, periods_s):
        run = run_through_runtime(cfg, ex, factory, model, cal, runtime)
        run.validate = _validate_figure(cfg, ex, factory, model, cal)
        runs.append(run)
    ratios = [r.figure / r.validate for r in runs if r.figure is not None and r.validate]
    rep = report_header(cfg, cal is not None)
    rep.update(valve_info)
    rep.update(
        runtime_rate_hz=(runtime or RuntimeConfig()).rate_hz,
        runs=[asdict(r) for r in runs],
        completed=sum(r.status == "completed" for r in runs),
        median_ratio=float(np.median(ratios)) if ratios else None,
    )
    return rep


def render_product(rep: dict[str, Any]) -> str:
    lines = [
        f"through the runtime ({rep['runtime_rate_hz']:g} Hz) vs validate's loop "
        f"({rep.get('rate_hz', 200.0):g} Hz), {rep['controller']}, seed {rep.get('seed')}, "
        f"{rep.get('patient')}, true angle",
        f"{'experiment':30s} {'status':10s} {'runtime':>8s} {'validate':>8s} {'unit':4s} "
        "peak hand speed true / reference, mm/s",
    ]

    def num(v: float | None, nd: int = 2) -> str:
        return "-" if v is None else f"{v:.{nd}f}"

    for r in rep["runs"]:
        speeds = f"{num(r['true_hand_speed_mm_s'], 0)} / {num(r['reference_hand_speed_mm_s'], 0)}"
        lines.append(
            f"{r['name']:30s} {r['status']:10s} {num(r['figure']):>8s} {num(r['validate']):>8s} "
            f"{r['unit']:4s} {speeds}"
        )
        if r["reasons"]:
            lines.append(f"    {'; '.join(r['reasons'])}")
    mr = rep["median_ratio"]
    lines.append(
        f"completed {rep['completed']} of {len(rep['runs'])}; median runtime / validate "
        + ("-" if mr is None else f"{mr:.3f}")
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m controller.validation.product", description=__doc__
    )
    ap.add_argument("--seed", type=int, default=1, help="twin draw; 0 = nominal")
    ap.add_argument(
        "--patient", default="passive", help="twin patient preset (or mild, moderate, severe)"
    )
    ap.add_argument("--controller", default=None, help="default: the best controller")
    ap.add_argument(
        "--speeds", default="", help="also the sweep's full circle at these peak speeds, mm/s"
    )
    ap.add_argument(
        "--periods",
        default="",
        help="also the sweep's 40 deg joint trajectories at these periods, s",
    )
    ap.add_argument(
        "--set",
        dest="options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="controller option (JSON value), repeatable",
    )
    ap.add_argument("--valve-id", action="store_true", help="measure the valves first")
    ap.add_argument("--quick", action="store_true", help="the quick experiment set (tests)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        options = dict(parse_option(text) for text in a.options)
    except ValueError as exc:
        ap.error(str(exc))
    cfg = ValidationConfig(
        patient=PATIENT_ALIASES.get(a.patient, a.patient),
        seed=None if a.seed == 0 else a.seed,
        quick=a.quick,
        options=options,
        valve_identification=a.valve_id,
    )
    if a.controller:
        cfg = replace(cfg, controller=a.controller)
    lists = []
    for flag, text in (("--speeds", a.speeds), ("--periods", a.periods)):
        try:
            vals = [float(s) for s in text.split(",") if s.strip()]
        except ValueError:
            vals = [math.nan]
        if any(not (math.isfinite(v) and v > 0.0) for v in vals):
            ap.error(f"{flag} must be a comma-separated list of positive numbers, got {text!r}")
        lists.append(vals)
    rep = product_report(cfg, lists[0], lists[1])
    print(json.dumps(rep) if a.json else render_product(rep))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
