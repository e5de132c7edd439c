"""The paper's valve mapping (section 2.2.2) and the hold / vent commands."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controller.control.valves import (
    couple_to_duty,
    exhaust_index,
    hold_duty,
    paper_mapping,
    supply_index,
    vent_duty,
)

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(st.lists(any_float, min_size=4, max_size=4))
def test_no_couple_ever_has_supply_and_exhaust_open(u: list[float]) -> None:
    d = couple_to_duty(np.array(u))
    assert d.shape == (8,)
    assert np.isfinite(d).all()
    assert ((d >= 0) & (d <= 1)).all()
    for c in range(4):
        assert not (d[supply_index(c)] > 0 and d[exhaust_index(c)] > 0)


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4))
def test_duty_equals_command_magnitude_on_the_right_valve(u: list[float]) -> None:
    d = couple_to_duty(np.array(u))
    for c, uc in enumerate(u):
        if uc > 0:
            assert d[2 * c] == pytest.approx(uc) and d[2 * c + 1] == 0
        elif uc < 0:
            assert d[2 * c + 1] == pytest.approx(-uc) and d[2 * c] == 0
        else:
            assert d[2 * c] == 0 and d[2 * c + 1] == 0


def test_known_values_and_valve_order() -> None:
    d = couple_to_duty(np.array([0.5, -0.25, 1.0, -1.0]))
    np.testing.assert_array_equal(d, [0.5, 0, 0, 0.25, 1.0, 0, 0, 1.0])


def test_non_finite_closes_and_out_of_range_clips() -> None:
    d = couple_to_duty(np.array([np.nan, np.inf, -np.inf, 3.0]))
    np.testing.assert_array_equal(d, [0, 0, 0, 0, 0, 0, 1.0, 0])


def test_out_buffer_is_reused() -> None:
    buf = np.full(8, 7.0)
    d = couple_to_duty(np.array([0.1, 0.0, -0.2, 0.0]), out=buf)
    assert d is buf
    np.testing.assert_allclose(buf, [0.1, 0, 0, 0, 0, 0.2, 0, 0])


def test_bad_shape_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        couple_to_duty(np.zeros(3))
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        paper_mapping(np.zeros(4))


@given(st.lists(any_float, min_size=2, max_size=2))
def test_paper_mapping_antagonist_gets_the_opposite(uj: list[float]) -> None:
    u = paper_mapping(np.array(uj))
    for j in (0, 1):
        assert u[2 * j] == -u[2 * j + 1]
        assert -1 <= u[2 * j] <= 1
    d = couple_to_duty(u)
    # when the flexion couple is supplied the extension couple is exhausted, and vice versa
    for j in (0, 1):
        assert (d[4 * j] > 0) == (d[4 * j + 3] > 0)
        assert (d[4 * j + 1] > 0) == (d[4 * j + 2] > 0)


def test_paper_mapping_values() -> None:
    np.testing.assert_array_equal(paper_mapping(np.array([0.4, -0.7])), [0.4, -0.4, -0.7, 0.7])


def test_hold_closes_everything() -> None:
    np.testing.assert_array_equal(hold_duty(), np.zeros(8))
    buf = np.ones(8)
    assert hold_duty(buf) is buf and not buf.any()


def test_vent_opens_only_exhaust_valves() -> None:
    d = vent_duty(0.3)
    np.testing.assert_allclose(d[1::2], 0.3)
    assert not d[0::2].any()
    d = vent_duty(np.array([0.1, np.nan, -1.0, 2.0]))
    np.testing.assert_allclose(d, [0, 0.1, 0, 0, 0, 0, 0, 1.0])
