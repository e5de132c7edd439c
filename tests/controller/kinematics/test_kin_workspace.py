"""Workspace: sampling, exact bounding box, boundary polygon, membership, singularity margin."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.kinematics import fk_batch, jacobian_batch
from controller.kinematics.workspace import (
    manipulability,
    point_in_workspace,
    sample_workspace,
    singularity_distance,
    workspace_bbox,
    workspace_boundary,
)
from controller.model import JointLimits, default_robot

M = default_robot()
DEG = math.pi / 180.0


def test_sample_count_and_the_papers_1435() -> None:
    """The paper (sec. 2.1.2) reports 1435 positions for a 5 deg sweep of both joints.

    Our grid over the stated ranges, both limits included, is 41 (shoulder -110..90) x 33
    (elbow 0..160) = 1353, and FK is one-to-one there, so 1353 distinct positions. No reading
    of the stated ranges gives 1435: excluding both ends 39 x 31 = 1209, half-open 40 x 32 =
    1280. 1435 = 5 x 7 x 41 factors only as 41 x 35 with a plausible shoulder count, i.e. 35
    elbow values, a 170 deg elbow sweep at 5 deg (for example 0..170 deg, which also gives 1435
    distinct positions, checked below). We therefore take the paper's figure to come from a
    wider elbow sweep than the 0..160 deg range it states, and keep 1353 for our robot.
    """
    q, p = sample_workspace(M, 5 * DEG)
    assert q.shape == (1353, 2) and p.shape == (1353, 2)
    assert len(np.unique(np.round(p, 9), axis=0)) == 1353
    assert np.allclose(fk_batch(q, M.l1, M.l2), p)
    assert q[0].tolist() == [M.shoulder.lower, M.elbow.lower]
    assert q[-1] == pytest.approx([M.shoulder.upper, M.elbow.upper])
    wide = dataclasses.replace(M, elbow=JointLimits("elbow", 0.0, 170 * DEG))
    _, pw = sample_workspace(wide, 5 * DEG)
    assert len(pw) == 1435
    assert len(np.unique(np.round(pw, 9), axis=0)) == 1435


def test_bbox_is_exact_and_matches_the_papers_1600_mm_height() -> None:
    box = workspace_bbox(M)
    assert box.x_max == pytest.approx(0.820)  # arm straight forward
    assert box.y_max == pytest.approx(0.820)  # straight up
    assert box.y_min == pytest.approx(-0.820)  # straight down
    assert box.x_min == pytest.approx(-0.385)  # q = (90, 90) deg: forearm pointing back
    # Paper, sec. 4: "the vertical dimension of the working volume equal to 1600 mm" (ours
    # 1640 mm: the paper rounds).
    assert box.y_max - box.y_min == pytest.approx(1.64)
    _, p = sample_workspace(M, 0.25 * DEG)
    assert p[:, 0].min() >= box.x_min - 1e-12 and p[:, 0].max() <= box.x_max + 1e-12
    assert p[:, 1].min() >= box.y_min - 1e-12 and p[:, 1].max() <= box.y_max + 1e-12
    assert p[:, 0].min() == pytest.approx(box.x_min, abs=1e-4)
    assert p[:, 1].min() == pytest.approx(box.y_min, abs=1e-4)


def _segments_intersect(poly: np.ndarray) -> int:
    """Number of pairs of non-adjacent edges of a closed polygon that intersect (vectorised)."""
    a, b = poly[:-1], poly[1:]
    n = len(a)

    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.sign(
            (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        )

    A, B = a[:, None], b[:, None]
    C, D = a[None, :], b[None, :]
    cross = (orient(A, B, C) * orient(A, B, D) < 0) & (orient(C, D, A) * orient(C, D, B) < 0)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # first and last edges share the closing vertex
    return int(cross[i[keep], j[keep]].sum())


def _inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Even-odd rule; True also for points on an edge (within 1e-12 m)."""
    a, b = poly[:-1], poly[1:]
    x, y = pts[:, 0:1], pts[:, 1:2]
    crosses = ((a[:, 1] > y) != (b[:, 1] > y)) & (
        x < (b[:, 0] - a[:, 0]) * (y - a[:, 1]) / (b[:, 1] - a[:, 1] + 1e-300) + a[:, 0]
    )
    inside = crosses.sum(axis=1) % 2 == 1
    ab = b - a
    t = np.clip(((pts[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    dist = np.linalg.norm(pts[:, None, :] - (a + t[..., None] * ab), axis=-1).min(axis=1)
    out: np.ndarray = inside | (dist < 1e-12)
    return out


@pytest.mark.parametrize("step_deg", range(1, 31))
def test_boundary_is_a_simple_closed_ccw_polygon_containing_the_samples(step_deg: int) -> None:
    """Without the extra vertices near the cusp at (q1_min, q2 = 0) (see
    workspace_boundary), steps such as 4, 6, 7, 8, 9, 12 and 15 deg gave a self-crossing polygon."""
    poly = workspace_boundary(M, step_deg * DEG)
    assert np.array_equal(poly[0], poly[-1])
    assert len(np.unique(np.round(poly[:-1], 12), axis=0)) == len(poly) - 1
    assert _segments_intersect(poly) == 0
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1])
    assert area > 0  # FK preserves orientation (det J = l1 l2 sin q2 >= 0)
    _, p = sample_workspace(M, step_deg * DEG)
    assert _inside(poly, p).all()
    # and points well outside are not inside
    assert not _inside(poly, np.array([[0.0, 0.0], [1.0, 0.0], [-0.5, -0.5]])).any()


def test_boundary_crossing_detector_can_fail() -> None:
    bow_tie = np.array([[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]], dtype=float)
    assert _segments_intersect(bow_tie) == 1


qs = st.tuples(
    st.floats(M.shoulder.lower, M.shoulder.upper), st.floats(M.elbow.lower, M.elbow.upper)
)


@settings(max_examples=100, deadline=None)
@given(st.lists(qs, min_size=1, max_size=30))
def test_point_in_workspace_for_fk_images(qlist: list[tuple[float, float]]) -> None:
    p = fk_batch(np.array(qlist), M.l1, M.l2)
    assert point_in_workspace(p, M).all()


def test_point_in_workspace_rejects_outside_and_out_of_limit_points() -> None:
    outside = np.array(
        [
            [0.9, 0.0],  # beyond reach
            [0.0, 0.0],  # inner dead zone
            [np.nan, 0.3],
            fk_batch(np.array([120 * DEG, 10 * DEG]), M.l1, M.l2),  # shoulder beyond 90 deg
            fk_batch(np.array([-170 * DEG, 30 * DEG]), M.l1, M.l2),  # behind, below -110 deg
        ]
    )
    assert not point_in_workspace(outside, M).any()
    grid = np.zeros((3, 4, 2))
    grid[..., 0] = 0.5
    assert point_in_workspace(grid, M).shape == (3, 4)
    assert point_in_workspace(grid, M).all()


@settings(max_examples=200, deadline=None)
@given(st.floats(-4.0, 4.0), st.floats(-7.0, 7.0))
def test_singularity_distance_and_manipulability(q1: float, q2: float) -> None:
    q = np.array([q1, q2])
    d = float(singularity_distance(q))
    assert 0.0 <= d <= math.pi / 2 + 1e-12
    assert d == pytest.approx(min(abs(q2 - k * math.pi) for k in range(-3, 4)), abs=1e-12)
    det = abs(np.linalg.det(jacobian_batch(q, M.l1, M.l2)))
    assert float(manipulability(q, M, normalised=False)) == pytest.approx(det, abs=1e-12)
    assert float(manipulability(q)) == pytest.approx(math.sin(d), abs=1e-12)


def test_singularity_margin_on_the_robot() -> None:
    q = np.array([[0.3, 0.0], [0.3, 160 * DEG], [-1.0, 90 * DEG], [0.0, 20 * DEG]])
    assert singularity_distance(q) == pytest.approx([0.0, 20 * DEG, 90 * DEG, 20 * DEG])
    with pytest.raises(ValueError, match="model"):
        manipulability(q, normalised=False)
