"""LTTB downsampling: at most max_points, ends kept, extremes kept, properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from backend.telemetry.lttb import lttb, lttb_indices, lttb_indices_multi


def test_keeps_spikes_and_extremes() -> None:
    rng = np.random.default_rng(1)
    n = 200_000
    x = np.arange(n) / 500.0
    y = np.sin(0.5 * x) + rng.normal(0, 0.01, n)
    y[70_000] = 4.0  # a one-sample spike (e.g. a sensor glitch or a limit hit)
    y[150_000] = -5.0
    xs, ys = lttb(x, y, 1000)
    assert len(xs) == 1000
    assert ys.max() == 4.0 and ys.min() == -5.0
    assert xs[0] == x[0] and xs[-1] == x[-1]


def test_small_input_is_returned_whole() -> None:
    x = np.arange(10.0)
    np.testing.assert_array_equal(lttb_indices(x, x**2, 100), np.arange(10))
    np.testing.assert_array_equal(lttb_indices(x, x**2, 10), np.arange(10))


def test_rejects_too_few_points() -> None:
    with pytest.raises(ValueError):
        lttb_indices(np.arange(10.0), np.arange(10.0), 2)


def test_multi_equals_single() -> None:
    rng = np.random.default_rng(2)
    x = np.cumsum(rng.uniform(0.5, 1.5, 5000))
    ys = rng.normal(size=(3, 5000)).cumsum(axis=1)
    multi = lttb_indices_multi(x, ys, 300)
    for k in range(3):
        np.testing.assert_array_equal(multi[k], lttb_indices(x, ys[k], 300))


@settings(max_examples=100, deadline=None)
@given(
    hnp.arrays(np.float64, st.integers(3, 3000), elements=st.floats(-1e6, 1e6)),
    st.integers(3, 500),
)
def test_properties(y: np.ndarray, n_out: int) -> None:
    x = np.arange(y.shape[0], dtype=np.float64)
    idx = lttb_indices(x, y, n_out)
    assert len(idx) == min(n_out, len(y))
    assert idx[0] == 0 and idx[-1] == len(y) - 1
    assert np.all(np.diff(idx) > 0)
