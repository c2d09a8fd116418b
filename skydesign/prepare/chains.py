"""Steps 2-5: the street chains, one per future run of airways between two intersections.

`street_chains` consolidates the junctions (`skydesign.prepare.consolidate`), drops self-loops
(streets that now start and end at one intersection), simplifies every centre line (Douglas–Peucker,
`skydesign.prepare.simplify`), merges the edges between the same two intersections whose centre
lines are within ``merge_tolerance_m`` of each other (`merge_parallel`, Hausdorff distance) and
clips dead-end branches shorter than ``min_stub_m`` (`clip_stubs`).
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skydesign.geometry import distinct
from skydesign.prepare.carriageways import dual_carriageway_links
from skydesign.prepare.consolidate import cluster_geometry, consolidate_labels, rewire
from skydesign.prepare.simplify import simplify_lines
from skydesign.prepare.streets import Streets, edge_name
from skydesign.prepare.tolerances import SAME_POINT_M, Tolerances


@dataclass(frozen=True, eq=False)
class Chains:
    """The street chains kept after steps 1-5: one per future run of airways between two intersections.

    Attributes
    ----------
    lines_m : (c,) simplified centre lines, metres, from intersection ``a`` to ``b``.
    street_m : (c,) the street centre line each came from (after consolidation, before simplifying).
    a, b : (c,) intersection labels of the ends, ``a < b``.
    members : per chain, the input edge indices it stands for.
    forward : per chain, for each member, whether the street edge runs from ``a`` to ``b``.
    """

    lines_m: np.ndarray
    street_m: np.ndarray
    a: np.ndarray
    b: np.ndarray
    members: tuple
    forward: tuple


def merge_parallel(lines: np.ndarray, a: np.ndarray, b: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Representative of each edge: edges joining the same two intersections whose centre lines
    are within ``tolerance_m`` of each other (Hausdorff distance) are one chain.

    Parameters
    ----------
    lines : (m,) LineStrings in metres, each oriented from ``a`` to ``b``.
    a, b : (m,) intersection labels of the two ends, ``a < b``.
    tolerance_m : largest Hausdorff distance, metres, of two centre lines that are one chain.

    Returns
    -------
    (m,) index of the representative (the first in input order) of each edge's chain. Only edges
    of one pair of intersections are compared (groups from a sort, never all pairs), and of edges
    with one centre line (the same coordinates) only the first (`_same_lines`).
    """
    m = len(lines)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    copy = np.arange(m)
    group = np.unique(a * (int(b.max()) + 1) + b, return_inverse=True)[1].ravel()
    shared = np.flatnonzero(np.bincount(group)[group] > 1)  # edges of a pair of intersections with others
    first = copy.copy()
    first[shared] = shared[_same_lines(lines[shared], a[shared], b[shared])]
    distinct = np.flatnonzero(copy == first)
    order = distinct[np.lexsort((distinct, b[distinct], a[distinct]))]
    key = a[order] * (int(b.max()) + 1) + b[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    sizes = np.diff(np.r_[starts, len(order)])
    ii_parts, jj_parts = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for g in np.unique(sizes[sizes > 1]):  # all groups of one size at once
        p, q = np.triu_indices(g, k=1)
        base = starts[sizes == g][:, None]
        ii_parts.append(order[(base + p).ravel()])
        jj_parts.append(order[(base + q).ravel()])
    ii = np.concatenate(ii_parts)
    jj = np.concatenate(jj_parts)
    close = shapely.hausdorff_distance(lines[ii], lines[jj]) <= tolerance_m
    ii = np.concatenate([ii[close], copy[copy != first]])
    jj = np.concatenate([jj[close], first[copy != first]])
    if not len(ii):
        return np.arange(m)
    _, comp = connected_components(coo_matrix((np.ones(len(ii)), (ii, jj)), shape=(m, m)), directed=False)
    rep = np.full(comp.max() + 1, m)
    np.minimum.at(rep, comp, np.arange(m))
    return rep[comp]


def _same_lines(lines: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m,) the first edge of each edge's pair of intersections whose centre line has the same
    coordinates (the edge itself where there is none before it): such copies are one chain
    whatever the tolerance, and are compared with the other lines once."""
    seen: dict = {}
    return np.array([seen.setdefault(k, e) for e, k in enumerate(zip(a.tolist(), b.tolist(), shapely.to_wkb(lines)))],
                    dtype=np.int64)


def clip_stubs(a: np.ndarray, b: np.ndarray, length_m: np.ndarray, min_stub_m: float) -> np.ndarray:
    """Mask of the chains kept after clipping stubs: the ends of dead-end branches.

    From each node with one chain, walk along the branch (through nodes with two chains) and
    remove the chains that lie entirely within ``min_stub_m`` of the dead end; stop at the first
    chain that reaches farther, or at a node with three or more chains. So a stub sticking a few
    metres past a junction goes, a whole tiny dead-end street goes, and a long street loses at most
    its last pieces shorter than ``min_stub_m`` in total. Repeated until nothing changes (a
    junction whose other chains were all stubs becomes a dead end itself).

    Parameters
    ----------
    a, b : (m,) end labels of the chains.
    length_m : (m,) chain lengths, metres.
    min_stub_m : length of the end of a dead-end branch that is clipped, metres (0: none).
    """
    keep = np.ones(len(a), dtype=bool)
    if min_stub_m <= 0 or not len(a):
        return keep
    G = nx.MultiGraph()
    G.add_edges_from((int(x), int(y), e) for e, (x, y) in enumerate(zip(a, b)))
    while True:
        removed: list[int] = []
        for node in [n for n, d in G.degree() if d == 1]:
            total_m = 0.0
            while G.degree(node) == 1:
                (x, y, e), = G.edges(node, keys=True)
                if total_m + float(length_m[e]) >= min_stub_m:
                    break
                total_m += float(length_m[e])
                G.remove_edge(x, y, e)
                removed.append(e)
                node = y if x == node else x
        if not removed:
            return keep
        keep[removed] = False


def street_chains(st: Streets, tol: Tolerances, counts: dict, warnings: list, source: str):
    """Steps 2-5: consolidate, drop self-loops, simplify, merge parallel edges, clip stubs."""
    m_in = len(st.u)
    counts["bent_edges"] = int(np.count_nonzero(shapely.get_num_coordinates(st.lines_m) > 2)) if m_in else 0
    links = dual_carriageway_links(st, tol.merge_m)
    labels = consolidate_labels(st.xy_m, st.u, st.v, tol.consolidate_m, links)
    centre, areas, size = cluster_geometry(st.xy_m, labels, tol.consolidate_m)
    counts.update(clusters_consolidated=int(np.count_nonzero(size > 1)), nodes_consolidated=int((size[size > 1] - 1).sum()),
                  dual_carriageways=len(links) // 2)
    a, b = labels[st.u], labels[st.v]
    loop = a == b
    counts["self_loops_dropped"] = int(np.count_nonzero(loop))
    if m_in:
        long_loops = np.flatnonzero(loop & (shapely.length(st.lines_m) > 2 * max(tol.consolidate_m, tol.simplify_m, 1.0)))
        if len(long_loops):
            shown = ", ".join(edge_name(st.refs[e]) for e in long_loops[:5])
            warnings.append(f"{source}: {len(long_loops)} street loop(s) that start and end at one intersection were dropped: {shown}")
    keep = np.flatnonzero(~loop)
    lines, dropped_inside = rewire(st.lines_m[keep], a[keep], b[keep], centre, areas)
    a, b = a[keep], b[keep]
    flip = a > b
    if flip.any():
        lines[flip] = shapely.reverse(lines[flip])
    forward = ~flip  # the input edge runs from a to b
    a, b = np.minimum(a, b), np.maximum(a, b)
    street = lines.copy()
    before = shapely.get_num_coordinates(lines)
    lines = shapely.remove_repeated_points(simplify_lines(lines, tol.simplify_m), SAME_POINT_M)  # GEOS recursion bounded
    rep = merge_parallel(lines, a, b, tol.merge_m)
    reps = distinct(rep)
    # counted on the chains kept (a two-way street's twin would count every vertex twice)
    counts["vertices_simplified"] = int((dropped_inside + before - shapely.get_num_coordinates(lines))[reps].sum())
    fwd_count = np.bincount(rep, weights=forward, minlength=len(rep))[reps]
    all_count = np.bincount(rep, minlength=len(rep))[reps]
    # within a chain, edges of opposite directions pair up as reciprocal twins; the rest are parallel
    recip = np.minimum(fwd_count, all_count - fwd_count).astype(int) if st.directed else np.zeros(len(reps), dtype=int)
    pair_key = a[reps] * (len(centre) + 1) + b[reps]
    counts.update(reciprocal_merged=int(recip.sum()), parallel_merged=int((all_count - 1 - recip).sum()),
                  parallel_kept=int(len(pair_key) - len(distinct(pair_key))))
    length_m = shapely.length(lines[reps]) if len(reps) else np.zeros(0)
    kept = clip_stubs(a[reps], b[reps], length_m, tol.min_stub_m)
    counts.update(stubs_clipped=int(np.count_nonzero(~kept)), stub_length_clipped_m=float(length_m[~kept].sum()))
    reps = reps[kept]
    order = np.argsort(rep, kind="stable")
    bounds = np.searchsorted(rep[order], reps), np.searchsorted(rep[order], reps, side="right")
    members = tuple(order[lo:hi] for lo, hi in zip(*bounds))
    chains = Chains(lines_m=lines[reps], street_m=street[reps], a=a[reps], b=b[reps],
                    members=tuple(keep[g] for g in members), forward=tuple(forward[g] for g in members))
    return chains, labels, centre
