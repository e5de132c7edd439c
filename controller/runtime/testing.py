"""Small stand-ins for tests and benchmarks, at the HardwareInterface / Controller boundaries.

- :class:`FakeArm`: a 2-joint second-order model driven by four couple pressures (first-order
  fill and exhaust through the valve duties), with a spring to a rest posture, damping and a
  gravity-like torque; potentiometer volts, optional 12-bit quantisation and noise; and fault
  injection (read / write exceptions, stuck valves, open-circuit volts, frozen sample time,
  angle offsets). NOT the digital twin (controller.hardware.sim): just enough physics for the
  runtime's logic to be exercised.
- :class:`ProportionalController`: a PD law per joint mapped to the couples with the paper's
  antagonist rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller
from controller.control.valves import paper_mapping
from controller.hardware.interface import (
    HardwareCapabilities,
    HardwareFault,
    HardwareInterface,
    SensorReading,
    ValveCommand,
)
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.runtime.config import RuntimeConfig, RuntimeEvent
from controller.runtime.job import Job
from controller.runtime.loop import Runtime
from controller.runtime.safety import SafetyConfig
from controller.runtime.stop import StopConfig
from controller.runtime.telemetry import TelemetryRecord

__all__ = [
    "Q_REST",
    "ConstantController",
    "FakeArm",
    "FakeArmParams",
    "ProportionalController",
    "Rig",
    "Samples",
    "build_rig",
    "min_jerk_samples",
    "volts_of",
]

FloatArray = npt.NDArray[np.float64]

#: The FakeArm's default rest posture (rad): shoulder -30 deg, elbow 30 deg.
Q_REST = (units.deg(-30.0), units.deg(30.0))

#: Potentiometer: 10 V over a 340 deg electrical arc, 5 V at q = 0.
_V_PER_RAD = 10.0 / units.deg(340.0)


def volts_of(q: FloatArray) -> FloatArray:
    """Potentiometer voltage (V) of joint angles q (rad) in the fake's sensor model."""
    return 5.0 + _V_PER_RAD * np.asarray(q, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class FakeArmParams:
    """inertia kg m^2, spring N m/rad to q_rest, damping N m s/rad, torque gain N m/Pa of the
    pressure difference, gravity N m (times cos of the absolute link angle), supply Pa,
    fill / exhaust time constants s at full duty, integration step s."""

    inertia: tuple[float, float] = (0.25, 0.05)
    spring: tuple[float, float] = (40.0, 10.0)
    damping: tuple[float, float] = (6.0, 1.4)
    torque_gain: tuple[float, float] = (8e-5, 2.5e-5)
    gravity: tuple[float, float] = (0.0, 0.0)
    q_rest: tuple[float, float] = (units.deg(-30.0), units.deg(30.0))
    supply: float = units.mpa(0.24)
    fill_tau: float = 0.25
    exhaust_tau: float = 0.4
    substep: float = 0.0005


@dataclass
class FakeArm(HardwareInterface):
    """See the module docstring. State: q (2,), qd (2,), p (4,) gauge Pa."""

    params: FakeArmParams = field(default_factory=FakeArmParams)
    q0: tuple[float, float] = (units.deg(-30.0), units.deg(30.0))
    pressure_sensors: bool = True
    supply_sensor: bool = True
    quantise: bool = False
    noise_rad: float = 0.0
    seed: int = 0
    record: bool = True
    # fault injection (tests set these between ticks)
    fail_read: bool = False
    fail_write: bool = False
    stuck_closed: set[int] = field(default_factory=set)  # valve indices that never open
    volts_override: tuple[float, float] | None = None
    freeze_time: bool = False
    q_offset: tuple[float, float] = (0.0, 0.0)
    supply_pressure: float | None = None  # overrides params.supply when set

    def __post_init__(self) -> None:
        self.q = np.array(self.q0, dtype=np.float64)
        self.qd = np.zeros(2)
        self.p = np.zeros(4)
        self.configured = False
        self.active = False
        self.writes: list[tuple[float, FloatArray]] = []
        self.reads = 0
        self._rng = np.random.default_rng(self.seed)
        self._last_t = 0.0

    @property
    def capabilities(self) -> HardwareCapabilities:
        return HardwareCapabilities("fake", self.pressure_sensors, self.supply_sensor, 50.0, 1e4)

    def configure(self) -> None:
        self.configured = True

    def activate(self) -> None:
        if not self.configured:
            raise HardwareFault("activate() before configure()")
        self.active = True

    def deactivate(self) -> None:
        self.active = False

    def read(self, t: float, dt: float) -> SensorReading:
        if self.fail_read:
            raise HardwareFault("injected read failure")
        if not self.active:
            raise HardwareFault("read() while not active")
        self.reads += 1
        if not self.freeze_time:
            self._last_t = t
        qm = self.q + np.asarray(self.q_offset)
        if self.noise_rad > 0:
            qm = qm + self._rng.normal(0.0, self.noise_rad, 2)
        v = volts_of(qm)
        if self.quantise:
            lsb = 20.0 / 4096.0
            v = np.round(v / lsb) * lsb
        if self.volts_override is not None:
            v = np.array(self.volts_override, dtype=np.float64)
        qm = (v - 5.0) / _V_PER_RAD
        return SensorReading(
            t=self._last_t,
            q=qm,
            volts=v,
            pressure=self.p.copy() if self.pressure_sensors else None,
            supply_pressure=self._supply() if self.supply_sensor else None,
        )

    def _supply(self) -> float:
        return self.params.supply if self.supply_pressure is None else self.supply_pressure

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        if self.fail_write:
            raise HardwareFault("injected write failure")
        if not self.active:
            raise HardwareFault("write() while not active")
        duty = np.clip(np.asarray(command.duty, dtype=np.float64), 0.0, 1.0)
        for k in self.stuck_closed:
            duty[k] = 0.0
        if self.record:
            self.writes.append((t, duty.copy()))
        self._integrate(duty, dt)

    def _integrate(self, duty: FloatArray, dt: float) -> None:
        P = self.params
        n = max(1, math.ceil(dt / P.substep - 1e-9))
        h = dt / n
        sup = duty[0::2]
        exh = duty[1::2]
        ps = self._supply()
        inertia = np.asarray(P.inertia)
        spring = np.asarray(P.spring)
        damping = np.asarray(P.damping)
        gain = np.asarray(P.torque_gain)
        grav = np.asarray(P.gravity)
        rest = np.asarray(P.q_rest)
        for _ in range(n):
            dp = sup * (ps - self.p) / P.fill_tau - exh * self.p / P.exhaust_tau
            self.p = np.maximum(self.p + h * dp, 0.0)
            dpj = self.p[0::2] - self.p[1::2]
            absang = np.array([self.q[0], self.q[0] + self.q[1]])
            tau = gain * dpj - spring * (self.q - rest) - damping * self.qd - grav * np.cos(absang)
            self.qd = self.qd + h * tau / inertia
            self.q = self.q + h * self.qd


class ProportionalController(Controller):
    """u_joint = clip(kp (q_ref - q) + kd (qd_ref - qd)), then the paper's antagonist mapping.
    Gains per rad and per rad/s."""

    name = "proportional"

    def __init__(self, kp: float = 2.0, kd: float = 0.1) -> None:
        self.kp = kp
        self.kd = kd
        self._u = np.zeros(2)

    def reset(self, q: FloatArray) -> None:
        self._u[:] = 0.0

    def update(self, inp: ControlInput) -> FloatArray:
        u = self._u
        for j in (0, 1):
            v = self.kp * (inp.q_ref[j] - inp.q[j]) + self.kd * (inp.qd_ref[j] - inp.qd[j])
            u[j] = min(1.0, max(-1.0, v))
        return paper_mapping(u)


@dataclass(frozen=True, slots=True)
class Samples:
    """Joint samples: t (N,) s, q / qd / qdd (N, 2) rad, rad/s, rad/s^2."""

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


def min_jerk_samples(
    q0: tuple[float, float],
    q1: tuple[float, float],
    duration: float,
    rate_hz: float = 100.0,
    hold: float = 0.0,
) -> Samples:
    """Minimum-jerk joint move q0 -> q1 (rad) in ``duration`` s, then ``hold`` s at q1."""
    n = round((duration + hold) * rate_hz) + 1
    t = np.linspace(0.0, duration + hold, n)
    x = np.clip(t / duration, 0.0, 1.0)
    p = 10 * x**3 - 15 * x**4 + 6 * x**5
    v = (30 * x**2 - 60 * x**3 + 30 * x**4) / duration
    a = (60 * x - 180 * x**2 + 120 * x**3) / duration**2 * (x < 1.0)
    d = np.asarray(q1, dtype=np.float64) - np.asarray(q0, dtype=np.float64)
    q = np.asarray(q0, dtype=np.float64) + p[:, None] * d
    return Samples(t, q, v[:, None] * d, a[:, None] * d)


H = TypeVar("H", bound=HardwareInterface)


@dataclass
class Rig(Generic[H]):
    """A runtime on some hardware with recording of events and (optionally) telemetry."""

    rt: Runtime
    arm: H
    model: RobotModel
    events: list[RuntimeEvent] = field(default_factory=list)
    records: list[TelemetryRecord] = field(default_factory=list)
    n_jobs: int = 0
    q_rest: tuple[float, float] = Q_REST
    const_u: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 0.6)

    def job(self, **kw: Any) -> Job:
        """A min-jerk job from q_rest to ``q1`` (default +8 deg on both joints) in ``T`` s;
        other keywords go to :class:`Job`."""
        self.n_jobs += 1
        d8 = units.deg(8.0)
        q1 = kw.pop("q1", (self.q_rest[0] + d8, self.q_rest[1] + d8))
        ref = kw.pop("reference", None) or min_jerk_samples(
            self.q_rest, q1, kw.pop("T", 3.0), hold=kw.pop("hold", 0.0)
        )
        kw.setdefault("envelope", PatientEnvelope.machine(self.model))
        job_id = kw.pop("job_id", f"job-{self.n_jobs}")
        return Job(job_id, ref, kw.pop("controller", "proportional"), **kw)

    def tick(self, n: int = 1) -> None:
        """n ticks, one period apart."""
        for _ in range(n):
            self.rt.tick(self.rt.t + self.rt.dt)

    def start(self, **kw: Any) -> None:
        """Tick once, submit a job (keywords as :meth:`job`), arm and start it."""
        self.tick()
        ack = self.rt.submit(self.job(**kw))
        if not ack.accepted:
            raise RuntimeError(ack.message)
        for c in ("arm", "start"):
            ack = self.rt.command(c)
            if not ack.accepted:
                raise RuntimeError(ack.message)

    def alarms(self) -> list[str]:
        """Rules of every alarm event so far."""
        return [e.rule for e in self.events if e.kind == "alarm"]


class ConstantController(Controller):
    """Writes ``rig.const_u`` (4,) every tick whatever the reference: lets a test tell the
    controller's command from the stop command."""

    name = "constant"

    def __init__(self, rig: Rig[Any]) -> None:
        self.rig = rig

    def reset(self, q: FloatArray) -> None:
        pass

    def update(self, inp: ControlInput) -> FloatArray:
        return np.array(self.rig.const_u, dtype=np.float64)


def build_rig(
    hardware: H | None = None,
    safety: SafetyConfig | None = None,
    stop: StopConfig | None = None,
    keep_records: bool = False,
    model: RobotModel | None = None,
    **config: Any,
) -> Rig[Any]:
    """A Runtime on ``hardware`` (default a FakeArm at Q_REST), activated, with the
    controllers "proportional" and "constant"; the watchdog is off unless ``safety`` says
    otherwise. Extra keywords go to RuntimeConfig."""
    m = model or default_robot()
    hw: HardwareInterface = hardware if hardware is not None else FakeArm(q0=Q_REST)
    rig: Rig[Any] = Rig(None, hw, m)  # type: ignore[arg-type]  # rt is set just below
    cfg = RuntimeConfig(
        safety=safety or SafetyConfig(heartbeat_timeout=None), stop=stop or StopConfig(), **config
    )

    def factory(name: str, _m: RobotModel, _p: PatientProfile | None) -> Controller:
        if name == "constant":
            return ConstantController(rig)
        if name == "proportional":
            return ProportionalController()
        raise KeyError(f"unknown controller {name!r}")

    def keep(r: TelemetryRecord) -> None:
        rig.records.append(r.snapshot())

    rig.rt = Runtime(
        hw,
        m,
        factory,
        config=cfg,
        controller_names={"proportional", "constant"},
        sink=keep if keep_records else None,
        on_event=rig.events.append,
    )
    ack = rig.rt.activate()
    if not ack.accepted:
        raise RuntimeError(ack.message)
    return rig
