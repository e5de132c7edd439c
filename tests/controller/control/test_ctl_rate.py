"""The rate form: feedback signs, increment feed-forward delivery, inner-mode selection."""

from __future__ import annotations

import numpy as np

from controller.control import ControlInput, make_controller
from controller.control.cascade import CascadeController
from controller.control.rate_form import RateFormController
from controller.model import default_robot, units
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
Q0 = np.array([units.deg(-60.0), units.deg(30.0)])
Z = np.zeros(2)


def inp(
    t: float, q_ref: np.ndarray, q: np.ndarray = Q0, p: np.ndarray | None = None
) -> ControlInput:
    return ControlInput(t, 0.005, q_ref, Z, Z, q.copy(), Z, p)


def test_feedback_mirrors_and_deadband() -> None:
    c = RateFormController(ROBOT, lambda j, e, ed: 10.0 * e, PROFILE, feedforward=False)
    c.reset(Q0)
    u = c.update(inp(0.0, Q0 + np.array([units.deg(2.0), units.deg(-2.0)])))
    assert u[0] > 0 and u[1] == -u[0]
    assert u[2] < 0 and u[3] == -u[2]
    c.reset(Q0)
    u = c.update(inp(0.0, Q0 + units.deg(0.05)))  # inside the 0.15 deg dead band: no boost
    assert np.all(np.abs(u) < 0.02)


def test_increment_feedforward_delivers_and_empties() -> None:
    c = RateFormController(ROBOT, lambda j, e, ed: 0.0, PROFILE, lead=0.0)
    c.reset(Q0)
    c.update(inp(0.0, Q0))
    target = Q0 + np.array([units.deg(30.0), 0.0])
    u = c.update(inp(0.005, target))
    # the shoulder flexion target rises, the extension target falls
    assert u[0] > 0.5 and u[1] < -0.1
    assert c.queue[0] > 0 and c.queue[1] < 0
    first = c.queue.copy()
    for k in range(2, 2000):
        c.update(inp(k * 0.005, target))
    assert np.all(np.abs(c.queue) < np.abs(first) * 0.05 + 100.0)
    u = c.update(inp(10.0, target))
    assert np.all(np.abs(u) < 1e-9)  # nothing left to deliver, no feedback: valves closed


def test_fuzzy_pd_picks_rate_form_without_pressures_and_cascade_with() -> None:
    a = make_controller("fuzzy-pd", ROBOT, PROFILE)
    a.reset(Q0)
    a.update(inp(0.0, Q0))
    assert isinstance(a.active, RateFormController)  # type: ignore[attr-defined]
    b = make_controller("fuzzy-pd", ROBOT, PROFILE)
    b.reset(Q0)
    b.update(inp(0.0, Q0, p=np.full(4, 0.1e6)))
    assert isinstance(b.active, CascadeController)  # type: ignore[attr-defined]
    c = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate")
    c.reset(Q0)
    c.update(inp(0.0, Q0, p=np.full(4, 0.1e6)))
    assert isinstance(c.active, RateFormController)  # type: ignore[attr-defined]
