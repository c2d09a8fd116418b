"""Step 7, close points: the nodes of the split chains that are one place become one node.

`merge_close_points`: a bend closer than ``consolidate_tolerance_m`` to a node of another chain
becomes one node with it (coincident bends would be 0° forks); `snap_points_to_airways`: a node that
close to the middle of a foreign airway becomes a node of it (the far end of one carriageway beside
the other); `contract_short_airways`: the two ends of an airway shorter than ``min_airway_m``
between two non-terminal nodes become one intersection; the airways all this makes twice are one
(`merge_duplicate_airways`).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skydesign.geometry import Stars, ranges, star_range_members, star_ranges, stars_of
from skydesign.prepare.consolidate import labels_by_first
from skydesign.prepare.tolerances import SAME_POINT_M


def merge_close_points(xy_m: np.ndarray, is_bend: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Label of each node: a bend within ``tolerance_m`` of another node becomes one node with it.

    Two bends at one place (two streets that share their first metres) would be two airways at
    0°; a bend within an intersection's reach of a junction or of another street's bend is part of
    that intersection. Junction pairs are left to `consolidate_labels` (which keeps junctions apart
    unless a street joins them). Single linkage over the STRtree ``dwithin`` pairs of the bends.

    Returns
    -------
    (n,) labels 0 .. k-1 in order of each group's first node.
    """
    n = len(xy_m)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    points = shapely.points(xy_m)
    bends = np.flatnonzero(is_bend)
    k, j = shapely.STRtree(points).query(points[bends], predicate="dwithin", distance=max(tolerance_m, SAME_POINT_M))
    i = bends[k]
    _, labels = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    return labels_by_first(labels)


#: Nodes per STRtree query of `snap_points_to_airways`: bounds the candidate pairs held at once
#: (a node lying on thousands of coincident airways has thousands).
SNAP_CHUNK_NODES = 256

#: Pieces of one airway's middle at most (`_middle_pieces`): keeps their number linear in the
#: airways whatever their lengths (among airways of 1 m median length a 450 m one would be 450 pieces).
SNAP_MAX_PIECES = 8

#: The radii (fractions of the tolerance) at which `snap_points_to_airways` looks for airways, in
#: turn: a node with an airway within one is settled there, the others look farther.
SNAP_RUNGS = (1 / 2048, 1 / 64, 1 / 8, 1.0)

#: A star's range of more members than this is searched in order of airway index (`_StarOrder`)
#: for the first airway the node lies exactly on, not measured whole.
SNAP_SCAN_MEMBERS = 64

#: Airways of one range measured in order of index, at most, before the range is measured whole.
SNAP_ORDERED_TRIES = 256

#: A star's range of more members than this gives its members long enough to qualify from the
#: blocks of `_StarOrder` (`_StarOrder.members`), not from a pass over the range.
SNAP_BLOCK_MEMBERS = 64


def snap_points_to_airways(xy_m: np.ndarray, edges: np.ndarray, tolerance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes within ``tolerance_m`` of the middle of a foreign airway, to be made a node of it.

    A node that close to an airway it does not end lies inside that airway's intersection zone
    (C3 fails for every design): typically the far end of one carriageway a few metres beside the
    other, which leaves a fork of a fraction of a degree. The node is kept where it is and the
    airway is split there. Only the middle of an airway counts: the node's projection ``t`` along it
    is farther than ``tolerance_m`` from both ends, and the distance from the node to that
    projection is at most ``tolerance_m``. Each node takes the nearest such airway, the lowest
    index among equal distances.

    Candidates: the airways of a star (a node of more than `skydesign.geometry.STAR_DEGREE`
    airways, `skydesign.geometry.stars_of`) by azimuth from its hub (`skydesign.geometry.star_ranges`),
    the others from an STRtree of their middles cut into `_middle_pieces` (a whole airway's box,
    or a hub's, would hold every node round it). Each node looks within the radii of `SNAP_RUNGS`
    in turn and stops at the first that holds a qualifying airway: every airway nearer than that
    one is within it, so the nearest is found. A node on many airways of a star (coincident or
    collinear ones, which all lie at distance 0 from it, up to rounding) measures them in order of
    index and stops at the first that qualifies at distance 0 (`_Search.candidates`). The cost is
    O((n + p + c) log p) for n nodes, p ≤ 8 m pieces and c candidates measured, of the order of n
    for nodes in general position (41,000 at a hub of 10,000 airways, whose hub is never measured
    against its own star) and on coincident airways of a star (21,000 for 10,000 of them along one
    ray, 42,000 along a ray off the axes); many free airways or a star's airways near a node at distances above 0 (a fan of them at
    a fraction of a degree) are all measured at the least radius that holds one.

    Returns
    -------
    (node, airway, t): each node's nearest foreign airway and the position of its projection along
    it (0 at ``edges[airway, 0]``, 1 at the other end); one row per node at most, by node.
    """
    empty = np.zeros(0, dtype=np.int64)
    if not len(edges) or tolerance_m <= 0:
        return empty, empty, np.zeros(0)
    seg = _Segments(xy_m, edges, tolerance_m)
    stars = stars_of(xy_m, edges, np.bincount(edges.ravel(), minlength=len(xy_m)), np.ones(len(edges), dtype=bool))
    piece_airway, pieces = _middle_pieces(seg, np.flatnonzero(stars.owner < 0))
    search = _Search(seg, stars, piece_airway, shapely.STRtree(pieces), _star_boxes(seg, stars), _StarOrder.of(stars))
    pending = np.arange(len(xy_m))
    found = []
    for fraction in SNAP_RUNGS:
        radius_m = tolerance_m * fraction
        for lo in range(0, len(pending), SNAP_CHUNK_NODES):
            ids = pending[lo:lo + SNAP_CHUNK_NODES]
            found.append(_nearest_of_each(seg, *search.candidates(ids, radius_m), radius_m))
        pending = np.setdiff1d(pending, np.concatenate([f[0] for f in found]), assume_unique=True)
    node, airway, t = (np.concatenate(col) for col in zip(*found))
    order = np.argsort(node, kind="stable")
    return node[order], airway[order], t[order]


class _Segments:
    """The airways as segments ``p + t d`` (``length`` = |d|) beside the nodes ``xy_m``, and the
    ``margin_m`` that covers the rounding of a projection (the pieces are widened by it)."""

    def __init__(self, xy_m: np.ndarray, edges: np.ndarray, tolerance_m: float):
        self.xy_m, self.edges, self.tolerance_m = xy_m, edges, tolerance_m
        self.p = xy_m[edges[:, 0]]
        self.d = xy_m[edges[:, 1]] - self.p
        self.length = np.linalg.norm(self.d, axis=1)
        self.margin_m = SAME_POINT_M + 1e-9 * float(np.max(np.abs(xy_m)))

    def measure(self, node: np.ndarray, airway: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ok, t, dist)`` of each (node, airway) pair: ``ok`` where the airway is foreign to the node
        and the node's projection on its middle at most ``radius_m`` (≤ the tolerance) away; ``t`` the
        projection, ``dist`` the distance to it."""
        p, d, length = self.p[airway], self.d[airway], self.length[airway]
        t = np.einsum("ij,ij->i", self.xy_m[node] - p, d) / np.maximum(length, SAME_POINT_M) ** 2
        dist = np.linalg.norm(self.xy_m[node] - (p + t[:, None] * d), axis=1)
        ok = (self.edges[airway, 0] != node) & (self.edges[airway, 1] != node)
        ok &= (t * length > self.tolerance_m) & ((1 - t) * length > self.tolerance_m) & (dist <= radius_m)
        return ok, t, dist


def _middle_pieces(seg: _Segments, airways: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The middle of each of ``airways`` (farther than the tolerance from both ends, widened by the
    margin) cut into pieces no longer than the tolerance or the median length of ``airways``,
    whichever is larger (a piece's box no larger than a typical airway's), `SNAP_MAX_PIECES` at most.
    Cut by length, not by the extent across the nearer axis: a long airway a fraction of a degree
    off an axis has a thin box, but in a braid of such airways every node along it lies in that box
    (the snapping of `design`'s street read of a 0.5° fan of 30,000 streets: 22 s, now 8.5 s).

    Returns ``(airway, lines)``: the airway of each piece and the pieces as shapely segments.
    """
    inset_m = seg.tolerance_m - seg.margin_m
    keep = airways[seg.length[airways] > 2 * inset_m]
    if not len(keep):
        return keep, shapely.linestrings(np.zeros((0, 2, 2)))
    middle_m = seg.length[keep] - 2 * inset_m
    u = seg.d[keep] / seg.length[keep, None]
    piece_m = max(seg.tolerance_m, float(np.median(seg.length[airways])))
    count = np.clip(np.ceil(middle_m / piece_m), 1, SNAP_MAX_PIECES).astype(np.int64)
    row, k = ranges(np.zeros(len(keep), dtype=np.int64), count)
    step_m = (middle_m / count)[row]
    s0 = inset_m + k * step_m
    p, u = seg.p[keep][row], u[row]
    ends = np.stack([p + u * s0[:, None], p + u * (s0 + step_m)[:, None]], axis=1)
    return keep[row], shapely.linestrings(ends)


def _star_boxes(seg: _Segments, stars: Stars) -> shapely.STRtree:
    """An STRtree of the stars' bounding boxes (each the box of its airways)."""
    lo = np.minimum(seg.p, seg.p + seg.d)
    hi = np.maximum(seg.p, seg.p + seg.d)
    box_lo, box_hi, _ = stars.boxes(lo, hi, np.zeros(len(lo)))
    return shapely.STRtree(shapely.box(box_lo[:, 0], box_lo[:, 1], box_hi[:, 0], box_hi[:, 1]))


@dataclass(frozen=True, eq=False)
class _StarOrder:
    """The stars' members (positions ``0 .. M - 1`` of `skydesign.geometry.Stars.member`) arranged for
    `lowest` and `members`: a segment tree over the positions whose level ``l`` holds each block of
    ``2**l`` positions sorted by length, longest first (``key[l]``: block ``* M +`` rank of the length
    from the longest; ``airway[l]``: the members in that order), with the lowest airway index of each
    prefix (``lowest_airway[l]``)."""

    sorted_length_m: np.ndarray
    key: tuple
    airway: tuple
    lowest_airway: tuple
    position_of: np.ndarray

    @classmethod
    def of(cls, stars: Stars) -> _StarOrder:
        m = len(stars.member)
        by_length = np.argsort(stars.length_m, kind="stable")
        rank = np.empty(m, dtype=np.int64)
        rank[by_length] = m - 1 - np.arange(m)  # 0: the longest
        stride = int(stars.member.max()) + 1 if m else 1
        position_of = np.zeros(stride, dtype=np.int64)
        position_of[stars.member] = np.arange(m)
        keys, airways, lowest = [], [], []
        for level in range(m.bit_length() + 1):
            block = np.arange(m) >> level
            order = np.lexsort((rank, block))
            keys.append(block[order] * m + rank[order])
            airways.append(stars.member[order])
            # the prefix minima within each block: a block's values lie below all earlier blocks'
            shifted = stars.member[order] - block[order] * stride
            lowest.append(np.minimum.accumulate(shifted) + block[order] * stride)
        return cls(stars.length_m[by_length], tuple(keys), tuple(airways), tuple(lowest), position_of)

    def members(self, first: np.ndarray, last: np.ndarray, least_m: np.ndarray, stars: Stars) -> tuple[np.ndarray, np.ndarray]:
        """``(range, airway)``: per range ``k`` the members at positions ``first[k] <= p < last[k]`` at
        least ``least_m[k]`` long (those of `skydesign.geometry.star_range_members`, in another
        order). A range of more than `SNAP_BLOCK_MEMBERS` takes, in each of the O(log M) blocks that
        make it up, the longest members, a prefix of the block's order: O(log M) a range and O(1) a
        member given, not one per position (a node just beyond the reach of thousands of a star's
        short airways); a shorter one is measured whole."""
        long = last - first > SNAP_BLOCK_MEMBERS
        k, airway = star_range_members(stars, first[~long], last[~long], least_m[~long])
        k = np.flatnonzero(~long)[k]
        if not long.any():
            return k, airway
        q, airway_q = self._long_members(first[long], last[long], least_m[long])
        return np.concatenate([k, np.flatnonzero(long)[q]]), np.concatenate([airway, airway_q])

    def _blocks(self, first: np.ndarray, last: np.ndarray, least_m: np.ndarray):
        """Per level ``l`` and side of the tree walk, ``(l, q, start, count)``: the queries ``q`` that
        take a block at this level, where the block's order starts (``start``) and how many of its
        longest members are at least ``least_m[q]`` long (``count``); O(log M) blocks a query."""
        m = len(self.sorted_length_m)
        # members at least least_m long are those of length rank (from the longest) at most this
        most = m - 1 - np.searchsorted(self.sorted_length_m, least_m, side="left")
        lo, hi = np.array(first, dtype=np.int64), np.array(last, dtype=np.int64)
        for level, key in enumerate(self.key):
            left = (lo < hi) & (lo & 1 == 1) & (most >= 0)
            right = (lo < hi) & (hi & 1 == 1) & (most >= 0)
            for q, block in ((np.flatnonzero(left), lo), (np.flatnonzero(right), hi - 1)):
                start = block[q] << level
                yield level, q, start, np.searchsorted(key, block[q] * m + most[q], side="right") - start
            lo, hi = (lo + left) >> 1, (hi - right) >> 1

    def _long_members(self, first: np.ndarray, last: np.ndarray, least_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`members` through the blocks of the tree."""
        found: list[tuple[np.ndarray, np.ndarray]] = []
        for level, q, start, count in self._blocks(first, last, least_m):
            k, position = ranges(start, count)
            found.append((q[k], self.airway[level][position]))
        return np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found])

    def lowest(self, first: np.ndarray, last: np.ndarray, least_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(airway, position)``: per query the lowest-index member at positions ``first <= p < last``
        at least ``least_m`` long (-1, -1 where there is none); O(log M) each."""
        none = np.iinfo(np.int64).max
        best = np.full(len(first), none)
        for level, q, start, count in self._blocks(first, last, least_m):
            has = count > 0
            best[q[has]] = np.minimum(best[q[has]], self.lowest_airway[level][(start + count - 1)[has]])
        found = best < none
        airway = np.where(found, best, -1)
        return airway, np.where(found, self.position_of[np.where(found, best, 0)], -1)


@dataclass(frozen=True, eq=False)
class _Search:
    """Where `snap_points_to_airways` looks: the pieces of the free airways' middles in ``pieces``
    (of ``piece_airway``), and the airways of each star by azimuth (`skydesign.geometry.star_ranges`),
    a long range of them in order of index (``order``)."""

    seg: _Segments
    stars: Stars
    piece_airway: np.ndarray
    pieces: shapely.STRtree
    star_boxes: shapely.STRtree
    order: _StarOrder

    def candidates(self, ids: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(node, airway) pairs that hold each of the nodes ``ids``' nearest airway among those whose
        middles lie within ``radius_m`` (the lowest index among equal distances; a pair may repeat).

        Every such airway is a candidate, except where more than `SNAP_SCAN_MEMBERS` airways of a
        star pass within the margin of a node (in one range of azimuths): those are measured in
        order of index (`_on_airway`) until one qualifies at distance 0, which stands for the star
        (the others are farther or of a higher index); none among the first `SNAP_ORDERED_TRIES`:
        the star's airways near the node are given whole.
        """
        reach = radius_m + self.seg.margin_m
        x, y = self.seg.xy_m[ids, 0], self.seg.xy_m[ids, 1]
        boxes = shapely.box(x - reach, y - reach, x + reach, y + reach)
        node, piece = self.pieces.query(shapely.points(x, y), predicate="dwithin", distance=reach)
        q, star = self.star_boxes.query(boxes)
        foreign = ids[q] != self.stars.centre[star]  # a hub ends every airway of its star
        q, star = q[foreign], star[foreign]
        if not len(q):
            return ids[node], self.piece_airway[piece]
        k, first, last, least_m = self._star_ranges(star, ids[q], reach)
        k0, first0, last0, least0_m = self._star_ranges(star, ids[q], self.seg.margin_m)  # those it may lie on
        tied = (np.bincount(k0, minlength=len(q)) == 1)[k0] & (last0 - first0 > SNAP_SCAN_MEMBERS)
        on = self._on_airway(ids[q[k0[tied]]], first0[tied], last0[tied], least0_m[tied], radius_m) if tied.any() else k0[:0]
        settled = np.zeros(len(q), dtype=bool)
        settled[k0[tied][on >= 0]] = True
        whole = np.flatnonzero(~settled[k])
        r, airway = self.order.members(first[whole], last[whole], least_m[whole], self.stars)
        return (np.concatenate([ids[node], ids[q[k[whole][r]]], ids[q[k0[tied][on >= 0]]]]),
                np.concatenate([self.piece_airway[piece], airway, on[on >= 0]]))

    def _star_ranges(self, star: np.ndarray, node: np.ndarray, reach_m: float):
        """`skydesign.geometry.star_ranges` of each node in its star within ``reach_m``, the least
        length asking for the tolerance past the node: an airway from the hub whose middle holds the
        projection of a node ρ from the hub, within r of it, is longer than that projection
        (at least √(ρ² - r²)) by the tolerance, r the reach as `skydesign.geometry.star_ranges`
        widens it (ρ less its ``least_m``)."""
        xy = self.seg.xy_m[node]
        k, first, last, least_m = star_ranges(self.stars, star, xy, xy, np.full(len(node), reach_m), self.seg.xy_m)
        rho_m = np.linalg.norm(xy[k] - self.seg.xy_m[self.stars.centre[star[k]]], axis=1)
        wide_m = rho_m - least_m
        along_m = np.sqrt(np.maximum(rho_m ** 2 - wide_m ** 2, 0.0))
        return k, first, last, np.maximum(least_m, along_m - self.seg.margin_m) + self.seg.tolerance_m - self.seg.margin_m

    def _on_airway(self, node: np.ndarray, first: np.ndarray, last: np.ndarray, least_m: np.ndarray,
                   radius_m: float) -> np.ndarray:
        """Per star range, the lowest-index member at least ``least_m`` long whose middle holds the
        node at distance exactly 0 (-1: none, or more than `SNAP_ORDERED_TRIES` members measured).

        Each range is a frontier of sub-ranges, each with its lowest member (`_StarOrder.lowest`).
        A round measures every sub-range's lowest member that is below the lowest found so far and
        replaces the sub-range of each that does not qualify by the two sides of it; a range is
        done when none is left below its lowest found.
        """
        none = np.iinfo(np.int64).max
        best = np.full(len(node), none)
        measured = np.zeros(len(node), dtype=np.int64)
        owner = np.arange(len(node))
        lo, hi = first, last
        airway, pos = self.order.lowest(lo, hi, least_m)
        while True:
            live = (airway >= 0) & (airway < best[owner]) & (measured[owner] <= SNAP_ORDERED_TRIES)
            owner, lo, hi, airway, pos = owner[live], lo[live], hi[live], airway[live], pos[live]
            if not len(owner):
                break
            ok, _, dist = self.seg.measure(node[owner], airway, radius_m)
            hit = ok & (dist == 0.0)
            np.minimum.at(best, owner[hit], airway[hit])
            np.add.at(measured, owner, 1)
            miss = ~hit
            owner = np.concatenate([owner[miss], owner[miss]])
            lo, hi = np.concatenate([lo[miss], pos[miss] + 1]), np.concatenate([pos[miss], hi[miss]])
            airway, pos = self.order.lowest(lo, hi, least_m[owner])
        return np.where((best < none) & (measured <= SNAP_ORDERED_TRIES), best, -1)


def _nearest_of_each(seg: _Segments, node: np.ndarray, airway: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Of candidate (node, airway) pairs (a pair may repeat): each node's nearest airway that
    qualifies within ``radius_m``, the lowest index among equal distances, as ``(node, airway, t)``."""
    order = np.argsort(node, kind="stable")
    node, airway = node[order], airway[order]
    ok, t, dist = seg.measure(node, airway, radius_m)
    node, airway, t, dist = node[ok], airway[ok], t[ok], dist[ok]
    if not len(node):
        return node, airway, t
    start = np.flatnonzero(np.r_[True, node[1:] != node[:-1]])
    group = np.cumsum(np.r_[True, node[1:] != node[:-1]]) - 1
    nearest = dist == np.minimum.reduceat(dist, start)[group]
    lowest = np.minimum.reduceat(np.where(nearest, airway, len(seg.edges)), start)
    row = np.flatnonzero(nearest & (airway == lowest[group]))
    row = row[np.r_[True, node[row][1:] != node[row][:-1]]]
    return node[row], airway[row], t[row]


def contract_short_airways(xy_m: np.ndarray, edges: np.ndarray, min_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge the two ends of every airway shorter than ``min_length_m`` between two non-terminal nodes.

    Such an airway can never hold its two intersections (C1: each is at least the least radius of a
    straight connection, `least_lengths`), so its ends are one intersection. Shortest first; the
    merged node is at the centroid of the nodes it stands for and the airways at it are measured
    again, so a street of short blocks shrinks block by block, not into one point. An airway with a
    dead end (a node of one airway) is left to `clip_stubs`.

    The order is that of the key ``(length, a, b)``: an airway's length between its ends' current
    positions, ``a`` the end that moved last (the first of ``edges``' row while neither has moved),
    ``b`` the other; ``b`` is merged into ``a``. After a merge only the merged node's nearest short
    airway is queued (`_Contraction.nearest`), not each of its airways: the others' lengths do not
    change until one of their ends moves again, and the next one is looked for when the queued one
    is taken or has gone: in a pass over the node's airways, or at a node of more than
    `TREE_DEGREE` in its `_NearestTree`, whose search opens the few boxes near the nearest (at a
    hub of d short airways, not d heap entries per merge).

    Parameters
    ----------
    xy_m : (n, 2) node positions, metres.
    edges : (m, 2) node indices of the airways.
    min_length_m : shortest airway kept between two non-terminal nodes, metres (0: none merged).

    Returns
    -------
    (labels, xy_m): (n,) group of each node, 0 .. k-1 in order of first node; (k, 2) group positions.
    """
    state = _Contraction(xy_m, edges, min_length_m)
    state.run()
    roots = np.array([state.find(i) for i in range(len(state.pos))], dtype=np.int64)
    labels = labels_by_first(roots)
    out = np.zeros((int(labels.max(initial=-1)) + 1, 2))
    out[labels] = state.pos[roots]
    return labels, out


class _Contraction:
    """The state of `contract_short_airways`: groups (``parent``, a root per group, at ``pos`` with
    ``weight`` nodes), the airways between roots (``adj``, ``degree``), the merge after which each
    root last moved (``moved``, 0: never) and the queue of ``(length, a, b, kind, moved[a])``: kind 0
    an airway as given (valid while neither end has moved), kind 1 the nearest of ``a``'s airways
    after its last move."""

    def __init__(self, xy_m: np.ndarray, edges: np.ndarray, min_length_m: float):
        n = len(xy_m)
        self.min_length_m = min_length_m
        self.parent = list(range(n))
        self.pos = np.array(xy_m, dtype=float).reshape(n, 2)
        self.weight = np.ones(n)
        self.adj: list[set] = [set() for _ in range(n)]
        for p, q in edges:
            if p != q:
                self.adj[p].add(int(q))
                self.adj[q].add(int(p))
        self.degree = np.array([len(a) for a in self.adj], dtype=np.int64)
        self.moved = np.zeros(n, dtype=np.int64)
        self.merges = 0
        self.log: list[int] = []  # the node that moved at each merge
        self.trees: dict[int, _NearestTree] = {}
        heap = [(self.length(int(p), int(q)), int(p), int(q), 0, 0) for p, q in edges if p != q and min_length_m > 0]
        self.heap = [h for h in heap if h[0] < min_length_m]
        heapq.heapify(self.heap)

    def find(self, x: int) -> int:
        parent = self.parent
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def length(self, p: int, q: int) -> float:
        return float(np.hypot(*(self.pos[p] - self.pos[q])))

    def run(self) -> None:
        """Take the queue in order of key; merge where an entry is still an airway between two nodes
        of two airways or more, at the length it was queued with."""
        parent, moved, degree = self.parent, self.moved, self.degree
        while self.heap:
            d, a, b, kind, version = heapq.heappop(self.heap)
            if kind == 0:
                a, b = self.find(a), self.find(b)
                if a == b:
                    continue
                length_m = self.length(a, b)
                if abs(length_m - d) > 1e-9:
                    self.requeue(length_m, a, b)
                    continue
            elif parent[a] != a or moved[a] != version:
                continue  # a has moved again (its new nearest is queued) or is merged
            elif parent[b] != b or moved[b] >= moved[a] or degree[b] < 2:
                self.queue_nearest(a)  # b has moved or is a dead end: a's next nearest
                continue
            if d < self.min_length_m and degree[a] >= 2 and degree[b] >= 2:
                self.merge(a, b)

    def requeue(self, length_m: float, a: int, b: int) -> None:
        """Queue airway ``a``-``b`` again as ``(length_m, a, b)`` unless that entry is ``a``'s own
        (``a`` moved last: the airway is among ``a``'s nearest) or the airway is not short."""
        if length_m < self.min_length_m and self.moved[a] <= self.moved[b]:
            heapq.heappush(self.heap, (length_m, a, b, 0, 0))

    def merge(self, p: int, q: int) -> None:
        """``q`` into ``p``, at their centroid; ``p``'s nearest short airway queued, and the airways
        at ``p`` or ``q`` whose other end moved last queued as they stand (its nearest no more)."""
        pos, weight, adj = self.pos, self.weight, self.adj
        movers = [w for x in (p, q) for w in self.movers(x) if w != p and w != q]
        for w in movers:
            for x in (p, q):
                if w in adj[x] and self.moved[w] > self.moved[x]:
                    length_m = self.length(w, x)
                    if length_m < self.min_length_m:
                        heapq.heappush(self.heap, (length_m, w, x, 0, 0))
        pos[p] = (weight[p] * pos[p] + weight[q] * pos[q]) / (weight[p] + weight[q])
        weight[p] += weight[q]
        self.parent[q] = p
        joined = []
        for w in adj[q]:
            adj[w].discard(q)
            if w != p:
                adj[w].add(p)
                if w not in adj[p]:
                    adj[p].add(w)
                    joined.append(w)
            self.degree[w] = len(adj[w])
        adj[p].discard(q)
        adj[q] = set()
        self.degree[p], self.degree[q] = len(adj[p]), 0
        self.merges += 1
        self.moved[p] = self.merges
        self.log.append(p)
        self.regrow(p, q, joined + movers)
        self.queue_nearest(p)

    def movers(self, x: int) -> list[int]:
        """The nodes at ``x`` that moved after it did: from the merges since (or ``x``'s airways,
        where they are fewer)."""
        first = int(self.moved[x])
        since = self.log[first:] if len(self.log) - first <= self.degree[x] else self.adj[x]
        return [w for w in set(since) if self.parent[w] == w and self.moved[w] > self.moved[x] and w in self.adj[x]]

    def regrow(self, p: int, q: int, fresh: list[int]) -> None:
        """``p``'s `_NearestTree` after ``q`` merged into it: ``fresh`` (its airways' new or moved
        ends) added, or built from all its airways once it has more than `TREE_DEGREE`."""
        self.trees.pop(q, None)
        tree = self.trees.get(p)
        if self.degree[p] < TREE_DEGREE // 2:
            self.trees.pop(p, None)
        elif tree is not None:
            tree.add([w for w in fresh if w in self.adj[p]], self)
        elif self.degree[p] > TREE_DEGREE:
            self.trees[p] = _NearestTree(p, list(self.adj[p]), self)

    def valid(self, x: int, w: int, stamp: int) -> bool:
        """Whether node ``w``, put in ``x``'s tree after its move ``stamp``, is still one of ``x``'s
        nearest candidates (not moved since, not a dead end)."""
        return self.parent[w] == w and self.moved[w] == stamp and self.degree[w] >= 2 and stamp < self.moved[x]

    def queue_nearest(self, x: int) -> None:
        """Queue ``x``'s nearest airway shorter than the least, the lowest node among equal lengths,
        among those to nodes that have not moved since ``x`` did and are not dead ends."""
        found = self.nearest(x)
        if found is not None:
            heapq.heappush(self.heap, (found[0], x, found[1], 1, int(self.moved[x])))

    def nearest(self, x: int) -> tuple[float, int] | None:
        """``(length, node)`` of `queue_nearest`'s airway at ``x``, None where there is none."""
        if self.degree[x] < 2:
            return None
        if x in self.trees:
            return self.trees[x].nearest(self)
        ids = np.fromiter(self.adj[x], dtype=np.int64, count=len(self.adj[x]))
        ids = ids[(self.moved[ids] < self.moved[x]) & (self.degree[ids] >= 2)]
        d = self.pos[x] - self.pos[ids]
        length_m = np.hypot(d[:, 0], d[:, 1])
        short = length_m < self.min_length_m
        if not short.any():
            return None
        ids, length_m = ids[short], length_m[short]
        least = length_m.min()
        return float(least), int(ids[length_m == least].min())


#: A node of more airways than this keeps its airways' other ends in a `_NearestTree`.
TREE_DEGREE = 64

#: Points of one leaf of a `_NearestTree`.
TREE_LEAF = 16


class _NearestTree:
    """The other ends of node ``x``'s airways for `_Contraction.nearest`: those within twice the
    least length of ``x`` in a k-d tree (boxes, with a count of live points under each node, so
    that a search skips the merged and moved), the ones added since in ``extra``, the farther in
    ``far`` (looked at again once ``x`` has moved the least length from ``far_at``)."""

    def __init__(self, x: int, ends: list[int], state: _Contraction):
        self.x = x
        self.far: list[tuple[int, int]] = []
        self.far_at = state.pos[x].copy()
        self.build([(w, int(state.moved[w])) for w in ends], state)

    def build(self, points: list[tuple[int, int]], state: _Contraction) -> None:
        """The tree of ``points`` ``(node, stamp)`` still valid and near; the others to ``far``.

        Each tree node's points are a run of the arrays (``span``); a node of more than `TREE_LEAF`
        is halved at the median of its box's longer side; ``box`` is ``(x0, y0, x1, y1)``, ``live``
        the valid points under a node, ``kids`` and ``up`` the links."""
        reach_m = 2.0 * state.min_length_m
        near: list[tuple[int, int]] = []
        for w, stamp in points:
            if state.valid(self.x, w, stamp):
                (near if np.hypot(*(state.pos[w] - self.far_at)) < reach_m else self.far).append((w, stamp))
        self.extra: list[tuple[int, int]] = []
        ids = np.array([w for w, _ in near], dtype=np.int64)
        xy = state.pos[ids].reshape(-1, 2)
        order = np.arange(len(near))
        self.span: list[tuple[int, int]] = []
        self.box: list[tuple[float, ...]] = []
        self.kids: list[list[int]] = []
        self.up: list[int] = []
        todo = [(0, len(near), -1)]
        while todo:
            start, end, up = todo.pop()
            k = len(self.span)
            if up >= 0:
                self.kids[up].append(k)
            piece = xy[order[start:end]]
            lo, hi = (piece.min(axis=0), piece.max(axis=0)) if end > start else (np.zeros(2), np.zeros(2))
            self.span.append((start, end))
            self.box.append(tuple(float(v) for v in (*lo, *hi)))
            self.kids.append([])
            self.up.append(up)
            if end - start > TREE_LEAF:
                order[start:end] = order[start:end][np.argsort(piece[:, int(np.argmax(hi - lo))], kind="stable")]
                todo += [(start, (start + end) // 2, k), ((start + end) // 2, end, k)]
        self.ids = ids[order]
        self.stamp = np.array([s for _, s in near], dtype=np.int64)[order]
        self.alive = np.ones(len(near), dtype=np.bool_)
        self.leaf_of = np.zeros(len(near), dtype=np.int64)
        for k, (start, end) in enumerate(self.span):
            if not self.kids[k]:
                self.leaf_of[start:end] = k
        self.live = [end - start for start, end in self.span]

    def add(self, ends: list[int], state: _Contraction) -> None:
        """Ends new at ``x`` or moved (the near ones to ``extra``); the tree built again once
        ``extra`` holds many."""
        reach_m = 2.0 * state.min_length_m
        for w in ends:
            near = np.hypot(*(state.pos[w] - self.far_at)) < reach_m
            (self.extra if near else self.far).append((w, int(state.moved[w])))
        if len(self.extra) > TREE_LEAF + self.live[0] // 8:
            self.rebuild(state)

    def rebuild(self, state: _Contraction) -> None:
        kept = [(int(w), int(s)) for w, s in zip(self.ids[self.alive], self.stamp[self.alive])]
        self.build(kept + self.extra, state)

    def kill(self, i: int) -> None:
        self.alive[i] = False
        k = int(self.leaf_of[i])
        while k >= 0:
            self.live[k] -= 1
            k = self.up[k]

    def nearest(self, state: _Contraction) -> tuple[float, int] | None:
        """``(length, node)``: the nearest valid end shorter than the least, lowest node among ties."""
        x = self.x
        if np.hypot(*(state.pos[x] - self.far_at)) > state.min_length_m:
            self.far_at = state.pos[x].copy()
            far, self.far = self.far, []
            self.extra += far
            self.rebuild(state)
        best = (state.min_length_m, -1)
        for w, stamp in self.extra:
            if state.valid(x, w, stamp):
                best = min(best, (state.length(x, w), w))
        return self.search(state, best)

    def search(self, state: _Contraction, best: tuple[float, int]) -> tuple[float, int] | None:
        """Best first over the boxes; a box at least ``best``'s length away (beyond rounding) is left."""
        qx, qy = float(state.pos[self.x, 0]), float(state.pos[self.x, 1])
        live, kids, box = self.live, self.kids, self.box
        todo = [(0.0, 0)] if live and live[0] > 0 else []
        while todo:
            gap2, k = heapq.heappop(todo)
            if gap2 > (best[0] * (1 + 1e-12) + 1e-12) ** 2:
                break
            if not live[k]:
                continue
            if kids[k]:
                for c in kids[k]:
                    if live[c]:
                        x0, y0, x1, y1 = box[c]
                        dx = x0 - qx if qx < x0 else (qx - x1 if qx > x1 else 0.0)
                        dy = y0 - qy if qy < y0 else (qy - y1 if qy > y1 else 0.0)
                        heapq.heappush(todo, (dx * dx + dy * dy, c))
                continue
            best = self.leaf_best(state, k, best)
        return best if best[1] >= 0 else None

    def leaf_best(self, state: _Contraction, k: int, best: tuple[float, int]) -> tuple[float, int]:
        """``best`` or the nearest valid end of leaf ``k`` if nearer; the invalid met on the way
        killed."""
        start, end = self.span[k]
        rows = np.flatnonzero(self.alive[start:end]) + start
        d = state.pos[self.x] - state.pos[self.ids[rows]]
        length_m = np.hypot(d[:, 0], d[:, 1])
        for j in np.lexsort((self.ids[rows], length_m)).tolist():
            here = (float(length_m[j]), int(self.ids[rows[j]]))
            if here >= best:
                break
            if state.valid(self.x, here[1], int(self.stamp[rows[j]])):
                return here
            self.kill(int(rows[j]))
        return best


def merge_duplicate_airways(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One airway per pair of nodes; self-loops dropped.

    Parameters
    ----------
    edges : (m, 2) node labels of each airway piece.

    Returns
    -------
    (unique, of): ``unique`` (k, 2) node pairs, smaller label first, sorted; ``of`` (m,) the row
    of ``unique`` each piece became, -1 for a self-loop.
    """
    lo, hi = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    of = np.full(len(edges), -1, dtype=np.int64)
    live = np.flatnonzero(lo != hi)
    if not len(live):
        return np.zeros((0, 2), dtype=np.int64), of
    unique, inverse = np.unique(np.column_stack([lo[live], hi[live]]), axis=0, return_inverse=True)
    of[live] = inverse.ravel()
    return unique, of
