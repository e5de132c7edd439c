"""The digital twin as a validation plant: :class:`SimHardware` at a start pose, plus its truth.

``seed`` None is the nominal twin (``TwinParams.nominal()``); an integer draws the plant with
``TwinParams.sample(seed)`` (per-unit sensor errors, valves, muscles, friction, supply ...).
The twin's patient has the body mass the clinic entered, but its own anthropometric table
(de Leva in the twin's file, Dempster/Winter in the controllers) and segment lengths.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.hardware.interface import HardwareInterface, ValveCommand
from controller.hardware.sim import SimHardware
from controller.model.params import RobotModel
from controller.plant.equilibrium import EquilibriumError
from controller.plant.params import TwinParams

__all__ = ["TwinPlant", "patient_name", "run_duties", "twin_factory"]

FloatArray = npt.NDArray[np.float64]


def patient_name(preset: str, body_mass: float) -> str:
    """The twin's preset name with the body mass appended unless it already has one."""
    if preset == "none" or re.search(r"-\d+(\.\d+)?kg$", preset):
        return preset
    return f"{preset}-{body_mass:g}kg"


@dataclass
class TwinPlant:
    hardware: HardwareInterface
    sim: SimHardware

    def true_angles(self) -> FloatArray:
        return self.sim.truth().q

    def close(self) -> None:
        self.sim.deactivate()


class _Factory:
    def __init__(
        self,
        model: RobotModel,
        seed: int | None,
        patient: str,
        body_mass: float,
        pressure_sensors: bool,
    ) -> None:
        self.params = TwinParams.nominal(model) if seed is None else TwinParams.sample(seed, model)
        self.seed = seed
        self.patient = patient_name(patient, body_mass)
        self.pressure_sensors = pressure_sensors

    def __call__(self, q0: FloatArray) -> TwinPlant:
        """A twin at rest at q0. It starts at the static-equilibrium pressures with 0.08 MPa
        of co-contraction; near the ends of the range, where one muscle is almost at zero
        contraction and very strong, that cannot be held with the supply, so less
        co-contraction is used (0.04, 0.02, then 0 MPa)."""
        last: Exception | None = None
        for base in (0.08e6, 0.04e6, 0.02e6, 0.0):
            sim = SimHardware(
                self.params,
                patient=self.patient,
                seed=self.seed,
                q0=[float(q0[0]), float(q0[1])],
                base_pressure=base,
                pressure_sensors=self.pressure_sensors,
            )
            try:
                sim.configure()
            except EquilibriumError as exc:
                last = exc
                continue
            sim.activate()
            return TwinPlant(sim, sim)
        assert last is not None
        raise last


def twin_factory(
    model: RobotModel,
    seed: int | None,
    patient: str = "passive",
    body_mass: float = 80.0,
    pressure_sensors: bool = False,
) -> _Factory:
    """A PlantFactory: q0 (2,) rad -> a fresh, active twin at rest at q0."""
    return _Factory(model, seed, patient, body_mass, pressure_sensors)


def run_duties(
    sim: SimHardware,
    duties: Callable[[float, FloatArray], None],
    hold: float,
    rate_hz: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Run ``sim`` open loop for ``hold`` s: at each tick t = k / rate_hz, ``duties(t, out)``
    fills the 8 valve duties (``out`` is zeroed first). Returns the time after each tick (N,) s
    and the twin's TRUE joint angles (N, 2) rad and gauge couple pressures (N, 4) Pa there."""
    dt = 1.0 / rate_hz
    n = round(hold * rate_hz)
    t = np.empty(n)
    q = np.empty((n, 2))
    pr = np.empty((n, 4))
    duty = np.zeros(8)
    for k in range(n):
        tk = k * dt
        duty[:] = 0.0
        duties(tk, duty)
        sim.write(tk, dt, ValveCommand(duty.copy()))
        tr = sim.truth()
        t[k] = tk + dt
        q[k] = tr.q
        pr[k] = tr.pressure
    return t, q, pr
