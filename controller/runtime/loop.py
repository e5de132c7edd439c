"""The controller runtime: state machine + fixed-rate loop (>= 200 Hz, default 500 Hz).

One :meth:`Runtime.tick`: **read** (``hardware.read``) -> **estimate** (alpha-beta filter) ->
**control** (the state's ``during`` action: the reference + controller in Running / Paused,
valves closed in Idle / Armed, the stop policy in Holding / EStopped) -> **safety** (every rule;
a high / medium breach in Armed / Running / Paused fires ``protective_stop`` and the stop command
replaces the controller's on THIS tick) -> **write** -> the telemetry record to the sink. Any
exception from the hardware moves to Fault (deactivated); docs/safety.md has the whole policy.

Link inputs (:meth:`Runtime.command`, :meth:`Runtime.submit`, :meth:`Runtime.heartbeat`) may come
from another thread: they take the runtime's lock, which a tick holds from read to write; an
e-stop also raises a lock-free flag that a tick in progress honours right before it writes.
Refused commands are answered with an :class:`Ack` that says why, never an exception.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Container

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller
from controller.control.valves import couple_to_duty
from controller.hardware.interface import (
    HardwareFault,
    HardwareInterface,
    SensorReading,
    ValveCommand,
)
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope
from controller.runtime.clock import Clock, SimClock, TimingStats, run_fixed_rate
from controller.runtime.config import Ack, ControllerFactory, RuntimeConfig, RuntimeEvent
from controller.runtime.estimator import AlphaBetaEstimator
from controller.runtime.job import Job, JobBook, JobRejected, ValidatedJob, admit, job_reference
from controller.runtime.modes import JobReference, RefPoint
from controller.runtime.safety import (
    AlarmFilter,
    Breach,
    SafetyContext,
    SafetyLimits,
    SafetySupervisor,
    limits_for,
)
from controller.runtime.states import (
    Command,
    State,
    StateActions,
    StateMachine,
    Transition,
    TransitionError,
)
from controller.runtime.stop import StopPolicy
from controller.runtime.telemetry import TelemetryRecord, TelemetrySink

__all__ = ["Ack", "ControllerFactory", "Runtime", "RuntimeConfig", "RuntimeEvent"]

FloatArray = npt.NDArray[np.float64]

_SENSOR_RULES = frozenset({"sensor_nonfinite", "sensor_range", "sensor_jump", "sensor_stale"})
_ARMABLE = frozenset({State.ARMED, State.RUNNING, State.PAUSED})


class Runtime:
    """One robot's controller runtime. See the module docstring."""

    def __init__(
        self,
        hardware: HardwareInterface,
        model: RobotModel,
        controllers: ControllerFactory,
        *,
        config: RuntimeConfig | None = None,
        controller_names: Container[str] | None = None,
        clock: Clock | None = None,
        sink: TelemetrySink | None = None,
        on_event: Callable[[RuntimeEvent], None] | None = None,
    ) -> None:
        self.hw = hardware
        self.model = model
        self.config = cfg = config or RuntimeConfig()
        self.dt = 1.0 / cfg.rate_hz
        self.clock: Clock = clock or SimClock()
        self._epoch = self.clock.now()
        self._factory = controllers
        self._names = controller_names
        self.sink = sink
        self.on_event = on_event
        self.estimator = AlphaBetaEstimator(cfg.estimator)
        self.supervisor = SafetySupervisor(cfg.safety, self._limits(None))
        self.stop_policy = StopPolicy(cfg.stop)
        self.book = JobBook(max_age=cfg.job_max_age)
        self.stats = TimingStats(self.dt)
        self.record = TelemetryRecord()
        self.job: ValidatedJob | None = None
        self.controller: Controller | None = None
        self.reference: JobReference | None = None
        self._lock = threading.RLock()
        self._estop_pending = False
        self._estop_latched = False
        self._complete_pending = False
        self._ctrl_error = ""
        self._t = 0.0
        self._seq = 0
        self._ticked = False
        self._last_hb: float | None = None
        self._prev_reading_t: float | None = None
        self._paused_at = 0.0
        self._frozen = RefPoint()
        self._ref: RefPoint | None = None
        self._u = np.full(4, np.nan)
        self._duty = np.zeros(8)
        self._ctx = SafetyContext(dt=self.dt, period_s=self.dt)
        self._ctx.duty = self._duty
        self._alarms: frozenset[str] = frozenset()
        self._alarm_filter = AlarmFilter()
        S = State
        self.sm = StateMachine(
            {
                S.IDLE: StateActions(entry=self._enter_idle, during=self._during_closed),
                S.ARMED: StateActions(entry=self._enter_armed, during=self._during_closed),
                S.RUNNING: StateActions(entry=self._enter_running, during=self._during_run),
                S.PAUSED: StateActions(entry=self._enter_paused, during=self._during_run),
                S.HOLDING: StateActions(entry=self._enter_stop, during=self._during_stop),
                S.ESTOPPED: StateActions(entry=self._enter_stop, during=self._during_stop),
                S.FAULT: StateActions(entry=self._enter_fault, during=self._during_closed),
            },
            guard=self._guard,
            on_transition=self._on_transition,
        )

    # ------------------------------------------------------------------ lifecycle

    @property
    def state(self) -> State:
        return self.sm.state

    @property
    def t(self) -> float:
        """Session time of the last tick, s."""
        return self._t

    def now(self) -> float:
        """Session time from the clock, s."""
        return self.clock.now() - self._epoch

    def activate(self) -> Ack:
        """configure() + activate() the hardware; a HardwareFault leads to Fault."""
        with self._lock:
            try:
                self.hw.configure()
                self.hw.activate()
            except HardwareFault as exc:
                self._fault(exc)
                return Ack(False, "activate", self.state, f"hardware fault: {exc}")
            return Ack(True, "activate", self.state)

    def shutdown(self) -> None:
        """Close every valve and deactivate the hardware (safe to call twice)."""
        with self._lock, contextlib.suppress(HardwareFault):
            self.hw.deactivate()

    # ------------------------------------------------------------------ link inputs

    def heartbeat(self, t: float | None = None) -> None:
        """The link is alive at session time ``t`` (default: now)."""
        self._last_hb = self.now() if t is None else t

    def submit(self, job: Job) -> Ack:
        """Validate and load a job (Idle only). It never starts motion: arm + start do."""
        with self._lock:
            st = self.state
            if st is not State.IDLE:
                return Ack(False, "submit", st, f"jobs are accepted only in idle, not {st.value}")
            try:
                vj, ctrl = admit(
                    job,
                    self.model,
                    self.book,
                    self._t if self._ticked else self.now(),
                    self._factory,
                    machine_margin=self.config.machine_margin,
                    controllers=self._names,
                    rate_hz=self.config.rate_hz,
                )
            except JobRejected as exc:
                self._emit("job", str(exc))
                return Ack(False, "submit", st, str(exc))
            self.book.remember(job.job_id)
            self.job, self.controller = vj, ctrl
            self.supervisor.set_limits(self._limits(vj))
            self._emit("job", f"job {job.job_id!r} loaded ({job.mode}, {job.controller})")
            return Ack(True, "submit", st, f"job {job.job_id!r} loaded")

    def command(self, command: Command | str, reason: str = "") -> Ack:
        """Execute a named command (arm, start, pause, resume, stop, estop, rearm, reset, ...).

        Refused commands return ``Ack(accepted=False, message=why)``; the state is unchanged.
        """
        name = str(command)
        if name == Command.ESTOP.value:
            self._estop_pending = True  # honoured by a tick in progress before it writes
        with self._lock:
            try:
                cmd = Command(name)
            except ValueError:
                return Ack(False, name, self.state, self.sm.refusal(name) or "unknown command")
            if cmd is Command.ESTOP:
                return self._estop(reason or "e-stop command")
            if cmd is Command.RESET and self.state is State.FAULT:
                why = self.sm.refusal(cmd)
                if why is None:
                    try:
                        self.hw.configure()
                        self.hw.activate()
                    except HardwareFault as exc:
                        return Ack(False, name, self.state, f"hardware did not come back: {exc}")
            src = self.state
            try:
                self.sm.fire(cmd, self._t, reason)
            except TransitionError as exc:
                return Ack(False, name, self.state, exc.reason)
            if cmd is Command.RESET and src is State.FAULT and self._estop_latched:
                # an e-stop was pressed while in Fault: leaving Fault lands in EStopped
                self.sm.fire(Command.ESTOP, self._t, "e-stop latched during fault")
            elif cmd in (Command.REARM, Command.RESET) and src is State.ESTOPPED:
                self._estop_latched = False
            return Ack(True, name, self.state)

    def _estop(self, reason: str) -> Ack:
        self._estop_latched = True
        self._estop_pending = False
        self.sm.fire(Command.ESTOP, self._t, reason)
        return Ack(True, Command.ESTOP.value, self.state, reason)

    # ------------------------------------------------------------------ guards and actions

    def _guard(self, state: State, command: Command) -> str | None:
        if command in (Command.ARM, Command.START, Command.RESUME, Command.REARM):
            if self.job is None:
                return "no job loaded (submit a job; after a stop without one, use reset)"
            if not self._ticked:
                return "no sensor reading yet"
            stopping = self.supervisor.stopping()
            if stopping:
                return "safety breach active: " + "; ".join(b.message for b in stopping)
        return None

    def _on_transition(self, tr: Transition) -> None:
        self._emit(
            "transition",
            f"{tr.source.value} -> {tr.target.value} ({tr.command.value})"
            + (f": {tr.reason}" if tr.reason else ""),
        )

    def _enter_idle(self, tr: Transition) -> None:
        self.job = None
        self.controller = None
        self.reference = None
        self._ref = None
        self.supervisor.set_limits(self._limits(None))

    def _enter_armed(self, tr: Transition) -> None:
        self._alarm_filter.forget()  # the next stop names its cause, whatever came before

    def _enter_running(self, tr: Transition) -> None:
        if tr.source is State.PAUSED and self.reference is not None:
            self.reference.shift(self._t - self._paused_at)
            return
        vj = self.job
        ctrl = self.controller
        assert vj is not None and ctrl is not None  # guaranteed by the guard
        q = self.estimator.q.copy()
        m = self.model
        self.reference = job_reference(vj, q, self._t, m.l1, m.l2, self.config.approach_min_time)
        ctrl.reset(q)
        self.supervisor.reset_timers()
        self._alarm_filter.forget()

    def _enter_paused(self, tr: Transition) -> None:
        self._paused_at = self._t
        f = self._frozen
        if self._ref is not None:
            f.q[:] = self._ref.q
            f.stiffness = self._ref.stiffness
        else:
            f.q[:] = self.estimator.q
        f.qd.fill(0.0)
        f.qdd.fill(0.0)

    def _enter_stop(self, tr: Transition) -> None:
        self.stop_policy.begin(self._t)

    def _enter_fault(self, tr: Transition) -> None:
        with contextlib.suppress(Exception):
            self.hw.deactivate()
        self.estimator.reset(None)

    def _fault(self, exc: BaseException) -> None:
        kind = "" if isinstance(exc, HardwareFault) else f"{type(exc).__name__}: "
        self.sm.fire(Command.FAULT, self._t, f"hardware fault: {kind}{exc}")

    # ------------------------------------------------------------------ during actions

    def _during_closed(self) -> FloatArray:
        self._u.fill(np.nan)
        self._duty.fill(0.0)
        return self._duty

    def _during_stop(self) -> FloatArray:
        self._u.fill(np.nan)
        sensors_ok = not (_SENSOR_RULES & self._alarms)
        qd = self.estimator.qd
        out = self.stop_policy.duty(self._t, (float(qd[0]), float(qd[1])), sensors_ok)
        self._duty[:] = out
        return self._duty

    def _during_run(self) -> FloatArray:
        ctrl, ref_gen = self.controller, self.reference
        assert ctrl is not None and ref_gen is not None
        q, qd = self.estimator.q, self.estimator.qd
        if self.state is State.PAUSED:
            r = self._frozen
        else:
            r = ref_gen.update(self._t, q, qd)
            if r.done and not ref_gen.in_approach:
                self._complete_pending = True
        self._ref = r
        p = self._reading_pressure
        inp = ControlInput(self._t, self.dt, r.q, r.qd, r.qdd, q, qd, p, r.stiffness)
        try:
            self._u[...] = ctrl.update(inp)
        except Exception as exc:  # a controller bug must not take the loop down
            self._u.fill(np.nan)  # closes the valves; a protective stop follows this tick
            self._ctrl_error = f"controller {type(exc).__name__}: {exc}"
        couple_to_duty(self._u, out=self._duty)
        return self._duty

    # ------------------------------------------------------------------ the tick

    _reading_pressure: FloatArray | None = None

    def tick(
        self, t: float | None = None, period_s: float | None = None, compute_s: float | None = None
    ) -> TelemetryRecord:
        """One loop cycle at session time ``t`` (default: now). ``period_s`` / ``compute_s``
        (time since the previous tick's start, the previous tick's compute time) feed the
        loop-overrun rule; :meth:`run` supplies them."""
        with self._lock:
            c0 = time.perf_counter()
            t = self.now() if t is None else t
            self._t = t
            self._seq += 1
            ctx = self._ctx
            ctx.period_s = self.dt if period_s is None else period_s
            ctx.compute_s = 0.0 if compute_s is None else compute_s
            if self.state is State.FAULT:
                return self._closed_tick(t)
            try:
                reading = self.hw.read(t, self.dt)
            except Exception as exc:  # any driver error is a hardware fault
                self._fault(exc)
                return self._closed_tick(t)
            duty = self.process(reading)
            try:
                self.hw.write(t, self.dt, ValveCommand(duty.copy()))
            except Exception as exc:  # any driver error is a hardware fault
                self._fault(exc)
                self.record.duty.fill(0.0)
            self.record.compute_s = time.perf_counter() - c0
            self._publish()
            return self.record

    def step(self, t: float, reading: SensorReading) -> FloatArray:
        """One tick's computation without hardware I/O (benchmarks, replays): estimate ->
        control -> safety -> valve mapping -> telemetry record for ``reading`` at time t.
        Returns the duties (8,) that :meth:`tick` would write (owned by the runtime)."""
        with self._lock:
            self._t = t
            self._seq += 1
            return self.process(reading)

    def process(self, reading: SensorReading) -> FloatArray:
        """estimate -> control -> safety -> valve mapping -> telemetry record, for one sample
        at the current tick time (no hardware I/O). Returns the duties (8,) to write; owned by
        the runtime."""
        t = self._t
        reading_t = reading.t
        # estimate
        prev = self._prev_reading_t
        dtm = reading_t - prev if prev is not None and reading_t > prev else self.dt
        self._prev_reading_t = reading_t
        qh, qdh = self.estimator.update(reading.q, dtm)
        self._reading_pressure = reading.pressure
        self._ticked = True
        # control
        ran = self.sm.state
        self.sm.during()
        duty = self._duty
        # safety
        ctx = self._ctx
        motion = self.sm.state in (State.RUNNING, State.PAUSED)
        r = self._ref if motion else None
        ctx.load(t, motion, reading, qh, qdh, None if r is None else r.q, self._u, self._last_hb)
        sup = self.supervisor
        breaches = sup.evaluate(ctx)
        if breaches:
            self._alarm(breaches)
        elif self._alarms:
            self._alarms = frozenset()
            self._alarm_filter.new(self._t, ())
        if sup.stop and self.sm.state in _ARMABLE:
            msg = "; ".join(b.message for b in breaches if b.stops)
            self.sm.fire(Command.PROTECTIVE_STOP, t, msg)
        if self._ctrl_error:
            if self.sm.state in _ARMABLE:
                self.sm.fire(Command.PROTECTIVE_STOP, t, self._ctrl_error)
            self._ctrl_error = ""
        if self._estop_pending:
            self._estop("e-stop command (during a tick)")
        elif self._complete_pending and self.sm.state is State.RUNNING:
            self.sm.fire(Command.COMPLETE, t, "job finished")
        self._complete_pending = False
        if self.sm.state is not ran:
            # a stop (or e-stop, or the end of the job) on this tick: the new state's command
            # replaces the one computed above, before anything is written
            self.sm.during()
            if ctx.pressure is not None:
                self.supervisor.limit_supply(ctx)
        # telemetry record (copied in place: no allocation)
        q_ref = None if r is None else r.q
        self.record.fill(t, self._seq, q_ref, qh, qdh, reading, duty, self._u, sup.flags, breaches)
        return duty

    def _closed_tick(self, t: float) -> TelemetryRecord:
        self._u.fill(np.nan)
        self._duty.fill(0.0)
        self.record.clear(t, self._seq)
        self._publish()
        return self.record

    def _publish(self) -> None:
        rec = self.record
        st = self.sm.state
        rec.state = st.value
        vj = self.job
        rec.mode = "" if vj is None else str(vj.job.mode)
        rec.job_id = "" if vj is None else vj.job_id
        if st in (State.HOLDING, State.ESTOPPED):
            rec.phase = self.stop_policy.phase.value
        elif st in (State.RUNNING, State.PAUSED) and self.reference is not None:
            rec.phase = self.reference.phase
        else:
            rec.phase = ""
        if self.sink is not None:
            self.sink(rec)

    def _alarm(self, breaches: tuple[Breach, ...]) -> None:
        self._alarms = frozenset(b.rule for b in breaches)
        for b in self._alarm_filter.new(self._t, breaches):
            if self.on_event is not None:
                ev = RuntimeEvent(self._t, "alarm", b.message, self.state, b.severity.value, b.rule)
                self.on_event(ev)

    def _emit(self, kind: str, message: str) -> None:
        if self.on_event is not None:
            self.on_event(RuntimeEvent(self._t, kind, message, self.state))

    def _limits(self, vj: ValidatedJob | None) -> SafetyLimits:
        m = self.model
        if vj is None:
            return limits_for(m, PatientEnvelope.machine(m), m.max_joint_speed, m.max_ee_speed)
        return limits_for(m, vj.job.envelope, vj.max_joint_speed, vj.max_ee_speed)

    # ------------------------------------------------------------------ the loop

    def run(
        self,
        duration: float | None = None,
        ticks: int | None = None,
        until: Callable[[Runtime], bool] | None = None,
    ) -> TimingStats:
        """Tick at the fixed rate until ``duration`` s, ``ticks`` ticks or ``until(self)``
        (see :func:`controller.runtime.clock.run_fixed_rate`). Returns :attr:`stats`."""
        if duration is None and ticks is None and until is None:
            raise ValueError("run() needs duration, ticks or until")
        n_max = ticks
        if duration is not None:
            n_dur = round(duration / self.dt)
            n_max = n_dur if n_max is None else min(n_max, n_dur)
        epoch = self._epoch

        def body(start: float, period: float, last_compute: float) -> bool:
            self.tick(start - epoch, period, last_compute)
            return until is not None and until(self)

        # continue after the last tick (a second run() must not repeat a tick time)
        first = self.clock.now()
        if self._seq > 0:
            first = max(first, epoch + self._t + self.dt)
        run_fixed_rate(self.clock, self.dt, body, self.stats, n_max, first=first)
        return self.stats
