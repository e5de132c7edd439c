"""Commissioning measurement of each valve's flow: the sonic conductance of the 8 valves.

``python -m controller.validation.valve_id [--seed N | --rig RIG.toml] [--json]`` (seed as
``pneumarm validate``; ``--rig``: a real NI-DAQmx rig whose rig file has the transducers of
its ``[pressure]`` table fitted, docs/hardware.md "Valve measurement").

The controller's pneumatic guess has one catalogue conductance for every valve
(:class:`~controller.control.pressure.PneumaticGuess`, 0.5 dm^3/(s bar)); a unit's valves differ
from it and from each other (the twin draws each one; seed 1's shoulder exhausts are about 0.6x
the guess). The rate form inverts that model for every queued increment and integrates it in its
pressure observer, so a wrong conductance is a wrong gain on the feed-forward. This is the
bench procedure that measures them, as the pot calibration measures the pots: a temporary
pressure gauge on each couple (the twin's pressure sensors, with their noise and
quantisation), the arm strapped in at a mid pose, and per couple

1. all valves closed for ``settle`` s;
2. the couple's supply valve fully open for ``fill`` s, then closed for ``pause`` s;
3. its exhaust valve fully open for ``vent`` s.

The procedure stops at once, all valves closed, when a pressure reads above the robot's
maximum working pressure plus 10 % or an angle leaves the machine's joint range (a bench
procedure outside the runtime's supervisor must still not drive a unit past its limits).

Each open phase is fitted by the controller's OWN model of the couple (ISO 6358 flow with the
guess's critical ratio, its polytropic exponent and its muscle volume model at the measured
angle, including the volume change of the motion): the one conductance whose simulated
pressure, started from the measured one, best matches the measured pressure (least squares on
log C, bounded). A fit is refused, naming the valve, when the pressure moved less than
10 kPa while the valve was open (a stuck gauge, no supply, a valve that does not open) or when
it runs into the search's bounds. Only the 8 numbers reach the controller, as its
``valve_conductance`` option; nothing of the twin's parameters is read. The fit takes the
supply at the robot's working pressure (the guess's): a regulator set elsewhere shows up in
the supply valves' conductances. On a rig the loop is paced in wall-clock time at
``rate_hz``, as the runtime's.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar

from controller.control.pressure import PneumaticGuess, PressureObserver
from controller.control.valves import couple_to_duty
from controller.hardware.interface import HardwareInterface, ValveCommand
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.runtime.clock import WallClock
from controller.runtime.safety_types import SafetyConfig

__all__ = [
    "Bench",
    "BenchFactory",
    "ValveIdentification",
    "bench_of",
    "fit_conductance",
    "identify_valves",
    "main",
    "rig_bench",
    "twin_bench",
]

FloatArray = npt.NDArray[np.float64]

#: (q0 (2,) rad) -> (hardware with pressure sensors, configured and active; close();
#: pace(t): return at bench time t s from the start, i.e. wait on real hardware, at once on
#: the twin)
Bench = tuple[HardwareInterface, Callable[[], None], Callable[[float], None]]
BenchFactory = Callable[[FloatArray], Bench]

#: a fit is accepted only when the pressure moved at least this much while the valve was open
#: (a stuck gauge, no supply or a valve that does not open would fit the search's bound), Pa
MIN_SWING = 10e3
#: potentiometer volts outside this band are an open circuit or a short (the runtime's rule)
#: and a pressure below P_MIN an unplugged transducer; either stops the measurement
P_MIN = -20e3

#: the pose the arm is strapped at for the measurement (mid-range, both joints)
POSE = (units.deg(-45.0), units.deg(60.0))


@dataclass(frozen=True, slots=True)
class ValveIdentification:
    """The 8 measured conductances, m^3/(s Pa) (couple c: supply 2 c, exhaust 2 c + 1), and
    each fit's RMS pressure residual, Pa."""

    conductance: tuple[float, ...]
    residual_pa: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "conductance_dm3_s_bar": [round(units.to_dm3_s_bar(c), 4) for c in self.conductance],
            "residual_kpa": [round(units.to_kpa(r), 3) for r in self.residual_pa],
        }


def _simulate(
    cond: float,
    c: int,
    supply: bool,
    p0: float,
    q: FloatArray,
    dt: float,
    guess: PneumaticGuess,
    model: RobotModel,
) -> FloatArray:
    """The controller's own pressure model (:class:`PressureObserver` with every valve at
    ``cond``): couple c's gauge pressure (Pa) with its supply (``supply``) or exhaust valve
    fully open, from p0, along the measured joint angles ``q`` (N, 2) rad (one per sample)."""
    obs = PressureObserver(model, replace(guess, valves=(cond,) * 8))
    p_start = np.zeros(4)
    p_start[c] = p0
    obs.reset(q[0], p_start)
    u = np.zeros(4)
    u[c] = 1.0 if supply else -1.0
    out = np.empty(q.shape[0])
    out[0] = p0
    for k in range(1, q.shape[0]):
        out[k] = obs.predict(u, q[k], dt)[c]
    return out


def fit_conductance(
    p_meas: FloatArray,
    q: FloatArray,
    dt: float,
    c: int,
    supply: bool,
    guess: PneumaticGuess,
    model: RobotModel,
) -> tuple[float, float]:
    """The conductance (m^3/(s Pa)) of couple c's supply or exhaust valve whose simulated
    pressure best fits ``p_meas`` (N,) Pa gauge along the angles ``q`` (N, 2) rad, and the RMS
    residual, Pa."""

    def cost(lc: float) -> float:
        sim = _simulate(10.0**lc, c, supply, float(p_meas[0]), q, dt, guess, model)
        return float(np.mean((sim - p_meas) ** 2))

    lo, hi = -10.0, -7.0
    res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
    lc = float(res.x)
    which = f"couple {c} {'supply' if supply else 'exhaust'} valve"
    swing = float(np.max(p_meas) - np.min(p_meas))
    if swing < MIN_SWING:
        raise ValueError(
            f"{which}: the pressure moved {units.to_kpa(swing):.1f} kPa while it was open (at "
            f"least {units.to_kpa(MIN_SWING):.0f} expected): gauge, supply or valve not working"
        )
    if min(lc - lo, hi - lc) < 1e-3:
        raise ValueError(f"{which}: the fit ran into its bound ({10.0**lc:.3g} m^3/(s Pa))")
    return 10.0**lc, math.sqrt(cost(lc))


def identify_valves(
    bench: BenchFactory,
    model: RobotModel,
    rate_hz: float = 200.0,
    settle: float = 0.5,
    fill: float = 0.3,
    pause: float = 0.3,
    vent: float = 0.6,
    guess: PneumaticGuess | None = None,
) -> ValveIdentification:
    """Measure the 8 valves on ``bench`` (a fresh unit at :data:`POSE` per couple)."""
    g = guess or PneumaticGuess(supply=model.max_pressure)
    dt = 1.0 / rate_hz
    q0 = np.array(POSE)
    cond = [0.0] * 8
    resid = [0.0] * 8
    phases = ((settle, 0.0), (fill, 1.0), (pause, 0.0), (vent, -1.0))
    p_stop = 1.1 * model.max_pressure
    lo = (float(model.q_min[0]), float(model.q_min[1]))
    hi = (float(model.q_max[0]), float(model.q_max[1]))
    safety = SafetyConfig()
    vlim = (safety.volts_min, safety.volts_max)
    for c in range(4):
        hw, close, pace = bench(q0)
        try:
            t = 0.0
            seg: dict[float, tuple[list[float], list[FloatArray]]] = {1.0: ([], []), -1.0: ([], [])}
            for length, cmd in phases:
                u = np.zeros(4)
                u[c] = cmd
                duty = couple_to_duty(u)
                for _ in range(round(length / dt)):
                    pace(t)
                    r = hw.read(t, dt)
                    if r.pressure is None:
                        raise ValueError("the valve measurement needs pressure sensors")
                    bad = _out_of_limits(r.q, r.volts, r.pressure, lo, hi, vlim, p_stop)
                    if bad:
                        stop = RuntimeError(f"valve measurement stopped, valves closed: {bad}")
                        try:
                            hw.write(t, dt, ValveCommand.closed())
                        except Exception as exc:  # the reason first; close() drives them low
                            raise stop from exc
                        raise stop
                    if cmd != 0.0:
                        seg[cmd][0].append(float(r.pressure[c]))
                        seg[cmd][1].append(np.array(r.q, dtype=np.float64))
                    hw.write(t, dt, ValveCommand(duty.copy()))
                    t += dt
        finally:
            close()
        for cmd, idx in ((1.0, 2 * c), (-1.0, 2 * c + 1)):
            # the first sample is read before the valve opened: the fit's start
            pm = np.array(seg[cmd][0])
            cond[idx], resid[idx] = fit_conductance(
                pm, np.array(seg[cmd][1]), dt, c, cmd > 0.0, g, model
            )
    return ValveIdentification(tuple(cond), tuple(resid))


def _out_of_limits(
    q: FloatArray,
    volts: FloatArray | None,
    p: FloatArray,
    lo: tuple[float, float],
    hi: tuple[float, float],
    vlim: tuple[float, float],
    p_stop: float,
) -> str:
    """Why a reading stops the measurement ('' when it does not)."""
    for j, name in enumerate(("shoulder", "elbow")):
        if volts is not None and not vlim[0] <= float(volts[j]) <= vlim[1]:
            return (
                f"{name} potentiometer at {float(volts[j]):.2f} V, outside "
                f"[{vlim[0]:g}, {vlim[1]:g}] V (open circuit or short)"
            )
        if not lo[j] <= float(q[j]) <= hi[j]:
            return f"{name} at {units.to_deg(float(q[j])):.1f} deg, outside the joint range"
    for c in range(4):
        pc = float(p[c])
        if not math.isfinite(pc):
            return f"couple {c} pressure reading is not a number"
        if pc > p_stop:
            return f"couple {c} pressure {units.to_kpa(pc):.0f} kPa above the limit"
        if pc < P_MIN:
            return f"couple {c} pressure {units.to_kpa(pc):.0f} kPa (transducer unplugged?)"
    return ""


def rig_bench(path: str) -> BenchFactory:
    """A real NI-DAQmx rig (its rig file's [pressure] transducers fitted) as the bench."""
    from controller.hardware.nidaq import NidaqHardware, load_nidaq_config

    cfg = load_nidaq_config(path)
    if not cfg.pressure_channels:
        raise ValueError(f"rig file {path}: the valve measurement needs the [pressure] transducers")

    def make(q0: FloatArray) -> Bench:
        hw = NidaqHardware(cfg, read_pressure=True)
        hw.configure()
        hw.activate()
        clock = WallClock()
        start = clock.now()

        def pace(t: float) -> None:  # the control rate in wall-clock time, as the runtime's
            clock.sleep_until(start + t)

        return hw, hw.deactivate, pace

    return make


def twin_bench(
    model: RobotModel, seed: int | None, patient: str = "passive", body_mass: float = 80.0
) -> BenchFactory:
    """The twin unit of ``seed`` (with that patient strapped in) and its pressure sensors
    fitted, as the bench."""
    from controller.validation.twin import twin_factory

    return bench_of(twin_factory(model, seed, patient, body_mass, pressure_sensors=True))


def bench_of(fac: Callable[[FloatArray], Any]) -> BenchFactory:
    """A validation PlantFactory (a fresh twin at rest at q0) as a bench."""

    def make(q0: FloatArray) -> Bench:
        plant = fac(q0)
        return plant.hardware, plant.close, _no_wait

    return make


def _no_wait(t: float) -> None:
    """The twin's bench runs in simulated time: no waiting."""


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m controller.validation.valve_id", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--seed", type=int, default=1, help="twin seed (0 = nominal); default 1")
    ap.add_argument("--rig", help="a real rig file (NI-DAQmx) with [pressure] transducers")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    model = default_robot()
    bench = (
        rig_bench(args.rig)
        if args.rig
        else twin_bench(model, None if args.seed == 0 else args.seed)
    )
    ident = identify_valves(bench, model)
    d = ident.to_dict()
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        names = ("sh-flex", "sh-ext", "el-flex", "el-ext")
        for c, name in enumerate(names):
            s, e = d["conductance_dm3_s_bar"][2 * c : 2 * c + 2]
            rs, re = d["residual_kpa"][2 * c : 2 * c + 2]
            print(
                f"{name:8} supply {s:.3f} dm3/(s bar) (rms {rs:.2f} kPa)  "
                f"exhaust {e:.3f} (rms {re:.2f} kPa)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
