"""Reading and validating the twin's parameter file (``controller/plant/twin.toml``).

Each physical entry is ``{ nominal, range?, source, dist? }`` (see the file's header). This
module checks the file's shape (pydantic, ``extra="forbid"``), that every nominal value and
range lies inside the physically admissible bounds of :data:`BOUNDS`, and reports every problem
as :class:`controller.model.params.ConfigError` with the dotted field name.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from controller.model.params import ConfigError

__all__ = [
    "BOUNDS",
    "DEFAULT_TWIN_FILE",
    "Entry",
    "TwinFile",
    "load_twin_file",
    "twin_file_from_dict",
]

DEFAULT_TWIN_FILE = Path(__file__).with_name("twin.toml")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Entry(_Strict):
    """One uncertain parameter in file units."""

    nominal: float
    range: tuple[float, float] | None = None
    source: str = Field(pattern=r"^(-|[BDVU](/[BDVU])*)$")
    dist: Literal["uniform", "log"] = "uniform"

    @model_validator(mode="after")
    def _range(self) -> Entry:
        if not math.isfinite(self.nominal):
            raise ValueError("nominal must be finite")
        if self.range is not None:
            lo, hi = self.range
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
                raise ValueError(f"range {list(self.range)} must be finite with lo < hi")
            if not lo <= self.nominal <= hi:
                raise ValueError(f"nominal {self.nominal} lies outside range {list(self.range)}")
            if self.dist == "log" and lo <= 0.0:
                raise ValueError("a log-uniform range must be positive")
        return self


class _Integration(_Strict):
    substep_ms: Entry


class _Mechanics(_Strict):
    upper_link_mass_scale: Entry
    forearm_link_mass_scale: Entry
    elbow_joint_mass_scale: Entry
    handle_mass_scale: Entry
    joint_viscous_nm_s_per_rad: Entry
    joint_coulomb_nm: Entry
    coulomb_smoothing_deg_s: Entry
    stop_margin_deg: Entry
    stop_stiffness_nm_per_rad: Entry
    stop_damping_nm_s_per_rad: Entry


class _Muscle(_Strict):
    efficiency: Entry
    bladder_exponent: Entry
    threshold_pressure_mpa: Entry
    elastic_pressure_at_max_mpa: Entry
    max_contraction_scale: Entry
    hysteresis_fraction: Entry
    presliding_mm: Entry
    viscous_n_s_per_m: Entry
    fibre_stiffness_n_per_mm: Entry
    min_contraction_mm: Entry
    contraction_at_limit_mm: Entry
    dead_volume_cm3: Entry


class _Valves(_Strict):
    sonic_conductance_dm3_s_bar: Entry
    critical_ratio: Entry
    on_dead_time_ms: Entry
    off_dead_time_ms: Entry
    stroke_time_ms: Entry


class _ValveCommon(_Strict):
    laminar_ratio: Entry
    subsonic_exponent: Entry
    pwm_frequency_hz: Entry
    pwm_latched: Entry


class _Gas(_Strict):
    gas_constant_j_per_kg_k: Entry
    temperature_k: Entry
    atmospheric_pressure_mpa: Entry
    reference_density_kg_per_m3: Entry
    reference_temperature_k: Entry
    polytropic_in: Entry
    polytropic_out: Entry
    polytropic_volume: Entry


class _Supply(_Strict):
    pressure_mpa: Entry
    droop_kpa_per_g_s: Entry
    time_constant_ms: Entry
    loss_time_constant_s: Entry


class _Sensors(_Strict):
    pot_arc_deg: Entry
    pot_linearity_spec_fraction: Entry
    pot_linearity_used_fraction: Entry
    pot_resistance_kohm: Entry
    daq_input_resistance_kohm: Entry
    pot_supply_v: Entry
    mount_offset_deg: Entry
    adc_bits: Entry
    adc_range_v: Entry
    noise_lsb: Entry
    delay_ms: Entry
    pressure_full_scale_mpa: Entry
    pressure_accuracy_fraction: Entry
    pressure_noise_fraction: Entry
    pressure_sensors_fitted: Entry
    supply_sensor_fitted: Entry


class _Human(_Strict):
    anthropometric_table: Literal["dempster_winter", "de_leva_male", "de_leva_female"]
    forearm_length_mm: Entry


class TwinFile(_Strict):
    schema_version: int = Field(ge=1, le=1)
    seed: int = Field(ge=0, lt=2**63)
    integration: _Integration
    mechanics: _Mechanics
    muscle: _Muscle
    valves: _Valves
    valve_common: _ValveCommon
    gas: _Gas
    supply: _Supply
    sensors: _Sensors
    human: _Human


# Physically admissible [lo, hi] for nominal values and ranges, in file units.
BOUNDS: dict[str, tuple[float, float]] = {
    "integration.substep_ms": (0.01, 0.5),
    "mechanics.upper_link_mass_scale": (0.5, 2.0),
    "mechanics.forearm_link_mass_scale": (0.5, 2.0),
    "mechanics.elbow_joint_mass_scale": (0.5, 2.0),
    "mechanics.handle_mass_scale": (0.5, 2.0),
    "mechanics.joint_viscous_nm_s_per_rad": (0.0, 20.0),
    "mechanics.joint_coulomb_nm": (0.0, 10.0),
    "mechanics.coulomb_smoothing_deg_s": (0.01, 20.0),
    "mechanics.stop_margin_deg": (0.0, 20.0),
    "mechanics.stop_stiffness_nm_per_rad": (10.0, 20000.0),
    "mechanics.stop_damping_nm_s_per_rad": (0.0, 100.0),
    "muscle.efficiency": (0.05, 1.0),
    "muscle.bladder_exponent": (0.5, 6.0),
    "muscle.threshold_pressure_mpa": (0.0, 0.1),
    "muscle.elastic_pressure_at_max_mpa": (0.01, 1.0),
    "muscle.max_contraction_scale": (0.5, 1.5),
    "muscle.hysteresis_fraction": (0.0, 0.5),
    "muscle.presliding_mm": (0.01, 10.0),
    "muscle.viscous_n_s_per_m": (0.0, 1e4),
    "muscle.fibre_stiffness_n_per_mm": (1.0, 1e4),
    "muscle.min_contraction_mm": (0.1, 10.0),
    "muscle.contraction_at_limit_mm": (0.0, 20.0),
    "muscle.dead_volume_cm3": (0.5, 200.0),
    "valves.sonic_conductance_dm3_s_bar": (0.0, 10.0),
    "valves.critical_ratio": (0.05, 0.95),
    "valves.on_dead_time_ms": (0.0, 20.0),
    "valves.off_dead_time_ms": (0.0, 20.0),
    "valves.stroke_time_ms": (0.05, 20.0),
    "valve_common.laminar_ratio": (0.9, 0.99999),
    "valve_common.subsonic_exponent": (0.1, 2.0),
    "valve_common.pwm_frequency_hz": (1.0, 1000.0),
    "valve_common.pwm_latched": (0.0, 1.0),
    "gas.gas_constant_j_per_kg_k": (250.0, 320.0),
    "gas.temperature_k": (250.0, 350.0),
    "gas.atmospheric_pressure_mpa": (0.07, 0.11),
    "gas.reference_density_kg_per_m3": (1.0, 1.4),
    "gas.reference_temperature_k": (250.0, 350.0),
    "gas.polytropic_in": (1.0, 1.4),
    "gas.polytropic_out": (1.0, 1.4),
    "gas.polytropic_volume": (1.0, 1.4),
    "supply.pressure_mpa": (0.0, 1.0),
    "supply.droop_kpa_per_g_s": (0.0, 100.0),
    "supply.time_constant_ms": (0.5, 5000.0),
    "supply.loss_time_constant_s": (0.001, 100.0),
    "sensors.pot_arc_deg": (90.0, 360.0),
    "sensors.pot_linearity_spec_fraction": (0.0, 0.1),
    "sensors.pot_linearity_used_fraction": (0.0, 1.0),
    "sensors.pot_resistance_kohm": (0.1, 1000.0),
    "sensors.daq_input_resistance_kohm": (1.0, 1e9),
    "sensors.pot_supply_v": (0.5, 10.0),
    "sensors.mount_offset_deg": (-20.0, 20.0),
    "sensors.adc_bits": (8.0, 24.0),
    "sensors.adc_range_v": (1.0, 20.0),
    "sensors.noise_lsb": (0.0, 100.0),
    "sensors.delay_ms": (0.0, 50.0),
    "sensors.pressure_full_scale_mpa": (0.05, 10.0),
    "sensors.pressure_accuracy_fraction": (0.0, 0.1),
    "sensors.pressure_noise_fraction": (0.0, 0.1),
    "sensors.pressure_sensors_fitted": (0.0, 1.0),
    "sensors.supply_sensor_fitted": (0.0, 1.0),
    "human.forearm_length_mm": (150.0, 500.0),
}


def _check_bounds(f: TwinFile) -> list[tuple[str, str]]:
    errors: list[tuple[str, str]] = []
    for dotted, (lo, hi) in BOUNDS.items():
        section, key = dotted.split(".")
        e: Entry = getattr(getattr(f, section), key)
        values = [e.nominal, *(e.range or ())]
        bad = [v for v in values if not lo <= v <= hi]
        if bad:
            errors.append((dotted, f"value {bad[0]} outside the admissible [{lo}, {hi}]"))
    flags = [("sensors", "pressure_sensors_fitted"), ("sensors", "supply_sensor_fitted")]
    flags += [("sensors", "adc_bits"), ("valve_common", "pwm_latched")]
    for section, flag in flags:
        e = getattr(getattr(f, section), flag)
        if e.nominal != round(e.nominal) or e.range is not None:
            errors.append((f"{section}.{flag}", "must be an integer without a range"))
    if f.integration.substep_ms.range is not None:
        errors.append(("integration.substep_ms", "the substep is not a plant uncertainty"))
    return errors


def twin_file_from_dict(data: dict[str, Any], source: str = "<dict>") -> TwinFile:
    """Validate a parsed twin file. Raises :class:`ConfigError` naming the first bad field."""
    try:
        f = TwinFile.model_validate(data)
    except ValidationError as exc:
        errors = [(".".join(str(p) for p in e["loc"]) or "<root>", e["msg"]) for e in exc.errors()]
        raise ConfigError(source, errors) from None
    errors = _check_bounds(f)
    if errors:
        raise ConfigError(source, errors)
    return f


def load_twin_file(path: Path | str | None = None) -> TwinFile:
    """Read and validate a twin parameter file (default: the packaged ``twin.toml``)."""
    p = Path(path) if path is not None else DEFAULT_TWIN_FILE
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), [("<file>", f"cannot read: {exc.strerror}")]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), [("<file>", f"not valid TOML: {exc}")]) from None
    return twin_file_from_dict(data, source=str(p))
