"""tick: controller compute per loop tick (estimate + control + safety + valve mapping +
telemetry record), excluding the plant; goal median <= 50 us at 500 Hz.

Setup: a :class:`controller.runtime.loop.Runtime` in Running on a passive job (a min-jerk move
of +20 deg on both joints in 8 s, then a hold), driven by the digital twin
(``make_hardware("sim")``, passive 80 kg patient) when it is available, else by the runtime's
FakeArm. Every tick the plant is read and written OUTSIDE the timed region; the timed call is
``Runtime.step(t, reading)`` (the whole per-tick computation of the runtime, without hardware
I/O), one perf_counter_ns pair per tick.

Two controllers: the best available one (``controller.control.make_controller(BEST_CONTROLLER,
...)``) for ``median_us`` / ``p99_us``, and the runtime's trivial proportional controller for
``runtime_only_*`` (what the runtime itself costs around any controller).

No external peer: no open-source runtime with the same loop (read -> estimate -> control ->
15-rule safety supervisor -> write) exists to run here; the 50 us goal (2.5 % of a 2 ms period)
is the reference.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from benchmarks.common import stats_us
from controller.control.base import Controller
from controller.hardware.interface import HardwareInterface, ValveCommand
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.runtime.config import RuntimeConfig
from controller.runtime.job import Job
from controller.runtime.loop import Runtime
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.testing import FakeArm, ProportionalController, min_jerk_samples

NAME = "tick"
GOAL_MEDIAN_US = 50.0


def _best_controller() -> tuple[str, Any]:
    """(name, factory) of the best registered controller, or the proportional fallback."""
    try:
        from controller.control import BEST_CONTROLLER, make_controller
    except ImportError:
        return "proportional (fallback)", lambda n, m, p: ProportionalController()
    return BEST_CONTROLLER, lambda n, m, p: make_controller(n, m, p)


def _plant() -> tuple[str, HardwareInterface]:
    try:
        from controller.hardware import make_hardware

        return "sim twin (passive-80kg)", make_hardware("sim", seed=1)
    except (ImportError, ValueError):
        return "FakeArm", FakeArm()


def _measure(name: str, factory: Any, ticks: int, model: RobotModel) -> tuple[np.ndarray, str]:
    plant_name, hw = _plant()
    env = PatientEnvelope.machine(model)
    profile = PatientProfile(80.0, 0.30, 0.345, env)

    def make(n: str, m: RobotModel, p: PatientProfile | None) -> Controller:
        c: Controller = factory(n, m, p)
        return c

    rt = Runtime(hw, model, make, config=RuntimeConfig(safety=SafetyConfig(heartbeat_timeout=None)))
    if not rt.activate().accepted:
        raise RuntimeError("hardware did not activate")
    rt.run(duration=0.2)
    q0 = (float(rt.estimator.q[0]), float(rt.estimator.q[1]))
    d = math.radians(20.0)
    ref = min_jerk_samples(q0, (q0[0] + d, q0[1] + d), 8.0, hold=600.0)
    ack = rt.submit(Job("bench", ref, name, env, profile=profile))
    if not ack.accepted:
        raise RuntimeError(ack.message)
    rt.command("arm")
    rt.command("start")
    dt = rt.dt
    pc = time.perf_counter_ns
    out = np.empty(ticks, dtype=np.int64)
    t = rt.t
    warm = 200
    for k in range(ticks + warm):
        t += dt
        reading = hw.read(t, dt)
        t0 = pc()
        duty = rt.step(t, reading)
        t1 = pc()
        hw.write(t, dt, ValveCommand(duty.copy()))
        if k >= warm:
            out[k - warm] = t1 - t0
    if rt.state is not State.RUNNING:
        raise RuntimeError(f"the job left Running during the benchmark: {rt.sm.history[-1]}")
    return out, plant_name


def run(quick: bool = False) -> dict[str, Any]:
    model = default_robot()
    ticks = 1000 if quick else 20000
    best, factory = _best_controller()
    samples, plant = _measure(best, factory, ticks, model)
    base, _ = _measure("proportional", lambda n, m, p: ProportionalController(), ticks, model)
    s = stats_us(samples)
    b = stats_us(base)
    metrics: dict[str, Any] = {
        "median_us": s["median_us"],
        "p90_us": s["p90_us"],
        "p99_us": s["p99_us"],
        "max_us": float(samples.max()) / 1e3,
        "runtime_only_median_us": b["median_us"],
        "runtime_only_p99_us": b["p99_us"],
        "ticks": ticks,
        "rate_hz": 500.0,
        "budget_fraction_median": s["median_us"] / 2000.0,
        "meets_goal": s["median_us"] <= GOAL_MEDIAN_US,
    }
    notes = [
        f"controller: {best} (controller.control.make_controller); runtime_only_* use the "
        "runtime's proportional test controller",
        f"plant: {plant}, read/written outside the timed region; timed: Runtime.step() = "
        "estimate + control + 15 safety rules + valve mapping + telemetry record",
        f"goal: median <= {GOAL_MEDIAN_US:g} us per tick at 500 Hz (2 ms period)",
        "no external peer: no comparable open-source loop runs in this environment; peers = {}",
        "timings on a shared 2-core machine: treat p99/max as upper bounds",
    ]
    return {"name": NAME, "metrics": metrics, "peers": {}, "notes": notes}
