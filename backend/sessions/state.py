"""The therapy session lifecycle as a pure state machine (no database, no I/O).

::

    planned --start--> running --pause--> paused --resume--> running
    running --complete--> completed
    running | paused --stop--> stopped          (therapist stop)
    running | paused --estop--> stopped         (emergency stop; an ``estop`` event is recorded)
    planned | running | paused --abort--> aborted   (fault, lost link, or a cancelled plan)

``completed``, ``stopped`` and ``aborted`` are terminal. The console's endpoints and (issue 5)
the robot link drive the same table through :func:`next_state`.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = [
    "TERMINAL",
    "TRANSITIONS",
    "IllegalTransitionError",
    "SessionAction",
    "SessionStatus",
    "allowed_actions",
    "next_state",
]


class SessionStatus(StrEnum):
    PLANNED = "planned"
    RUNNING = "running"
    PAUSED = "paused"
    COMPLETED = "completed"
    STOPPED = "stopped"
    ABORTED = "aborted"


class SessionAction(StrEnum):
    START = "start"
    PAUSE = "pause"
    RESUME = "resume"
    COMPLETE = "complete"
    STOP = "stop"
    ESTOP = "estop"
    ABORT = "abort"


S, A = SessionStatus, SessionAction

TRANSITIONS: dict[tuple[SessionStatus, SessionAction], SessionStatus] = {
    (S.PLANNED, A.START): S.RUNNING,
    (S.RUNNING, A.PAUSE): S.PAUSED,
    (S.PAUSED, A.RESUME): S.RUNNING,
    (S.RUNNING, A.COMPLETE): S.COMPLETED,
    (S.RUNNING, A.STOP): S.STOPPED,
    (S.PAUSED, A.STOP): S.STOPPED,
    (S.RUNNING, A.ESTOP): S.STOPPED,
    (S.PAUSED, A.ESTOP): S.STOPPED,
    (S.PLANNED, A.ABORT): S.ABORTED,
    (S.RUNNING, A.ABORT): S.ABORTED,
    (S.PAUSED, A.ABORT): S.ABORTED,
}

TERMINAL: frozenset[SessionStatus] = frozenset({S.COMPLETED, S.STOPPED, S.ABORTED})


class IllegalTransitionError(ValueError):
    """``action`` is not allowed from ``current`` (the API answers 409 naming the state)."""

    def __init__(self, current: SessionStatus, action: SessionAction) -> None:
        self.current = current
        self.action = action
        allowed = ", ".join(a.value for a in allowed_actions(current)) or "none (terminal)"
        super().__init__(
            f"cannot {action.value} a session that is {current.value}; allowed: {allowed}"
        )


def allowed_actions(current: SessionStatus) -> list[SessionAction]:
    """Actions allowed from ``current``, in declaration order."""
    return [a for a in SessionAction if (current, a) in TRANSITIONS]


def next_state(current: SessionStatus | str, action: SessionAction | str) -> SessionStatus:
    """The state after ``action``; raises :class:`IllegalTransitionError` if not allowed."""
    cur = SessionStatus(current)
    act = SessionAction(action)
    try:
        return TRANSITIONS[(cur, act)]
    except KeyError:
        raise IllegalTransitionError(cur, act) from None
