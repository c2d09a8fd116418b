"""The paper's Propositions 1–4 and the added conditions C1–C4, T and V, one function each.

Every function takes a `Design` and returns a `Check`: for each instance of the condition the value
the design has (``actual``) and the value it must exceed (``required``; strict ``>`` unless the
condition is ``>=``), in metres, with the node and airways it is about. Requirements are written as
functions of the strip widths so that sizing reuses them (``*_required``).

Angles: ``θ_jk`` is the angle at node ``v`` between airways ``j`` and ``k``; ``sin(θ/2)`` comes from
`skydesign.network.NodePairs` (exact and well conditioned at both ends of (0, π]).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from skydesign.design import Design
from skydesign.geometry import (
    airway_pairs_near,
    airway_z_range,
    centre_line_ends_2d,
    grown_box_pairs,
    interval_gap,
    node_airway_pairs_near,
    point_segment_distance,
    prism_clearance,
    segment_distance,
)
from skydesign.network import CONNECTION, KIND_NAMES, TERMINATION, Network

#: sin(θ/2) below this is an angle too acute for a finite requirement (θ < 2e-9 rad): reported as a
#: named problem ("airways leave in the same direction"), never as infinity.
MIN_SIN_HALF = 1e-9

#: Nodes with at most this many airways have every pair of their airways listed (`angle_pairs`).
ALL_PAIRS_DEGREE = 24
#: At larger hubs each level airway is paired with this many angular neighbours on each side (sorted
#: by azimuth): the pairs that hold the node's largest P3 requirement (see `p3_pairs`).
NEIGHBOURS_PER_SIDE = 4

RULE_TITLES = {
    "P1": "Proposition 1: isolation strip wider than r_a",
    "P2": "Proposition 2: airways that share no node apart",
    "P3": "Proposition 3: airways apart outside the intersection",
    "P4": "Proposition 4: chords through a connection apart",
    "C1": "C1: both intersections fit along the airway",
    "C2": "C2: intersections apart",
    "C3": "C3: intersection apart from foreign airways",
    "C4": "C4 (the r_t term of Proposition 3): intersection radius above the turning radius",
    "T": "T: the intersection holds the airway mouth",
    "V": "V: vertical connector clear of the level airways",
    "X": "X: exact clearance between the volumes",
}

#: What each rule requires and how to satisfy it, in a sentence or two (the help text of SARIF rules).
RULE_DESCRIPTIONS = {
    "P1": "The isolation strip between the two carriageways of an airway must be wider than the separation: "
          "r_IS > r_a. Widen r_IS.",
    "P2": "Two airways that share no node must be apart: the distance between their centre lines exceeds "
          "r_a + (D_i + D_j)/2, D = sqrt(h_AW^2 + W^2) the diagonal of an airway. Move the airways apart or narrow them.",
    "P3": "Two airways meeting at an intersection are apart outside its cylinder: r_IT > sqrt(w^2 + (A / (2 sin(θ/2)))^2), w = max(w_j, w_k), "
          "A = r_a + (D_j + D_k)/2. Enlarge r_IT, most of all where the angle θ between the airways is acute.",
    "P4": "At a connection (two airways) the chords through the intersection are r_IS sin(θ/2) apart: "
          "r_IS > r_a / sin(θ/2). Widen r_IS of both airways or straighten the bend.",
    "C1": "An airway must be longer than the two intersections at its ends plus the separation: "
          "l > r_IT_u + r_IT_v + r_a (vertical connectors: l > (h_IT_u + h_IT_v)/2 + r_a). Lengthen the airway "
          "or shrink its end intersections.",
    "C2": "Two intersections not joined by an airway must be more than r_a apart, cylinder to cylinder. "
          "Move them apart or shrink them.",
    "C3": "An intersection must be more than r_a from every airway it does not serve. Move the airway or shrink the intersection.",
    "C4": "UAVs must be able to turn inside every connection and hub: r_IT >= r_t. Enlarge r_IT.",
    "T": "The intersection must hold the mouth of each airway ending in it where Proposition 3 does not already: "
         "r_IT >= W/2. Enlarge r_IT.",
    "V": "A vertical connector (an airport below or above a node) must fit its intersection and clear the level "
         "airways: r_IT > r_a + D/2 where level airways meet, r_IT >= D/2 elsewhere, and h_IT > r_a between a "
         "connector above and one below. Enlarge r_IT or h_IT.",
    "X": "Exact clearance: every two foreign volumes (carriageways outside the intersections, connectors, "
         "intersection cylinders) are more than r_a apart, vertical gaps counted. Enlarge the radii or move the airways.",
}


@dataclass(frozen=True)
class Check:
    """All instances of one condition.

    ``quantity`` names what ``actual`` and ``required`` measure (``r_IT``, ``r_IS``, ``length``,
    ``distance``, ``clearance``). ``node``/``node2`` and ``airway``/``airway2`` are indices (-1 = none).
    """

    rule: str
    quantity: str
    required: np.ndarray
    actual: np.ndarray
    strict: np.ndarray
    node: np.ndarray
    airway: np.ndarray
    node2: np.ndarray = field(default=None)
    airway2: np.ndarray = field(default=None)

    def __post_init__(self):
        k = len(self.required)
        for name in ("node2", "airway2"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(k, -1, dtype=np.int64))
        object.__setattr__(self, "strict", np.broadcast_to(np.asarray(self.strict, dtype=bool), (k,)))

    def __len__(self) -> int:
        return len(self.required)

    @property
    def passed(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.where(self.strict, self.actual > self.required, self.actual >= self.required)

    @property
    def shortfall(self) -> np.ndarray:
        """required − actual (positive where the check fails)."""
        return self.required - self.actual


def _ints(k: int, value=-1) -> np.ndarray:
    return np.full(k, value, dtype=np.int64)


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
    return Check("P1", "r_IS", np.full(m, design.params.r_a), design.r_IS.copy(), True, _ints(m), np.arange(m))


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
        "P4", "r_IS", np.concatenate([req, req]), design.r_IS[airway], True,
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


def p3_degenerate(required: np.ndarray, shorter_length_m: np.ndarray) -> np.ndarray:
    """True for a *degenerate* pair: Proposition 3 asks for an intersection at least as long as the
    shorter of its two airways (``required >= min(l_j, l_k)``).

    No intersection separates such airways (one that large leaves the shorter airway no room: C1
    fails, and so does X between its two end cylinders); they overlap, as at a fork of a fraction of
    a degree or two coincident airways (0°). Sizing does not let such a pair set the radius.
    """
    return required >= shorter_length_m


def p3_intersection(design: Design) -> Check:
    """Proposition 3: airways meeting at an intersection are apart outside its cylinder.

    ``r_IT_v > sqrt(w_jk**2 + (A_jk / (2 sin(θ_jk/2)))**2)`` for every pair of level airways at ``v``
    (checked on `p3_pairs`, which hold each node's largest requirement).
    """
    node, j, k, sin_half = p3_pairs(design.network, design.params.r_a, design.w, design.D)
    req = p3_required(design.params.r_a, design.w[j], design.w[k], design.D[j], design.D[k], sin_half)
    return Check("P3", "r_IT", req, design.r_IT[node], True, node, j, airway2=k)


# --------------------------------------------------------------------------- C4, T, V
def c4_turning(design: Design) -> Check:
    """C4: UAVs can turn inside every connection and hub: ``r_IT_v > r_t``.

    This is the ``r_t`` term of the paper's Proposition 3, ``r_IT > max(..., r_t)``, strict as P3 is;
    kept as its own rule so that a failure names the turning radius.
    """
    nodes = np.flatnonzero(design.network.kind != TERMINATION)
    k = len(nodes)
    return Check("C4", "r_IT", np.full(k, design.params.r_t), design.r_IT[nodes], True, nodes, _ints(k))


def level_ends(network: Network):
    """(node, airway) of every level airway end."""
    he = network.half_edges
    level = ~network.vertical[he.airway]
    return he.node[level], he.airway[level]


def t_required_nodes(network: Network) -> np.ndarray:
    """(2m,) mask over `level_ends`: ends at nodes where P3 does not already hold the mouth.

    P3's bound exceeds ``w`` at every node with two or more level airways; elsewhere (terminations,
    and nodes whose other airways are vertical) the mouth needs its own check.
    """
    node, _ = level_ends(network)
    count = np.bincount(node, minlength=network.n_nodes)
    return count[node] < 2


def t_mouth(design: Design) -> Check:
    """T: the intersection holds the airway mouth: ``r_IT_v >= w_e`` (binding at terminations)."""
    node, airway = level_ends(design.network)
    sel = t_required_nodes(design.network)
    node, airway = node[sel], airway[sel]
    return Check("T", "r_IT", design.w[airway], design.r_IT[node], False, node, airway)


def vertical_ends(network: Network):
    """(node, connector, node has level airways) of every vertical connector end."""
    he = network.half_edges
    vert = network.vertical[he.airway]
    node, airway = he.node[vert], he.airway[vert]
    level_count = np.bincount(he.node[~vert], minlength=network.n_nodes)
    return node, airway, level_count[node] > 0


def v_required(r_a: float, D_v, with_level) -> np.ndarray:
    """Least radius at the end of a vertical connector of diagonal ``D_v``.

    Where level airways meet the node: ``r_IT > r_a + D_v/2`` (the level airways' volume outside the
    cylinder lies outside the disk ``r_IT``; the connector's within ``D_v/2`` of the axis). Elsewhere
    the cylinder must hold the connector: ``r_IT >= D_v/2``.
    """
    return np.where(with_level, r_a + D_v / 2.0, D_v / 2.0)


def v_connector(design: Design) -> Check:
    """V: vertical connectors (airports below or above a node) fit and clear the level airways."""
    node, airway, with_level = vertical_ends(design.network)
    req = v_required(design.params.r_a, design.D[airway], with_level)
    return Check("V", "r_IT", req, design.r_IT[node], with_level, node, airway)


def stacked_connectors(network: Network):
    """(node, connector up, connector down) at every node with a vertical connector above and below.

    The two connectors are coaxial: only the height of the node's intersection separates them.
    When a node has several connectors on one side, the one listed is the first; the others overlap
    it and C3 reports them.
    """
    he = network.half_edges
    vert = network.vertical[he.airway]
    dz = network.xyz[he.far, 2] - network.xyz[he.node, 2]
    n = network.n_nodes
    up = np.full(n, -1, dtype=np.int64)
    down = np.full(n, -1, dtype=np.int64)
    sel_up = np.flatnonzero(vert & (dz > 0))[::-1]  # reversed, so the first connector is kept
    sel_down = np.flatnonzero(vert & (dz < 0))[::-1]
    up[he.node[sel_up]] = he.airway[sel_up]
    down[he.node[sel_down]] = he.airway[sel_down]
    nodes = np.flatnonzero((up >= 0) & (down >= 0))
    return nodes, up[nodes], down[nodes]


def least_h_IT(network: Network, params) -> np.ndarray:
    """Least intersection heights: ``h_AW``, raised to ``r_a + margin`` where V (stacked) needs it."""
    h_IT = np.full(network.n_nodes, float(params.h_AW))
    nodes, _, _ = stacked_connectors(network)
    h_IT[nodes] = max(params.h_AW, params.r_a + params.margin)
    return h_IT


def v_stacked(design: Design) -> Check:
    """V (stacked connectors): a connector above a node and one below it are ``h_IT_v`` apart.

    ``h_IT_v > r_a`` at every node with a vertical connector going up and one going down: the two are
    coaxial, and the upper one starts at the top of the cylinder, the lower one ends at its bottom.
    Not in the paper (one altitude); found by the soundness benchmark (benchmarks/soundness.py).
    """
    nodes, up, down = stacked_connectors(design.network)
    k = len(nodes)
    return Check("V", "h_IT", np.full(k, design.params.r_a), design.h_IT[nodes], True, nodes, up, airway2=down)


# --------------------------------------------------------------------------- C1
def c1_required(design: Design, r_IT: np.ndarray, h_IT: np.ndarray) -> np.ndarray:
    """Length each airway needs for its two intersections with ``r_a`` between them."""
    net = design.network
    u, v = net.edges[:, 0], net.edges[:, 1]
    level = r_IT[u] + r_IT[v] + design.params.r_a
    vertical = (h_IT[u] + h_IT[v]) / 2.0 + design.params.r_a
    return np.where(net.vertical, vertical, level)


def c1_fit(design: Design) -> Check:
    """C1: ``l_e > r_IT_u + r_IT_v + r_a`` (vertical connectors: ``l_e > (h_IT_u + h_IT_v)/2 + r_a``)."""
    m = design.network.n_airways
    req = c1_required(design, design.r_IT, design.h_IT)
    return Check("C1", "length", req, design.network.length_m.copy(), True, _ints(m), np.arange(m))


# --------------------------------------------------------------------------- C2, C3, P2 (pairs)
def c2_candidates(design: Design):
    """Intersection pairs (u, v) not joined by an airway that C2 could fail at this design's radii:
    their centres' horizontal distance and their cylinders' vertical gap.

    Candidates: centres within ``r_IT_u + r_IT_v + r_a`` (each node's box grown by its own radius).
    """
    net = design.network
    xy = net.xyz[:, :2]
    r_a = design.params.r_a
    i, j = grown_box_pairs(xy, xy, design.r_IT + r_a / 2.0, xy, xy, None, same=True)
    d_xy = np.linalg.norm(xy[i] - xy[j], axis=1)
    near = d_xy <= design.r_IT[i] + design.r_IT[j] + r_a
    i, j, d_xy = i[near], j[near], d_xy[near]
    ends = np.sort(net.edges, axis=1)
    joined = np.isin(i * net.n_nodes + j, ends[:, 0] * net.n_nodes + ends[:, 1])
    i, j, d_xy = i[~joined], j[~joined], d_xy[~joined]
    z = net.xyz[:, 2]
    gap = interval_gap(z[i] - design.h_IT[i] / 2, z[i] + design.h_IT[i] / 2, z[j] - design.h_IT[j] / 2, z[j] + design.h_IT[j] / 2)
    return i, j, d_xy, gap


def c2_pairs(design: Design):
    """Candidate intersection pairs (u, v) not joined by an airway, with their clearance."""
    i, j, d_xy, gap = c2_candidates(design)
    return i, j, prism_clearance(d_xy - design.r_IT[i] - design.r_IT[j], gap)


def c2_intersections(design: Design) -> Check:
    """C2: two intersections that are not the ends of one airway are more than ``r_a`` apart.

    Clearance of two cylinders: ``sqrt(max(0, |o_u - o_v|_xy - r_IT_u - r_IT_v)**2 + gap_z**2)``.
    Only pairs with centres within ``r_IT_u + r_IT_v + r_a`` (from an STRtree) can fail; the others are
    not listed.
    """
    i, j, clearance = c2_pairs(design)
    k = len(i)
    return Check("C2", "clearance", np.full(k, design.params.r_a), clearance, True, i, _ints(k), node2=j)


def c3_candidates(design: Design):
    """(node, foreign airway) pairs that C3 could fail at this design's radii: the node's horizontal
    distance to the airway's centre line and the vertical gap between cylinder and airway.

    Candidates: centre lines within ``r_IT_v + reach_e + r_a`` of the node
    (`geometry.node_airway_pairs_near`: each grown by its own reach; the airways of a dense hub found
    by azimuth from the hub). At a dense hub, the far end of an airway is not paired with the airways
    it leaves the hub with in a run of `coincident_links`: P3 fails there already (one named problem).
    """
    net = design.network
    a, b = centre_line_ends_2d(design)
    xy = net.xyz[:, :2]
    r_a = design.params.r_a
    v, e = node_airway_pairs_near(net, design.r_IT + r_a / 2.0, design.reach + r_a / 2.0,
                                  lambda stars: coincident_links(stars, r_a))
    d_xy = point_segment_distance(xy[v], a[e], b[e])
    near = d_xy <= design.r_IT[v] + design.reach[e] + r_a
    v, e, d_xy = v[near], e[near], d_xy[near]
    z_lo, z_hi = airway_z_range(design)
    zv = net.xyz[v, 2]
    gap = interval_gap(zv - design.h_IT[v] / 2, zv + design.h_IT[v] / 2, z_lo[e], z_hi[e])
    return v, e, d_xy, gap


def c3_pairs(design: Design):
    """Candidate (node, foreign airway) pairs with a lower bound of their clearance."""
    v, e, d_xy, gap = c3_candidates(design)
    return v, e, prism_clearance(d_xy - design.r_IT[v] - design.reach[e], gap)


def c3_intersection_airway(design: Design) -> Check:
    """C3: an intersection and an airway not incident to it are more than ``r_a`` apart.

    Lower bound of the clearance: the airway's volume lies within ``w_e`` (level) or ``D_e/2``
    (vertical) of its centre line horizontally, so
    ``sqrt(max(0, d_xy(o_v, centre line) - r_IT_v - w_e)**2 + gap_z**2) > r_a``.
    """
    v, e, clearance = c3_pairs(design)
    return Check("C3", "clearance", np.full(len(v), design.params.r_a), clearance, True, v, e)


def p2_pairs(design: Design):
    """Candidate airway pairs sharing no node, with the distance between their centre lines.

    Candidates: centre lines within ``r_a + (D_i + D_j)/2`` (`geometry.airway_pairs_near`: each grown
    by its own ``D/2``; the airways of a dense hub, which all share it, never paired with each other).
    """
    net = design.network
    r_a = design.params.r_a
    i, j = airway_pairs_near(net, design.D / 2.0 + r_a / 2.0)
    p0, p1 = net.xyz[net.edges[i, 0]], net.xyz[net.edges[i, 1]]
    q0, q1 = net.xyz[net.edges[j, 0]], net.xyz[net.edges[j, 1]]
    d = segment_distance(p0, p1, q0, q1)
    near = d <= r_a + (design.D[i] + design.D[j]) / 2.0
    return i[near], j[near], d[near]


def p2_airways(design: Design) -> Check:
    """Proposition 2: airways that share no node are apart.

    ``d([o_u, o_v], [o_u', o_v']) > r_a + (D_i + D_j)/2``: each point of an airway lies within
    ``D/2`` of its centre line. Candidate pairs come from an STRtree on the centre lines.
    """
    i, j, d = p2_pairs(design)
    req = design.params.r_a + (design.D[i] + design.D[j]) / 2.0
    return Check("P2", "distance", req, d, True, _ints(len(i)), i, airway2=j)


PAPER_CHECKS = (
    p1_isolation_strip,
    p2_airways,
    p3_intersection,
    p4_connection,
    c1_fit,
    c2_intersections,
    c3_intersection_airway,
    c4_turning,
    t_mouth,
    v_connector,
    v_stacked,
)


def kind_name(network: Network, node: int) -> str:
    return KIND_NAMES[network.kind[node]]
