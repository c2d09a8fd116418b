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

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from skydesign.certify import PAPER_CHECKS, exact_checks, paper_checks
from skydesign.geometry import STAR_SLACK_RAD, airway_pairs_near, azimuth_window_pairs, grown_box_pairs, node_airway_pairs_near, ranges
from skydesign.network import Network, from_arrays
from skydesign.params import Params
from skydesign.plan.candidates import Candidates, least_w, straighten
from skydesign.plan.windows import HeldCopies, P2Strips, border_pairs, strip_other_pairs, strips
from skydesign.rules.added import c2_intersections, c3_intersection_airway
from skydesign.rules.check import Check
from skydesign.rules.paper import p2_airways, p3_pairs, p3_required
from skydesign.sizing import least_design

RULE_CAUSE = {
    "P2": "parallel streets too close (P2)",
    "C1": "block too short for two intersections (C1)",
    "C2": "intersections too close (C2)",
    "C3": "intersection too close to another street's airway (C3)",
    "P3": "fork too acute: its cylinder does not fit the block (P3, C1)",
    "X": "volumes closer than r_a (exact check X)",
}


@dataclass(frozen=True, slots=True)
class Conflict:
    """Chains that cannot all be kept, and the rule that says so."""

    chains: tuple
    rule: str


@dataclass(frozen=True, eq=False)
class WindowPairs:
    """P2 conflicts held as the windows of strips (`skydesign.plan.windows.P2Strips`), not as pairs.

    Attributes
    ----------
    strips : the strips, over the side-by-side network's airways (one chain each).
    chain : (p,) the chain of each member (its name).
    alive : (p,) members whose chain is not banned (the others' conflicts are dropped).
    n_airways : airways of the side-by-side network: the order of a pair is ``lo * n_airways + hi``
        of its airways, as its row among P2's failures.
    """

    strips: P2Strips
    chain: np.ndarray
    alive: np.ndarray
    n_airways: int

    @cached_property
    def _position_of_airway(self) -> np.ndarray:
        return self.strips.positions(self.n_airways)

    @cached_property
    def _position_of_chain(self) -> dict:
        return {int(c): p for p, c in enumerate(self.chain.tolist())}

    def keys(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        a, b = self.strips.members[p], self.strips.members[q]
        return np.minimum(a, b) * self.n_airways + np.maximum(a, b)

    def partners(self, c: int) -> tuple[np.ndarray, np.ndarray]:
        """The chains in a held conflict with chain ``c`` and the order key of each conflict."""
        p = self._position_of_chain.get(int(c))
        if p is None or not self.alive[p]:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        q = self.strips.partners(p)
        q = q[self.alive[q]]
        return self.chain[q], self.keys(np.full(len(q), p), q)

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Every held conflict: (k, 2) chains (increasing) and (k,) order keys."""
        p, q = self.strips.window_pairs()
        live = self.alive[p] & self.alive[q]
        p, q = p[live], q[live]
        a, b = self.chain[p], self.chain[q]
        return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1), self.keys(p, q)

    def conflict(self, key: int) -> Conflict:
        """The held conflict of order key ``key``."""
        i, j = divmod(int(key), self.n_airways)
        a, b = (int(self.chain[self._position_of_airway[x]]) for x in (i, j))
        return Conflict((min(a, b), max(a, b)), "P2")


@dataclass(frozen=True, eq=False)
class ConflictRows:
    """Conflicts held as arrays, read as a sequence of `Conflict` (one made for each item asked for), in
    the order of their keys: the rows, and the P2 conflicts ``windows`` holds.

    Attributes
    ----------
    members : (k, w) the chains of each row, increasing and right-aligned, -1 before them.
    rule : (k,) the rule of each.
    key : (k,) the order of each (increasing; by default its row number).
    key_end : a bound above every key (rows' and windows').
    windows : the conflicts held as windows (`WindowPairs`), or None.
    """

    members: np.ndarray
    rule: np.ndarray
    key: np.ndarray | None = None
    key_end: int | None = None
    windows: WindowPairs | None = None

    def __post_init__(self):
        key = self.key if self.key is not None else np.arange(len(self.rule), dtype=np.int64)
        object.__setattr__(self, "key", key)
        if self.key_end is None:
            object.__setattr__(self, "key_end", int(key[-1]) + 1 if len(key) else 0)

    @classmethod
    def empty(cls) -> "ConflictRows":
        return cls(np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=object))

    @property
    def n_rows(self) -> int:
        return len(self.rule)

    def row(self, k: int) -> Conflict:
        """The ``k``-th row as a `Conflict`."""
        return Conflict(tuple(int(x) for x in self.members[k] if x >= 0), self.rule[k])

    @cached_property
    def _merged(self) -> tuple:
        """Rows and windows' conflicts in the order of their keys: (members as tuples, rules)."""
        rows, rules = _row_tuples(self.members), self.rule.tolist()
        if self.windows is None:
            return rows, rules
        pairs, keys = self.windows.pairs()
        order = np.argsort(np.concatenate([self.key, keys]), kind="stable")
        rows = rows + [tuple(p) for p in pairs.tolist()]
        rules = rules + ["P2"] * len(keys)
        return [rows[k] for k in order.tolist()], [rules[k] for k in order.tolist()]

    def __len__(self) -> int:
        return self.n_rows if self.windows is None else len(self._merged[1])

    def __getitem__(self, k: int) -> Conflict:
        if self.windows is None:
            return self.row(k)
        rows, rules = self._merged
        return Conflict(rows[k], rules[k])

    def __iter__(self):
        rows, rules = (_row_tuples(self.members), self.rule.tolist()) if self.windows is None else self._merged
        for row, rule in zip(rows, rules):
            yield Conflict(row, rule)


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
    """The network of these nodes and edges (no networkx graph), and for each of its airways the index
    into ``edges`` (`from_arrays` orders airways by their first node, not by insertion)."""
    xyz = np.zeros((len(xy), 3))
    if xy:
        xyz[:, :2] = np.asarray(xy)
    edge_ends = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    net = from_arrays(xyz, edge_ends, node_ids=ids, graph=False)
    n = np.int64(max(len(xy), 1))
    key = np.minimum(edge_ends[:, 0], edge_ends[:, 1]) * n + np.maximum(edge_ends[:, 0], edge_ends[:, 1])
    by_key = np.argsort(key, kind="stable")
    order = by_key[np.searchsorted(key[by_key], net.edges[:, 0] * n + net.edges[:, 1], side="right") - 1]  # an edge given twice: its last index
    return net, order


def side_by_side(cands: Candidates) -> tuple[Network, np.ndarray, np.ndarray, np.ndarray]:
    """Every chain with its own copies of its end intersections: (network, airway chain, node chain,
    node candidate intersection or -1)."""
    xy: list[np.ndarray] = []
    edges, ids, a_chain, n_chain, n_cand = [], [], [], [], []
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
    ends = cands.ends.tolist()  # read one chain at a time below: Python ints, not numpy scalars
    deg = np.bincount(cands.ends[selected].ravel(), minlength=cands.n_nodes)
    at: dict = {}
    for c in selected:
        for v in ends[c]:
            at.setdefault(v, []).append(c)
    through = (deg == 2) & ~cands.forced
    for v in np.flatnonzero(through):  # a street that starts and ends at v is no run through v
        if len(set(at[int(v)])) < 2:
            through[v] = False
    runs = _runs(ends, selected, at, through.tolist())
    xy: list[np.ndarray] = []
    edges, ids, node_cand, airway_chains = [], [], [], []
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
        if len(run) == 1:  # one chain: its own straightened vertices, from nodes[0]
            c = run[0]
            verts = cands.vertices[c] if ends[c][0] == nodes[0] else cands.vertices[c][::-1]
        else:
            polyline, piece_vertices = _run_polyline(cands, run, nodes)
            key = (tuple(run), tuple(nodes))
            if cache is not None and key in cache:
                keep = cache[key]
            else:
                keep = straighten(polyline, params, corridor_m)
                if cache is not None:
                    cache[key] = keep
            verts = polyline[keep] if keep is not None else piece_vertices
            if keep is not None:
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


def _runs(ends: list, selected, at, through: list) -> list:
    """Maximal paths of chains (their ``ends``) through ``through`` nodes: [(chains, intersections along it)]."""
    done = set()
    runs = []
    starts = [c for c in selected if not (through[ends[c][0]] and through[ends[c][1]])]
    for c0 in starts + selected:  # the second pass picks up cycles of through nodes
        if c0 in done:
            continue
        a, b = ends[c0]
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
            e0, e1 = ends[c]
            nodes.append(e1 if e0 == nodes[-1] else e0)
            chain.append(c)
        runs.append((chain, nodes))
    return runs


def _run_polyline(cands, run, nodes):
    """The raw street polyline of a run and the concatenation of its chains' straightened vertices."""
    raw: list[np.ndarray] = []
    pieces: list[np.ndarray] = []
    for c, v in zip(run, nodes[:-1]):
        r, s = cands.raw[c], cands.vertices[c]
        if int(cands.ends[c, 0]) != v:
            r, s = r[::-1], s[::-1]
        raw.append(r if not raw else r[1:])
        pieces.append(s if not pieces else s[1:])
    return np.vstack(raw), np.vstack(pieces)


# --------------------------------------------------------------------------- element -> chains
def binding_airways(design) -> np.ndarray:
    """(n, 2) per node, the airways whose requirement binds its radius: P3's largest pair, or its one
    airway (-1: none). The pairs are `skydesign.rules.paper.p3_pairs`, which hold every node's largest
    P3 requirement without listing every pair at a dense hub."""
    net = design.network
    out = np.full((net.n_nodes, 2), -1, dtype=np.int64)
    lone = net.degree[net.edges] == 1
    for end in (0, 1):
        out[net.edges[lone[:, end], end], 0] = np.flatnonzero(lone[:, end])
    node, j, k, sin_half = p3_pairs(net, design.params.r_a, design.w, design.D)
    if len(node):
        req = p3_required(design.params.r_a, design.w[j], design.w[k], design.D[j], design.D[k], sin_half)
        order = np.lexsort((-req, node))
        first = order[np.r_[True, node[order][1:] != node[order][:-1]]]
        out[node[first]] = np.stack([j[first], k[first]], axis=1)
    return out


@dataclass(frozen=True)
class Failures:
    """The failed checks of a design, one row each, in the order of the checks.

    Attributes
    ----------
    rule : (k,) the rule of each failure.
    airways : (k, 2) the airways it is about (-1: none).
    nodes : (k, 2) the nodes it is about (-1: none); for C1 the two ends of its airway.
    """

    rule: np.ndarray
    airways: np.ndarray
    nodes: np.ndarray

    def __len__(self) -> int:
        return len(self.rule)


def failures(design, exact: bool = False) -> Failures:
    """Every failed check of the paper's method (and rule X with ``exact``)."""
    checks = paper_checks(design)
    vol = None
    if exact:
        ex, cl = exact_checks(design)
        checks = checks + tuple(ex)
        vol = cl.volumes
    return failures_of(checks, design.network, vol)


def failures_of(checks, net, volumes=None) -> Failures:
    """The failed instances of ``checks`` on ``net`` as rows (`Failures`); ``volumes`` the prisms
    rule X's indices refer to (each volume is its airway's, or else its node's)."""
    rule, airways, nodes = [], [], []
    for ch in checks:
        i = np.flatnonzero(~ch.passed)
        if ch.rule == "X":
            vols = np.stack([ch.node[i], ch.node2[i]], axis=1)
            e = volumes.owner_airway[vols]
            v = np.where(e >= 0, -1, volumes.owner_node[vols])
        else:
            e = np.stack([ch.airway[i], ch.airway2[i]], axis=1)
            v = net.edges[ch.airway[i]] if ch.rule == "C1" else np.stack([ch.node[i], ch.node2[i]], axis=1)
        rule.append(np.full(len(i), ch.rule, dtype=object))
        airways.append(e.reshape(-1, 2))
        nodes.append(v.reshape(-1, 2))
    if not rule:
        return Failures(np.zeros(0, dtype=object), np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2), dtype=np.int64))
    return Failures(np.concatenate(rule), np.concatenate(airways).astype(np.int64), np.concatenate(nodes).astype(np.int64))


# --------------------------------------------------------------------------- static conflicts
#: The ban of a chain that is the same airway as another (`coincident_chains`).
COINCIDENT = "coincident"


def coincident_chains(cands: Candidates) -> np.ndarray:
    """Per chain, the chain analysed for it (itself, or the one it coincides with).

    Chains between the same two intersections along the same straightened polyline (either way) are
    one airway twice: each has the same conflicts with every other chain (a chain's least design on the
    side-by-side network is its own), the same coverage, and any two of them are a 0° fork at both
    ends (P3), so at most one is kept. The group is decided at once: the one the selection would keep
    (largest class weight, then the first) stands for it; the others are banned (`COINCIDENT`).
    Grouped by hashing the polylines, O(c) for c chains, however many coincide.
    """
    rep = np.arange(cands.n_chains)
    seen: dict = {}
    for c in np.lexsort((rep, -cands.weight)).tolist():
        a, b = (int(x) for x in cands.ends[c])
        verts = np.ascontiguousarray(cands.vertices[c], dtype=float)
        key = (a, b, verts.tobytes()) if a <= b else (b, a, verts[::-1].tobytes())
        rep[c] = seen.setdefault(key, c)
    return rep


def static_conflicts(cands: Candidates, params: Params) -> tuple[dict, ConflictRows]:
    """Bans (chain -> rule) and pairwise conflicts of the candidate chains (see the module docstring),
    in the order of their first failed row (`ConflictRows`).

    Each group of coincident chains is analysed once, by the chain that stands for it
    (`coincident_chains`); the others are banned as `COINCIDENT`.
    """
    rep = coincident_chains(cands)
    own = np.flatnonzero(rep == np.arange(cands.n_chains))
    if len(own) < cands.n_chains:
        cands = cands.of_chains(own)
    banned, found = _distinct_chain_conflicts(cands, params, own)
    banned.update((int(c), COINCIDENT) for c in np.flatnonzero(rep != np.arange(len(rep))))
    return banned, found


def _distinct_chain_conflicts(cands: Candidates, params: Params, name: np.ndarray) -> tuple[dict, ConflictRows]:
    """`static_conflicts` of chains no two of which coincide: bans and conflicts, in order, of the
    chains named ``name`` (increasing: each conflict's chains stay sorted). The P2 conflicts of chains
    of one airway in one strip (`p2_strips`) are held as windows."""
    net, a_chain, n_chain, n_cand = side_by_side(cands)
    if net.n_airways == 0:
        return {}, ConflictRows.empty()
    design, _, _ = least_design(net, params)
    shared = np.where(n_cand >= 0, n_cand, -1 - np.arange(len(n_cand)))  # copies of one intersection share it
    st = p2_strips(design, shared, np.bincount(a_chain, minlength=cands.n_chains)[a_chain] == 1)
    position = np.full(cands.n_chains, -1, dtype=np.int64)
    position[a_chain[st.members]] = np.arange(len(st))
    chains, rule, key = _failing_chains(design, apart_pairs(design, shared, st), a_chain, n_chain, cands.n_chains,
                                        lambda lo, hi: st.holds(position[lo], position[hi]))
    distinct = (chains >= 0).sum(axis=1)
    banned: dict = {}
    single = np.flatnonzero(distinct == 1)
    for row in single[_first_rows(chains[single, -1:])]:
        banned[int(name[chains[row, -1]])] = rule[row]
    multi = np.flatnonzero(distinct >= 2)
    first = multi[_first_rows(chains[multi])]
    width = int(distinct[first].max(initial=2))
    members = np.where(chains[first, -width:] >= 0, name[chains[first, -width:]], -1)
    rules, keys = rule[first], key[first]
    a, b = _acute_forks(cands, design, net, n_chain, params, banned, name)
    forks = np.full((len(a), width), -1, dtype=np.int64)
    forks[:, -2], forks[:, -1] = name[a], name[b]
    # each fork pair once, and none that is already a conflict (the members are distinct rows: each is a first)
    fresh = _first_rows(np.concatenate([members, forks]))
    fresh = fresh[fresh >= len(members)] - len(members)
    key_end = net.n_airways**2 + len(chains)  # past every row's key and every pair's of the windows
    members = np.concatenate([members, forks[fresh]])
    rules = np.concatenate([rules, np.full(len(fresh), "P3", dtype=object)])
    keys = np.concatenate([keys, key_end + np.arange(len(fresh))])
    key_end += len(fresh)
    banned_chains = np.fromiter(banned, dtype=np.int64, count=len(banned))
    if banned:
        keep = ~np.isin(members, banned_chains).any(axis=1)
        members, rules, keys = members[keep], rules[keep], keys[keep]
    windows = None
    if len(st):
        named = name[a_chain[st.members]]
        windows = WindowPairs(st, named, ~np.isin(named, banned_chains), net.n_airways)
    return banned, ConflictRows(members, rules, keys, key_end, windows)


def _failing_chains(design, apart: dict, a_chain: np.ndarray, n_chain: np.ndarray, n_chains: int, held=None) -> tuple:
    """The failures of the paper's checks on a side-by-side design as the chains each involves (rows of
    `_distinct`), its rule and its order key, in the order of the checks. The candidates of P2, C2 and
    C3 (``apart``) whose two chains already fail an earlier check (a row, or ``held(lo, hi)``: the
    windows' P2) are left out: such a row repeats a conflict, whose rule is the earlier one. A P2
    row's key is ``i * m + j`` of its airways (m airways), a later row's ``m * m`` plus its number."""
    # each check takes the design; those in ``apart`` (the keys of ``side``) also take candidate pairs
    checks: tuple[Callable[..., Check], ...] = PAPER_CHECKS
    side: dict[Callable[..., Check], tuple[np.ndarray, np.ndarray]] = {
        p2_airways: (a_chain, a_chain), c2_intersections: (n_chain, n_chain), c3_intersection_airway: (n_chain, a_chain)}
    m = design.network.n_airways
    seen = np.zeros(0, dtype=np.int64)  # the chain pairs failed so far, as lo * n_chains + hi, sorted
    rows, rules, keys = [], [], []
    done = 0
    for f in checks:
        if f in apart:
            x, y = apart[f]
            lo, hi = np.minimum(side[f][0][x], side[f][1][y]), np.maximum(side[f][0][x], side[f][1][y])
            old = _sorted_member(lo * n_chains + hi, seen)
            if held is not None:
                old |= held(lo, hi)
            new = (lo == hi) | ~old
            check = f(design, (x[new], y[new]))
        else:
            check = f(design)
        fail = failures_of((check,), design.network)
        own_nodes = np.where((fail.rule != "C1")[:, None] & (fail.nodes >= 0), n_chain[np.maximum(fail.nodes, 0)], -1)
        chains = _distinct(np.concatenate([np.where(fail.airways >= 0, a_chain[np.maximum(fail.airways, 0)], -1), own_nodes], axis=1))
        pair = (chains[:, -2] >= 0) & (chains[:, -3] < 0)
        if pair.any():
            seen = np.sort(np.concatenate([seen, chains[pair, -2] * n_chains + chains[pair, -1]]))
        rows.append(chains)
        rules.append(fail.rule)
        if f is p2_airways:
            keys.append(fail.airways[:, 0] * m + fail.airways[:, 1])
        else:
            keys.append(m * m + done + np.arange(len(chains)))
        done += len(chains)
    return np.concatenate(rows), np.concatenate(rules), np.concatenate(keys).astype(np.int64)


def _sorted_member(values: np.ndarray, sorted_set: np.ndarray) -> np.ndarray:
    """Whether each value is in ``sorted_set`` (sorted), by binary search."""
    if not len(sorted_set):
        return np.zeros(len(values), dtype=bool)
    pos = np.minimum(np.searchsorted(sorted_set, values), len(sorted_set) - 1)
    return sorted_set[pos] == values


def _distinct(rows: np.ndarray) -> np.ndarray:
    """Each row's distinct non-negative values, sorted and right-aligned (-1 before them)."""
    rows = np.sort(rows, axis=1)
    rows[:, 1:][rows[:, 1:] == rows[:, :-1]] = -1
    return np.sort(rows, axis=1)


def _row_tuples(rows: np.ndarray) -> list:
    """Each row of `_distinct` as the tuple of its values (the -1 before them left out)."""
    count = (rows >= 0).sum(axis=1)
    k = rows.shape[1]
    if len(rows) and count[0] > 0 and (count == count[0]).all():
        return list(zip(*rows[:, k - count[0]:].T.tolist()))
    return [tuple(x for x in row if x >= 0) for row in rows.tolist()]


def _first_rows(rows: np.ndarray) -> np.ndarray:
    """Indices of the first occurrence of each distinct row of non-negative integers or -1, in the
    order of the rows: rows packed into as few int64 keys as their values allow, sorted stably."""
    if not len(rows):
        return np.zeros(0, dtype=np.int64)
    keys = _packed(rows + 1, int(rows.max()) + 2)
    if len(keys) == 1:
        return np.sort(np.unique(keys[0], return_index=True)[1])  # the index of each value's first occurrence
    order = np.lexsort(keys[::-1])  # stable: each run of equal rows in the order of the rows
    new = np.r_[True, np.any([key[order][1:] != key[order][:-1] for key in keys], axis=0)]
    return np.sort(order[new])


def _packed(values: np.ndarray, base: int) -> list:
    """The columns of ``values`` (each in ``[0, base)``) packed into int64 keys, left to right, as many
    columns a key as ``base`` allows: rows are equal, and in the same lexicographic order, by their keys."""
    per_key = max(1, int(math.floor(62 * math.log(2) / math.log(base)))) if base > 1 else values.shape[1]
    while per_key > 1 and base ** per_key >= 2**62:  # against rounding in the logarithms
        per_key -= 1
    keys = []
    for start in range(0, values.shape[1], per_key):
        key = np.zeros(len(values), dtype=np.int64)
        for col in range(start, min(start + per_key, values.shape[1])):
            key = key * base + values[:, col]
        keys.append(key)
    return keys


def apart_pairs(design, shared: np.ndarray, strips_held: P2Strips | None = None) -> dict:
    """The candidates of P2, C2 and C3 (check function -> pairs) on a side-by-side network that do not
    meet at a shared intersection: nodes of one ``shared`` value are copies of one intersection.

    The copies are one node of a view of the network (`_shared_view`), where the pair searches of the
    rules run: airways that share it are never paired (at a dense one they form a star,
    `skydesign.geometry.airway_pairs_near`), nor is it with its own airways or its other copies. The
    nodes found on the view are mapped back to every copy (each searched at the largest copy's radius):
    a superset of each check's failing pairs but for those of chains that only meet there, in the
    order of the checks' own searches (sorted). With ``strips_held`` (`p2_strips`), the candidates
    leave out the pairs of chains its windows hold (every one of which fails P2), without listing
    them (`skydesign.plan.windows.HeldCopies`).
    """
    view, copies, start, of = _shared_view(design.network, shared)
    r_a = design.params.r_a
    grow = np.zeros(view.n_nodes)
    np.maximum.at(grow, of, design.r_IT + r_a / 2.0)
    airway_grow = design.reach + r_a / 2.0
    xy = view.xyz[:, :2]
    u, w = grown_box_pairs(xy, xy, grow, xy, xy, None, same=True)
    if strips_held is None or not len(strips_held):
        v, e = node_airway_pairs_near(view, grow, airway_grow)
        q, node = _expand(v, copies, start)
        q2, a = _expand(u, copies, start)
        r, b = _expand(w[q2], copies, start)
    else:  # the copies whose chain the windows hold with the other side's are left out
        held = HeldCopies(strips_held, design.network.edges, of, view.n_nodes)
        member = strips_held.positions(view.n_airways)
        plain = held.plain(grow, airway_grow)
        v, e = _c3_view_pairs(view, grow, airway_grow, strips_held, member, plain)
        q, node = held.unheld(v, member[e], view.edges[e])
        c, f = held.sharing(plain, member, view.edges)
        q, node = np.r_[q, len(v) + np.arange(len(c))], np.r_[node, c]
        e = np.r_[e, f]
        few = np.diff(start)[u] <= np.diff(start)[w]  # the view node of fewer copies listed, the other searched
        u, w = np.where(few, u, w), np.where(few, w, u)
        q2, a = _expand(u, copies, start)
        r, b = held.unheld(w[q2], held.member[a], np.stack([of[a], held.other_end(a)], axis=1))
    order = np.lexsort((e[q], node))
    i, j = np.minimum(a[r], b), np.maximum(a[r], b)
    by_pair = np.lexsort((j, i))
    return {p2_airways: _p2_candidates(view, design.D / 2.0 + r_a / 2.0, strips_held),
            c2_intersections: (i[by_pair], j[by_pair]),
            c3_intersection_airway: (node[order], e[q][order])}


#: With more strips than this, C3's view pairs are found in one search and those of plain nodes masked out.
PLAIN_SEARCH_STRIPS = 16


def _c3_view_pairs(view: Network, node_grow: np.ndarray, airway_grow: np.ndarray, st: P2Strips, member: np.ndarray,
                   plain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C3's (view node, airway) candidates (`skydesign.geometry.node_airway_pairs_near`) but those of a
    member airway and a node plain for its strip (`HeldCopies.plain`), not listed: the airways in no
    strip against every node, each strip's against the nodes not plain for it (by their grown boxes)."""
    n_strips = len(st.start) - 1
    if n_strips > PLAIN_SEARCH_STRIPS:
        v, e = node_airway_pairs_near(view, node_grow, airway_grow)
        keep = plain[v] != np.where(member[e] >= 0, st.strip[np.maximum(member[e], 0)], -2)
        return v[keep], e[keep]
    rest = np.flatnonzero(member < 0)
    v, e = node_airway_pairs_near(_with_airways(view, rest), node_grow, airway_grow[rest])
    nodes, airways = [v], [rest[e]]
    xy = view.xyz[:, :2]
    for k in range(n_strips):
        near = np.flatnonzero(plain != k)
        ak = st.members[st.start[k]:st.start[k + 1]]
        a, b = xy[view.edges[ak, 0]], xy[view.edges[ak, 1]]
        i, j = grown_box_pairs(xy[near], xy[near], node_grow[near], np.minimum(a, b), np.maximum(a, b), airway_grow[ak])
        v, e = near[i], ak[j]
        keep = (view.edges[e, 0] != v) & (view.edges[e, 1] != v)
        nodes.append(v[keep])
        airways.append(e[keep])
    return np.concatenate(nodes), np.concatenate(airways)


def _with_airways(view: Network, airways: np.ndarray) -> Network:
    """The view with only the ``airways`` (its nodes all kept)."""
    return Network(node_ids=view.node_ids, xyz=view.xyz, edges=view.edges[airways], kind=view.kind, r_IT=view.r_IT,
                   h_IT=view.h_IT, r_IS=view.r_IS[airways])


def p2_strips(design, shared: np.ndarray, eligible: np.ndarray) -> P2Strips:
    """The strips (`skydesign.plan.windows.strips`) of the ``eligible`` airways of a side-by-side design,
    on the view where the copies of one intersection are one node (so that airways at one intersection
    share a node)."""
    view, _, _, _ = _shared_view(design.network, shared)
    return strips(view.xyz[:, :2], view.edges, eligible, design.D, design.params.r_a)


def _p2_candidates(view: Network, grow: np.ndarray, held: P2Strips | None) -> tuple[np.ndarray, np.ndarray]:
    """P2's candidates on the view (`skydesign.geometry.airway_pairs_near`, sorted), but for the pairs
    the strips ``held`` hold: the airways in no strip paired among themselves, each strip's members
    with the others (`strip_other_pairs`) and among themselves beyond the windows (`border_pairs`)."""
    if held is None or not len(held):
        return airway_pairs_near(view, grow)
    rest = np.setdiff1d(np.arange(view.n_airways), held.members)
    i, j = airway_pairs_near(_with_airways(view, rest), grow[rest])
    e, f = strip_other_pairs(held, view.xyz[:, :2], view.edges, grow)
    g, h = border_pairs(held)
    i, j = np.concatenate([rest[i], e, g]), np.concatenate([rest[j], f, h])
    i, j = np.minimum(i, j), np.maximum(i, j)
    order = np.lexsort((j, i))
    return i[order], j[order]


def _shared_view(net: Network, shared: np.ndarray):
    """The network with the nodes of one ``shared`` value merged into one (the same airways), and per
    merged node its nodes: ``copies[start[k]:start[k + 1]]``; ``of`` the merged node of each node."""
    _, of = np.unique(shared, return_inverse=True)
    k = int(of.max()) + 1
    xyz = np.zeros((k, 3))
    xyz[of] = net.xyz
    view = Network(node_ids=tuple(str(x) for x in range(k)), xyz=xyz, edges=of[net.edges], kind=np.zeros(k, dtype=np.int64),
                   r_IT=np.full(k, np.nan), h_IT=np.full(k, np.nan), r_IS=np.full(net.n_airways, np.nan))
    copies = np.argsort(of, kind="stable")
    start = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(np.bincount(of, minlength=k), out=start[1:])
    return view, copies, start, of


def _expand(merged: np.ndarray, copies: np.ndarray, start: np.ndarray):
    """(query, node): each query's merged node replaced by every node merged into it."""
    q, pos = ranges(start[merged], start[merged + 1] - start[merged])
    return q, copies[pos]


def _chain_ends(cands, design, net, n_chain):
    """The first airway of every chain end, as arrays over the ends ordered by (chain, end 0/1):
    chain, shared intersection, airway, unit vector from the intersection, length, radius at its far end."""
    base = np.r_[0, np.cumsum([len(vs) for vs in cands.vertices])]
    lo, hi = net.edges.min(axis=1), net.edges.max(axis=1)  # a chain's vertices are consecutive nodes
    c = n_chain[lo]
    rows = []
    for end, at_end, node, far in ((0, lo == base[c], lo, hi), (1, hi == base[c + 1] - 1, hi, lo)):
        e = np.flatnonzero(at_end)
        rows.append((2 * c[e] + end, c[e], cands.ends[c[e], end], e, node[e], far[e]))
    gid, chain, where, e, node, far = (np.concatenate(x) for x in zip(*rows))
    order = np.argsort(gid, kind="stable")
    chain, where, e, node, far = chain[order], where[order], e[order], node[order], far[order]
    d = net.xyz[far, :2] - net.xyz[node, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    return chain, where, e, d / length[:, None], length, design.r_IT[far]


def _acute_forks(cands, design, net, n_chain, params, banned, name) -> tuple[np.ndarray, np.ndarray]:
    """Chain pairs (a < b) at a shared intersection whose fork's P3 cylinder leaves one first airway too
    short (C1).

    The pair's cylinder is ``r = max(P3's requirement, w)`` (`least_w`); it leaves the first airway of
    length ``L`` too short when ``L <= r + r_far + r_a``. P3's requirement falls as the angle opens, so
    each end is paired only with the ends within the angle at which the largest requirement there could
    still reach its ``L - r_far - r_a`` (`azimuth_window_pairs`): not every pair at a dense intersection.
    Ends of banned chains (``banned`` by ``name``) are left out (their conflicts are dropped).
    """
    chain, where, e, unit, length, r_far = _chain_ends(cands, design, net, n_chain)
    keep = ~np.isin(name[chain], np.fromiter(banned, dtype=np.int64, count=len(banned)))
    chain, where, e, unit, length, r_far = chain[keep], where[keep], e[keep], unit[keep], length[keep], r_far[keep]
    gid = np.flatnonzero(keep)
    if len(chain) < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    r_a, w0 = params.r_a, least_w(params)
    w, D = design.w[e], design.D[e]
    _, at = np.unique(where, return_inverse=True)
    w_max, D_max = np.zeros(at.max() + 1), np.zeros(at.max() + 1)
    np.maximum.at(w_max, at, w)
    np.maximum.at(D_max, at, D)
    window = fork_window(length - r_far - r_a, np.maximum(w0, w_max[at]), r_a + (D + D_max[at]) / 2.0)
    a, b = azimuth_window_pairs(where, np.arctan2(unit[:, 1], unit[:, 0]), window)
    a, b = a[chain[a] != chain[b]], b[chain[a] != chain[b]]
    sin_half = np.linalg.norm(unit[a] - unit[b], axis=1) / 2.0
    r = np.maximum(p3_required(r_a, w[a], w[b], D[a], D[b], np.maximum(sin_half, 1e-9)), w0)
    hit = (length[a] <= r + r_far[a] + r_a) | (length[b] <= r + r_far[b] + r_a)
    a, b = a[hit], b[hit]
    first = np.full(at.max() + 1, len(gid))
    np.minimum.at(first, at, gid)  # the intersections in the order their first end appears
    order = np.lexsort((gid[b], gid[a], first[at[a]]))
    ca, cb = chain[a[order]], chain[b[order]]
    return np.minimum(ca, cb), np.maximum(ca, cb)


def fork_window(slack_m: np.ndarray, w_max: np.ndarray, A_max: np.ndarray) -> np.ndarray:
    """The widest angle (rad) at which a fork's P3 radius ``max(w, sqrt(w_jk² + (A_jk / (2 sin(θ/2)))²))``
    can still reach ``slack_m``, given ``w, w_jk <= w_max`` and ``A_jk <= A_max`` (π: at every angle).

    ``sin(θ/2) <= A_max / (2 sqrt(slack² - w_max²))``, widened against rounding (the slack by 1e-9
    relative, the angle by `STAR_SLACK_RAD`).
    """
    slack = slack_m - 1e-9 * (np.abs(slack_m) + 1.0)
    room = np.sqrt(np.maximum(slack * slack - w_max * w_max, 0.0))
    with np.errstate(divide="ignore"):
        s = np.where((slack > w_max) & (room > 0), A_max / (2.0 * room), np.inf) * (1.0 + 1e-9)
    return np.where(s < 1.0, 2.0 * np.arcsin(np.minimum(s, 1.0)) + STAR_SLACK_RAD, np.pi)


# --------------------------------------------------------------------------- learned conflicts
def learned_conflicts(built: Built, design, exact: bool = False) -> list:
    """The failures of a built network's least design as conflicts of the chains they involve, one
    per failure, in the order of the checks."""
    fail = failures(design, exact)
    binding = binding_airways(design)
    via_nodes = np.where((fail.nodes >= 0)[:, :, None], binding[np.maximum(fail.nodes, 0)], -1).reshape(-1, 4)
    airways = np.concatenate([fail.airways, via_nodes], axis=1)
    row, col = np.nonzero(airways >= 0)
    e = airways[row, col]
    count = np.fromiter((len(c) for c in built.airway_chains), dtype=np.int64, count=len(built.airway_chains))
    flat = np.fromiter((x for c in built.airway_chains for x in c), dtype=np.int64, count=int(count.sum()))
    q, pos = ranges((np.cumsum(count) - count)[e], count[e])
    if not len(q):
        return []
    row, chain = np.unique(np.stack([row[q], flat[pos]], axis=1), axis=0).T
    cut = np.flatnonzero(np.diff(row)) + 1
    return [Conflict(tuple(int(x) for x in cs), fail.rule[r[0]]) for r, cs in zip(np.split(row, cut), np.split(chain, cut))]
