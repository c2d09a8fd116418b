"""The paper's Propositions 1–4 (with C4, the ``r_t`` term of Proposition 3), one check function
each, and the pairs of airways at a node that the angle conditions need.

Every check takes a `Design` and returns a `Check`: for each instance of the condition the value
the design has (``actual``) and the value it must exceed (``required``; strict ``>`` unless the
condition is ``>=``), in metres, with the node and airways it is about. Requirements are written as
functions of the strip widths so that sizing reuses them (``*_required``). Each rule's ``*_label``
and ``*_message`` name a failed instance (`skydesign.rules.catalogue` holds them in its records).

Angles: ``θ_jk`` is the angle at node ``v`` between airways ``j`` and ``k``; ``sin(θ/2)`` is
``‖u_j − u_k‖ / 2`` for the unit vectors from the node to the far ends (`AnglePairs`: exact and well
conditioned at both ends of (0, π]).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from skydesign.design import Design
from skydesign.geometry import (
    airway_pairs_near,
    segment_distance,
)
from skydesign.network import CONNECTION, TERMINATION, Network
from skydesign.rules.check import Check, no_index
from skydesign.rules.codes import RuleCode
from skydesign.rules.names import airway_from, at_least, fmt, node_title, pair_angle, radius_message

#: sin(θ/2) below this is an angle too acute for a finite requirement (θ < 2e-9 rad): reported as a
#: named problem ("airways leave in the same direction"), never as infinity.
MIN_SIN_HALF = 1e-9

#: Nodes with at most this many airways have every pair of their airways listed (`angle_pairs`).
ALL_PAIRS_DEGREE = 24
#: At larger hubs each level airway is paired with this many angular neighbours on each side (sorted
#: by azimuth): the pairs that hold the node's largest P3 requirement (see `p3_pairs`).
NEIGHBOURS_PER_SIDE = 4


# --------------------------------------------------------------------------- pairs of airways at a node
@dataclass(frozen=True)
class AnglePairs:
    """Pairs of airways ``j, k`` meeting at ``node`` with ``sin_half`` = sin(θ_jk / 2) and ``theta`` (rad).

    Every pair at nodes of degree up to `ALL_PAIRS_DEGREE`; at larger hubs the level airways' pairs
    with their `NEIGHBOURS_PER_SIDE` angular neighbours on each side (and every pair with a vertical
    connector). ``unlisted_sin_half`` per node: a lower bound of sin(θ/2) over the level pairs not
    listed (2.0 where every pair is listed).
    """

    node: np.ndarray
    j: np.ndarray
    k: np.ndarray
    sin_half: np.ndarray
    theta: np.ndarray
    unlisted_sin_half: np.ndarray


_PAIRS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _triu_pairs(start: np.ndarray, count: np.ndarray, nodes: np.ndarray):
    """Every pair of positions ``start[v] + (a, b)``, a < b < count[v], for the given nodes."""
    out_n, out_a, out_b = [], [], []
    for d in np.unique(count[nodes]):
        if d < 2:
            continue
        at = nodes[count[nodes] == d]
        ia, ib = np.triu_indices(int(d), k=1)
        base = start[at][:, None]
        out_n.append(np.repeat(at, len(ia)))
        out_a.append((base + ia).ravel())
        out_b.append((base + ib).ravel())
    if not out_n:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e
    return np.concatenate(out_n), np.concatenate(out_a), np.concatenate(out_b)


def angle_pairs(network: Network) -> AnglePairs:
    """The pairs of airways at each node that the angle conditions need (cached per network).

    At a hub of degree d > `ALL_PAIRS_DEGREE` the level airways are sorted by azimuth and each is
    paired with its next `NEIGHBOURS_PER_SIDE` = K: O(K d) pairs instead of d (d - 1) / 2. A pair not
    listed is at least K + 1 angular gaps apart on both sides, so its angle is at least the smallest
    arc spanned by K + 1 consecutive gaps (``unlisted_sin_half``).
    """
    try:
        return _PAIRS[network]
    except (KeyError, TypeError):
        pass
    he = network.half_edges
    n = network.n_nodes
    deg = np.diff(he.start)
    small = np.flatnonzero((deg >= 2) & (deg <= ALL_PAIRS_DEGREE))
    sn, sa, sb = _triu_pairs(he.start, deg, small)
    parts = [(sn, sa, sb)]
    unlisted = np.full(n, 2.0)
    big = deg > ALL_PAIRS_DEGREE
    if big.any():
        vert = network.vertical[he.airway]
        # level half-edges at big nodes, sorted by (node, azimuth)
        sel = np.flatnonzero(big[he.node] & ~vert)
        az = np.arctan2(he.unit[sel, 1], he.unit[sel, 0])
        sel = sel[np.lexsort((az, he.node[sel]))]
        az = np.arctan2(he.unit[sel, 1], he.unit[sel, 0])
        node = he.node[sel]
        count = np.bincount(node, minlength=n)
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(count, out=start[1:])
        pos = np.arange(len(sel)) - start[node]
        d = count[node]
        for o in range(1, NEIGHBOURS_PER_SIDE + 1):
            keep = (o < d) & ((2 * o < d) | ((2 * o == d) & (pos < o)))
            other = start[node] + (pos + o) % np.maximum(d, 1)
            parts.append((node[keep], sel[keep], sel[other[keep]]))
        k1 = NEIGHBOURS_PER_SIDE + 1
        wide = 2 * NEIGHBOURS_PER_SIDE < d  # nodes with unlisted level pairs
        if wide.any():
            nxt = start[node] + (pos + k1) % np.maximum(d, 1)
            span = az[nxt] - az + np.where(pos + k1 >= d, 2 * np.pi, 0.0)  # K + 1 gaps, counter-clockwise
            lo = np.full(n, np.inf)
            np.minimum.at(lo, node[wide], span[wide])
            has = np.isfinite(lo)
            unlisted[has] = np.sin(np.minimum(lo[has], np.pi) / 2.0)
        # every pair with a vertical connector at a big node
        vsel = np.flatnonzero(big[he.node] & vert)
        if len(vsel):
            vnode = he.node[vsel]
            rep = deg[vnode]
            a = np.repeat(vsel, rep)
            b = np.concatenate([np.arange(he.start[v], he.start[v + 1]) for v in vnode])
            keep = (a != b) & (~vert[b] | (a < b))
            parts.append((he.node[a[keep]], a[keep], b[keep]))
    node = np.concatenate([p[0] for p in parts]).astype(np.int64)
    a = np.concatenate([p[1] for p in parts]).astype(np.int64)
    b = np.concatenate([p[2] for p in parts]).astype(np.int64)
    sin_half = np.linalg.norm(he.unit[a] - he.unit[b], axis=1) / 2.0
    theta = 2.0 * np.arcsin(np.clip(sin_half, 0.0, 1.0))
    out = AnglePairs(node=node, j=he.airway[a], k=he.airway[b], sin_half=sin_half, theta=theta,
                     unlisted_sin_half=unlisted)
    try:
        _PAIRS[network] = out
    except TypeError:
        pass
    return out


def min_angles(network: Network) -> np.ndarray:
    """(n,) the smallest angle (rad) between two airways at each node (NaN with fewer than two).

    From `angle_pairs`: at a big hub the smallest angle is between two angular neighbours.
    """
    pairs = angle_pairs(network)
    out = np.full(network.n_nodes, np.nan)
    if len(pairs.node):
        np.fmin.at(out, pairs.node, pairs.theta)
    return out


# --------------------------------------------------------------------------- P1
def p1_isolation_strip(design: Design) -> Check:
    """Proposition 1: UAVs in the two carriageways of one airway never meet.

    ``r_IS_e > r_a`` for every airway ``e``.
    """
    m = design.network.n_airways
    return Check(RuleCode.P1, "r_IS", np.full(m, design.params.r_a), design.r_IS.copy(), True, no_index(m), np.arange(m))


# --------------------------------------------------------------------------- P4
def connection_pairs(network: Network):
    """(node, airway j, airway k, sin(θ/2)) of every connection joining two level airways."""
    pairs = angle_pairs(network)
    at = network.kind[pairs.node] == CONNECTION
    level = ~network.vertical[pairs.j] & ~network.vertical[pairs.k]
    sel = np.flatnonzero(at & level)
    return pairs.node[sel], pairs.j[sel], pairs.k[sel], pairs.sin_half[sel]


def p4_required(r_a: float, sin_half: np.ndarray) -> np.ndarray:
    """Least strip width Proposition 4 allows at a connection of angle θ: ``r_a / sin(θ/2)``."""
    return r_a / np.maximum(sin_half, MIN_SIN_HALF)


def p4_connection(design: Design) -> Check:
    """Proposition 4: the two chords through a connection are ``r_IS sin(θ/2)`` apart.

    ``r_IS_e > r_a / sin(θ_jk / 2)`` for both airways ``e ∈ {j, k}`` of each connection.
    """
    node, j, k, sin_half = connection_pairs(design.network)
    req = p4_required(design.params.r_a, sin_half)
    airway = np.concatenate([j, k])
    return Check(
        RuleCode.P4, "r_IS", np.concatenate([req, req]), design.r_IS[airway], True,
        np.concatenate([node, node]), airway, airway2=np.concatenate([k, j]),
    )


# --------------------------------------------------------------------------- P3
def level_pairs(network: Network):
    """(node, airway j, airway k, sin(θ/2)) of the pairs of level airways at a node that `angle_pairs`
    lists (every pair at nodes of degree up to `ALL_PAIRS_DEGREE`)."""
    pairs = angle_pairs(network)
    level = ~network.vertical[pairs.j] & ~network.vertical[pairs.k]
    sel = np.flatnonzero(level)
    return pairs.node[sel], pairs.j[sel], pairs.k[sel], pairs.sin_half[sel]


def p3_pairs(network: Network, r_a: float, w: np.ndarray, D: np.ndarray):
    """(node, j, k, sin(θ/2)) of level pairs that hold every node's largest P3 requirement.

    `level_pairs`, plus every level pair at the hubs where the listed pairs might not hold the largest
    requirement. A pair not listed at node ``v`` has ``sin(θ/2) >= s_v`` (``unlisted_sin_half``), so its
    requirement is at most ``sqrt(w_max² + ((r_a + D_max) / (2 s_v))²)`` with the node's widest airway;
    where that bound exceeds the largest listed requirement (unequal strips at a dense hub) the node's
    pairs are all listed. With equal strips the bound never exceeds it: O(K d) pairs per hub.
    """
    node, j, k, s = level_pairs(network)
    unl = angle_pairs(network).unlisted_sin_half
    open_nodes = np.flatnonzero(unl <= 1.0)
    if not len(open_nodes):
        return node, j, k, s
    n = network.n_nodes
    he = network.half_edges
    level = ~network.vertical[he.airway]
    w_max = np.zeros(n)
    D_max = np.zeros(n)
    np.maximum.at(w_max, he.node[level], w[he.airway[level]])
    np.maximum.at(D_max, he.node[level], D[he.airway[level]])
    listed = np.zeros(n)
    np.maximum.at(listed, node, p3_required(r_a, w[j], w[k], D[j], D[k], s))
    bound = np.hypot(w_max, (r_a + D_max) / (2.0 * np.maximum(unl, MIN_SIN_HALF)))
    redo = open_nodes[bound[open_nodes] > listed[open_nodes] * (1.0 + 1e-12)]
    if not len(redo):
        return node, j, k, s
    # every level pair at those nodes (their listed pairs dropped first)
    keep = ~np.isin(node, redo)
    hl = np.flatnonzero(level & np.isin(he.node, redo))
    cnt = np.bincount(he.node[hl], minlength=n)
    st = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(cnt, out=st[1:])
    rn, ra, rb = _triu_pairs(st, cnt, redo)
    a, b = hl[ra], hl[rb]
    rs = np.linalg.norm(he.unit[a] - he.unit[b], axis=1) / 2.0
    return (np.concatenate([node[keep], rn]), np.concatenate([j[keep], he.airway[a]]),
            np.concatenate([k[keep], he.airway[b]]), np.concatenate([s[keep], rs]))


def coincident_links(stars, r_a: float) -> np.ndarray:
    """Mask over the member positions of `geometry.airway_stars`: airways that leave their hub within
    ``2 asin(r_a / (4 L))`` of the next one, ``L`` the star's longest airway.

    Such a pair is degenerate at every width (`p3_degenerate`): ``A >= r_a``, so its P3 requirement is
    at least ``r_a / (2 sin(θ/2)) >= 2 L``, past the end of either airway. It is a listed P3 pair
    (angular neighbours, `angle_pairs`), so the design fails P3 there, or C1 on the shorter airway
    when ``r_IT`` exceeds the requirement; the C3 failures between the airways of such a run and the
    far ends of the others are its consequences and are not searched (at 3,000 coincident airways
    they would be 4.5 million).
    """
    s = stars.owner[stars.member]
    longest = np.zeros(len(stars.centre))
    np.maximum.at(longest, s, stars.length_m)
    gap = np.append(np.diff(stars.azimuth), np.inf)  # to the next position (the last of a star: none)
    return gap <= 2.0 * np.arcsin(np.minimum(1.0, r_a / (4.0 * np.maximum(longest[s], 1e-300))))


def p3_required(r_a: float, w_j, w_k, D_j, D_k, sin_half) -> np.ndarray:
    """Least radius Proposition 3 allows for one pair of airways meeting at an intersection.

    ``sqrt(w_jk**2 + (A_jk / (2 sin(θ_jk/2)))**2)`` with ``A_jk = r_a + (D_j + D_k)/2`` and
    ``w_jk = max(w_j, w_k)``: the closed form of the paper's
    ``(r_a + D) / (2 cos θ_v sin(θ_jk/2))``, ``θ_v = arcsin(w / r_IT)``.
    """
    A = r_a + (D_j + D_k) / 2.0
    return np.hypot(np.maximum(w_j, w_k), A / (2.0 * np.maximum(sin_half, MIN_SIN_HALF)))


def p3_degenerate(required: ArrayLike, shorter_length_m: ArrayLike) -> np.ndarray:
    """True for a *degenerate* pair: Proposition 3 asks for an intersection at least as long as the
    shorter of its two airways (``required >= min(l_j, l_k)``).

    No intersection separates such airways (one that large leaves the shorter airway no room: C1
    fails, and so does X between its two end cylinders); they overlap, as at a fork of a fraction of
    a degree or two coincident airways (0°). Sizing does not let such a pair set the radius.
    """
    return np.greater_equal(required, shorter_length_m)


def p3_intersection(design: Design) -> Check:
    """Proposition 3: airways meeting at an intersection are apart outside its cylinder.

    ``r_IT_v > sqrt(w_jk**2 + (A_jk / (2 sin(θ_jk/2)))**2)`` for every pair of level airways at ``v``
    (checked on `p3_pairs`, which hold each node's largest requirement).
    """
    node, j, k, sin_half = p3_pairs(design.network, design.params.r_a, design.w, design.D)
    req = p3_required(design.params.r_a, design.w[j], design.w[k], design.D[j], design.D[k], sin_half)
    return Check(RuleCode.P3, "r_IT", req, design.r_IT[node], True, node, j, airway2=k)


# --------------------------------------------------------------------------- C4 (P3's r_t term)
def c4_turning(design: Design) -> Check:
    """C4: UAVs can turn inside every connection and hub: ``r_IT_v > r_t``.

    This is the ``r_t`` term of the paper's Proposition 3, ``r_IT > max(..., r_t)``, strict as P3 is;
    kept as its own rule so that a failure names the turning radius.
    """
    nodes = np.flatnonzero(design.network.kind != TERMINATION)
    k = len(nodes)
    return Check(RuleCode.C4, "r_IT", np.full(k, design.params.r_t), design.r_IT[nodes], True, nodes, no_index(k))


# --------------------------------------------------------------------------- P2
def p2_pairs(design: Design, pairs=None):
    """Candidate airway pairs sharing no node, with the distance between their centre lines.

    Candidates: centre lines within ``r_a + (D_i + D_j)/2`` (`geometry.airway_pairs_near`: each grown
    by its own ``D/2``; the airways of a dense hub, which all share it, never paired with each other),
    or the airway pairs ``pairs`` (i, j) a caller found itself (a superset of those within that distance).
    """
    net = design.network
    r_a = design.params.r_a
    i, j = airway_pairs_near(net, design.D / 2.0 + r_a / 2.0) if pairs is None else pairs
    p0, p1 = net.xyz[net.edges[i, 0]], net.xyz[net.edges[i, 1]]
    q0, q1 = net.xyz[net.edges[j, 0]], net.xyz[net.edges[j, 1]]
    d = segment_distance(p0, p1, q0, q1)
    near = d <= r_a + (design.D[i] + design.D[j]) / 2.0
    return i[near], j[near], d[near]


def p2_airways(design: Design, pairs=None) -> Check:
    """Proposition 2: airways that share no node are apart.

    ``d([o_u, o_v], [o_u', o_v']) > r_a + (D_i + D_j)/2``: each point of an airway lies within
    ``D/2`` of its centre line. Candidate pairs come from an STRtree on the centre lines (or are
    ``pairs``, as `p2_pairs`).
    """
    i, j, d = p2_pairs(design, pairs)
    req = design.params.r_a + (design.D[i] + design.D[j]) / 2.0
    return Check(RuleCode.P2, "distance", req, d, True, no_index(len(i)), i, airway2=j)


# --------------------------------------------------------------------------- labels and messages
#: Centre lines of two airways closer than this (metres) cross: the P2 message says so.
CROSSING_TOL_M = 1e-9
#: Airways at a node with an angle below this (degrees) leave in the same direction: the P3 message
#: says no radius separates them (their requirement is finite only through `MIN_SIN_HALF`).
SAME_DIRECTION_DEG = 1e-6


def p1_label(check: Check, i: int, net, volumes=None) -> str:
    return f"P1[airway {net.airway_name(int(check.airway[i]))}]"


def p1_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    name, req = design.network.airway_name(int(check.airway[i])), float(check.required[i])
    return (f"the isolation strip of airway {name} is {fmt(float(check.actual[i]))} m wide; it must be wider than r_a = {fmt(req)} m",
            f"set r_IS of airway {name} above {fmt(req)} m")


def p2_label(check: Check, i: int, net, volumes=None) -> str:
    return f"P2[airways {net.airway_name(int(check.airway[i]))},{net.airway_name(int(check.airway2[i]))}]"


def p2_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net = design.network
    req, act = float(check.required[i]), float(check.actual[i])
    a, b = net.airway_name(int(check.airway[i])), net.airway_name(int(check.airway2[i]))
    if act < CROSSING_TOL_M:
        return (f"airways {a} and {b} cross without a node",
                "add a node at the crossing (it becomes a hub), or move one airway to another altitude")
    op = at_least(check, i)
    return (f"the centre lines of airways {a} and {b} are {fmt(act)} m apart; Proposition 2 needs {op} {fmt(req)} m (r_a + (D_i + D_j)/2)",
            f"move the airways {fmt(req - act)} m further apart, or narrow them (smaller r_AW)")


def p3_label(check: Check, i: int, net, volumes=None) -> str:
    v, e, e2 = int(check.node[i]), int(check.airway[i]), int(check.airway2[i])
    return f"P3[{node_title(net, v)}: airways {airway_from(net, e, v)},{airway_from(net, e2, v)}]"


def p3_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net = design.network
    v, e, e2 = int(check.node[i]), int(check.airway[i]), int(check.airway2[i])
    req = float(check.required[i])
    op = at_least(check, i)
    where = node_title(net, v)
    theta = math.degrees(pair_angle(net, v, e, e2))
    shorter = float(min(net.length_m[e], net.length_m[e2]))
    a, b = airway_from(net, e, v), airway_from(net, e2, v)
    if not math.isfinite(req) or theta < SAME_DIRECTION_DEG:
        return ((f"airways {a} and {b} leave {where} in the same direction (θ = {theta:.2g}°): they overlap; "
                 "no intersection radius separates them"),
                "merge the two airways into one, or move one of their far nodes to open the angle")
    if p3_degenerate(req, shorter):
        return ((f"airways {a} and {b} leave {where} at {theta:.2g}°: they overlap (Proposition 3 needs r_IT {op} "
                 f"{fmt(req)} m, past the end of the shorter airway, {fmt(shorter)} m long: no intersection separates them)"),
                "merge them or move one (open the angle between them)")
    return radius_message(f"airways {a} and {b} (θ = {theta:.1f}°) need r_IT {op} {fmt(req)} m", check, i, net)


def p4_label(check: Check, i: int, net, volumes=None) -> str:
    v = int(check.node[i])
    return f"P4[{node_title(net, v)}: airway {airway_from(net, int(check.airway[i]), v)}]"


def p4_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net = design.network
    v, e, e2 = int(check.node[i]), int(check.airway[i]), int(check.airway2[i])
    req = float(check.required[i])
    theta = math.degrees(2 * math.asin(min(1.0, design.params.r_a / req))) if math.isfinite(req) else 0.0
    return (f"{node_title(net, v)} turns by θ = {theta:.1f}° between airways {airway_from(net, e, v)} and {airway_from(net, e2, v)}: "
            f"r_IS of airway {airway_from(net, e, v)} must exceed r_a / sin(θ/2) = {fmt(req)} m; it is {fmt(float(check.actual[i]))} m",
            f"widen r_IS of airway {net.airway_name(e)} above {fmt(req)} m, or straighten the connection")


def c4_label(check: Check, i: int, net, volumes=None) -> str:
    return f"C4[{node_title(net, int(check.node[i]))}]"


def c4_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net, v = design.network, int(check.node[i])
    what = f"UAVs turning at {node_title(net, v)} need r_IT {at_least(check, i)} r_t = {fmt(float(check.required[i]))} m"
    return radius_message(what, check, i, net)
