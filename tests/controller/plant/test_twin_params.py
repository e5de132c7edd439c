"""TwinParams: the parameter file, nominal values in SI, sampling inside the ranges."""

from __future__ import annotations

import dataclasses as dc
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.model.params import ConfigError, default_robot
from controller.plant.params import TwinParams
from controller.plant.params_file import DEFAULT_TWIN_FILE, load_twin_file, twin_file_from_dict


def _raw() -> dict[str, Any]:
    return tomllib.loads(DEFAULT_TWIN_FILE.read_text(encoding="utf-8"))


def test_nominal_is_the_file_in_si() -> None:
    p = TwinParams.nominal()
    r = default_robot()
    assert p.substep == pytest.approx(1e-4)
    assert p.mech.m1 == r.m1 and p.mech.mj2 == r.mj2
    assert p.mech.stop_upper[0] == pytest.approx(r.shoulder.upper + math.radians(3.0))
    for c in p.couples:
        assert c.efficiency == 0.43
        assert c.dead_volume == pytest.approx(10e-6)
        assert c.presliding == pytest.approx(0.5e-3)
        assert c.fibre_stiffness == pytest.approx(200e3)
    assert p.couples[0].max_contraction == pytest.approx(0.110)
    assert p.couples[3].max_contraction == pytest.approx(0.090)
    assert p.couples[0].segments == 4 and p.couples[2].segments == 3
    for v in p.valves:
        assert v.conductance == pytest.approx(0.4e-8)
        assert v.on_dead == pytest.approx(1e-3) and v.stroke == pytest.approx(0.7e-3)
    assert p.gas.supply_pressure == pytest.approx(0.24e6)
    assert p.gas.droop == pytest.approx(5e6)  # 5 kPa per g/s = 5e6 Pa per kg/s
    assert p.sensors.lsb == pytest.approx(20.0 / 4096)
    assert p.sensors.pressure_sensors is False  # the paper feeds back pots only
    assert p.sampled is False


def test_plant_uses_a_different_anthropometric_table_than_the_controllers() -> None:
    # controller.model.anthropometrics defaults to Dempster/Winter (the controllers' model)
    assert TwinParams.nominal().anthropometric_table != "dempster_winter"


def test_sampling_is_deterministic_and_varies() -> None:
    a, b, c = TwinParams.sample(3), TwinParams.sample(3), TwinParams.sample(4)
    assert a == b
    assert a != c
    assert a.sampled
    assert len({v.conductance for v in a.valves}) == 8  # each valve its own draw
    assert len({x.efficiency for x in a.couples}) == 4  # each couple its own draw


def _in(value: float, rng: list[float], scale: float = 1.0) -> bool:
    lo, hi = rng
    return lo * scale * (1 - 1e-12) <= value <= hi * scale * (1 + 1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2, 17, 123])
def test_samples_stay_inside_the_ranges(seed: int) -> None:
    raw = _raw()
    p = TwinParams.sample(seed)
    mu, va, me = raw["muscle"], raw["valves"], raw["mechanics"]
    for c in p.couples:
        assert _in(c.efficiency, mu["efficiency"]["range"])
        assert _in(c.bladder_exponent, mu["bladder_exponent"]["range"])
        assert _in(c.hysteresis, mu["hysteresis_fraction"]["range"])
        assert _in(c.viscous, mu["viscous_n_s_per_m"]["range"])
        assert _in(c.dead_volume, mu["dead_volume_cm3"]["range"], 1e-6)
        assert _in(c.threshold_pressure, mu["threshold_pressure_mpa"]["range"], 1e6)
    for v in p.valves:
        assert _in(v.conductance, va["sonic_conductance_dm3_s_bar"]["range"], 1e-8)
        assert _in(v.critical_ratio, va["critical_ratio"]["range"])
        assert _in(v.on_dead, va["on_dead_time_ms"]["range"], 1e-3)
        assert _in(v.stroke, va["stroke_time_ms"]["range"], 1e-3)
    for i in range(2):
        assert _in(p.mech.joint_viscous[i], me["joint_viscous_nm_s_per_rad"]["range"])
        assert _in(p.mech.joint_coulomb[i], me["joint_coulomb_nm"]["range"])
    r = default_robot()
    assert _in(p.mech.m1, me["upper_link_mass_scale"]["range"], r.m1)
    assert _in(p.gas.alpha_in, raw["gas"]["polytropic_in"]["range"])
    assert _in(p.gas.supply_pressure, raw["supply"]["pressure_mpa"]["range"], 1e6)
    assert _in(p.sensors.delay, raw["sensors"]["delay_ms"]["range"], 1e-3)
    # fixed entries never move
    assert p.gas.pwm_frequency == 50.0
    assert p.sensors.arc == pytest.approx(math.radians(340.0))


def test_linearity_curves_stay_within_the_spec_and_are_independent_linearity() -> None:
    for seed in range(6):
        p = TwinParams.sample(seed)
        for curve in p.sensors.linearity:
            u = np.linspace(0.0, 1.0, 5001)
            e = curve.error(u)
            assert np.max(np.abs(e)) <= p.sensors.linearity_spec * (1 + 1e-9)
            assert np.max(np.abs(e)) >= 0.3 * p.sensors.linearity_spec * (1 - 1e-9)
            slope, icpt = np.polyfit(u, e, 1)  # best-fit line already removed
            assert abs(slope) < 1e-4 and abs(icpt) < 1e-4  # vs peaks of ~1e-2
    n = TwinParams.nominal().sensors.linearity
    assert n[0] != n[1]  # two units, two curves


def test_bad_files_name_the_field(tmp_path: Path) -> None:
    raw = _raw()
    raw["muscle"]["efficiency"] = {"nominal": 0.9, "range": [0.3, 0.7], "source": "U"}
    with pytest.raises(ConfigError) as ei:
        twin_file_from_dict(raw)
    assert ei.value.field == "muscle.efficiency"

    raw = _raw()
    raw["valves"]["critical_ratio"] = {"nominal": 0.99, "source": "U"}
    with pytest.raises(ConfigError, match=r"valves\.critical_ratio"):
        twin_file_from_dict(raw)

    raw = _raw()
    raw["gas"]["surprise"] = {"nominal": 1.0, "source": "U"}
    with pytest.raises(ConfigError, match=r"gas\.surprise"):
        twin_file_from_dict(raw)

    raw = _raw()
    raw["supply"]["droop_kpa_per_g_s"]["source"] = "maybe"
    with pytest.raises(ConfigError, match=r"supply\.droop_kpa_per_g_s"):
        twin_file_from_dict(raw)

    raw = _raw()
    raw["integration"]["substep_ms"]["range"] = [0.05, 0.2]
    with pytest.raises(ConfigError, match=r"integration\.substep_ms"):
        twin_file_from_dict(raw)

    bad = tmp_path / "bad.toml"
    bad.write_text("seed = [", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_twin_file(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_twin_file(tmp_path / "missing.toml")


def test_a_robot_variant_is_two_files(tmp_path: Path) -> None:
    from controller.model.params import DEFAULT_ROBOT_FILE

    robot = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8").replace(
        "pulley_diameter_mm = 63.66", "pulley_diameter_mm = 70.0"
    )
    (tmp_path / "robot.toml").write_text(robot, encoding="utf-8")
    twin = DEFAULT_TWIN_FILE.read_text(encoding="utf-8").replace(
        "sonic_conductance_dm3_s_bar = { nominal = 0.4,",
        "sonic_conductance_dm3_s_bar = { nominal = 0.7,",
    )
    (tmp_path / "twin.toml").write_text(twin, encoding="utf-8")
    p = TwinParams.from_files(tmp_path / "robot.toml", tmp_path / "twin.toml")
    assert p.robot.pulley_radius == pytest.approx(0.035)
    assert p.valves[0].conductance == pytest.approx(0.7e-8)


def test_sample_rejects_bad_seeds() -> None:
    with pytest.raises(ValueError, match="seed"):
        TwinParams.sample(-1)


def test_params_are_frozen() -> None:
    p = TwinParams.nominal()
    with pytest.raises(dc.FrozenInstanceError):
        p.seed = 3  # type: ignore[misc]
