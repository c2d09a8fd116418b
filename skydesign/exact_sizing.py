"""Exact tight sizing: per intersection, the least r_IT for which the exact clearance holds.

Propositions 2–3 are built from worst-case diagonals and so are conservative; the exact question is
the distance between the actual volumes (rule X). Near a node ``v`` the carriageways of its airways
are strips leaving the cylinder; the distance between two of them grows with ``r_IT_v`` (a larger
disk removes more), so the least radius is found by bisection, for every node at once:

    least r in [lo_v, r_paper_v] with  d(carriageway a, carriageway b) ≥ r_a + margin
    for every pair of carriageways of different airways at v (each cut to the half of its airway
    nearest v),

with ``lo_v`` the radius the non-distance rules need (T: the mouth fits, C4: r_t, V: connectors).
The result never exceeds the paper's radius and is then certified by the full exact check.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import shapely

from skydesign import propositions as P
from skydesign.design import Design
from skydesign.geometry import Strips, strip_frames
from skydesign.network import TERMINATION

#: Stop when every bracket is narrower than this (metres).
EXACT_RADIUS_TOL_M = 1e-5


def _local_pairs(design: Design):
    """(node, strip a, strip b) for every pair of carriageways of different level airways at a node.

    Strips are indexed ``2 * half_edge + side`` over the level half-edges.
    """
    net = design.network
    he = net.half_edges
    level = ~net.vertical[he.airway]
    nodes, a_idx, b_idx = [], [], []
    deg = np.bincount(he.node[level], minlength=net.n_nodes)
    # level half-edges grouped by node
    hl = np.flatnonzero(level)
    order = np.argsort(he.node[hl], kind="stable")
    hl = hl[order]
    start = np.zeros(net.n_nodes + 1, dtype=np.int64)
    np.cumsum(deg, out=start[1:])
    for d in np.unique(deg[deg >= 2]):
        at = np.flatnonzero(deg == d)
        ia, ib = np.triu_indices(2 * d, k=1)
        differ = ia // 2 != ib // 2
        ia, ib = ia[differ], ib[differ]
        base = start[at][:, None]
        ha = hl[(base + ia // 2)]
        hb = hl[(base + ib // 2)]
        nodes.append(np.repeat(at, len(ia)))
        a_idx.append((2 * ha + ia % 2).ravel())
        b_idx.append((2 * hb + ib % 2).ravel())
    if not nodes:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    return np.concatenate(nodes), np.concatenate(a_idx), np.concatenate(b_idx)


def _half_strips(design: Design) -> Strips:
    """Per half-edge and side (index ``2 * half_edge + side``), the carriageway over the half of its
    airway nearest the node, from the node to the middle; no disk cut out yet (radii 0)."""
    net = design.network
    he = net.half_edges
    _, _, _, right = strip_frames(design)
    node_xy = net.xyz[he.node, :2]
    mid = (net.xyz[net.edges[:, 0], :2] + net.xyz[net.edges[:, 1], :2]) / 2
    t = mid[he.airway] - node_xy
    half_length = np.linalg.norm(t, axis=1)
    t = t / np.maximum(half_length, 1e-300)[:, None]
    normal = np.repeat(right[he.airway], 2, axis=0)
    normal[1::2] *= -1.0
    n_in = np.repeat(design.r_IS[he.airway] / 2.0, 2)
    n_out = n_in + np.repeat(design.r_AW[he.airway], 2)
    twice = lambda x: np.repeat(x, 2, axis=0)  # noqa: E731
    zero = np.zeros(2 * len(he.node))
    return Strips(twice(node_xy), twice(t), normal, n_in, n_out, twice(half_length), zero, zero)


def exact_radii(design: Design, paper_binding: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least exact r_IT per node (≤ the paper's ``design.r_IT``), with the binding rule per node."""
    net = design.network
    p = design.params
    n = net.n_nodes
    lo = np.zeros(n)
    lo_rule = np.full(n, "T", dtype=object)
    node, airway = P.level_ends(net)
    np.maximum.at(lo, node, design.w[airway])
    turning = net.kind != TERMINATION
    c4 = np.where(turning, p.r_t + p.margin, 0.0)
    lo_rule[c4 > lo] = "C4"
    lo = np.maximum(lo, c4)
    vnode, vair, vlevel = P.vertical_ends(net)
    vreq = np.zeros(n)
    np.maximum.at(vreq, vnode, P.v_required(p.r_a, design.D[vair], vlevel) + np.where(vlevel, p.margin, 0.0))
    lo_rule[vreq > lo] = "V"
    lo = np.maximum(lo, vreq)
    hi = np.maximum(design.r_IT.copy(), lo)
    pn, pa, pb = _local_pairs(design)
    if not len(pn):
        return lo, lo_rule
    halves = _half_strips(design)
    strip_node = np.repeat(net.half_edges.node, 2)
    active = np.unique(pn)
    r_a_needed = p.r_a + p.margin

    def ok(r: np.ndarray) -> np.ndarray:
        cut = replace(halves, r_start=r[strip_node]).polygons()  # the node's disk cut out
        d = shapely.distance(cut[pa], cut[pb])
        d = np.where(shapely.is_empty(cut[pa]) | shapely.is_empty(cut[pb]), np.inf, d)
        good = np.ones(n, dtype=bool)
        bad = d < r_a_needed
        good[pn[bad]] = False
        return good

    lo_ok = ok(lo)
    low, high = lo.copy(), hi.copy()
    todo = np.zeros(n, dtype=bool)
    todo[active] = True
    todo &= ~lo_ok
    while todo.any() and np.max((high - low)[todo]) > EXACT_RADIUS_TOL_M:
        mid = np.where(todo, (low + high) / 2, high)
        good = ok(mid)
        high = np.where(todo & good, mid, high)
        low = np.where(todo & ~good, mid, low)
    r = np.where(todo, high, lo)
    rule = np.where(todo, "X", lo_rule).astype(object)
    return r, rule
