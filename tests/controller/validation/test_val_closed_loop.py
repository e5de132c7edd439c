"""Closed loop on the digital twin: a short step converges (no timing asserted), and
``pneumarm validate --quick --json`` produces the documented shape."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from controller.control import CONTROLLERS, make_controller
from controller.model import default_robot, units
from controller.validation.loop import run_reference
from controller.validation.references import step_reference
from controller.validation.run import profile_for
from controller.validation.twin import twin_factory
from pneumarm.cli import app

ROBOT = default_robot()


@pytest.mark.parametrize("name", ["paper-fuzzy", "fuzzy-pd", "pid"])
def test_short_step_error_converges_on_the_twin(name: str) -> None:
    """A 15 deg elbow step on the nominal twin (no sensor calibration): the error the
    controller sees at the end is a small fraction of the step."""
    factory = twin_factory(ROBOT, None, "passive", 80.0)
    q0 = np.array([units.deg(-60.0), units.deg(30.0)])
    ref = step_reference(q0, 1, units.deg(15.0), 200.0, settle=1.0, hold=5.0, back=False)
    plant = factory(q0)
    try:
        c = make_controller(name, ROBOT, profile_for(ROBOT, 80.0))
        rec = run_reference(plant.hardware, c, ref, 200.0, plant.true_angles)
    finally:
        plant.close()
    k_step = int(1.0 * 200)
    err0 = abs(units.to_deg(float(ref.q[-1, 1] - rec.q_sensor[k_step, 1])))
    err_end = abs(units.to_deg(float(np.mean(ref.q[-100:, 1] - rec.q_sensor[-100:, 1]))))
    assert err0 > 12.0
    assert err_end < 3.0, f"{name}: sensor-frame error {err_end:.2f} deg at the end"
    assert np.all(np.isfinite(rec.q_true))
    # and the controller never asked for anything outside [-1, 1]
    assert np.all(np.abs(rec.u) <= 1.0)


def test_validate_quick_json_shape() -> None:
    result = CliRunner().invoke(app, ["validate", "--quick", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["controller"] in CONTROLLERS
    assert data["patient"] == "passive"
    res = data["results"]
    for key in ("step_shoulder", "step_elbow"):
        for metric in ("time_to_target_s", "max_abs_error_deg"):
            assert metric in res[key]
            assert metric + "_sensor" in res[key]
        assert "30" in res[key]["by_amplitude"]
    for key in ("track_shoulder", "track_elbow"):
        v = res[key]["max_abs_error_deg"]
        assert isinstance(v, float) and v >= 0.0
        assert "max_abs_error_deg_sensor" in res[key]
    for key in ("line_horizontal", "line_vertical", "circle_300mm"):
        v = res[key]["max_abs_error_mm"]
        assert isinstance(v, float) and 0.0 <= v < 1000.0
        assert "max_abs_error_mm_sensor" in res[key]
    assert data["calibration"] == "measured"
    assert set(data["calibration_table"]) == {"shoulder", "elbow"}


def test_validate_rejects_an_unknown_controller() -> None:
    result = CliRunner().invoke(app, ["validate", "--quick", "--controller", "mpc"])
    assert result.exit_code == 2
    assert "unknown controller" in result.output
