"""Hardware: the one interface (interface.py) and its implementations, chosen by configuration.

``make_hardware("sim", **config)`` builds the digital twin (controller.hardware.sim);
``make_hardware("nidaq", **config)`` the NI-DAQmx rig (controller.hardware.nidaq, imported only
then, so the vendor driver is never needed for the simulator).
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

from controller.hardware.interface import HardwareFault, HardwareInterface

__all__ = ["HARDWARE_KINDS", "HardwareUnavailable", "make_hardware"]

HARDWARE_KINDS = ("sim", "nidaq")


class HardwareUnavailable(HardwareFault):
    """The requested hardware kind cannot be built here (its driver is not installed)."""


def make_hardware(kind: str, **config: Any) -> HardwareInterface:
    """A new, unconfigured hardware of ``kind`` ("sim" or "nidaq") built from ``config``.

    "sim": keyword arguments of controller.hardware.sim.SimHardware (params, patient, seed,
    q0, ...). "nidaq": keyword arguments of controller.hardware.nidaq.NidaqHardware
    (``config=NidaqConfig``), or ``rig=<path of a rig file>`` (controller/hardware/rigs/).

    Raises:
        ValueError: unknown ``kind``.
        HardwareUnavailable: "nidaq" when controller.hardware.nidaq or its vendor driver
            (``pip install 'pneumarm[hardware]'``) is not installed.
    """
    if kind == "sim":
        from controller.hardware.sim import SimHardware

        return SimHardware(**config)
    if kind == "nidaq":
        if importlib.util.find_spec("nidaqmx") is None:
            raise HardwareUnavailable(
                "hardware kind 'nidaq' is not available: the NI-DAQmx Python driver (nidaqmx)"
                " is not installed (pip install 'pneumarm[hardware]')"
            )
        try:
            mod = importlib.import_module("controller.hardware.nidaq")
        except ModuleNotFoundError as exc:
            raise HardwareUnavailable(
                f"hardware kind 'nidaq' is not available: cannot import {exc.name!r}"
            ) from exc
        if "rig" in config:  # convenience: a rig file path instead of a NidaqConfig
            config = dict(config)
            config["config"] = mod.load_nidaq_config(config.pop("rig"))
        factory = getattr(mod, "make_hardware", None) or getattr(mod, "NidaqHardware", None)
        if factory is None:
            raise HardwareUnavailable(
                "controller.hardware.nidaq defines neither NidaqHardware nor make_hardware()"
            )
        hw = factory(**config)
        if not isinstance(hw, HardwareInterface):
            raise HardwareUnavailable(
                f"controller.hardware.nidaq built a {type(hw).__name__}, not a HardwareInterface"
            )
        return hw
    raise ValueError(f"unknown hardware kind {kind!r}: expected one of {', '.join(HARDWARE_KINDS)}")
