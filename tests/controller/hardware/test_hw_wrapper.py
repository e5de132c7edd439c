"""HardwareWrapper: the base of the wrappers (the validation's pot calibration, the product
runs' truth tap, the e-stop benchmark's timestamps) passes every call through unchanged."""

from __future__ import annotations

import numpy as np

from controller.hardware.interface import (
    HardwareCapabilities,
    HardwareInterface,
    HardwareWrapper,
    SensorReading,
    ValveCommand,
)
from controller.hardware.sim import SimHardware


class Spy(HardwareInterface):
    def __init__(self) -> None:
        self.calls: list[tuple[object, ...]] = []
        self.caps = SimHardware().capabilities

    @property
    def capabilities(self) -> HardwareCapabilities:
        return self.caps

    def configure(self) -> None:
        self.calls.append(("configure",))

    def activate(self) -> None:
        self.calls.append(("activate",))

    def deactivate(self) -> None:
        self.calls.append(("deactivate",))

    def read(self, t: float, dt: float) -> SensorReading:
        self.calls.append(("read", t, dt))
        return SensorReading(t=t, q=np.array([0.1, 0.2]), volts=np.array([1.0, 2.0]))

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        self.calls.append(("write", t, dt, command))


def test_every_call_reaches_the_inner_hardware_unchanged() -> None:
    spy = Spy()
    w = HardwareWrapper(spy)
    assert w.capabilities is spy.caps
    w.configure()
    w.activate()
    r = w.read(1.5, 0.002)
    cmd = ValveCommand(np.full(8, 0.25))
    w.write(1.5, 0.002, cmd)
    w.deactivate()
    assert [c[0] for c in spy.calls] == ["configure", "activate", "read", "write", "deactivate"]
    assert spy.calls[2][1:] == (1.5, 0.002)
    assert spy.calls[3][3] is cmd
    np.testing.assert_array_equal(r.q, [0.1, 0.2])
