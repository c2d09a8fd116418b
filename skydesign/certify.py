"""Certification: a verdict on a design, recomputed from its geometry alone, with every violation.

Methods (docs/interface.md):

- ``paper``: Propositions 1–4 and the added conditions C1–C4, T, V (sufficient conditions);
- ``exact``: the exact clearance between the actual volumes (rule X) plus the conditions that are not
  distances between volumes and are exact in themselves: P1 (the strip is the gap between the two
  carriageways), P4 (the chords through a connection), C4, T and V (the cylinder holds the mouths);
- ``both`` (default): the exact method decides; the paper's conditions are reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from skydesign import propositions as P
from skydesign.design import Design
from skydesign.errors import InputError
from skydesign.geometry import exact_clearances
from skydesign.network import KIND_NAMES
from skydesign.propositions import Check

METHODS = ("paper", "exact", "both")

#: Centre lines of two airways closer than this (metres) cross: the P2 message says so.
CROSSING_TOL_M = 1e-9
#: Airways at a node with an angle below this (degrees) leave in the same direction: the P3 message
#: says no radius separates them (their requirement is finite only through `propositions.MIN_SIN_HALF`).
SAME_DIRECTION_DEG = 1e-6
#: At most this many violations of one rule are listed per node, airway or volume (the worst ones) ...
MAX_PER_ELEMENT = 3
#: ... and at most this many of one rule in all; every failure is counted (``n_failed``).
MAX_PER_RULE = 1000


class VolumeRef(NamedTuple):
    """One volume of rule X: an intersection (``node``; ``airway`` = -1), a vertical connector
    (``airway``; ``side`` = -1) or a carriageway (``airway``; ``side`` 0 runs u>v, 1 runs v>u)."""

    node: int
    airway: int
    side: int


@dataclass(frozen=True)
class Violation:
    """One failed check instance: rule, stable label, place, required vs actual (metres), and a fix.

    The place is indices: ``nodes`` and ``airways`` the instance names (rule X: none), ``volumes``
    the two volumes of rule X. `where` writes them as ids.
    """

    rule: str
    label: str
    required: float | None
    actual: float | None
    quantity: str
    message: str
    fix: str
    nodes: tuple[int, ...] = ()
    airways: tuple[int, ...] = ()
    volumes: tuple[VolumeRef, ...] = ()

    @property
    def shortfall(self) -> float:
        if self.required is None or self.actual is None:
            return math.inf
        return self.required - self.actual

    def elements(self) -> tuple[list[int], list[int]]:
        """Every node and airway index the violation names, its volumes' owners included."""
        nodes = list(self.nodes) + [x.node for x in self.volumes if x.airway < 0]
        airways = list(self.airways) + [x.airway for x in self.volumes if x.airway >= 0]
        return nodes, airways

    def where(self, net) -> dict:
        """The place in ids: ``node``/``nodes``, ``airway``/``airways`` (id pairs), or ``volumes``."""
        if self.volumes:
            return {"volumes": [volume_where(net, x) for x in self.volumes]}
        out: dict = {}
        if len(self.nodes) == 1:
            out["node"] = net.node_ids[self.nodes[0]]
        elif self.nodes:
            out["nodes"] = [net.node_ids[v] for v in self.nodes]
        if len(self.airways) == 1:
            out["airway"] = net.airway_ids(self.airways[0])
        elif self.airways:
            out["airways"] = [net.airway_ids(e) for e in self.airways]
        return out

    def to_dict(self, net) -> dict:
        """The JSON form, ids from network ``net``."""
        return {
            "rule": self.rule,
            "label": self.label,
            "where": self.where(net),
            "required": self.required,
            "actual": self.actual,
            "quantity": self.quantity,
            "message": self.message,
            "fix": self.fix,
        }


#: Rules whose failure is about the node's radius alone (a map paints the node) ...
NODE_RULES = ("P3", "C4", "T", "V")
#: ... and about the airway's strip alone (a map paints the airway).
AIRWAY_RULES = ("P1", "P4")


def painted_elements(violation: Violation) -> tuple[list[int], list[int]]:
    """The node and airway indices a map paints for a violation: `Violation.elements`, without the
    airways of a node rule (`NODE_RULES`) and the nodes of an airway rule (`AIRWAY_RULES`)."""
    nodes, airways = violation.elements()
    if violation.rule in NODE_RULES and nodes:
        airways = []
    elif violation.rule in AIRWAY_RULES and airways:
        nodes = []
    return nodes, airways


@dataclass(frozen=True, eq=False)
class Certificate:
    """The verdict on a design.

    ``violations`` are the failures of the checks that decide (worst first), at most
    `MAX_PER_ELEMENT` per element and `MAX_PER_RULE` per rule; ``violations_total`` counts every
    failed instance (the verdict). With method ``both`` the paper's failures are in
    ``paper_violations`` (``paper_violations_total`` in all) and do not decide.
    """

    design: Design
    method: str
    checks: tuple
    violations: tuple
    paper_checks: tuple = ()
    paper_violations: tuple = ()
    min_clearance_m: float | None = None
    clearance_cutoff_m: float | None = None
    violations_total: int | None = None
    paper_violations_total: int | None = None

    def __post_init__(self):
        if self.violations_total is None:
            object.__setattr__(self, "violations_total", failed_count(self.checks))
        if self.paper_violations_total is None:
            object.__setattr__(self, "paper_violations_total", failed_count(self.paper_checks))

    @property
    def n_failed(self) -> int:
        """Every failed instance of the checks that decide (``violations_total``)."""
        return self.violations_total

    @property
    def paper_n_failed(self) -> int:
        """Every failed instance of the paper's checks (``paper_violations_total``)."""
        return self.paper_violations_total

    @property
    def certified(self) -> bool:
        return self.n_failed == 0 and not self.violations

    @property
    def violations_truncated(self) -> int:
        """Failed instances not listed in ``violations``."""
        return max(0, self.n_failed - len(self.violations))

    @property
    def status(self) -> str:
        return "certified" if self.certified else "not_certified"

    @property
    def n_checks(self) -> int:
        return sum(len(c) for c in self.checks)

    @property
    def paper_certified(self) -> bool | None:
        if not self.paper_checks:
            return None
        return self.paper_n_failed == 0 and not self.paper_violations


def failed_count(checks) -> int:
    """Failed instances of all the checks."""
    return int(sum(int((~c.passed).sum()) for c in checks))


# --------------------------------------------------------------------------- labels and messages
def _fmt(x: float) -> str:
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) < 1e6 else f"{x:.4g}"


def _finite(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def airway_from(net, e: int, node: int) -> str:
    """Airway ``e`` named from ``node``: ``"16-7"`` for the airway from node 16 to node 7."""
    u, v = net.edges[e]
    far = v if u == node else u
    return f"{net.node_ids[node]}-{net.node_ids[far]}"


def _node_title(net, v: int) -> str:
    return f"{KIND_NAMES[net.kind[v]]} {net.node_ids[v]}"


def check_label(check: Check, i: int, net, volumes=None) -> str:
    """The stable label of instance ``i``: ``P3[hub 16: airways 16-7,16-9]``."""
    r = check.rule
    v, e, v2, e2 = int(check.node[i]), int(check.airway[i]), int(check.node2[i]), int(check.airway2[i])
    if r in ("P1", "C1"):
        return f"{r}[airway {net.airway_name(e)}]"
    if r == "P2":
        return f"P2[airways {net.airway_name(e)},{net.airway_name(e2)}]"
    if r == "P3":
        return f"P3[{_node_title(net, v)}: airways {airway_from(net, e, v)},{airway_from(net, e2, v)}]"
    if r == "P4":
        return f"P4[{_node_title(net, v)}: airway {airway_from(net, e, v)}]"
    if r == "C2":
        return f"C2[intersections {net.node_ids[v]},{net.node_ids[v2]}]"
    if r == "C3":
        return f"C3[intersection {net.node_ids[v]}: airway {net.airway_name(e)}]"
    if r == "C4":
        return f"C4[{_node_title(net, v)}]"
    if r == "T":
        return f"T[{_node_title(net, v)}: airway {airway_from(net, e, v)}]"
    if r == "V" and check.quantity == "h_IT":
        return f"V[{_node_title(net, v)}: connectors {airway_from(net, e, v)},{airway_from(net, e2, v)}]"
    if r == "V":
        return f"V[{_node_title(net, v)}: connector {airway_from(net, e, v)}]"
    if r == "X":
        return f"X[{volume_name(net, volume_ref(volumes, v))} | {volume_name(net, volume_ref(volumes, v2))}]"
    return f"{r}[{i}]"


def volume_ref(volumes, k: int) -> VolumeRef:
    """The `VolumeRef` of volume ``k`` of `skydesign.geometry.Volumes`."""
    return VolumeRef(int(volumes.owner_node[k]), int(volumes.owner_airway[k]), int(volumes.side[k]))


def volume_name(net, ref: VolumeRef) -> str:
    """``carriageway 1>2``, ``connector 1-7`` or ``intersection 5``."""
    if ref.airway < 0:
        return f"intersection {net.node_ids[ref.node]}"
    if ref.side < 0:
        return f"connector {net.airway_name(ref.airway)}"
    a, b = _carriageway_ends(net, ref)
    return f"carriageway {net.node_ids[a]}>{net.node_ids[b]}"


def volume_where(net, ref: VolumeRef) -> dict:
    """``{"intersection": id}``, ``{"connector": [u, v]}`` or ``{"carriageway": [from, to]}``."""
    if ref.airway < 0:
        return {"intersection": net.node_ids[ref.node]}
    if ref.side < 0:
        return {"connector": net.airway_ids(ref.airway)}
    a, b = _carriageway_ends(net, ref)
    return {"carriageway": [net.node_ids[a], net.node_ids[b]]}


def _carriageway_ends(net, ref: VolumeRef):
    """(from, to) node indices of a carriageway, in its direction."""
    u, v = net.edges[ref.airway]
    return (u, v) if ref.side == 0 else (v, u)


def _message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    """(what failed, how to fix it) for instance ``i``."""
    net = design.network
    p = design.params
    r = check.rule
    req, act = float(check.required[i]), float(check.actual[i])
    v, e, v2, e2 = int(check.node[i]), int(check.airway[i]), int(check.node2[i]), int(check.airway2[i])
    op = "more than" if check.strict[i] else "at least"
    if r == "P1":
        return (f"the isolation strip of airway {net.airway_name(e)} is {_fmt(act)} m wide; it must be wider than r_a = {_fmt(req)} m",
                f"set r_IS of airway {net.airway_name(e)} above {_fmt(req)} m")
    if r == "P2":
        a, b = net.airway_name(e), net.airway_name(e2)
        if act < CROSSING_TOL_M:
            return (f"airways {a} and {b} cross without a node",
                    "add a node at the crossing (it becomes a hub), or move one airway to another altitude")
        return (f"the centre lines of airways {a} and {b} are {_fmt(act)} m apart; Proposition 2 needs {op} {_fmt(req)} m (r_a + (D_i + D_j)/2)",
                f"move the airways {_fmt(req - act)} m further apart, or narrow them (smaller r_AW)")
    if r == "V" and check.quantity == "h_IT":
        return (f"vertical connectors {airway_from(net, e, v)} (up) and {airway_from(net, e2, v)} (down) at {_node_title(net, v)} are "
                f"h_IT = {_fmt(act)} m apart (the height of its intersection); UAVs in them must be more than r_a = {_fmt(req)} m apart",
                f"raise h_IT at node {net.node_ids[v]} above {_fmt(req)} m")
    if r in ("P3", "C4", "T", "V"):
        where = _node_title(net, v)
        if r == "P3":
            theta = math.degrees(pair_angle(net, v, e, e2))
            shorter = float(min(net.length_m[e], net.length_m[e2]))
            a, b = airway_from(net, e, v), airway_from(net, e2, v)
            if not math.isfinite(req) or theta < SAME_DIRECTION_DEG:
                return ((f"airways {a} and {b} leave {where} in the same direction (θ = {theta:.2g}°): they overlap; "
                         "no intersection radius separates them"),
                        "merge the two airways into one, or move one of their far nodes to open the angle")
            if P.p3_degenerate(req, shorter):
                return ((f"airways {a} and {b} leave {where} at {theta:.2g}°: they overlap (Proposition 3 needs r_IT {op} "
                         f"{_fmt(req)} m, past the end of the shorter airway, {_fmt(shorter)} m long: no intersection separates them)"),
                        "merge them or move one (open the angle between them)")
            what = f"airways {a} and {b} (θ = {theta:.1f}°) need r_IT {op} {_fmt(req)} m"
        elif r == "C4":
            what = f"UAVs turning at {where} need r_IT {op} r_t = {_fmt(req)} m"
        elif r == "T":
            what = f"the mouth of airway {airway_from(net, e, v)} (half-width {_fmt(req)} m) needs r_IT {op} {_fmt(req)} m"
        else:
            what = (f"vertical connector {airway_from(net, e, v)} needs r_IT {op} {_fmt(req)} m"
                    + (" (r_a + D/2, clear of the level airways)" if check.strict[i] else " (D/2, to hold the connector)"))
        return (f"{what} at {where}; it is {_fmt(act)} m", f"enlarge r_IT at node {net.node_ids[v]} to {op} {_fmt(req)} m")
    if r == "P4":
        theta = math.degrees(2 * math.asin(min(1.0, p.r_a / req))) if math.isfinite(req) else 0.0
        return (f"{_node_title(net, v)} turns by θ = {theta:.1f}° between airways {airway_from(net, e, v)} and {airway_from(net, e2, v)}: "
                f"r_IS of airway {airway_from(net, e, v)} must exceed r_a / sin(θ/2) = {_fmt(req)} m; it is {_fmt(act)} m",
                f"widen r_IS of airway {net.airway_name(e)} above {_fmt(req)} m, or straighten the connection")
    if r == "C1":
        u, w = net.edges[e]
        if net.vertical[e]:
            return (f"vertical connector {net.airway_name(e)} is {_fmt(act)} m long; its intersections (h_IT {_fmt(design.h_IT[u])} m and {_fmt(design.h_IT[w])} m) with r_a between them need more than {_fmt(req)} m",
                    f"raise the upper node by {_fmt(req - act)} m or more, or lower the airway height h_AW")
        return (f"airway {net.airway_name(e)} is {_fmt(act)} m long; its intersections (r_IT {_fmt(design.r_IT[u])} m and {_fmt(design.r_IT[w])} m) with r_a between them need more than {_fmt(req)} m",
                f"lengthen the airway by {_fmt(req - act)} m, shrink the intersections (--method exact may allow smaller radii), or narrow the airways")
    if r == "C2":
        return (f"intersections {net.node_ids[v]} and {net.node_ids[v2]} are {_fmt(act)} m apart (cylinder to cylinder); more than r_a = {_fmt(req)} m needed",
                "move the two nodes apart, merge them into one intersection, or shrink their radii")
    if r == "C3":
        return (f"intersection {net.node_ids[v]} is {_fmt(act)} m from airway {net.airway_name(e)}, which does not meet it; more than r_a = {_fmt(req)} m needed",
                f"move node {net.node_ids[v]} away from the airway, or split the airway at a node there")
    if r == "X":
        a, b = volume_name(net, volume_ref(volumes, v)), volume_name(net, volume_ref(volumes, v2))
        fork = _degenerate_fork(design, int(volumes.owner_airway[v]), int(volumes.owner_airway[v2]))
        if fork is not None:
            node, theta = fork
            return (f"airways {airway_from(net, int(volumes.owner_airway[v]), node)} and "
                    f"{airway_from(net, int(volumes.owner_airway[v2]), node)} leave {_node_title(net, node)} at "
                    f"{math.degrees(theta):.2g}°: they overlap ({a} and {b} are {_fmt(act)} m apart, and no "
                    f"intersection short of the shorter airway's end separates them)",
                    "merge them or move one (open the angle between them)")
        return (f"{a} and {b} are {_fmt(act)} m apart; UAVs in them must be more than r_a = {_fmt(req)} m apart",
                "enlarge the intersection between them, widen the isolation strip, or move the airways apart")
    return (f"{r} failed: {_fmt(act)} vs {_fmt(req)}", "")


def pair_angle(net, node: int, e: int, e2: int) -> float:
    """The angle θ (rad) at ``node`` between airways ``e`` and ``e2``: 2 asin(‖u_e − u_e2‖ / 2)."""
    def unit(a):
        u, w = net.edges[a]
        vec = net.xyz[w if u == node else u] - net.xyz[node]
        return vec / max(float(np.linalg.norm(vec)), 1e-300)

    return 2.0 * math.asin(min(1.0, float(np.linalg.norm(unit(e) - unit(e2))) / 2.0))


def reported(check: Check, per_element: int = MAX_PER_ELEMENT, per_rule: int = MAX_PER_RULE) -> np.ndarray:
    """Indices of the failed instances to list, worst (largest shortfall) first: at most ``per_element``
    for each node, airway or volume they name (in each of their columns), ``per_rule`` in all."""
    bad = np.flatnonzero(~check.passed)
    short = np.nan_to_num(check.shortfall[bad], nan=np.inf)
    order = bad[np.argsort(-short, kind="stable")]
    keep = np.ones(len(order), dtype=bool)
    for col in (check.node, check.node2, check.airway, check.airway2):
        key = col[order]
        if (key < 0).all():
            continue
        by = np.argsort(key, kind="stable")  # stable: worst first within each element
        sk = key[by]
        first = np.searchsorted(sk, sk, side="left")
        rank = np.empty(len(order), dtype=np.int64)
        rank[by] = np.arange(len(order)) - first
        keep &= (key < 0) | (rank < per_element)
    return order[keep][:per_rule]


def _degenerate_fork(design: Design, e: int, e2: int):
    """(node, θ) when level airways ``e`` and ``e2`` meet at a node as a degenerate pair
    (`propositions.p3_degenerate`), else None."""
    net = design.network
    if e < 0 or e2 < 0 or e == e2 or net.vertical[e] or net.vertical[e2]:
        return None
    shared = set(net.edges[e].tolist()) & set(net.edges[e2].tolist())
    if len(shared) != 1:
        return None
    node = shared.pop()
    theta = pair_angle(net, node, e, e2)
    req = P.p3_required(design.params.r_a, design.w[e], design.w[e2], design.D[e], design.D[e2], np.sin(theta / 2.0))
    shorter = min(float(net.length_m[e]), float(net.length_m[e2]))
    return (node, theta) if P.p3_degenerate(float(req), shorter) else None


def _per_fork(listed: np.ndarray, check: Check, design: Design, volumes) -> np.ndarray:
    """The listed X failures, at most `MAX_PER_ELEMENT` of them between carriageways of a degenerate
    pair at one node (`_degenerate_fork`: one named problem, "they overlap", however many airways
    leave the node together)."""
    seen: dict = {}
    keep = []
    for i in listed:
        fork = _degenerate_fork(design, int(volumes.owner_airway[check.node[i]]), int(volumes.owner_airway[check.node2[i]]))
        if fork is not None:
            seen[fork[0]] = seen.get(fork[0], 0) + 1
            if seen[fork[0]] > MAX_PER_ELEMENT:
                continue
        keep.append(i)
    return np.asarray(keep, dtype=np.int64)


def _place(check: Check, i: int, volumes=None) -> dict:
    """The `Violation` fields ``nodes``, ``airways`` (the instance's indices that are set) or, for
    rule X, ``volumes``."""
    if check.rule == "X":
        return {"volumes": (volume_ref(volumes, int(check.node[i])), volume_ref(volumes, int(check.node2[i])))}
    nodes = tuple(int(x) for x in (check.node[i], check.node2[i]) if x >= 0)
    airways = tuple(int(x) for x in (check.airway[i], check.airway2[i]) if x >= 0)
    return {"nodes": nodes, "airways": airways}


def violations_of(checks, design: Design, volumes=None) -> list[Violation]:
    """The failed instances of the checks to list (`reported`), worst (largest shortfall) first."""
    out = []
    net = design.network
    for check in checks:
        listed = reported(check)
        if check.rule == "X":
            listed = _per_fork(listed, check, design, volumes)
        for i in listed:
            what, fix = _message(check, i, design, volumes)
            out.append(Violation(
                rule=check.rule,
                label=check_label(check, i, net, volumes),
                required=_finite(check.required[i]),
                actual=_finite(check.actual[i]),
                quantity=check.quantity,
                message=what,
                fix=fix,
                **_place(check, i, volumes),
            ))
    out.sort(key=lambda v: (-v.shortfall, v.rule, v.label))
    return out


# --------------------------------------------------------------------------- the checks of each method
def paper_checks(design: Design) -> tuple:
    """Every paper condition P1–P4 and added condition C1–C4, T, V."""
    return tuple(f(design) for f in P.PAPER_CHECKS)


def x_check(design: Design):
    """Rule X: every foreign volume pair closer than 2 r_a, with its exact clearance.

    ``clearance > r_a + frame.slack_m(max r_IT)``: in a map frame, the disks cut out of the airways
    may cover a strip that wide beyond the ground's (`skydesign.crs.LocalFrame.slack_m`; 0 in metres).
    """
    cl = exact_clearances(design)
    k = len(cl.a)
    required = design.params.r_a + design.network.frame.slack_m(design.r_IT.max(initial=0.0))
    check = Check("X", "clearance", np.full(k, required), cl.clearance, True, cl.a, np.full(k, -1), node2=cl.b)
    return check, cl


def exact_checks(design: Design):
    """Rule X plus P1, P4, C4, T (every mouth) and V (connector fits); returns (checks, clearances)."""
    x, cl = x_check(design)
    t_all = P.Check("T", "r_IT", *_t_all(design))
    v_fit = _v_fit(design)
    return (P.p1_isolation_strip(design), P.p4_connection(design), P.c4_turning(design), t_all, v_fit, x), cl


def _t_all(design: Design):
    node, airway = P.level_ends(design.network)
    return design.w[airway], design.r_IT[node], False, node, airway


def _v_fit(design: Design) -> Check:
    node, airway, _ = P.vertical_ends(design.network)
    return Check("V", "r_IT", design.D[airway] / 2.0, design.r_IT[node], False, node, airway)


def certify(design: Design, method: str = "both") -> Certificate:
    """Judge a design (see the module docstring for the methods)."""
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    paper = paper_checks(design) if method in ("paper", "both") else ()
    paper_v = tuple(violations_of(paper, design)) if paper else ()
    if method == "paper":
        return Certificate(design, method, paper, paper_v)
    exact, cl = exact_checks(design)
    exact_v = tuple(violations_of(exact, design, cl.volumes))
    min_cl = float(cl.clearance.min()) if len(cl.clearance) else None
    return Certificate(
        design, method, exact, exact_v,
        paper_checks=paper if method == "both" else (),
        paper_violations=paper_v if method == "both" else (),
        min_clearance_m=min_cl,
        clearance_cutoff_m=cl.within,
    )


# --------------------------------------------------------------------------- per-element tables
def node_requirements(checks, n: int):
    """Per node: the largest r_IT any check requires, and the rule that requires it."""
    required = np.zeros(n)
    binding = np.full(n, "", dtype=object)
    for check in checks:
        if check.quantity != "r_IT" or not len(check):
            continue
        order = np.argsort(check.required, kind="stable")
        node, req = check.node[order], check.required[order]
        top = np.full(n, -np.inf)
        np.maximum.at(top, node, req)
        better = top > required
        required = np.where(better, top, required)
        binding[better] = check.rule
    return required, binding


def airway_requirements(checks, m: int):
    """Per airway: the largest r_IS any check requires, and the rule that requires it."""
    required = np.zeros(m)
    binding = np.full(m, "", dtype=object)
    for check in checks:
        if check.quantity != "r_IS" or not len(check):
            continue
        top = np.full(m, -np.inf)
        np.maximum.at(top, check.airway, check.required)
        better = top > required
        required = np.where(better, top, required)
        binding[better] = check.rule
    return required, binding
