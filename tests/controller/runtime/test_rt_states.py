"""The state machine: every (state, command) pair, entry/exit order, stop-state rules."""

from __future__ import annotations

import itertools

import pytest

from controller.runtime.states import (
    MOTION_STATES,
    STOP_STATES,
    TRANSITIONS,
    Command,
    State,
    StateActions,
    StateMachine,
    Transition,
    TransitionError,
)

S, C = State, Command

EXPECTED = {
    (S.IDLE, C.ARM): S.ARMED,
    (S.ARMED, C.START): S.RUNNING,
    (S.ARMED, C.STOP): S.IDLE,
    (S.ARMED, C.PROTECTIVE_STOP): S.HOLDING,
    (S.RUNNING, C.PAUSE): S.PAUSED,
    (S.RUNNING, C.STOP): S.IDLE,
    (S.RUNNING, C.COMPLETE): S.IDLE,
    (S.RUNNING, C.PROTECTIVE_STOP): S.HOLDING,
    (S.PAUSED, C.RESUME): S.RUNNING,
    (S.PAUSED, C.STOP): S.IDLE,
    (S.PAUSED, C.PROTECTIVE_STOP): S.HOLDING,
    (S.HOLDING, C.REARM): S.ARMED,
    (S.HOLDING, C.RESET): S.IDLE,
    (S.ESTOPPED, C.REARM): S.ARMED,
    (S.ESTOPPED, C.RESET): S.IDLE,
    (S.FAULT, C.RESET): S.IDLE,
    **{(s, C.ESTOP): S.ESTOPPED for s in State if s is not S.FAULT},
    (S.FAULT, C.ESTOP): S.FAULT,
    **{(s, C.FAULT): S.FAULT for s in State},
}


def test_the_table_is_exactly_the_documented_one() -> None:
    assert dict(TRANSITIONS) == EXPECTED


@pytest.mark.parametrize(("state", "command"), list(itertools.product(State, Command)))
def test_every_pair_is_accepted_or_rejected_with_a_reason(state: State, command: Command) -> None:
    sm = StateMachine(initial=state)
    target = EXPECTED.get((state, command))
    if target is None:
        with pytest.raises(TransitionError) as info:
            sm.fire(command)
        err = info.value
        assert err.state is state and sm.state is state  # unchanged
        assert state.value in str(err) and command.value in str(err)
        assert err.reason
        assert isinstance(err, ValueError)
    else:
        tr = sm.fire(command, t=1.5, reason="r")
        assert sm.state is target
        assert tr == Transition(1.5, state, command, target, "r")


def test_estop_is_accepted_in_every_state() -> None:
    for s in State:
        sm = StateMachine(initial=s)
        sm.fire(C.ESTOP)
        assert sm.state in (S.ESTOPPED, S.FAULT)


@pytest.mark.parametrize("stop", sorted(STOP_STATES))
def test_no_way_from_a_stop_state_to_motion_without_rearm(stop: State) -> None:
    for cmd in Command:
        target = TRANSITIONS.get((stop, cmd))
        if target in (S.ARMED, S.RUNNING, S.PAUSED):
            assert cmd is C.REARM
    # and nothing reaches Running except start (from Armed) and resume (from Paused)
    to_running = {k for k, v in TRANSITIONS.items() if v in MOTION_STATES}
    assert to_running == {(S.ARMED, C.START), (S.RUNNING, C.PAUSE), (S.PAUSED, C.RESUME)}


def test_unknown_command_is_rejected_not_crashing() -> None:
    sm = StateMachine()
    with pytest.raises(TransitionError, match="unknown command"):
        sm.fire("jump")
    assert sm.refusal("jump") is not None
    assert sm.state is S.IDLE


def test_entry_exit_order_and_self_transition() -> None:
    log: list[str] = []

    def acts(name: str) -> StateActions:
        return StateActions(
            entry=lambda tr: log.append(f"enter {name} via {tr.command.value}"),
            during=lambda: log.append(f"during {name}") or name,
            exit=lambda tr: log.append(f"exit {name}"),
        )

    sm = StateMachine({s: acts(s.value) for s in State})
    assert sm.during() == "idle"
    sm.fire(C.ARM)
    sm.fire(C.ESTOP)
    sm.fire(C.ESTOP)  # self-transition: acknowledged, no exit/entry
    assert log == [
        "during idle",
        "exit idle",
        "enter armed via arm",
        "exit armed",
        "enter estopped via estop",
    ]
    assert [t.command for t in sm.history] == [C.ARM, C.ESTOP, C.ESTOP]


def test_guard_refuses_with_its_reason_and_leaves_state() -> None:
    sm = StateMachine(guard=lambda s, c: "no job loaded" if c is C.ARM else None)
    with pytest.raises(TransitionError, match="no job loaded"):
        sm.fire(C.ARM)
    assert sm.state is S.IDLE and not sm.allowed(C.ARM)
    assert sm.allowed(C.ESTOP)


def test_on_transition_hook_sees_every_transition() -> None:
    seen: list[Transition] = []
    sm = StateMachine(on_transition=seen.append)
    sm.fire(C.ARM)
    sm.fire(C.STOP)
    assert [(t.source, t.target) for t in seen] == [(S.IDLE, S.ARMED), (S.ARMED, S.IDLE)]
