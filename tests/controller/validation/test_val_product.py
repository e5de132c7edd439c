"""The validate trajectories through the product's job path
(``python -m controller.validation.product``): the figure is validate's scoring on the job's own
time, a job runs end to end through the runtime on the twin, and a refusal or a stop is reported
with the runtime's own reasons."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pytest

from controller.hardware.interface import (
    HardwareFault,
    HardwareInterface,
    HardwareWrapper,
    SensorReading,
)
from controller.kinematics.planar import fk_batch
from controller.model import units
from controller.model.params import default_robot
from controller.plant.equilibrium import EquilibriumError
from controller.runtime.config import RuntimeConfig
from controller.runtime.safety import SafetyConfig
from controller.validation import product
from controller.validation.calibration import SensorCalibration
from controller.validation.experiments import Experiment, experiments
from controller.validation.product import (
    _validate_figure,
    main,
    product_experiments,
    run_through_runtime,
    score_job,
)
from controller.validation.run import (
    PlantFactory,
    ValidationConfig,
    calibrate,
    parse_option,
    plant_factory,
)
from controller.validation.stickslip import hand_speed

MODEL = default_robot()
CFG = ValidationConfig(quick=True)


@pytest.fixture(scope="module")
def rig() -> tuple[PlantFactory, SensorCalibration | None]:
    factory = plant_factory(CFG, MODEL)
    cal, _ = calibrate(CFG, factory, MODEL)
    return factory, cal


def quick(name: str) -> Experiment:
    return next(
        ex for ex in experiments(MODEL, CFG.rate_hz, quick=True) if ex.reference.name == name
    )


def resting(ex: Experiment, past_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 500 Hz trace to ``past_s`` after ``ex``'s scored window with the reference and the
    arm both at its start: (t, q_ref, q), q a copy to perturb."""
    t = np.arange(0.0, ex.reference.windows[0].t1 + past_s, 0.002)
    q_ref = np.tile(ex.reference.q[0], (t.size, 1))
    return t, q_ref, q_ref.copy()


def test_score_is_the_max_error_inside_the_scored_window_only() -> None:
    """A joint trajectory: the joint's worst |q_ref - q| inside the window (a larger error of
    the same joint outside it, and one of the other joint inside it, do not count); a line:
    the hand's distance at the worst instant, from the forward kinematics of the reference."""
    ex = quick("track_elbow_rest")
    w = ex.reference.windows[0]
    t, q_ref, q = resting(ex, 2.0)
    inside = int(np.searchsorted(t, 0.5 * (w.t0 + w.t1)))
    after = int(np.searchsorted(t, w.t1 + 1.0))
    q[inside, w.joint] += units.deg(0.7)
    q[after, w.joint] += units.deg(5.0)
    q[inside + 10, 1 - w.joint] += units.deg(3.0)
    assert score_job(ex, t, q_ref, q, MODEL) == pytest.approx(0.7)

    line = quick("line_vertical")
    lw = line.reference.windows[0]
    t, q_ref, q = resting(line, 1.0)
    k = int(np.searchsorted(t, 0.5 * (lw.t0 + lw.t1)))
    q[k, 0] += units.deg(1.0)
    want = float(
        np.linalg.norm(
            fk_batch(q[k : k + 1], MODEL.l1, MODEL.l2)
            - fk_batch(q_ref[k : k + 1], MODEL.l1, MODEL.l2)
        )
    )
    assert score_job(line, t, q_ref, q, MODEL) == pytest.approx(units.to_mm(want))


def test_hand_speed_of_a_steady_rotation_is_its_tangential_speed() -> None:
    """(The shared helper of validation.stickslip, which the product runs report through.) The
    shoulder turning at w with the elbow fixed moves the hand at w times its distance from the
    shoulder; the first-order filter starts from rest and settles on it."""
    dt, w = 0.002, 0.2
    t = np.arange(0.0, 2.0, dt)
    q = np.column_stack([-1.0 + w * t, np.full(t.size, 1.2)])
    v = hand_speed(MODEL, q, dt, 0.1)
    reach = float(np.linalg.norm(fk_batch(q[:1], MODEL.l1, MODEL.l2)))
    assert v[0] < 0.05 * w * reach
    assert v[-1] == pytest.approx(w * reach, rel=1e-3)
    assert np.all(np.diff(v) >= -1e-12)


def test_the_product_set_is_the_runnable_validate_experiments_once_each() -> None:
    """No steps or holds (their references jump, validate_job refuses them); every joint
    trajectory, line and circle of validate; the sweep's runs asked for, except those that
    ARE a validate run (the circle at 80 mm/s, the far 20 s joint runs): no reference twice."""
    exps = product_experiments(
        MODEL, CFG.rate_hz, quick=False, speeds_mm_s=(30.0, 80.0), periods_s=(20.0,)
    )
    assert {ex.kind for ex in exps} == {"track", "cartesian"}
    names = [ex.reference.name for ex in exps]
    full = [
        ex.reference.name
        for ex in experiments(MODEL, CFG.rate_hz)
        if ex.kind in ("track", "cartesian")
    ]
    assert {"line_horizontal", "line_vertical", "circle_300mm"} <= set(full)
    assert names == [
        *full,
        "sweep_circle_30",
        "sweep_track_shoulder_20_rest",
        "sweep_track_elbow_20_rest",
    ]
    for i, a in enumerate(exps):
        for b in exps[:i]:
            same = a.reference.t.shape == b.reference.t.shape and np.array_equal(
                a.reference.q, b.reference.q
            )
            assert not same, (a.reference.name, b.reference.name)


def test_a_line_runs_as_a_job_through_the_runtime(
    rig: tuple[PlantFactory, SensorCalibration | None],
) -> None:
    """The quick horizontal line is admitted, runs its approach and its whole reference at the
    product's 500 Hz under the supervisor, and ends in Idle; its true-angle figure is a hand
    error of the size validate's loop gets (the same controller on the same twin), not zero
    and not a runaway."""
    factory, cal = rig
    run = run_through_runtime(CFG, quick("line_horizontal"), factory, MODEL, cal)
    assert run.status == "completed", run.reasons
    assert run.rate_hz == RuntimeConfig().rate_hz
    assert run.unit == "mm"
    assert run.figure is not None and 2.0 < run.figure < 60.0
    # the quick line's plateau is 80 mm/s; the truth moves too (a stuck arm would read ~0)
    assert run.reference_hand_speed_mm_s == pytest.approx(80.0, abs=4.0)
    assert run.true_hand_speed_mm_s is not None and run.true_hand_speed_mm_s > 40.0


def test_a_job_above_the_hand_speed_cap_is_reported_rejected(
    rig: tuple[PlantFactory, SensorCalibration | None],
) -> None:
    """The quick shoulder trajectory from rest peaks above the machine's 100 mm/s hand speed
    cap: the runtime refuses it, and the run says so in the runtime's words."""
    factory, cal = rig
    run = run_through_runtime(CFG, quick("track_shoulder_rest"), factory, MODEL, cal)
    assert run.status == "rejected"
    assert run.figure is None
    assert "hand speed" in run.reasons[0] and "cap" in run.reasons[0]


def tight(bound_deg: float, dwell: float) -> RuntimeConfig:
    return RuntimeConfig(
        safety=SafetyConfig(
            heartbeat_timeout=None, tracking_error_bound=units.deg(bound_deg), tracking_dwell=dwell
        )
    )


def test_a_supervisor_stop_in_the_job_is_reported_with_its_rule_and_time(
    rig: tuple[PlantFactory, SensorCalibration | None],
) -> None:
    """A tracking-error bound of 0.5 deg (0.1 s dwell) holds through the approach, then stops
    the moving line: "stopped", the rule, how far into the job, no figure."""
    factory, cal = rig
    run = run_through_runtime(CFG, quick("line_horizontal"), factory, MODEL, cal, tight(0.5, 0.1))
    assert run.status == "stopped"
    assert run.figure is None
    assert len(run.reasons) == 1 and run.reasons[0].startswith("tracking_error at "), run.reasons
    assert " s into the job: " in run.reasons[0]
    assert run.true_hand_speed_mm_s is not None and run.reference_hand_speed_mm_s is not None


def test_a_stop_during_the_approach_says_so(
    rig: tuple[PlantFactory, SensorCalibration | None],
) -> None:
    factory, cal = rig
    run = run_through_runtime(CFG, quick("line_horizontal"), factory, MODEL, cal, tight(0.05, 0.05))
    assert run.status == "stopped"
    assert run.reasons[0].startswith("tracking_error during the approach: "), run.reasons


class FailsAfter(HardwareWrapper):
    """The twin's hardware, whose reads fail (a DAQ fault) from session time ``at`` on."""

    def __init__(self, inner: HardwareInterface, at: float) -> None:
        super().__init__(inner)
        self.at = at

    def read(self, t: float, dt: float) -> SensorReading:
        if t >= self.at:
            raise HardwareFault("DAQ device lost (test)")
        return self.inner.read(t, dt)


def test_a_hardware_fault_in_the_job_is_reported_as_the_fault(
    rig: tuple[PlantFactory, SensorCalibration | None],
) -> None:
    """A DAQ fault 3 s into the session (the job running): the runtime goes to Fault, where
    the supervisor does not run; the run names the fault, not a breach of an earlier tick."""
    factory, cal = rig

    def failing(q0: np.ndarray) -> Any:
        plant = factory(q0)
        return dataclasses.replace(plant, hardware=FailsAfter(plant.hardware, 3.0))

    run = run_through_runtime(CFG, quick("line_vertical"), failing, MODEL, cal)
    assert run.status == "stopped"
    assert run.reasons == [run.reasons[0]]
    assert run.reasons[0].startswith("fault at ") and "DAQ device lost (test)" in run.reasons[0]


def test_the_true_angle_is_scored_not_the_sensor(
    rig: tuple[PlantFactory, SensorCalibration | None],
) -> None:
    """The same line with the twin's truth reported 1 deg off at the shoulder (the sensor and
    the control unchanged): the figure moves by about the hand's 1 deg displacement (~10 mm
    at this reach), which a figure of the sensor frame would not."""
    factory, cal = rig
    ex = quick("line_horizontal")

    def offset(q0: np.ndarray) -> Any:
        plant = factory(q0)
        true = plant.true_angles

        class Shifted:
            hardware = plant.hardware
            sim = plant.sim

            def true_angles(self) -> np.ndarray:
                return true() + np.array([units.deg(1.0), 0.0])

            def close(self) -> None:
                plant.close()

        return Shifted()

    base = run_through_runtime(CFG, ex, factory, MODEL, cal)
    moved = run_through_runtime(CFG, ex, offset, MODEL, cal)
    assert base.figure is not None and moved.figure is not None
    assert abs(moved.figure - base.figure) > 3.0, (base.figure, moved.figure)


def test_a_start_the_twin_cannot_hold_is_reported_not_raised() -> None:
    """A unit whose supply cannot hold the arm at rest at the reference's start (seed 5's
    elbow at 10 deg) is a "no start" row with the twin's reason, and no validate figure, not
    a crash of the whole report."""

    def cannot(q0: np.ndarray) -> Any:
        raise EquilibriumError("holding q[1] = 10.0 deg needs 0.247 MPa in couple 3")

    ex = quick("track_elbow_rest")
    run = run_through_runtime(CFG, ex, cannot, MODEL, None)
    assert run.status == "no start" and run.figure is None
    assert "0.247 MPa" in run.reasons[0]
    assert _validate_figure(CFG, ex, cannot, MODEL, None) is None


def test_cli_json_reports_every_run_beside_validate(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--quick", "--json"]) == 0
    rep: dict[str, Any] = json.loads(capsys.readouterr().out)
    assert rep["runtime_rate_hz"] == RuntimeConfig().rate_hz
    runs = rep["runs"]
    assert [r["name"] for r in runs] == [
        ex.reference.name for ex in product_experiments(MODEL, CFG.rate_hz, quick=True)
    ]
    assert rep["completed"] == sum(r["status"] == "completed" for r in runs) >= 1
    for r in runs:
        assert r["validate"] is not None and math.isfinite(r["validate"])
        if r["status"] == "completed":
            assert math.isfinite(r["figure"])
        else:
            assert r["figure"] is None and r["reasons"]
    ratios = [r["figure"] / r["validate"] for r in runs if r["figure"] is not None]
    assert rep["median_ratio"] == pytest.approx(float(np.median(ratios)))


def test_parse_option_reads_json_values_and_keeps_text() -> None:
    """The validation commands' --set: JSON values (lists as tuples), other text as text, and
    a clear error without '='."""
    assert parse_option("rate_damping=[8e4, 2e4]") == ("rate_damping", (8e4, 2e4))
    assert parse_option(" t_q =0.05") == ("t_q", 0.05)
    assert parse_option("inner=rate") == ("inner", "rate")
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_option("rate_damping")


def test_cli_passes_options_and_patient_aliases(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """--set reaches the controller's options and 'moderate' is the spastic-moderate preset
    (the report is the one product_report would print; the runs themselves are not needed)."""
    seen: list[ValidationConfig] = []

    def fake(cfg: ValidationConfig, *_: Any) -> dict[str, Any]:
        seen.append(cfg)
        return {"runs": []}

    monkeypatch.setattr(product, "product_report", fake)
    assert main(["--quick", "--json", "--patient", "moderate", "--set", "t_q=0.05"]) == 0
    assert seen[0].patient == "spastic-moderate"
    assert seen[0].options == {"t_q": 0.05}
    assert json.loads(capsys.readouterr().out) == {"runs": []}
    with pytest.raises(SystemExit):
        main(["--quick", "--set", "t_q"])


@pytest.mark.parametrize(
    "argv", [["--speeds", "30,-5"], ["--periods", "20,x"], ["--periods", "nan"]]
)
def test_cli_refuses_a_bad_list(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--quick", *argv])
    assert exc.value.code == 2
    assert argv[0] in capsys.readouterr().err
