"""Largest-Triangle-Three-Buckets downsampling (Steinarsson 2013, "Downsampling Time Series for
Visual Representation", MSc thesis, University of Iceland, section 4.2).

``lttb_indices(x, y, n_out)`` returns the indices of the kept points: always the first and the
last, then one per bucket, the one forming the largest triangle with the point kept in the
previous bucket and the mean of the next bucket. :func:`lttb_indices_multi` does several
channels sharing one x axis.

The bucket loop is sequential (each choice depends on the previous one); it runs as a numba
kernel (compiled once, cached on disk) and falls back to the numpy reference
(:func:`lttb_indices_multi_numpy`, same result) when numba is unavailable or disabled.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["lttb", "lttb_indices", "lttb_indices_multi", "lttb_indices_multi_numpy"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _bucket_edges(n: int, n_out: int) -> IntArray:
    """Edges of the ``n_out - 2`` inner buckets over the points 1..n-2 (shape (n_out - 1,))."""
    edges = np.floor(np.linspace(1.0, n - 1.0, n_out - 1)).astype(np.int64)
    edges[-1] = n - 1
    return edges


def _check(x: FloatArray, ys: FloatArray, n_out: int) -> tuple[FloatArray, FloatArray, bool]:
    x = np.ascontiguousarray(x, dtype=np.float64)
    ys = np.ascontiguousarray(np.atleast_2d(np.asarray(ys, dtype=np.float64)))
    n = ys.shape[1]
    if x.shape != (n,):
        raise ValueError(f"x has shape {x.shape}, expected ({n},)")
    if n_out < n and n_out < 3:
        raise ValueError(f"n_out must be at least 3 to keep the ends, got {n_out}")
    return x, ys, n_out >= n


def lttb_indices_multi(x: FloatArray, ys: FloatArray, n_out: int) -> IntArray:
    """LTTB for ``ys`` of shape (k, n) sharing ``x`` of shape (n,) (x is the plot's abscissa,
    normally increasing). Returns kept indices, shape (k, m) with ``m = min(n, n_out)``,
    increasing along each row. ``n_out`` must be >= 3 (or >= n)."""
    x, ys, whole = _check(x, ys, n_out)
    k, n = ys.shape
    if whole:
        return np.tile(np.arange(n, dtype=np.int64), (k, 1))
    kernel = _kernel()
    if kernel is None:
        return lttb_indices_multi_numpy(x, ys, n_out)
    edges = _bucket_edges(n, n_out)
    out = np.empty((k, n_out), dtype=np.int64)
    for row in range(k):
        out[row] = kernel(x, ys[row], edges)
    return out


def lttb_indices_multi_numpy(x: FloatArray, ys: FloatArray, n_out: int) -> IntArray:
    """The numpy reference of :func:`lttb_indices_multi` (same arguments, same result)."""
    x, ys, whole = _check(x, ys, n_out)
    k, n = ys.shape
    if whole:
        return np.tile(np.arange(n, dtype=np.int64), (k, 1))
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


_KERNEL: object = None


def _kernel() -> object:
    """The compiled bucket loop (``f(x, y, edges) -> indices``), or None without numba."""
    global _KERNEL
    if _KERNEL is None:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a core dependency
            _KERNEL = False
            return None
        if numba.config.DISABLE_JIT:
            _KERNEL = False
            return None
        _KERNEL = numba.njit(cache=True, nogil=True)(_lttb_loop)
    return _KERNEL or None


def _lttb_loop(x: FloatArray, y: FloatArray, edges: IntArray) -> IntArray:
    """One channel: ``edges`` (nb + 1,) from :func:`_bucket_edges`; returns (nb + 2,) indices."""
    nb = edges.shape[0] - 1
    n = x.shape[0]
    out = np.empty(nb + 2, dtype=np.int64)
    out[0] = 0
    out[nb + 1] = n - 1
    a = 0
    for b in range(nb):
        lo = edges[b]
        hi = edges[b + 1]
        if b + 1 < nb:
            nlo = edges[b + 1]
            nhi = edges[b + 2]
            cx = 0.0
            cy = 0.0
            for i in range(nlo, nhi):
                cx += x[i]
                cy += y[i]
            cx /= nhi - nlo
            cy /= nhi - nlo
        else:
            cx = x[n - 1]
            cy = y[n - 1]
        ax = x[a]
        ay = y[a]
        best = -1.0
        pick = lo
        for i in range(lo, hi):
            area = abs((ax - cx) * (y[i] - ay) - (ax - x[i]) * (cy - ay))
            if area > best:
                best = area
                pick = i
        out[b + 1] = pick
        a = pick
    return out
