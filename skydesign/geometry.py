"""Distances and shapes: vectorised segment distances, spatial candidate pairs, and the exact
clearance between the actual volumes (docs/model.md §3).

Volumes, all vertical prisms (footprint × altitude interval):

- a carriageway of a level airway: its side strip of the airway rectangle (width ``r_AW``, between the
  isolation strip and the curb), minus the disks of the two intersections (disks approximated by an
  *inscribed* polygon, which removes less, so every distance found is ≤ the true one), altitude
  ``z ± h_AW/2``;
- a vertical connector: the disk of radius ``D/2`` round its axis (a *circumscribed* polygon), altitude
  between the tops/bottoms of its two intersections;
- an intersection: the disk of radius ``r_IT`` (circumscribed polygon), altitude ``z ± h_IT/2``.

The distance between two prisms is exactly ``sqrt(d_2D(footprints)**2 + gap_z**2)``. Two volumes are
*foreign* unless they are the two carriageways of one airway (Proposition 1 covers those) or an
intersection and an airway that meets it; every foreign pair must be more than ``r_a`` apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely import STRtree

from skydesign.design import Design

#: Vertices of the polygons standing for circles (inscribed when cut out, circumscribed when standing
#: alone). With 128 vertices the radius error is at most r (1 - cos(pi/128)) = 0.03 % of r.
CIRCLE_VERTICES = 128


# --------------------------------------------------------------------------- distances on arrays
def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Euclidean distance between segments [p0, p1] and [q0, q1], row by row ((k, d) arrays).

    Clamped closest-point parameters (Ericson, Real-Time Collision Detection, §5.1.9), exact for
    parallel and degenerate segments.
    """
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    tiny = 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12 * np.maximum(a * e, tiny), np.clip((b * f - c * e) / np.maximum(denom, tiny), 0, 1), 0.0)
        t = np.where(e > tiny, (b * s + f) / np.maximum(e, tiny), 0.0)
        # t outside [0, 1]: clamp and recompute s for the clamped t
        s = np.where(t < 0, np.where(a > tiny, np.clip(-c / np.maximum(a, tiny), 0, 1), 0.0), s)
        s = np.where(t > 1, np.where(a > tiny, np.clip((b - c) / np.maximum(a, tiny), 0, 1), 0.0), s)
    t = np.clip(t, 0, 1)
    closest = (p0 + d1 * s[:, None]) - (q0 + d2 * t[:, None])
    return np.linalg.norm(closest, axis=1)


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments [a, b], row by row."""
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / denom, 0.0, 1.0)
    return np.linalg.norm(p - (a + ab * t[:, None]), axis=1)


def interval_gap(lo1: np.ndarray, hi1: np.ndarray, lo2: np.ndarray, hi2: np.ndarray) -> np.ndarray:
    """Gap between intervals [lo1, hi1] and [lo2, hi2] (0 where they overlap)."""
    return np.maximum(0.0, np.maximum(lo1 - hi2, lo2 - hi1))


def prism_clearance(d_2d: np.ndarray, gap_z: np.ndarray) -> np.ndarray:
    """Distance between two prisms from footprint distance and vertical gap."""
    return np.hypot(np.maximum(d_2d, 0.0), np.maximum(gap_z, 0.0))


# --------------------------------------------------------------------------- spatial candidates
def grown_box_pairs(lo_a: np.ndarray, hi_a: np.ndarray, grow_a: np.ndarray, lo_b: np.ndarray | None,
                    hi_b: np.ndarray | None, grow_b: np.ndarray | None, same: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) of 2-D boxes ``[lo_a - grow_a, hi_a + grow_a]``, ``[lo_b - grow_b, hi_b + grow_b]``
    that intersect (each box grown by its own margin: the per-axis gap of the boxes is at most
    ``grow_a_i + grow_b_j``). With ``same=True`` the two sets are one and each pair is given once (i < j);
    the boxes b are then not read (they may be None).

    Each element reaches only as far as it needs (its own radius), so one large radius does not make
    every query large: the candidates grow with the pairs that are near, not with the largest radius.
    """
    boxes_a = grown_boxes(lo_a, hi_a, grow_a)
    if same:
        i, j = STRtree(boxes_a).query(boxes_a)
        keep = i < j
        return i[keep].astype(np.int64), j[keep].astype(np.int64)
    if lo_b is None or hi_b is None or grow_b is None:
        raise ValueError("grown_box_pairs needs lo_b, hi_b and grow_b unless same=True")
    i, j = STRtree(grown_boxes(lo_b, hi_b, grow_b)).query(boxes_a)
    return i.astype(np.int64), j.astype(np.int64)


def grown_boxes(lo: np.ndarray, hi: np.ndarray, grow: np.ndarray) -> np.ndarray:
    """The boxes ``[lo - grow, hi + grow]``, each grown by its own margin."""
    g = np.asarray(grow, dtype=float)[:, None]
    return shapely.box(*(lo - g).T, *(hi + g).T)


#: `grown_box_pair_pieces` aims at pieces of about this many candidate pairs.
PIECE_PAIRS = 1 << 19


def grown_box_pair_pieces(lo: np.ndarray, hi: np.ndarray, grow: np.ndarray, pairs: int | None = None):
    """`grown_box_pairs` of one set of boxes (``same=True``) in consecutive pieces (one at least), each
    of about ``pairs`` (default `PIECE_PAIRS`) candidate pairs: their concatenation is its answer, in
    its order.

    The tree is queried with runs of boxes in order, each run sized from the pairs per box of the last
    (at most four times longer than it), so that memory stays that of one piece however many pairs
    there are.
    """
    pairs = PIECE_PAIRS if pairs is None else pairs
    boxes = grown_boxes(lo, hi, grow)
    tree = STRtree(boxes)
    start, run = 0, max(1, min(1024, pairs))  # the first run: 1,024 boxes, or as many as the pairs wanted
    while True:
        stop = min(start + run, len(boxes))
        i, j = tree.query(boxes[start:stop])
        i = i + start
        keep = i < j
        yield i[keep].astype(np.int64), j[keep].astype(np.int64)
        if stop >= len(boxes):
            return
        run = int(min(4 * run, max(1.0, pairs / max(len(i) / (stop - start), 1.0))))
        start = stop


def distinct(values: np.ndarray) -> np.ndarray:
    """The distinct integers of ``values``, sorted: ``np.unique(values)`` by one sort (numpy 2.3 and later
    hash integers when unique is asked for nothing else, 50-100x slower from a million values on: 5 s
    for 4 M against 0.05 s)."""
    values = np.sort(np.asarray(values).ravel())
    return values[np.r_[True, values[1:] != values[:-1]]] if len(values) else values


def ranges(first: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(query, position) of the positions ``first[q] <= position < first[q] + count[q]`` of each query
    ``q``, by query then position (the rows of a CSR index, expanded)."""
    q = np.repeat(np.arange(len(count)), count)
    return q, np.arange(len(q)) + np.repeat(first - (np.cumsum(count) - count), count)


#: Nodes with more airways than this hold their level airways as a *star* in the pair searches
#: (`airway_stars`): the pairs of one star share its hub and are never formed.
STAR_DEGREE = 24

#: Widening of every star search (`star_hits`): angles by this many radians, radii by this relative
#: amount plus `STAR_SLACK_M`, so that rounding never drops a pair the exact filter would keep.
STAR_SLACK_RAD = 1e-9
STAR_SLACK_M = 1e-6
#: Stride between stars in `Stars.key` (more than an azimuth plus a window, 3π).
_KEY_STRIDE = 16.0


@dataclass(frozen=True)
class Stars:
    """The level airways at dense hubs, grouped by hub and sorted by azimuth (`airway_stars`).

    Star ``s`` is centred on node ``centre[s]``; its airways are ``member[start[s]:start[s + 1]]``
    at azimuths ``azimuth`` (rad in [-π, π], increasing within a star, seen from the hub) with
    horizontal lengths ``length_m``. ``owner[e]`` is the star holding airway ``e`` (-1: a *free*
    airway, searched by its bounding box as before).
    """

    centre: np.ndarray
    start: np.ndarray
    member: np.ndarray
    azimuth: np.ndarray
    length_m: np.ndarray
    owner: np.ndarray

    @property
    def size(self) -> np.ndarray:
        return np.diff(self.start)

    @cached_property
    def key(self) -> np.ndarray:
        """One increasing key over every star's members: ``star * _KEY_STRIDE + azimuth + π``."""
        return self.owner[self.member] * _KEY_STRIDE + (self.azimuth + np.pi)

    def boxes(self, lo: np.ndarray, hi: np.ndarray, grow: np.ndarray):
        """(lo, hi, grow) per star: the bounding box of its airways' boxes and their largest margin."""
        k = len(self.centre)
        s = self.owner[self.member]
        out_lo, out_hi, out_grow = np.full((k, 2), np.inf), np.full((k, 2), -np.inf), np.zeros(k)
        for axis in (0, 1):
            np.minimum.at(out_lo[:, axis], s, lo[self.member, axis])
            np.maximum.at(out_hi[:, axis], s, hi[self.member, axis])
        np.maximum.at(out_grow, s, grow[self.member])
        return out_lo, out_hi, out_grow


def airway_stars(network) -> Stars:
    """The stars of a network: each level airway with an end of more than `STAR_DEGREE` airways
    belongs to the star of that end (of its end with more airways, the first on a tie)."""
    return stars_of(network.xyz[:, :2], network.edges, network.degree, ~network.vertical)


def stars_of(xy: np.ndarray, edges: np.ndarray, degree: np.ndarray, level: np.ndarray) -> Stars:
    """`airway_stars` on arrays: node positions ``xy`` (n, 2), airways ``edges`` (m, 2), each node's
    number of airways ``degree`` and which airways are ``level`` (only those join a star)."""
    a, b = edges[:, 0], edges[:, 1]
    to_b = degree[b] > degree[a]
    hub = np.where(to_b, b, a)
    vec = xy[np.where(to_b, a, b)] - xy[hub]
    length = np.hypot(vec[:, 0], vec[:, 1])
    own = (degree[hub] > STAR_DEGREE) & level & (length > 0)
    centre = distinct(hub[own])
    star_of = np.full(len(xy), -1, dtype=np.int64)
    star_of[centre] = np.arange(len(centre))
    owner = np.full(len(edges), -1, dtype=np.int64)
    owner[own] = star_of[hub[own]]
    azimuth = np.arctan2(vec[:, 1], vec[:, 0])
    sel = np.flatnonzero(own)
    member = sel[np.lexsort((azimuth[sel], owner[sel]))]
    start = np.zeros(len(centre) + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner[member], minlength=len(centre)), out=start[1:])
    return Stars(centre=centre, start=start, member=member, azimuth=azimuth[member], length_m=length[member], owner=owner)


def _star_ranges(stars: Stars, star: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray, hub_xy: np.ndarray,
                 dist: np.ndarray):
    """(query, first, last) ranges of member positions whose azimuth lies in each query's cone.

    The cone of a query is the set of directions from the hub that meet the stadium of points within
    ``radius`` of the segment ``[a, b]``. The stadium is the convex hull of the two disks of that
    radius round ``a`` and ``b``, so when the hub lies outside it the cone is the smallest arc holding
    the two disks' cones (half-angles ``asin(radius / |a - hub|)``), and spans less than π (a convex
    set not holding the apex lies in an open half-plane through it). A hub inside the stadium sees it
    in every direction: the whole star. ``dist`` is the hub's distance to each segment.
    """
    ra, rb = a - hub_xy, b - hub_xy
    rho_a, rho_b = np.hypot(ra[:, 0], ra[:, 1]), np.hypot(rb[:, 0], rb[:, 1])
    inside = dist <= radius
    safe = lambda rho: np.where(inside, 1.0, np.maximum(rho, radius))  # noqa: E731
    half_a = np.arcsin(np.clip(radius / safe(rho_a), 0.0, 1.0))
    half_b = np.arcsin(np.clip(radius / safe(rho_b), 0.0, 1.0))
    az_a = np.arctan2(ra[:, 1], ra[:, 0])
    delta = np.angle(np.exp(1j * (np.arctan2(rb[:, 1], rb[:, 0]) - az_a)))  # in (-π, π]
    lo = az_a + np.minimum(-half_a, delta - half_b) - STAR_SLACK_RAD
    span = np.maximum(half_a, delta + half_b) - np.minimum(-half_a, delta - half_b) + 2 * STAR_SLACK_RAD
    lo = np.mod(lo + np.pi, 2 * np.pi) - np.pi  # in [-π, π)
    hi = lo + span
    wraps = ~inside & (hi > np.pi)
    q = np.arange(len(star))
    ranges = [
        (q[inside], np.full(int(inside.sum()), -np.pi), np.full(int(inside.sum()), np.pi)),
        (q[~inside], lo[~inside], np.minimum(hi[~inside], np.pi)),
        (q[wraps], np.full(int(wraps.sum()), -np.pi), hi[wraps] - 2 * np.pi),
    ]
    qs = np.concatenate([r[0] for r in ranges])
    x = np.concatenate([r[1] for r in ranges])
    y = np.concatenate([r[2] for r in ranges])
    base = star[qs] * _KEY_STRIDE + np.pi
    return qs, np.searchsorted(stars.key, base + x, side="left"), np.searchsorted(stars.key, base + y, side="right")


def star_hits(stars: Stars, star: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray,
              node_xy: np.ndarray, skip=None) -> tuple[np.ndarray, np.ndarray]:
    """(query, airway) pairs: for each query ``q``, the airways of star ``star[q]`` whose centre lines
    may come within ``radius[q]`` of the segment ``[a[q], b[q]]`` (a point when ``a = b``); ``node_xy``
    the positions of the network's nodes.

    A superset of the airways within that distance: a star's airways are segments from its hub
    ``o``; one within ``radius`` of the segment meets the stadium of points that close to it, so its
    azimuth lies in the stadium's cone seen from ``o`` (`_star_ranges`) and its length is at least
    the distance from ``o`` to the stadium. Those two tests are all that is computed: O(log d) per
    query and O(1) per airway found, never the d (d - 1) / 2 pairs of a star of d airways. Angles
    are widened by `STAR_SLACK_RAD` and radii by `STAR_SLACK_M` (and 1e-9 relative) against rounding.
    ``skip`` (two arrays of member positions per query, or None) leaves out the positions
    ``skip[0][q] <= p < skip[1][q]`` (a `star_bundles` run the query belongs to).
    """
    if not len(star):
        e = np.zeros(0, dtype=np.int64)
        return e, e
    qs, first, last, least_m = star_ranges(stars, star, a, b, radius, node_xy)
    if skip is not None:  # each range less the skipped run: the part before it and the part after it
        s0, s1 = skip[0][qs], skip[1][qs]
        qs, least_m = np.concatenate([qs, qs]), np.concatenate([least_m, least_m])
        first, last = np.concatenate([first, np.maximum(first, s1)]), np.concatenate([np.minimum(last, s0), last])
    k, airway = star_range_members(stars, first, last, least_m)
    return qs[k], airway


def star_range_members(stars: Stars, first: np.ndarray, last: np.ndarray, least_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(range, airway): the members at positions ``first[k] <= p < last[k]`` at least ``least_m[k]``
    long, per range ``k`` (the rows of `star_ranges`)."""
    k, pos = ranges(first, np.maximum(last - first, 0))
    keep = stars.length_m[pos] >= least_m[k]
    return k[keep], stars.member[pos[keep]]


def star_ranges(stars: Stars, star: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray,
                node_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The searches of `star_hits` before they are expanded: ``(query, first, last, least_m)``, one row
    per range of member positions ``first <= p < last`` of star ``star[query]`` (a query has one to
    three), of which the members at least ``least_m`` long (the hub's distance to the query's stadium)
    are the airways `star_hits` gives for the query. Radii widened as in `star_hits`."""
    radius = np.asarray(radius, dtype=float) * (1.0 + 1e-9) + STAR_SLACK_M
    hub_xy = node_xy[stars.centre[star]]
    dist = point_segment_distance(hub_xy, a, b)
    qs, first, last = _star_ranges(stars, star, a, b, radius, hub_xy, dist)
    return qs, first, last, (dist - radius)[qs]


def _star_pair_members(stars: Stars, s1: np.ndarray, s2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(star, airway): for each pair of stars ``(s1, s2)``, the larger one with every airway of the
    smaller (the queries of `star_hits` between two stars)."""
    smaller = stars.size[s1] <= stars.size[s2]
    small, large = np.where(smaller, s1, s2), np.where(smaller, s2, s1)
    q, pos = ranges(stars.start[small], stars.size[small])
    return large[q], stars.member[pos]


def star_bundles(stars: Stars, close: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per member position ``p``, the run ``[first, end)`` of positions it belongs to: consecutive
    members of one star (not wrapping past its last) each ``close`` (a mask over positions) to the next."""
    q = len(stars.member)
    last = np.zeros(q, dtype=bool)
    last[stars.start[1:] - 1] = True
    link = close & ~last  # p joined to p + 1
    new = np.ones(q, dtype=bool)
    new[1:] = ~link[:-1]
    run = np.cumsum(new) - 1
    head = np.flatnonzero(new)
    end = np.append(head[1:], q)
    return head[run], end[run]


def azimuth_window_pairs(group: np.ndarray, azimuth: np.ndarray, window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (p, q), p < q, of items of one ``group`` (directions from one point) whose azimuths (rad,
    in [-π, π]) are at most ``window[p]`` or ``window[q]`` apart round the circle.

    The items are sorted by (group, azimuth) and each finds the ones within its own window on either
    side by binary search (wrapping past ±π): O(k log k) and O(1) per pair found, never every pair of a
    group unless the windows reach π.
    """
    k = len(group)
    if k == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e
    _, g = np.unique(group, return_inverse=True)
    order = np.lexsort((azimuth, g))
    g, az = g[order], azimuth[order] + np.pi
    win = np.minimum(np.asarray(window, dtype=float)[order], np.pi)
    count = np.bincount(g)
    first = (np.cumsum(count) - count)[g]
    d = count[g]
    at = np.arange(k)
    pos = at - first
    base = g * _KEY_STRIDE
    key = base + az
    ahead = np.minimum(np.searchsorted(key, key + win, side="right") - at - 1, d - 1 - pos)
    ahead += np.clip(np.searchsorted(key, base + az + win - 2 * np.pi, side="right") - first, 0, pos)
    behind = np.minimum(at - np.searchsorted(key, key - win, side="left"), pos)
    behind += np.clip(first + d - np.searchsorted(key, base + az - win + 2 * np.pi, side="left"), 0, d - 1 - pos)
    out_p, out_q = [], []
    for step, n in ((1, np.minimum(ahead, d - 1)), (-1, np.minimum(behind, d - 1))):
        p, offset = ranges(np.ones(k, dtype=np.int64), n)
        out_p.append(p)
        out_q.append(first[p] + (pos[p] + step * offset) % d[p])
    return distinct_pairs(order[np.concatenate(out_p)], order[np.concatenate(out_q)], k)


def distinct_pairs(p: np.ndarray, q: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The distinct unordered pairs of indices ``p[i], q[i]`` (each below ``n``) as ``(lo, hi)``, lo ≤ hi,
    sorted by (lo, hi): one sort of int64 keys (`distinct`; rows compared as records sort several times slower)."""
    n = np.int64(max(n, 1))
    key = distinct(np.minimum(p, q).astype(np.int64) * n + np.maximum(p, q))
    return key // n, key % n


def member_position(stars: Stars, network, star: np.ndarray, node: np.ndarray) -> np.ndarray:
    """Position of the airway from the hub of ``star`` to ``node`` among the star's members (-1: none)."""
    e = stars.member
    far = np.where(network.edges[e, 0] == stars.centre[stars.owner[e]], network.edges[e, 1], network.edges[e, 0])
    key = stars.owner[e] * np.int64(network.n_nodes) + far
    order = np.argsort(key, kind="stable")
    want = star * np.int64(network.n_nodes) + node
    at = np.minimum(np.searchsorted(key[order], want), len(key) - 1) if len(key) else np.zeros(len(want), dtype=np.int64)
    found = (len(key) > 0) & (key[order][at] == want) if len(key) else np.zeros(len(want), dtype=bool)
    return np.where(found, order[at], -1)


def _bundle_skip(stars: Stars, network, close: np.ndarray, star: np.ndarray, node: np.ndarray):
    """``skip`` of `star_hits` for the queries (``star[q]``, ``node[q]``): the run (`star_bundles` of
    ``close``) of the airway from the star's hub to ``node`` (none where ``node`` is -1 or no airway of
    the star ends there)."""
    head, end = star_bundles(stars, close)
    own = np.where(node >= 0, member_position(stars, network, star, np.maximum(node, 0)), -1)
    at = np.maximum(own, 0)
    return np.where(own >= 0, head[at], 0), np.where(own >= 0, end[at], 0)


def shares_node(edges: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Whether airways ``i`` and ``j`` (rows of ``edges``, pair by pair) share an end node."""
    ei, ej = edges[i], edges[j]
    return (ei[:, :1] == ej).any(axis=1) | (ei[:, 1:] == ej).any(axis=1)


def airway_pairs_near(network, grow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Airway pairs (i < j, sorted) that share no node and whose boxes, each grown by its own
    ``grow``, meet: a superset of the pairs sharing no node whose horizontal centre-line distance is at
    most ``grow_i + grow_j``.

    Free airways pair by their grown bounding boxes (an STRtree). A star (`airway_stars`) is one box
    (its airways' boxes, grown by their largest margin) against the free airways' and the other
    stars' boxes; each airway near a star box then finds its partners in the star by `star_hits`
    (for two stars, the airways of the smaller one in the larger). Two airways of one star share its
    hub and are never paired: at a hub of d airways this is O(d log d + k), k the pairs found, not
    the d (d - 1) / 2 pairs whose boxes all hold the hub.
    """
    a, b = network.xyz[network.edges[:, 0], :2], network.xyz[network.edges[:, 1], :2]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    stars = airway_stars(network)
    free = np.flatnonzero(stars.owner < 0)
    fi, fj = grown_box_pairs(lo[free], hi[free], grow[free], None, None, None, same=True)
    i_parts, j_parts = [free[fi]], [free[fj]]
    if len(stars.centre):
        s_lo, s_hi, s_grow = stars.boxes(lo, hi, grow)
        qs, qf = grown_box_pairs(s_lo, s_hi, s_grow, lo[free], hi[free], grow[free])
        s1, s2 = grown_box_pairs(s_lo, s_hi, s_grow, None, None, None, same=True)
        large, k = _star_pair_members(stars, s1, s2)
        star = np.concatenate([qs, large])
        other = np.concatenate([free[qf], k])
        q, e = star_hits(stars, star, a[other], b[other], s_grow[star] + grow[other], network.xyz[:, :2])
        i_parts.append(e)
        j_parts.append(other[q])
    i, j = np.concatenate(i_parts), np.concatenate(j_parts)
    keep = ~shares_node(network.edges, i, j)
    i, j = np.minimum(i[keep], j[keep]), np.maximum(i[keep], j[keep])
    order = np.lexsort((j, i))
    return i[order], j[order]


def node_airway_pairs_near(network, node_grow: np.ndarray, airway_grow: np.ndarray, bundled=None) -> tuple[np.ndarray, np.ndarray]:
    """(node, airway) pairs, the airway not ending at the node, sorted: a superset of those whose
    horizontal distance (node to centre line) is at most ``node_grow_v + airway_grow_e``.

    Free airways by grown bounding boxes (an STRtree); a node near a star's box finds the star's
    airways near it by `star_hits` (the star's own hub is skipped: every airway of the star ends there).
    ``bundled(stars)``, when given, is a mask over the stars' member positions (each linked to the
    next, `star_bundles`): the far end of a bundled airway is not paired with the airways of its run.
    """
    xy = network.xyz[:, :2]
    a, b = xy[network.edges[:, 0]], xy[network.edges[:, 1]]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    stars = airway_stars(network)
    free = np.flatnonzero(stars.owner < 0)
    v, e = grown_box_pairs(xy, xy, node_grow, lo[free], hi[free], airway_grow[free])
    nodes, airways = [v], [free[e]]
    if len(stars.centre):
        s_lo, s_hi, s_grow = stars.boxes(lo, hi, airway_grow)
        v, s = grown_box_pairs(xy, xy, node_grow, s_lo, s_hi, s_grow)
        keep = stars.centre[s] != v
        v, s = v[keep], s[keep]
        skip = None if bundled is None else _bundle_skip(stars, network, bundled(stars), s, v)
        q, e = star_hits(stars, s, xy[v], xy[v], node_grow[v] + s_grow[s], xy, skip)
        nodes.append(v[q])
        airways.append(e)
    v, e = np.concatenate(nodes), np.concatenate(airways)
    foreign = (network.edges[e, 0] != v) & (network.edges[e, 1] != v)
    v, e = v[foreign], e[foreign]
    order = np.lexsort((e, v))
    return v[order], e[order]


def centre_line_ends_2d(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """(m, 2) start and end of every airway's centre-line footprint (equal for vertical connectors)."""
    net = design.network
    return net.xyz[net.edges[:, 0], :2], net.xyz[net.edges[:, 1], :2]


def airway_z_range(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """Altitude interval of each airway's whole volume (vertical connectors: end to end)."""
    net = design.network
    z = net.xyz[net.edges, 2]
    lo, hi = z.min(axis=1), z.max(axis=1)
    level = ~net.vertical
    half = design.params.h_AW / 2.0
    return np.where(level, lo - half, lo), np.where(level, hi + half, hi)


# --------------------------------------------------------------------------- volumes
#: Angular step of the chords that stand for a circular arc where a disk is cut out of a strip. The
#: chords lie inside the disk, so the cut removes less than the disk and every distance found is ≤
#: the true one; the shortfall is at most the sagitta r (1 - cos(ARC_STEP_RAD / 2)) = 0.03 % of r.
ARC_STEP_RAD = 2 * np.pi / CIRCLE_VERTICES


@dataclass(frozen=True)
class Prisms:
    """The prisms of a design: footprints, altitude intervals, and what each one belongs to.

    Carriageways come first (the ``strips``, rows ``0 .. len(strips) - 1``, their footprint
    polygons in ``polygon``), then vertical connectors and intersections, which are upright
    cylinders: a disk of ``radius`` round ``centre_xy`` (radius 0 for carriageways). ``owner_airway``
    is the airway of a carriageway or connector (-1 for intersections); ``owner_node`` the node of an
    intersection (-1 otherwise); ``side`` 0/1 for the right/left carriageway of the airway's
    orientation (-1 otherwise).
    """

    strips: Strips
    polygon: np.ndarray
    centre_xy: np.ndarray
    radius: np.ndarray
    z_lo: np.ndarray
    z_hi: np.ndarray
    owner_airway: np.ndarray
    owner_node: np.ndarray
    side: np.ndarray

    @property
    def is_disk(self) -> np.ndarray:
        return self.radius > 0

    @cached_property
    def footprint(self) -> np.ndarray:
        """Footprint polygons of every volume (disks as circumscribed polygons), for maps and export."""
        out = self.polygon.copy()
        disk = self.is_disk
        out[disk] = _circle(self.centre_xy[disk], self.radius[disk], circumscribed=True)
        return out


def _circle(center_xy: np.ndarray, radius: np.ndarray, circumscribed: bool) -> np.ndarray:
    k = CIRCLE_VERTICES
    angles = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    scale = 1.0 / np.cos(np.pi / k) if circumscribed else 1.0
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    coords = center_xy[:, None, :] + (radius * scale)[:, None, None] * ring[None, :, :]
    coords = np.concatenate([coords, coords[:, :1]], axis=1)
    return shapely.polygons(coords)


def strip_frames(design: Design) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per airway: start and end points, unit direction and right-hand unit normal (2-D)."""
    net = design.network
    a = net.xyz[net.edges[:, 0], :2]
    b = net.xyz[net.edges[:, 1], :2]
    t = b - a
    t = t / np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
    return a, b, t, np.stack([t[:, 1], -t[:, 0]], axis=1)


def carriageway_rectangles(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """(m,) right and left carriageway rectangles of level airways (full length, before the cuts).

    Right/left are relative to the airway's orientation ``edges[e]``: the right carriageway carries
    the traffic from ``edges[e, 0]`` to ``edges[e, 1]`` (keep right).
    """
    a, b, _, right = strip_frames(design)
    inner = (design.r_IS / 2.0)[:, None]
    outer = (design.r_IS / 2.0 + design.r_AW)[:, None]
    out = []
    for sign in (1.0, -1.0):
        n = right * sign
        quad = np.stack([a + n * inner, b + n * inner, b + n * outer, a + n * outer, a + n * inner], axis=1)
        out.append(shapely.polygons(quad))
    return out[0], out[1]


def _arc_end(r: np.ndarray, n_in: np.ndarray,
             n_out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where a disk of radius r round an end of a strip {n_in ≤ n ≤ n_out} cuts it.

    Returns the polar angles (from the airway's axis) of the arc's ends, the number of chords, whether
    the disk reaches the strip at all, and whether the cut ends on the curb side before the end face.
    """
    cut = r > n_in
    safe_r = np.where(cut, r, 1.0)
    phi_lo = np.arcsin(np.clip(n_in / safe_r, 0.0, 1.0))
    phi_hi = np.arcsin(np.clip(n_out / safe_r, 0.0, 1.0))
    chords = np.where(cut, np.maximum(1, np.ceil((phi_hi - phi_lo) / ARC_STEP_RAD)), 0).astype(np.int64)
    corner = r < n_out
    return phi_lo, phi_hi, chords, cut, corner


def _end_points(phi_lo, phi_hi, chords, cut, corner, r, n_in, n_out, reverse: bool):
    """Local (s from the end face, n) points of one end of every strip, in ring order, and their counts.

    Arc points run from the isolation-strip side to the curb side; the corner (0, n_out) follows when
    the disk stops short of the curb. ``reverse`` gives them curb side first (the far end of the ring).
    """
    n_arc = chords + 1
    count = n_arc + corner
    owner, seq = ranges(np.zeros(len(count), dtype=np.int64), count)
    if reverse:
        seq = count[owner] - 1 - seq
    on_arc = seq < n_arc[owner]
    frac = seq / np.maximum(chords[owner], 1)
    phi = phi_lo[owner] + (phi_hi - phi_lo)[owner] * frac
    ro = r[owner]
    arc_cut = cut[owner]
    s = np.where(on_arc & arc_cut, ro * np.cos(phi), 0.0)
    n = np.where(on_arc, np.where(arc_cut, ro * np.sin(phi), n_in[owner]), n_out[owner])
    return owner, s, n, count


@dataclass(frozen=True)
class Strips:
    """Strips ``{0 ≤ s ≤ L, n_in ≤ n ≤ n_out}`` minus the disks of radius ``r_start``/``r_end`` round
    their two end points, each in its frame: ``start + s t + n normal`` ((k, 2) unit vectors)."""

    start: np.ndarray
    t: np.ndarray
    normal: np.ndarray
    n_in: np.ndarray
    n_out: np.ndarray
    length: np.ndarray
    r_start: np.ndarray
    r_end: np.ndarray

    def reach(self, r: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """How far along the strip a disk of radius r round an end reaches at this offset."""
        return np.sqrt(np.maximum(r * r - offset * offset, 0.0))

    @cached_property
    def empty(self) -> np.ndarray:
        """The two disks cover the strip (its widest row, at the curb, is covered)."""
        return self.reach(self.r_start, self.n_out) + self.reach(self.r_end, self.n_out) >= self.length

    @cached_property
    def regular(self) -> np.ndarray:
        """The two cuts do not meet inside the strip: one region bounded by two edges, end faces, arcs."""
        return self.reach(self.r_start, self.n_in) + self.reach(self.r_end, self.n_in) < self.length

    def polygons(self) -> np.ndarray:
        """Footprint polygons, built point by point (no boolean operations).

        Each end contributes its arc as chords of angular step at most ``ARC_STEP_RAD`` (inscribed,
        so the cut removes less than the disk: conservative). Where the two cuts meet inside the
        strip the footprint is computed by ``shapely.difference`` instead; empty where they cover it.
        """
        a, t, normal, n_in, n_out = self.start, self.t, self.normal, self.n_in, self.n_out
        b = a + t * self.length[:, None]
        k = len(a)
        o0, s0, m0, c0 = _end_points(*_arc_end(self.r_start, n_in, n_out), self.r_start, n_in, n_out, reverse=False)
        o1, s1, m1, c1 = _end_points(*_arc_end(self.r_end, n_in, n_out), self.r_end, n_in, n_out, reverse=True)
        x0 = a[o0] + t[o0] * s0[:, None] + normal[o0] * m0[:, None]
        x1 = b[o1] - t[o1] * s1[:, None] + normal[o1] * m1[:, None]
        total = c0 + c1
        offset = np.cumsum(total) - total
        coords = np.empty((int(total.sum()), 2))
        coords[offset[o0] + (np.arange(len(o0)) - (np.cumsum(c0) - c0)[o0])] = x0
        coords[offset[o1] + c0[o1] + (np.arange(len(o1)) - (np.cumsum(c1) - c1)[o1])] = x1
        out = shapely.polygons(shapely.linearrings(coords, indices=np.repeat(np.arange(k), total)))
        out[self.empty] = shapely.Polygon()
        meet = ~self.regular & ~self.empty
        if meet.any():
            idx = np.flatnonzero(meet)
            quad = np.stack([a[idx] + normal[idx] * n_in[idx, None], b[idx] + normal[idx] * n_in[idx, None],
                             b[idx] + normal[idx] * n_out[idx, None], a[idx] + normal[idx] * n_out[idx, None]], axis=1)
            holes = shapely.union(_circle(a[idx], self.r_start[idx], False), _circle(b[idx], self.r_end[idx], False))
            out[idx] = shapely.difference(shapely.polygons(quad), holes)
        return out

    def point_distance(self, p: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Exact distance from points p (q, 2) to regular strips k (q,): 0 inside, else to the nearest
        of the two edges, the two end faces and the two arcs (closed forms, no polygon)."""
        d = p - self.start[k]
        s = np.einsum("ij,ij->i", d, self.t[k])
        n = np.einsum("ij,ij->i", d, self.normal[k])
        n_in, n_out, length = self.n_in[k], self.n_out[k], self.length[k]
        r0, r1 = self.r_start[k], self.r_end[k]

        def along(s_lo, s_hi, at_n):  # edge n = at_n, s in [s_lo, s_hi]
            return np.hypot(s - np.clip(s, s_lo, s_hi), n - at_n)

        def across(at_s, n_lo):  # end face s = at_s, n in [n_lo, n_out] (absent when n_lo > n_out)
            dist = np.hypot(s - at_s, n - np.clip(n, n_lo, n_out))
            return np.where(n_lo <= n_out, dist, np.inf)

        def arc(x, r):  # the arc of the circle of radius r round the end, inside the strip
            lo = np.arcsin(np.clip(n_in / np.maximum(r, 1e-300), 0.0, 1.0))
            hi = np.arcsin(np.clip(n_out / np.maximum(r, 1e-300), 0.0, 1.0))
            psi = np.arctan2(n, x)
            on = (psi >= lo) & (psi <= hi)
            ends = np.minimum(np.hypot(x - r * np.cos(lo), n - r * np.sin(lo)),
                              np.hypot(x - r * np.cos(hi), n - r * np.sin(hi)))
            return np.where(r > n_in, np.where(on, np.abs(np.hypot(x, n) - r), ends), np.inf)

        best = np.minimum.reduce([
            along(self.reach(r0, n_in), length - self.reach(r1, n_in), n_in),
            along(self.reach(r0, n_out), length - self.reach(r1, n_out), n_out),
            across(0.0, np.maximum(n_in, r0)),
            across(length, np.maximum(n_in, r1)),
            arc(s, r0),
            arc(length - s, r1),
        ])
        inside = ((s >= 0) & (s <= length) & (n >= n_in) & (n <= n_out)
                  & (s * s + n * n >= r0 * r0) & ((length - s) ** 2 + n * n >= r1 * r1))
        return np.where(inside, 0.0, best)


def carriageway_strips(design: Design) -> Strips:
    """The right then the left carriageways of the level airways (``2 * n_level`` strips), the
    intersection disks cut out; ``carriageway_strips(d).polygons()`` are their footprints."""
    net = design.network
    a, b, t, right = strip_frames(design)
    level = np.flatnonzero(~net.vertical)
    n_in = design.r_IS / 2.0
    twice = lambda x: np.concatenate([x[level], x[level]])  # noqa: E731
    normal = np.concatenate([right[level], -right[level]])
    return Strips(twice(a), twice(t), normal, twice(n_in), twice(n_in + design.r_AW), twice(net.length_m),
                  twice(design.r_IT[net.edges[:, 0]]), twice(design.r_IT[net.edges[:, 1]]))


def volumes(design: Design) -> Prisms:
    """Every carriageway, vertical connector and intersection of a design as a prism."""
    net = design.network
    n = net.n_nodes
    level = np.flatnonzero(~net.vertical)
    vert = np.flatnonzero(net.vertical)
    xy = net.xyz[:, :2]
    z = net.xyz[:, 2]
    strips = carriageway_strips(design)
    k = len(strips.length)
    u = net.edges[level, 0]
    half = design.params.h_AW / 2
    polygon = [strips.polygons()]
    centre = [np.full((k, 2), np.nan)]
    radius = [np.zeros(k)]
    zlo = [np.tile(z[u] - half, 2)]
    zhi = [np.tile(z[u] + half, 2)]
    owner_e = [np.tile(level, 2)]
    owner_v = [np.full(k, -1)]
    side = [np.repeat([0, 1], len(level))]
    if len(vert):
        a, b = net.edges[vert, 0], net.edges[vert, 1]
        low = np.where(z[a] <= z[b], a, b)
        high = np.where(z[a] <= z[b], b, a)
        polygon.append(np.full(len(vert), None, dtype=object))
        centre.append(xy[a])
        radius.append(design.D[vert] / 2.0)
        zlo.append(z[low] + design.h_IT[low] / 2)
        zhi.append(z[high] - design.h_IT[high] / 2)
        owner_e.append(vert)
        owner_v.append(np.full(len(vert), -1))
        side.append(np.full(len(vert), -1))
    polygon.append(np.full(n, None, dtype=object))
    centre.append(xy)
    radius.append(design.r_IT.astype(float))
    zlo.append(z - design.h_IT / 2)
    zhi.append(z + design.h_IT / 2)
    owner_e.append(np.full(n, -1))
    owner_v.append(np.arange(n))
    side.append(np.full(n, -1))
    return Prisms(
        strips=strips,
        polygon=np.concatenate(polygon),
        centre_xy=np.concatenate(centre),
        radius=np.concatenate(radius),
        z_lo=np.concatenate(zlo),
        z_hi=np.concatenate(zhi),
        owner_airway=np.concatenate(owner_e).astype(np.int64),
        owner_node=np.concatenate(owner_v).astype(np.int64),
        side=np.concatenate(side).astype(np.int64),
    )


@dataclass(frozen=True)
class Clearances:
    """Exact clearances of the foreign volume pairs closer than the cut-off ``within``."""

    a: np.ndarray
    b: np.ndarray
    clearance: np.ndarray
    volumes: Prisms
    within: float


def _envelopes(vol: Prisms) -> np.ndarray:
    """(k, 4) bounding boxes of the footprints (empty footprints: NaN)."""
    box = np.full((len(vol.radius), 4), np.nan)
    disk = vol.is_disk
    c, r = vol.centre_xy[disk], vol.radius[disk]
    box[disk] = np.concatenate([c - r[:, None], c + r[:, None]], axis=1)
    strips = ~disk
    box[strips] = shapely.bounds(vol.polygon[strips])
    return box


def _foreign(vol: Prisms, net, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Pairs that must be apart: not one airway's two carriageways, not an airway and its end cylinder."""
    ea, eb = vol.owner_airway[i], vol.owner_airway[j]
    va, vb = vol.owner_node[i], vol.owner_node[j]
    same_airway = (ea >= 0) & (ea == eb)
    ends = net.edges
    touches_a = (vb >= 0) & (ea >= 0) & ((ends[np.maximum(ea, 0), 0] == vb) | (ends[np.maximum(ea, 0), 1] == vb))
    touches_b = (va >= 0) & (eb >= 0) & ((ends[np.maximum(eb, 0), 0] == va) | (ends[np.maximum(eb, 0), 1] == va))
    return ~(same_airway | touches_a | touches_b)


def footprint_distance(vol: Prisms, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """2-D distance between the footprints of volume pairs: exact where a disk is one of the two
    (closed forms), between the chord polygons for two carriageways (never more than the truth)."""
    di, dj = vol.is_disk[i], vol.is_disk[j]
    out = np.empty(len(i))
    both = di & dj
    gap = np.linalg.norm(vol.centre_xy[i[both]] - vol.centre_xy[j[both]], axis=1)
    out[both] = gap - vol.radius[i[both]] - vol.radius[j[both]]
    one = np.flatnonzero(di ^ dj)
    disk = np.where(di, i, j)[one]
    other = np.where(di, j, i)[one]
    regular = vol.strips.regular[other]  # closed form; strips whose cuts meet: their polygon
    d = np.empty(len(one))
    d[regular] = vol.strips.point_distance(vol.centre_xy[disk[regular]], other[regular])
    d[~regular] = shapely.distance(shapely.points(vol.centre_xy[disk[~regular]]), vol.polygon[other[~regular]])
    out[one] = d - vol.radius[disk]
    none = ~(di | dj)
    out[none] = shapely.distance(vol.polygon[i[none]], vol.polygon[j[none]])
    return np.maximum(out, 0.0)


#: At a star, the carriageways of each airway are measured against those of its next this many airways
#: counter-clockwise; the other pairs only where `_star_windows` cannot rule them out.
STAR_NEIGHBOURS = 4


def star_neighbour_pairs(stars: Stars, per_side: int):
    """(position, position) of each star airway with its next ``per_side`` counter-clockwise (every
    pair once), and per star the least azimuth span of ``per_side + 1`` consecutive gaps (inf where
    every pair is listed): a lower bound of the angle between two airways not listed."""
    q = len(stars.member)
    s = stars.owner[stars.member]
    first, d = stars.start[s], stars.size[s]
    pos = np.arange(q) - first
    a, b = [], []
    for o in range(1, per_side + 1):
        keep = (o < d) & ((2 * o < d) | ((2 * o == d) & (pos < o)))
        a.append(np.flatnonzero(keep))
        b.append((first + (pos + o) % d)[keep])
    span = np.full(len(stars.centre), np.inf)
    wide = 2 * per_side < d
    nxt = first + (pos + per_side + 1) % d
    gap = stars.azimuth[nxt] - stars.azimuth + np.where(pos + per_side + 1 >= d, 2 * np.pi, 0.0)
    np.minimum.at(span, s[wide], gap[wide])
    return np.concatenate(a), np.concatenate(b), span


def star_window_pairs(stars: Stars, sel: np.ndarray, window: np.ndarray, skip: int):
    """(position, position) of every pair of airways of the stars ``sel`` at most ``window[s]`` apart in
    azimuth, but for the ``skip`` next counter-clockwise of each (listed by `star_neighbour_pairs`)."""
    is_sel = np.zeros(len(stars.centre), dtype=bool)
    is_sel[sel] = True
    at = np.flatnonzero(is_sel[stars.owner[stars.member]])
    s = stars.owner[stars.member[at]]
    first, d = stars.start[s], stars.size[s]
    wide = np.minimum(window[s], np.pi) + STAR_SLACK_RAD
    end = stars.key[at] + wide  # members up to az + wide, then those past 2π
    ahead = np.searchsorted(stars.key, end, side="right") - at - 1
    ahead = np.minimum(ahead, stars.start[s + 1] - at - 1)
    wrap = np.searchsorted(stars.key, end - 2 * np.pi, side="right") - first
    count = np.minimum(ahead + np.maximum(wrap, 0), d - 1)
    count = np.minimum(np.where(window[s] >= np.pi, d - 1, count), d - 1 - skip) - skip  # listed either way
    count = np.maximum(count, 0)
    q, o = ranges(np.full(len(at), skip + 1, dtype=np.int64), count)
    p, fs, ds = at[q], first[q], d[q]
    b = fs + (p - fs + o) % ds
    return distinct_pairs(p, b, len(stars.member))


def _star_windows(stars: Stars, design: Design, within: float) -> np.ndarray:
    """Per star, the largest azimuth difference at which two of its airways' carriageways can be
    within ``within`` of each other (π or more: any).

    Outside its hub's cylinder a carriageway's footprint lies at least ``r' = r_IT cos(ARC_STEP_RAD / 2)``
    from the hub (the cut is by inscribed chords) and within ``w`` of its centre line, on the far side of
    the hub (``s >= 0``): at azimuths within ``β = asin(w / r')`` of the airway's. Two airways ``θ``
    apart have footprints in sectors ``α = θ - β_i - β_k`` apart, and two points at least ``r'`` from
    the hub whose azimuths differ by ``α <= π`` are at least ``2 r' sin(α / 2)`` apart. They can be
    within ``within`` only if ``θ <= 2 β_max + 2 asin(within / (2 r'))``.
    """
    r = design.r_IT[stars.centre] * np.cos(ARC_STEP_RAD / 2.0)
    w_max = np.zeros(len(stars.centre))
    np.maximum.at(w_max, stars.owner[stars.member], design.w[stars.member])
    safe = np.maximum(r, 1e-300)
    window = 2 * np.arcsin(np.clip(w_max / safe, 0.0, 1.0)) + 2 * np.arcsin(np.clip(within / (2 * safe), 0.0, 1.0))
    return np.where(r > 0, window, np.inf)


def _strips_of(vol: Prisms, n_airways: int) -> np.ndarray:
    """(m, 2) the volume indices of each level airway's right and left carriageways (-1: vertical)."""
    strip = np.flatnonzero(vol.side >= 0)
    out = np.full((n_airways, 2), -1, dtype=np.int64)
    out[vol.owner_airway[strip], vol.side[strip]] = strip
    return out


def _airway_strip_pairs(strips: np.ndarray, i: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The four carriageway pairs of each airway pair (i, k)."""
    a = np.concatenate([strips[i, x] for x in (0, 0, 1, 1)])
    b = np.concatenate([strips[k, y] for y in (0, 1, 0, 1)])
    return a, b


def _star_candidates(design: Design, vol: Prisms, box: np.ndarray, live: np.ndarray, stars: Stars, within: float,
                     failed: np.ndarray, strips: np.ndarray):
    """Volume pairs between a star's carriageways and the free volumes or another star's (`star_hits`).

    ``failed`` (a mask over member positions: the carriageways of the airway there and the next are
    within ``r_a``) links runs (`star_bundles`); the intersection at the far end of an airway of a run
    is not paired with the carriageways of the run: X fails in the run already. ``strips``: `_strips_of`.
    """
    net = design.network
    xy = net.xyz[:, :2]
    a, b = xy[net.edges[:, 0]], xy[net.edges[:, 1]]
    w = design.w
    s_lo, s_hi, s_w = stars.boxes(np.minimum(a, b), np.maximum(a, b), w)
    free = np.flatnonzero(live & ~_in_star(vol, stars))
    s, f = grown_box_pairs(s_lo, s_hi, s_w + within, box[free, :2], box[free, 2:], np.zeros(len(free)))
    f = free[f]
    e = vol.owner_airway[f]
    strip = ~vol.is_disk[f]
    qa = np.where(strip[:, None], a[np.maximum(e, 0)], vol.centre_xy[f])
    qb = np.where(strip[:, None], b[np.maximum(e, 0)], vol.centre_xy[f])
    reach = np.where(strip, w[np.maximum(e, 0)], vol.radius[f])
    skip = _bundle_skip(stars, net, failed, s, vol.owner_node[f])
    q, hit = star_hits(stars, s, qa, qb, reach + s_w[s] + within, xy, skip)
    out_a = [np.concatenate([f[q], f[q]])]
    out_b = [np.concatenate([strips[hit, 0], strips[hit, 1]])]
    s1, s2 = grown_box_pairs(s_lo, s_hi, s_w + within / 2.0, None, None, None, same=True)
    large, k = _star_pair_members(stars, s1, s2)
    q, hit = star_hits(stars, large, a[k], b[k], w[k] + s_w[large] + within, xy)
    pa, pb = _airway_strip_pairs(strips, hit, k[q])
    out_a.append(pa)
    out_b.append(pb)
    return np.concatenate(out_a), np.concatenate(out_b)


def _in_star(vol: Prisms, stars: Stars) -> np.ndarray:
    """Mask of the carriageways of star airways."""
    e = vol.owner_airway
    return (e >= 0) & (vol.side >= 0) & (stars.owner[np.maximum(e, 0)] >= 0)


def _measure(design: Design, vol: Prisms, live: np.ndarray, i: np.ndarray, j: np.ndarray, within: float):
    """(i, j, clearance) of the live foreign pairs among (i, j) closer than ``within``."""
    ok = (i >= 0) & (j >= 0)
    i, j = i[ok], j[ok]
    ok = live[i] & live[j]
    i, j = i[ok], j[ok]
    gap = interval_gap(vol.z_lo[i], vol.z_hi[i], vol.z_lo[j], vol.z_hi[j])
    keep = (gap <= within) & _foreign(vol, design.network, i, j)
    i, j, gap = i[keep], j[keep], gap[keep]
    d2 = footprint_distance(vol, i, j)
    keep = d2 <= within
    return i[keep], j[keep], prism_clearance(d2[keep], gap[keep])


def clearance_cutoff_m(params) -> float:
    """The default cut-off of `exact_clearances`: 2 r_a."""
    return 2.0 * params.r_a


def exact_clearances(design: Design, within: float | None = None) -> Clearances:
    """Exact distances between every foreign pair of volumes closer than ``within`` (default 2 r_a).

    Candidate pairs come from an STRtree of the footprints' bounding boxes, each grown by ``within``;
    pairs whose vertical gap alone exceeds ``within`` are dropped before any distance is computed.
    The carriageways of a star (`airway_stars`) are found by azimuth from its hub instead
    (`star_hits`); within one star, each airway's against its `STAR_NEIGHBOURS` next ones, and the
    other pairs that `_star_windows` cannot rule out, unless a listed pair of that star is already
    within ``r_a`` (X fails there: the hub is reported, and the rest of its pairs are not measured);
    nor are the intersections at the far ends of a run of airways whose carriageways are within
    ``r_a`` of the next one's (coincident airways) paired with the run's carriageways.
    """
    within = clearance_cutoff_m(design.params) if within is None else float(within)
    vol = volumes(design)
    out = list(clearance_pieces(design, vol, within))
    return Clearances(a=np.concatenate([o[0] for o in out]), b=np.concatenate([o[1] for o in out]),
                      clearance=np.concatenate([o[2] for o in out]), volumes=vol, within=within)


def clearance_pieces(design: Design, vol: Prisms, within: float):
    """The (a, b, clearance) of `exact_clearances` in consecutive pieces (one at least: their
    concatenation is its answer, in its order), the pairs of free volumes in pieces of about
    `PIECE_PAIRS` candidates (`grown_box_pair_pieces`); ``vol`` the design's `volumes`."""
    box = _envelopes(vol)
    live = ~(np.isnan(box[:, 0]) | (vol.z_hi < vol.z_lo))
    stars = airway_stars(design.network)
    plain = np.flatnonzero(live & ~_in_star(vol, stars))
    for qi, qj in grown_box_pair_pieces(box[plain, :2], box[plain, 2:], np.full(len(plain), within / 2.0)):
        yield _measure(design, vol, live, plain[qi], plain[qj], within)
    if not len(stars.centre):
        return
    strips = _strips_of(vol, design.network.n_airways)
    pa, pb, span = star_neighbour_pairs(stars, STAR_NEIGHBOURS)
    na, nb = _airway_strip_pairs(strips, stars.member[pa], stars.member[pb])
    listed = _measure(design, vol, live, na, nb, within)
    near = listed[2] <= design.params.r_a
    fails = np.zeros(len(stars.centre), dtype=bool)
    fails[stars.owner[vol.owner_airway[listed[0][near]]]] = True
    position = np.full(design.network.n_airways, -1, dtype=np.int64)
    position[stars.member] = np.arange(len(stars.member))
    x, y = position[vol.owner_airway[listed[0][near]]], position[vol.owner_airway[listed[1][near]]]
    failed = np.zeros(len(stars.member), dtype=bool)
    failed[np.minimum(x, y)[np.abs(x - y) == 1]] = True  # the pair (p, p + 1) is within r_a
    si, sj = _star_candidates(design, vol, box, live, stars, within, failed, strips)
    yield _measure(design, vol, live, si, sj, within)
    yield listed
    window = _star_windows(stars, design, within)
    open_ = np.flatnonzero((span <= window) & ~fails)
    if len(open_):
        wa, wb = star_window_pairs(stars, open_, window, STAR_NEIGHBOURS)
        yield _measure(design, vol, live, *_airway_strip_pairs(strips, stars.member[wa], stars.member[wb]), within)
