"""The session state machine (pure): every allowed and every rejected transition."""

from __future__ import annotations

import pytest

from backend.sessions.state import (
    TERMINAL,
    TRANSITIONS,
    IllegalTransitionError,
    SessionAction,
    SessionStatus,
    allowed_actions,
    next_state,
)

S, A = SessionStatus, SessionAction

EXPECTED = {
    (S.PLANNED, A.START): S.RUNNING,
    (S.PLANNED, A.ABORT): S.ABORTED,
    (S.RUNNING, A.PAUSE): S.PAUSED,
    (S.RUNNING, A.COMPLETE): S.COMPLETED,
    (S.RUNNING, A.STOP): S.STOPPED,
    (S.RUNNING, A.ESTOP): S.STOPPED,
    (S.RUNNING, A.ABORT): S.ABORTED,
    (S.PAUSED, A.RESUME): S.RUNNING,
    (S.PAUSED, A.STOP): S.STOPPED,
    (S.PAUSED, A.ESTOP): S.STOPPED,
    (S.PAUSED, A.ABORT): S.ABORTED,
}


@pytest.mark.parametrize("state", list(S))
@pytest.mark.parametrize("action", list(A))
def test_every_pair(state: SessionStatus, action: SessionAction) -> None:
    if (state, action) in EXPECTED:
        assert next_state(state, action) is EXPECTED[(state, action)]
        assert action in allowed_actions(state)
    else:
        with pytest.raises(IllegalTransitionError) as e:
            next_state(state.value, action.value)
        assert state.value in str(e.value)  # names the current state
        assert e.value.current is state
        assert action not in allowed_actions(state)


def test_table_is_exactly_the_expected_one() -> None:
    assert dict(TRANSITIONS) == EXPECTED


def test_terminal_states_have_no_way_out() -> None:
    for s in TERMINAL:
        assert allowed_actions(s) == []
    assert {S.COMPLETED, S.STOPPED, S.ABORTED} == TERMINAL
