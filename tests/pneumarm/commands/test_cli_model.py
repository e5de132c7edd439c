"""`pneumarm model`: JSON and text modes, and config errors exiting 2 with the field named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from controller.model import DEFAULT_ROBOT_FILE, default_robot
from pneumarm.cli import app
from pneumarm.commands._model_report import model_report, render_model_report

runner = CliRunner()


def test_json_mode_has_the_documented_keys() -> None:
    res = runner.invoke(app, ["model", "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.stdout)
    assert set(rep) == {
        "parameters",
        "torque_envelope",
        "actuator_capacity_nm",
        "muscles",
        "workspace",
    }
    env = rep["torque_envelope"]
    assert env["shoulder_max_nm"] == pytest.approx(32.78, abs=0.005)
    assert env["shoulder_min_nm"] == pytest.approx(-22.00, abs=0.005)
    assert env["elbow_max_nm"] == pytest.approx(8.93, abs=0.005)
    assert env["elbow_min_nm"] == pytest.approx(-8.93, abs=0.005)
    assert set(env["shoulder_max_at"]) == {"q1_rad", "q2_rad", "force_dir_rad"}
    assert set(rep["actuator_capacity_nm"]) == {"shoulder", "elbow"}
    for joint, (force, stroke) in {"shoulder": (508, 0.110), "elbow": (142, 0.090)}.items():
        mu = rep["muscles"][joint]
        assert set(mu) == {
            "required_force_n",
            "required_stroke_m",
            "rated_force_n",
            "rated_contraction_m",
        }
        assert mu["required_force_n"] == pytest.approx(force, rel=0.02)
        assert mu["required_stroke_m"] == pytest.approx(stroke, rel=0.02)
        assert mu["rated_force_n"] == force
    ws = rep["workspace"]
    assert ws["step_deg"] == 5.0 and ws["sample_count"] == 1353
    assert set(ws["bbox_m"]) == {"x_min", "x_max", "y_min", "y_max"}
    assert rep["parameters"] == default_robot().to_dict()


def test_step_changes_the_sample_count() -> None:
    res = runner.invoke(app, ["model", "--json", "--step-deg", "10"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["workspace"]["sample_count"] == 21 * 17


def test_text_mode_is_in_mm_and_deg() -> None:
    res = runner.invoke(app, ["model"])
    assert res.exit_code == 0, res.output
    out = res.stdout
    assert "435.0" in out and "385.0" in out and "mm" in out  # link lengths in mm
    assert "-110.0 .. 90.0" in out and "deg" in out
    assert "63.66" in out
    assert "32.78" in out and "-22.00" in out and "8.93" in out
    assert "1353" in out
    assert "0.435" not in out  # no metres leaking into the text
    assert out == render_model_report(model_report(default_robot())) + "\n"


def test_bad_step_exits_2() -> None:
    res = runner.invoke(app, ["model", "--step-deg", "0"])
    assert res.exit_code == 2
    assert "step_deg" in res.output


def test_missing_config_file_exits_2(tmp_path: Path) -> None:
    res = runner.invoke(app, ["model", "--config", str(tmp_path / "nope.toml")])
    assert res.exit_code == 2
    assert "nope.toml" in res.output and "cannot read" in res.output


def _write_config(tmp_path: Path, old: str, new: str) -> Path:
    text = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8")
    assert old in text
    p = tmp_path / "robot.toml"
    p.write_text(text.replace(old, new, 1), encoding="utf-8")
    return p


@pytest.mark.parametrize("as_json", [False, True])
def test_config_with_a_missing_field_exits_2_naming_it(tmp_path: Path, as_json: bool) -> None:
    cfg = _write_config(tmp_path, "forearm_length_mm = 385.0", "")
    res = runner.invoke(app, ["model", "--config", str(cfg), *(["--json"] if as_json else [])])
    assert res.exit_code == 2
    assert "links.forearm_length_mm" in res.output
    assert "Field required" in res.output


def test_config_with_an_out_of_range_field_exits_2_naming_it(tmp_path: Path) -> None:
    cfg = _write_config(tmp_path, "max_pressure_mpa = 0.24", "max_pressure_mpa = 2.4")
    res = runner.invoke(app, ["model", "--config", str(cfg)])
    assert res.exit_code == 2
    assert "limits.max_pressure_mpa" in res.output


def test_another_robot_file_changes_the_report(tmp_path: Path) -> None:
    cfg = _write_config(tmp_path, "design_force_n = 20.0", "design_force_n = 0.0")
    res = runner.invoke(app, ["model", "--config", str(cfg), "--json"])
    assert res.exit_code == 0, res.output
    env = json.loads(res.stdout)["torque_envelope"]
    # No handle force: gravity only, shoulder max with the arm straight forward.
    assert env["force_n"] == 0.0
    assert env["shoulder_max_nm"] < 20.0
