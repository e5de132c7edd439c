"""Compiled tables: error bound vs the exact engine proved by dense sweeps, scalar == array paths,
clipping, NaN handling, 2-input tables, and the per-joint compiled files controllers load."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.fuzzy import (
    CompiledFuzzy,
    FuzzyDefinitionError,
    FuzzyInputError,
    FuzzySystem,
    Gaussian,
    Triangle,
    Variable,
    compile_system,
    load_compiled,
    load_rule_file,
)
from controller.fuzzy.compiled import TOL_1D, TOL_2D
from controller.model import units


@pytest.fixture(scope="module")
def paper() -> FuzzySystem:
    return load_rule_file("paper").joints["shoulder"]


@pytest.fixture(scope="module")
def paper_c(paper) -> CompiledFuzzy:
    return compile_system(paper)


@pytest.fixture(scope="module")
def pd() -> FuzzySystem:
    return load_rule_file("fuzzy-pd").joints["shoulder"]


@pytest.fixture(scope="module")
def pd_c(pd) -> CompiledFuzzy:
    return compile_system(pd)


def test_paper_table_error_below_2e5_dense_sweep(paper, paper_c):
    """450 001 inputs, step 0.0002 deg over [-45, 45] deg (beyond the universe on both sides):
    the table never differs from the exact engine by 2e-5 or more."""
    assert paper_c.tol == TOL_1D == 2e-5
    e = units.deg(np.linspace(-45.0, 45.0, 450_001))
    err = np.abs(paper_c.evaluate_array(e) - paper.evaluate_array(e))
    assert float(err.max()) < 2e-5
    # the compile-time estimate (cell midpoints) is the true maximum, not a loose guess
    assert float(err.max()) == pytest.approx(paper_c.max_error, rel=0.05)
    assert paper_c.n_points == 2049
    # table nodes are exact engine values
    grid = paper_c.axes[0]
    np.testing.assert_allclose(paper_c.tables, paper.evaluate_array(grid), atol=1e-15)


def test_scalar_paths_equal_array_path(paper_c):
    rng = np.random.default_rng(11)
    e = np.concatenate(
        [
            units.deg(rng.uniform(-50.0, 50.0, 3000)),
            paper_c.axes[0][::97],
            units.deg(np.array([-40.0, 40.0])),
        ]
    )
    arr = paper_c.evaluate_array(e)
    both = np.array([paper_c.evaluate(float(x)) for x in e]).T
    flex = np.array([paper_c.scalar("u_flex")(float(x)) for x in e])
    ext = np.array([paper_c.scalar(1)(float(x)) for x in e])
    np.testing.assert_allclose(both, arr, atol=1e-15)
    np.testing.assert_allclose(flex, arr[0], atol=1e-15)
    np.testing.assert_allclose(ext, arr[1], atol=1e-15)
    assert paper_c(0.1) == paper_c.evaluate(0.1)
    assert isinstance(paper_c.evaluate(np.float64(0.1))[0], float)


def test_clipping_and_saturation(paper_c):
    assert paper_c.evaluate(math.inf) == pytest.approx((8 / 9, -8 / 9), abs=1e-12)
    assert paper_c.evaluate(-1e300) == pytest.approx((-8 / 9, 8 / 9), abs=1e-12)
    assert paper_c.evaluate(units.deg(40.0)) == paper_c.evaluate(units.deg(90.0))


def test_nan_raises_typed_error(paper_c, pd_c):
    with pytest.raises(FuzzyInputError, match="input 'e' is NaN"):
        paper_c.evaluate(math.nan)
    with pytest.raises(FuzzyInputError, match="input 'e' is NaN"):
        paper_c.scalar(0)(math.nan)
    with pytest.raises(FuzzyInputError, match="input 'de' is NaN"):
        pd_c.evaluate(0.0, math.nan)
    with pytest.raises(FuzzyInputError, match="input 'e' is NaN"):
        pd_c.scalar("u")(math.nan, 0.0)
    with pytest.raises(FuzzyInputError, match="contains NaN"):
        pd_c.evaluate_array([0.0, 0.1], [math.nan, 0.0])
    with pytest.raises(FuzzyInputError, match="takes 2 input"):
        pd_c.evaluate_array([0.0])


def test_pd_table_error_bound_dense_sweep(pd, pd_c):
    """2-input table (triangulated grid) vs the exact engine on 200 000 random points over the
    universes extended by 10 %, plus a dense line along the e = de diagonal (AND = min kinks)."""
    assert pd_c.tol == TOL_2D
    assert pd_c.interpolation == "triangles"
    (ge, gde) = pd_c.axes
    rng = np.random.default_rng(5)
    e = rng.uniform(1.1 * ge[0], 1.1 * ge[-1], 200_000)
    de = rng.uniform(1.1 * gde[0], 1.1 * gde[-1], 200_000)
    t = np.linspace(-1.1, 1.1, 20_001)
    e = np.concatenate([e, t * ge[-1]])
    de = np.concatenate([de, t * gde[-1]])
    err = np.abs(pd_c.evaluate_array(e, de)[0] - pd.evaluate_array(e, de)[0])
    assert float(err.max()) < TOL_2D
    assert float(err.max()) < 2.5 * pd_c.max_error  # the compile-time estimate is realistic
    f = pd_c.scalar("u")
    sc = np.array([f(float(a), float(b)) for a, b in zip(e[:3000], de[:3000], strict=True)])
    np.testing.assert_allclose(sc, pd_c.evaluate_array(e[:3000], de[:3000])[0], atol=1e-15)
    assert pd_c.evaluate(float(e[0]), float(de[0]))[0] == sc[0]


def test_pd_grid_aligned_with_set_corners(pd_c):
    """Every set corner (multiples of 10 deg and 20 deg/s) is a grid node on both axes."""
    ge, gde = pd_c.axes
    for grid, step in ((ge, units.deg(10.0)), (gde, units.deg(20.0))):
        corners = np.arange(-3, 4) * step
        assert np.all(np.min(np.abs(grid[:, None] - corners[None, :]), axis=0) < 1e-12)
    assert pd_c.diagonal is not None and pd_c.diagonal.shape == (ge.size - 1, gde.size - 1)


def test_triangles_beat_bilinear_on_the_same_grid(pd, pd_c):
    bil = compile_system(pd, tol=2e-2, max_cells=256, interpolation="bilinear")
    assert bil.axes[0].size == pd_c.axes[0].size
    rng = np.random.default_rng(8)
    e = rng.uniform(pd_c.axes[0][0], pd_c.axes[0][-1], 50_000)
    de = rng.uniform(pd_c.axes[1][0], pd_c.axes[1][-1], 50_000)
    exact = pd.evaluate_array(e, de)[0]
    err_bil = float(np.max(np.abs(bil.evaluate_array(e, de)[0] - exact)))
    err_tri = float(np.max(np.abs(pd_c.evaluate_array(e, de)[0] - exact)))
    assert err_bil < 2e-2
    assert err_tri < 0.6 * err_bil


def test_smooth_system_compiles_within_tolerance():
    x = Variable("x", (-3.0, 3.0), [("n", Gaussian(-1.0, 0.8)), ("p", Gaussian(1.0, 0.8))])
    u = Variable("u", (-2.0, 2.0), [("n", Gaussian(-1.0, 0.5)), ("p", Gaussian(1.0, 0.5))])
    s = FuzzySystem([x], [u], [("x is n", "u is n"), ("x is p", "u is p")])
    c = compile_system(s, tol=1e-4)
    xs = np.linspace(-3.5, 3.5, 1501)
    assert float(np.max(np.abs(c.evaluate_array(xs) - s.evaluate_array(xs)))) < 1e-4


def test_compile_limits():
    sets = [("N", Triangle(-1.0, -1.0, 0.0)), ("P", Triangle(0.0, 1.0, 1.0))]
    a, b, c = (Variable(n, (-1.0, 1.0), sets) for n in ("a", "b", "c"))
    u = Variable("u", (-1.0, 1.0), sets)
    three = FuzzySystem([a, b, c], [u], [("a is N and b is N and c is N", "u is N")])
    with pytest.raises(FuzzyDefinitionError, match="only 1- or 2-input"):
        compile_system(three)
    paper = load_rule_file("paper").joints["shoulder"]
    with pytest.raises(FuzzyDefinitionError, match=r"exceeds tol/2.*max_cells \(64\)"):
        compile_system(paper, max_cells=64)
    with pytest.raises(FuzzyDefinitionError, match="tolerance"):
        compile_system(paper, tol=-1.0)


def test_load_compiled_per_joint_and_cached():
    tables = load_compiled("paper")
    assert set(tables) == {"shoulder", "elbow"}
    assert tables["shoulder"] is tables["elbow"]  # identical rule bases compile once
    again = load_compiled("paper")
    assert again is not tables and again["elbow"] is tables["elbow"]  # cached, copied dict
    u_flex, u_ext = tables["elbow"].evaluate(units.deg(-17.3))
    assert u_flex == pytest.approx(-0.564044, abs=2e-5)
    assert u_ext == pytest.approx(0.564044, abs=2e-5)
