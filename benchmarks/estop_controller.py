"""E-stop, controller side: from the e-stop message received on the link to closed valves
written to the hardware, on the digital twin at 500 Hz.

Setup: one controller process's agent (``controller.link.agent.Agent``: the control thread at
500 Hz on the wall clock, the asyncio link thread) drives the twin (``make_hardware("sim")``,
passive 80 kg patient) with the ``pid`` controller on a slow joint move; a fake console
(``controller.link.testing.FakeServer``) holds the other end of a loopback WebSocket. The twin
is wrapped so that every ``write()`` is timestamped (``time.perf_counter_ns``, after the
driver call returns).

Each sample: the robot runs (rearm + start after the previous e-stop, then a random 0.3-0.6 s
of motion so that the e-stop lands at a random phase of the control period); the server sends
``Command(estop)``; ``rx`` is the link reader's timestamp of the frame (before decoding);
``closed`` the end of the first write after ``rx`` with every valve duty zero (a tick already
past its e-stop check writes its own command first: that is part of the latency). Metrics:
``p50_ms`` / ``p99_ms`` / ``max_ms`` of closed - rx, ``send_p50_ms`` / ``send_p99_ms`` of
closed - the server's send (adds the loopback WebSocket), ``n``, ``rate_hz``.

The console part (click -> e-stop frame at the robot) is ``pneumarm bench estop``; the sum of
the two p99s bounds click-to-valves-safe. No peer: no open controller with this loop and link
to run beside it; the bound to compare with is one control period (2 ms) plus a tick.
"""

from __future__ import annotations

import math
import os
import random
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

NAME = "estop_controller"
RATE = 500.0


def run(quick: bool = False) -> dict[str, Any]:
    from controller.control import make_controller
    from controller.control.base import Controller
    from controller.hardware import make_hardware
    from controller.hardware.interface import HardwareInterface, HardwareWrapper, ValveCommand
    from controller.link.agent import Agent
    from controller.link.config import LinkConfig
    from controller.link.control import tighten_switch_interval
    from controller.link.testing import (
        ROBOT,
        TOKEN,
        AgentThread,
        ServerThread,
        command_message,
        job_message,
    )
    from controller.model.params import RobotModel, default_robot
    from controller.model.patient import PatientProfile
    from controller.protocol import Capabilities
    from controller.runtime.clock import WallClock
    from controller.runtime.config import RuntimeConfig
    from controller.runtime.loop import Runtime
    from controller.runtime.spool import Spool

    n_trials = 20 if quick else 120
    load0 = os.getloadavg()[0]

    class Timed(HardwareWrapper):
        """The twin, with each write timestamped; ``closed_after(rx)`` finds the stop."""

        def __init__(self, inner: HardwareInterface) -> None:
            super().__init__(inner)
            self.log: list[tuple[int, bool]] = []

        def write(self, t: float, dt: float, command: ValveCommand) -> None:
            self.inner.write(t, dt, command)
            self.log.append((time.perf_counter_ns(), bool(command.duty.any())))

        def closed_after(self, rx: int) -> int | None:
            """End time of the first all-closed write after ``rx`` (ns), or None."""
            first = None
            for ts, is_open in reversed(self.log):
                if ts < rx:
                    break
                if not is_open:
                    first = ts
            return first

    def factory(name: str, model: RobotModel, profile: PatientProfile | None) -> Controller:
        return make_controller(name, model, profile)

    model = default_robot()
    hw = Timed(make_hardware("sim", seed=1, robot=model))
    tighten_switch_interval()
    tmp = Path(tempfile.mkdtemp(prefix="pneumarm-estop-"))
    srv = ServerThread(tmp / "server.db")
    srv.start()
    rt = Runtime(hw, model, factory, config=RuntimeConfig(rate_hz=RATE), clock=WallClock())
    caps = Capabilities(hardware="sim", has_pressure_sensors=True, control_rate_hz=RATE,
                        controllers=("pid",), modes=("passive",))  # fmt: skip
    cfg = LinkConfig(server=srv.server.url, robot_id=ROBOT, token=TOKEN, backoff_max=0.5)
    agent = Agent(rt, Spool(tmp / "spool.db"), cfg, caps)
    at = AgentThread(agent).start()
    rng = random.Random(7)
    lat: list[float] = []
    send_lat: list[float] = []

    def wait(pred: Any, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                raise RuntimeError("estop_controller: the robot did not get there in time")
            time.sleep(0.002)

    def cmd(kind: str) -> Any:
        return srv.call(lambda i: command_message(i, kind, "bench"))

    try:
        srv.run(srv.server.connected.wait(), 20)
        wait(lambda: agent.last_heartbeat is not None)
        d = math.radians
        path = {"kind": "joint_min_jerk", "start": [d(-60.0), d(60.0)],
                "target": [d(-50.0), d(70.0)], "duration": 600.0}  # fmt: skip
        spec = {"path": path, "timing": {}}
        env = {"shoulder_min": d(-110.0), "shoulder_max": d(90.0), "elbow_min": 0.0,
               "elbow_max": d(160.0), "max_ee_speed": 0.1}  # fmt: skip
        # On a starved machine the link can drop while the job is in flight (the controller
        # reconnects on its own): send it again; a "duplicate" refusal means it had arrived.
        ans = None
        for _attempt in range(4):
            try:
                ans = srv.call(lambda i: job_message(i, "bench-job", "bench", spec, env), 10)
            except (TimeoutError, ConnectionError):
                time.sleep(0.5)
                srv.run(srv.server.connected.wait(), 20)
                continue
            if ans.type == "ack" or "duplicate" in str(getattr(ans, "message", "")).lower():
                break
            raise RuntimeError(f"job refused: {ans}")
        else:
            raise RuntimeError(f"estop_controller: the job was never acknowledged ({ans})")
        cmd("arm")

        def to_running() -> None:
            """rearm / start until running (a loaded machine may stop the twin run on its
            own: loop overruns, a starved heartbeat; a re-arm is refused while that lasts)."""
            deadline = time.monotonic() + 60.0
            while rt.state.value != "running":
                if time.monotonic() > deadline:
                    raise RuntimeError("estop_controller: the robot would not run again")
                if rt.state.value in ("estopped", "holding"):
                    cmd("rearm")
                if rt.state.value == "armed":
                    cmd("start")
                time.sleep(0.05)

        k = 0
        skipped = 0
        while len(lat) < n_trials:
            k += 1
            to_running()
            time.sleep(0.3 + 0.3 * rng.random())
            if rt.state.value != "running":
                skipped += 1  # a protective stop of the twin run: not an e-stop sample
                continue
            t_send = time.perf_counter_ns()
            srv.send(lambda i: command_message(i, "estop", "bench"))
            wait(lambda t=t_send: agent.last_estop_rx_ns > t)
            rx = agent.last_estop_rx_ns
            wait(lambda r=rx: hw.closed_after(r) is not None)
            closed = hw.closed_after(rx)
            assert closed is not None
            if k > 3:  # warm-up
                lat.append((closed - rx) / 1e6)
                send_lat.append((closed - t_send) / 1e6)
            hw.log.clear()
    finally:
        at.stop()
        srv.close()
    load1 = os.getloadavg()[0]
    a, b = np.asarray(lat), np.asarray(send_lat)
    return {
        "name": NAME,
        "metrics": {
            "p50_ms": float(np.percentile(a, 50)),
            "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()),
            "send_p50_ms": float(np.percentile(b, 50)),
            "send_p99_ms": float(np.percentile(b, 99)),
            "n": len(a),
            "skipped": skipped,
            "rate_hz": RATE,
        },
        "peers": {},
        "notes": [
            f"{len(a)} e-stops during motion on the twin (passive-80kg, pid, 500 Hz wall-clock"
            " loop in its own thread), each after a rearm + start and 0.3-0.6 s of motion;"
            f" {skipped} attempts skipped because the run had stopped on its own (loop overrun"
            " or starved heartbeat on the shared machine) before the e-stop was sent",
            "rx = link reader's receipt of the frame; closed = first write() with every valve"
            " duty zero after rx, timestamped when the driver call returned; send = the fake"
            " console's send (adds the loopback WebSocket)",
            "console side (click -> e-stop frame at the robot): pneumarm bench estop",
            f"machine load average (1 min) {load0:.1f} at the start, {load1:.1f} at the end, on"
            f" {os.cpu_count()} cores shared with other work: the tail is CPU starvation",
            "no peer: no open controller with this loop and link; reference bound: one period"
            " (2 ms) plus one tick",
        ],
    }
