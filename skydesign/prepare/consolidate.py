"""Step 2, consolidation: junction nodes closer than ``consolidate_tolerance_m``, and the ends of the
two one-way carriageways of one street, become one intersection at the centroid of the union of
their buffers (as osmnx ``consolidate_intersections``); `rewire` moves the streets onto it and
drops the street geometry inside the junction area.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skydesign.prepare.tolerances import SAME_POINT_M


def consolidate_labels(xy_m: np.ndarray, u: np.ndarray, v: np.ndarray, tolerance_m: float,
                       links: np.ndarray | None = None) -> np.ndarray:
    """Cluster label of each node: junctions closer than ``tolerance_m`` form one intersection.

    Nodes within ``tolerance_m`` of each other are joined (single linkage over `proximity_pairs`;
    the same as buffering each node by ``tolerance_m / 2`` and taking the union, so osmnx's
    ``tolerance`` is half of this). As in osmnx, a cluster whose nodes are not joined to
    each other by streets is split into its street-connected parts.

    Parameters
    ----------
    xy_m : (n, 2) node positions, metres.
    u, v : (m,) node indices of the street edges.
    tolerance_m : consolidation distance, metres (0 merges only coincident nodes).
    links : (k, 2) node pairs joined whatever their distance (`dual_carriageway_links`).

    Returns
    -------
    (n,) int labels 0 .. k-1, numbered in order of each cluster's first node.
    """
    n = len(xy_m)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    i, j = proximity_pairs(xy_m, max(tolerance_m, 0.0))
    _, proximity = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    inside = proximity[u] == proximity[v]
    streets = coo_matrix((np.ones(int(inside.sum())), (u[inside], v[inside])), shape=(n, n))
    # street-connected parts of each proximity cluster (the edges join same-cluster nodes only);
    # coincident nodes are one point whether or not a street joins them
    same = np.linalg.norm(xy_m[i] - xy_m[j], axis=1) <= SAME_POINT_M
    coincident = coo_matrix((np.ones(int(same.sum())), (i[same], j[same])), shape=(n, n))
    links = np.zeros((0, 2), dtype=np.int64) if links is None else np.asarray(links, dtype=np.int64).reshape(-1, 2)
    linked = coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(n, n))
    _, labels = connected_components(streets + coincident + linked, directed=False)
    return labels_by_first(labels)


def labels_by_first(group: np.ndarray) -> np.ndarray:
    """(n,) the groups of ``group`` (any integers) numbered 0 .. k-1 in order of their first member."""
    _, first, inverse = np.unique(group, return_index=True, return_inverse=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    return relabel[inverse.ravel()]


#: Pairs per point above which `proximity_pairs` stops listing every pair within the distance and
#: triangulates (a cluster of many points at one place: every pair of them is within it).
PROXIMITY_PAIRS_PER_POINT = 32

#: Points per STRtree query of `proximity_pairs` (the pairs listed before it may stop).
PROXIMITY_CHUNK = 256


def proximity_pairs(xy_m: np.ndarray, distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(i, j)`` of points within ``distance_m`` whose connected components are those of all
    such pairs (single linkage), in O(n log n) however dense the points.

    Every pair within the distance from an STRtree (GEOS ``dwithin``), while they are at most
    `PROXIMITY_PAIRS_PER_POINT` per point; more, and it gives `_triangulated_pairs` instead.
    """
    points = shapely.points(xy_m)
    tree = shapely.STRtree(points)
    found, total = [], 0
    for lo in range(0, len(points), PROXIMITY_CHUNK):
        k, j = tree.query(points[lo:lo + PROXIMITY_CHUNK], predicate="dwithin", distance=distance_m)
        found.append((k + lo, j))
        total += len(k)
        if total > PROXIMITY_PAIRS_PER_POINT * len(points):
            return _triangulated_pairs(xy_m, points, tree, distance_m)
    if not found:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate([f[0] for f in found]).astype(np.int64), np.concatenate([f[1] for f in found]).astype(np.int64)


def _triangulated_pairs(xy_m: np.ndarray, points: np.ndarray, tree: shapely.STRtree, distance_m: float):
    """`proximity_pairs` from the Delaunay triangulation of the distinct points (GEOS): its edges
    within the distance (the Euclidean minimum spanning tree is a subgraph of the triangulation, so
    its edges within the distance join what all pairs within it join), each repeated point paired
    with the first of its place, and, for any point the triangulation leaves out, every pair within
    the distance from the STRtree."""
    n = len(xy_m)
    place, first, of = np.unique(xy_m, axis=0, return_index=True, return_inverse=True)
    of = of.ravel()
    repeat = np.flatnonzero(first[of] != np.arange(n))
    pairs = [(repeat, first[of[repeat]])]
    key = place[:, 0] + 1j * place[:, 1]  # sorted as the rows are (x, then y)
    ends = shapely.get_coordinates(shapely.delaunay_triangles(shapely.multipoints(place), only_edges=True))
    at = np.minimum(np.searchsorted(key, ends[:, 0] + 1j * ends[:, 1]), len(place) - 1)
    found = (place[at] == ends).all(axis=1)
    a, b, known = first[at[0::2]], first[at[1::2]], found[0::2] & found[1::2]
    near = shapely.dwithin(points[a[known]], points[b[known]], distance_m)
    pairs.append((a[known][near], b[known][near]))
    seen = np.zeros(len(place), dtype=bool)
    seen[at[0::2][known]] = seen[at[1::2][known]] = True
    left_out = first[~seen] if len(place) > 1 else np.zeros(0, dtype=np.int64)
    if len(left_out):
        k, j = tree.query(points[left_out], predicate="dwithin", distance=distance_m)
        pairs.append((left_out[k], j))
    return np.concatenate([p[0] for p in pairs]).astype(np.int64), np.concatenate([p[1] for p in pairs]).astype(np.int64)


def cluster_geometry(xy_m: np.ndarray, labels: np.ndarray, tolerance_m: float):
    """Centre (metres), junction area (polygon; None for single nodes) and size of each cluster.

    The centre of a cluster of two or more nodes is the centroid of the union of the nodes'
    ``tolerance_m / 2`` buffers (osmnx: buffer, union, centroid).
    """
    k = int(labels.max()) + 1 if len(labels) else 0
    size = np.bincount(labels, minlength=k)
    centre = np.zeros((k, 2))
    node_of = np.full(k, -1)
    node_of[labels] = np.arange(len(labels))
    single = size == 1
    centre[single] = xy_m[node_of[single]]
    areas = np.full(k, None, dtype=object)
    multi = np.flatnonzero(~single)
    if len(multi):
        buffers = shapely.buffer(shapely.points(xy_m), max(tolerance_m / 2.0, SAME_POINT_M))
        order = np.argsort(labels, kind="stable")
        bounds = np.concatenate([[0], np.cumsum(size)])
        for c in multi:
            area = shapely.union_all(buffers[order[bounds[c]:bounds[c + 1]]])
            areas[c] = area
            cen = shapely.centroid(area)
            centre[c] = (shapely.get_x(cen), shapely.get_y(cen))
    return centre, areas, size


def rewire(lines_m: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray, areas: np.ndarray):
    """Move each line's ends to its intersections' centres, dropping the interior vertices that
    lie inside a consolidated junction area next to that end.

    Returns the new lines and the number of interior vertices dropped from each.
    """
    out = lines_m.copy()  # an end at a single node is already on it: only cluster ends move
    dropped = np.zeros(len(lines_m), dtype=np.int64)
    has_area = np.array([x is not None for x in areas], dtype=bool)
    moved = np.flatnonzero(has_area[a] | has_area[b])
    for e in moved:
        c = shapely.get_coordinates(lines_m[e])[1:-1]
        n0 = len(c)
        if len(c) and areas[a[e]] is not None:
            inside = shapely.contains_xy(areas[a[e]], c[:, 0], c[:, 1])
            c = c[:0] if inside.all() else c[np.argmin(inside):]
        if len(c) and areas[b[e]] is not None:
            inside = shapely.contains_xy(areas[b[e]], c[::-1, 0], c[::-1, 1])
            c = c[:0] if inside.all() else c[:len(c) - np.argmin(inside)]
        dropped[e] = n0 - len(c)
        out[e] = shapely.linestrings(np.vstack([centre[a[e]], c, centre[b[e]]]))
    return out, dropped
