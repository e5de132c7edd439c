"""Per-valve conductances in the controller's pneumatic guess (``valve_conductance``): checked
on input, used valve by valve by the observer, the feed-forward delivery and the pressure loop,
and reachable through the registry for every cascade controller."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control import ControlInput, make_controller
from controller.control.pressure import PneumaticGuess, PressureLoop, PressureObserver
from controller.control.rate_form import RateFormController
from controller.model import default_robot
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
Q = np.array([-0.8, 1.0])
BASE = [5e-9] * 8


def test_default_is_the_one_catalogue_conductance() -> None:
    g = PneumaticGuess()
    assert all(g.valve_conductance(c, s) == g.conductance for c in range(4) for s in (True, False))
    g = PneumaticGuess(valves=tuple(1e-9 * (k + 1) for k in range(8)))
    assert g.valve_conductance(2, True) == pytest.approx(5e-9)
    assert g.valve_conductance(2, False) == pytest.approx(6e-9)


@pytest.mark.parametrize(
    "valves", [(5e-9,) * 7, (5e-9,) * 9, (0.0,) + (5e-9,) * 7, (float("nan"),) * 8, (1.0,) * 8]
)
def test_bad_valves_are_rejected(valves: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="valves must be 8 sonic conductances"):
        PneumaticGuess(valves=valves)


def test_observer_vents_each_couple_at_its_own_exhaust() -> None:
    half = list(BASE)
    half[1] = 2.5e-9  # couple 0's exhaust at half
    obs = {}
    for name, v in (("base", BASE), ("half", half)):
        o = PressureObserver(ROBOT, PneumaticGuess(valves=tuple(v)))
        o.reset(Q, np.full(4, 150e3))
        for _ in range(20):
            o.predict(np.full(4, -1.0), Q, 0.005)
        obs[name] = o.p.copy()
    drop_base = 150e3 - obs["base"]
    drop_half = 150e3 - obs["half"]
    assert drop_half[0] == pytest.approx(0.5 * drop_base[0], rel=0.05)  # slower by its valve
    np.testing.assert_allclose(drop_half[1:], drop_base[1:], rtol=1e-12)  # the others unchanged


def test_pressure_loop_opens_a_slow_valve_wider() -> None:
    slow = list(BASE)
    slow[2] = 2.5e-9  # couple 1's supply at half
    p = np.full(4, 100e3)
    want = p + 2e3
    u_base = PressureLoop(ROBOT, PneumaticGuess(valves=tuple(BASE))).command(want, p, Q)
    u_slow = PressureLoop(ROBOT, PneumaticGuess(valves=tuple(slow))).command(want, p, Q)
    assert u_slow[1] > u_base[1] > 0.0
    np.testing.assert_allclose(u_slow[[0, 2, 3]], u_base[[0, 2, 3]])


def _rate(**options: object) -> RateFormController:
    c = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate", **options)
    r = c.rate  # type: ignore[attr-defined]
    assert isinstance(r, RateFormController)
    return r


def test_rate_form_delivers_an_increment_with_the_couples_own_valve() -> None:
    """The same queued increment takes a wider duty through a valve measured slower."""
    slow = list(BASE)
    slow[0] = 2.5e-9  # shoulder flexion supply
    us = []
    for v in (BASE, slow):
        r = _rate(valve_conductance=v, rate_gain=(0.0, 0.0))
        r.reset(Q)
        qd = np.array([0.2, 0.0])
        for k in range(3):  # the reference rises: the flexion couple's feed-forward fills
            t = 0.005 * k
            u = r.update(ControlInput(t, 0.005, Q + qd * t, qd, np.zeros(2), Q, np.zeros(2)))
        us.append(u)
    assert us[0][0] > 0.0
    assert us[1][0] > us[0][0]  # wider duty for the same increment
    assert us[1][1] == pytest.approx(us[0][1])  # the extension's valve unchanged


@pytest.mark.parametrize("name", ["fuzzy-pd", "gpc"])
def test_registry_takes_and_checks_the_option(name: str) -> None:
    make_controller(name, ROBOT, PROFILE, valve_conductance=BASE)
    make_controller("pid", ROBOT, PROFILE, mode="cascade", valve_conductance=BASE)
    with pytest.raises(ValueError, match="valves must be 8"):
        make_controller(name, ROBOT, PROFILE, valve_conductance=BASE[:5])
    with pytest.raises(ValueError, match="valve_conductance must be 8 numbers"):
        make_controller(name, ROBOT, PROFILE, valve_conductance="fast")


def _guess_of(c: object) -> PneumaticGuess:
    r = c.rate  # type: ignore[attr-defined]
    assert isinstance(r, RateFormController)
    g = r._pn.guess
    assert g is r.observer._pn.guess
    return g


def test_the_units_measured_valves_reach_every_pneumatic_controller() -> None:
    unit = tuple(1e-9 * (k + 2) for k in range(8))
    g = _guess_of(make_controller("fuzzy-pd", ROBOT, PROFILE, valves=unit))
    assert g.valves == unit
    assert _guess_of(make_controller("fuzzy-pd", ROBOT, PROFILE)).valves == ()
    # an explicit option wins over the unit's file
    c = make_controller("fuzzy-pd", ROBOT, PROFILE, valves=unit, valve_conductance=BASE)
    g = _guess_of(c)
    assert g.valves == tuple(BASE)
    for name, opts in (("gpc", {}), ("pid", {"mode": "cascade"})):
        c = make_controller(name, ROBOT, PROFILE, valves=unit, **opts)
        assert c.observer._pn.guess.valves == unit  # type: ignore[attr-defined]
        assert c.loop._pn.guess.valves == unit  # type: ignore[attr-defined]
    # controllers without a pneumatic model take the unit's valves and have no use for them
    make_controller("paper-fuzzy", ROBOT, PROFILE, valves=unit)
    make_controller("pid", ROBOT, PROFILE, valves=unit)
