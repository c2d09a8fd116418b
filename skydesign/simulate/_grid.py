"""Neighbour search on a uniform cell grid, compiled by numba (imported only when numba is).

Each point gets the key ``cx * ny + cy`` of its cell (``cell`` metres square in x and y; z is left
to the distance test), and one argsort orders the points by column ``cx`` and, inside a column, by
``cy``. The cells ``(c, cy - k) .. (c, cy + k)`` of a column
are then one contiguous run of the sorted keys, found by two binary searches, so a query scans
``2 k + 1`` runs instead of ``(2 k + 1)**2`` cells. Pairs among the points use the half stencil (the
rest of the own column upward, the next ``k`` columns), so each pair is met once.

Results are the same sets as the k-d tree queries of `kernel` (pairs at distance ``<= r``); the pair
lists are then put in the canonical order of `kernel.canonical_pairs`.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
from numba import njit

#: Compiled, cached, and dividing like numpy: a float division by zero gives inf or nan (numba's
#: default error model raises instead, and pays a zero test on every division: 10 % of a sub-step).
jit = partial(njit, cache=True, error_model="numpy")


@jit()
def _cell_keys(pts, cell):
    """The key of each point's cell and the grid: ``(keys, x0, y0, nx, ny)``."""
    n = pts.shape[0]
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    for i in range(n):
        x0 = min(x0, pts[i, 0])
        y0 = min(y0, pts[i, 1])
        x1 = max(x1, pts[i, 0])
        y1 = max(y1, pts[i, 1])
    if n == 0:
        x0 = y0 = x1 = y1 = 0.0
    nx = int((x1 - x0) / cell) + 1
    ny = int((y1 - y0) / cell) + 1
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        keys[i] = int((pts[i, 0] - x0) / cell) * ny + int((pts[i, 1] - y0) / cell)
    return keys, x0, y0, nx, ny


@jit()
def grid_build(pts, cell):
    """Sort the points by cell: returns ``(order, keys, x0, y0, nx, ny)`` (``keys`` sorted; the order
    of points within a cell does not matter)."""
    keys, x0, y0, nx, ny = _cell_keys(pts, cell)
    order = radix_order(keys)
    return order, keys[order], x0, y0, nx, ny


#: Bits of the key sorted per pass of `radix_order`.
RADIX_BITS = 11


@jit()
def radix_order(keys):
    """The stable order of the non-negative integer ``keys``: a least-significant-digit radix sort,
    ``RADIX_BITS`` per pass, O(n) per pass, as many passes as the largest key needs (faster than
    numpy's argsort on the cell keys and pair keys here, and compiled with its callers)."""
    n = keys.shape[0]
    order = np.arange(n)
    top = 0
    for i in range(n):
        top = max(top, keys[i])
    size = 1 << RADIX_BITS
    count = np.empty(size + 1, dtype=np.int64)
    spare = np.empty(n, dtype=np.int64)
    shift = 0
    while (top >> shift) > 0:
        count[:] = 0
        for i in range(n):
            count[((keys[i] >> shift) & (size - 1)) + 1] += 1
        for d in range(size):
            count[d + 1] += count[d]
        for s in range(n):
            i = order[s]
            d = (keys[i] >> shift) & (size - 1)
            spare[count[d]] = i
            count[d] += 1
        order, spare = spare, order
        shift += RADIX_BITS
    return order


@jit()
def canonical_pairs_numba(pairs, key):
    """`kernel.canonical_pairs`, compiled: the same pairs in the same order (their keys are unique)."""
    m = pairs.shape[0]
    lo = np.empty(m, dtype=np.int64)
    hi = np.empty(m, dtype=np.int64)
    stride = 1
    for i in range(key.shape[0]):
        stride = max(stride, key[i] + 1)
    both = np.empty(m, dtype=np.int64)
    for q in range(m):
        a = pairs[q, 0]
        b = pairs[q, 1]
        if key[a] > key[b]:
            a, b = b, a
        lo[q] = a
        hi[q] = b
        both[q] = key[a] * stride + key[b]
    order = radix_order(both)
    out = np.empty((2, m), dtype=np.int64)  # returned transposed: contiguous columns, as canonical_pairs gives
    for q in range(m):
        out[0, q] = lo[order[q]]
        out[1, q] = hi[order[q]]
    return out.T


@jit(inline="always")
def _run(keys, c, cy_lo, cy_hi, nx, ny):
    """Sorted positions ``[lo, hi)`` of the cells ``(c, cy_lo .. cy_hi)`` (empty off the grid)."""
    if c < 0 or c >= nx:
        return 0, 0
    lo_c = max(cy_lo, 0)
    hi_c = min(cy_hi, ny - 1)
    if lo_c > hi_c:
        return 0, 0
    return _first_above(keys, c * ny + lo_c - 1), _first_above(keys, c * ny + hi_c)


@jit(inline="always")
def _first_above(keys, key):
    """The first position of the sorted ``keys`` holding more than ``key`` (a binary search)."""
    lo = 0
    hi = keys.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] <= key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@jit(inline="always")
def _d2(c0, c1, c2):
    return c0 * c0 + c1 * c1 + c2 * c2


@jit()
def _scan(pts, order, keys, nx, ny, k, r2, out_a, out_b):
    """The pairs within ``sqrt(r2)`` (half stencil): written while ``out_a`` has room; returns their
    number and the least squared distance of every pair scanned.

    The sorted positions of the runs of each stencil column only move forward from one point to the
    next (the keys of both ends of a run grow with the point's key), so they are kept as pointers.
    """
    cap = out_a.shape[0]
    n = order.shape[0]
    lo_p = np.zeros(k + 1, dtype=np.int64)
    hi_p = np.zeros(k + 1, dtype=np.int64)
    m = 0
    best = np.inf
    for s in range(n):
        i = order[s]
        c = keys[s] // ny
        cy = keys[s] - c * ny
        for dc in range(k + 1):
            if c + dc >= nx:
                break
            bot = (c + dc) * ny + max(cy - k, 0)
            top = (c + dc) * ny + min(cy + k, ny - 1)
            lo = lo_p[dc]
            if dc == 0:
                lo = s + 1  # the rest of the own column, upward
            else:
                while lo < n and keys[lo] < bot:
                    lo += 1
                lo_p[dc] = lo
            hi = max(hi_p[dc], lo)
            while hi < n and keys[hi] <= top:
                hi += 1
            hi_p[dc] = hi
            for q in range(lo, hi):
                j = order[q]
                d2 = _d2(pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1], pts[i, 2] - pts[j, 2])
                if d2 < best:
                    best = d2
                if d2 <= r2:
                    if m < cap:
                        out_a[m] = i
                        out_b[m] = j
                    m += 1
    return m, best


@jit()
def grid_pairs(pts, order, keys, nx, ny, cell, r):
    """(m, 2) index pairs of the points within ``r`` of each other (each pair once, any order)."""
    k = max(1, int(math.ceil(r / cell)))
    cap = 8 * order.shape[0] + 16
    while True:
        a = np.empty(cap, dtype=np.int64)
        b = np.empty(cap, dtype=np.int64)
        m = _scan(pts, order, keys, nx, ny, k, r * r, a, b)[0]
        if m <= cap:
            break
        cap = m
    out = np.empty((m, 2), dtype=np.int64)
    for q in range(m):
        out[q, 0] = a[q]
        out[q, 1] = b[q]
    return out


@jit()
def _cross(q, pts, order, keys, x0, y0, nx, ny, cell, k, r2, out_a, out_b):
    """The number of (query, point) pairs within ``sqrt(r2)``, written to ``out_a, out_b`` unless they are empty."""
    fill = out_a.shape[0] > 0
    m = 0
    for i in range(q.shape[0]):
        c = int(math.floor((q[i, 0] - x0) / cell))
        cy = int(math.floor((q[i, 1] - y0) / cell))
        for dc in range(-k, k + 1):
            lo, hi = _run(keys, c + dc, cy - k, cy + k, nx, ny)
            for s in range(lo, hi):
                j = order[s]
                if _d2(q[i, 0] - pts[j, 0], q[i, 1] - pts[j, 1], q[i, 2] - pts[j, 2]) <= r2:
                    if fill:
                        out_a[m] = i
                        out_b[m] = j
                    m += 1
    return m


@jit()
def grid_cross(q, pts, order, keys, x0, y0, nx, ny, cell, r):
    """``(i, j)``: query point ``q[i]`` and grid point ``pts[j]`` within ``r`` of each other."""
    k = max(1, int(math.ceil(r / cell)))
    r2 = r * r
    dummy = np.empty(0, dtype=np.int64)
    m = _cross(q, pts, order, keys, x0, y0, nx, ny, cell, k, r2, dummy, dummy)
    a = np.empty(m, dtype=np.int64)
    b = np.empty(m, dtype=np.int64)
    _cross(q, pts, order, keys, x0, y0, nx, ny, cell, k, r2, a, b)
    return a, b


@jit()
def grid_closest(pts, order, keys, nx, ny, cell):
    """The least distance between two of the points, among pairs within ``cell``; ``inf`` if none."""
    none = np.empty(0, dtype=np.int64)
    best = math.sqrt(_scan(pts, order, keys, nx, ny, np.int64(1), -1.0, none, none)[1])  # not a literal 1: one compiled _scan
    return best if best <= cell else np.inf
