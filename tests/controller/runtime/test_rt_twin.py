"""The runtime on the digital twin (controller.hardware.sim.SimHardware) with a real controller
from controller.control.make_controller: a job end to end, sensor and device faults, supply
loss, and the protective stop holding then lowering a passive 80 kg patient's arm."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from controller.control import BEST_CONTROLLER, make_controller
from controller.hardware.interface import ValveCommand
from controller.hardware.sim import SimHardware
from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.plant.faults import DeviceLost, SensorDropout, SupplyLoss
from controller.runtime.config import RuntimeConfig
from controller.runtime.job import Job
from controller.runtime.loop import Runtime
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.testing import min_jerk_samples

D = math.radians
MODEL = default_robot()
ENV = PatientEnvelope.machine(MODEL)
PROFILE = PatientProfile(80.0, 0.30, 0.345, ENV)


class RecordingSim(SimHardware):
    """The twin, remembering every command written and the true state after it."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.writes: list[np.ndarray] = []
        self.true_q: list[np.ndarray] = []
        self.true_qd: list[np.ndarray] = []

    def write(self, t: float, dt: float, command: ValveCommand) -> None:
        self.writes.append(command.duty.copy())
        super().write(t, dt, command)
        tr = self.truth()
        self.true_q.append(tr.q)
        self.true_qd.append(tr.qd)


def factory(name: str, model: RobotModel, profile: PatientProfile | None) -> Any:
    return make_controller(name, model, profile)


def rig(seed: int = 1, **sim: Any) -> tuple[Runtime, RecordingSim, list[Any]]:
    hw = RecordingSim(seed=seed, **sim)
    phases: list[Any] = []
    rt = Runtime(
        hw,
        MODEL,
        factory,
        config=RuntimeConfig(safety=SafetyConfig(heartbeat_timeout=None)),
        sink=lambda r: phases.append((r.phase, r.q_ref.copy(), r.q.copy())),
    )
    assert rt.activate().accepted
    rt.run(duration=0.3)  # settle the estimator on the resting arm
    return rt, hw, phases


def start_job(
    rt: Runtime,
    dq: tuple[float, float] = (D(20.0), D(20.0)),
    T: float = 8.0,
    hold: float = 1.0,
    job_id: str = "j",
    controller: str = BEST_CONTROLLER,
) -> None:
    q0 = (float(rt.estimator.q[0]), float(rt.estimator.q[1]))
    ref = min_jerk_samples(q0, (q0[0] + dq[0], q0[1] + dq[1]), T, hold=hold)
    ack = rt.submit(Job(job_id, ref, controller, ENV, profile=PROFILE))
    assert ack.accepted, ack.message
    assert rt.command("arm").accepted and rt.command("start").accepted


def hand_speed(q: np.ndarray, dt: float, filter_time: float | None = 0.05) -> np.ndarray:
    """|d(hand position)/dt| (m/s) from joint angles (N, 2), first-order filtered (None: raw)."""
    l1, l2 = MODEL.l1, MODEL.l2
    x = l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 0] + q[:, 1])
    y = l1 * np.sin(q[:, 0]) + l2 * np.sin(q[:, 0] + q[:, 1])
    v = np.hypot(np.diff(x), np.diff(y)) / dt
    if filter_time is None:
        return v
    a = dt / filter_time
    out = np.empty_like(v)
    f = 0.0
    for k, vk in enumerate(v):
        f += a * (vk - f)
        out[k] = f
    return out


@pytest.mark.parametrize(
    ("controller", "seed"),
    [("paper-fuzzy", 1), (BEST_CONTROLLER, 1), (BEST_CONTROLLER, 2), (BEST_CONTROLLER, 5)],
)
def test_a_passive_job_runs_to_completion_on_the_twin(controller: str, seed: int) -> None:
    """Seeds 1 and 5 used to stick, then lurch at twice the reference's hand speed (stick-slip
    against the muscles' hysteresis and the joint friction) until the supervisor's ee_speed
    rule stopped the job; the rate form's velocity damping (rate_damping) keeps the TRUE hand
    speed within 2x the reference's peak."""
    rt, hw, rec = rig(seed)
    start_job(rt, controller=controller)
    k0 = len(hw.true_q)
    rt.run(duration=15.0, until=lambda r: r.state is not State.RUNNING)
    assert rt.state is State.IDLE, [t.reason for t in rt.sm.history]
    err = max(np.abs(qr - q).max() for ph, qr, q in rec if ph == "job")
    assert err < SafetyConfig().tracking_error_bound
    assert {"approach", "job"} <= {ph for ph, _, _ in rec}
    q_ref = np.array([qr for ph, qr, _ in rec if ph == "job"])
    ref_peak = hand_speed(q_ref, rt.dt, None).max()
    true_peak = hand_speed(np.array(hw.true_q[k0:]), rt.dt).max()
    if controller == BEST_CONTROLLER:
        assert true_peak < 2.0 * ref_peak, (true_peak, ref_peak)


def test_sensor_dropout_stops_on_the_same_tick() -> None:
    rt, hw, _ = rig()
    start_job(rt)
    rt.run(duration=3.0)
    assert rt.state is State.RUNNING
    hw.inject(SensorDropout(joint=1, at=rt.t + 0.05))
    for _ in range(100):
        rt.tick(rt.t + rt.dt)
        if rt.state is not State.RUNNING:
            break
    assert rt.state is State.HOLDING
    assert "sensor_range" in {b.rule for b in rt.supervisor.breaches}
    assert hw.writes[-2].any()  # the controller was driving the valves on the tick before
    np.testing.assert_array_equal(hw.writes[-1], np.zeros(8))


def test_device_lost_moves_to_fault_and_deactivates() -> None:
    rt, hw, _ = rig()
    start_job(rt)
    rt.run(duration=1.0)
    hw.inject(DeviceLost(at=rt.t + 0.01))
    rt.run(duration=0.05)
    assert rt.state is State.FAULT
    assert "DAQ device lost" in rt.sm.history[-1].reason
    n = len(hw.writes)
    rt.run(duration=0.1)
    assert len(hw.writes) == n  # no more I/O


def test_supply_loss_with_a_supply_sensor_stops() -> None:
    rt, hw, _ = rig(supply_sensor=True)
    start_job(rt)
    rt.run(duration=1.0)
    hw.inject(SupplyLoss(at=rt.t))
    rt.run(duration=3.0, until=lambda r: r.state is not State.RUNNING)
    assert rt.state is State.HOLDING
    assert "supply_pressure" in {b.rule for b in rt.supervisor.breaches}


@pytest.mark.slow
def test_protective_stop_holds_then_lowers_the_arm_without_a_drop_and_rearm_restarts() -> None:
    rt, hw, _ = rig()
    start_job(rt, dq=(D(15.0), D(25.0)), T=8.0, hold=30.0)
    rt.run(duration=9.5)  # raised: shoulder ~ -45 deg, elbow ~ 80 deg, a passive 80 kg arm
    assert rt.state is State.RUNNING
    assert rt.command("protective_stop").accepted
    k0 = len(hw.writes)
    q_stop = hw.truth().q
    cfg = rt.config.stop
    rt.run(duration=cfg.hold_time + cfg.vent_ramp_time + 15.0)
    q = np.array(hw.true_q[k0:])
    qd = np.array(hw.true_qd[k0:])
    n_hold = int(cfg.hold_time / rt.dt) - 5
    assert np.abs(q[:n_hold] - q_stop).max() < D(1.5)  # held where it stopped
    assert not np.array(hw.writes[k0:])[:, 0::2].any()  # never a supply valve
    assert q[-1, 1] < q_stop[1] - D(30.0)  # the forearm came down...
    assert np.abs(qd).max() < 2.0 * cfg.vent_pause_speed  # ...without a drop
    assert np.abs(qd[-100:]).max() < cfg.vent_resume_speed  # and creeps to rest
    assert rt.state is State.HOLDING  # nothing restarted by itself
    # re-arm: the job restarts with an approach from where the arm now is
    assert rt.command("rearm").accepted and rt.command("start").accepted
    rt.tick(rt.t + rt.dt)
    np.testing.assert_allclose(rt.record.q_ref, rt.estimator.q, atol=D(0.5))
    assert rt.reference is not None and rt.reference.phase == "approach"


def test_active_assistive_on_a_passive_patient_is_carried_through_by_assistance() -> None:
    from controller.runtime.modes import AssistiveMode, ModeConfig, TherapyMode

    rt, _hw, _ = rig()
    q0 = (float(rt.estimator.q[0]), float(rt.estimator.q[1]))
    ref = min_jerk_samples(q0, (q0[0] + D(15.0), q0[1] + D(20.0)), 6.0)
    job = Job(
        "a",
        ref,
        BEST_CONTROLLER,
        ENV,
        mode=TherapyMode.ACTIVE_ASSISTIVE,
        profile=PROFILE,
        stiffness=0.3,
        mode_config=ModeConfig(stall_timeout=1.0),
    )
    assert rt.submit(job).accepted
    assert rt.command("arm").accepted and rt.command("start").accepted
    flags: list[bool] = []

    def watch(r: Any) -> None:
        ref_gen = rt.reference
        if ref_gen is not None and isinstance(ref_gen.mode, AssistiveMode):
            flags.append(ref_gen.mode.assisting)

    rt.sink = watch
    rt.run(duration=30.0, until=lambda r: r.state is not State.RUNNING)
    assert rt.state is State.IDLE and rt.sm.history[-1].reason == "job finished"
    episodes = sum(1 for a, b in itertools.pairwise(flags) if b and not a)
    assert episodes >= 2  # the patient does nothing: the robot assisted, step by step
