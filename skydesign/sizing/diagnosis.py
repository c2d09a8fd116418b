"""What a city allows: its obstacles grouped by cause, and the carriageway widths it hosts.

With the paper's parameters a real street network is often infeasible in places. A list of rule
failures (C1, C3, P2 ...) does not tell a planner what to change, so every violation is given one
of a few causes in plain words (`RULE_CAUSES` is the one table from rule codes to causes):

======================  =====================================  ===============================
cause                   in words                               rules
======================  =====================================  ===============================
``short_block``         block too short for two intersections  C1; C2, C3, P2, X next to a short
                                                               block; X between the two ends
                                                               of one airway
``acute_fork``          fork too acute                         P3, P4; X between two airways
                                                               that meet; and any C1, C2, C3,
                                                               P2 that right-angle forks clear
``too_close``           parallel streets too close             P2, C2, C3; other X
``undersized``          intersection or strip too small        P1, C4, T, V (stored designs)
======================  =====================================  ===============================

P4 (``r_IS > r_a / sin(θ/2)``) is an angle condition at a bend, so it counts as an acute fork, not
as a length condition. In sizing, P3 and P4 never fail for a finite angle: the least design meets
them by growing the intersection radius and the strip. An acute fork then shows up as a C1, C2, C3
or P2 failure further on (a huge intersection that does not fit on its block or reaches the next
street). That is why a failure of C1, C2, C3 or P2 counts as ``acute_fork`` when it would pass if
every fork sharper than `ACUTE_DEG` (60°) were opened to `RIGHT_ANGLE_DEG` (the least radii and
strips recomputed with those angles at 90°, never larger than the design's). It stays
``short_block`` or ``too_close`` when it fails even then; forks between 60° and 90° are ordinary
junctions, not the cause. A short block also brings its junction within reach of the streets
at the next junction: a C3 failure between a junction and a street at a neighbouring junction, a
C2 failure between two junctions with a common neighbour, or a P2 failure between two streets that
end at the two ends of one block counts as ``short_block`` when that block fails C1 (for X, which
has no C1: always). Exact violations (X) are classified by
what the two volumes are; no such counterfactual is run for them.

Widths come from the capacity computation (`skydesign.sizing.widest`), which `size` runs in
capacity mode and when it diagnoses an infeasible design. They are the largest uniform ``r_AW``
the whole network hosts, and the width ``p`` of the airways host for p = 50 % and 90 %: the
largest ``w`` such that a share ``p`` of the airways have a per-airway limit of at least ``w``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from skydesign.design import Design
from skydesign.geometry import airway_z_range, interval_gap, point_segment_distance, prism_clearance
from skydesign.io import json_number
from skydesign.network import TERMINATION
from skydesign.rules.added import level_ends, t_required_nodes, v_required, vertical_ends
from skydesign.rules.catalogue import RULES, SPACING_RULES, check_label, painted_elements
from skydesign.rules.check import reported
from skydesign.rules.codes import RuleCode
from skydesign.rules.paper import angle_pairs, connection_pairs, level_pairs, min_angles, p3_required, p4_required

#: Causes, in the order they are listed and take precedence on the map.
CAUSES = ("acute_fork", "short_block", "too_close", "undersized")
CAUSE_TITLES = {
    "short_block": "block too short for two intersections",
    "acute_fork": "fork too acute",
    "too_close": "parallel streets too close",
    "undersized": "intersection or strip smaller than its rule requires",
}
CAUSE_EXPLANATIONS = {
    "short_block": "the street between two junctions is shorter than its two intersection cylinders with r_a between them "
                   "(C1): merge the two junctions into one, lengthen the block, or narrow the airways",
    "acute_fork": "two streets leave a junction at so small an angle that the intersection must be very large (P3), or a "
                  "bend is too sharp for the isolation strip (P4); the failure would go if the fork were a right angle: "
                  "open the fork, or merge the two streets near the junction",
    "too_close": "two streets, two junctions, or a junction and a street that do not meet are closer than the airways' "
                 "widths allow (P2, C2, C3, X): merge them, move one, or put one at another altitude",
    "undersized": "a stored intersection radius or strip is smaller than its rule requires (P1, C4, T, V): re-size the "
                  "network with skydesign size",
}
#: Rule code -> cause, from the catalogue (`skydesign.rules.catalogue.Rule.cause`), grouped by cause.
#: X is split by what its two volumes are; C1, C2, C3 and P2 become ``acute_fork`` where right-angle
#: forks would clear them (see the module docstring).
RULE_CAUSES = {code: r.cause for code, r in sorted(RULES.items(), key=lambda item: list(CAUSE_TITLES).index(item[1].cause))}
#: Forks sharper than ACUTE_DEG count as acute; the counterfactual opens them to RIGHT_ANGLE_DEG.
ACUTE_DEG = 60.0
RIGHT_ANGLE_DEG = 90.0
#: Shares of the airways for which the hosted width is reported.
HOSTED_SHARES = (0.5, 0.9)


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Widths:
    """Carriageway widths the network hosts (paper method), metres.

    ``max_r_AW``: the largest uniform width the whole network hosts; ``hosted`` maps a share of
    the airways (0.5, 0.9) to the largest width that share hosts; ``n_hosting_given`` airways host
    the given ``r_AW``; ``per_airway`` the per-airway limits; a limit equal to ``cap`` means "at
    least ``cap``" (the search stopped there).
    """

    given_r_AW: float
    max_r_AW: float
    hosted: dict
    n_hosting_given: int
    per_airway: np.ndarray
    cap: float

    @property
    def share_hosting_given(self) -> float:
        return self.n_hosting_given / max(len(self.per_airway), 1)


@dataclass(frozen=True)
class CauseGroup:
    """The violations of one cause and the airways and junctions they are about (indices)."""

    cause: str
    rules: dict
    n_violations: int
    airways: np.ndarray
    nodes: np.ndarray
    acute_nodes: np.ndarray
    worst_label: str
    worst_message: str
    #: the worst violation's place in street names (`skydesign.prepare.places`; '' without names)
    worst_place: str = ""

    @property
    def title(self) -> str:
        return CAUSE_TITLES[self.cause]


@dataclass(frozen=True, eq=False)
class CityAllows:
    """What a sized network allows: its obstacles by cause and the widths it hosts.

    ``causes`` holds one cause per violation of the result (same order as ``violations``);
    ``airway_cause`` / ``node_cause`` the first cause (in `CAUSES` order) of each element that
    fails, '' where none does; ``widths`` is None when no capacity was computed (a feasible network
    sized at a given width). ``street_names`` per airway the names of its streets (a prepared
    network's ``name``), ``streets`` per airway its street chain (``chain``, else the airway);
    ``min_angle_deg`` per node the smallest angle between two of its airways (NaN with fewer than two).
    """

    design: Design
    feasible: bool
    violations: tuple
    causes: tuple
    groups: tuple
    airway_cause: np.ndarray
    node_cause: np.ndarray
    widths: Widths | None
    street_names: tuple
    streets: tuple
    min_angle_deg: np.ndarray

    def to_dict(self) -> dict:
        """The ``city_allows`` block of the JSON result."""
        net = self.design.network
        out: dict[str, Any] = {
            "feasible": self.feasible,
            "given_r_AW": json_number(self.design.params.r_AW),
            "widths": None,
            "causes": [],
            "rule_causes": dict(RULE_CAUSES),
            "acute_deg": ACUTE_DEG,
            "right_angle_deg": RIGHT_ANGLE_DEG,
        }
        if self.widths is not None:
            w = self.widths
            out["widths"] = {
                "max_r_AW": json_number(w.max_r_AW),
                **{f"r_AW_hosted_by_{round(100 * s)}pct": json_number(v) for s, v in w.hosted.items()},
                "airways_hosting_given_r_AW": int(w.n_hosting_given),
                "share_hosting_given_r_AW": json_number(w.share_hosting_given, 4),
                "search_cap_m": json_number(w.cap),
            }
        angles = self.min_angle_deg
        advice = prepare_advice(self)
        out["prepared"] = prepared_settings(net) is not None
        for g in self.groups:
            names = group_street_names(self, g)
            out["causes"].append({
                "cause": g.cause,
                "title": g.title,
                "explanation": CAUSE_EXPLANATIONS[g.cause],
                "rules": dict(g.rules),
                "violations": g.n_violations,
                "airways": [net.airway_ids(int(e)) for e in g.airways],
                "nodes": [net.node_ids[int(v)] for v in g.nodes],
                "streets": len({self.streets[e] for e in g.airways}),
                "street_names": names,
                "acute_junctions": [{"id": net.node_ids[int(v)], "min_angle_deg": json_number(angles[v], 3)} for v in g.acute_nodes],
                "worst": {"label": g.worst_label, "message": g.worst_message, "place": g.worst_place},
                "prepare_advice": [a.to_dict() for a in advice if a.cause == g.cause],
            })
        return out




# --------------------------------------------------------------------------- helpers
def min_angles_deg(network) -> np.ndarray:
    """(n,) the smallest angle (degrees) between two airways at each node (NaN with fewer than two)."""
    return np.degrees(min_angles(network))


def hosted_width(per_airway: np.ndarray, share: float) -> float:
    """The largest width ``w`` such that at least ``share`` of the airways have a limit of ``w`` or more."""
    per = np.sort(np.asarray(per_airway, dtype=float))[::-1]
    if not len(per):
        return float("nan")
    k = max(1, math.ceil(share * len(per) - 1e-9))
    return float(per[k - 1])


def widths_of(capacity, given_r_AW: float, margin: float, max_r_AW: float | None = None) -> Widths:
    """`Widths` from a `skydesign.sizing.Capacity` (``max_r_AW`` as `size` reports it, when known)."""
    per = np.asarray(capacity.per_airway, dtype=float)
    if max_r_AW is None:  # as size --maximize-width states it: the supremum less the margin
        max_r_AW = max(0.0, capacity.max_r_AW - margin) if capacity.max_r_AW < capacity.cap else capacity.max_r_AW
    hosting = (per > given_r_AW) | (per >= capacity.cap)
    return Widths(
        given_r_AW=float(given_r_AW),
        max_r_AW=float(max_r_AW),
        hosted={s: hosted_width(per, s) for s in HOSTED_SHARES},
        n_hosting_given=int(hosting.sum()),
        per_airway=per,
        cap=float(capacity.cap),
    )


def airway_attribute(network, name: str) -> tuple:
    """Per airway, the string value of edge attribute ``name`` on its first input edge ('' when absent)."""
    G = network.graph
    if G is None:
        return ("",) * network.n_airways
    multi = G.is_multigraph()
    adj = G.adj  # the adjacency mapping: far cheaper per edge than the G.edges view
    out = []
    for refs in network.edge_refs:
        ref = refs[0]
        data = adj[ref[0]][ref[1]][ref[2]] if multi else adj[ref[0]][ref[1]]
        value = data.get(name)
        out.append("" if value is None else str(value))
    return tuple(out) if len(out) == network.n_airways else ("",) * network.n_airways


def opened_radii(design, acute_deg: float = ACUTE_DEG, open_to_deg: float = RIGHT_ANGLE_DEG) -> tuple[np.ndarray, np.ndarray]:
    """Least strips and radii (paper method) with every fork sharper than ``acute_deg`` opened to ``open_to_deg``.

    The rules of `skydesign.sizing.least_design` (P1, P4, P3, C4, T, V, margins included) with
    ``θ`` replaced by ``open_to_deg`` where it is below ``acute_deg``; each value is capped at the
    design's own, so only opening forks can shrink it. Returns ``(r_IS, r_IT)``.
    """
    net, p = design.network, design.params
    m = net.n_airways
    s_acute = math.sin(math.radians(acute_deg) / 2.0)
    s_open = math.sin(math.radians(open_to_deg) / 2.0)

    def opened(s):
        return np.where(s < s_acute, np.maximum(s, s_open), s)

    r_IS = np.full(m, p.r_a + p.margin)
    node, j, k, s = connection_pairs(net)
    req = p4_required(p.r_a, opened(s)) + p.margin
    np.maximum.at(r_IS, j, req)
    np.maximum.at(r_IS, k, req)
    r_IS = np.minimum(r_IS, design.r_IS)
    r_AW = design.r_AW
    w = r_AW + r_IS / 2.0
    D = np.hypot(p.h_AW, 2.0 * r_AW + r_IS)
    r_IT = np.where(net.kind != TERMINATION, p.r_t, 0.0)
    node, j, k, s = level_pairs(net)
    np.maximum.at(r_IT, node, p3_required(p.r_a, w[j], w[k], D[j], D[k], opened(s)) + p.margin)
    t_node, t_airway = level_ends(net)
    sel = t_required_nodes(net)
    np.maximum.at(r_IT, t_node[sel], w[t_airway[sel]])
    v_node, v_airway, with_level = vertical_ends(net)
    np.maximum.at(r_IT, v_node, v_required(p.r_a, D[v_airway], with_level) + np.where(with_level, p.margin, 0.0))
    return r_IS, np.minimum(r_IT, design.r_IT)


def _rescued(design, checks, r_IS_cf, r_IT_cf) -> set:
    """Labels of the failed C1, C2, C3, P2 instances that pass with the opened radii and strips."""
    net, p = design.network, design.params
    xy, z = net.xyz[:, :2], net.xyz[:, 2]
    D_cf = np.hypot(p.h_AW, 2.0 * design.r_AW + r_IS_cf)
    reach_cf = np.where(net.vertical, D_cf / 2.0, design.r_AW + r_IS_cf / 2.0)
    out: set[str] = set()
    for check in checks:
        if check.rule not in SPACING_RULES:
            continue
        bad = np.sort(reported(check))  # only the listed violations are explained
        if not len(bad):
            continue
        if check.rule == RuleCode.C1:
            e = check.airway[bad]
            u, v = net.edges[e, 0], net.edges[e, 1]
            ok = ~net.vertical[e] & (net.length_m[e] > r_IT_cf[u] + r_IT_cf[v] + p.r_a)
        elif check.rule == RuleCode.C2:
            a, b = check.node[bad], check.node2[bad]
            d = np.linalg.norm(xy[a] - xy[b], axis=1)
            gap = interval_gap(z[a] - design.h_IT[a] / 2, z[a] + design.h_IT[a] / 2, z[b] - design.h_IT[b] / 2, z[b] + design.h_IT[b] / 2)
            ok = prism_clearance(d - r_IT_cf[a] - r_IT_cf[b], gap) > p.r_a
        elif check.rule == RuleCode.C3:
            v, e = check.node[bad], check.airway[bad]
            d = point_segment_distance(xy[v], xy[net.edges[e, 0]], xy[net.edges[e, 1]])
            z_lo, z_hi = airway_z_range(design)
            gap = interval_gap(z[v] - design.h_IT[v] / 2, z[v] + design.h_IT[v] / 2, z_lo[e], z_hi[e])
            ok = prism_clearance(d - r_IT_cf[v] - reach_cf[e], gap) > p.r_a
        else:
            i, j = check.airway[bad], check.airway2[bad]
            ok = check.actual[bad] > p.r_a + (D_cf[i] + D_cf[j]) / 2.0
        out.update(check_label(check, int(q), net) for q in bad[ok])
    return out


def _neighbours(net) -> list:
    """Per node, the set of nodes one airway away."""
    out: list[set[int]] = [set() for _ in range(net.n_nodes)]
    for u, v in net.edges:
        out[u].add(int(v))
        out[v].add(int(u))
    return out


def _along_short_block(violation, nodes, airways, net, pairs, neighbours, short: set) -> bool:
    """True for a C2, C3, P2 or X failure that only a short block causes: the two places are next to
    each other along the network (a junction and the far streets of its neighbour, two junctions with
    a common neighbour, two streets that end at the two ends of one block) and a block between them
    fails C1 (X, which has no C1: is between them)."""
    rule = violation.rule
    if rule not in (RuleCode.C2, RuleCode.C3, RuleCode.P2, RuleCode.X):
        return False
    if rule in (RuleCode.P2, RuleCode.X) and len(airways) == 2 and not nodes:
        (a, b), (c, d) = net.edges[airways[0]], net.edges[airways[1]]
        if {int(a), int(b)} & {int(c), int(d)}:
            return False  # two airways that meet: a fork, not a block
        return any(pairs.get(tuple(sorted((int(x), int(y))))) in short or (rule == RuleCode.X and int(y) in neighbours[int(x)])
                   for x in (a, b) for y in (c, d))
    if rule == RuleCode.C2 or (rule == RuleCode.X and len(nodes) == 2 and not airways):
        if len(nodes) != 2:
            return False
        a, b = nodes
        blocks = [(pairs.get(tuple(sorted((a, c)))), pairs.get(tuple(sorted((c, b))))) for c in neighbours[a] & neighbours[b]]
        return any(e in short or f in short or rule == RuleCode.X for e, f in blocks)
    if len(nodes) != 1 or len(airways) != 1:
        return False
    v, (p, q) = nodes[0], net.edges[airways[0]]
    ends = [w for w in (int(p), int(q)) if w in neighbours[v]]
    return any(pairs.get(tuple(sorted((v, w)))) in short or rule == RuleCode.X for w in ends)


def _x_cause(violation, net, pairs) -> str:
    """The cause of an exact-clearance failure, from what its two volumes are."""
    inter = [x.node for x in violation.volumes if x.airway < 0]
    ways = [x.airway for x in violation.volumes if x.airway >= 0]
    if len(inter) == 2:
        return "short_block" if tuple(sorted(inter)) in pairs else "too_close"
    if len(ways) == 2 and set(net.edges[ways[0]].tolist()) & set(net.edges[ways[1]].tolist()):
        return "acute_fork"
    return "too_close"


# --------------------------------------------------------------------------- the analysis
def city_allows(result) -> CityAllows:
    """What a `skydesign.sizing.SizingResult` says about its network (see the module docstring): the
    analysis of its least design and certificate, with the widths of its capacity when one was computed.

    ``SizingResult.allows`` keeps it, computed once; every output reads it from there.
    """
    cert = result.certificate
    return _analyse(result.design, cert.checks, cert.violations, cert.certified, result.capacity, result.max_r_AW)


def certificate_allows(cert, paper: bool = False) -> CityAllows:
    """The causes of a `Certificate`'s violations (``paper=True``: of the paper's conditions reported
    beside an exact verdict). No widths: certify computes no capacity."""
    if paper:
        return _analyse(cert.design, cert.paper_checks, cert.paper_violations, bool(cert.paper_certified))
    return _analyse(cert.design, cert.checks, cert.violations, cert.certified)


def _cause_groups(acc: dict, net) -> list[CauseGroup]:
    """A `CauseGroup` per cause with violations, in `CAUSES` order, from what `_analyse` gathered."""
    where = _network_places(net)
    return [CauseGroup(
        cause=c,
        rules=dict(sorted(g["rules"].items())),
        n_violations=g["n"],
        airways=np.array(sorted(g["airways"]), dtype=np.int64),
        nodes=np.array(sorted(g["nodes"]), dtype=np.int64),
        acute_nodes=np.array(sorted(g["acute"]), dtype=np.int64),
        worst_label=g["worst"].label,
        worst_message=g["worst"].message,
        worst_place=where.of(g["worst"]),
    ) for c, g in ((c, acc[c]) for c in CAUSES) if g["n"]]


def _analyse(design, checks, violations, feasible: bool, capacity=None, max_r_AW=None) -> CityAllows:
    net = design.network
    # per-violation lookups, built only when there is something to explain
    pairs = {(int(min(u, v)), int(max(u, v))): e for e, (u, v) in enumerate(net.edges)} if violations else {}
    rescued = set()
    shrank = np.zeros(net.n_nodes, dtype=bool)
    angles = min_angles_deg(net)
    acute_node = angles < ACUTE_DEG if violations else np.zeros(net.n_nodes, dtype=bool)
    if violations and any(c.rule in SPACING_RULES for c in checks):
        r_IS_cf, r_IT_cf = opened_radii(design)
        rescued = _rescued(design, checks, r_IS_cf, r_IT_cf)
        shrank = r_IT_cf < design.r_IT * (1.0 - 1e-12)
    short = {v.airways[0] for v in violations if v.rule == RuleCode.C1 and v.label not in rescued and v.airways}
    neighbours = _neighbours(net) if violations else []
    causes = []
    acc: dict = {c: {"rules": {}, "n": 0, "airways": set(), "nodes": set(), "acute": set(), "worst": None} for c in CAUSES}
    airway_cause = np.full(net.n_airways, "", dtype=object)
    node_cause = np.full(net.n_nodes, "", dtype=object)
    rank = {c: i for i, c in enumerate(CAUSES)}
    for v in violations:
        nodes, airways = painted_elements(v)
        if v.label in rescued:
            cause = "acute_fork"
        elif _along_short_block(v, nodes, airways, net, pairs, neighbours, short):
            cause = "short_block"
        elif v.rule == RuleCode.X:
            cause = _x_cause(v, net, pairs)
        else:
            cause = RULE_CAUSES.get(v.rule, "undersized")
        causes.append(cause)
        g = acc[cause]
        g["rules"][v.rule] = g["rules"].get(v.rule, 0) + 1
        g["n"] += 1
        g["airways"].update(airways)
        if g["worst"] is None:
            g["worst"] = v
        if cause == "acute_fork":
            ends = set(nodes) | {int(x) for e in airways for x in net.edges[e]}
            # the junctions to open: acute ones among the violation's nodes and airway ends (else,
            # when the acute fork is farther off, the ends whose radius opening it shrinks)
            acute = {x for x in ends if acute_node[x]} or {x for x in ends if shrank[x]} if v.label in rescued else set(nodes)
            g["acute"].update(acute)
            g["nodes"].update(acute)
            marked = acute
        else:
            g["nodes"].update(nodes)
            marked = set(nodes)
        for e in airways:
            if not airway_cause[e] or rank[cause] < rank[airway_cause[e]]:
                airway_cause[e] = cause
        for x in marked:
            if not node_cause[x] or rank[cause] < rank[node_cause[x]]:
                node_cause[x] = cause
    groups = _cause_groups(acc, net) if violations else []
    widths = None
    if capacity is not None:
        widths = widths_of(capacity, design.params.r_AW, design.params.margin, max_r_AW)
    names = tuple(tuple(x for x in name.split("; ") if x) for name in airway_attribute(net, "name"))
    chain = airway_attribute(net, "chain")
    streets = tuple(c or f"airway:{e}" for e, c in enumerate(chain))
    return CityAllows(
        design=design, feasible=feasible, violations=tuple(violations), causes=tuple(causes), groups=tuple(groups),
        airway_cause=airway_cause, node_cause=node_cause, widths=widths, street_names=names, streets=streets,
        min_angle_deg=angles,
    )


def group_street_names(allows: CityAllows, g: CauseGroup) -> list:
    """The street names (``name`` of a prepared network) of a group's airways, most airways first."""
    count: dict = {}
    for e in g.airways:
        for name in allows.street_names[e]:
            count[name] = count.get(name, 0) + 1
    return sorted(count, key=lambda name: (-count[name], name))


# --------------------------------------------------------------------------- what prepare could change
#: A prepare setting is suggested for the failing elements it would change at up to this many
#: times its current value (a larger one would remake the whole network, not these places).
ADVICE_FACTOR = 2.0
#: Graph attributes of a prepared network read here (written by `skydesign.prepare`).
PREPARE_SETTINGS = {"--min-airway": "min_airway_m", "--min-stub": "min_stub_m", "--consolidate-tolerance": "consolidate_tolerance_m"}
PREPARE_ACTIONS = {
    "--min-airway": "merges the two ends of {n} of these {k} blocks into one intersection",
    "--min-stub": "clips {n} of these {k} dead ends",
    "--consolidate-tolerance": "makes {n} of these {k} junctions or bends a node of the street beside them",
}


@dataclass(frozen=True)
class PrepareAdvice:
    """A `skydesign prepare` setting that changes some of a cause's failing places.

    ``flag`` and ``value_m`` (the setting to re-run prepare with), ``now_m`` (the value the network
    was prepared with), ``n`` elements it changes of the ``k`` failing ones of that kind.
    """

    cause: str
    flag: str
    value_m: float
    now_m: float
    n: int
    k: int

    def sentence(self) -> str:
        what = PREPARE_ACTIONS[self.flag].format(n=self.n, k=self.k)
        return f"skydesign prepare {self.flag} {self.value_m:g} (now {self.now_m:.3g} m) {what}"

    def to_dict(self) -> dict:
        return {"flag": self.flag, "value_m": self.value_m, "now_m": json_number(self.now_m), "changes": self.n, "of": self.k,
                "text": self.sentence()}


def prepared_settings(network) -> dict | None:
    """The prepare settings a network records (`PREPARE_SETTINGS` values by flag), None if it was not prepared."""
    attrs = network.graph_attrs or {}
    if "prepared_by" not in attrs:
        return None
    out = {}
    for flag, key in PREPARE_SETTINGS.items():
        try:
            out[flag] = float(attrs[key])
        except (KeyError, TypeError, ValueError):
            continue
    return out


def _needs(allows: CityAllows, g: CauseGroup) -> dict:
    """Per prepare flag, the setting each failing element of group ``g`` needs to be changed by prepare."""
    net = allows.design.network
    xy = net.xyz[:, :2]
    deg = net.degree
    needs: dict = {flag: {} for flag in PREPARE_SETTINGS}
    for v, cause in zip(allows.violations, allows.causes):
        if cause != g.cause:
            continue
        nodes, airways = painted_elements(v)
        if v.rule == RuleCode.C1 and airways:
            e = airways[0]
            a, b = net.edges[e]
            flag = "--min-airway" if deg[a] > 1 and deg[b] > 1 else "--min-stub"
            needs[flag][("airway", e)] = float(net.length_m[e])
        elif v.rule in (RuleCode.C3, RuleCode.P2, RuleCode.C2):
            for key, d in _snaps(v.rule, nodes, airways, net, xy):
                needs["--consolidate-tolerance"][key] = d
    if len(g.acute_nodes):
        sharpest = _sharpest_pairs(net)
        for x in g.acute_nodes:
            for key, d in _fork_snaps(int(x), net, xy, sharpest):
                needs["--consolidate-tolerance"][key] = d
    return needs


def _snaps(rule, nodes, airways, net, xy) -> list:
    """(element, distance) of the nodes prepare would snap onto an airway, or merge with a bend, at a
    consolidation tolerance just above the distance (`skydesign.prepare.snap_points_to_airways`)."""
    if rule == RuleCode.C2 and len(nodes) == 2:
        bend = net.graph is not None and any(net.graph.nodes.get(net.node_ids[x], {}).get("role") == "bend" for x in nodes)
        return [(("nodes", tuple(sorted(nodes))), float(np.linalg.norm(xy[nodes[0]] - xy[nodes[1]])))] if bend else []
    cands = []
    if rule == RuleCode.C3 and len(nodes) == 1 and len(airways) == 1:
        cands = [(nodes[0], airways[0])]
    elif rule == RuleCode.P2 and len(airways) == 2:
        i, j = airways
        cands = [(int(x), j) for x in net.edges[i]] + [(int(x), i) for x in net.edges[j]]
    out = []
    for node, e in cands:
        d, t = _to_segment(xy[node], xy[net.edges[e, 0]], xy[net.edges[e, 1]])
        L = float(net.length_m[e])
        tol = math.floor(d) + 1.0
        if t * L > tol and (1 - t) * L > tol:
            out.append((("node", node), d))
    return out[:1] if rule == RuleCode.P2 else out


def _sharpest_pairs(net) -> tuple:
    """(j, k) per node: the airways of its sharpest pair (-1: fewer than two), from
    `skydesign.rules.paper.angle_pairs` (at a dense hub the sharpest pair is one of angular neighbours)."""
    pairs = angle_pairs(net)
    order = np.lexsort((pairs.theta, pairs.node))  # stable: the first sharpest pair of each node
    node = pairs.node[order]
    first = order[np.r_[True, node[1:] != node[:-1]]] if len(node) else order
    j = np.full(net.n_nodes, -1, dtype=np.int64)
    k = np.full(net.n_nodes, -1, dtype=np.int64)
    j[pairs.node[first]], k[pairs.node[first]] = pairs.j[first], pairs.k[first]
    return j, k


def _fork_snaps(v: int, net, xy, sharpest: tuple) -> list:
    """At an acute junction, the far end of the shorter airway of its sharpest pair, if prepare would
    snap it onto the longer one (that fork then becomes one airway and a junction farther on)."""
    j, k = int(sharpest[0][v]), int(sharpest[1][v])
    if j < 0:
        return []
    short, long_ = (j, k) if net.length_m[j] <= net.length_m[k] else (k, j)
    far = int(net.edges[short, 1] if net.edges[short, 0] == v else net.edges[short, 0])
    return _snaps(RuleCode.C3, [far], [long_], net, xy)


def _to_segment(p, a, b) -> tuple[float, float]:
    """Distance from ``p`` to the segment ``[a, b]`` and the position ``t`` of its projection."""
    d = b - a
    t = float(np.clip(np.dot(p - a, d) / max(float(np.dot(d, d)), 1e-300), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d))), t


def prepare_advice(allows: CityAllows) -> tuple:
    """`PrepareAdvice` per cause and flag, for a network that records its prepare settings.

    For each cause, the failing elements a larger setting would change: blocks shorter than
    ``--min-airway`` between two non-terminal nodes are contracted (C1); dead ends shorter than
    ``--min-stub`` are clipped (C1); a node closer than ``--consolidate-tolerance`` to the middle of a
    foreign airway is made a node of it (C3, P2, the far end of the shorter airway of an acute
    fork), a bend that close to another node merges with it (C2). The value suggested is the least
    whole metre above what the elements need, counting only those needing at most `ADVICE_FACTOR`
    times the current setting. Empty for a network that was not prepared.
    """
    settings = prepared_settings(allows.design.network)
    if not settings:
        return ()
    out = []
    for g in allows.groups:
        for flag, needed in _needs(allows, g).items():
            if flag not in settings or not needed:
                continue
            now = settings[flag]
            # (an element needing less than the current value is one prepare could not change at it)
            within = [d for d in needed.values() if now <= d <= ADVICE_FACTOR * max(now, 1.0)]
            if not within:
                continue
            value = math.floor(max(within)) + 1.0
            out.append(PrepareAdvice(cause=g.cause, flag=flag, value_m=value, now_m=now, n=len(within), k=len(needed)))
    return tuple(out)


# --------------------------------------------------------------------------- text
def _m(x: float) -> str:
    return f"{x:.3g} m"


def widths_sentence(allows: CityAllows) -> str:
    """One sentence on the widths the network hosts."""
    w = allows.widths
    given = allows.design.params.r_AW
    if w is None:
        return (f"the whole network hosts the given r_AW = {given:g} m (skydesign size --maximize-width finds the widest)"
                if allows.feasible else "no capacity was computed")
    m = len(w.per_airway)

    def at_least(x):
        return ("at least " if x >= w.cap else "") + _m(x)

    whole = (f"the widest carriageway the whole network hosts is r_AW = {at_least(w.max_r_AW)}" if w.max_r_AW > 0
             else "no carriageway width fits the whole network")
    shares = ", ".join(f"{round(100 * s)} % of the airways host r_AW = {at_least(v)}" for s, v in w.hosted.items())
    return (f"{whole}; {shares}; {w.n_hosting_given} of {m} airways ({100 * w.share_hosting_given:.0f} %) "
            f"host the sized width r_AW = {given:g} m")


def group_sentence(allows: CityAllows, g: CauseGroup, max_names: int = 3) -> str:
    """One line per cause: counts, rules, named streets and the sharpest fork."""
    net = allows.design.network
    rules = ", ".join(f"{r} {n}" for r, n in g.rules.items())
    parts = [f"{g.title}: {g.n_violations} violation(s) ({rules})"]
    n_streets = len({allows.streets[e] for e in g.airways})
    where = f"{len(g.airways)} airway(s)"
    if n_streets != len(g.airways):
        where += f" on {n_streets} street(s)"
    if len(g.nodes):
        where += f", {len(g.nodes)} junction(s)"
    parts.append(where)
    names = group_street_names(allows, g)
    if names:
        parts.append(", ".join(names[:max_names]) + (f" and {len(names) - max_names} more" if len(names) > max_names else ""))
    if len(g.acute_nodes):
        angles = allows.min_angle_deg[g.acute_nodes]
        if np.isfinite(angles).any():
            k = int(np.nanargmin(angles))
            parts.append(f"sharpest fork {angles[k]:.0f}° at node {net.node_ids[int(g.acute_nodes[k])]}")
    return "; ".join(parts)


def summary_lines(allows: CityAllows, indent: str = "  ") -> list[str]:
    """The "what the city allows" block of the text summary (with `prepare_advice` where it applies)."""
    lines = [f"{indent}what the city allows: {widths_sentence(allows)}"]
    advice = prepare_advice(allows)
    for g in allows.groups:
        lines.append(f"{indent}  {group_sentence(allows, g)}")
        lines.append(f"{indent}    worst: {g.worst_label}" + (f" ({g.worst_place})" if g.worst_place else ""))
        lines += [f"{indent}    prepare: {a.sentence()}" for a in advice if a.cause == g.cause]
    return lines


def _network_places(network):
    """`skydesign.prepare.places.places` (imported here: it reads airway attributes through this module)."""
    from skydesign.prepare.places import places

    return places(network)
