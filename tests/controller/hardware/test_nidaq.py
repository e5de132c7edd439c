"""NI-DAQmx rig against a fake of the nidaqmx Task surface: the real package is imported (its
constants and types), only the driver calls are replaced. The safety property under test: every
valve line is driven low on configure, on deactivate and after any driver error."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

import nidaqmx
import numpy as np
import pytest

from controller.hardware.interface import HardwareFault, ValveCommand
from controller.hardware.nidaq import NidaqHardware, load_nidaq_config, pwm_samples
from controller.model.params import ConfigError

RIG = Path(__file__).resolve().parents[3] / "controller/hardware/rigs/example-usb6343.toml"


class _Chans:
    def __init__(self, task: FakeTask) -> None:
        self.task = task

    def add_ai_voltage_chan(self, chan: str, **kw: Any) -> None:
        self.task.channels.append(("ai", chan, kw))

    def add_do_chan(self, lines: str, **kw: Any) -> None:
        self.task.channels.append(("do", lines, kw))


class _Timing:
    def __init__(self, task: FakeTask) -> None:
        self.task = task

    def cfg_samp_clk_timing(self, rate: float, **kw: Any) -> None:
        self.task.clock = (rate, kw)


class _Stream:
    regen_mode: Any = None


class FakeTask:
    log: ClassVar[list[FakeTask]] = []
    volts: ClassVar[list[float]] = [5.0, 5.64]
    fail_read = False
    fail_write = False

    def __init__(self, name: str = "") -> None:
        self.name = name
        self.channels: list[tuple[str, str, dict[str, Any]]] = []
        self.writes: list[Any] = []
        self.clock: Any = None
        self.started = self.stopped = self.closed = False
        self.ai_channels = self.do_channels = _Chans(self)
        self.timing = _Timing(self)
        self.out_stream = _Stream()
        type(self).log.append(self)

    def __enter__(self) -> FakeTask:
        return self

    def __exit__(self, *a: object) -> None:
        self.close()

    def read(self) -> list[float]:
        if type(self).fail_read:
            raise nidaqmx.DaqError("device removed", -50405)
        return list(type(self).volts)

    def write(self, data: Any, auto_start: bool = False) -> None:
        if type(self).fail_write and self.name == "pneumarm-valves":
            raise nidaqmx.DaqError("buffer underflow", -200290)
        self.writes.append(data)

    def start(self) -> None:
        self.started = True

    def stop(self) -> None:
        self.stopped = True

    def close(self) -> None:
        self.closed = True


@pytest.fixture()
def fake(monkeypatch: pytest.MonkeyPatch) -> type[FakeTask]:
    class T(FakeTask):
        pass

    T.log = []
    T.fail_read = T.fail_write = False
    monkeypatch.setattr(nidaqmx, "Task", T)
    return T


def _off_writes(log: list[FakeTask]) -> list[FakeTask]:
    return [t for t in log if t.name == "pneumarm-valves-off"]


def test_config_loads_and_converts_calibration_to_radians() -> None:
    cfg = load_nidaq_config(RIG)
    assert cfg.ai_channels == ("Dev1/ai0", "Dev1/ai1")
    assert math.isclose(cfg.cal_angle[0][0], math.radians(-110))
    assert cfg.pwm_frequency == 50.0


def test_bad_config_names_the_field(tmp_path: Path) -> None:
    text = RIG.read_text().replace('valve_lines = "Dev1/port0/line0:7"', "")
    bad = tmp_path / "rig.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_nidaq_config(bad)
    assert exc.value.field == "daq.valve_lines"
    bad.write_text(RIG.read_text().replace("volts = [2.35, 4.00", "volts = [4.35, 4.00"))
    with pytest.raises(ConfigError, match="strictly increasing"):
        load_nidaq_config(bad)


def test_lifecycle_closes_valves_first_and_last(fake: type[FakeTask]) -> None:
    hw = NidaqHardware(load_nidaq_config(RIG))
    hw.configure()
    assert fake.log[0].name == "pneumarm-valves-off" and fake.log[0].writes == [0]
    hw.activate()
    stream = next(t for t in fake.log if t.name == "pneumarm-valves")
    assert stream.started and all(w == 0 for w in stream.writes[0])  # primed closed
    assert stream.clock[0] == 10000.0
    hw.deactivate()
    assert stream.stopped and stream.closed
    assert _off_writes(fake.log)[-1].writes == [0]
    assert len(_off_writes(fake.log)) == 2
    hw.deactivate()  # idempotent


def test_read_maps_volts_through_the_calibration(fake: type[FakeTask]) -> None:
    hw = NidaqHardware(load_nidaq_config(RIG))
    hw.configure()
    hw.activate()
    r = hw.read(0.0, 0.002)
    assert r.q[0] == pytest.approx(math.radians(-10.0))
    assert r.q[1] == pytest.approx(math.radians(120.0))
    assert r.volts.tolist() == [5.0, 5.64]


def test_write_streams_the_pwm_pattern(fake: type[FakeTask]) -> None:
    hw = NidaqHardware(load_nidaq_config(RIG))
    hw.configure()
    hw.activate()
    duty = np.zeros(8)
    duty[0], duty[5] = 0.5, 0.25
    for k in range(10):  # 10 ticks of 2 ms = one 20 ms PWM period at 10 kHz
        hw.write(k * 0.002, 0.002, ValveCommand(duty))
    stream = next(t for t in fake.log if t.name == "pneumarm-valves")
    words = [w for chunk in stream.writes[1:] for w in chunk]
    assert len(words) == 200
    bit0 = [(w >> 0) & 1 for w in words]
    bit5 = [(w >> 5) & 1 for w in words]
    assert sum(bit0) == 100 and bit0[:100] == [1] * 100
    assert sum(bit5) == 50 and bit5[:50] == [1] * 50
    assert all((w >> 1) & 1 == 0 for w in words)


def test_pwm_phase_is_continuous_across_ticks() -> None:
    duty = np.full(8, 0.3)
    whole = pwm_samples(duty, 0.0, 400, 10000.0, 50.0)
    parts = pwm_samples(duty, 0.0, 150, 10000.0, 50.0) + pwm_samples(
        duty, 0.015, 250, 10000.0, 50.0
    )
    assert whole == parts


@pytest.mark.parametrize("where", ["read", "write"])
def test_driver_error_closes_valves_and_raises_hardware_fault(
    fake: type[FakeTask], where: str
) -> None:
    hw = NidaqHardware(load_nidaq_config(RIG))
    hw.configure()
    hw.activate()
    n_off = len(_off_writes(fake.log))
    if where == "read":
        fake.fail_read = True
        with pytest.raises(HardwareFault, match="potentiometer read failed"):
            hw.read(0.0, 0.002)
    else:
        fake.fail_write = True
        with pytest.raises(HardwareFault, match="valve write failed"):
            hw.write(0.0, 0.002, ValveCommand(np.full(8, 0.5)))
    assert len(_off_writes(fake.log)) == n_off + 1
    assert _off_writes(fake.log)[-1].writes == [0]
    with pytest.raises(HardwareFault):
        hw.write(0.0, 0.002, ValveCommand.closed())


def test_non_finite_command_is_refused_and_closes_valves(fake: type[FakeTask]) -> None:
    hw = NidaqHardware(load_nidaq_config(RIG))
    hw.configure()
    hw.activate()
    bad = np.zeros(8)
    bad[2] = np.nan
    with pytest.raises(HardwareFault, match="invalid valve command"):
        hw.write(0.0, 0.002, ValveCommand(bad))
    assert _off_writes(fake.log)[-1].writes == [0]


VALVES = "\n[valves]\nconductance_dm3_s_bar = [0.56, 0.27, 0.59, 0.30, 0.21, 0.58, 0.57, 0.56]\n"


def test_measured_valves_in_the_rig_file_reach_the_capabilities(tmp_path: Path) -> None:
    assert load_nidaq_config(RIG).valve_conductance is None  # optional: the example has none
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.read_text() + VALVES)
    cfg = load_nidaq_config(rig)
    assert cfg.valve_conductance is not None
    assert cfg.valve_conductance[1] == pytest.approx(0.27e-8)  # dm3/(s bar) -> m3/(s Pa)
    assert NidaqHardware(cfg).capabilities.valve_conductance == cfg.valve_conductance


@pytest.mark.parametrize(
    ("values", "message"),
    [("[0.5, 0.5]", "at least 8"), ("[0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0]", "[0.01, 100]")],
)
def test_bad_measured_valves_name_the_field(tmp_path: Path, values: str, message: str) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.read_text() + f"\n[valves]\nconductance_dm3_s_bar = {values}\n")
    with pytest.raises(ConfigError, match=message) as exc:
        load_nidaq_config(rig)
    assert exc.value.field.startswith("valves")


PRESSURE = (
    '\n[pressure]\nai = ["Dev1/ai2", "Dev1/ai3", "Dev1/ai4", "Dev1/ai5"]\n'
    "zero_v = [0.5, 0.5, 0.5, 0.5]\nkpa_per_v = [62.5, 62.5, 62.5, 62.5]\n"
)


def test_pressure_transducers_are_read_on_the_pots_task(
    fake: type[FakeTask], tmp_path: Path
) -> None:
    """The [pressure] transducers: read for the commissioning measurement (read_pressure), and
    reported to the controllers only when the rig file says use_in_control."""
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.read_text() + PRESSURE)
    cfg = load_nidaq_config(rig)
    assert not NidaqHardware(cfg).capabilities.has_pressure_sensors  # commissioning only
    on = tmp_path / "on.toml"
    on.write_text(RIG.read_text() + PRESSURE + "use_in_control = true\n")
    assert NidaqHardware(load_nidaq_config(on)).capabilities.has_pressure_sensors
    with pytest.raises(ValueError, match="no \\[pressure\\] transducers"):
        NidaqHardware(load_nidaq_config(RIG), read_pressure=True)
    hw = NidaqHardware(cfg, read_pressure=True)
    assert hw.capabilities.has_pressure_sensors
    fake.volts = [5.0, 5.64, 0.5, 1.5, 2.5, 4.5]
    hw.configure()
    hw.activate()
    r = hw.read(0.0, 0.002)
    ai = next(t for t in fake.log if t.name == "pneumarm-pots")
    assert [c[1] for c in ai.channels] == [
        "Dev1/ai0",
        "Dev1/ai1",
        *[f"Dev1/ai{k}" for k in (2, 3, 4, 5)],
    ]
    assert r.volts.tolist() == [5.0, 5.64]
    assert r.q[0] == pytest.approx(math.radians(-10.0))
    assert r.pressure is not None
    np.testing.assert_allclose(r.pressure, [0.0, 62.5e3, 125e3, 250e3])


def test_bad_transducer_table_names_the_field(tmp_path: Path) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.read_text() + PRESSURE.replace('"Dev1/ai5"', '"Dev1/ai2"'))
    with pytest.raises(ConfigError, match="four different channels") as exc:
        load_nidaq_config(rig)
    assert exc.value.field.startswith("pressure")
    rig.write_text(RIG.read_text() + PRESSURE.replace("kpa_per_v = [62.5,", "kpa_per_v = [0.0,"))
    with pytest.raises(ConfigError, match=r"kpa_per_v\[0\] = 0.0"):
        load_nidaq_config(rig)


def _rig_with_gauges(tmp_path: Path) -> str:
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.read_text() + PRESSURE)
    return str(rig)


def test_valve_measurement_on_a_rig_drives_each_valve_in_turn(
    fake: type[FakeTask], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``valve_id --rig``: the bench procedure through the NI-DAQmx driver (faked): per
    couple its supply valve, then its exhaust valve, fully open, paced tick by tick in
    wall-clock time (the deadlines recorded, not slept), every valve low at the end; a rig
    without transducers is refused."""
    from controller.model import default_robot
    from controller.runtime.clock import WallClock
    from controller.validation import valve_id

    with pytest.raises(ValueError, match=r"needs the \[pressure\] transducers"):
        valve_id.rig_bench(str(RIG))
    deadlines: list[float] = []
    monkeypatch.setattr(WallClock, "sleep_until", lambda self, t: deadlines.append(t))
    # the fits themselves are tested on the twin: here a gauge that does not move would be
    # refused (next test), so the fit is replaced to follow the driving of all four couples
    monkeypatch.setattr(valve_id, "fit_conductance", lambda *a: (5e-9, 0.0))
    fake.volts = [5.0, 5.64, 2.0, 2.0, 2.0, 2.0]  # 93.75 kPa everywhere, the arm still
    ident = valve_id.identify_valves(
        valve_id.rig_bench(_rig_with_gauges(tmp_path)), default_robot(), rate_hz=100.0
    )
    assert ident.conductance == (5e-9,) * 8
    per_couple = round((0.5 + 0.3 + 0.3 + 0.6) * 100)
    assert len(deadlines) == 4 * per_couple
    steps = np.diff(deadlines[:per_couple])
    np.testing.assert_allclose(steps, 0.01, rtol=0, atol=1e-9)  # one tick apart
    streams = [t for t in fake.log if t.name == "pneumarm-valves"]
    assert len(streams) == 4  # one configure/activate per couple
    for c, task in enumerate(streams):
        words = [w for chunk in task.writes for w in (chunk if isinstance(chunk, list) else [])]
        opened = {w for w in words if w}
        assert opened == {1 << (2 * c), 1 << (2 * c + 1)}  # this couple's supply and exhaust
        first_supply = next(i for i, w in enumerate(words) if w == 1 << (2 * c))
        first_exhaust = next(i for i, w in enumerate(words) if w == 1 << (2 * c + 1))
        assert first_supply < first_exhaust
        assert task.closed
    assert _off_writes(fake.log)  # the lines driven low on the way out


def test_a_gauge_that_does_not_move_is_refused(
    fake: type[FakeTask], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from controller.model import default_robot
    from controller.runtime.clock import WallClock
    from controller.validation.valve_id import identify_valves, rig_bench

    monkeypatch.setattr(WallClock, "sleep_until", lambda self, t: None)
    fake.volts = [5.0, 5.64, 2.0, 2.0, 2.0, 2.0]  # constant: stuck gauges or no supply
    with pytest.raises(ValueError, match=r"couple 0 supply valve: the pressure moved 0\.0 kPa"):
        identify_valves(rig_bench(_rig_with_gauges(tmp_path)), default_robot(), rate_hz=100.0)


@pytest.mark.parametrize(
    ("volts", "reason"),
    [
        ([5.0, 5.64, 2.0, 2.0, 5.0, 2.0], "couple 2 pressure 281 kPa above the limit"),
        ([5.0, 5.64, 2.0, 0.0, 2.0, 2.0], r"couple 1 pressure -31 kPa \(transducer unplugged"),
        ([0.0, 5.64, 2.0, 2.0, 2.0, 2.0], "shoulder potentiometer at 0.00 V"),
        ([5.0, 10.0, 2.0, 2.0, 2.0, 2.0], "elbow potentiometer at 10.00 V"),
    ],
)
def test_valve_measurement_stops_with_valves_closed_beyond_the_limits(
    fake: type[FakeTask],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    volts: list[float],
    reason: str,
) -> None:
    from controller.model import default_robot
    from controller.runtime.clock import WallClock
    from controller.validation.valve_id import identify_valves, rig_bench

    monkeypatch.setattr(WallClock, "sleep_until", lambda self, t: None)
    fake.volts = volts
    with pytest.raises(RuntimeError, match="stopped, valves closed: " + reason):
        identify_valves(rig_bench(_rig_with_gauges(tmp_path)), default_robot(), rate_hz=100.0)
    stream = next(t for t in fake.log if t.name == "pneumarm-valves")
    assert stream.writes[-1] and not any(stream.writes[-1])  # the last words: all closed
    assert stream.closed
