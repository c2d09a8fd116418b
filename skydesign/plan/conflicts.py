"""Conflicts between candidate chains, derived from the rules themselves.

A conflict is a set of chains that cannot all be in a design (``sum x_c <= |S| - 1``). They come from
the paper's checks (`skydesign.certify.paper_checks`) and the exact check, run on networks of chains:

- *static*: every chain alone, side by side, at its own least design (its shared intersections
  copied per chain, at their least radius): a failing pair of elements of two chains that do not meet
  there (P2, C2, C3) is a conflict of the two; a failure inside one chain bans it; and at each shared
  intersection two chains whose fork needs a cylinder (P3) too big for their first airways (C1);
- *learned*: the selected chains built as one network, least-sized and checked; each failure becomes
  the set of chains it involves: the chains of its airways and those of the airway pair that binds
  each intersection radius it involves (P3's largest requirement there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydesign.certify import exact_checks, paper_checks
from skydesign.network import Network, from_arrays
from skydesign.params import Params
from skydesign.plan.candidates import Candidates, least_w, straighten
from skydesign.rules.paper import p3_required
from skydesign.sizing import least_design

RULE_CAUSE = {
    "P2": "parallel streets too close (P2)",
    "C1": "block too short for two intersections (C1)",
    "C2": "intersections too close (C2)",
    "C3": "intersection too close to another street's airway (C3)",
    "P3": "fork too acute: its cylinder does not fit the block (P3, C1)",
    "X": "volumes closer than r_a (exact check X)",
}


@dataclass(frozen=True)
class Conflict:
    """Chains that cannot all be kept, and the rule that says so."""

    chains: tuple
    rule: str


@dataclass(frozen=True, eq=False)
class Built:
    """Selected chains as one network.

    Attributes
    ----------
    network : the network (metres, local frame), node ids ``i<k>`` (intersections) and ``b<k>`` (bends).
    node_cand : (n,) candidate intersection of each node (-1 for a bend).
    airway_chains : per airway, the chains it lies on (two or more where straightened through a node).
    runs : the chains of each run straightened through connections, in order.
    straightened_through : candidate intersections removed by straightening through them.
    """

    network: Network
    node_cand: np.ndarray
    airway_chains: tuple
    runs: tuple
    straightened_through: tuple


# --------------------------------------------------------------------------- building networks
def _network(xy: list, edges: list, ids: list) -> tuple[Network, np.ndarray]:
    """The network of these nodes and edges, and for each of its airways the index into ``edges``
    (networkx orders edges by adjacency, not by insertion)."""
    xyz = np.zeros((len(xy), 3))
    if xy:
        xyz[:, :2] = np.asarray(xy)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    net = from_arrays(xyz, edges, node_ids=ids)
    key = {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(edges.tolist())}
    order = np.array([key[(min(a, b), max(a, b))] for a, b in net.edges.tolist()], dtype=np.int64)
    return net, order


def side_by_side(cands: Candidates) -> tuple[Network, np.ndarray, np.ndarray, np.ndarray]:
    """Every chain with its own copies of its end intersections: (network, airway chain, node chain,
    node candidate intersection or -1)."""
    xy, edges, ids, a_chain, n_chain, n_cand = [], [], [], [], [], []
    for c, verts in enumerate(cands.vertices):
        base = len(xy)
        for i, p in enumerate(verts):
            xy.append(p)
            ids.append(f"c{c}v{i}")
            n_chain.append(c)
            n_cand.append(cands.ends[c, 0] if i == 0 else cands.ends[c, 1] if i == len(verts) - 1 else -1)
        for i in range(len(verts) - 1):
            edges.append((base + i, base + i + 1))
            a_chain.append(c)
    net, order = _network(xy, edges, ids)
    return net, np.asarray(a_chain, dtype=np.int64)[order], np.asarray(n_chain, dtype=np.int64), np.asarray(n_cand, dtype=np.int64)


def build(cands: Candidates, selected, params: Params, corridor_m: float, cache: dict | None = None) -> Built:
    """The selected chains as one network, straightened through the intersections where exactly two
    of them meet (and no vertiport is): such a node is a connection, and the two streets through it are
    re-straightened as one polyline (`straighten`), so it disappears where the corridor allows.
    ``cache`` (a dict kept between calls) holds the straightened runs already computed."""
    selected = sorted(set(int(c) for c in selected))
    deg = np.zeros(cands.n_nodes, dtype=np.int64)
    at: dict = {}
    for c in selected:
        for v in cands.ends[c]:
            deg[v] += 1
            at.setdefault(int(v), []).append(c)
    through = (deg == 2) & ~cands.forced
    for v in np.flatnonzero(through):  # a street that starts and ends at v is no run through v
        if len(set(at[int(v)])) < 2:
            through[v] = False
    runs = _runs(cands, selected, at, through)
    xy, edges, ids, node_cand, airway_chains = [], [], [], [], []
    index: dict = {}

    def cand_node(v: int) -> int:
        if v not in index:
            index[v] = len(xy)
            xy.append(cands.node_xy[v])
            ids.append(f"i{v}")
            node_cand.append(v)
        return index[v]

    removed = []
    for run, nodes in runs:
        polyline, piece_vertices = _run_polyline(cands, run, nodes)
        key = (tuple(run), tuple(nodes))
        if cache is not None and key in cache:
            keep = cache[key]
        else:
            keep = straighten(polyline, params, corridor_m) if len(run) > 1 else None
            if cache is not None:
                cache[key] = keep
        verts = polyline[keep] if keep is not None else piece_vertices
        if len(run) > 1 and keep is not None:
            removed.extend(nodes[1:-1])
        seq = [cand_node(nodes[0])]
        for p in verts[1:-1]:
            hit = [v for v in nodes[1:-1] if np.allclose(cands.node_xy[v], p, atol=1e-9)]
            if hit:
                seq.append(cand_node(hit[0]))
                continue
            seq.append(len(xy))
            xy.append(p)
            ids.append(f"b{len(xy) - 1}")
            node_cand.append(-1)
        seq.append(cand_node(nodes[-1]))
        for a, b in zip(seq[:-1], seq[1:]):
            edges.append((a, b))
            airway_chains.append(tuple(run) if len(run) > 1 else (run[0],))
    removed = [v for v in removed if v not in index]
    net, order = _network(xy, edges, ids)
    return Built(net, np.asarray(node_cand, dtype=np.int64), tuple(airway_chains[e] for e in order),
                 tuple(r for r, _ in runs), tuple(removed))


def _runs(cands, selected, at, through) -> list:
    """Maximal paths of chains through ``through`` nodes: [(chains, intersections along it)]."""
    done = set()
    runs = []
    starts = [c for c in selected if not (through[cands.ends[c, 0]] and through[cands.ends[c, 1]])]
    for c0 in starts + selected:  # the second pass picks up cycles of through nodes
        if c0 in done:
            continue
        a, b = (int(x) for x in cands.ends[c0])
        if through[a] and not through[b]:
            a, b = b, a
        chain, nodes = [c0], [a, b]
        done.add(c0)
        while through[nodes[-1]] and nodes[-1] != nodes[0]:
            nxt = [c for c in at[nodes[-1]] if c not in done]
            if not nxt:
                break
            c = nxt[0]
            done.add(c)
            e0, e1 = (int(x) for x in cands.ends[c])
            nodes.append(e1 if e0 == nodes[-1] else e0)
            chain.append(c)
        runs.append((chain, nodes))
    return runs


def _run_polyline(cands, run, nodes):
    """The raw street polyline of a run and the concatenation of its chains' straightened vertices."""
    raw, pieces = [], []
    for c, v in zip(run, nodes[:-1]):
        r, s = cands.raw[c], cands.vertices[c]
        if int(cands.ends[c, 0]) != v:
            r, s = r[::-1], s[::-1]
        raw.append(r if not raw else r[1:])
        pieces.append(s if not pieces else s[1:])
    return np.vstack(raw), np.vstack(pieces)


# --------------------------------------------------------------------------- element -> chains
def binding_pairs(design) -> list:
    """Per node, the airways whose requirement binds its radius: P3's largest pair, or its one airway."""
    net = design.network
    out = [[] for _ in range(net.n_nodes)]
    for e, (u, v) in enumerate(net.edges.tolist()):
        if net.degree[u] == 1:
            out[u] = [e]
        if net.degree[v] == 1:
            out[v] = [e]
    pairs = net.node_pairs
    if len(pairs.node):
        req = p3_required(design.params.r_a, design.w[pairs.j], design.w[pairs.k], design.D[pairs.j], design.D[pairs.k], pairs.sin_half)
        order = np.lexsort((-req, pairs.node))
        first = np.r_[True, pairs.node[order][1:] != pairs.node[order][:-1]]
        for i in order[first]:
            out[int(pairs.node[i])] = [int(pairs.j[i]), int(pairs.k[i])]
    return out


def failures(design, exact: bool = False) -> list:
    """(rule, airways, nodes) of every failed check of the paper's method (and rule X with ``exact``)."""
    net = design.network
    out = []
    checks = paper_checks(design)
    vol = None
    if exact:
        ex, cl = exact_checks(design)
        checks = checks + tuple(ex)
        vol = cl.volumes
    for ch in checks:
        for i in np.flatnonzero(~ch.passed):
            nodes, airways = [], []
            if ch.rule == "X":
                for k in (int(ch.node[i]), int(ch.node2[i])):
                    e = int(vol.owner_airway[k])
                    (airways.append(e) if e >= 0 else nodes.append(int(vol.owner_node[k])))
            else:
                airways = [int(x) for x in (ch.airway[i], ch.airway2[i]) if x >= 0]
                nodes = [int(x) for x in (ch.node[i], ch.node2[i]) if x >= 0]
                if ch.rule == "C1":
                    nodes += [int(x) for x in net.edges[airways[0]]]
            out.append((ch.rule, airways, nodes))
    return out


# --------------------------------------------------------------------------- static conflicts
def static_conflicts(cands: Candidates, params: Params) -> tuple[dict, list]:
    """Bans (chain -> rule) and pairwise conflicts of the candidate chains (see the module docstring)."""
    net, a_chain, n_chain, n_cand = side_by_side(cands)
    banned: dict = {}
    conflicts: dict = {}
    if net.n_airways == 0:
        return banned, []
    design, _, _ = least_design(net, params)
    shared_node = np.where(n_cand >= 0, n_cand, -1 - np.arange(len(n_cand)))  # copies of one intersection share it
    ends_of = np.stack([shared_node[net.edges[:, 0]], shared_node[net.edges[:, 1]]], axis=1)
    for rule, airways, nodes in failures(design):
        if rule == "C1":
            nodes = []
        chains = {int(a_chain[e]) for e in airways} | {int(n_chain[v]) for v in nodes}
        if len(chains) == 1:
            banned.setdefault(chains.pop(), rule)
            continue
        if _meet_there(rule, airways, nodes, ends_of, shared_node):
            continue
        conflicts.setdefault(tuple(sorted(chains)), rule)
    for pair in _acute_forks(cands, design, net, n_chain, params):
        conflicts.setdefault(pair, "P3")
    return banned, [Conflict(c, r) for c, r in conflicts.items() if not any(x in banned for x in c)]


def _meet_there(rule, airways, nodes, ends_of, shared_node) -> bool:
    """True where a failure of two chains is only their meeting at a shared intersection."""
    if rule == "P2":
        return bool(set(ends_of[airways[0]]) & set(ends_of[airways[1]]))
    if rule == "C2":
        return shared_node[nodes[0]] == shared_node[nodes[1]]
    if rule == "C3":
        return shared_node[nodes[0]] in set(ends_of[airways[0]])
    return False


def _acute_forks(cands, design, net, n_chain, params) -> list:
    """Chain pairs at a shared intersection whose fork's P3 cylinder leaves one first airway too short (C1)."""
    first = {}  # (chain, end 0/1) -> (airway, unit vector, length, radius at the far end)
    base = np.r_[0, np.cumsum([len(vs) for vs in cands.vertices])]
    for e, (u, v) in enumerate(net.edges.tolist()):
        c = int(n_chain[u])
        for end, node, far in ((0, u, v), (1, v, u)):
            if node - base[c] == (0 if end == 0 else len(cands.vertices[c]) - 1):
                d = net.xyz[far, :2] - net.xyz[node, :2]
                L = float(np.hypot(*d))
                first[(c, end)] = (e, d / L, L, float(design.r_IT[far]))
    out = []
    w = least_w(params)
    at: dict = {}
    for c in range(cands.n_chains):
        for end in (0, 1):
            at.setdefault(int(cands.ends[c, end]), []).append((c, end))
    for v, items in at.items():
        for i in range(len(items)):
            for j in range(i + 1, len(items)):
                (ci, ei), (cj, ej) = items[i], items[j]
                if ci == cj:
                    continue
                a, b = first[(ci, ei)], first[(cj, ej)]
                sin_half = np.linalg.norm(a[1] - b[1]) / 2.0
                r = float(p3_required(params.r_a, design.w[a[0]], design.w[b[0]], design.D[a[0]], design.D[b[0]], max(sin_half, 1e-9)))
                r = max(r, w)
                if a[2] <= r + a[3] + params.r_a or b[2] <= r + b[3] + params.r_a:
                    out.append(tuple(sorted((ci, cj))))
    return out


# --------------------------------------------------------------------------- learned conflicts
def learned_conflicts(built: Built, design, exact: bool = False) -> list:
    """The failures of a built network's least design as conflicts of the chains they involve."""
    binding = binding_pairs(design)
    out = []
    for rule, airways, nodes in failures(design, exact):
        chains = set()
        for e in airways:
            chains.update(built.airway_chains[e])
        for v in nodes:
            for e in binding[v]:
                chains.update(built.airway_chains[e])
        if chains:
            out.append(Conflict(tuple(sorted(chains)), rule))
    return out
