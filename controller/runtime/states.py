"""The controller's state machine: states with entry / during / exit actions and named
transitions from one fixed table (after CORC's state machine and ros2_control's lifecycle).

States::

    Idle      no motion; valves closed (the arm is held by its air). Jobs are submitted here.
    Armed     a job is loaded and the therapist armed the robot; valves still closed.
    Running   the loop follows the job's reference (after a safe approach from where the arm is).
    Paused    the reference is frozen where it was; the controller holds the arm there.
    Holding   protective stop: valves closed, then a controlled vent (docs/safety.md).
    EStopped  emergency stop: the same stop path with priority over everything.
    Fault     a hardware exception: the hardware is deactivated (every valve closed).

Rules that the table enforces (clinical.md section 4, RVD #643):

- nothing leaves Holding / EStopped / Fault towards Armed or Running except the explicit
  ``rearm`` (Holding, EStopped) or ``reset`` (back to Idle) command;
- nothing starts motion by itself: Running is reached only by ``start`` from Armed or ``resume``
  from Paused, and a new job enters in Idle;
- ``estop`` is accepted in every state.

Illegal commands raise :class:`TransitionError` (a ValueError that names the current state, the
command and why it is refused); the machine is left unchanged.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum

__all__ = [
    "MOTION_STATES",
    "STOP_STATES",
    "TRANSITIONS",
    "Command",
    "State",
    "StateActions",
    "StateMachine",
    "Transition",
    "TransitionError",
]


class State(StrEnum):
    IDLE = "idle"
    ARMED = "armed"
    RUNNING = "running"
    PAUSED = "paused"
    HOLDING = "holding"
    ESTOPPED = "estopped"
    FAULT = "fault"


class Command(StrEnum):
    ARM = "arm"
    START = "start"
    PAUSE = "pause"
    RESUME = "resume"
    STOP = "stop"
    ESTOP = "estop"
    PROTECTIVE_STOP = "protective_stop"
    FAULT = "fault"
    REARM = "rearm"
    RESET = "reset"
    COMPLETE = "complete"


#: States in which the controller drives the valves.
MOTION_STATES = frozenset({State.RUNNING, State.PAUSED})
#: States that only an explicit rearm / reset leaves.
STOP_STATES = frozenset({State.HOLDING, State.ESTOPPED, State.FAULT})

_S, _C = State, Command

#: (state, command) -> next state. Anything not in this table is refused.
TRANSITIONS: Mapping[tuple[State, Command], State] = {
    # Idle
    (_S.IDLE, _C.ARM): _S.ARMED,
    # Armed
    (_S.ARMED, _C.START): _S.RUNNING,
    (_S.ARMED, _C.STOP): _S.IDLE,
    (_S.ARMED, _C.PROTECTIVE_STOP): _S.HOLDING,
    # Running
    (_S.RUNNING, _C.PAUSE): _S.PAUSED,
    (_S.RUNNING, _C.STOP): _S.IDLE,
    (_S.RUNNING, _C.COMPLETE): _S.IDLE,
    (_S.RUNNING, _C.PROTECTIVE_STOP): _S.HOLDING,
    # Paused
    (_S.PAUSED, _C.RESUME): _S.RUNNING,
    (_S.PAUSED, _C.STOP): _S.IDLE,
    (_S.PAUSED, _C.PROTECTIVE_STOP): _S.HOLDING,
    # Holding (protective stop): only explicit rearm / reset leave it
    (_S.HOLDING, _C.REARM): _S.ARMED,
    (_S.HOLDING, _C.RESET): _S.IDLE,
    # EStopped
    (_S.ESTOPPED, _C.REARM): _S.ARMED,
    (_S.ESTOPPED, _C.RESET): _S.IDLE,
    # Fault: only reset (after the hardware is re-activated)
    (_S.FAULT, _C.RESET): _S.IDLE,
    # e-stop: every state (Fault is already the de-energised state: acknowledged, stays Fault)
    **{(s, _C.ESTOP): _S.ESTOPPED for s in State if s is not _S.FAULT},
    (_S.FAULT, _C.ESTOP): _S.FAULT,
    # hardware fault: every state
    **{(s, _C.FAULT): _S.FAULT for s in State},
}

_WHY: Mapping[Command, str] = {
    Command.ARM: "arm is accepted only in idle (with a validated job loaded)",
    Command.START: "start is accepted only in armed",
    Command.PAUSE: "pause is accepted only in running",
    Command.RESUME: "resume is accepted only in paused",
    Command.STOP: "stop is accepted only in armed, running or paused",
    Command.PROTECTIVE_STOP: "a protective stop applies only to armed, running or paused",
    Command.REARM: "rearm is accepted only in holding or estopped (after a stop)",
    Command.RESET: "reset is accepted only in holding, estopped or fault",
    Command.COMPLETE: "complete is accepted only in running",
}


class TransitionError(ValueError):
    """A command that the current state refuses. ``state``, ``command`` and ``reason`` say
    which and why; the state machine is unchanged."""

    def __init__(self, state: State, command: Command | str, reason: str) -> None:
        self.state = state
        self.command = command
        self.reason = reason
        super().__init__(f"command {str(command)!r} refused in state {state.value!r}: {reason}")


@dataclass(frozen=True, slots=True)
class Transition:
    """One executed transition (kept in :attr:`StateMachine.history`)."""

    t: float
    source: State
    command: Command
    target: State
    reason: str


EntryExit = Callable[[Transition], None]
Guard = Callable[[State, Command], str | None]


@dataclass(frozen=True, slots=True)
class StateActions:
    """Actions of one state: ``entry``/``exit`` receive the transition, ``during`` runs once per
    tick while the state is active (the runtime uses its return value as the tick's output)."""

    entry: EntryExit | None = None
    during: Callable[[], object] | None = None
    exit: EntryExit | None = None


def _noop_guard(state: State, command: Command) -> str | None:
    return None


class StateMachine:
    """Table-driven state machine.

    ``guard(state, command)`` returns a reason string to refuse an otherwise legal transition
    (for example "no job loaded"), or None. ``on_transition`` is called after every executed
    transition (for events / the link).
    """

    def __init__(
        self,
        actions: Mapping[State, StateActions] | None = None,
        guard: Guard = _noop_guard,
        on_transition: Callable[[Transition], None] | None = None,
        initial: State = State.IDLE,
        history: int = 64,
    ) -> None:
        self._actions = dict(actions or {})
        self._guard = guard
        self._on_transition = on_transition
        self._state = initial
        self.history: deque[Transition] = deque(maxlen=history)

    @property
    def state(self) -> State:
        return self._state

    @staticmethod
    def target(state: State, command: Command) -> State | None:
        """The state ``command`` leads to from ``state``, or None if the table refuses it."""
        return TRANSITIONS.get((state, command))

    def allowed(self, command: Command) -> bool:
        """True if the table and the guard accept ``command`` now."""
        return self.refusal(command) is None

    def refusal(self, command: Command | str) -> str | None:
        """Why ``command`` would be refused now, or None if it would be accepted."""
        try:
            cmd = Command(command)
        except ValueError:
            return f"unknown command (known: {', '.join(c.value for c in Command)})"
        if (self._state, cmd) not in TRANSITIONS:
            return _WHY.get(cmd, "not allowed in this state")
        return self._guard(self._state, cmd)

    def fire(self, command: Command | str, t: float = 0.0, reason: str = "") -> Transition:
        """Execute ``command``: exit action of the old state, entry action of the new one.

        A self-transition (e-stop while e-stopped, fault while faulted) is acknowledged without
        re-running the entry action. Raises :class:`TransitionError` if refused.
        """
        why = self.refusal(command)
        if why is not None:
            raise TransitionError(self._state, command, why)
        cmd = Command(command)
        src = self._state
        dst = TRANSITIONS[(src, cmd)]
        tr = Transition(t, src, cmd, dst, reason)
        if dst is not src:
            acts = self._actions.get(src)
            if acts is not None and acts.exit is not None:
                acts.exit(tr)
            self._state = dst
            acts = self._actions.get(dst)
            if acts is not None and acts.entry is not None:
                acts.entry(tr)
        self.history.append(tr)
        if self._on_transition is not None:
            self._on_transition(tr)
        return tr

    def during(self) -> object:
        """Run the current state's during action; returns its result (None if it has none)."""
        acts = self._actions.get(self._state)
        if acts is None or acts.during is None:
            return None
        return acts.during()
