"""Exact tight sizing: per intersection, the least r_IT for which the exact clearance holds.

Propositions 2–3 are built from worst-case diagonals and so are conservative; the exact question is
the distance between the actual volumes (rule X). Near a node ``v`` the carriageways of its airways
are strips leaving the cylinder; the distance between two of them grows with ``r_IT_v`` (a larger
disk removes more), so the least radius is found by bisection, for every node at once:

    least r in [lo_v, r_paper_v] with  d(carriageway a, carriageway b) ≥ r_a + margin
    for every pair of carriageways of different airways at v (each cut to the half of its airway
    nearest v),

with ``lo_v`` the radius the non-distance rules need (T: the mouth fits, C4: r_t, V: connectors).
The result never exceeds the paper's radius and is then certified by the full exact check.

At each step only the pairs that can hold a node's least clearance are measured: the footprints of
two strips at a node lie in two cones round it, outside a disk, and the angle between the cones
bounds their distance from below (`_Cones.lower_bound`); a pair whose bound exceeds a distance
already found is skipped, which leaves every node's least clearance, and so every radius, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from skydesign.design import Design
from skydesign.geometry import ARC_STEP_RAD, Strips, distinct, strip_frames
from skydesign.network import TERMINATION
from skydesign.rules.added import level_ends, v_required, vertical_ends
from skydesign.rules.codes import RuleCode
from skydesign.rules.paper import level_pairs

#: Stop when every bracket is narrower than this (metres).
EXACT_RADIUS_TOL_M = 1e-5
#: ... or when the clearance at the upper end exceeds r_a + margin by less than this (metres).
GAP_TOL_M = 1e-7


def _local_pairs(design: Design):
    """(node, strip a, strip b) for the pairs of carriageways of two level airways at a node that
    `skydesign.rules.paper.level_pairs` lists (every pair up to `skydesign.rules.paper.ALL_PAIRS_DEGREE` airways, the
    angular neighbours at larger hubs: a pair missed here is still judged by the full exact check).

    Strips are indexed ``2 * half_edge + side`` over the half-edges.
    """
    net = design.network
    he = net.half_edges
    node, j, k, _ = level_pairs(net)
    m = net.n_airways
    key = he.node.astype(np.int64) * m + he.airway
    order = np.argsort(key, kind="stable")
    ha = order[np.searchsorted(key[order], node * m + j)]
    hb = order[np.searchsorted(key[order], node * m + k)]
    side_a = np.array([0, 0, 1, 1])
    side_b = np.array([0, 1, 0, 1])
    return (np.repeat(node, 4), (2 * ha[:, None] + side_a).ravel(), (2 * hb[:, None] + side_b).ravel())


def _half_strips(design: Design) -> Strips:
    """Per half-edge and side (index ``2 * half_edge + side``), the carriageway over the half of its
    airway nearest the node, from the node to the middle; no disk cut out yet (radii 0)."""
    net = design.network
    he = net.half_edges
    _, _, _, right = strip_frames(design)
    node_xy = net.xyz[he.node, :2]
    mid = (net.xyz[net.edges[:, 0], :2] + net.xyz[net.edges[:, 1], :2]) / 2
    t = mid[he.airway] - node_xy
    half_length = np.linalg.norm(t, axis=1)
    t = t / np.maximum(half_length, 1e-300)[:, None]
    normal = np.repeat(right[he.airway], 2, axis=0)
    normal[1::2] *= -1.0
    n_in = np.repeat(design.r_IS[he.airway] / 2.0, 2)
    n_out = n_in + np.repeat(design.r_AW[he.airway], 2)
    twice = lambda x: np.repeat(x, 2, axis=0)  # noqa: E731
    zero = np.zeros(2 * len(he.node))
    return Strips(twice(node_xy), twice(t), normal, n_in, n_out, twice(half_length), zero, zero)


def exact_radii(design: Design, paper_binding: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least exact r_IT per node (≤ the paper's ``design.r_IT``), with the binding rule per node."""
    net = design.network
    p = design.params
    n = net.n_nodes
    lo = np.zeros(n)
    lo_rule = np.full(n, RuleCode.T, dtype=object)
    node, airway = level_ends(net)
    np.maximum.at(lo, node, design.w[airway])
    turning = net.kind != TERMINATION
    c4 = np.where(turning, p.r_t + p.margin, 0.0)
    lo_rule[c4 > lo] = RuleCode.C4
    lo = np.maximum(lo, c4)
    vnode, vair, vlevel = vertical_ends(net)
    vreq = np.zeros(n)
    np.maximum.at(vreq, vnode, v_required(p.r_a, design.D[vair], vlevel) + np.where(vlevel, p.margin, 0.0))
    lo_rule[vreq > lo] = RuleCode.V
    lo = np.maximum(lo, vreq)
    hi = np.maximum(design.r_IT.copy(), lo)
    pn, pa, pb = _local_pairs(design)
    if not len(pn):
        return lo, lo_rule
    halves = _half_strips(design)
    strip_node = np.repeat(net.half_edges.node, 2)
    cone = _cones(halves)
    r_a_needed = p.r_a + p.margin

    def gap(r: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        """Per node: the least clearance of its carriageway pairs at radius r, less r_a + margin
        (+inf where a strip is covered); computed for ``nodes`` only (NaN elsewhere)."""
        want = np.zeros(n, dtype=bool)
        want[nodes] = True
        live = np.flatnonzero(want[pn])
        least = _least_distances(halves, r[strip_node], cone, pn[live], pa[live], pb[live], n)
        out = np.full(n, np.nan)
        out[nodes] = least[nodes] - r_a_needed
        return out

    nodes = distinct(pn)
    g_lo = gap(lo, nodes)
    todo = np.zeros(n, dtype=bool)
    todo[nodes[g_lo[nodes] < 0]] = True
    low, high = lo.copy(), hi.copy()
    g_low = np.where(todo, g_lo, 0.0)
    g_high = np.zeros(n)
    g_high[todo] = gap(hi, np.flatnonzero(todo))[todo]
    _illinois(gap, low, high, g_low, g_high, todo & (g_high >= 0))
    return np.where(todo, high, lo), np.where(todo, RuleCode.X, lo_rule).astype(object)


@dataclass(frozen=True)
class _Cones:
    """Per strip, what bounds the directions of its footprint as seen from its node (its ``start``):
    the axis azimuth, which way its normal turns (+1 counter-clockwise), the least polar angle in
    its own frame and a slack for rounding (metres)."""

    halves: Strips
    azimuth: np.ndarray
    turn: np.ndarray
    psi_min: np.ndarray
    slack: np.ndarray

    def lower_bound(self, r: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A lower bound (>= 0) of the distance between the footprints of strips a and b (same node),
        their disks of radius ``r`` (per strip) cut out as `Strips.polygons` cuts them, and the angle
        between their cones (radians, negative where they overlap).

        Every point of a footprint is at least ``rho = max(n_in, r cos(ARC_STEP_RAD / 2))`` from the
        node (the chords of the cut are that far from it) and, in the strip's frame, at a polar angle in
        ``[atan2(n_in, L), arcsin(min(1, n_out / rho))]``. Two points at least ``rho`` from the node whose
        directions are at least ``gamma`` apart are at least ``2 rho sin(gamma / 2)`` apart. Less a
        slack for rounding: a pair whose bound exceeds a distance found is never the least.
        """
        h = self.halves
        rho = np.maximum(h.n_in, r * np.cos(ARC_STEP_RAD / 2.0))
        psi_max = np.arcsin(np.minimum(1.0, h.n_out / np.maximum(rho, 1e-300)))
        centre = self.azimuth + self.turn * (self.psi_min + psi_max) / 2.0
        half = (psi_max - self.psi_min) / 2.0
        apart = np.abs((centre[a] - centre[b] + np.pi) % (2.0 * np.pi) - np.pi)
        gamma = np.clip(apart - half[a] - half[b], 0.0, np.pi)
        bound = 2.0 * np.minimum(rho[a], rho[b]) * np.sin(gamma / 2.0)
        return np.maximum(bound * (1.0 - 1e-9) - self.slack[a] - self.slack[b], 0.0), apart - half[a] - half[b]


def _cones(halves: Strips) -> _Cones:
    """The `_Cones` of the half strips (they do not depend on the radius)."""
    t, normal = halves.t, halves.normal
    return _Cones(halves, np.arctan2(t[:, 1], t[:, 0]),
                  np.where(t[:, 0] * normal[:, 1] - t[:, 1] * normal[:, 0] >= 0, 1.0, -1.0),
                  np.arctan2(halves.n_in, halves.length),
                  1e-9 * (1.0 + np.abs(halves.start).max(axis=1) + halves.length + halves.n_out))


def _least_distances(halves: Strips, r: np.ndarray, cone: _Cones, pn: np.ndarray, pa: np.ndarray, pb: np.ndarray,
                     n: int) -> np.ndarray:
    """Per node, the least distance between the footprints of its strip pairs (pa, pb) with the
    disks of radius ``r`` (per strip) cut out (+inf where a strip is covered or the node has no pair).

    The same value as the least distance of every pair, computed for fewer: first the pair of least
    `_Cones.lower_bound` at each node (of most overlapping cones where several bounds are 0), then
    only the pairs whose bound is below the distance found. Footprints are built only for the strips
    of the pairs computed.
    """
    least = np.full(n, np.inf)
    if not len(pn):
        return least
    bound, angle = cone.lower_bound(r, pa, pb)
    key = np.where(bound > 0.0, bound, angle - 2.0 * np.pi)  # bound 0: the most overlapping cones first
    key_min = np.full(n, np.inf)
    np.fmin.at(key_min, pn, key)
    pick = np.full(n, -1)
    at_min = np.flatnonzero(key == key_min[pn])
    pick[pn[at_min]] = at_min
    first = pick[pick >= 0]
    polygons = np.full(len(r), None, dtype=object)
    built = np.zeros(len(r), dtype=bool)

    def distances(sel: np.ndarray) -> np.ndarray:
        a, b = pa[sel], pb[sel]
        need = np.zeros(len(r), dtype=bool)
        need[a] = True
        need[b] = True
        need = np.flatnonzero(need & ~built)
        built[need] = True
        if len(need):
            part = Strips(halves.start[need], halves.t[need], halves.normal[need], halves.n_in[need],
                          halves.n_out[need], halves.length[need], r[need], halves.r_end[need])
            polygons[need] = part.polygons()
        ga, gb = polygons[a], polygons[b]
        return np.where(shapely.is_empty(ga) | shapely.is_empty(gb), np.inf, shapely.distance(ga, gb))

    np.fmin.at(least, pn[first], distances(first))
    rest = np.ones(len(pn), dtype=bool)
    rest[first] = False
    rest &= bound < least[pn]
    sel = np.flatnonzero(rest)
    if len(sel):
        np.fmin.at(least, pn[sel], distances(sel))
    return least


def _illinois(gap, low, high, g_low, g_high, active: np.ndarray, max_steps: int = 100) -> None:
    """Shrink every active bracket [low, high] (gap < 0 at low, >= 0 at high) in place to the least
    radius with gap >= 0, within `EXACT_RADIUS_TOL_M`: regula falsi with the Illinois rule (the kept
    end's gap halved when one end stays twice), a bisection step every third step and where the gap is
    infinite. ``high`` always has gap >= 0 (the radius returned is never below the least one)."""
    last = np.zeros(len(low), dtype=np.int8)  # +1: high moved last, -1: low moved last
    f_low, f_high = g_low.copy(), g_high.copy()  # the gaps as regula falsi weighs them
    for step in range(max_steps):
        act = np.flatnonzero(active & (high - low > EXACT_RADIUS_TOL_M) & (g_high > GAP_TOL_M))
        if not len(act):
            return
        lo_, hi_, fl, fh = low[act], high[act], f_low[act], f_high[act]
        mid = (lo_ + hi_) / 2
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            falsi = hi_ - fh * (hi_ - lo_) / (fh - fl)
        use = np.isfinite(falsi) & np.isfinite(fh) & (step % 3 != 2)
        c = np.where(use, np.clip(falsi, lo_ + 1e-3 * EXACT_RADIUS_TOL_M, hi_ - 1e-3 * EXACT_RADIUS_TOL_M), mid)
        r = high.copy()
        r[act] = c
        gc = gap(r, act)[act]
        good = gc >= 0
        up, down = act[good], act[~good]
        f_low[up[last[up] == 1]] /= 2
        f_high[down[last[down] == -1]] /= 2
        high[up], g_high[up], f_high[up], last[up] = c[good], gc[good], gc[good], 1
        low[down], g_low[down], f_low[down], last[down] = c[~good], gc[~good], gc[~good], -1
