"""Digital twin speed: closed loop at 500 Hz (simulated s per wall s), cost per substep and tick.

Closed loop: SimHardware (nominal plant, 80 kg passive patient) read -> a proportional joint
controller written here -> couple commands mapped to duties as the paper does (positive:
supply duty, negative: exhaust duty, antagonist opposite) -> write. The real controllers and
the runtime loop are another issue; when they land this benchmark should switch to
controller.runtime's loop with the best controller (the metric stays "simulated seconds per
wall second, everything included").

There is no external peer for the twin (no public model of this robot exists); as a reference
the same kernel equations are timed in pure Python (NUMBA_DISABLE_JIT=1, in a subprocess).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

NAME = "twin"
RATE_HZ = 500.0
KP = 1.0 / math.radians(10.0)  # full duty at 10 deg of error


def _couple_duties(u: np.ndarray) -> np.ndarray:
    """Joint commands u (2,) in [-1, 1] -> 8 duties (flexion couple +u, extension couple -u)."""
    d = np.zeros(8)
    _fill_duties(d, float(u[0]), float(u[1]))
    return d


def _fill_duties(d: np.ndarray, u0: float, u1: float) -> None:
    """The paper's couple mapping, in place: joint j's flexion couple (2j) gets +u_j (supply
    duty when positive, exhaust duty when negative), its extension couple (2j+1) gets -u_j;
    supply and exhaust of one couple are never open together."""
    for j, u in ((0, u0), (1, u1)):
        base = 4 * j
        if u >= 0.0:
            d[base], d[base + 1], d[base + 2], d[base + 3] = u, 0.0, 0.0, u
        else:
            d[base], d[base + 1], d[base + 2], d[base + 3] = 0.0, -u, -u, 0.0


W_REF = 2.0 * math.pi * 0.1
REF_MID = (math.radians(-40.0), math.radians(70.0))
REF_AMP = (math.radians(25.0), math.radians(30.0))


def _reference(t: float) -> tuple[float, float]:
    """A slow therapy-like motion: 0.1 Hz sinusoids about a mid pose, rad."""
    s = math.sin(W_REF * t)
    return REF_MID[0] + REF_AMP[0] * s, REF_MID[1] + REF_AMP[1] * s


def closed_loop(sim_s: float) -> dict[str, float]:
    from controller.hardware.interface import ValveCommand
    from controller.hardware.sim import SimHardware

    hw = SimHardware(patient="passive-80kg", q0=_reference(0.0))
    hw.configure()
    hw.activate()
    dt = 1.0 / RATE_HZ
    n = round(sim_s * RATE_HZ)
    hw.write(0.0, dt, ValveCommand.closed())  # warm-up (numba cache load) outside the timing
    hw.deactivate()
    hw.configure()
    hw.activate()
    duty = np.zeros(8)
    cmd = ValveCommand(duty)  # the duty array is refilled in place every tick
    err_meas = 0.0
    err_true = 0.0
    t = 0.0
    half = n // 2
    t0 = time.perf_counter()
    c0 = time.process_time()
    for i in range(n):
        r = hw.read(t, dt)
        r0, r1 = _reference(t)
        e0 = r0 - float(r.q[0])
        e1 = r1 - float(r.q[1])
        _fill_duties(duty, max(-1.0, min(1.0, KP * e0)), max(-1.0, min(1.0, KP * e1)))
        hw.write(t, dt, cmd)
        t += dt
        if i >= half:
            err_meas = max(err_meas, abs(e0), abs(e1))
            if i % 25 == 0:  # a scoring client would sample the truth at telemetry rate
                q = hw.truth().q
                r0, r1 = _reference(t)
                err_true = max(err_true, abs(r0 - float(q[0])), abs(r1 - float(q[1])))
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    hw.deactivate()
    return {
        "realtime_factor": sim_s / wall,
        "realtime_factor_cpu": sim_s / cpu,
        "wall_s": wall,
        "sim_s": sim_s,
        "max_abs_error_sensor_deg_2nd_half": math.degrees(err_meas),
        "max_abs_error_true_deg_2nd_half": math.degrees(err_true),
    }


def kernel_costs(quick: bool) -> dict[str, float]:
    from controller.hardware.interface import ValveCommand
    from controller.hardware.sim import SimHardware
    from controller.plant import layout as lay
    from controller.plant.kernel import advance

    hw = SimHardware(patient="passive-80kg")
    hw.configure()
    hw.activate()
    pk = hw.packed
    duty = _couple_duties(np.array([0.4, -0.3]))
    st, buf = hw._st, hw._buf
    advance(st, pk.p, pk.tab, buf, hw._flt, hw._u, duty, 0.01)  # compile / load
    per_step = []
    for _ in range(3 if quick else 10):  # 1 s segments; the machine is shared: keep the spread
        steps0 = st[lay.S_STEPS]
        t0 = time.perf_counter()
        advance(st, pk.p, pk.tab, buf, hw._flt, hw._u, duty, st[lay.S_T] + 1.0)
        per_step.append((time.perf_counter() - t0) / (st[lay.S_STEPS] - steps0) * 1e6)
    dt = 1.0 / RATE_HZ
    n = 500 if quick else 5000
    cmd = ValveCommand(duty)
    samples = np.empty(n)
    t = hw.t
    for i in range(n):
        a = time.perf_counter_ns()
        hw.write(t, dt, cmd)
        samples[i] = time.perf_counter_ns() - a
        t += dt
    reads = np.empty(n)
    for i in range(n):
        a = time.perf_counter_ns()
        hw.read(t, dt)
        reads[i] = time.perf_counter_ns() - a
    return {
        "substep_us": float(np.median(per_step)),
        "substep_us_best": float(np.min(per_step)),
        "tick_us": float(np.median(samples)) / 1e3,
        "tick_p99_us": float(np.percentile(samples, 99)) / 1e3,
        "read_us": float(np.median(reads)) / 1e3,
        "substeps_per_tick": dt / hw.params.substep,
    }


_PY_SCRIPT = """
import json, time, numpy as np
from controller.hardware.sim import SimHardware
from controller.plant import layout as lay
from controller.plant.kernel import advance
hw = SimHardware(patient="passive-80kg"); hw.configure(); hw.activate()
pk = hw.packed; st, buf = hw._st, hw._buf
duty = np.zeros(8); duty[0] = 0.4; duty[3] = 0.4; duty[5] = 0.3; duty[6] = 0.3
n0 = st[lay.S_STEPS]; t0 = time.perf_counter()
advance(st, pk.p, pk.tab, buf, hw._flt, hw._u, duty, 0.05)
print(json.dumps({"substep_us": (time.perf_counter() - t0) / (st[lay.S_STEPS] - n0) * 1e6}))
"""


def pure_python_substep_us() -> float:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run(
        [sys.executable, "-c", _PY_SCRIPT], capture_output=True, text=True, env=env, check=False
    )
    if proc.returncode != 0:
        raise RuntimeError(f"pure-Python reference failed: {proc.stderr.strip()[-1000:]}")
    out: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out["substep_us"]


def run(quick: bool = False) -> dict[str, Any]:
    loops = [closed_loop(2.0 if quick else 10.0) for _ in range(1 if quick else 3)]
    factors = sorted(x["realtime_factor"] for x in loops)
    cpu_factors = sorted(x["realtime_factor_cpu"] for x in loops)
    loop = loops[-1]
    costs = kernel_costs(quick)
    py_us = pure_python_substep_us()
    metrics: dict[str, Any] = {
        "realtime_factor": factors[len(factors) // 2],
        "realtime_factor_best": factors[-1],
        "realtime_factor_cpu": cpu_factors[len(cpu_factors) // 2],
        "control_rate_hz": RATE_HZ,
        "substep_us": costs["substep_us"],
        "substep_us_best": costs["substep_us_best"],
        "tick_us": costs["tick_us"],
        "tick_p99_us": costs["tick_p99_us"],
        "read_us": costs["read_us"],
        "substeps_per_tick": costs["substeps_per_tick"],
        "pure_python_substep_us": py_us,
        "numba_speedup_vs_pure_python": py_us / costs["substep_us"],
        "closed_loop_sim_s": loop["sim_s"],
        "p_control_max_abs_error_sensor_deg_2nd_half": loop["max_abs_error_sensor_deg_2nd_half"],
        "p_control_max_abs_error_true_deg_2nd_half": loop["max_abs_error_true_deg_2nd_half"],
    }
    return {
        "name": NAME,
        "metrics": metrics,
        "peers": {},
        "notes": [
            "goal: realtime_factor >= 20 (closed loop at 500 Hz, plant + read + write + a"
            " proportional joint controller in Python, one njit call per control period)",
            "no external peer: there is no public twin of this robot to compare with; the"
            " reference point is the same kernel equations run as pure Python"
            " (NUMBA_DISABLE_JIT=1): pure_python_substep_us",
            "realtime_factor_cpu = simulated s per CPU s of this process (insensitive to other"
            " load on the shared machine); realtime_factor: wall clock; both the median of 3"
            " closed-loop runs of 10 simulated s (quick: one of 2 s);"
            " tick_us = median write() of a 2 ms control period (20 substeps of 0.1 ms) incl."
            " the Python call overhead; substep_us = median over 1 s advance() calls / substeps",
            "the proportional controller is a stand-in: switch to controller.runtime's loop and"
            " the best controller when they land",
            "timings are wall-clock on a shared 2-core machine: noisy",
        ],
    }
