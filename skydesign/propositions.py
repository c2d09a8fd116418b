"""The paper's Propositions 1–4 and the added conditions C1–C4, T and V, one function each.

Every function takes a `Design` and returns a `Check`: for each instance of the condition the value
the design has (``actual``) and the value it must exceed (``required``; strict ``>`` unless the
condition is ``>=``), in metres, with the node and airways it is about. Requirements are written as
functions of the strip widths so that sizing reuses them (``*_required``).

Angles: ``θ_jk`` is the angle at node ``v`` between airways ``j`` and ``k``; ``sin(θ/2)`` comes from
`skydesign.network.NodePairs` (exact and well conditioned at both ends of (0, π]).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skydesign.design import Design
from skydesign.geometry import (
    airway_z_range,
    centre_line_ends_2d,
    interval_gap,
    near_segments,
    prism_clearance,
    segment_distance,
)
from skydesign.network import CONNECTION, KIND_NAMES, TERMINATION, Network

#: sin(θ/2) below this is an angle too acute for a finite requirement (θ < 2e-9 rad): reported as a
#: named problem ("airways leave in the same direction"), never as infinity.
MIN_SIN_HALF = 1e-9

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
    pairs = network.node_pairs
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
    """(node, airway j, airway k, sin(θ/2)) of every pair of level airways meeting at a node."""
    pairs = network.node_pairs
    level = ~network.vertical[pairs.j] & ~network.vertical[pairs.k]
    sel = np.flatnonzero(level)
    return pairs.node[sel], pairs.j[sel], pairs.k[sel], pairs.sin_half[sel]


def p3_required(r_a: float, w_j, w_k, D_j, D_k, sin_half) -> np.ndarray:
    """Least radius Proposition 3 allows for one pair of airways meeting at an intersection.

    ``sqrt(w_jk**2 + (A_jk / (2 sin(θ_jk/2)))**2)`` with ``A_jk = r_a + (D_j + D_k)/2`` and
    ``w_jk = max(w_j, w_k)``: the closed form of the paper's
    ``(r_a + D) / (2 cos θ_v sin(θ_jk/2))``, ``θ_v = arcsin(w / r_IT)``.
    """
    A = r_a + (D_j + D_k) / 2.0
    return np.hypot(np.maximum(w_j, w_k), A / (2.0 * np.maximum(sin_half, MIN_SIN_HALF)))


def p3_intersection(design: Design) -> Check:
    """Proposition 3: airways meeting at an intersection are apart outside its cylinder.

    ``r_IT_v > sqrt(w_jk**2 + (A_jk / (2 sin(θ_jk/2)))**2)`` for every pair of level airways at ``v``.
    """
    node, j, k, sin_half = level_pairs(design.network)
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
    their centres' horizontal distance and their cylinders' vertical gap."""
    net = design.network
    xy = net.xyz[:, :2]
    reach = 2.0 * float(design.r_IT.max(initial=0.0)) + design.params.r_a
    i, j, d_xy = near_segments(xy, xy, xy, xy, reach, same=True)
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
    Only pairs within ``2 max r_IT + r_a`` (from an STRtree) can fail; the others are not listed.
    """
    i, j, clearance = c2_pairs(design)
    k = len(i)
    return Check("C2", "clearance", np.full(k, design.params.r_a), clearance, True, i, _ints(k), node2=j)


def c3_candidates(design: Design):
    """(node, foreign airway) pairs that C3 could fail at this design's radii: the node's horizontal
    distance to the airway's centre line and the vertical gap between cylinder and airway."""
    net = design.network
    a, b = centre_line_ends_2d(design)
    xy = net.xyz[:, :2]
    reach = float(design.r_IT.max(initial=0.0)) + float(design.reach.max(initial=0.0)) + design.params.r_a
    v, e, d_xy = near_segments(xy, xy, a, b, reach)
    foreign = (net.edges[e, 0] != v) & (net.edges[e, 1] != v)
    v, e, d_xy = v[foreign], e[foreign], d_xy[foreign]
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
    """Candidate airway pairs sharing no node, with the distance between their centre lines."""
    net = design.network
    a, b = centre_line_ends_2d(design)
    reach = design.params.r_a + float(design.D.max(initial=0.0))
    i, j, _ = near_segments(a, b, a, b, reach, same=True)
    ei, ej = net.edges[i], net.edges[j]
    share = (ei[:, :1] == ej).any(axis=1) | (ei[:, 1:] == ej).any(axis=1)
    i, j = i[~share], j[~share]
    p0, p1 = net.xyz[net.edges[i, 0]], net.xyz[net.edges[i, 1]]
    q0, q1 = net.xyz[net.edges[j, 0]], net.xyz[net.edges[j, 1]]
    return i, j, segment_distance(p0, p1, q0, q1)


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
