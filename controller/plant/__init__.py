"""The digital twin's plant: robot + patient arm dynamics, muscles, valves, sensors, faults.

Public surface: :class:`TwinParams` (plant parameters, nominal or sampled), patient presets,
fault records and :func:`equilibrium_pressures`. The twin is driven through
``controller.hardware.sim.SimHardware`` (``make_hardware("sim")``); physics and parameters
are described in docs/twin.md. Controllers must not import this package.
"""

from controller.plant.equilibrium import EquilibriumError, equilibrium_pressures
from controller.plant.faults import (
    DeviceLost,
    Fault,
    SensorDropout,
    SensorJump,
    SupplyLoss,
    ValveStuck,
)
from controller.plant.params import TwinParams
from controller.plant.patient import PATIENT_PRESETS, PatientParams, patient_preset

__all__ = [
    "PATIENT_PRESETS",
    "DeviceLost",
    "EquilibriumError",
    "Fault",
    "PatientParams",
    "SensorDropout",
    "SensorJump",
    "SupplyLoss",
    "TwinParams",
    "ValveStuck",
    "equilibrium_pressures",
    "patient_preset",
]
