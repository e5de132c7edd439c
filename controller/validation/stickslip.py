"""The stick-slip check of docs/controllers.md ("Stick-slip"), through the real runtime.

``python -m controller.validation.stickslip [--set KEY=JSON ...] [--settle 0.2,0.3]
[--seeds 1,2,3,4,5]``: on each twin seed, a ``Runtime`` with the safety supervisor on (no
heartbeat) is activated, left to settle for each ``--settle`` time, then runs the job of
tests/controller/runtime/test_rt_twin.py (a 20/20 deg minimum-jerk move in 8 s, 1 s hold,
80 kg passive patient) with ``fuzzy-pd`` and the given options. Prints one JSON object: per
settle time the peak TRUE hand speed (50 ms first-order filter, mm/s) per seed, prefixed with
"stop" when the job did not complete (the supervisor's protective stop), and the number of
stops. A candidate default must not stop more often than the current one.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.control import make_controller
from controller.control.base import Controller
from controller.hardware.interface import ValveCommand
from controller.hardware.sim import SimHardware
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.runtime.config import RuntimeConfig
from controller.runtime.job import Job
from controller.runtime.loop import Runtime
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.testing import min_jerk_samples
from controller.validation.run import parse_option

__all__ = ["hand_speed", "stick_slip_run"]

FloatArray = npt.NDArray[np.float64]


class _TruthSim(SimHardware):
    """The twin, remembering the true joint angles after every write."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.true_q: list[FloatArray] = []

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        super().write(t, dt, command)
        self.true_q.append(np.asarray(self.truth().q, dtype=np.float64))


def hand_speed(
    model: RobotModel, q: FloatArray, dt: float, filter_time: float = 0.05
) -> FloatArray:
    """|d(hand position)/dt| (m/s) from joint angles (N, 2) rad, first-order filtered."""
    x = model.l1 * np.cos(q[:, 0]) + model.l2 * np.cos(q[:, 0] + q[:, 1])
    y = model.l1 * np.sin(q[:, 0]) + model.l2 * np.sin(q[:, 0] + q[:, 1])
    v = np.hypot(np.diff(x), np.diff(y)) / dt
    a = dt / filter_time
    out = np.empty_like(v)
    f = 0.0
    for k, vk in enumerate(v):
        f += a * (vk - f)
        out[k] = f
    return out


def stick_slip_run(seed: int, settle: float, options: dict[str, Any]) -> tuple[bool, float]:
    """One job: (stopped, peak true hand speed m/s)."""
    model = default_robot()
    env = PatientEnvelope.machine(model)
    profile = PatientProfile(80.0, 0.30, 0.345, env)
    hw = _TruthSim(seed=seed)

    def factory(name: str, m: RobotModel, p: PatientProfile | None) -> Controller:
        return make_controller(name, m, p, **options)

    rt = Runtime(
        hw, model, factory, config=RuntimeConfig(safety=SafetyConfig(heartbeat_timeout=None))
    )
    if not rt.activate().accepted:
        raise RuntimeError("the runtime did not activate")
    rt.run(duration=settle)
    q0 = (float(rt.estimator.q[0]), float(rt.estimator.q[1]))
    d = math.radians(20.0)
    ref = min_jerk_samples(q0, (q0[0] + d, q0[1] + d), 8.0, hold=1.0)
    ack = rt.submit(Job("stick-slip", ref, "fuzzy-pd", env, profile=profile))
    if not ack.accepted:
        raise RuntimeError(ack.message)
    if not (rt.command("arm").accepted and rt.command("start").accepted):
        raise RuntimeError("the job did not start")
    k0 = len(hw.true_q)
    rt.run(duration=15.0, until=lambda r: r.state is not State.RUNNING)
    peak = float(hand_speed(model, np.array(hw.true_q[k0:]), rt.dt).max())
    return rt.state is not State.IDLE, peak


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controller.validation.stickslip")
    ap.add_argument("--set", dest="options", action="append", default=[], metavar="KEY=JSON")
    ap.add_argument("--settle", default="0.2,0.3", help="settling times, s")
    ap.add_argument("--seeds", default="1,2,3,4,5")
    a = ap.parse_args(argv)
    try:
        options: dict[str, Any] = dict(parse_option(text) for text in a.options)
    except ValueError as exc:
        ap.error(str(exc))
    out: dict[str, Any] = {"options": {k: str(v) for k, v in options.items()}}
    stops = 0
    for settle in (float(x) for x in a.settle.split(",")):
        row = []
        for seed in (int(x) for x in a.seeds.split(",")):
            stopped, peak = stick_slip_run(seed, settle, options)
            stops += stopped
            row.append(("stop " if stopped else "") + f"{peak * 1000.0:.0f}")
        out[f"settle_{settle:g}"] = row
    out["stops"] = stops
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
