"""make_hardware: the configuration switch between the twin and the rig."""

from __future__ import annotations

import importlib
import importlib.util

import pytest

from controller.hardware import HardwareUnavailable, make_hardware
from controller.hardware.interface import HardwareFault, HardwareInterface
from controller.hardware.sim import SimHardware


def test_sim_is_built_from_its_config() -> None:
    hw = make_hardware("sim", patient="none", seed=3)
    assert isinstance(hw, SimHardware) and isinstance(hw, HardwareInterface)
    assert hw.params.sampled and hw.patient.name == "none"
    assert hw.capabilities.kind == "sim"


def test_unknown_kind_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="unknown hardware kind 'ethercat'"):
        make_hardware("ethercat")


def test_bad_sim_config_names_the_problem() -> None:
    with pytest.raises(TypeError):
        make_hardware("sim", valves=3)
    with pytest.raises(ValueError, match="preset"):
        make_hardware("sim", patient="zombie")


def test_nidaq_without_its_driver_is_a_clear_hardware_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "nidaqmx" else real(name, *a)
    )
    with pytest.raises(HardwareUnavailable, match="pneumarm\\[hardware\\]") as ei:
        make_hardware("nidaq")
    assert isinstance(ei.value, HardwareFault)


def test_nidaq_module_missing_is_a_clear_hardware_error(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.import_module

    def fake(name: str, *a):  # type: ignore[no-untyped-def]
        if name == "controller.hardware.nidaq":
            raise ModuleNotFoundError("No module named 'controller.hardware.nidaq'", name=name)
        return real(name, *a)

    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object())
    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(HardwareUnavailable, match=r"controller\.hardware\.nidaq"):
        make_hardware("nidaq")
