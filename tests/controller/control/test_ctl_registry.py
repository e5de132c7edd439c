"""make_controller names/options and every controller's sign convention.

Convention (docs/conventions.md, paper 2.2.2): a positive joint error (reference above the
measured angle) must supply the joint's flexion couple and exhaust its extension couple, and a
negative error the opposite. Couple order: sh-flex, sh-ext, el-flex, el-ext.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from controller.control import CONTROLLERS, ControlInput, make_controller
from controller.control.cascade import CascadeController
from controller.model import default_robot, units
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
Q0 = np.array([units.deg(-60.0), units.deg(30.0)])


def tick(
    c: object,
    err: tuple[float, float],
    t: float = 0.0,
    pressure: np.ndarray | None = None,
    q: np.ndarray = Q0,
) -> np.ndarray:
    z = np.zeros(2)
    inp = ControlInput(t, 0.005, q + np.array(err), z, z, q.copy(), z, pressure)
    return c.update(inp)  # type: ignore[attr-defined, no-any-return]


def test_names() -> None:
    assert CONTROLLERS == ("paper-fuzzy", "fuzzy-pd", "pid", "gpc")
    for name in CONTROLLERS:
        c = make_controller(name, ROBOT, PROFILE)
        assert c.name == name


def test_unknown_name_and_option_are_rejected_with_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown controller 'mpc'.*paper-fuzzy"):
        make_controller("mpc", ROBOT)
    with pytest.raises(ValueError, match=r"unknown option\(s\) gain"):
        make_controller("fuzzy-pd", ROBOT, gain=3)
    with pytest.raises(ValueError, match="only rule_file"):
        make_controller("paper-fuzzy", ROBOT, k_i=1.0)
    with pytest.raises(ValueError, match="mode"):
        make_controller("pid", ROBOT, mode="fast")
    with pytest.raises(ValueError, match="inner"):
        make_controller("gpc", ROBOT, inner="magic")


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("pressure", ["none", "measured"])
def test_positive_error_supplies_flexion_exhausts_extension(name: str, pressure: str) -> None:
    """From the equilibrium the controller settles into at zero error (co-contraction 0.5 so
    that both couples hold air), a positive error supplies flexion and exhausts extension.
    (The error is large, 25 deg, because the cascade's inner loop has a deliberate hold band
    in which both valves stay closed.)"""
    c = make_controller(name, ROBOT, PROFILE)
    z = np.zeros(2)
    cas = cascade_of(c)

    def step(err: float, k: int, p: np.ndarray | None) -> np.ndarray:
        e = np.array([err, err])
        inp = ControlInput(k * 0.005, 0.005, Q0 + e, z, z, Q0.copy(), z, p, stiffness=0.5)
        return c.update(inp)

    c.reset(Q0)
    p = None
    if cas is not None and pressure == "measured":
        # settle: the measured pressures read back the controller's own targets
        for k in range(600):
            step(0.0, k, cas.last_p_des.copy())
        p = cas.last_p_des.copy()
        assert np.all(p > 0)
    elif pressure == "measured":
        pytest.skip("controller does not use pressures")
    else:
        for k in range(600):  # settle (observer or rate form)
            step(0.0, k, None)
    for sign in (1.0, -1.0):
        saved = copy.deepcopy(c)
        u = step(sign * units.deg(25.0), 600, p)
        assert np.sign(u[0]) == sign and np.sign(u[1]) == -sign, u
        assert np.sign(u[2]) == sign and np.sign(u[3]) == -sign, u
        assert np.all(np.abs(u) <= 1.0)
        c = saved


def test_paper_fuzzy_is_table3_mirrored_and_saturating() -> None:
    c = make_controller("paper-fuzzy", ROBOT)
    c.reset(Q0)
    assert np.allclose(tick(c, (0.0, 0.0)), 0.0, atol=1e-9)
    for e in (0.5, 3.0, 12.0, 25.0, 60.0):
        u = tick(c, (units.deg(e), units.deg(-e)))
        assert u[1] == pytest.approx(-u[0], abs=1e-6)  # extension = mirrored output
        assert u[2] == pytest.approx(-u[0], abs=1e-6)  # odd in the error
        assert 0 < u[0] <= 1.0
    # monotone non-decreasing in the error and saturated far out
    es = np.linspace(0.0, 60.0, 61)
    us = [tick(c, (units.deg(float(e)), 0.0))[0] for e in es]
    assert np.all(np.diff(us) >= -1e-9)
    assert us[-1] == pytest.approx(us[-10], abs=1e-9)


def cascade_of(c: object) -> CascadeController | None:
    """The torque cascade inside a controller (fuzzy-pd wraps one), or None."""
    inner = getattr(c, "cascade", c)
    return inner if isinstance(inner, CascadeController) else None


def test_cocontraction_raises_both_pressure_targets() -> None:
    c = cascade_of(make_controller("fuzzy-pd", ROBOT, PROFILE))
    assert c is not None
    z = np.zeros(2)
    c.reset(Q0)
    c.update(ControlInput(0.0, 0.005, Q0, z, z, Q0, z, np.zeros(4), stiffness=0.0))
    p_soft = c.last_p_des.copy()
    c.reset(Q0)
    c.update(ControlInput(0.0, 0.005, Q0, z, z, Q0, z, np.zeros(4), stiffness=1.0))
    p_stiff = c.last_p_des.copy()
    assert np.all(p_stiff > p_soft)


def test_feedforward_uses_the_profile() -> None:
    light = make_controller(
        "fuzzy-pd", ROBOT, PatientProfile(60.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
    )
    heavy = make_controller(
        "fuzzy-pd", ROBOT, PatientProfile(100.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
    )
    none = make_controller("fuzzy-pd", ROBOT, None)
    taus = []
    for cc in (none, light, heavy):
        c = cascade_of(cc)
        assert c is not None
        c.reset(Q0)
        tick(c, (0.0, 0.0))
        taus.append(c.last_tau_ff.copy())
    assert taus[0][0] < taus[1][0] < taus[2][0]
    assert taus[0][1] < taus[1][1] < taus[2][1]


@pytest.mark.parametrize("name", CONTROLLERS)
def test_outputs_finite_and_bounded_for_wild_inputs(name: str) -> None:
    c = make_controller(name, ROBOT, PROFILE)
    c.reset(Q0)
    rng = np.random.default_rng(0)
    for k in range(300):
        err = tuple(rng.uniform(-3.0, 3.0, 2))
        p = rng.uniform(0.0, 0.3e6, 4) if k % 2 else None
        u = tick(c, err, t=k * 0.005, pressure=p)  # type: ignore[arg-type]
        assert u.shape == (4,)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1.0)
