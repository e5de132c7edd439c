"""The rate form's lag boost (``rate_lag_boost``, ``rate_lag_boost_band``): while a joint lags
its moving reference (e = q_ref - q with the sign of qd_ref) by more than the band, the
feedback is scaled by 1 + b (|e| - band); ahead of the reference, inside the band or with the
reference at rest it is not. Both tick paths agree (also in test_ctl_fastpath.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.control import ControlInput, make_controller
from controller.control.rate_form import RateFormController
from controller.control.registry import DEFAULTS
from controller.model import default_robot
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
BAND = math.radians(1.0)


def law(j: int, e: float, ed: float) -> float:
    """A small linear law (never saturates here): v = 2 e (shoulder), 3 e (elbow)."""
    return (2.0, 3.0)[j] * e


def make(path: str, boost: tuple[float, float]) -> RateFormController:
    return RateFormController(
        ROBOT,
        law,
        PROFILE,
        feedforward=False,
        min_duty=0.0,
        lag_boost=boost,
        lag_boost_band=BAND,
        kernel=path == "kernel",
    )


def feedback(path: str, boost: tuple[float, float], e: np.ndarray, w: np.ndarray) -> np.ndarray:
    c = make(path, boost)
    q = np.array([-0.8, 0.9])
    c.reset(q)
    inp = ControlInput(0.0, 0.005, q + e, w, np.zeros(2), q, np.zeros(2))
    c.update_reference(inp) if path == "reference" else c.update(inp)
    return c.last_u_fb[[0, 2]]


def test_the_default_is_one_and_two_per_degree_beyond_one_degree() -> None:
    d = DEFAULTS["fuzzy-pd"]
    assert d["rate_lag_boost"] == pytest.approx((1.0 / BAND, 2.0 / BAND))
    assert d["rate_lag_boost_band"] == pytest.approx(BAND)
    c = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate")
    r = c.rate  # type: ignore[attr-defined]
    assert isinstance(r, RateFormController)
    assert r.lag_boost == pytest.approx((1.0 / BAND, 2.0 / BAND))
    assert r.lag_boost_band == pytest.approx(BAND)


@pytest.mark.parametrize("path", ["kernel", "reference"])
def test_boost_only_while_lagging_beyond_the_band(path: str) -> None:
    b = (100.0, 40.0)
    e = np.array([0.05, -0.03])  # rad, both beyond the band
    # lagging: the error has the sign of the reference's velocity (both joints)
    got = feedback(path, b, e, np.array([0.2, -0.1]))
    plain = np.array([2.0 * e[0], 3.0 * e[1]])
    want = plain * (1.0 + np.asarray(b) * (np.abs(e) - BAND))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0.0)
    assert abs(got[0]) > 3.0 * abs(plain[0])
    # ahead of the reference (velocity against the error), the reference at rest, inside the
    # band, or the boost off: the plain law
    np.testing.assert_allclose(feedback(path, b, e, np.array([-0.2, 0.1])), plain, rtol=1e-12)
    np.testing.assert_allclose(feedback(path, b, e, np.zeros(2)), plain, rtol=1e-12)
    np.testing.assert_allclose(feedback(path, (0.0, 0.0), e, np.array([0.2, -0.1])), plain)
    small = np.array([0.5 * BAND, -0.9 * BAND])
    np.testing.assert_allclose(
        feedback(path, b, small, np.array([0.2, -0.1])),
        [2.0 * small[0], 3.0 * small[1]],
        rtol=1e-12,
    )


def test_options_are_checked() -> None:
    with pytest.raises(ValueError, match="lag_boost"):
        make("kernel", (-1.0, 0.0))
    with pytest.raises(ValueError, match="lag_boost"):
        make("kernel", (0.0, math.inf))
    with pytest.raises(ValueError, match="lag_boost_band"):
        RateFormController(ROBOT, law, PROFILE, lag_boost_band=-0.1)
    with pytest.raises(ValueError, match="lag_boost_band"):
        make_controller("fuzzy-pd", ROBOT, PROFILE, rate_lag_boost_band=1.0)
