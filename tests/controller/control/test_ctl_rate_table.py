"""The rate kernel's table lookup (rate_kernel._lookup on CompiledFuzzy.packed) equals the
compiled table's own scalar evaluator, for triangle and bilinear tables, inside and outside the
universe, and reports NaN inputs instead of returning a value."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.control import rate_kernel as rk
from controller.fuzzy.compiled import compile_system
from controller.fuzzy.config import load_compiled
from controller.fuzzy.errors import FuzzyDefinitionError


@pytest.mark.parametrize("interpolation", ["triangles", "bilinear"])
@pytest.mark.parametrize("joint", ["shoulder", "elbow"])
def test_lookup_equals_the_scalar_evaluator(interpolation: str, joint: str) -> None:
    base = load_compiled("fuzzy-pd")[joint]
    tol = 4e-3 if interpolation == "triangles" else 2e-2  # bilinear rounds the kinks off
    c = compile_system(base.system, tol=tol, interpolation=interpolation)  # type: ignore[arg-type]
    assert (c.diagonal is None) == (interpolation == "bilinear")
    f = c.scalar(0)
    tab = c.packed(0)
    rng = np.random.default_rng(1)
    (vx, vy) = c.system.inputs
    for _ in range(3000):
        # a quarter of the points outside the universe (clipped like the table clips)
        x = rng.uniform(vx.lo - 0.25 * (vx.hi - vx.lo), vx.hi + 0.25 * (vx.hi - vx.lo))
        y = rng.uniform(vy.lo - 0.25 * (vy.hi - vy.lo), vy.hi + 0.25 * (vy.hi - vy.lo))
        v, bad = rk._lookup(tab, 0, x, y)
        assert bad == 0
        assert abs(v - f(x, y)) <= 1e-12
    # the grid's own corners and edges
    for x in (vx.lo, vx.hi, 0.5 * (vx.lo + vx.hi)):
        for y in (vy.lo, vy.hi, 0.5 * (vy.lo + vy.hi)):
            assert abs(rk._lookup(tab, 0, x, y)[0] - f(x, y)) <= 1e-12


def test_nan_inputs_are_reported() -> None:
    tab = load_compiled("fuzzy-pd")["shoulder"].packed(0)
    assert rk._lookup(tab, 0, math.nan, 0.0)[1] == 1
    assert rk._lookup(tab, 0, 0.0, math.nan)[1] == 2
    assert rk._lookup(tab, 0, 0.0, 0.0)[1] == 0


def test_only_two_input_tables_pack() -> None:
    paper = load_compiled("paper")["shoulder"]
    assert len(paper.axes) == 1
    with pytest.raises(FuzzyDefinitionError):
        paper.packed(0)
