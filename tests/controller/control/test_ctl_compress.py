"""The rate form's compression feed-forward (``rate_compress``, ``rate_compress_p0``): the
pressure change that the reference motion causes in each couple at constant air mass,
k n (p + p0) dV/V of the controller's own volume model at the feed-forward point, is queued for
the valves; both tick paths agree (also in test_ctl_fastpath.py)."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control import ControlInput, make_controller
from controller.control.pressure import P_ATM
from controller.control.rate_form import RateFormController
from controller.control.registry import DEFAULTS
from controller.model import default_robot
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))


def rate(**options: object) -> RateFormController:
    c = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate", **options)
    r = c.rate  # type: ignore[attr-defined]
    assert isinstance(r, RateFormController)
    return r


def test_the_default_is_on_with_gauge_pressure() -> None:
    d = DEFAULTS["fuzzy-pd"]
    assert d["rate_compress"] == (2.0, 1.0) and d["rate_compress_p0"] == 0.0
    r = rate()
    assert r.compress == (2.0, 1.0) and r.compress_p0 == 0.0


@pytest.mark.parametrize("p0", [0.0, P_ATM])
def test_increments_are_the_model_s_compression(p0: float) -> None:
    """A shoulder reference moving down lengthens the flexion couple (its volume falls: vent)
    and shortens the extension couple (fill); the elbow's reference does not move (nothing)."""
    c = rate(rate_compress=(2.0, 1.0), rate_compress_p0=p0, rate_lead=0.0)
    q0 = np.array([-0.9, 0.6])
    q1 = q0 + np.array([-0.01, 0.0])
    w = np.array([-2.0, 0.0])  # the reference's own velocity (0.01 rad in 5 ms)
    p = np.array([60e3, 150e3, 0.0, 80e3])
    c._vc_prev = None
    first = c._compression(q0, w, p)  # rate_lead 0: at q_ref
    assert first.tolist() == [0.0] * 4  # the first call only records the volumes
    queue = c._compression(q1, w, p)
    v0, v1 = c._pn.volumes(q0), c._pn.volumes(q1)
    n = c._pn.guess.polytropic
    want = np.array([2.0, 2.0, 1.0, 1.0]) * n * (p + p0) * (v1 - v0) / v1
    np.testing.assert_allclose(queue, want, rtol=1e-12, atol=1e-9)
    assert queue[0] < -50.0 and queue[1] > 10.0
    assert queue[2] == 0.0 and queue[3] == 0.0
    # gauge pressure (p0 = 0): an empty couple gets nothing; with p_atm it does
    if p0 == 0.0:
        c2 = rate(rate_compress=(1.0, 1.0), rate_lead=0.0)
        c2._vc_prev = None
        c2._compression(q0, w, np.zeros(4))
        assert c2._compression(q1, w, np.zeros(4)).tolist() == [0.0] * 4


def _descend(path: str, compress: tuple[float, float], ref_velocity: bool = True) -> np.ndarray:
    """The commands after 40 ticks of a shoulder reference moving down at 0.2 rad/s (measured
    pressures, so the estimate is known) on one tick path; ``ref_velocity`` False: the
    reference moves the same way but reports no velocity of its own (as the ROM assessment's)."""
    c = rate(rate_compress=compress, rate_damping=(0.0, 0.0))
    q = np.array([-0.9, 0.6])
    c.reset(q)
    dt = 0.005
    w = np.array([-0.2, 0.0])  # rad/s, shoulder down
    wr = w if ref_velocity else np.zeros(2)
    p = np.array([90e3, 170e3, 60e3, 60e3])
    out = np.zeros(4)
    for k in range(40):
        qr = q + w * k * dt
        inp = ControlInput(k * dt, dt, qr, wr, np.zeros(2), qr, w, p, 0.0)
        out = c.update_reference(inp) if path == "reference" else c.update(inp)
    return out


@pytest.mark.parametrize("path", ["kernel", "reference"])
def test_a_reference_without_its_own_velocity_gets_no_compression(path: str) -> None:
    """A reference that moves with zero velocity, as the ROM assessment's (it follows the
    arm) or a raw step's, gets no compression term on any path: fed the arm's own motion back
    as pressure, the term ran the twin's ROM assessment into a hand-speed stop."""
    # the arm moves down, the reference follows it without a velocity of its own
    np.testing.assert_allclose(
        _descend(path, (2.0, 1.0), False), _descend(path, (0.0, 0.0), False), rtol=0.0, atol=1e-12
    )


@pytest.mark.parametrize("path", ["kernel", "reference"])
def test_a_descending_reference_vents_the_flexion_couple_harder(path: str) -> None:
    """Same inputs (measured pressures, so the estimate is known): with the compression on,
    the shoulder's flexion couple exhausts harder and the extension couple fills harder than
    without it, on every tick path alike."""
    off, on = _descend(path, (0.0, 0.0)), _descend(path, (2.0, 1.0))
    assert on[0] < off[0] - 0.02 and on[1] > off[1] + 0.005
    np.testing.assert_allclose(on[2:], off[2:], rtol=0.0, atol=1e-12)


def test_options_are_checked() -> None:
    with pytest.raises(ValueError, match="compress"):
        rate(rate_compress=(-1.0, 0.0))
    with pytest.raises(ValueError, match="compress"):
        rate(rate_compress=(0.5, 4.0))
    with pytest.raises(ValueError, match="compress_p0"):
        rate(rate_compress_p0=-1.0)
    with pytest.raises(ValueError, match="compress_p0"):
        rate(rate_compress_p0=2e5)
