"""Membership functions: values, closed vertical edges, scalar == array, level crossings, errors."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.fuzzy import (
    Bell,
    FuzzyDefinitionError,
    Gaussian,
    ShoulderLeft,
    ShoulderRight,
    Trapezoid,
    Triangle,
)


@pytest.mark.parametrize(
    ("mf", "x", "want"),
    [
        (Triangle(-1.0, 0.0, 2.0), -1.0, 0.0),
        (Triangle(-1.0, 0.0, 2.0), -0.5, 0.5),
        (Triangle(-1.0, 0.0, 2.0), 0.0, 1.0),
        (Triangle(-1.0, 0.0, 2.0), 1.5, 0.25),
        (Triangle(-1.0, 0.0, 2.0), 3.0, 0.0),
        (Triangle(-1.0, -1.0, 0.0), -1.0, 1.0),  # vertical left edge: closed (upper value)
        (Triangle(-1.0, -1.0, 0.0), -1.0 - 1e-12, 0.0),
        (Triangle(0.0, 1.0, 1.0), 1.0, 1.0),
        (Trapezoid(0.0, 1.0, 2.0, 4.0), 1.5, 1.0),
        (Trapezoid(0.0, 1.0, 2.0, 4.0), 3.0, 0.5),
        (ShoulderLeft(-30.0, -20.0), -1e9, 1.0),
        (ShoulderLeft(-30.0, -20.0), -25.0, 0.5),
        (ShoulderLeft(-30.0, -20.0), -20.0, 0.0),
        (ShoulderRight(20.0, 30.0), 1e9, 1.0),
        (ShoulderRight(20.0, 30.0), 27.5, 0.75),
        (ShoulderRight(20.0, 30.0), 5.0, 0.0),
        (ShoulderRight(1.0, 1.0), 1.0, 1.0),  # crisp step, closed
        (Gaussian(1.0, 2.0), 1.0, 1.0),
        (Gaussian(1.0, 2.0), 3.0, math.exp(-0.5)),
        (Bell(2.0, 3.0, 1.0), 3.0, 0.5),
        (Bell(2.0, 3.0, 1.0), 1.0, 1.0),
    ],
)
def test_values(mf, x, want):
    assert mf.mu(x) == pytest.approx(want, abs=1e-15)
    assert float(mf.mu_array(np.array([x]))[0]) == pytest.approx(want, abs=1e-15)


MFS = [
    Triangle(-2.0, 0.5, 3.0),
    Triangle(-1.0, -1.0, 0.0),
    Triangle(0.0, 1.0, 1.0),
    Trapezoid(-3.0, -1.0, 1.0, 2.0),
    Trapezoid(-3.0, -3.0, 1.0, 2.0),
    ShoulderLeft(-1.0, 1.0),
    ShoulderRight(-1.0, 1.0),
    Gaussian(0.3, 0.7),
    Bell(1.5, 2.0, -0.5),
]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5.0, 5.0), min_size=1, max_size=20))
def test_scalar_equals_array(xs):
    arr = np.array(xs)
    for mf in MFS:
        got = mf.mu_array(arr)
        want = np.array([mf.mu(x) for x in xs])
        np.testing.assert_allclose(got, want, atol=1e-15)
        assert np.all((got >= 0.0) & (got <= 1.0))


@pytest.mark.parametrize("mf", MFS)
@pytest.mark.parametrize("level", [0.1, 0.5, 0.9])
def test_level_crossings_are_on_the_set(mf, level):
    xs = mf.level_crossings(level)
    assert xs, "every set here reaches 1, so every level in (0, 1) is crossed"
    vertical = {a for a, b in zip(mf.points(), mf.points()[1:], strict=False) if a == b}
    for x in xs:
        if x in vertical:  # a vertical edge passes through every level; the set is closed
            assert mf.mu(x) == 1.0
        else:
            assert mf.mu(x) == pytest.approx(level, abs=1e-12)


def test_scaled_is_unit_conversion():
    k = math.pi / 180.0
    t = Triangle(-10.0, 0.0, 10.0).scaled(k)
    assert t.mu(5.0 * k) == pytest.approx(0.5)
    g = Gaussian(10.0, 5.0).scaled(k)
    assert g.mu(15.0 * k) == pytest.approx(math.exp(-0.5))
    b = Bell(2.0, 3.0, 1.0).scaled(k)
    assert b.mu(3.0 * k) == pytest.approx(0.5)


def test_equality_by_parameters():
    assert Triangle(0.0, 1.0, 2.0) == Triangle(0.0, 1.0, 2.0)
    assert Triangle(0.0, 1.0, 2.0) != Triangle(0.0, 1.0, 3.0)
    assert Triangle(0.0, 1.0, 2.0) != Trapezoid(0.0, 1.0, 1.0, 2.0)
    assert len({Triangle(0.0, 1.0, 2.0), Triangle(0.0, 1.0, 2.0)}) == 1


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Triangle(1.0, 0.0, 2.0), r"a <= b <= c"),
        (lambda: Triangle(1.0, 1.0, 1.0), r"a < c"),
        (lambda: Trapezoid(0.0, 2.0, 1.0, 3.0), r"a <= b <= c <= d"),
        (lambda: ShoulderLeft(2.0, 1.0), r"c <= d"),
        (lambda: ShoulderRight(2.0, 1.0), r"a <= b"),
        (lambda: Gaussian(0.0, 0.0), r"sigma"),
        (lambda: Gaussian(float("nan"), 1.0), r"not a finite number"),
        (lambda: Triangle(0.0, float("inf"), 1.0), r"not a finite number"),
        (lambda: Bell(-1.0, 2.0, 0.0), r"width"),
    ],
)
def test_invalid_parameters_raise(make, match):
    with pytest.raises(FuzzyDefinitionError, match=match):
        make()
    assert issubclass(FuzzyDefinitionError, ValueError)


def test_ramped_polyline_has_no_vertical_edge():
    xs, ys = Triangle(-1.0, -1.0, 0.0).ramped(1e-9)
    assert all(b > a for a, b in itertools.pairwise(xs))
    assert xs[0] == pytest.approx(-1.0 - 1e-9, abs=1e-15)
    assert ys == (0.0, 1.0, 0.0)
