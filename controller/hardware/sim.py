"""The digital twin behind :class:`HardwareInterface`: ``make_hardware("sim", ...)``.

Simulated time advances only through the interface: ``write(t, dt, cmd)`` integrates the plant
over [t, t + dt) with the commanded valve duties; ``read(t, dt)`` first brings the plant up to
t (with the last duties, or closed valves after ``deactivate``) and then samples the sensors.
One numba call per control period does all the substeps (controller.plant.kernel).

The controller sees only :class:`SensorReading` (measured angles, volts, optional measured
pressures). The true state is exposed by :meth:`SimHardware.truth`, for scoring and the
telemetry "true" channels only: nothing above the hardware interface may branch on it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.hardware.interface import (
    N_VALVES,
    HardwareCapabilities,
    HardwareFault,
    HardwareInterface,
    SensorReading,
    ValveCommand,
)
from controller.model import units
from controller.model.params import RobotModel
from controller.plant import layout as lay
from controller.plant.equilibrium import equilibrium_pressures
from controller.plant.faults import DeviceLost, Fault, fault_array
from controller.plant.kernel import advance
from controller.plant.pack import Packed, initial_state, pack
from controller.plant.params import TwinParams
from controller.plant.patient import PatientParams, patient_preset
from controller.plant.sensors import N_NOISE_PER_READ, sense

__all__ = ["DEFAULT_Q0", "InvalidValveCommand", "SimHardware", "TwinTruth"]

FloatArray = npt.NDArray[np.float64]
Intent = Callable[[float], Sequence[float] | FloatArray]

DEFAULT_Q0 = (units.deg(-60.0), units.deg(60.0))
_NOISE_BLOCK = 4096 * N_NOISE_PER_READ
_TIME_TOL = 1e-9


class InvalidValveCommand(HardwareFault, ValueError):
    """A duty outside [0, 1] or not finite: the driver refuses it (valves are closed)."""


@dataclass(frozen=True, slots=True)
class TwinTruth:
    """The twin's hidden true state (never part of a SensorReading). SI; pressures gauge Pa.

    spool: mean opening of each valve over the last substep after faults (8,);
    coil: PWM coil signal (8,); duty: duty latched for the current PWM period (8,);
    contraction: muscle contraction per couple (4,), m; couple_force: belt force (4,), N;
    air_in / air_out: cumulative air mass into / out of each couple (4,), kg;
    supply_air: cumulative air drawn from the supply, kg; reflex_activation (4,) N m;
    work_*: cumulative work on the joints of the actuators, the patient, friction + stops, J.
    """

    t: float
    q: FloatArray
    qd: FloatArray
    pressure: FloatArray
    supply_pressure: float
    spool: FloatArray
    coil: FloatArray
    duty: FloatArray
    contraction: FloatArray
    couple_force: FloatArray
    tau_actuator: FloatArray
    tau_human: FloatArray
    air_in: FloatArray
    air_out: FloatArray
    supply_air: float
    reflex_activation: FloatArray
    work_actuator: float
    work_human: float
    work_friction: float


class SimHardware(HardwareInterface):
    """The digital twin as a robot.

    Args:
        params: plant parameters; default ``TwinParams.nominal()``, or ``TwinParams.sample(seed)``
            when ``seed`` is given.
        patient: preset name (controller.plant.patient.PATIENT_PRESETS) or PatientParams.
        seed: draws the plant (when ``params`` is None) and the sensor noise; default: the
            parameter file's seed. Same seed, same commands -> identical run.
        q0: initial pose (rad), default DEFAULT_Q0; the arm starts at rest, valves closed,
            at the static-equilibrium pressures with ``base_pressure`` (gauge Pa) of
            co-contraction.
        pressure_sensors / supply_sensor: override the parameter file's fitted sensors.
        robot / twin_file: robot variant and its twin file (with ``params`` None).
    """

    def __init__(
        self,
        params: TwinParams | None = None,
        patient: str | PatientParams = "passive-80kg",
        seed: int | None = None,
        q0: Sequence[float] | None = None,
        base_pressure: float = 0.08e6,
        pressure_sensors: bool | None = None,
        supply_sensor: bool | None = None,
        robot: RobotModel | None = None,
        twin_file: Path | str | None = None,
        max_rate_hz: float = 1000.0,
    ) -> None:
        if params is None:
            params = (
                TwinParams.nominal(robot, twin_file)
                if seed is None
                else TwinParams.sample(seed, robot, twin_file)
            )
        self.params = params
        self.patient = patient_preset(patient) if isinstance(patient, str) else patient
        self._seed = params.seed if seed is None else seed
        self._q0 = np.array(DEFAULT_Q0 if q0 is None else q0, dtype=np.float64)
        if self._q0.shape != (2,) or not np.all(np.isfinite(self._q0)):
            raise ValueError(f"q0 must be 2 finite angles in rad, got {q0!r}")
        self._base_pressure = float(base_pressure)
        se = params.sensors
        self._has_p = se.pressure_sensors if pressure_sensors is None else bool(pressure_sensors)
        self._has_ps = se.supply_sensor if supply_sensor is None else bool(supply_sensor)
        self._caps = HardwareCapabilities(
            kind="sim",
            has_pressure_sensors=self._has_p,
            has_supply_sensor=self._has_ps,
            pwm_frequency_hz=params.gas.pwm_frequency,
            max_rate_hz=max_rate_hz,
        )
        self._faults: list[Fault] = []
        self._flt = fault_array([])
        self._lost_at = math.inf
        self._packed: Packed | None = None
        self._active = False
        self._duty = np.zeros(N_VALVES)
        self._closed = np.zeros(N_VALVES)
        self._u = np.zeros(lay.U_SIZE)
        self._u[lay.U_EFFORT] = self.patient.voluntary.effort
        self._intent: Intent | FloatArray | None = None
        self._intent_t1: FloatArray | None = None
        self._out = np.zeros(lay.O_SIZE)

    # ------------------------------------------------------------------ lifecycle
    @property
    def capabilities(self) -> HardwareCapabilities:
        return self._caps

    def configure(self) -> None:
        """Build the plant and put it at rest in q0 (t = 0), valves closed."""
        self._packed = pack(self.params, self.patient)
        self._rng = np.random.default_rng([self._seed, 2])
        self._noise = self._rng.standard_normal(_NOISE_BLOCK)
        self._active = False
        self._duty = np.zeros(N_VALVES)
        self.set_state(self._q0)

    def activate(self) -> None:
        self._need_packed()
        self._active = True

    def deactivate(self) -> None:
        """Close every valve now (coils off at the current time) and stop output."""
        self._active = False
        self._duty = np.zeros(N_VALVES)
        if self._packed is not None:
            st = self._st
            for k in range(N_VALVES):
                if st[lay.S_COIL + k] > 0.5:
                    st[lay.S_TFALL + k] = st[lay.S_T]

    def set_state(
        self,
        q: Sequence[float] | FloatArray,
        qd: Sequence[float] | FloatArray | None = None,
        pressure: Sequence[float] | FloatArray | None = None,
        t: float = 0.0,
    ) -> None:
        """Put the plant in pose q (rad) with rates qd (rad/s, default 0) and couple gauge
        pressures (Pa, default: static equilibrium with the base co-contraction) at time t.
        Valves closed, hysteresis and reflexes relaxed. Only while not active."""
        if self._active:
            raise RuntimeError("set_state is only allowed while the twin is not active")
        packed = self._need_packed()
        qa = np.asarray(q, dtype=np.float64)
        qda = np.zeros(2) if qd is None else np.asarray(qd, dtype=np.float64)
        if qa.shape != (2,) or qda.shape != (2,):
            raise ValueError(f"q and qd must have shape (2,), got {qa.shape} and {qda.shape}")
        pa = (
            equilibrium_pressures(packed, qa, self._base_pressure)
            if pressure is None
            else np.asarray(pressure, dtype=np.float64)
        )
        if pa.shape != (4,) or not np.all(np.isfinite(pa)):
            raise ValueError(f"pressure must be 4 finite gauge pressures in Pa, got {pa!r}")
        self._st, self._buf = initial_state(packed, qa, qda, pa, t)
        self._intent_t1 = None

    # ------------------------------------------------------------------ faults / patient
    def inject(self, fault: Fault) -> None:
        """Add a fault (controller.plant.faults); effective from its ``at`` time."""
        self._faults.append(fault)
        self._flt = fault_array(self._faults)
        if isinstance(fault, DeviceLost):
            self._lost_at = min(self._lost_at, fault.at)

    def clear_faults(self) -> None:
        self._faults = []
        self._flt = fault_array([])
        self._lost_at = math.inf

    @property
    def faults(self) -> tuple[Fault, ...]:
        return tuple(self._faults)

    def set_intent(self, intent: Intent | Sequence[float] | None, effort: float = 1.0) -> None:
        """The patient's voluntary target: a pose (rad, (2,)), a function t -> pose, or None
        (no voluntary torque); effort in [0, 1] scales it. Needs an "active" patient."""
        if not self.patient.voluntary.on:
            raise ValueError(f"patient {self.patient.name!r} has no voluntary torque model")
        if not 0.0 <= effort <= 1.0:
            raise ValueError(f"effort must be in [0, 1], got {effort!r}")
        if intent is None or callable(intent):
            self._intent = intent
        else:
            arr = np.asarray(intent, dtype=np.float64)
            if arr.shape != (2,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"intent must be 2 finite angles in rad, got {intent!r}")
            self._intent = arr
        self._u[lay.U_EFFORT] = effort if intent is not None else 0.0
        self._intent_t1 = None

    def set_external_force(self, force: Sequence[float] | FloatArray) -> None:
        """Constant force (fx, fy) in N on the handle, robot frame (e.g. a therapist's push)."""
        f = np.asarray(force, dtype=np.float64)
        if f.shape != (2,) or not np.all(np.isfinite(f)):
            raise ValueError(f"force must be 2 finite values in N, got {force!r}")
        self._u[lay.U_FEXT : lay.U_FEXT + 2] = f

    # ------------------------------------------------------------------ read / write
    @property
    def t(self) -> float:
        """Simulated time, s."""
        return float(self._st[lay.S_T]) if self._packed is not None else 0.0

    def read(self, t: float, dt: float) -> SensorReading:
        """Sample the sensors at time t (the plant is first advanced to t)."""
        packed = self._need_packed()
        if t >= self._lost_at:
            raise HardwareFault(f"DAQ device lost at t = {self._lost_at:.4f} s (read)")
        st = self._st
        if t > st[lay.S_T] + _TIME_TOL:
            self._advance(t, self._duty if self._active else self._closed)
        if st[lay.S_NIDX] + N_NOISE_PER_READ > _NOISE_BLOCK:
            self._noise = self._rng.standard_normal(_NOISE_BLOCK)
            st[lay.S_NIDX] = 0.0
        out = self._out
        sense(st, packed.p, self._buf, self._flt, self._noise, out, t, packed.nbuf)
        return SensorReading(
            t=t,
            q=out[lay.O_Q : lay.O_Q + 2].copy(),
            volts=out[lay.O_VOLTS : lay.O_VOLTS + 2].copy(),
            pressure=out[lay.O_P : lay.O_P + 4].copy() if self._has_p else None,
            supply_pressure=float(out[lay.O_PS]) if self._has_ps else None,
        )

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        """Apply the duties for [t, t + dt) and integrate the plant to t + dt."""
        self._need_packed()
        if not self._active:
            raise HardwareFault("write() while the twin is not active (activate() first)")
        if t >= self._lost_at:
            self._duty = np.zeros(N_VALVES)
            raise HardwareFault(f"DAQ device lost at t = {self._lost_at:.4f} s (write)")
        duty = command.duty
        if duty.shape != (N_VALVES,):
            raise ValueError(f"duty must have shape ({N_VALVES},), got {duty.shape}")
        if duty.dtype != np.float64:
            duty = duty.astype(np.float64)
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        now = self._st[lay.S_T]
        if t < now - 1e-6 and now - t >= dt:
            raise ValueError(f"write at t = {t!r} s is before the twin's time {now!r} s")
        # (a window that began less than dt before the twin's time: a wall-clock loop's tick
        # after a late one; the command applies from the twin's time to t + dt)
        if t > now + _TIME_TOL:
            self._advance(t, self._duty)
        self._duty = duty
        self._advance(t + dt, duty)

    def _advance(self, t1: float, duty: FloatArray) -> None:
        packed = self._packed
        assert packed is not None
        u = self._u
        intent = self._intent
        if intent is not None:
            t0 = float(self._st[lay.S_T])
            if callable(intent):
                i0 = self._intent_t1 if self._intent_t1 is not None else _pose(intent(t0))
                i1 = _pose(intent(t1))
            else:
                i0 = i1 = intent
            u[lay.U_INT0 : lay.U_INT0 + 2] = i0
            u[lay.U_INT1 : lay.U_INT1 + 2] = i1
            self._intent_t1 = i1
        status = advance(self._st, packed.p, packed.tab, self._buf, self._flt, u, duty, t1)
        if status == lay.BAD_DUTY:
            self._duty = np.zeros(N_VALVES)
            raise InvalidValveCommand(
                f"valve duties must be finite and in [0, 1], got {duty.tolist()}"
            )
        if status == lay.DIVERGED:
            raise HardwareFault(f"twin integration diverged before t = {t1:.4f} s")

    def _need_packed(self) -> Packed:
        if self._packed is None:
            raise HardwareFault("the twin is not configured (configure() first)")
        return self._packed

    # ------------------------------------------------------------------ truth
    def true_angles(self, out: FloatArray) -> bool:
        """Copy the true joint angles (2,) rad into ``out`` without allocating (the telemetry
        "true" channels at the control rate); False before configure()."""
        if self._packed is None:
            return False
        out[:] = self._st[lay.S_Q : lay.S_Q + 2]
        return True

    def truth(self) -> TwinTruth:
        """The hidden true state, for scoring and telemetry "true" channels only."""
        packed = self._need_packed()
        st, p = self._st, packed.p
        patm = p[lay.P_PATM]
        q = st[lay.S_Q : lay.S_Q + 2].copy()
        x = np.array(
            [p[lay.P_X0 + c] + p[lay.P_XSIGN + c] * p[lay.P_R] * q[c // 2] for c in range(4)]
        )
        return TwinTruth(
            t=float(st[lay.S_T]),
            q=q,
            qd=st[lay.S_QD : lay.S_QD + 2].copy(),
            pressure=st[lay.S_P : lay.S_P + 4] - patm,
            supply_pressure=float(st[lay.S_PS] - patm),
            spool=st[lay.S_SAVG : lay.S_SAVG + 8].copy(),
            coil=st[lay.S_COIL : lay.S_COIL + 8].copy(),
            duty=st[lay.S_DUTY : lay.S_DUTY + 8].copy(),
            contraction=x,
            couple_force=st[lay.S_FC : lay.S_FC + 4].copy(),
            tau_actuator=st[lay.S_TAUA : lay.S_TAUA + 2].copy(),
            tau_human=st[lay.S_TAUH : lay.S_TAUH + 2].copy(),
            air_in=st[lay.S_MIN : lay.S_MIN + 4].copy(),
            air_out=st[lay.S_MOUT : lay.S_MOUT + 4].copy(),
            supply_air=float(st[lay.S_MSUP]),
            reflex_activation=st[lay.S_ACT : lay.S_ACT + 4].copy(),
            work_actuator=float(st[lay.S_WACT]),
            work_human=float(st[lay.S_WHUM]),
            work_friction=float(st[lay.S_WDIS]),
        )

    @property
    def packed(self) -> Packed:
        """The packed plant (kernels' arrays); for diagnostics and tests."""
        return self._need_packed()


def _pose(v: Sequence[float] | FloatArray) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"intent(t) must return 2 finite angles in rad, got {v!r}")
    return a
