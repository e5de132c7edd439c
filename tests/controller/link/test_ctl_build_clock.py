"""The controller process's clock: a simulated robot sleeps to each tick, the rig spins."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from controller.link.build import ControllerOptions, build_agent
from controller.link.config import LinkConfig
from controller.runtime.clock import WallClock


def test_a_simulated_robot_does_not_busy_wait(tmp_path: Path) -> None:
    link = LinkConfig(server="ws://127.0.0.1:1", robot_id="R", token="t")
    agent = build_agent(ControllerOptions(link=link, spool=tmp_path / "s.db"))
    try:
        clock = agent.rt.clock
        assert isinstance(clock, WallClock)
        assert clock.spin == 0.0
    finally:
        agent.spool.close()


def test_the_wall_clock_keeps_its_hardware_spin_by_default() -> None:
    assert WallClock().spin == WallClock.HARDWARE_SPIN_S > 0.0


def test_the_rate_kernel_is_loaded_before_the_loop_runs(tmp_path: Path) -> None:
    import sys

    sys.modules.pop("controller.control.rate_kernel", None)
    link = LinkConfig(server="ws://127.0.0.1:1", robot_id="R", token="t")
    agent = build_agent(ControllerOptions(link=link, spool=tmp_path / "k.db"))
    try:
        assert "controller.control.rate_kernel" in sys.modules
        assert not agent.control.alive  # built, not started: nothing compiles beside the loop
    finally:
        agent.spool.close()


def test_the_units_measured_valves_reach_the_controllers_it_builds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The rig file's [valves] (the commissioning measurement) reach every controller the
    process builds; a unit without them keeps the controllers' guess."""
    from controller.hardware.interface import HardwareCapabilities
    from controller.hardware.sim import SimHardware
    from controller.model.params import default_robot

    unit = tuple(1e-9 * (k + 2) for k in range(8))
    caps = SimHardware.capabilities.fget  # type: ignore[attr-defined]

    def measured(self: SimHardware) -> HardwareCapabilities:
        return replace(caps(self), valve_conductance=unit)

    monkeypatch.setattr(SimHardware, "capabilities", property(measured))
    link = LinkConfig(server="ws://127.0.0.1:1", robot_id="R", token="t")
    agent = build_agent(ControllerOptions(link=link, spool=tmp_path / "v.db"))
    try:
        model = default_robot()
        c = agent.rt._factory("fuzzy-pd", model, None)
        assert c.rate._pn.guess.valves == unit
    finally:
        agent.spool.close()
