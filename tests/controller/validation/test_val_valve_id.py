"""The commissioning valve measurement (controller.validation.valve_id): the fit recovers a
known conductance from the model's own curve, the twin's valves are measured close to what they
are and in the right order, a valve made slower is measured slower, and validate passes the
measured values to the controller."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from controller.control.pressure import PneumaticGuess
from controller.model import default_robot
from controller.plant.params import TwinParams
from controller.validation.run import ValidationConfig, run_validation
from controller.validation.twin import twin_factory
from controller.validation.valve_id import (
    _simulate,
    bench_of,
    fit_conductance,
    identify_valves,
    twin_bench,
)
from pneumarm.cli import app

ROBOT = default_robot()


@pytest.mark.parametrize("supply", [True, False])
@pytest.mark.parametrize("c_true", [2e-9, 7e-9])
def test_fit_recovers_the_conductance_of_its_own_model(supply: bool, c_true: float) -> None:
    g = PneumaticGuess(supply=ROBOT.max_pressure)
    # the joint moves while the valve is open (the couple's volume changes)
    q = np.column_stack([np.linspace(-0.8, -0.6, 200), np.full(200, 1.0)])
    p = _simulate(c_true, 0, supply, 60e3 if supply else 180e3, q, 0.005, g, ROBOT)
    c, rms = fit_conductance(p, q, 0.005, 0, supply, g, ROBOT)
    assert c == pytest.approx(c_true, rel=1e-3)
    assert rms < 10.0
    # a gauge that does not move (stuck, no supply, a valve that does not open) is refused
    stuck = r"couple 0 (supply|exhaust) valve: the pressure moved 0.0"
    with pytest.raises(ValueError, match=stuck):
        fit_conductance(np.full(200, p[0]), q, 0.005, 0, supply, g, ROBOT)


@pytest.fixture(scope="module")
def seed1() -> tuple[tuple[float, ...], tuple[float, ...]]:
    ident = identify_valves(twin_bench(ROBOT, 1), ROBOT)
    true = tuple(v.conductance for v in TwinParams.sample(1).valves)
    return ident.conductance, true


def test_twin_valves_are_measured_close_and_in_order(
    seed1: tuple[tuple[float, ...], tuple[float, ...]],
) -> None:
    got, true = seed1
    ratio = np.array(got) / np.array(true)
    # the controller's model has no valve dead time, its own volumes and critical ratio: the
    # effective conductance it fits is within 35 % of the twin's valve, every valve alike
    assert np.all((ratio > 0.65) & (ratio < 1.35)), ratio
    assert ratio.max() / ratio.min() < 1.3
    # seed 1's shoulder exhausts are about half its supplies; the guess has one value for all
    assert got[1] < 0.6 * got[0] and got[3] < 0.6 * got[2]
    assert got[4] < 0.5 * got[5]  # elbow flexion supply drawn slow


def test_a_slower_valve_is_measured_slower(
    seed1: tuple[tuple[float, ...], tuple[float, ...]],
) -> None:
    params = TwinParams.sample(1)
    valves = list(params.valves)
    valves[3] = replace(valves[3], conductance=valves[3].conductance / 2.0)  # sh-ext exhaust
    slow = replace(params, valves=tuple(valves))
    fac = twin_factory(ROBOT, 1, pressure_sensors=True)
    fac.params = slow  # the same unit, one valve slower
    got = identify_valves(bench_of(fac), ROBOT).conductance
    base = seed1[0]
    assert got[3] / base[3] == pytest.approx(0.5, abs=0.08)
    others = [k for k in range(8) if k != 3]
    np.testing.assert_allclose(np.array(got)[others], np.array(base)[others], rtol=0.05)


def test_without_pressure_sensors_the_measurement_refuses() -> None:
    with pytest.raises(ValueError, match="needs pressure sensors"):
        identify_valves(bench_of(twin_factory(ROBOT, 1)), ROBOT)


def test_validate_gives_the_measured_valves_to_the_controller() -> None:
    run = run_validation(ValidationConfig(seed=1, quick=True, valve_identification=True))
    rep = run.report
    assert rep["valve_identification"] == "measured"
    vc = rep["options"]["valve_conductance"]
    assert len(vc) == 8 and all(1e-10 < v < 1e-7 for v in vc)
    assert len(rep["valve_measurement"]["conductance_dm3_s_bar"]) == 8
    assert "track_shoulder" in rep["results"]
    from controller.validation.report import render_text

    text = render_text(rep)
    assert "valves measured (supply, exhaust per couple), dm3/(s bar): " in text
    assert "valves measured" not in render_text({**rep, "valve_measurement": None})
    # an explicit option wins over the measurement
    mine = [5e-9] * 8
    cfg = ValidationConfig(
        seed=1, quick=True, valve_identification=True, options={"valve_conductance": mine}
    )
    from controller.validation.run import identify

    same, info = identify(cfg, ROBOT)
    assert same.options["valve_conductance"] == mine and info == {}
    from controller.validation.run import report_header

    assert report_header(same, True)["valve_identification"] == "given"
    assert report_header(ValidationConfig(), True)["valve_identification"] == "none"


def test_the_cli_flag_runs_the_measurement_for_a_sweep() -> None:
    result = CliRunner().invoke(
        app,
        ["validate", "--sweep", "--quick", "--valve-id", "--json", "--sweep-speeds", "30"],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["valve_identification"] == "measured"
    assert len(data["options"]["valve_conductance"]) == 8
    assert len(data["valve_measurement"]["conductance_dm3_s_bar"]) == 8
    result = CliRunner().invoke(app, ["validate", "--sweep", "--quick", "--sweep-speeds", "30"])
    assert result.exit_code == 0, result.output
    assert "valves measured" not in result.output
