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

from skydesign.geometry import distinct, ranges
from skydesign.prepare.tolerances import SAME_POINT_M


def consolidate_labels(xy_m: np.ndarray, u: np.ndarray, v: np.ndarray, tolerance_m: float,
                       links: np.ndarray | None = None) -> np.ndarray:
    """Cluster label of each node: junctions closer than ``tolerance_m`` form one intersection.

    Nodes within ``tolerance_m`` of each other are joined (single linkage over `proximity_pairs`;
    the same as buffering each node by ``tolerance_m / 2`` and taking the union, so osmnx's
    ``tolerance`` is half of this). As in osmnx, a cluster whose nodes are not joined to
    each other by streets is split into its street-connected parts; nodes within `SAME_POINT_M` of
    each other (and of the tolerance) are one point whether or not a street joins them.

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
    tree = shapely.STRtree(shapely.points(xy_m))
    tolerance_m = max(tolerance_m, 0.0)
    i, j = proximity_pairs(xy_m, tolerance_m, tree)
    _, proximity = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    inside = proximity[u] == proximity[v]
    streets = coo_matrix((np.ones(int(inside.sum())), (u[inside], v[inside])), shape=(n, n))
    # street-connected parts of each proximity cluster (the edges join same-cluster nodes only);
    # coincident nodes are one point whether or not a street joins them
    i, j = proximity_pairs(xy_m, min(tolerance_m, SAME_POINT_M), tree)
    coincident = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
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
#: gives `_grid_pairs` instead (a cluster of many points at one place: every pair of them is within it).
PROXIMITY_PAIRS_PER_POINT = 32

#: Points per STRtree query of `proximity_pairs` (the pairs listed before it may stop).
PROXIMITY_CHUNK = 256

#: Side of `_grid_pairs`' cells as a fraction of the distance: a cell's diagonal (0.85 of it) is
#: within the distance with room for rounding, and two points within it are at most 2 cells apart.
GRID_CELL_FRACTION = 0.6

#: Relative widening of `_grid_pairs`' nearest-point searches (and absolute, metres), so that
#: rounding never hides a point the GEOS test keeps.
GRID_SLACK = 1e-9

#: Cells along an axis at most (the points' extent over the cell side) for `_grid_pairs`: below it
#: the rounding of a cell's number is under 0.1 % of a cell.
GRID_MAX_CELLS = 2.0 ** 40


def proximity_pairs(xy_m: np.ndarray, distance_m: float,
                    tree: shapely.STRtree | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(i, j)`` of points within ``distance_m`` whose connected components are those of all
    such pairs (single linkage), in O(n log n) however dense the points.

    "Within" is GEOS ``dwithin`` (distance at most ``distance_m``). Every pair within the distance
    from an STRtree (``tree``, of ``shapely.points(xy_m)``, built when not given), while they are at
    most `PROXIMITY_PAIRS_PER_POINT` per point; more, and it gives `_grid_pairs` instead.
    """
    tree = shapely.STRtree(shapely.points(xy_m)) if tree is None else tree
    points = tree.geometries
    gridded = len(xy_m) > 0 and (distance_m == 0 or np.ptp(xy_m, axis=0).max() < GRID_MAX_CELLS * GRID_CELL_FRACTION * distance_m)
    found, total = [], 0
    for lo in range(0, len(points), PROXIMITY_CHUNK):
        k, j = tree.query(points[lo:lo + PROXIMITY_CHUNK], predicate="dwithin", distance=distance_m)
        found.append((k + lo, j))
        total += len(k)
        if total > PROXIMITY_PAIRS_PER_POINT * len(points) and gridded:
            return _grid_pairs(xy_m, points, distance_m)
    if not found:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate([f[0] for f in found]).astype(np.int64), np.concatenate([f[1] for f in found]).astype(np.int64)


def _grid_pairs(xy_m: np.ndarray, points: np.ndarray, distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """`proximity_pairs` from a grid of square cells of side ``s = GRID_CELL_FRACTION * distance_m``:
    each point paired with the first point of its cell, and each two cells that hold a pair within
    the distance by one such pair (`_cell_witnesses`).

    These pairs join what all pairs within the distance join. No more: each is within the distance
    (two points of one cell are at most ``s √2``, 0.85 of it, apart; the rounding of the cell
    numbers is below 0.1 % of a cell, `GRID_MAX_CELLS`; the others are tested). No less: a pair
    ``p, q`` within the distance in one cell is joined through the cell's first point; in two cells
    ``A`` and ``B``, these are at most 2 cells apart along each axis (``|Δx| <= distance < 2 s``), so
    ``B`` is one of the 24 cells round ``A`` that are searched, and from each point of the smaller
    of the two the nearest point of the other is measured: from ``p`` (or ``q``) it is a point
    ``q'`` of ``B`` no farther than ``q`` (``p'`` of ``A``), so within the distance, and ``A`` and
    ``B`` are joined (``p - p' - q' - q``, each step in one cell or a pair given). A distance of 0
    pairs each point with the first at its coordinates (there is no grid of cells of side 0).

    O(n log n): at most 12 neighbouring cells a cell, each searched from the smaller one's points.
    """
    if distance_m == 0:
        order = np.lexsort((xy_m[:, 1], xy_m[:, 0]))
        step = np.r_[True, (xy_m[order[1:]] != xy_m[order[:-1]]).any(axis=1)]
        return _paired_with(order, order[np.flatnonzero(step)][np.cumsum(step) - 1])
    cell_xy = np.floor((xy_m - xy_m.min(axis=0)) / (GRID_CELL_FRACTION * distance_m)).astype(np.int64)
    cells, cell = np.unique(cell_xy, axis=0, return_inverse=True)
    cell = cell.ravel()
    order = np.argsort(cell, kind="stable")
    count = np.bincount(cell, minlength=len(cells))
    start = np.cumsum(count) - count
    i, j = _paired_with(order, order[start[cell[order]]])
    a, b = _neighbour_cells(cells)
    wi, wj = _cell_witnesses(xy_m, points, cell, order, start, count, a, b, distance_m)
    return np.concatenate([i, wi]), np.concatenate([j, wj])


def _paired_with(member: np.ndarray, first: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pairs ``(member, first)`` but a point's with itself."""
    other = member != first
    return member[other].astype(np.int64), first[other].astype(np.int64)


#: The cell offsets ``(dx, dy)`` of `_neighbour_cells`: those up to 2 along each axis after
#: ``(0, 0)`` in the order of ``(dx, dy)`` (one of each two opposite offsets).
_HALF_NEIGHBOURHOOD = np.array([(dx, dy) for dx in range(3) for dy in range(-2, 3) if (dx, dy) > (0, 0)])


def _neighbour_cells(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(a, b)`` of the cells ``cells`` ((k, 2) integer cell coordinates, sorted by x then y)
    at most 2 apart along each axis, each pair once."""
    xs, ys = distinct(cells[:, 0]), distinct(cells[:, 1])
    key = np.searchsorted(xs, cells[:, 0]) * len(ys) + np.searchsorted(ys, cells[:, 1])  # sorted as cells
    a, b = [], []
    for dx, dy in _HALF_NEIGHBOURHOOD:
        tx, ty = cells[:, 0] + dx, cells[:, 1] + dy
        rx, ry = np.searchsorted(xs, tx), np.searchsorted(ys, ty)
        rx_c, ry_c = np.minimum(rx, len(xs) - 1), np.minimum(ry, len(ys) - 1)
        there = (xs[rx_c] == tx) & (ys[ry_c] == ty)
        at = np.minimum(np.searchsorted(key, rx_c * len(ys) + ry_c), len(key) - 1)
        there &= key[at] == rx_c * len(ys) + ry_c
        a.append(np.flatnonzero(there))
        b.append(at[there])
    return np.concatenate(a), np.concatenate(b)


def kd_tree(points: np.ndarray):
    """scipy's k-d tree of ``points``, imported here: ``scipy.spatial`` brings ``scipy.special``, about
    0.3 s of imports that every process reading a street graph would pay for the dense cells only."""
    from scipy.spatial import cKDTree

    return cKDTree(points)


def _cell_witnesses(xy_m: np.ndarray, points: np.ndarray, cell: np.ndarray, order: np.ndarray, start: np.ndarray,
                    count: np.ndarray, a: np.ndarray, b: np.ndarray, distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One pair within the distance for each cell pair ``(a, b)`` that holds one.

    From each point of the smaller cell, its nearest point in the other: a k-d tree of the points
    lifted to ``z = cell * L`` (``L`` over the search radius: a search from a point at the other
    cell's ``z`` meets that cell's points only, at their plane distance), widened by `GRID_SLACK`
    and tested with GEOS ``dwithin``; where the nearest fails that test inside the widening, every
    point of the cell within the search radius is tested.
    """
    reach_m = distance_m * (1 + GRID_SLACK) + GRID_SLACK
    lift = 4.0 * reach_m
    tree = kd_tree(np.column_stack([xy_m, cell * lift]))
    small = count[a] <= count[b]
    src, dst = np.where(small, a, b), np.where(small, b, a)
    pair, position = ranges(start[src], count[src])
    p = order[position]
    query = np.column_stack([xy_m[p], dst[pair] * lift])
    _, q = tree.query(query, k=1, distance_upper_bound=reach_m)
    near = q < len(xy_m)
    p, q, pair, query = p[near], q[near], pair[near], query[near]
    ok = shapely.dwithin(points[p], points[q], distance_m)
    for r in np.flatnonzero(~ok):  # the nearest within the widening only: the others there
        others = np.asarray(tree.query_ball_point(query[r], reach_m), dtype=np.int64)
        inside = others[shapely.dwithin(points[p[r]], points[others], distance_m)]
        if len(inside):
            q[r], ok[r] = inside[0], True
    p, q, pair = p[ok], q[ok], pair[ok]
    _, first = np.unique(pair, return_index=True)
    return p[first].astype(np.int64), q[first].astype(np.int64)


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
