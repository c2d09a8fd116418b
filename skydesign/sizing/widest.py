"""Capacity mode: the widest carriageway ``r_AW`` each airway and intersection allows, by a vectorised
bisection per constraint, and the network's limit (the least of them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydesign.design import Design
from skydesign.geometry import distinct_pairs, grown_box_pairs, grown_boxes, ranges
from skydesign.network import Network
from skydesign.params import Params
from skydesign.rules.added import c2_candidates, c2_reach, c3_candidates, least_h_IT, v_required
from skydesign.rules.codes import RuleCode
from skydesign.rules.paper import p2_pairs, p3_required
from skydesign.sizing.closed_form import least_design, least_strips, node_rules

#: Relative tolerance of every bisection over a width or a radius.
BISECTION_RTOL = 1e-10


# --------------------------------------------------------------------------- capacity mode
def _expand(start: np.ndarray, query_node: np.ndarray):
    """For each query, the indices ``start[node]:start[node+1]`` concatenated, and their query ids."""
    return ranges(start[query_node], start[query_node + 1] - start[query_node])


def _csr(keys: np.ndarray, n: int):
    order = np.argsort(keys, kind="stable")
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(keys, minlength=n), out=start[1:])
    return order, start


def _undominated(node, r_IS_j, r_IS_k, sin_half, shorter) -> np.ndarray:
    """Mask of the P3 pairs that some width could make a node's largest capped term.

    A pair's term ``min(P3(r_AW), shorter)`` depends on its strips only through ``max(r_IS)`` and
    ``r_IS_j + r_IS_k``; among the pairs of one node with the same two values, a pair with a smaller
    ``sin(θ/2)`` and a longer shorter airway is at least as large at every width. The rest are dropped
    (at a hub of d equal airways, O(log d) pairs remain of the O(d) listed).
    """
    if not len(node):
        return np.zeros(0, dtype=bool)
    hi = np.maximum(r_IS_j, r_IS_k)
    total = r_IS_j + r_IS_k
    _, cls = np.unique(np.stack([node.astype(float), hi, total], axis=1), axis=0, return_inverse=True)
    cls = cls.ravel()
    order = np.lexsort((-shorter, sin_half, cls))
    g, sh = cls[order], shorter[order]
    base = g * (float(sh.max()) + 1.0)  # groups in increasing order: one running maximum serves all
    run = np.maximum.accumulate(sh + base)
    prev = np.concatenate([[-np.inf], run[:-1]])
    first = np.concatenate([[True], g[1:] != g[:-1]])
    keep = np.zeros(len(node), dtype=bool)
    keep[order] = first | (sh + base > prev)
    return keep


class _RadiusAt:
    """Least r_IT at given nodes for given uniform widths: ``at(nodes, r_AW) -> r_IT`` (vectorised).

    A P3 term is capped at the length of the shorter airway of its pair (monotone in ``r_AW``): from
    there on the pair is degenerate, the least design fails P3 (`node_radii`), and the capped radius
    fails C1 on that airway, so capacity and sizing agree on which widths are feasible, and no
    radius exceeds the airways it serves.
    """

    def __init__(self, network: Network, params: Params, r_IS: np.ndarray):
        self.net, self.p, self.r_IS = network, params, r_IS
        w = params.r_AW + r_IS / 2.0
        rules = node_rules(network, params, w, np.hypot(params.h_AW, 2.0 * params.r_AW + r_IS))
        shorter = np.minimum(network.length_m[rules.p3_j], network.length_m[rules.p3_k])
        keep = _undominated(rules.p3_node, r_IS[rules.p3_j], r_IS[rules.p3_k], rules.p3_sin, shorter)
        n = network.n_nodes
        self.groups = []
        for node, cols in (
            (rules.p3_node[keep], (rules.p3_j[keep], rules.p3_k[keep], rules.p3_sin[keep], shorter[keep])),
            (rules.t_node, (rules.t_airway,)),
            (rules.v_node, (rules.v_airway, rules.v_with_level)),
        ):
            order, start = _csr(node, n)
            self.groups.append((start, tuple(c[order] for c in cols)))
        self.c4 = rules.c4

    def at(self, nodes: np.ndarray, r_AW: np.ndarray) -> np.ndarray:
        p, r_IS = self.p, self.r_IS
        out = np.where(self.c4[nodes], p.r_t + p.margin, 0.0)
        (s3, (j, k, sin, shorter)), (st, (ta,)), (sv, (va, vl)) = self.groups
        q, i = _expand(s3, nodes)
        r = r_AW[q]
        wj, wk = r + r_IS[j[i]] / 2, r + r_IS[k[i]] / 2
        Dj, Dk = np.hypot(p.h_AW, 2 * r + r_IS[j[i]]), np.hypot(p.h_AW, 2 * r + r_IS[k[i]])
        np.maximum.at(out, q, np.minimum(p3_required(p.r_a, wj, wk, Dj, Dk, sin[i]) + p.margin, shorter[i]))
        q, i = _expand(st, nodes)
        np.maximum.at(out, q, r_AW[q] + r_IS[ta[i]] / 2)
        q, i = _expand(sv, nodes)
        Dv = np.hypot(p.h_AW, 2 * r_AW[q] + r_IS[va[i]])
        np.maximum.at(out, q, v_required(p.r_a, Dv, vl[i]) + np.where(vl[i], p.margin, 0.0))
        return out


@dataclass(frozen=True)
class Capacity:
    """Widest carriageways a network hosts under the paper method.

    ``max_r_AW`` is the supremum of the uniform widths for which the least design is feasible;
    ``per_airway``/``per_node`` the widest each element's own conditions allow (capped at
    ``cap``, which means "at least this"); ``limit_rule`` per airway the rule that limits it.
    """

    max_r_AW: float
    per_airway: np.ndarray
    per_node: np.ndarray
    limit_rule: np.ndarray
    cap: float


#: Relative bracket of the first, coarse bisection of every open condition (see `_limits`).
COARSE_RTOL = 1e-3


def _bisect(ok, lo: np.ndarray, hi: np.ndarray, idx: np.ndarray, rtol: float = BISECTION_RTOL):
    """Brackets [lo, hi] of the largest value for which the monotone predicate ``ok(r, idx)`` holds,
    for the conditions ``idx``; each stops once its bracket is within ``rtol``."""
    lo, hi = lo.copy(), hi.copy()
    live = np.arange(len(idx))
    for _ in range(200):
        live = live[hi[live] - lo[live] > rtol * np.maximum(hi[live], 1.0)]
        if not len(live):
            break
        mid = (lo[live] + hi[live]) / 2.0
        good = ok(mid, idx[live])
        lo[live[good]] = mid[good]
        hi[live[~good]] = mid[~good]
    return lo, hi


def _limits(ok, k: int, cap: float, owners=()) -> np.ndarray:
    """Per condition: ``cap`` where it holds at ``cap``, 0 where it fails as r_AW -> 0, else its limit.

    ``ok(r, idx)`` tells whether the conditions ``idx`` hold at widths ``r``. Only the conditions that
    hold at 0 and fail at ``cap`` are bisected: all of them to `COARSE_RTOL`, then to
    `BISECTION_RTOL` those that can be the smallest limit of one of their ``owners`` (pairs
    ``(element index per condition, number of elements)``: the airways or nodes a limit is taken
    for). The others keep their coarse lower end, which lies above their owners' smallest limits.
    """
    every = np.arange(k)
    at_cap = ok(np.full(k, cap), every)
    at_zero = ok(np.zeros(k), every)
    lim = np.where(at_cap, cap, 0.0)
    open_ = np.flatnonzero(at_zero & ~at_cap)
    if not len(open_):
        return lim
    if not owners:
        lim[open_] = _bisect(ok, np.zeros(len(open_)), np.full(len(open_), cap), open_)[0]
        return lim
    lo, hi = _bisect(ok, np.zeros(len(open_)), np.full(len(open_), cap), open_, COARSE_RTOL)
    upper = lim.copy()
    upper[open_] = hi
    relevant = np.zeros(len(open_), dtype=bool)
    for element, size in owners:
        least = np.full(size, np.inf)
        np.minimum.at(least, element, upper)
        relevant |= lo <= least[element[open_]]
    sel = np.flatnonzero(relevant)
    lim[open_] = lo
    if len(sel):
        lim[open_[sel]] = _bisect(ok, lo[sel], hi[sel], open_[sel])[0]
    return lim


#: Capacity's first trial width is halved (down to the given r_AW) while its intersections would bring
#: more than this many other intersections, on average over a sample, within reach of each node.
CROWDED_NEIGHBOURS = 64


def _crowded(network: Network, r_IT: np.ndarray, r_a: float, sample: int = 2000) -> bool:
    """True when cylinders of radii ``r_IT`` reach, on average over a fixed sample of nodes, more than
    `CROWDED_NEIGHBOURS` others (within ``r_IT_u + r_IT_v + r_a``): the candidate pairs at that trial
    width would grow with the square of the network, not with the network.

    The sample is queried in batches of growing size (8, 32, ...) and the count stops once it passes
    the bound: where every node reaches every other, a few nodes tell.
    """
    from shapely import STRtree

    n = network.n_nodes
    if n < 2:
        return False
    xy = network.xyz[:, :2]
    boxes = grown_boxes(xy, xy, r_IT + r_a / 2.0)
    pick = np.random.default_rng(0).permutation(n)[:sample]
    tree = STRtree(boxes)
    bound = (CROWDED_NEIGHBOURS + 1) * len(pick)
    hits, start, batch = 0, 0, 8
    while start < len(pick) and hits <= bound:
        hits += tree.query(boxes[pick[start:start + batch]]).shape[1]
        start, batch = start + batch, 4 * batch
    return hits > bound


def capacity(network: Network, params: Params, progress=None) -> Capacity:
    """The widest uniform carriageway width ``r_AW`` the network hosts (paper method), and where it binds.

    Every condition that the least design can fail (C1, C2, C3, P2) is monotone in ``r_AW``, so the
    feasible widths form an interval ``(0, max_r_AW)`` and ``max_r_AW`` is the smallest of the
    per-condition limits. Each limit is found by a bisection vectorised over all conditions at once.
    Pairs for P2/C2/C3 come from a spatial index at a trial width ``cap``, doubled until the
    smallest limit lies below it (a pair not near at ``cap`` cannot fail below ``cap``).
    """
    r_IS, _ = least_strips(network, params)
    radius = _RadiusAt(network, params, r_IS)
    n = network.n_nodes
    length = network.length_m
    cap = max(params.r_AW, float(np.median(length)) / 4.0, 1.0)
    while cap > params.r_AW and _crowded(network, radius.at(np.arange(n), np.full(n, cap)), params.r_a):
        cap = max(params.r_AW, cap / 2.0)  # a trial width that brings every node near every other: lower it
    h_IT = least_h_IT(network, params)
    while True:
        found = _Limits(network, cap)
        _c1_limits(network, params, radius, h_IT, found)
        _spacing_limits(network, params, radius, r_IS, found)
        edges = network.edges
        # an airway is limited by the C2/C3 limits of its end nodes too
        found.take(np.arange(network.n_airways), np.minimum(found.per_node[edges[:, 0]], found.per_node[edges[:, 1]]), "C2/C3")
        best = float(min(found.per_airway.min(initial=cap), found.per_node.min(initial=cap)))
        if best < cap or cap >= float(length.max()):
            if progress:
                progress(f"capacity: max r_AW = {best:.4g} m")
            return Capacity(max_r_AW=best, per_airway=found.per_airway, per_node=found.per_node,
                            limit_rule=found.rule, cap=cap)
        cap = min(2.0 * cap, float(length.max()))


class _Limits:
    """The least limit on ``r_AW`` found so far per airway (with its rule) and per node, below ``cap``."""

    def __init__(self, network: Network, cap: float):
        self.cap = cap
        self.per_airway = np.full(network.n_airways, cap)
        self.rule = np.full(network.n_airways, "", dtype=object)
        self.per_node = np.full(network.n_nodes, cap)

    def take(self, airways: np.ndarray, limits: np.ndarray, name: str) -> None:
        order = np.argsort(-limits, kind="stable")
        a, lim = airways[order], limits[order]
        better = lim < self.per_airway[a]
        self.per_airway[a[better]] = lim[better]
        self.rule[a[better]] = name

    def take_nodes(self, nodes: np.ndarray, limits: np.ndarray) -> None:
        np.minimum.at(self.per_node, nodes, limits)


def _c1_limits(network: Network, params: Params, radius: "_RadiusAt", h_IT: np.ndarray, found: _Limits) -> None:
    """C1: l_e > r_IT_u + r_IT_v + r_a (vertical connectors do not depend on r_AW)."""
    edges, length, vertical = network.edges, network.length_m, network.vertical
    level = np.flatnonzero(~vertical)
    u, v = edges[level, 0], edges[level, 1]

    def c1_ok(r, s):
        return radius.at(u[s], r) + radius.at(v[s], r) + params.r_a < length[level[s]]

    found.take(level, _limits(c1_ok, len(level), found.cap), RuleCode.C1)
    vert = np.flatnonzero(vertical)
    bad_v = length[vert] <= (h_IT[edges[vert, 0]] + h_IT[edges[vert, 1]]) / 2 + params.r_a
    found.take(vert[bad_v], np.zeros(int(bad_v.sum())), RuleCode.C1)


def _c2_clear(params: Params, radius: "_RadiusAt", a, b, d_ab, gap, r) -> np.ndarray:
    """C2 at widths ``r``: the cylinders of nodes ``a`` and ``b`` (centres ``d_ab`` apart, vertical gap
    ``gap``) are more than ``r_a`` apart."""
    return np.hypot(np.maximum(0.0, d_ab - radius.at(a, r) - radius.at(b, r)), gap) > params.r_a


#: Neighbours of each node, on each side in the order of x and in that of y, tried for a C2 pair that
#: fails as r_AW -> 0 (see `_c2_pairs`).
SETTLE_NEIGHBOURS = 4


def _c2_pairs(trial: Design, radius: "_RadiusAt") -> tuple[np.ndarray, np.ndarray]:
    """Node pairs (u < v) that decide every node's C2 limit below the trial width: for each node that
    a pair with one of its neighbours in x or y order (`SETTLE_NEIGHBOURS` on each side) fails as
    r_AW -> 0 (its limit is 0, whatever its other pairs), those failing pairs; for every other node,
    all its candidate pairs at the trial radii (those of `c2_candidates`).

    A pair of two such settled nodes cannot lower either limit, and is not listed: where airports
    lie centimetres apart (a sub-degree fan), the pairs grow with the nodes, not with their square.
    """
    net = trial.network
    n = net.n_nodes
    xy = net.xyz[:, :2]
    u, v = _sorted_neighbours(xy, SETTLE_NEIGHBOURS)
    a, b, d_ab, gap = c2_candidates(trial, distinct_pairs(u, v, n))
    zero = np.zeros(len(a))
    fail = ~_c2_clear(trial.params, radius, a, b, d_ab, gap, zero)
    settled = np.zeros(n, dtype=bool)
    settled[a[fail]] = settled[b[fail]] = True
    open_ = np.flatnonzero(~settled)
    grow = c2_reach(trial)
    q, v = grown_box_pairs(xy[open_], xy[open_], grow[open_], xy, xy, grow)
    u = open_[q]
    keep = u != v
    u, v = np.minimum(u, v)[keep], np.maximum(u, v)[keep]
    return distinct_pairs(np.concatenate([a[fail], u]), np.concatenate([b[fail], v]), n)


def _sorted_neighbours(xy: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (u < v) of points at most ``k`` apart in the order of x, or in that of y."""
    us, vs = [], []
    for axis in (0, 1):
        order = np.argsort(xy[:, axis], kind="stable")
        for step in range(1, min(k, len(order) - 1) + 1):
            us.append(order[:-step])
            vs.append(order[step:])
    u, v = np.concatenate([np.zeros(0, dtype=np.int64), *us]), np.concatenate([np.zeros(0, dtype=np.int64), *vs])
    return np.minimum(u, v), np.maximum(u, v)


def _spacing_limits(network: Network, params: Params, radius: "_RadiusAt", r_IS: np.ndarray, found: _Limits) -> None:
    """P2, C2 and C3 on the candidate pairs at the capped radii of the trial width ``found.cap`` (a
    superset of those at any width below)."""
    cap, m, n = found.cap, network.n_airways, network.n_nodes
    trial, _, _ = least_design(network, params.with_(r_AW=cap))
    trial = Design(network, trial.params, trial.r_IS, radius.at(np.arange(n), np.full(n, cap)), trial.h_IT, trial.r_AW)
    # P2 pairs: d > r_a + (D_i + D_j)/2
    i, j, d = p2_pairs(trial)

    def p2_ok(r, s):
        return params.r_a + (np.hypot(params.h_AW, 2 * r + r_IS[i[s]]) + np.hypot(params.h_AW, 2 * r + r_IS[j[s]])) / 2 < d[s]

    lim = _limits(p2_ok, len(i), cap, owners=((i, m), (j, m)))
    found.take(i, lim, RuleCode.P2)
    found.take(j, lim, RuleCode.P2)
    # C2 pairs of intersections
    a, b, d_ab, gap = c2_candidates(trial, _c2_pairs(trial, radius))

    def c2_ok(r, s):
        return _c2_clear(params, radius, a[s], b[s], d_ab[s], gap[s], r)

    lim = _limits(c2_ok, len(a), cap, owners=((a, n), (b, n)))
    found.take_nodes(a, lim)
    found.take_nodes(b, lim)
    # C3 pairs (node, foreign airway)
    cv, ce, d_ve, gap3 = c3_candidates(trial)
    vertical = network.vertical

    def c3_ok(r, s):
        e = ce[s]
        reach = np.where(vertical[e], np.hypot(params.h_AW, 2 * r + r_IS[e]) / 2, r + r_IS[e] / 2)
        return np.hypot(np.maximum(0.0, d_ve[s] - radius.at(cv[s], r) - reach), gap3[s]) > params.r_a

    lim = _limits(c3_ok, len(cv), cap, owners=((ce, m), (cv, n)))
    found.take(ce, lim, RuleCode.C3)
    found.take_nodes(cv, lim)
