"""Helpers of the controller link tests: an agent on a FakeArm (cheap physics, recorded valve
writes) talking to controller.link.testing.FakeServer, job / command builders, bounded waits."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from controller.control.base import Controller
from controller.link.agent import Agent
from controller.link.config import LinkConfig
from controller.link.testing import ROBOT, TOKEN, AgentThread, command_message, job_message
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientProfile
from controller.protocol import Capabilities, Message
from controller.runtime.clock import WallClock
from controller.runtime.config import RuntimeConfig
from controller.runtime.loop import Runtime
from controller.runtime.spool import Spool
from controller.runtime.testing import Q_REST, FakeArm, ProportionalController

D = math.radians
MODEL = default_robot()
WAIT = 15.0  # s: generous bound for "eventually" on a loaded shared 2-core machine
RATE = 200.0

MACHINE_ENVELOPE = {
    "shoulder_min": D(-110.0), "shoulder_max": D(90.0),
    "elbow_min": 0.0, "elbow_max": D(160.0), "max_ee_speed": 0.1,
}  # fmt: skip


def step_spec(seconds: float = 30.0, dq_deg: float = 8.0) -> dict[str, Any]:
    """A slow joint-space min-jerk move from the FakeArm's rest posture."""
    q0 = [Q_REST[0], Q_REST[1]]
    return {
        "path": {
            "kind": "joint_min_jerk",
            "start": q0,
            "target": [q0[0] + D(dq_deg), q0[1] + D(dq_deg)],
            "duration": seconds,
        },
        "timing": {},
    }


def wait_until(pred: Callable[[], Any], timeout: float = WAIT, what: str = "") -> Any:
    """Poll ``pred`` until truthy (the bound is generous; it is not a timing assertion)."""
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what or pred}")
        time.sleep(0.01)


def _factory(name: str, model: RobotModel, profile: PatientProfile | None) -> Controller:
    return ProportionalController()


class Robot:
    """An agent (FakeArm, proportional controller for every name) in its own thread."""

    def __init__(
        self, url: str, spool: Path, token: str = TOKEN, stop_grace: float = 3.0, **link: Any
    ) -> None:
        self.arm = FakeArm(q0=Q_REST)
        self.rt = Runtime(
            self.arm, MODEL, _factory, config=RuntimeConfig(rate_hz=RATE), clock=WallClock()
        )
        link.setdefault("backoff_initial", 0.05)
        link.setdefault("backoff_max", 0.3)
        link.setdefault("link_timeout", 0.5)
        link.setdefault("open_timeout", 2.0)
        self.config = LinkConfig(server=url, robot_id=ROBOT, token=token, **link)
        caps = Capabilities(hardware="sim", has_pressure_sensors=True, control_rate_hz=RATE,
                            controllers=("pid",), modes=("passive",))  # fmt: skip
        self.spool = Spool(spool)
        self.agent = Agent(self.rt, self.spool, self.config, caps, stop_grace=stop_grace)
        self.thread = AgentThread(self.agent)

    def start(self) -> Robot:
        self.thread.start()
        return self

    def stop(self) -> int | None:
        return self.thread.stop()

    @property
    def state(self) -> str:
        return self.rt.state.value

    def last_duty(self) -> np.ndarray:
        return self.arm.writes[-1][1]


def job(i: int, job_id: str = "job-1", session: str = "sess-1", **kw: Any) -> Message:
    kw.setdefault("envelope", MACHINE_ENVELOPE)
    spec = kw.pop("trajectory", None) or step_spec()
    return job_message(i, job_id, session, spec, **kw)


def cmd(kind: str, session: str | None = "sess-1", **kw: Any) -> Callable[[int], Message]:
    return lambda i: command_message(i, kind, session, **kw)


def ensure_running(srv: Any, robot: Robot, session: str = "sess-1") -> None:
    """Re-arm and start after a stop (a loaded machine can starve the link for > 200 ms)."""
    if robot.state in ("holding", "estopped"):
        assert srv.call(cmd("rearm", session)).type == "ack"
    if robot.state == "armed":
        assert srv.call(cmd("start", session)).type == "ack"
    wait_until(lambda: robot.state == "running", what="running")


def cut_and_stop(srv: Any, robot: Robot, cut: Callable[[], None], session: str = "sess-1") -> Any:
    """Run a while, then ``cut()`` the link while the robot is running; returns the runtime's
    protective-stop transition that followed. A stop before the cut (the loaded machine
    starved a heartbeat) is re-armed and the cut tried again."""
    from controller.runtime.states import State

    for _ in range(5):
        ensure_running(srv, robot, session)
        n = len(robot.arm.writes)
        wait_until(lambda k=n: len(robot.arm.writes) > k + 50, what="running a while")
        t_cut = robot.rt.now()
        if robot.state != "running":
            continue
        cut()
        wait_until(lambda: robot.state == "holding", what="protective stop after the cut")
        trs = [t for t in robot.rt.sm.history if t.target is State.HOLDING and t.t >= t_cut]
        assert trs, "the robot stopped before the cut"
        return trs[0]
    raise AssertionError("the robot never kept running long enough to cut its link")


def start_session(srv: Any, robot: Robot, job_id: str = "job-1", session: str = "sess-1") -> None:
    """Job + arm + start through the fake server; waits until the robot runs."""
    srv.run(srv.server.connected.wait(), WAIT)
    wait_until(lambda: robot.agent.last_heartbeat is not None, what="first heartbeat")
    ans = srv.call(lambda i: job(i, job_id, session))
    assert ans.type == "ack", ans
    for c in ("arm", "start"):
        ans = srv.call(cmd(c, session))
        assert ans.type == "ack", (c, ans)
    wait_until(lambda: robot.state == "running", what="running")
