"""Step 6, bends: each chain is split at its remaining bends, but never into an airway shorter than
``min_airway_m`` (a bend next to a shorter piece is removed, the one that moves the line least
first; `prune_bends`)."""

from __future__ import annotations

import heapq
import math

import numpy as np

from skydesign.prepare.tolerances import SAME_POINT_M


def prune_bends(coords_m: np.ndarray, min_length_m: float) -> np.ndarray:
    """The vertices of one chain kept as airway ends: no piece shorter than ``min_length_m``.

    While a piece between two kept vertices is shorter than ``min_length_m`` and one of its ends is
    an interior vertex (a bend), the bend whose removal moves the line least (its distance to the
    chord of its two neighbours) is removed. The chain's two ends are never removed, so a chain
    shorter than ``min_length_m`` becomes one airway.

    Parameters
    ----------
    coords_m : (k, 2) vertices of the chain, metres, its ends first and last.
    min_length_m : shortest airway made at a bend, metres (0: keep every bend).

    Returns
    -------
    (k', 2) the vertices kept.
    """
    c = np.asarray(coords_m, dtype=float)
    if len(c) <= 2 or np.linalg.norm(np.diff(c, axis=0), axis=1).min() >= min_length_m:
        return c
    pts = [(float(x), float(y)) for x, y in c]
    last = len(pts) - 1
    prev = list(range(-1, last))
    nxt = list(range(1, last + 2))
    alive = [True] * len(pts)
    # the shortest piece first, the first along the chain among equals: (length, its first vertex)
    heap = [(math.dist(pts[i], pts[i + 1]), i, i + 1) for i in range(last)]
    heapq.heapify(heap)
    while heap:
        length_m, a, b = heapq.heappop(heap)
        if not (alive[a] and alive[b] and nxt[a] == b):
            continue  # a piece of a bend removed since
        if length_m >= min_length_m:
            break
        cands = [i for i in (a, b) if 0 < i < last]
        if not cands:
            break  # the two ends alone are left
        x = min(cands, key=lambda i: _offset_of(pts[prev[i]], pts[i], pts[nxt[i]]))
        p, q = prev[x], nxt[x]
        alive[x] = False
        nxt[p], prev[q] = q, p
        heapq.heappush(heap, (math.dist(pts[p], pts[q]), p, q))
    return np.array([pt for pt, keep in zip(pts, alive) if keep])


def _offset_of(p: tuple, x: tuple, q: tuple) -> float:
    """Distance from ``x`` to the segment ``[p, q]``."""
    dx, dy = q[0] - p[0], q[1] - p[1]
    t = ((x[0] - p[0]) * dx + (x[1] - p[1]) * dy) / max(dx * dx + dy * dy, SAME_POINT_M**2)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(x[0] - p[0] - t * dx, x[1] - p[1] - t * dy)
