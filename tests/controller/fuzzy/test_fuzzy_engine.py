"""Exact Mamdani engine: the paper controller's golden values, antagonism, saturation, and the
exact centroid against brute-force integration (piecewise-linear) and scipy quad (smooth)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from controller.fuzzy import (
    Bell,
    FuzzyDefinitionError,
    FuzzyInputError,
    FuzzySystem,
    Gaussian,
    ShoulderLeft,
    ShoulderRight,
    Trapezoid,
    Triangle,
    Variable,
    load_rule_file,
)
from controller.fuzzy.centroid import OutputPlan
from controller.model import units

# peers.md section 2, column "continuous ref" (u_flex), e in degrees
GOLDEN = [
    (-50.0, -0.888889),
    (-35.0, -0.888889),
    (-30.0, -0.888889),
    (-17.3, -0.564044),
    (-5.0, -0.166667),
    (-0.1, -0.004934),
    (0.0, 0.0),
    (2.5, 0.096491),
    (10.0, 0.333333),
    (23.7, 0.688139),
    (40.0, 0.888889),
    (55.0, 0.888889),
]


@pytest.fixture(scope="module")
def paper() -> FuzzySystem:
    return load_rule_file("paper").joints["shoulder"]


@pytest.mark.parametrize(("e_deg", "want"), GOLDEN)
def test_paper_golden_values(paper, e_deg, want):
    u_flex, u_ext = paper.evaluate(units.deg(e_deg))
    assert u_flex == pytest.approx(want, abs=1e-6)
    assert u_ext == pytest.approx(-want, abs=1e-6)


@pytest.mark.parametrize(
    ("e_deg", "want"),
    [(-5.0, -1.0 / 6.0), (10.0, 1.0 / 3.0), (30.0, 8.0 / 9.0), (-30.0, -8.0 / 9.0), (0.0, 0.0)],
)
def test_paper_closed_form_points(paper, e_deg, want):
    """Symmetric pairs of equally cut triangles have their centroid in the middle; the cut PL
    right triangle (2/3..1, peak at 1) has its centroid at 1 - (1/3)/3 = 8/9."""
    assert paper.evaluate(units.deg(e_deg))[0] == pytest.approx(want, abs=1e-12)


def test_paper_antagonist_and_saturation(paper):
    e = units.deg(np.linspace(-60.0, 60.0, 2401))
    u = paper.evaluate_array(e)
    assert np.max(np.abs(u[0] + u[1])) < 1e-14  # Table 3: extension = mirrored label
    assert np.max(np.abs(u[0])) == pytest.approx(8.0 / 9.0, abs=1e-12)
    assert np.all(np.diff(u[0]) >= -1e-15), "u_flex is monotone in e"
    both_joints = load_rule_file("paper").joints
    assert both_joints["elbow"] is both_joints["shoulder"], "identical rule bases are shared"


def test_inputs_are_clipped_to_the_universe(paper):
    assert paper.evaluate(units.deg(400.0)) == paper.evaluate(units.deg(40.0))
    assert paper.evaluate(-math.inf) == paper.evaluate(units.deg(-40.0))


def test_nan_and_arity_raise(paper):
    with pytest.raises(FuzzyInputError, match=r"input 'e'.*NaN"):
        paper.evaluate(math.nan)
    with pytest.raises(FuzzyInputError, match="contains NaN"):
        paper.evaluate_array(np.array([0.0, math.nan]))
    with pytest.raises(FuzzyInputError, match="takes 1 input"):
        paper.evaluate(0.0, 1.0)


def test_scalar_equals_array(paper):
    e = units.deg(np.random.default_rng(3).uniform(-45.0, 45.0, 500))
    arr = paper.evaluate_array(e)
    sc = np.array([paper.evaluate(float(x)) for x in e]).T
    np.testing.assert_allclose(arr, sc, atol=1e-14)


SETS3 = [
    ("N", Triangle(-1.0, -1.0, 0.0)),
    ("Z", Triangle(-1.0, 0.0, 1.0)),
    ("P", Triangle(0.0, 1.0, 1.0)),
]


def test_default_when_no_rule_fires_and_weights():
    x = Variable(
        "x", (0.0, 10.0), [("lo", Triangle(0.0, 1.0, 2.0)), ("hi", Triangle(8.0, 9.0, 10.0))]
    )
    u = Variable("u", (-1.0, 1.0), SETS3, default=0.25)
    sys_ = FuzzySystem([x], [u], [("x is lo", "u is N"), ("x is hi", "u is P", 0.5)])
    assert sys_.evaluate(5.0) == (0.25,)  # no set of x covers 5
    assert sys_.cut_levels(9.0) == [[0.0, 0.0, 0.5]]  # the weight scales the firing strength
    arr = sys_.evaluate_array(np.array([5.0, 1.0]))
    assert arr[0, 0] == 0.25
    # N cut at 1 is the right triangle -1..0 with its peak at -1: centroid -1 + 1/3
    assert arr[0, 1] == pytest.approx(-2.0 / 3.0, abs=1e-12)


def test_or_rule_and_two_rules_on_one_set():
    x = Variable("x", (-1.0, 1.0), SETS3)
    u = Variable("u", (-1.0, 1.0), SETS3)
    s = FuzzySystem([x], [u], [("x is N or x is P", "u is P"), ("x is Z", "u is P")])
    assert s.cut_levels(0.25) == [[0.0, 0.0, 0.75]]  # max(0.25 OR 0, 0.75)


def test_definition_errors():
    x = Variable("x", (-1.0, 1.0), SETS3)
    u = Variable("u", (-1.0, 1.0), SETS3)
    with pytest.raises(FuzzyDefinitionError, match=r"outside the universe"):
        Variable("y", (-1.0, 1.0), [("A", Triangle(0.0, 1.0, 2.0))])
    with pytest.raises(FuzzyDefinitionError, match=r"lo < hi"):
        Variable("y", (1.0, 1.0), SETS3)
    with pytest.raises(FuzzyDefinitionError, match=r"defined twice"):
        Variable("y", (-1.0, 1.0), [*SETS3, SETS3[0]])
    with pytest.raises(FuzzyDefinitionError, match=r"identifier"):
        Variable("and", (-1.0, 1.0), SETS3)
    with pytest.raises(FuzzyDefinitionError, match=r"used twice"):
        FuzzySystem([x], [x], [("x is N", "x is N")])
    with pytest.raises(FuzzyDefinitionError, match=r"appear in no rule"):
        FuzzySystem([x], [u, Variable("v", (-1.0, 1.0), SETS3)], [("x is N", "u is N")])
    with pytest.raises(FuzzyDefinitionError, match=r"weight"):
        FuzzySystem([x], [u], [("x is N", "u is N", 1.5)])
    with pytest.raises(FuzzyDefinitionError, match=r"no rules"):
        FuzzySystem([x], [u], [])


# ------------------------------------------------------------- exact centroid
def _brute_centroid(plan: OutputPlan, alpha: list[float], n: int = 400_001) -> float:
    u = np.linspace(plan.lo, plan.hi, n)
    agg = np.zeros(n)
    for a, mf in zip(alpha, plan.mfs, strict=True):
        np.maximum(agg, np.minimum(a, mf.mu_array(u)), out=agg)
    return float(integrate.trapezoid(u * agg, u) / integrate.trapezoid(agg, u))


RANDOM_SETS = st.lists(
    st.tuples(st.floats(-1.0, 1.0), st.floats(0.02, 1.0), st.floats(0.02, 1.0), st.integers(0, 3)),
    min_size=1,
    max_size=6,
)


def _make_set(c: float, wl: float, wr: float, kind: int):
    # centres within 0.01 of an end snap onto it, so no edge is narrower than the brute-force
    # grid can resolve (a 1e-5 wide edge cut off-grid misleads a 400 001-point trapezoid by 1e-7;
    # the exact centroid is right, it agrees with a 40 000 001-point grid)
    c = 1.0 if c > 0.99 else -1.0 if c < -0.99 else c
    a, b = max(-1.0, c - wl), min(1.0, c + wr)
    if kind == 0:
        return Triangle(a, c, b)
    if kind == 1:
        return Trapezoid(a, c, min(1.0, c + 0.5 * wr), b) if c + 0.5 * wr < b else Triangle(a, c, b)
    if kind == 2:
        return ShoulderLeft(c, b) if c < b else Triangle(a, c, b)
    return ShoulderRight(a, c) if a < c else Triangle(a, c, b)


@settings(max_examples=40, deadline=None)
@given(RANDOM_SETS, st.data())
def test_pwl_centroid_matches_brute_force(specs, data):
    """The exact piecewise-linear centroid equals a 400 001-point trapezoid integral of the same
    aggregate (which converges to the continuous one as h^2) for random sets and cut levels."""
    mfs = [_make_set(*s) for s in specs]
    plan = OutputPlan(-1.0, 1.0, mfs)
    alpha = data.draw(st.lists(st.floats(0.0, 1.0), min_size=len(mfs), max_size=len(mfs)))
    if max(alpha) < 1e-3:
        alpha[0] = 0.5
    got = plan.centroid(alpha)
    assert got is not None
    assert got == pytest.approx(_brute_centroid(plan, alpha), abs=2e-9)
    arr = plan.centroid_array(np.array([alpha]), default=0.0)
    assert float(arr[0]) == pytest.approx(got, abs=1e-12)


def _quad_centroid(plan: OutputPlan, alpha: list[float]) -> float:
    """Reference by scipy quad (QUADPACK), seeded with 39 breakpoints; kinks make it warn about
    roundoff at 1e-13 requested accuracy, which is far below the 1e-8 compared here."""

    def agg(u: float) -> float:
        return max(min(a, mf.mu(u)) for a, mf in zip(alpha, plan.mfs, strict=True))

    pts = np.linspace(plan.lo, plan.hi, 41)[1:-1]
    opts = {"limit": 500, "epsabs": 1e-13, "epsrel": 1e-13, "points": pts}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        area = integrate.quad(agg, plan.lo, plan.hi, **opts)[0]
        mom = integrate.quad(lambda u: u * agg(u), plan.lo, plan.hi, **opts)[0]
    return area and mom / area


@pytest.mark.parametrize(
    "alpha",
    [[0.3, 0.8, 0.0, 0.1], [1.0, 1.0, 1.0, 1.0], [0.05, 0.0, 0.6, 0.6], [0.0, 0.0, 0.0, 0.9]],
)
def test_smooth_centroid_matches_quad(alpha):
    """Gaussian and bell sets (mixed with a triangle): adaptive Simpson vs scipy quad."""
    mfs = [Gaussian(-0.6, 0.2), Bell(0.3, 2.5, 0.0), Gaussian(0.5, 0.35), Triangle(0.2, 0.9, 1.0)]
    plan = OutputPlan(-1.0, 1.0, mfs)
    assert not plan.piecewise_linear
    got = plan.centroid(alpha)
    assert got == pytest.approx(_quad_centroid(plan, alpha), abs=1e-8)
    assert float(plan.centroid_array(np.array([alpha]), 0.0)[0]) == got


def test_gaussian_system_end_to_end():
    x = Variable("x", (-3.0, 3.0), [("n", Gaussian(-1.0, 0.8)), ("p", Gaussian(1.0, 0.8))])
    u = Variable("u", (-2.0, 2.0), [("n", Gaussian(-1.0, 0.5)), ("p", Gaussian(1.0, 0.5))])
    s = FuzzySystem([x], [u], [("x is n", "u is n"), ("x is p", "u is p")])
    assert s.evaluate(0.0)[0] == pytest.approx(0.0, abs=1e-10)  # symmetric
    xs = np.linspace(-3.0, 3.0, 13)
    vals = s.evaluate_array(xs)[0]
    np.testing.assert_allclose(vals, -vals[::-1], atol=1e-9)
    for xv, got in zip(xs, vals, strict=True):
        assert got == pytest.approx(_quad_centroid(s.plans[0], s.cut_levels(xv)[0]), abs=1e-8)
