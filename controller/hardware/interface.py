"""THE boundary between the controller and a robot: the digital twin and the NI-DAQmx rig are
peer implementations of :class:`HardwareInterface`, chosen by configuration (``make_hardware``).
Nothing above this interface knows which one it talks to.

Lifecycle (after ros2_control's hardware_interface): ``configure()`` -> ``activate()`` ->
``read``/``write`` every tick -> ``deactivate()``. Faults raise :class:`HardwareFault`, which moves
the runtime's state machine to Fault. ``deactivate()`` and any exception leave every valve closed.

Valve and couple order (fixed everywhere, see docs/conventions.md):
    couples  0 shoulder-flexion, 1 shoulder-extension, 2 elbow-flexion, 3 elbow-extension
    valves   2*c = supply of couple c, 2*c + 1 = exhaust of couple c   (8 valves)
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

__all__ = [
    "COUPLES",
    "N_COUPLES",
    "N_JOINTS",
    "N_VALVES",
    "HardwareCapabilities",
    "HardwareFault",
    "HardwareInterface",
    "HardwareWrapper",
    "SensorReading",
    "ValveCommand",
]

FloatArray = npt.NDArray[np.float64]

N_JOINTS = 2
N_COUPLES = 4
N_VALVES = 8
COUPLES = ("shoulder_flexion", "shoulder_extension", "elbow_flexion", "elbow_extension")


class HardwareFault(RuntimeError):
    """The hardware cannot be read or driven (driver error, lost device, dead sensor)."""


@dataclass(frozen=True, slots=True)
class HardwareCapabilities:
    """What an implementation offers, reported to the server in the controller's hello."""

    kind: str  # "sim" or "nidaq"
    has_pressure_sensors: bool
    has_supply_sensor: bool
    pwm_frequency_hz: float
    max_rate_hz: float
    #: the unit's 8 valve sonic conductances measured at commissioning, m^3/(s Pa) (supply,
    #: exhaust per couple; controller.validation.valve_id), or None: the controllers' guess
    valve_conductance: tuple[float, ...] | None = None


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One sample as the controller sees it (never the twin's hidden truth).

    t: sample time, s. q: measured joint angles (2,), rad, in the robot's convention.
    volts: raw potentiometer voltages (2,), V, for open-circuit / range plausibility checks.
    pressure: gauge pressure per couple (4,), Pa, or None without pressure sensors.
    supply_pressure: gauge supply pressure, Pa, or None.
    """

    t: float
    q: FloatArray
    volts: FloatArray
    pressure: FloatArray | None = None
    supply_pressure: float | None = None


@dataclass(frozen=True, slots=True)
class ValveCommand:
    """PWM duty per valve (8,), each in [0, 1]; a duty of 0 is a closed valve."""

    duty: FloatArray = field(default_factory=lambda: np.zeros(N_VALVES))

    @classmethod
    def closed(cls) -> ValveCommand:
        return cls(np.zeros(N_VALVES))


class HardwareInterface(abc.ABC):
    """A robot the controller can read and drive."""

    @property
    @abc.abstractmethod
    def capabilities(self) -> HardwareCapabilities: ...

    @abc.abstractmethod
    def configure(self) -> None:
        """Open devices / build the model. Valves closed."""

    @abc.abstractmethod
    def activate(self) -> None:
        """Start sampling and PWM output (valves still closed until the first write)."""

    @abc.abstractmethod
    def deactivate(self) -> None:
        """Close every valve and stop output. Must be safe to call at any time, twice."""

    @abc.abstractmethod
    def read(self, t: float, dt: float) -> SensorReading:
        """Sample the sensors at time t (s); dt is the loop period."""

    @abc.abstractmethod
    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        """Apply the valve duties for the next period [t, t + dt). The simulator advances its
        physics over this period; the real rig updates its PWM outputs."""


class HardwareWrapper(HardwareInterface):
    """Hardware that delegates every call to ``inner``: subclasses override what they change
    (a calibration of the readings, a tap on the truth, timestamps on the writes)."""

    def __init__(self, inner: HardwareInterface) -> None:
        self.inner = inner

    @property
    def capabilities(self) -> HardwareCapabilities:
        return self.inner.capabilities

    def configure(self) -> None:
        self.inner.configure()

    def activate(self) -> None:
        self.inner.activate()

    def deactivate(self) -> None:
        self.inner.deactivate()

    def read(self, t: float, dt: float) -> SensorReading:
        return self.inner.read(t, dt)

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        self.inner.write(t, dt, command)
