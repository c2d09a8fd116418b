"""Candidate airways: junction clusters merged into intersections, and each street between two of them
straightened into as few straight airways as the corridor allows.

Rules from the geometry (closed forms at the least isolation strip ``r_IS = r_a``):

- two intersections joined by a street need ``l > r_IT_u + r_IT_v + r_a`` (C1); at a right-angle
  crossing ``r_IT`` is P3's ``r_IT(90°)``, so junctions closer along the streets than
  ``merge_radius_m = 2 r_IT(90°) + r_a`` are merged into one intersection;
- an airway's centre line, outside its two intersection cylinders, stays within ``corridor_m`` of the
  street it replaces. Every cylinder is at least ``w = r_AW + r_a / 2`` wide (P3 and T), so the part of a
  straight piece farther than ``w`` from both its ends is what is tested.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, replace

import numpy as np
import shapely

from skydesign.params import Params
from skydesign.plan.streets import CLASS_WEIGHT, Streets
from skydesign.rules.paper import p3_required

#: Spacing of the points at which a straight piece is tested against the corridor, metres. The distance
#: to a line is 1-Lipschitz, so the test asks for ``corridor - SAMPLE_M / 2`` at the samples.
SAMPLE_M = 1.0
#: A straight piece is extended past this many failing vertices before the search from a vertex stops.
LOOKAHEAD_FAILURES = 3
#: Vertices whose pieces from one vertex are bounded at once (`max_deviation_m`).
ROW_BLOCK = 64
#: Slack of that bound, metres: far above the rounding of the sampled test's coordinates and distances.
ROUNDING_M = 1e-6


# --------------------------------------------------------------------------- closed forms
def least_w(params: Params) -> float:
    """Half-width ``w = r_AW + r_IS / 2`` at the least strip ``r_IS = r_a`` (+ margin), metres."""
    return params.r_AW + (params.r_a + params.margin) / 2.0


def connection_radius(params: Params, sin_half) -> np.ndarray:
    """Least ``r_IT`` of a connection of angle θ (``sin_half = sin(θ/2)``): P4's strip, then P3."""
    sin_half = np.maximum(np.asarray(sin_half, dtype=float), 1e-9)
    r_IS = np.maximum(params.r_a, params.r_a / sin_half) + params.margin
    w = params.r_AW + r_IS / 2.0
    D = np.hypot(params.h_AW, 2.0 * params.r_AW + r_IS)
    return p3_required(params.r_a, w, w, D, D, sin_half) + params.margin


def crossing_radius(params: Params, theta_rad: float = math.pi / 2) -> float:
    """Least ``r_IT`` where two airways of the least strip meet at ``theta_rad`` (P3)."""
    w = least_w(params)
    D = math.hypot(params.h_AW, 2.0 * w)
    return float(p3_required(params.r_a, w, w, D, D, math.sin(theta_rad / 2.0))) + params.margin


def merge_radius_m(params: Params) -> float:
    """Street distance below which two junctions are one intersection: ``2 r_IT(90°) + r_a`` (C1)."""
    return 2.0 * crossing_radius(params) + params.r_a


# --------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class Candidates:
    """Candidate intersections and chains (a street between two intersections, as straight pieces).

    Attributes
    ----------
    node_xy : (k, 2) intersection positions, metres (each at a street junction).
    node_street : (k,) the street node each intersection stands at.
    members : per intersection, the street junctions merged into it.
    forced : (k,) True for intersections that must be in the design (vertiports).
    vertiport : per intersection, the vertiport name ("" for none).
    ends : (c, 2) intersection indices at the two ends of each chain.
    raw : per chain, the street polyline from one end to the other, (p, 2) metres.
    vertices : per chain, the straightened polyline (its vertices are the airways' ends), (q, 2).
    street_nodes : per chain, the street node indices along it.
    rank : (c,) best highway rank on the chain; ``weight`` its class weight.
    name : per chain, the street names on it.
    length_m : (c,) straightened length.
    dropped : chains that cannot be built alone, with the reason: list of (street nodes, name, reason).
    """

    node_xy: np.ndarray
    node_street: np.ndarray
    members: tuple
    forced: np.ndarray
    vertiport: tuple
    ends: np.ndarray
    raw: tuple
    vertices: tuple
    street_nodes: tuple
    rank: np.ndarray
    name: tuple
    length_m: np.ndarray
    dropped: tuple
    merge_radius_m: float
    corridor_m: float

    @property
    def n_chains(self) -> int:
        return len(self.ends)

    @property
    def n_nodes(self) -> int:
        return len(self.node_xy)

    @property
    def weight(self) -> np.ndarray:
        return np.asarray(CLASS_WEIGHT)[np.minimum(self.rank, len(CLASS_WEIGHT) - 1)]

    def of_chains(self, index: np.ndarray) -> "Candidates":
        """The candidates with the chains ``index`` only, in that order (the intersections and the
        dropped streets as they are)."""
        def pick(items: tuple) -> tuple:
            return tuple(items[i] for i in index.tolist())

        return replace(self, ends=self.ends[index], raw=pick(self.raw), vertices=pick(self.vertices),
                       street_nodes=pick(self.street_nodes), rank=self.rank[index], name=pick(self.name),
                       length_m=self.length_m[index])


# --------------------------------------------------------------------------- clusters
def cluster_junctions(streets: Streets, forced: np.ndarray, radius_m: float, adj: list | None = None) -> tuple[np.ndarray, list]:
    """Merge junctions into intersections: each centre absorbs the unassigned junctions within
    ``radius_m`` along the streets. Centres are taken forced nodes first, then by best highway class
    and degree, so an intersection stands at the most important junction of its cluster.

    Returns ``label`` ((n,) intersection of each street node, -1 for non-junctions) and the centre
    street node of each intersection. ``adj``: the streets' `_adjacency`, if already made.
    """
    n = len(streets.xy)
    is_end = streets.junction | forced
    best = np.full(n, 99)
    np.minimum.at(best, streets.edges[:, 0], streets.rank)
    np.minimum.at(best, streets.edges[:, 1], streets.rank)
    degree = np.bincount(streets.edges.ravel(), minlength=n)
    forced_, best_, degree_ = forced.tolist(), best.tolist(), degree.tolist()
    order = sorted(np.flatnonzero(is_end).tolist(), key=lambda i: (not forced_[i], best_[i], -degree_[i], i))
    label = np.full(n, -1, dtype=np.int64)
    centres: list[int] = []
    adj = _adjacency(streets) if adj is None else adj
    for c in order:
        if label[c] >= 0:
            continue
        k = len(centres)
        centres.append(c)
        label[c] = k
        for node in _within(adj, c, radius_m):
            if label[node] < 0 and is_end[node] and not forced[node]:
                label[node] = k
    return label, centres


def _adjacency(streets: Streets) -> list[list[tuple[int, float]]]:
    length = np.linalg.norm(streets.xy[streets.edges[:, 1]] - streets.xy[streets.edges[:, 0]], axis=1)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(len(streets.xy))]
    for (a, b), d in zip(streets.edges.tolist(), length.tolist()):
        adj[a].append((b, d))
        adj[b].append((a, d))
    return adj


def _dijkstra(adj: list, source: int, cutoff: float, target: int | None = None) -> tuple[dict, dict]:
    """Street distance from ``source`` to every node within ``cutoff`` (to ``target`` only, if
    given), and each reached node's predecessor on its shortest path."""
    dist = {source: 0.0}
    prev = {}
    heap = [(0.0, source)]
    while heap:
        d, x = heapq.heappop(heap)
        if x == target:
            break
        if d > dist.get(x, math.inf):
            continue
        for y, w in adj[x]:
            nd = d + w
            if nd <= cutoff and nd < dist.get(y, math.inf):
                dist[y] = nd
                prev[y] = x
                heapq.heappush(heap, (nd, y))
    return dist, prev


def _within(adj: list, source: int, cutoff: float) -> dict:
    """Street distance from ``source`` to every node within ``cutoff``."""
    return _dijkstra(adj, source, cutoff)[0]


def _path_to(adj: list, source: int, target: int, cutoff: float) -> list:
    """Street nodes of the shortest path from ``source`` to ``target`` (within ``cutoff``), or []."""
    dist, prev = _dijkstra(adj, source, cutoff, target)
    if target not in dist:
        return []
    path = [target]
    while path[-1] != source:
        path.append(prev[path[-1]])
    return path[::-1]


def street_chains(streets: Streets, is_end: np.ndarray) -> list[list[int]]:
    """Street node sequences between end nodes (junctions and forced nodes), each street piece once."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(len(streets.xy))]  # (neighbour, street piece)
    for e, (a, b) in enumerate(streets.edges.tolist()):
        adj[a].append((b, e))
        adj[b].append((a, e))
    used = np.zeros(len(streets.edges), dtype=bool)
    chains = []
    for s in np.flatnonzero(is_end).tolist():
        for nxt, e in adj[s]:
            if used[e]:
                continue
            used[e] = True
            seq = [s, nxt]
            while not is_end[seq[-1]]:
                step = [(y, f) for y, f in adj[seq[-1]] if not used[f]]
                if not step:
                    break
                y, f = step[0]
                used[f] = True
                seq.append(y)
            if is_end[seq[-1]]:
                chains.append(seq)
    return chains


# --------------------------------------------------------------------------- straightening
def piece_row(points: np.ndarray, line, i: int, limit_m: float, exempt_m: float) -> list[tuple[int, float]]:
    """The straight pieces ``points[i] -> points[j]`` (j > i) that stay within the corridor, by j.

    A piece passes when every point of it farther than ``exempt_m`` from both its ends lies within
    ``limit_m`` of ``line`` (the polyline ``points``, so of the street); the piece to the next vertex
    always passes. The scan from ``i`` stops after `LOOKAHEAD_FAILURES` failing vertices in a row.
    Where the polyline from ``i`` to ``j`` stays within ``limit_m - ROUNDING_M`` of the line through
    its ends, the piece passes without sampling (`max_deviation_m`). Returns [(j, length_m)].
    """
    row = []
    failures = 0
    for j0 in range(i + 1, len(points), ROW_BLOCK):
        j1 = min(j0 + ROW_BLOCK, len(points))
        near = max_deviation_m(points, i, j0, j1) <= limit_m - ROUNDING_M
        for j in range(j0, j1):
            p, q = points[i], points[j]
            length = float(np.hypot(*(q - p)))
            if length <= 0:
                continue
            if j == i + 1 or near[j - j0] or _piece_within(line, p, q, length, limit_m, exempt_m):
                row.append((j, length))
                failures = 0
            else:
                failures += 1
                if failures >= LOOKAHEAD_FAILURES:
                    return row
    return row


def max_deviation_m(points: np.ndarray, i: int, j0: int, j1: int) -> np.ndarray:
    """(j1 - j0,) for each j, the largest distance of ``points[i + 1 : j]`` from the line through
    ``points[i]`` and ``points[j]`` (0 with no vertex between; inf where the two coincide).

    The polyline from ``i`` to ``j`` runs from one end of the piece to the other, so it passes every
    point of the piece at most this far off (the distance to a line is convex along a segment):
    a bound on the distance from the piece to the polyline.
    """
    d = points[j0:j1] - points[i]
    length = np.hypot(d[:, 0], d[:, 1])
    between = points[i + 1:j1 - 1] - points[i]
    cross = np.abs(between[None, :, 0] * d[:, None, 1] - between[None, :, 1] * d[:, None, 0])
    before = np.arange(i + 1, j1 - 1)[None, :] < np.arange(j0, j1)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        dev = np.where(before, cross, 0.0).max(axis=1, initial=0.0) / length
    return np.where(length > 0, dev, np.inf)


def _piece_within(line, p, q, length, limit, exempt_m) -> bool:
    if length <= 2 * exempt_m:
        return True
    t = np.linspace(exempt_m, length - exempt_m, max(2, int(math.ceil((length - 2 * exempt_m) / SAMPLE_M)) + 1)) / length
    pts = p[None, :] + t[:, None] * (q - p)[None, :]
    return bool(np.all(shapely.distance(shapely.points(pts), line) <= limit))


def straighten(points: np.ndarray, params: Params, corridor_m: float, end_radius_m: float | None = None) -> list[int] | None:
    """Fewest straight airways along a polyline within the corridor, each long enough for C1.

    Shortest path over states (previous vertex, vertex), one airway a step: a piece ``i -> j``
    (`piece_row`) followed by ``j -> l`` makes ``j`` a connection of angle θ at ``j``, whose least
    radius is `connection_radius`; the piece must be longer than the radii at its two ends plus
    ``r_a`` (C1). A state keeps its fewest airways, then its least radius at ``i``, then its least
    ``i``. The two ends of the polyline are taken at ``end_radius_m`` (default the least ``w``).
    The search goes by number of airways and stops at the first that reaches the end, so it tests
    only the pieces that leave the vertices reached with fewer airways: a polyline one piece
    covers costs one scan of its vertices. Returns the indices of the kept vertices, or None when
    no sequence passes.
    """
    k = len(points) - 1
    if k < 1:
        return None
    w = least_w(params)
    r_end = w if end_radius_m is None else end_radius_m
    if k == 1:  # one piece, which always passes (`piece_row`): kept when it holds its two ends (C1)
        length_m = float(np.hypot(*(points[1] - points[0])))
        return [0, 1] if length_m > 0 and length_m > r_end + r_end + params.r_a else None
    line = shapely.linestrings(points)
    limit = corridor_m - SAMPLE_M / 2.0
    rows: dict = {}

    def out_of(i: int) -> list:
        if i not in rows:
            rows[i] = piece_row(points, line, i, limit, w)
        return rows[i]

    length = {(0, j): d for j, d in out_of(0)}
    best: dict = {s: (1, r_end, None) for s in length}  # (i, j) -> (airways, radius at i, parent state)
    level = sorted(best, key=lambda s: (s[1], s[0]))
    while level:
        ends = [s for s in level if s[1] == k and length[s] > best[s][1] + r_end + params.r_a]
        if ends:
            return _kept(best, ends[0], k)
        level = _next_level(points, params, level, best, length, out_of, k)
    return None


def _next_level(points, params, level, best, length, out_of, k) -> list:
    """The states first reached with one airway more than ``level`` (sorted by vertex, then by the
    previous vertex, so that of equal candidates the least previous vertex is kept)."""
    reached: dict = {}
    for i, j in level:
        if j == k:
            continue
        cost, r_i, _ = best[(i, j)]
        length_ij = length[(i, j)]
        u1 = _unit(points[i] - points[j])
        for l, length_jl in out_of(j):
            if (j, l) in best and (j, l) not in reached:
                continue  # reached with fewer airways
            u2 = _unit(points[l] - points[j])
            r_j = float(connection_radius(params, np.linalg.norm(u1 - u2) / 2.0))
            if length_ij <= r_i + r_j + params.r_a:
                continue
            cand = (cost + 1, r_j, (i, j))
            if (j, l) not in reached or cand[:2] < best[(j, l)][:2]:
                best[(j, l)] = cand
                reached[(j, l)] = True
                length[(j, l)] = length_jl
    return sorted(reached, key=lambda s: (s[1], s[0]))


def _members(label: np.ndarray, k: int) -> tuple:
    """Per intersection ``0 .. k - 1``, the street nodes labelled with it (increasing): one sort, not a
    pass over the labels per intersection."""
    order = np.argsort(label, kind="stable")
    order = order[label[order] >= 0]
    cut = np.cumsum(np.bincount(label[order], minlength=k))[:-1]
    return tuple(tuple(m.tolist()) for m in np.split(order, cut)) if k else ()


def _kept(best: dict, final: tuple, k: int) -> list[int]:
    keep = [k]
    state = final
    while state is not None:
        keep.append(state[0])
        state = best[state][2]
    return keep[::-1]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.hypot(*v)), 1e-12)


# --------------------------------------------------------------------------- orchestrator
def candidates(streets: Streets, params: Params, corridor_m: float, forced_nodes=()) -> Candidates:
    """Merge junction clusters, find the streets between intersections and straighten each."""
    n = len(streets.xy)
    forced = np.zeros(n, dtype=bool)
    forced[list(forced_nodes)] = True
    radius = merge_radius_m(params)
    adj = _adjacency(streets)
    label, centres = cluster_junctions(streets, forced, radius, adj)
    chains = street_chains(streets, streets.junction | forced)
    rank_of: dict[tuple[int, int], int] = {}
    name_of: dict[tuple[int, int], str] = {}
    for e, (a, b) in enumerate(streets.edges.tolist()):
        key = (min(a, b), max(a, b))
        rank_of[key] = min(rank_of.get(key, 99), int(streets.rank[e]))
        if streets.names[e]:
            name_of.setdefault(key, streets.names[e])
    ends, raw, verts, nodes_of, ranks, names, lengths, dropped = [], [], [], [], [], [], [], []
    labels = label.tolist()
    paths: dict = {}  # (from, to) -> `_path_to`'s path: the chains at one junction share its search

    def path_to(source: int, target: int) -> list:
        if (source, target) not in paths:
            paths[source, target] = _path_to(adj, source, target, 2 * radius)
        return paths[source, target]

    for seq in chains:
        ca, cb = labels[seq[0]], labels[seq[-1]]
        keys = [(x, y) if x < y else (y, x) for x, y in zip(seq[:-1], seq[1:])]
        rank = min([rank_of.get(kk, 99) for kk in keys])
        street_names = list(dict.fromkeys(name_of[kk] for kk in keys if kk in name_of))
        name = "; ".join(street_names)
        if ca == cb:
            dropped.append((seq, name, "inside one merged intersection"))
            continue
        head = path_to(centres[ca], seq[0]) if centres[ca] != seq[0] else [seq[0]]
        tail = path_to(seq[-1], centres[cb]) if centres[cb] != seq[-1] else [seq[-1]]
        full = (head or [centres[ca], seq[0]])[:-1] + seq + (tail or [seq[-1], centres[cb]])[1:]
        full = [x for i, x in enumerate(full) if i == 0 or x != full[i - 1]]
        pts = streets.xy[full]
        keep = straighten(pts, params, corridor_m)
        if keep is None:
            dropped.append((seq, name, "too short between its intersections for two cylinders (C1), or it "
                                       "cannot be straightened within the corridor"))
            continue
        ends.append((ca, cb))
        raw.append(pts)
        verts.append(pts.copy() if len(keep) == len(pts) else pts[keep])  # keep is increasing: all of them is pts
        nodes_of.append(full)
        ranks.append(rank)
        names.append(name)
        d = verts[-1][1:] - verts[-1][:-1]  # the pieces' lengths as np.linalg.norm(axis=1) adds them, without its overhead
        lengths.append(float(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).sum()))
    k = len(centres)
    return Candidates(
        node_xy=streets.xy[centres] if k else np.zeros((0, 2)),
        node_street=np.asarray(centres, dtype=np.int64),
        members=_members(label, k),
        forced=forced[centres] if k else np.zeros(0, dtype=bool),
        vertiport=("",) * k,
        ends=np.asarray(ends, dtype=np.int64).reshape(-1, 2),
        raw=tuple(raw),
        vertices=tuple(verts),
        street_nodes=tuple(nodes_of),
        rank=np.asarray(ranks, dtype=np.int64),
        name=tuple(names),
        length_m=np.asarray(lengths),
        dropped=tuple(dropped),
        merge_radius_m=radius,
        corridor_m=corridor_m,
    )
