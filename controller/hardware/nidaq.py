"""The real rig through NI-DAQmx (the official ``nidaqmx`` package, imported lazily here and
nowhere else).

- Potentiometers: one analog-input task, two voltage channels, read on demand each tick (the
  control loop is the clock); volts -> angle through the per-robot multi-point calibration table
  of the rig's hardware config file.
- Valves: one hardware-timed, buffered digital-output task on 8 lines (valve order of
  docs/conventions.md) clocked at ``do_sample_rate_hz``; each ``write`` streams the next loop
  period of the PWM pattern (phase-continuous across ticks).
- Safety: every valve line is driven low on ``configure``, ``deactivate`` and on ANY driver
  exception (then :class:`HardwareFault` is raised, which sends the runtime to Fault). Digital
  lines keep their last level when a task stops, so "closed" is always written explicitly.
"""

from __future__ import annotations

import contextlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from controller.hardware.interface import (
    N_VALVES,
    HardwareCapabilities,
    HardwareFault,
    HardwareInterface,
    SensorReading,
    ValveCommand,
)
from controller.model import units
from controller.model.params import ConfigError

__all__ = ["NidaqConfig", "NidaqHardware", "load_nidaq_config", "pwm_samples"]

FloatArray = npt.NDArray[np.float64]


class _Cal(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    volts: list[float] = Field(min_length=2, max_length=64)
    angle_deg: list[float] = Field(min_length=2, max_length=64)

    @model_validator(mode="after")
    def _check(self) -> _Cal:
        if len(self.volts) != len(self.angle_deg):
            raise ValueError("volts and angle_deg must have the same length")
        if any(b <= a for a, b in zip(self.volts, self.volts[1:], strict=False)):
            raise ValueError("volts must be strictly increasing")
        if not all(math.isfinite(v) for v in [*self.volts, *self.angle_deg]):
            raise ValueError("calibration values must be finite")
        return self


class _Daq(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    ai_shoulder: str = Field(min_length=1)
    ai_elbow: str = Field(min_length=1)
    ai_terminal: str = Field(default="RSE", pattern="^(RSE|DIFF|NRSE)$")
    ai_min_v: float = Field(default=0.0, ge=-10, le=10)
    ai_max_v: float = Field(default=10.0, ge=-10, le=10)
    pot_supply_v: float = Field(default=10.0, gt=0, le=10)
    valve_lines: str = Field(min_length=1)
    do_sample_rate_hz: float = Field(default=10000.0, ge=1000, le=1e6)
    pwm_frequency_hz: float = Field(default=50.0, ge=5, le=500)
    open_circuit_margin_v: float = Field(default=0.05, ge=0, le=1)


class _Valves(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    #: valve order of docs/conventions.md (couple c: supply 2 c, exhaust 2 c + 1)
    conductance_dm3_s_bar: list[float] = Field(min_length=8, max_length=8)

    @model_validator(mode="after")
    def _check(self) -> _Valves:
        for k, c in enumerate(self.conductance_dm3_s_bar):
            if not (math.isfinite(c) and 0.01 <= c <= 100.0):
                raise ValueError(
                    f"conductance_dm3_s_bar[{k}] = {c!r}: each sonic conductance must be in "
                    "[0.01, 100] dm3/(s bar)"
                )
        return self


class _Pressure(BaseModel):
    """Couple pressure transducers (optional; at least at commissioning, for the valve
    measurement): linear, gauge kPa = (V - zero_v) * kpa_per_v, in the couple order of
    docs/conventions.md, on the pots' task (same terminal configuration and range)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    ai: list[str] = Field(min_length=4, max_length=4)
    zero_v: list[float] = Field(min_length=4, max_length=4)
    kpa_per_v: list[float] = Field(min_length=4, max_length=4)
    #: report the pressures to the controllers in normal operation (fuzzy-pd then runs its
    #: torque cascade on them); false: read only by the commissioning valve measurement
    use_in_control: bool = False

    @model_validator(mode="after")
    def _check(self) -> _Pressure:
        for k, v in enumerate(self.zero_v):
            if not math.isfinite(v):
                raise ValueError(f"zero_v[{k}] = {v!r} must be finite")
        for k, g in enumerate(self.kpa_per_v):
            if not (math.isfinite(g) and 0.1 <= g <= 1e4):
                raise ValueError(f"kpa_per_v[{k}] = {g!r} must be in [0.1, 1e4] kPa per volt")
        if len(set(self.ai)) != 4:
            raise ValueError("the four transducers need four different channels")
        return self


class _Rig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    schema_version: int = Field(ge=1, le=1)
    robot_serial: str = Field(min_length=1, max_length=64)
    daq: _Daq
    calibration: dict[str, _Cal]
    valves: _Valves | None = None
    pressure: _Pressure | None = None

    @model_validator(mode="after")
    def _joints(self) -> _Rig:
        if set(self.calibration) != {"shoulder", "elbow"}:
            raise ValueError("calibration needs exactly the tables 'shoulder' and 'elbow'")
        return self


@dataclass(frozen=True, slots=True)
class NidaqConfig:
    """A rig's DAQ wiring and calibration (SI: calibration angles in rad)."""

    robot_serial: str
    ai_channels: tuple[str, str]
    ai_terminal: str
    ai_range: tuple[float, float]
    pot_supply_v: float
    valve_lines: str
    do_rate: float
    pwm_frequency: float
    open_circuit_margin_v: float
    cal_volts: tuple[FloatArray, FloatArray]
    cal_angle: tuple[FloatArray, FloatArray]
    #: measured valve conductances, m^3/(s Pa), or None (the rig file's optional [valves])
    valve_conductance: tuple[float, ...] | None = None
    #: couple pressure transducers (the rig file's optional [pressure]): channels, zero
    #: volts, Pa per volt; empty without them
    pressure_channels: tuple[str, ...] = ()
    pressure_zero_v: tuple[float, ...] = ()
    pressure_pa_per_v: tuple[float, ...] = ()
    #: the transducers' pressures reach the controllers in normal operation
    pressure_in_control: bool = False


def load_nidaq_config(path: Path | str) -> NidaqConfig:
    """Parse a rig file; raises ConfigError naming the field."""
    p = Path(path)
    try:
        data: dict[str, Any] = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(str(p), [("<file>", str(exc))]) from None
    try:
        rig = _Rig.model_validate(data)
    except ValidationError as exc:
        errs = [(".".join(str(x) for x in e["loc"]) or "<root>", e["msg"]) for e in exc.errors()]
        raise ConfigError(str(p), errs) from None
    cal = rig.calibration
    return NidaqConfig(
        robot_serial=rig.robot_serial,
        ai_channels=(rig.daq.ai_shoulder, rig.daq.ai_elbow),
        ai_terminal=rig.daq.ai_terminal,
        ai_range=(rig.daq.ai_min_v, rig.daq.ai_max_v),
        pot_supply_v=rig.daq.pot_supply_v,
        valve_lines=rig.daq.valve_lines,
        do_rate=rig.daq.do_sample_rate_hz,
        pwm_frequency=rig.daq.pwm_frequency_hz,
        open_circuit_margin_v=rig.daq.open_circuit_margin_v,
        cal_volts=(np.array(cal["shoulder"].volts), np.array(cal["elbow"].volts)),
        cal_angle=(
            units.deg(np.array(cal["shoulder"].angle_deg)),
            units.deg(np.array(cal["elbow"].angle_deg)),
        ),
        valve_conductance=None
        if rig.valves is None
        else tuple(float(units.dm3_s_bar(c)) for c in rig.valves.conductance_dm3_s_bar),
        pressure_channels=() if rig.pressure is None else tuple(rig.pressure.ai),
        pressure_zero_v=() if rig.pressure is None else tuple(rig.pressure.zero_v),
        pressure_pa_per_v=()
        if rig.pressure is None
        else tuple(float(units.kpa(g)) for g in rig.pressure.kpa_per_v),
        pressure_in_control=rig.pressure is not None and rig.pressure.use_in_control,
    )


def pwm_samples(duty: FloatArray, t0: float, n: int, rate: float, freq: float) -> list[int]:
    """Digital-output words (bit k = valve k) for n samples starting at time t0 (s): each valve
    is high during the first ``duty * period`` of every PWM period (phase from absolute time,
    so consecutive calls are continuous)."""
    t = t0 + np.arange(n) / rate
    phase = np.mod(t * freq, 1.0)  # (n,)
    on = phase[:, None] < np.clip(duty, 0.0, 1.0)[None, :]  # (n, 8)
    words = (on.astype(np.uint32) << np.arange(N_VALVES, dtype=np.uint32)[None, :]).sum(axis=1)
    return [int(w) for w in words]


class NidaqHardware(HardwareInterface):
    """A Pneumarm rig on an NI multifunction DAQ."""

    def __init__(self, config: NidaqConfig, read_pressure: bool | None = None) -> None:
        """``read_pressure``: read the ``[pressure]`` transducers (default: when the rig file
        says ``use_in_control``; the commissioning valve measurement asks for them)."""
        self.config = config
        want = config.pressure_in_control if read_pressure is None else read_pressure
        if want and not config.pressure_channels:
            raise ValueError("this rig file has no [pressure] transducers to read")
        self._pressure_channels = config.pressure_channels if want else ()
        self._ai: Any = None
        self._do: Any = None
        self._nidaqmx: Any = None
        self._active = False

    @property
    def capabilities(self) -> HardwareCapabilities:
        return HardwareCapabilities(
            kind="nidaq",
            has_pressure_sensors=bool(self._pressure_channels),
            has_supply_sensor=False,
            pwm_frequency_hz=self.config.pwm_frequency,
            max_rate_hz=1000.0,
            valve_conductance=self.config.valve_conductance,
        )

    # lifecycle -----------------------------------------------------------------------------
    def configure(self) -> None:
        try:
            import nidaqmx
            from nidaqmx.constants import AcquisitionType, LineGrouping, TerminalConfiguration
        except ImportError as exc:  # pragma: no cover - depends on the extra being installed
            raise HardwareFault(
                "the nidaqmx package is not installed: pip install 'pneumarm[hardware]'"
            ) from exc
        self._nidaqmx = nidaqmx
        c = self.config
        try:
            self._force_valves_closed()
            ai = nidaqmx.Task("pneumarm-pots")
            for chan in (*c.ai_channels, *self._pressure_channels):
                ai.ai_channels.add_ai_voltage_chan(
                    chan,
                    terminal_config=getattr(TerminalConfiguration, c.ai_terminal),
                    min_val=c.ai_range[0],
                    max_val=c.ai_range[1],
                )
            self._ai = ai
            do = nidaqmx.Task("pneumarm-valves")
            do.do_channels.add_do_chan(c.valve_lines, line_grouping=LineGrouping.CHAN_FOR_ALL_LINES)
            do.timing.cfg_samp_clk_timing(
                c.do_rate,
                sample_mode=AcquisitionType.CONTINUOUS,
                samps_per_chan=int(c.do_rate),  # one second of buffer
            )
            from nidaqmx.constants import RegenerationMode

            do.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
            self._do = do
        except HardwareFault:
            raise
        except Exception as exc:
            self._fail(f"configure failed: {exc}")

    def activate(self) -> None:
        if self._do is None or self._ai is None:
            raise HardwareFault("activate() before configure()")
        try:
            # Prime the output buffer with 20 ms of "all closed" before the clock starts.
            self._do.write([0] * max(1, int(0.02 * self.config.do_rate)), auto_start=False)
            self._do.start()
            self._ai.start()
        except Exception as exc:
            self._fail(f"activate failed: {exc}")
        self._active = True

    def deactivate(self) -> None:
        self._active = False
        for task in (self._do, self._ai):
            if task is None:
                continue
            # closing must continue whatever the driver says
            with contextlib.suppress(Exception):
                task.stop()
            with contextlib.suppress(Exception):
                task.close()
        self._do = None
        self._ai = None
        try:
            self._force_valves_closed()
        except Exception as exc:
            raise HardwareFault(f"could not drive the valve lines low: {exc}") from exc

    # I/O -----------------------------------------------------------------------------------
    def read(self, t: float, dt: float) -> SensorReading:
        if self._ai is None:
            raise HardwareFault("read() on an unconfigured rig")
        try:
            raw = self._ai.read()
        except Exception as exc:
            self._fail(f"potentiometer read failed: {exc}")
        c = self.config
        n_p = len(self._pressure_channels)
        allv = np.asarray(raw, dtype=np.float64).reshape(2 + n_p)
        volts = allv[:2].copy()
        q = np.array([np.interp(volts[i], c.cal_volts[i], c.cal_angle[i]) for i in range(2)])
        pressure = None
        if n_p:
            pressure = (allv[2:] - np.asarray(c.pressure_zero_v)) * np.asarray(c.pressure_pa_per_v)
        return SensorReading(t=t, q=q, volts=volts, pressure=pressure)

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        if self._do is None or not self._active:
            raise HardwareFault("write() on an inactive rig")
        duty = np.asarray(command.duty, dtype=np.float64)
        if duty.shape != (N_VALVES,) or not np.all(np.isfinite(duty)):
            self._fail(f"invalid valve command {duty!r}")
        n = max(1, round(dt * self.config.do_rate))
        words = pwm_samples(duty, t, n, self.config.do_rate, self.config.pwm_frequency)
        try:
            self._do.write(words, auto_start=False)
        except Exception as exc:
            self._fail(f"valve write failed: {exc}")

    # safety ----------------------------------------------------------------------------------
    def _force_valves_closed(self) -> None:
        """Drive every valve line low with an on-demand task (independent of the streaming one)."""
        from nidaqmx.constants import LineGrouping

        nidaqmx = self._nidaqmx
        if nidaqmx is None:
            import nidaqmx as _n

            nidaqmx = _n
        with nidaqmx.Task("pneumarm-valves-off") as off:
            off.do_channels.add_do_chan(
                self.config.valve_lines, line_grouping=LineGrouping.CHAN_FOR_ALL_LINES
            )
            off.write(0, auto_start=True)

    def _fail(self, message: str) -> Any:
        """Close everything (valves low) and raise HardwareFault."""
        try:
            self.deactivate()
        except HardwareFault as exc:
            message = f"{message}; AND {exc}"
        raise HardwareFault(message)
