"""Largest-Triangle-Three-Buckets downsampling (Steinarsson 2013, "Downsampling Time Series for
Visual Representation", MSc thesis, University of Iceland, section 4.2).

Pure numpy. ``lttb_indices(x, y, n_out)`` returns the indices of the kept points: always the
first and the last, then one per bucket, the one forming the largest triangle with the point
kept in the previous bucket and the mean of the next bucket. Several channels sharing one x
axis are handled at once by :func:`lttb_indices_multi` (one bucket loop, per-channel choice).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["lttb", "lttb_indices", "lttb_indices_multi"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _bucket_edges(n: int, n_out: int) -> IntArray:
    """Edges of the ``n_out - 2`` inner buckets over the points 1..n-2 (shape (n_out - 1,))."""
    edges = np.floor(np.linspace(1.0, n - 1.0, n_out - 1)).astype(np.int64)
    edges[-1] = n - 1
    return edges


def lttb_indices_multi(x: FloatArray, ys: FloatArray, n_out: int) -> IntArray:
    """LTTB for ``ys`` of shape (k, n) sharing ``x`` of shape (n,) (strictly increasing is not
    required, but x is the plot's abscissa). Returns kept indices, shape (k, m) with
    ``m = min(n, n_out)``, increasing along each row. ``n_out`` must be >= 3 (or >= n)."""
    x = np.asarray(x, dtype=np.float64)
    ys = np.atleast_2d(np.asarray(ys, dtype=np.float64))
    k, n = ys.shape
    if x.shape != (n,):
        raise ValueError(f"x has shape {x.shape}, expected ({n},)")
    if n_out >= n:
        return np.tile(np.arange(n, dtype=np.int64), (k, 1))
    if n_out < 3:
        raise ValueError(f"n_out must be at least 3 to keep the ends, got {n_out}")
    edges = _bucket_edges(n, n_out)
    nb = n_out - 2
    out = np.empty((k, n_out), dtype=np.int64)
    out[:, 0] = 0
    out[:, -1] = n - 1
    # Mean of every bucket (the "third vertex" of the previous bucket's triangle); the last
    # bucket's successor is the last point.
    counts = np.diff(edges).astype(np.float64)
    csx = np.concatenate(([0.0], np.cumsum(x)))
    csy = np.concatenate((np.zeros((k, 1)), np.cumsum(ys, axis=1)), axis=1)
    mean_x = (csx[edges[1:]] - csx[edges[:-1]]) / counts
    mean_y = (csy[:, edges[1:]] - csy[:, edges[:-1]]) / counts
    next_x = np.append(mean_x[1:], x[-1])
    next_y = np.concatenate((mean_y[:, 1:], ys[:, -1:]), axis=1)
    rows = np.arange(k)
    ax = np.full(k, x[0])
    ay = ys[:, 0].copy()
    for b in range(nb):
        lo, hi = int(edges[b]), int(edges[b + 1])
        bx = x[lo:hi]
        by = ys[:, lo:hi]
        cx, cy = next_x[b], next_y[:, b]
        # Twice the triangle area (a, b, c); the constant factor does not change the argmax.
        area = np.abs(
            (ax - cx)[:, None] * (by - ay[:, None]) - (ax[:, None] - bx) * (cy - ay)[:, None]
        )
        pick = np.argmax(area, axis=1)
        idx = lo + pick
        out[:, b + 1] = idx
        ax = x[idx]
        ay = ys[rows, idx]
    return out


def lttb_indices(x: FloatArray, y: FloatArray, n_out: int) -> IntArray:
    """LTTB for one series: indices (shape (min(n, n_out),)) of the kept points."""
    return lttb_indices_multi(x, np.asarray(y, dtype=np.float64)[None, :], n_out)[0]


def lttb(x: FloatArray, y: FloatArray, n_out: int) -> tuple[FloatArray, FloatArray]:
    """Downsampled ``(x, y)`` of one series."""
    idx = lttb_indices(x, y, n_out)
    return np.asarray(x)[idx], np.asarray(y)[idx]
