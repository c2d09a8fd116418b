"""Step 7, close points: the nodes of the split chains that are one place become one node.

`merge_close_points`: a bend closer than ``consolidate_tolerance_m`` to a node of another chain
becomes one node with it (coincident bends would be 0° forks); `snap_points_to_airways`: a node that
close to the middle of a foreign airway becomes a node of it (the far end of one carriageway beside
the other); `contract_short_airways`: the two ends of an airway shorter than ``min_airway_m``
between two non-terminal nodes become one intersection; the airways all this makes twice are one
(`merge_duplicate_airways`).
"""

from __future__ import annotations

import heapq

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skydesign.prepare.tolerances import SAME_POINT_M


def merge_close_points(xy_m: np.ndarray, is_bend: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Label of each node: a bend within ``tolerance_m`` of another node becomes one node with it.

    Two bends at one place (two streets that share their first metres) would be two airways at
    0°; a bend within an intersection's reach of a junction or of another street's bend is part of
    that intersection. Junction pairs are left to `consolidate_labels` (which keeps junctions apart
    unless a street joins them). Single linkage over STRtree ``dwithin`` pairs.

    Returns
    -------
    (n,) labels 0 .. k-1 in order of each group's first node.
    """
    n = len(xy_m)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    points = shapely.points(xy_m)
    i, j = shapely.STRtree(points).query(points, predicate="dwithin", distance=max(tolerance_m, SAME_POINT_M))
    sel = (i != j) & (is_bend[i] | is_bend[j])
    _, labels = connected_components(coo_matrix((np.ones(int(sel.sum())), (i[sel], j[sel])), shape=(n, n)), directed=False)
    _, first = np.unique(labels, return_index=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    return relabel[labels]


def snap_points_to_airways(xy_m: np.ndarray, edges: np.ndarray, tolerance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes within ``tolerance_m`` of the middle of a foreign airway, to be made a node of it.

    A node that close to an airway it does not end lies inside that airway's intersection zone
    (C3 fails for every design): typically the far end of one carriageway a few metres beside the
    other, which leaves a fork of a fraction of a degree. The node is kept where it is and the
    airway is split there. Only the middle of an airway counts (both ends farther than
    ``tolerance_m`` from the node's projection); pairs from an STRtree ``dwithin`` query.

    Returns
    -------
    (node, airway, t): each node's nearest foreign airway and the position of its projection along
    it (0 at ``edges[airway, 0]``, 1 at the other end); one row per node at most.
    """
    empty = np.zeros(0, dtype=np.int64)
    if not len(edges) or tolerance_m <= 0:
        return empty, empty, np.zeros(0)
    segs = shapely.linestrings(np.stack([xy_m[edges[:, 0]], xy_m[edges[:, 1]]], axis=1))
    node, airway = shapely.STRtree(segs).query(shapely.points(xy_m), predicate="dwithin", distance=tolerance_m)
    foreign = (edges[airway, 0] != node) & (edges[airway, 1] != node)
    node, airway = node[foreign], airway[foreign]
    p, q = xy_m[edges[airway, 0]], xy_m[edges[airway, 1]]
    d = q - p
    length = np.linalg.norm(d, axis=1)
    t = np.einsum("ij,ij->i", xy_m[node] - p, d) / np.maximum(length, SAME_POINT_M) ** 2
    middle = (t * length > tolerance_m) & ((1 - t) * length > tolerance_m)
    node, airway, t = node[middle], airway[middle], t[middle]
    dist = np.linalg.norm(xy_m[node] - (p[middle] + t[:, None] * d[middle]), axis=1)
    order = np.lexsort((dist, node))
    first = np.r_[True, node[order][1:] != node[order][:-1]] if len(order) else np.zeros(0, dtype=bool)
    pick = order[first]
    return node[pick], airway[pick], t[pick]


def contract_short_airways(xy_m: np.ndarray, edges: np.ndarray, min_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge the two ends of every airway shorter than ``min_length_m`` between two non-terminal nodes.

    Such an airway can never hold its two intersections (C1: each is at least the least radius of a
    straight connection, `least_lengths`), so its ends are one intersection. Shortest first; the
    merged node is at the centroid of the nodes it stands for and the airways at it are measured
    again, so a street of short blocks shrinks block by block, not into one point. An airway with a
    dead end (a node of one airway) is left to `clip_stubs`.

    Parameters
    ----------
    xy_m : (n, 2) node positions, metres.
    edges : (m, 2) node indices of the airways.
    min_length_m : shortest airway kept between two non-terminal nodes, metres (0: none merged).

    Returns
    -------
    (labels, xy_m): (n,) group of each node, 0 .. k-1 in order of first node; (k, 2) group positions.
    """
    n = len(xy_m)
    parent = np.arange(n)
    pos = np.array(xy_m, dtype=float).reshape(n, 2)
    weight = np.ones(n)
    adj: list[set] = [set() for _ in range(n)]
    for p, q in edges:
        if p != q:
            adj[p].add(int(q))
            adj[q].add(int(p))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = int(parent[x])
        return x

    def length(p: int, q: int) -> float:
        return float(np.hypot(*(pos[p] - pos[q])))

    heap = [(length(int(p), int(q)), int(p), int(q)) for p, q in edges if p != q and min_length_m > 0]
    heap = [h for h in heap if h[0] < min_length_m]
    heapq.heapify(heap)
    while heap:
        d, p, q = heapq.heappop(heap)
        p, q = find(p), find(q)
        if p == q or q not in adj[p]:
            continue
        if abs(length(p, q) - d) > 1e-9:
            heapq.heappush(heap, (length(p, q), p, q))
            continue
        if d >= min_length_m or len(adj[p]) < 2 or len(adj[q]) < 2:
            continue
        pos[p] = (weight[p] * pos[p] + weight[q] * pos[q]) / (weight[p] + weight[q])
        weight[p] += weight[q]
        parent[q] = p
        for w in adj[q]:
            adj[w].discard(q)
            if w != p:
                adj[w].add(p)
                adj[p].add(w)
        adj[p].discard(q)
        adj[q] = set()
        for w in adj[p]:
            if length(p, w) < min_length_m:
                heapq.heappush(heap, (length(p, w), p, w))
    roots = np.array([find(i) for i in range(n)], dtype=np.int64)
    _, first, labels = np.unique(roots, return_index=True, return_inverse=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    labels = relabel[labels.ravel()]
    out = np.zeros((len(first), 2))
    out[labels] = pos[roots]
    return labels, out


def merge_duplicate_airways(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One airway per pair of nodes; self-loops dropped.

    Parameters
    ----------
    edges : (m, 2) node labels of each airway piece.

    Returns
    -------
    (unique, of): ``unique`` (k, 2) node pairs, smaller label first, sorted; ``of`` (m,) the row
    of ``unique`` each piece became, -1 for a self-loop.
    """
    lo, hi = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    of = np.full(len(edges), -1, dtype=np.int64)
    live = np.flatnonzero(lo != hi)
    if not len(live):
        return np.zeros((0, 2), dtype=np.int64), of
    unique, inverse = np.unique(np.column_stack([lo[live], hi[live]]), axis=0, return_inverse=True)
    of[live] = inverse.ravel()
    return unique, of
