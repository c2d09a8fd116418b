"""P2 between near-parallel airways held as windows along a strip, not as pairs.

Airways that lie in one thin *strip* (an axis ``u``; every end within a band of width ``W`` across it)
are each an interval ``[s, t]`` of their projection on ``u``. Two of them whose intervals are at most
``g`` apart (overlapping: ``g <= 0``) have ends, or points at one abscissa, within
``sqrt(max(g, 0)² + W²)`` of each other, and no two points closer than ``g``. So P2 (``d <= r_a +
(D_i + D_j)/2`` fails) certainly fails for every pair of the strip that shares no node with
``g <= reach = sqrt((r_a + D_min - margin)² - W²)``: an interval graph over the airways sorted by
``s`` (each interval ``[s, t + reach]``), held as those arrays (`P2Strips`); only the pairs with
``reach < g <= r_a + D_max + margin`` are measured one by one (`border_pairs`), and no pair farther
apart than that can fail. A sub-degree fan of thousands of airways is one strip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skydesign.geometry import grown_box_pairs, ranges, shares_node

#: Airway directions (mod π) grouped into one strip's axis span at most this (rad).
GROUP_SPAN_RAD = math.radians(1.0)
#: A strip is at most this fraction of P2's least distance wide (wider ones are split).
WIDTH_FRACTION = 0.5
#: Strips of fewer airways are left to the pair searches.
MIN_STRIP_AIRWAYS = 32
#: Strips whose windows would hold fewer pairs than this per airway are left to the pair searches.
MIN_HELD_PER_AIRWAY = 16
#: Margin (m, and relative to the coordinates) against rounding in the bounds above.
MARGIN = 1e-6


@dataclass(frozen=True, eq=False)
class P2Strips:
    """Airways grouped in strips, each strip sorted by ``s`` (``members[start[k]:start[k + 1]]``).

    Attributes
    ----------
    members : (p,) airways of the strips.
    start : (k + 1,) first member of each strip.
    strip : (p,) strip of each member.
    s, t : (p,) each member's interval along its strip's axis (m).
    reach : (p,) its strip's ``reach``: every pair ``g <= reach`` apart fails P2 (m).
    border : (p,) its strip's ``r_a + D_max + margin``: no pair farther apart fails P2 (m).
    axis : (k, 2) unit axis of each strip.
    ends : (p, 2) each member's end nodes (those of the network it was built on).
    first_at_s : (p,) whether the member's first end is the one at ``s``.
    """

    members: np.ndarray
    start: np.ndarray
    strip: np.ndarray
    s: np.ndarray
    t: np.ndarray
    reach: np.ndarray
    border: np.ndarray
    axis: np.ndarray
    ends: np.ndarray
    first_at_s: np.ndarray

    @classmethod
    def empty(cls) -> "P2Strips":
        z = np.zeros(0, dtype=np.int64)
        return cls(z, np.zeros(1, dtype=np.int64), z, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0),
                   np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=bool))

    def __len__(self) -> int:
        return len(self.members)

    def positions(self, n_airways: int) -> np.ndarray:
        """(n_airways,) each airway's position among the members (-1: in no strip)."""
        out = np.full(n_airways, -1, dtype=np.int64)
        out[self.members] = np.arange(len(self))
        return out

    def window_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Every pair (positions p < q) the windows hold: ``s_q <= t_p + reach``, sharing no node."""
        return self.unshared_runs(np.arange(len(self)) + 1, self.find(self.strip, self.t + self.reach))

    def unshared_runs(self, first: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p, q): each position ``p`` with the positions ``q`` in ``[first_p, stop_p)`` sharing no node with it."""
        q, pos = ranges(first, np.maximum(stop - first, 0))
        keep = ~shares_node(self.ends, q, pos)
        return q[keep], pos[keep]

    def partners(self, p: int) -> np.ndarray:
        """The positions paired with position ``p`` by the windows."""
        k = int(self.strip[p])
        lo, hi = int(self.start[k]), int(self.start[k + 1])
        stop = lo + int(np.searchsorted(self.s[lo:hi], self.t[p] + self.reach[p], side="right"))
        q = np.arange(lo, stop)
        q = q[(self.t[q] + self.reach[q] >= self.s[p]) & (q != p)]
        return q[~shares_node(self.ends, q, np.full(len(q), p))]

    def find(self, strip: np.ndarray, value: np.ndarray) -> np.ndarray:
        """Per query, the first position of strip ``strip`` whose ``s`` exceeds ``value``."""
        out = np.zeros(len(strip), dtype=np.int64)
        order = np.argsort(strip, kind="stable")
        cut = np.flatnonzero(np.diff(strip[order])) + 1
        for run in np.split(order, cut) if len(order) else []:
            k = int(strip[run[0]])
            lo, hi = int(self.start[k]), int(self.start[k + 1])
            out[run] = lo + np.searchsorted(self.s[lo:hi], value[run], side="right")
        return out

    def holds(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Whether the windows hold each pair of positions (p, q) (-1: not a member)."""
        ok = (p >= 0) & (q >= 0)
        p, q = np.where(ok, p, 0), np.where(ok, q, 0)
        if not len(self):
            return np.zeros(len(p), dtype=bool)
        return (ok & (self.strip[p] == self.strip[q]) & (p != q) & (self.s[q] <= self.t[p] + self.reach[p])
                & (self.s[p] <= self.t[q] + self.reach[q]) & ~shares_node(self.ends, p, q))


def strips(xy: np.ndarray, edges: np.ndarray, eligible: np.ndarray, D: np.ndarray, r_a: float) -> P2Strips:
    """The strips of the ``eligible`` airways (``edges`` into ``xy``, widths ``D``): directions grouped
    (mod π, spans of `GROUP_SPAN_RAD`), each group cut across its mean axis into bands no wider than
    `WIDTH_FRACTION` of its least P2 distance; bands of `MIN_STRIP_AIRWAYS` airways or more are kept."""
    cand = np.flatnonzero(eligible)
    a, b = xy[edges[cand, 0]], xy[edges[cand, 1]]
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    cand, a, b, d = cand[length > 0], a[length > 0], b[length > 0], d[length > 0]
    if len(cand) < MIN_STRIP_AIRWAYS:
        return P2Strips.empty()
    theta = np.arctan2(d[:, 1], d[:, 0]) % math.pi
    order = np.argsort(theta, kind="stable")
    th = theta[order]
    gaps = np.r_[np.diff(th), th[0] + math.pi - th[-1]]
    cut = (int(np.argmax(gaps)) + 1) % len(th)  # start after the widest gap between directions
    order = np.r_[order[cut:], order[:cut]]
    th = np.r_[th[cut:], th[:cut] + math.pi]
    bands = []
    i = 0
    while i < len(order):
        stop = int(np.searchsorted(th, th[i] + GROUP_SPAN_RAD, side="right"))
        if stop - i >= MIN_STRIP_AIRWAYS:
            bands.extend(_bands(order[i:stop], float(th[i:stop].mean()), a, b, D[cand], r_a))
        i = stop
    if not bands:
        return P2Strips.empty()
    return _strips_of(bands, cand, a, b, edges, D, r_a)


def _bands(group: np.ndarray, theta: float, a: np.ndarray, b: np.ndarray, D: np.ndarray,
           r_a: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The group's airways cut into bands across the axis at ``theta``: (axis, members) each."""
    u = np.array([math.cos(theta), math.sin(theta)])
    normal = np.array([-u[1], u[0]])
    la, lb = a[group] @ normal, b[group] @ normal
    lo, hi = np.minimum(la, lb), np.maximum(la, lb)
    width = WIDTH_FRACTION * (r_a + float(D[group].min()))
    order = np.argsort(lo, kind="stable")
    out: list[tuple[np.ndarray, np.ndarray]] = []
    members: list[int] = []
    floor = -math.inf
    for k in order.tolist():
        if hi[k] - lo[k] > width:
            continue
        if hi[k] > floor + width:
            if len(members) >= MIN_STRIP_AIRWAYS:
                out.append((u, group[members]))
            members, floor = [], float(lo[k])
        members.append(k)
    if len(members) >= MIN_STRIP_AIRWAYS:
        out.append((u, group[members]))
    return out


def _strips_of(bands: list[tuple[np.ndarray, np.ndarray]], cand: np.ndarray, a: np.ndarray, b: np.ndarray, edges: np.ndarray, D: np.ndarray, r_a: float) -> P2Strips:
    """`P2Strips` of the bands (members as positions into ``cand``), each sorted by ``s``."""
    member_parts: list[np.ndarray] = []
    strip_parts: list[np.ndarray] = []
    s: list[np.ndarray] = []
    t: list[np.ndarray] = []
    reach: list[np.ndarray] = []
    border: list[np.ndarray] = []
    axis: list[np.ndarray] = []
    first_at_s: list[np.ndarray] = []
    for k, (u, m) in enumerate(bands):
        normal = np.array([-u[1], u[0]])
        sa, sb = _dot(a[m], u), _dot(b[m], u)  # elementwise: the ends at one node project alike
        lat = np.r_[_dot(a[m], normal), _dot(b[m], normal)]
        W = float(lat.max() - lat.min())
        scale = float(np.abs(np.r_[a[m].ravel(), b[m].ravel()]).max())
        margin = MARGIN * (1.0 + scale + r_a + float(D[cand[m]].max()))
        least = r_a + float(D[cand[m]].min()) - margin
        if least <= W:
            continue
        lo, hi = np.minimum(sa, sb), np.maximum(sa, sb)
        order = np.argsort(lo, kind="stable")
        window = math.sqrt(least * least - W * W)
        if _held_pairs(lo[order], hi[order] + window, edges[cand[m]]) < MIN_HELD_PER_AIRWAY * len(m):
            continue  # too few pairs held to pay for the windows (the airways of a hub's star all share it)
        member_parts.append(cand[m[order]])
        first_at_s.append((sa <= sb)[order])
        strip_parts.append(np.full(len(m), len(axis)))
        s.append(lo[order])
        t.append(hi[order])
        reach.append(np.full(len(m), window))
        border.append(np.full(len(m), r_a + float(D[cand[m]].max()) + margin))
        axis.append(u)
    if not member_parts:
        return P2Strips.empty()
    members = np.concatenate(member_parts)
    strip = np.concatenate(strip_parts)
    start = np.r_[0, np.cumsum(np.bincount(strip))]
    return P2Strips(members, start, strip, np.concatenate(s), np.concatenate(t), np.concatenate(reach), np.concatenate(border),
                  np.asarray(axis), edges[members], np.concatenate(first_at_s))


def _held_pairs(s: np.ndarray, reach_end: np.ndarray, ends: np.ndarray) -> int:
    """How many pairs of one strip's members (sorted by ``s``; ``reach_end`` each one's ``t + reach``)
    the windows would hold, near enough: the pairs whose intervals meet, less those of members at one
    node (whose intervals all hold it)."""
    stop = np.searchsorted(s, reach_end, side="right")
    meet = int(np.maximum(stop - np.arange(1, len(s) + 1), 0).sum())
    d = np.unique(ends.ravel(), return_counts=True)[1]
    return meet - int((d * (d - 1) // 2).sum())


def _dot(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Each row of ``p`` dotted with ``u``, element by element (the same value for equal rows)."""
    return p[:, 0] * u[0] + p[:, 1] * u[1]


def border_pairs(st: P2Strips) -> tuple[np.ndarray, np.ndarray]:
    """Airway pairs of one strip that the windows do not hold but that may fail P2: ``reach < g <= border``,
    sharing no node (each once)."""
    q, pos = st.unshared_runs(st.find(st.strip, st.t + st.reach), st.find(st.strip, st.t + st.border))
    return st.members[q], st.members[pos]


def strip_other_pairs(st: P2Strips, xy: np.ndarray, edges: np.ndarray, grow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Airway pairs of a strip's member and an airway outside that strip (in no strip, or a later one) that
    may fail P2: their gap along the strip's axis at most ``grow_e + grow_f`` (the P2 distance), sharing no
    node (each once). The strips' boxes (grown by their largest ``grow``) find the airways near each."""
    if not len(st):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    a, b = xy[edges[:, 0]], xy[edges[:, 1]]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    k = len(st.start) - 1
    s_lo = np.full((k, 2), np.inf)
    s_hi = np.full((k, 2), -np.inf)
    np.minimum.at(s_lo, st.strip, lo[st.members])
    np.maximum.at(s_hi, st.strip, hi[st.members])
    s_grow = np.zeros(k)
    np.maximum.at(s_grow, st.strip, grow[st.members])
    strip_of = np.full(len(edges), -1)
    strip_of[st.members] = st.strip
    sk, f = grown_box_pairs(s_lo, s_hi, s_grow, lo, hi, grow)
    keep = (strip_of[f] < 0) | (strip_of[f] > sk)
    sk, f = sk[keep], f[keep]
    u = st.axis[sk]
    pa, pb = np.einsum("ij,ij->i", a[f], u), np.einsum("ij,ij->i", b[f], u)
    f_lo, f_hi = np.minimum(pa, pb), np.maximum(pa, pb)
    reach = grow[f] + s_grow[sk]
    reach = reach + MARGIN * (1.0 + np.abs(f_lo) + np.abs(f_hi) + reach)
    first = st.start[sk]
    stop = st.find(sk, f_hi + reach)
    q, pos = ranges(first, stop - first)
    near = st.t[pos] >= f_lo[q] - reach[q]
    q, pos = q[near], pos[near]
    e, g = st.members[pos], f[q]
    keep = ~shares_node(edges, e, g)
    return e[keep], g[keep]


class HeldCopies:
    """The copies of each node of a view (nodes merged into one, `skydesign.plan.conflicts`) ordered so
    that, for one member ``q`` of the strips, the copies whose airway the windows hold with ``q`` are
    two runs: per view node, by (strip, end, key), the copies at their airway's ``s`` end keyed by
    ``t + reach`` and those at its ``t`` end by ``-s``. ``unheld`` gives the others without listing them.

    ``edges`` are the members' network (each copy the end of at most one member), ``of`` the view node
    of each of its nodes, ``n_view`` the view's nodes.
    """

    def __init__(self, st: P2Strips, edges: np.ndarray, of: np.ndarray, n_view: int):
        n, p = len(of), len(st)
        member = np.full(n, -1, dtype=np.int64)
        at_s = np.zeros(n, dtype=bool)
        other = np.full(n, -1, dtype=np.int64)
        far = np.full(n, -1, dtype=np.int64)
        for end in (0, 1):
            node = edges[st.members, end]
            member[node] = np.arange(p)
            at_s[node] = st.first_at_s if end == 0 else ~st.first_at_s
            other[node] = of[edges[st.members, 1 - end]]
            far[node] = edges[st.members, 1 - end]
        m = np.maximum(member, 0)
        self.st, self.of, self.n_view, self.member, self._other, self._far = st, of, n_view, member, other, far
        self.blocks = 2 * (len(st.start) - 1) + 2
        strip = np.where(member >= 0, st.strip[m], -1)
        block = of * self.blocks + (strip + 1) * 2 + np.where(at_s, 0, 1)
        value = np.where(member < 0, 0.0, np.where(at_s, st.t[m] + st.reach[m], -st.s[m]))
        self.order = np.lexsort((value, block))
        self.block, self.value = block[self.order], value[self.order]
        # per copy the bound its whole block shares: s (at s) or t + reach (at t)
        self.fixed = np.where(member < 0, 0.0, np.where(at_s, st.s[m], st.t[m] + st.reach[m]))[self.order]
        self.position = np.empty(n, dtype=np.int64)
        self.position[self.order] = np.arange(n)
        pair = np.where(member >= 0, of * n_view + other, -1)
        self.by_pair = np.argsort(pair, kind="stable")
        self.pair = pair[self.by_pair]

    def plain(self, node_grow: np.ndarray, airway_grow: np.ndarray) -> np.ndarray:
        """Per view node, the strip every copy of it is a member of where the windows hold each of them
        with each airway of that strip within ``node_grow + airway_grow`` of the node but those sharing
        a node with it (-1: none).

        Within ``G <= reach`` of an airway ``[s_e, t_e]`` a node's projection lies in
        ``[s_e - G, t_e + G]``, and a member interval ending there meets ``[s_e - reach, t_e + reach]``.
        """
        st = self.st
        m = np.maximum(self.member, 0)
        strip = np.where(self.member >= 0, st.strip[m], -1)
        lo = np.full(self.n_view, len(st.start))
        hi = np.full(self.n_view, -1)
        np.minimum.at(lo, self.of, strip)
        np.maximum.at(hi, self.of, strip)
        one = (lo == hi) & (lo >= 0)
        k = np.maximum(lo, 0)
        reach = np.zeros(len(st.start) - 1)
        np.maximum.at(reach, st.strip, airway_grow[st.members])
        scale = np.zeros(len(st.start) - 1)
        np.maximum.at(scale, st.strip, np.maximum(np.abs(st.s), np.abs(st.t)))
        window = st.reach[st.start[:-1]]
        G = node_grow + reach[k]
        one &= G + MARGIN * (1.0 + scale[k] + G) <= window[k]
        return np.where(one, lo, -1)

    def sharing(self, plain: np.ndarray, position: np.ndarray, view_edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(copy, airway): the copies at the nodes ``plain`` names a strip (`plain`) of a member whose
        other end is an end of one of the members of that strip (``position``: each view airway's
        position among the members, -1: none), the airway not ending at the copy's node."""
        st = self.st
        airways = np.flatnonzero(position >= 0)
        q = position[airways]
        out_c, out_e = [], []
        for end in (0, 1):
            lo, hi = self._copies_at(view_edges[airways, end])
            a, pos = ranges(lo, hi - lo)
            c = self.order[pos]
            f = self._far[c]
            v = self.of[np.maximum(f, 0)]
            e = airways[a]
            keep = ((self.member[c] >= 0) & (plain[v] >= 0) & (plain[v] == st.strip[q[a]])
                    & (view_edges[e, 0] != v) & (view_edges[e, 1] != v))
            out_c.append(f[keep])
            out_e.append(e[keep])
        return np.concatenate(out_c), np.concatenate(out_e)

    def other_end(self, copy: np.ndarray) -> np.ndarray:
        """The view node at the other end of each copy's member (-1: none)."""
        return self._other[copy]

    def unheld(self, v: np.ndarray, q: np.ndarray, q_ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(query, copy), by query: the copies of view node ``v`` whose member the windows do not hold
        with member ``q`` (-1: none) whose view end nodes are ``q_ends``."""
        st, B = self.st, self.blocks
        v_lo, v_hi = self._copies_at(v)
        live = (q >= 0) & (q_ends[:, 0] != v) & (q_ends[:, 1] != v)
        k = np.where(q >= 0, st.strip[np.maximum(q, 0)], 0)
        qm = np.maximum(q, 0)
        at_s = v * B + (k + 1) * 2
        f_lo = np.searchsorted(self.block, at_s, side="left")
        f_hi = np.searchsorted(self.block, at_s, side="right")
        b_hi = np.searchsorted(self.block, at_s + 1, side="right")
        bound = st.t[qm] + st.reach[qm]
        f_on = live & (f_hi > f_lo) & (self.fixed[np.minimum(f_lo, len(self.fixed) - 1)] <= bound)
        b_on = live & (b_hi > f_hi) & (st.s[qm] <= self.fixed[np.minimum(f_hi, len(self.fixed) - 1)])
        f_cut = np.where(f_on, self._first_at_least(f_lo, f_hi, st.s[qm]), f_hi)
        b_cut = np.where(b_on, self._first_at_least(f_hi, b_hi, -bound), b_hi)
        qs_parts: list[np.ndarray] = []
        pos_parts: list[np.ndarray] = []
        for lo, hi in ((v_lo, np.where(live, f_cut, v_hi)), (np.where(live, f_hi, v_hi), np.where(live, b_cut, v_hi)),
                       (np.where(live, b_hi, v_hi), v_hi)):
            a, b = ranges(lo, np.maximum(hi - lo, 0))
            qs_parts.append(a)
            pos_parts.append(b)
        for end in (0, 1):  # the held runs' copies that share a node with q are not held
            key = v * self.n_view + q_ends[:, end]
            lo = np.searchsorted(self.pair, key, side="left")
            hi = np.searchsorted(self.pair, key, side="right")
            a, b = ranges(lo, np.where(live, hi - lo, 0))
            at = self.position[self.by_pair[b]]
            keep = ((at >= f_cut[a]) & (at < f_hi[a])) | ((at >= b_cut[a]) & (at < b_hi[a]))
            if end == 1:  # once, where both of q's ends are the copy's other end
                keep &= q_ends[a, 0] != q_ends[a, 1]
            qs_parts.append(a[keep])
            pos_parts.append(at[keep])
        qs, pos = np.concatenate(qs_parts), np.concatenate(pos_parts)
        order = np.lexsort((pos, qs))
        return qs[order], self.order[pos[order]]

    def _copies_at(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per view node of ``v``, the range ``[lo, hi)`` of its copies in ``order``."""
        return (np.searchsorted(self.block, v * self.blocks, side="left"),
                np.searchsorted(self.block, (v + 1) * self.blocks, side="left"))

    def _first_at_least(self, lo: np.ndarray, hi: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Per query, the first position in ``[lo, hi)`` whose value is at least ``x`` (``hi``: none);
        the values are sorted within each range."""
        lo, hi = lo.copy(), hi.copy()
        while True:
            open_ = lo < hi
            if not open_.any():
                return lo
            mid = (lo + hi) // 2
            below = open_ & (self.value[np.minimum(mid, len(self.value) - 1)] < x)
            lo = np.where(below, mid + 1, lo)
            hi = np.where(open_ & ~below, mid, hi)
