"""The plant's parameters in SI: :class:`TwinParams` (nominal or randomly drawn).

``TwinParams.nominal()`` uses the nominal column of ``twin.toml``; ``TwinParams.sample(seed)``
draws every parameter that has a range inside it (uniform or log-uniform), independently per
couple (muscle entries), per valve (valve entries) and per joint (friction, mount offset). The
robot's geometry comes from the robot file (:class:`controller.model.params.RobotModel`).

The per-unit sensor errors (potentiometer linearity curves, pressure-transducer offsets) are
drawn from the seed in both cases (the file's ``seed`` for the nominal twin): a real unit has a
particular error curve, never zero.

These parameters belong to the PLANT. Controllers must never read them: their internal model
comes from the robot file and Dempster/Winter anthropometrics (docs/twin.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.model import units
from controller.model.anthropometrics import SegmentTable
from controller.model.params import RobotModel, default_robot, load_robot
from controller.plant.params_file import Entry, TwinFile, load_twin_file

__all__ = [
    "CoupleParams",
    "GasSupplyParams",
    "LinearityCurve",
    "MechanicsParams",
    "SensorParams",
    "TwinParams",
    "ValveParams",
]

FloatArray = npt.NDArray[np.float64]
N_HARMONICS = 4


@dataclass(frozen=True, slots=True)
class MechanicsParams:
    """Robot links (uniform rods m1, m2; point masses mj2 at the elbow, mh at the handle),
    joint friction per joint and the end stops. SI."""

    l1: float
    l2: float
    m1: float
    m2: float
    mj2: float
    mh: float
    joint_viscous: tuple[float, float]  # N m s/rad
    joint_coulomb: tuple[float, float]  # N m
    coulomb_rate: float  # rad/s, tanh width
    stop_lower: tuple[float, float]  # rad (machine range minus margin)
    stop_upper: tuple[float, float]
    stop_stiffness: float  # N m/rad
    stop_damping: float  # N m s/rad
    g: float


@dataclass(frozen=True, slots=True)
class CoupleParams:
    """One couple (``muscles`` straight-fibre muscles in parallel sharing one pressure)."""

    segments: int
    segment_length: float  # l0, m
    ring_radius: float  # r0, m
    muscles: int
    efficiency: float  # eta
    bladder_exponent: float
    threshold_pressure: float  # Pa
    elastic_pressure_max: float  # Pa, p_el at x_max
    max_contraction: float  # x_max, m
    hysteresis: float  # mu_h
    presliding: float  # Dahl delta, m
    viscous: float  # N s/m per muscle
    fibre_stiffness: float  # N/m per muscle
    min_contraction: float  # m
    contraction_at_limit: float  # m, contraction of the stretched muscle at its machine limit
    dead_volume: float  # m^3 per couple


@dataclass(frozen=True, slots=True)
class ValveParams:
    """One 2/2 on/off valve."""

    conductance: float  # C, m^3/(s Pa)
    critical_ratio: float  # b
    on_dead: float  # s
    off_dead: float  # s
    stroke: float  # s


@dataclass(frozen=True, slots=True)
class GasSupplyParams:
    """Air, ISO 6358 constants, PWM, and the supply."""

    gas_constant: float  # J/(kg K)
    temperature: float  # K
    atmosphere: float  # Pa absolute
    ref_density: float  # kg/m^3
    ref_temperature: float  # K
    alpha_in: float
    alpha_out: float
    alpha_volume: float
    laminar_ratio: float
    subsonic_exponent: float
    pwm_frequency: float  # Hz
    pwm_latched: bool  # duty held per PWM period (else streamed: a new duty acts at once)
    supply_pressure: float  # Pa gauge, regulated
    droop: float  # Pa per kg/s of supply flow
    supply_time_constant: float  # s
    loss_time_constant: float  # s


@dataclass(frozen=True, slots=True)
class LinearityCurve:
    """Independent-linearity error of one potentiometer, fraction of full scale, over the
    electrical travel u in [0, 1]: sum_k a_k sin(2 pi k u + phi_k) - (c0 + c1 u) (the best-fit
    line of the harmonics removed, as independent linearity is defined)."""

    amplitudes: tuple[float, ...]
    phases: tuple[float, ...]
    c0: float
    c1: float

    def error(self, u: FloatArray) -> FloatArray:
        """Error (fraction of full scale) at travel fractions u (any shape)."""
        u = np.asarray(u, dtype=np.float64)
        e = -(self.c0 + self.c1 * u)
        for k, (a, ph) in enumerate(zip(self.amplitudes, self.phases, strict=True), start=1):
            e = e + a * np.sin(2.0 * np.pi * k * u + ph)
        return np.asarray(e, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Potentiometers, DAQ and (optional) pressure transducers."""

    arc: float  # rad
    linearity_spec: float  # fraction of full scale
    linearity: tuple[LinearityCurve, LinearityCurve]
    pot_resistance: float  # ohm
    input_resistance: float  # ohm
    pot_supply: float  # V
    mount_offset: tuple[float, float]  # rad
    adc_bits: int
    adc_range: float  # +-V
    noise_lsb: float
    delay: float  # s
    pressure_sensors: bool
    supply_sensor: bool
    pressure_full_scale: float  # Pa
    pressure_offset: tuple[float, float, float, float, float]  # Pa (4 couples + supply)
    pressure_noise: float  # Pa RMS

    @property
    def lsb(self) -> float:
        """Volts per ADC code."""
        return 2.0 * self.adc_range / float(2**self.adc_bits)


@dataclass(frozen=True, slots=True)
class TwinParams:
    """Everything the plant needs, in SI. Build with :meth:`nominal` or :meth:`sample`."""

    robot: RobotModel
    seed: int
    sampled: bool
    substep: float  # s
    mech: MechanicsParams
    couples: tuple[CoupleParams, CoupleParams, CoupleParams, CoupleParams]
    valves: tuple[ValveParams, ...]  # 8
    gas: GasSupplyParams
    sensors: SensorParams
    anthropometric_table: SegmentTable
    forearm_length: float  # m, human elbow to wrist
    source: str

    @classmethod
    def nominal(cls, robot: RobotModel | None = None, path: Path | str | None = None) -> TwinParams:
        """The nominal plant (file's nominal values; sensor units drawn from the file seed)."""
        f = load_twin_file(path)
        return _build(f, robot or default_robot(), f.seed, None, str(path or "twin.toml"))

    @classmethod
    def sample(
        cls, seed: int, robot: RobotModel | None = None, path: Path | str | None = None
    ) -> TwinParams:
        """A plant drawn inside the robustness ranges with ``seed`` (deterministic)."""
        if not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        f = load_twin_file(path)
        rng = np.random.default_rng([seed, 0])
        return _build(f, robot or default_robot(), seed, rng, str(path or "twin.toml"))

    @classmethod
    def from_files(cls, robot_file: Path | str, twin_file: Path | str) -> TwinParams:
        """Nominal plant of a robot variant: its robot file plus its twin file."""
        return cls.nominal(load_robot(robot_file), twin_file)


def _draw(e: Entry, rng: np.random.Generator | None, n: int = 1) -> list[float]:
    if rng is None or e.range is None:
        return [e.nominal] * n
    lo, hi = e.range
    if e.dist == "log":
        return [float(v) for v in np.exp(rng.uniform(math.log(lo), math.log(hi), n))]
    return [float(v) for v in rng.uniform(lo, hi, n)]


def _one(e: Entry, rng: np.random.Generator | None) -> float:
    return _draw(e, rng)[0]


def linearity_curve(rng: np.random.Generator, peak: float) -> LinearityCurve:
    """A smooth random error curve whose deviation from its best-fit line peaks at ``peak``."""
    k = np.arange(1, N_HARMONICS + 1, dtype=np.float64)
    amps = rng.standard_normal(N_HARMONICS) / k
    phases = rng.uniform(0.0, 2.0 * np.pi, N_HARMONICS)
    u = np.linspace(0.0, 1.0, 2001)
    raw = (amps[:, None] * np.sin(2.0 * np.pi * k[:, None] * u[None, :] + phases[:, None])).sum(0)
    c1, c0 = np.polyfit(u, raw, 1)
    resid = raw - (c0 + c1 * u)
    scale = peak / float(np.max(np.abs(resid))) if peak > 0.0 else 0.0
    return LinearityCurve(
        amplitudes=tuple(float(a) * scale for a in amps),
        phases=tuple(float(p) for p in phases),
        c0=float(c0) * scale,
        c1=float(c1) * scale,
    )


def _build(
    f: TwinFile, robot: RobotModel, seed: int, rng: np.random.Generator | None, source: str
) -> TwinParams:
    m = f.mechanics
    margin = units.deg(_one(m.stop_margin_deg, rng))
    mech = MechanicsParams(
        l1=robot.l1,
        l2=robot.l2,
        m1=robot.m1 * _one(m.upper_link_mass_scale, rng),
        m2=robot.m2 * _one(m.forearm_link_mass_scale, rng),
        mj2=robot.mj2 * _one(m.elbow_joint_mass_scale, rng),
        mh=robot.mh * _one(m.handle_mass_scale, rng),
        joint_viscous=_pair(_draw(m.joint_viscous_nm_s_per_rad, rng, 2)),
        joint_coulomb=_pair(_draw(m.joint_coulomb_nm, rng, 2)),
        coulomb_rate=units.deg(_one(m.coulomb_smoothing_deg_s, rng)),
        stop_lower=(robot.shoulder.lower - margin, robot.elbow.lower - margin),
        stop_upper=(robot.shoulder.upper + margin, robot.elbow.upper + margin),
        stop_stiffness=_one(m.stop_stiffness_nm_per_rad, rng),
        stop_damping=_one(m.stop_damping_nm_s_per_rad, rng),
        g=robot.g,
    )

    mu = f.muscle
    draws = {name: _draw(getattr(mu, name), rng, 4) for name in type(mu).model_fields}
    couples = []
    for c in range(4):
        spec = robot.shoulder_muscle if c < 2 else robot.elbow_muscle
        couples.append(
            CoupleParams(
                segments=spec.segments,
                segment_length=spec.length / spec.segments,
                ring_radius=spec.rest_diameter / 2.0,
                muscles=robot.muscles_per_couple,
                efficiency=draws["efficiency"][c],
                bladder_exponent=draws["bladder_exponent"][c],
                threshold_pressure=units.mpa(draws["threshold_pressure_mpa"][c]),
                elastic_pressure_max=units.mpa(draws["elastic_pressure_at_max_mpa"][c]),
                max_contraction=spec.max_contraction * draws["max_contraction_scale"][c],
                hysteresis=draws["hysteresis_fraction"][c],
                presliding=units.mm(draws["presliding_mm"][c]),
                viscous=draws["viscous_n_s_per_m"][c],
                fibre_stiffness=draws["fibre_stiffness_n_per_mm"][c] / units.MM,
                min_contraction=units.mm(draws["min_contraction_mm"][c]),
                contraction_at_limit=units.mm(draws["contraction_at_limit_mm"][c]),
                dead_volume=units.cm3(draws["dead_volume_cm3"][c]),
            )
        )

    v = f.valves
    vd = {name: _draw(getattr(v, name), rng, 8) for name in type(v).model_fields}
    valves = tuple(
        ValveParams(
            conductance=units.dm3_s_bar(vd["sonic_conductance_dm3_s_bar"][k]),
            critical_ratio=vd["critical_ratio"][k],
            on_dead=units.ms(vd["on_dead_time_ms"][k]),
            off_dead=units.ms(vd["off_dead_time_ms"][k]),
            stroke=units.ms(vd["stroke_time_ms"][k]),
        )
        for k in range(8)
    )

    g, vc, s = f.gas, f.valve_common, f.supply
    gas = GasSupplyParams(
        gas_constant=_one(g.gas_constant_j_per_kg_k, rng),
        temperature=_one(g.temperature_k, rng),
        atmosphere=units.mpa(_one(g.atmospheric_pressure_mpa, rng)),
        ref_density=_one(g.reference_density_kg_per_m3, rng),
        ref_temperature=_one(g.reference_temperature_k, rng),
        alpha_in=_one(g.polytropic_in, rng),
        alpha_out=_one(g.polytropic_out, rng),
        alpha_volume=_one(g.polytropic_volume, rng),
        laminar_ratio=_one(vc.laminar_ratio, rng),
        subsonic_exponent=_one(vc.subsonic_exponent, rng),
        pwm_frequency=_one(vc.pwm_frequency_hz, rng),
        pwm_latched=bool(_one(vc.pwm_latched, rng)),
        supply_pressure=units.mpa(_one(s.pressure_mpa, rng)),
        droop=units.kpa(_one(s.droop_kpa_per_g_s, rng)) * 1e3,  # per g/s -> per kg/s
        supply_time_constant=units.ms(_one(s.time_constant_ms, rng)),
        loss_time_constant=_one(s.loss_time_constant_s, rng),
    )

    se = f.sensors
    srng = np.random.default_rng([seed, 1])  # per-unit sensor errors: always drawn
    spec_frac = _one(se.pot_linearity_spec_fraction, rng)
    used = _draw(se.pot_linearity_used_fraction, rng, 2)
    curves = (
        linearity_curve(srng, spec_frac * used[0]),
        linearity_curve(srng, spec_frac * used[1]),
    )
    fs = units.mpa(_one(se.pressure_full_scale_mpa, rng))
    acc = _one(se.pressure_accuracy_fraction, rng)
    offsets = srng.uniform(-acc * fs, acc * fs, 5)
    sensors = SensorParams(
        arc=units.deg(_one(se.pot_arc_deg, rng)),
        linearity_spec=spec_frac,
        linearity=curves,
        pot_resistance=_one(se.pot_resistance_kohm, rng) * 1e3,
        input_resistance=_one(se.daq_input_resistance_kohm, rng) * 1e3,
        pot_supply=_one(se.pot_supply_v, rng),
        mount_offset=_pair([units.deg(x) for x in _draw(se.mount_offset_deg, rng, 2)]),
        adc_bits=int(_one(se.adc_bits, rng)),
        adc_range=_one(se.adc_range_v, rng),
        noise_lsb=_one(se.noise_lsb, rng),
        delay=units.ms(_one(se.delay_ms, rng)),
        pressure_sensors=bool(_one(se.pressure_sensors_fitted, rng)),
        supply_sensor=bool(_one(se.supply_sensor_fitted, rng)),
        pressure_full_scale=fs,
        pressure_offset=(
            float(offsets[0]),
            float(offsets[1]),
            float(offsets[2]),
            float(offsets[3]),
            float(offsets[4]),
        ),
        pressure_noise=_one(se.pressure_noise_fraction, rng) * fs,
    )
    return TwinParams(
        robot=robot,
        seed=seed,
        sampled=rng is not None,
        substep=units.ms(f.integration.substep_ms.nominal),
        mech=mech,
        couples=(couples[0], couples[1], couples[2], couples[3]),
        valves=valves,
        gas=gas,
        sensors=sensors,
        anthropometric_table=f.human.anthropometric_table,
        forearm_length=units.mm(_one(f.human.forearm_length_mm, rng)),
        source=source,
    )


def _pair(v: list[float]) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))
