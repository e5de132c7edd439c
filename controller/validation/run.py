"""Run the paper's experiments on the digital twin and score them (``pneumarm validate``).

Each experiment gets a fresh twin (same seed, same patient, started at rest at the
experiment's start pose) and a fresh controller from :func:`controller.control.make_controller`
with the PATIENT PROFILE the clinic would enter (body mass, segment lengths), never the twin's
parameters. With ``calibration`` the potentiometers are first calibrated by the lab procedure
of :mod:`controller.validation.calibration` on the same twin unit, and every reading the
controller gets passes through that table.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from controller.control import make_controller
from controller.control.base import Controller
from controller.hardware.interface import HardwareInterface
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.validation.calibration import CalibratedHardware, SensorCalibration
from controller.validation.experiments import Experiment, experiments
from controller.validation.loop import Record, run_reference
from controller.validation.scoring import score

__all__ = [
    "PATIENT_ALIASES",
    "Plant",
    "PlantFactory",
    "ValidationConfig",
    "ValidationRun",
    "calibrate",
    "parse_option",
    "plant_factory",
    "run_experiment",
    "run_experiments",
    "run_validation",
]

FloatArray = npt.NDArray[np.float64]


class Plant(Protocol):
    """A configured, active hardware and the hidden true angles (scoring only)."""

    hardware: HardwareInterface

    def true_angles(self) -> FloatArray: ...

    def close(self) -> None: ...


#: (q0 (2,) rad) -> a Plant at rest at q0.
PlantFactory = Callable[[FloatArray], Plant]


#: Short names of the twin's spasticity presets, accepted by the validation commands.
PATIENT_ALIASES = {
    "mild": "spastic-mild",
    "moderate": "spastic-moderate",
    "severe": "spastic-severe",
}


def parse_option(text: str) -> tuple[str, object]:
    """A controller option from the command line, ``KEY=VALUE``: the value as JSON (a list
    becomes a tuple), or the text itself when it is not JSON. ValueError without ``=``."""
    if "=" not in text:
        raise ValueError(f"--set expects KEY=VALUE, got {text!r}")
    key, raw = text.split("=", 1)
    try:
        value: object = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    if isinstance(value, list):
        value = tuple(value)
    return key.strip(), value


@dataclass(frozen=True, slots=True)
class ValidationConfig:
    """What to run. ``patient``: a twin patient preset ("passive", "spastic-moderate", ...);
    ``body_mass`` kg is what the clinic enters in the profile (the twin's patient has the same
    body mass but its own anthropometric table and segment lengths)."""

    controller: str = "fuzzy-pd"
    patient: str = "passive"
    body_mass: float = 80.0
    seed: int | None = 1
    quick: bool = False
    rate_hz: float = 200.0
    calibration: bool = True
    pressure_sensors: bool = False
    options: dict[str, Any] = field(default_factory=dict)
    #: grid intervals of the calibration procedure (None: its default; quick: 5)
    calibration_intervals: int | None = None
    #: measure the unit's 8 valve conductances first (:mod:`controller.validation.valve_id`,
    #: a bench procedure with temporary pressure gauges) and give them to the controller
    valve_identification: bool = False


@dataclass(frozen=True, slots=True)
class ValidationRun:
    report: dict[str, Any]
    experiments: list[Experiment]
    records: list[Record]


def profile_for(model: RobotModel, body_mass: float) -> PatientProfile:
    """The clinic's profile: body mass and segment lengths equal to the robot's links (the
    patient is strapped along them), ROM = the machine's."""
    return PatientProfile(body_mass, model.l1, model.l2, PatientEnvelope.machine(model))


def controller_for(cfg: ValidationConfig, model: RobotModel) -> Controller:
    """A fresh controller of ``cfg`` (name, options) for the clinic's profile of ``cfg``."""
    return make_controller(cfg.controller, model, profile_for(model, cfg.body_mass), **cfg.options)


def plant_factory(cfg: ValidationConfig, model: RobotModel) -> PlantFactory:
    """The twin of ``cfg`` (seed, patient, body mass, pressure sensors) as a PlantFactory."""
    from controller.validation.twin import twin_factory

    return twin_factory(
        model, cfg.seed, cfg.patient, cfg.body_mass, pressure_sensors=cfg.pressure_sensors
    )


def calibrate(
    cfg: ValidationConfig,
    factory: PlantFactory,
    model: RobotModel,
    progress: Callable[[str], None] | None = None,
) -> tuple[SensorCalibration | None, dict[str, Any]]:
    """The measured pot calibration table of ``cfg`` (None when ``cfg.calibration`` is off)
    and its summary."""
    if not cfg.calibration:
        return None, {}
    from controller.validation.calibrate import measure_calibration

    if progress:
        progress("calibrating the potentiometers against the external reference")
    return measure_calibration(
        factory, model, cfg.rate_hz, quick=cfg.quick, intervals=cfg.calibration_intervals
    )


def identify(
    cfg: ValidationConfig, model: RobotModel, progress: Callable[[str], None] | None = None
) -> tuple[ValidationConfig, dict[str, Any]]:
    """``cfg`` with the unit's measured valve conductances in its controller options (when
    ``cfg.valve_identification``: on the twin of ``cfg``, its seed, patient and body mass) and
    the measurement's summary. An explicit ``valve_conductance`` option wins: nothing is
    measured and the report says so (``valve_identification`` "given")."""
    if not cfg.valve_identification:
        return cfg, {}
    if "valve_conductance" in cfg.options:
        return replace(cfg, valve_identification=False), {}
    from controller.validation.valve_id import identify_valves, twin_bench

    if progress:
        progress("measuring the valves' conductances (temporary pressure gauges)")
    bench = twin_bench(model, cfg.seed, cfg.patient, cfg.body_mass)
    ident = identify_valves(bench, model, cfg.rate_hz)
    opts = {**cfg.options, "valve_conductance": list(ident.conductance)}
    return replace(cfg, options=opts), {"valve_measurement": ident.to_dict()}


def run_experiments(
    cfg: ValidationConfig,
    exps: list[Experiment],
    factory: PlantFactory,
    model: RobotModel,
    cal: SensorCalibration | None,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[Record], float]:
    """Each experiment on a fresh plant and a fresh controller, through ``cal`` when given;
    returns the records and the simulated time, s."""
    # make sure the controller can be built before running anything (bad options fail fast)
    controller_for(cfg, model)
    records: list[Record] = []
    simulated = 0.0
    for ex in exps:
        if progress:
            progress(f"{ex.key}: {ex.detail}")
        records.append(run_experiment(cfg, ex, factory, model, cal))
        simulated += ex.reference.duration
    return records, simulated


def run_experiment(
    cfg: ValidationConfig,
    ex: Experiment,
    factory: PlantFactory,
    model: RobotModel,
    cal: SensorCalibration | None,
) -> Record:
    """One experiment on a fresh plant at rest at its start and a fresh controller of
    ``cfg``, through ``cal`` when given (the plant's EquilibriumError when it cannot rest
    there)."""
    plant = factory(ex.reference.q[0])
    hw: HardwareInterface = plant.hardware
    if cal is not None:
        hw = CalibratedHardware(hw, cal)
    try:
        return run_reference(
            hw, controller_for(cfg, model), ex.reference, cfg.rate_hz, plant.true_angles
        )
    finally:
        plant.close()


def run_validation(
    cfg: ValidationConfig,
    factory: PlantFactory | None = None,
    model: RobotModel | None = None,
    progress: Callable[[str], None] | None = None,
) -> ValidationRun:
    """Run every experiment (quick: a reduced set) and return the scored report."""
    model = model or default_robot()
    if factory is None:
        factory = plant_factory(cfg, model)
    wall0 = time.perf_counter()
    cfg, valve_info = identify(cfg, model, progress)
    cal, cal_info = calibrate(cfg, factory, model, progress)
    exps = experiments(model, cfg.rate_hz, quick=cfg.quick)
    records, simulated = run_experiments(cfg, exps, factory, model, cal, progress)
    results = score(exps, records, model)
    report = report_header(cfg, cal is not None)
    report.update(results=results, simulated_s=simulated, wall_s=time.perf_counter() - wall0)
    report.update(valve_info)
    if cal is not None:
        report["calibration_table"] = cal.to_dict()
        report.update(cal_info)
    return ValidationRun(report, exps, records)


def report_header(cfg: ValidationConfig, calibrated: bool) -> dict[str, Any]:
    """The run's settings, first in every validation report (the experiments' and the sweep's)."""
    return {
        "controller": cfg.controller,
        "patient": cfg.patient,
        "body_mass_kg": cfg.body_mass,
        "seed": cfg.seed,
        "quick": cfg.quick,
        "rate_hz": cfg.rate_hz,
        "calibration": "measured" if calibrated else "none",
        "pressure_sensors": cfg.pressure_sensors,
        "options": {k: _jsonable(v) for k, v in cfg.options.items()},
        "valve_identification": "measured"
        if cfg.valve_identification
        else ("given" if "valve_conductance" in cfg.options else "none"),
    }


def _jsonable(v: Any) -> Any:
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, float | int | str | bool) or v is None:
        return v
    return str(v)
