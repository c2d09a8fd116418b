"""The conditions skydesign adds to the paper's: C1 (both intersections fit along an airway), C2
(intersections apart), C3 (an intersection apart from the airways it does not serve), T (the
intersection holds each airway mouth) and V (vertical connectors), one check function each, with
each rule's ``*_label`` and ``*_message``.

Like `skydesign.rules.paper`, every check takes a `Design` and returns a `Check`.
"""

from __future__ import annotations

import numpy as np

from skydesign.design import Design
from skydesign.geometry import (
    airway_z_range,
    centre_line_ends_2d,
    grown_box_pair_pieces,
    grown_box_pairs,
    interval_gap,
    node_airway_pairs_near,
    point_segment_distance,
    prism_clearance,
)
from skydesign.network import Network
from skydesign.rules.check import Check, no_index
from skydesign.rules.codes import RuleCode
from skydesign.rules.names import airway_from, at_least, fmt, node_title, radius_message
from skydesign.rules.paper import coincident_links


# --------------------------------------------------------------------------- T, V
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
    return Check(RuleCode.T, "r_IT", design.w[airway], design.r_IT[node], False, node, airway)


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
    return Check(RuleCode.V, "r_IT", req, design.r_IT[node], with_level, node, airway)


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
    return Check(RuleCode.V, "h_IT", np.full(k, design.params.r_a), design.h_IT[nodes], True, nodes, up, airway2=down)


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
    return Check(RuleCode.C1, "length", req, design.network.length_m.copy(), True, no_index(m), np.arange(m))


# --------------------------------------------------------------------------- C2, C3
def c2_reach(design: Design) -> np.ndarray:
    """How far C2's candidate search grows each node's box: ``r_IT + r_a / 2`` (two boxes meet when
    the centres are within ``r_IT_u + r_IT_v + r_a`` along each axis)."""
    return design.r_IT + design.params.r_a / 2.0


def c2_candidates(design: Design, pairs=None):
    """Intersection pairs (u, v) not joined by an airway that C2 could fail at this design's radii:
    their centres' horizontal distance and their cylinders' vertical gap.

    Candidates: centres within ``r_IT_u + r_IT_v + r_a`` (each node's box grown by its own radius), or
    among the node pairs ``pairs`` (u, v) a caller found itself (a superset of the pairs that close).
    """
    net = design.network
    xy = net.xyz[:, :2]
    r_a = design.params.r_a
    i, j = grown_box_pairs(xy, xy, c2_reach(design), xy, xy, None, same=True) if pairs is None else pairs
    d_xy = np.linalg.norm(xy[i] - xy[j], axis=1)
    near = d_xy <= design.r_IT[i] + design.r_IT[j] + r_a
    i, j, d_xy = i[near], j[near], d_xy[near]
    ends = np.sort(net.edges, axis=1)
    joined = np.isin(i * net.n_nodes + j, ends[:, 0] * net.n_nodes + ends[:, 1])
    i, j, d_xy = i[~joined], j[~joined], d_xy[~joined]
    z = net.xyz[:, 2]
    gap = interval_gap(z[i] - design.h_IT[i] / 2, z[i] + design.h_IT[i] / 2, z[j] - design.h_IT[j] / 2, z[j] + design.h_IT[j] / 2)
    return i, j, d_xy, gap


def c2_pairs(design: Design, pairs=None):
    """Candidate intersection pairs (u, v) not joined by an airway, with their clearance (``pairs``: as
    `c2_candidates`)."""
    i, j, d_xy, gap = c2_candidates(design, pairs)
    return i, j, prism_clearance(d_xy - design.r_IT[i] - design.r_IT[j], gap)


def c2_intersections(design: Design, pairs=None) -> Check:
    """C2: two intersections that are not the ends of one airway are more than ``r_a`` apart.

    Clearance of two cylinders: ``sqrt(max(0, |o_u - o_v|_xy - r_IT_u - r_IT_v)**2 + gap_z**2)``.
    Only pairs with centres within ``r_IT_u + r_IT_v + r_a`` (from an STRtree) can fail; the others are
    not listed. ``pairs``: candidate node pairs found by the caller (`c2_candidates`).
    """
    i, j, clearance = c2_pairs(design, pairs)
    k = len(i)
    return Check(RuleCode.C2, "clearance", np.full(k, design.params.r_a), clearance, True, i, no_index(k), node2=j)


def c3_candidates(design: Design, pairs=None):
    """(node, foreign airway) pairs that C3 could fail at this design's radii: the node's horizontal
    distance to the airway's centre line and the vertical gap between cylinder and airway.

    Candidates: centre lines within ``r_IT_v + reach_e + r_a`` of the node
    (`geometry.node_airway_pairs_near`: each grown by its own reach; the airways of a dense hub found
    by azimuth from the hub). At a dense hub, the far end of an airway is not paired with the airways
    it leaves the hub with in a run of `skydesign.rules.paper.coincident_links`: P3 fails there already
    (one named problem). ``pairs`` (node, airway not ending there), when given, are the candidates
    instead: a superset, found by the caller, of the pairs within that distance.
    """
    net = design.network
    a, b = centre_line_ends_2d(design)
    xy = net.xyz[:, :2]
    r_a = design.params.r_a
    v, e = node_airway_pairs_near(net, design.r_IT + r_a / 2.0, design.reach + r_a / 2.0,
                                  lambda stars: coincident_links(stars, r_a)) if pairs is None else pairs
    d_xy = point_segment_distance(xy[v], a[e], b[e])
    near = d_xy <= design.r_IT[v] + design.reach[e] + r_a
    v, e, d_xy = v[near], e[near], d_xy[near]
    z_lo, z_hi = airway_z_range(design)
    zv = net.xyz[v, 2]
    gap = interval_gap(zv - design.h_IT[v] / 2, zv + design.h_IT[v] / 2, z_lo[e], z_hi[e])
    return v, e, d_xy, gap


def c3_pairs(design: Design, pairs=None):
    """Candidate (node, foreign airway) pairs with a lower bound of their clearance (``pairs``: as
    `c3_candidates`)."""
    v, e, d_xy, gap = c3_candidates(design, pairs)
    return v, e, prism_clearance(d_xy - design.r_IT[v] - design.reach[e], gap)


def c3_intersection_airway(design: Design, pairs=None) -> Check:
    """C3: an intersection and an airway not incident to it are more than ``r_a`` apart.

    Lower bound of the clearance: the airway's volume lies within ``w_e`` (level) or ``D_e/2``
    (vertical) of its centre line horizontally, so
    ``sqrt(max(0, d_xy(o_v, centre line) - r_IT_v - w_e)**2 + gap_z**2) > r_a``. ``pairs``: candidate
    (node, airway) pairs found by the caller (`c3_candidates`).
    """
    v, e, clearance = c3_pairs(design, pairs)
    return Check(RuleCode.C3, "clearance", np.full(len(v), design.params.r_a), clearance, True, v, e)


def c2_pieces(design: Design):
    """`c2_intersections(design)` in consecutive pieces (`geometry.grown_box_pair_pieces` of the boxes
    `c2_candidates` grows): their instances, in order, are its."""
    xy = design.network.xyz[:, :2]
    for pairs in grown_box_pair_pieces(xy, xy, c2_reach(design)):
        yield c2_intersections(design, pairs)


# --------------------------------------------------------------------------- labels and messages
def c1_label(check: Check, i: int, net, volumes=None) -> str:
    return f"C1[airway {net.airway_name(int(check.airway[i]))}]"


def c1_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net = design.network
    e = int(check.airway[i])
    req, act = float(check.required[i]), float(check.actual[i])
    u, w = net.edges[e]
    if net.vertical[e]:
        return (f"vertical connector {net.airway_name(e)} is {fmt(act)} m long; its intersections (h_IT {fmt(design.h_IT[u])} m and {fmt(design.h_IT[w])} m) with r_a between them need more than {fmt(req)} m",
                f"raise the upper node by {fmt(req - act)} m or more, or lower the airway height h_AW")
    return (f"airway {net.airway_name(e)} is {fmt(act)} m long; its intersections (r_IT {fmt(design.r_IT[u])} m and {fmt(design.r_IT[w])} m) with r_a between them need more than {fmt(req)} m",
            f"lengthen the airway by {fmt(req - act)} m, shrink the intersections (--method exact may allow smaller radii), or narrow the airways")


def c2_label(check: Check, i: int, net, volumes=None) -> str:
    return f"C2[intersections {net.node_ids[int(check.node[i])]},{net.node_ids[int(check.node2[i])]}]"


def c2_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    ids = design.network.node_ids
    return (f"intersections {ids[int(check.node[i])]} and {ids[int(check.node2[i])]} are {fmt(float(check.actual[i]))} m apart (cylinder to cylinder); more than r_a = {fmt(float(check.required[i]))} m needed",
            "move the two nodes apart, merge them into one intersection, or shrink their radii")


def c3_label(check: Check, i: int, net, volumes=None) -> str:
    return f"C3[intersection {net.node_ids[int(check.node[i])]}: airway {net.airway_name(int(check.airway[i]))}]"


def c3_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net = design.network
    node, airway = net.node_ids[int(check.node[i])], net.airway_name(int(check.airway[i]))
    return (f"intersection {node} is {fmt(float(check.actual[i]))} m from airway {airway}, which does not meet it; more than r_a = {fmt(float(check.required[i]))} m needed",
            f"move node {node} away from the airway, or split the airway at a node there")


def t_label(check: Check, i: int, net, volumes=None) -> str:
    v = int(check.node[i])
    return f"T[{node_title(net, v)}: airway {airway_from(net, int(check.airway[i]), v)}]"


def t_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net, v, req = design.network, int(check.node[i]), fmt(float(check.required[i]))
    what = f"the mouth of airway {airway_from(net, int(check.airway[i]), v)} (half-width {req} m) needs r_IT {at_least(check, i)} {req} m"
    return radius_message(what, check, i, net)


def v_label(check: Check, i: int, net, volumes=None) -> str:
    v, e = int(check.node[i]), int(check.airway[i])
    if check.quantity == "h_IT":
        return f"V[{node_title(net, v)}: connectors {airway_from(net, e, v)},{airway_from(net, int(check.airway2[i]), v)}]"
    return f"V[{node_title(net, v)}: connector {airway_from(net, e, v)}]"


def v_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net = design.network
    v, e = int(check.node[i]), int(check.airway[i])
    req = fmt(float(check.required[i]))
    if check.quantity == "h_IT":
        return (f"vertical connectors {airway_from(net, e, v)} (up) and {airway_from(net, int(check.airway2[i]), v)} (down) at {node_title(net, v)} are "
                f"h_IT = {fmt(float(check.actual[i]))} m apart (the height of its intersection); UAVs in them must be more than r_a = {req} m apart",
                f"raise h_IT at node {net.node_ids[v]} above {req} m")
    what = (f"vertical connector {airway_from(net, e, v)} needs r_IT {at_least(check, i)} {req} m"
            + (" (r_a + D/2, clear of the level airways)" if check.strict[i] else " (D/2, to hold the connector)"))
    return radius_message(what, check, i, net)
