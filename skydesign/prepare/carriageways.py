"""Step 2, dual carriageways: the facing ends of the two one-way carriageways of one street, to be
one intersection each (`dual_carriageway_links`, joined by `skydesign.prepare.consolidate`)."""

from __future__ import annotations

import numpy as np
import shapely

from skydesign.prepare.streets import Streets, as_list, truthy


def dual_carriageway_links(st: Streets, tolerance_m: float) -> np.ndarray:
    """Pairs of nodes to join: the facing ends of the two one-way carriageways of one street.

    Two one-way edges are the carriageways of one street when they share a ``name``, run in
    opposite directions (undirected input: either), their centre lines are within ``tolerance_m``
    of each other (Hausdorff distance), and each end of one lies within ``tolerance_m`` of an end
    of the other. One-way means ``oneway`` is true, or, in a directed graph, no edge runs back.
    Candidates come from an STRtree ``dwithin`` query, never from all pairs.

    Returns
    -------
    (k, 2) node indices, each pair one intersection to be.
    """
    m = len(st.u)
    if m == 0 or tolerance_m <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    both_ways = set(zip(st.u.tolist(), st.v.tolist()))
    names = [frozenset(str(x) for x in as_list(d.get("name")) if x is not None and str(x).strip()) for d in st.edge_attrs]
    one = np.array([
        bool(names[e]) and (truthy(st.edge_attrs[e].get("oneway")) or (st.directed and (int(st.v[e]), int(st.u[e])) not in both_ways))
        for e in range(m)
    ], dtype=bool)
    cand = np.flatnonzero(one & (st.u != st.v))
    if len(cand) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    i, j = shapely.STRtree(st.lines_m[cand]).query(st.lines_m[cand], predicate="dwithin", distance=tolerance_m)
    sel = i < j
    i, j = cand[i[sel]], cand[j[sel]]
    same_name = np.array([bool(names[p] & names[q]) for p, q in zip(i, j)], dtype=bool)
    i, j = i[same_name], j[same_name]
    if not len(i):
        return np.zeros((0, 2), dtype=np.int64)
    xy = st.xy_m
    d_same = np.maximum(np.linalg.norm(xy[st.u[i]] - xy[st.u[j]], axis=1), np.linalg.norm(xy[st.v[i]] - xy[st.v[j]], axis=1))
    d_opp = np.maximum(np.linalg.norm(xy[st.u[i]] - xy[st.v[j]], axis=1), np.linalg.norm(xy[st.v[i]] - xy[st.u[j]], axis=1))
    opposite = d_opp <= d_same if not st.directed else np.ones(len(i), dtype=bool)
    d_ends = np.where(opposite, d_opp, d_same)
    ok = (d_ends <= tolerance_m) & (shapely.hausdorff_distance(st.lines_m[i], st.lines_m[j]) <= tolerance_m)
    i, j, opposite = i[ok], j[ok], opposite[ok]
    far_j_u = np.where(opposite, st.v[j], st.u[j])
    far_j_v = np.where(opposite, st.u[j], st.v[j])
    pairs = np.concatenate([np.column_stack([st.u[i], far_j_u]), np.column_stack([st.v[i], far_j_v])])
    return pairs[pairs[:, 0] != pairs[:, 1]]
