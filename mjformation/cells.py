"""Cell lists: near pairs of points in the plane in O(N) (compiled, no allocation beyond N).

Points are binned into square cells of side `cell` (at least the distance asked about); the
points within that distance of a point lie in its own cell or the eight around it. A cell is named
by one integer key (its column and row, clipped to ±2³⁰ so that any finite or infinite coordinate
has a key: far-away points share the border cells, which costs time, never a missed pair), and
the points sorted by key, so that a cell's points are found by binary search.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_CLIP = 2 ** 30
_SPAN = 2 ** 31 + 1


@numba.njit(cache=True, nogil=True, inline="always")
def _coord(x, cell):
    c = math.floor(x / cell) if math.isfinite(x) else (_CLIP if x > 0 else -_CLIP)  # NaN: the lower border
    return int(min(max(c, -_CLIP), _CLIP))


@numba.njit(cache=True, nogil=True, inline="always")
def key_of(cx, cy):
    return (cx + _CLIP) * _SPAN + (cy + _CLIP)


@numba.njit(cache=True, nogil=True)
def sort_into_cells(pts, cell, keys, order):
    """keys[q] (sorted) and order[q] (the point index) of the points `pts` (K, 2) binned by `cell`."""
    k = pts.shape[0]
    raw = np.empty(k, dtype=np.int64)
    for p in range(k):
        raw[p] = key_of(_coord(pts[p, 0], cell), _coord(pts[p, 1], cell))
    idx = np.argsort(raw, kind="mergesort")
    for q in range(k):
        order[q] = idx[q]
        keys[q] = raw[idx[q]]


@numba.njit(cache=True, nogil=True, inline="always")
def cell_range(keys, cx, cy):
    """The slice [lo, hi) of the sorted `keys` in cell (cx, cy)."""
    key = key_of(cx, cy)
    return np.searchsorted(keys, key), np.searchsorted(keys, key, side="right")


@numba.njit(cache=True, nogil=True, inline="always")
def column_range(keys, cx, cy0, cy1):
    """The slice [lo, hi) of the sorted `keys` in cells (cx, cy0) to (cx, cy1): the cells of one
    column are consecutive keys, so they are one slice (two searches instead of two per cell)."""
    return np.searchsorted(keys, key_of(cx, cy0)), np.searchsorted(keys, key_of(cx, cy1), side="right")


@numba.njit(cache=True, nogil=True, inline="always")
def coords(x, y, cell):
    return _coord(x, cell), _coord(y, cell)


def cells_of(pts: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """(sorted keys, order) of points (K, 2) binned into cells of side `cell`."""
    pts = np.ascontiguousarray(pts, dtype=float).reshape(-1, 2)
    keys, order = np.empty(len(pts), dtype=np.int64), np.empty(len(pts), dtype=np.intp)
    sort_into_cells(pts, float(cell), keys, order)
    return keys, order


@numba.njit(cache=True, nogil=True)
def _count_near(pts, keys, order, cell, queries, radius, out_start):
    """Number of points within `radius` (≤ cell) of each query point: out_start[q + 1]."""
    out_start[0] = 0
    for q in range(queries.shape[0]):
        cx, cy = coords(queries[q, 0], queries[q, 1], cell)
        c = 0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                lo, hi = cell_range(keys, cx + dx, cy + dy)
                for s in range(lo, hi):
                    p = order[s]
                    ex, ey = pts[p, 0] - queries[q, 0], pts[p, 1] - queries[q, 1]
                    if ex * ex + ey * ey <= radius * radius:
                        c += 1
        out_start[q + 1] = out_start[q] + c


@numba.njit(cache=True, nogil=True)
def _fill_near(pts, keys, order, cell, queries, radius, out_start, out):
    for q in range(queries.shape[0]):
        cx, cy = coords(queries[q, 0], queries[q, 1], cell)
        c = out_start[q]
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                lo, hi = cell_range(keys, cx + dx, cy + dy)
                for s in range(lo, hi):
                    p = order[s]
                    ex, ey = pts[p, 0] - queries[q, 0], pts[p, 1] - queries[q, 1]
                    if ex * ex + ey * ey <= radius * radius:
                        out[c] = p
                        c += 1
        out[out_start[q]:c].sort()


def near(pts: np.ndarray, queries: np.ndarray, radius: float, cells=None) -> tuple[np.ndarray, np.ndarray]:
    """(query, point) index pairs with |point − query| ≤ radius, sorted by query then point.
    `cells`: the points' `cells_of(pts, radius)`, to reuse."""
    pts = np.ascontiguousarray(pts, dtype=float).reshape(-1, 2)
    queries = np.ascontiguousarray(queries, dtype=float).reshape(-1, 2)
    radius = float(radius)
    cell = radius if radius > 0 else 1.0
    keys, order = cells if cells is not None else cells_of(pts, cell)
    start = np.empty(len(queries) + 1, dtype=np.intp)
    _count_near(pts, keys, order, cell, queries, radius, start)
    out = np.empty(start[-1], dtype=np.intp)
    _fill_near(pts, keys, order, cell, queries, radius, start, out)
    return np.repeat(np.arange(len(queries), dtype=np.intp), np.diff(start)), out
