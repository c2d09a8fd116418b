"""The soundness oracle: exact clearances of a design's volumes, computed without skydesign's geometry,
and random networks near their bounds to judge (used by the tests and by ``benchmarks/soundness.py``).

Each case is a random network (a hub of 3-8 airways, a chain, a jittered grid, or two levels joined by
vertical connectors, with airports below some nodes), random parameters ``r_a, r_AW, h_AW, r_t`` and
random radii near the bounds: the closed-form least design with every ``r_IS`` and ``r_IT`` multiplied
by a factor drawn in [0.97, 1.05] (per airway / node) and ``h_IT`` in [h_AW, 1.3 h_AW]. The design is
certified by the paper and the exact method; whenever one passes, the oracle below must find every two
volumes of different carriageways (and every foreign intersection) more than ``r_a`` apart (`judge`).

The oracle (`oracle_clearances`) shares no code with ``skydesign.geometry``: footprints are described
exactly (a carriageway is its strip of the airway rectangle minus the two intersection disks, a region
whose boundary is up to four segments and two circular arcs; intersections and vertical connectors are
disks) and the distance between two footprints is the least of closed-form distances between boundary
elements (segment-segment, segment-arc, arc-arc, with their intersections), or 0 when one footprint
holds a point of the other. The 3-D distance of two prisms is ``hypot(d_2D, vertical gap)``.
Nothing is polygonised, so the oracle is exact to floating point.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * np.pi
#: Slack of the "angle lies on the arc" test (radians): rounding of atan2 near an arc's ends.
ANGLE_EPS = 1e-12


# =========================================================================== 2-D primitives
def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def point_seg(p, a, b):
    """Distance from points p to segments [a, b] (broadcast over leading axes)."""
    ab = b - a
    den = _dot(ab, ab)
    t = np.where(den > 0, _dot(p - a, ab) / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p - (a + ab * t[..., None]), axis=-1)


def seg_seg(p1, q1, p2, q2):
    """Distance between 2-D segments: 0 when they cross, else the least endpoint-to-segment distance."""
    d1 = _cross(q2 - p2, p1 - p2)
    d2 = _cross(q2 - p2, q1 - p2)
    d3 = _cross(q1 - p1, p2 - p1)
    d4 = _cross(q1 - p1, q2 - p1)
    crossing = (d1 * d2 < 0) & (d3 * d4 < 0)
    d = np.minimum(np.minimum(point_seg(p1, p2, q2), point_seg(q1, p2, q2)),
                   np.minimum(point_seg(p2, p1, q1), point_seg(q2, p1, q1)))
    return np.where(crossing, 0.0, d)


def _on_arc(angle, start, span):
    return np.mod(angle - start, TWO_PI) <= span + ANGLE_EPS


def _arc_point(c, r, angle):
    return c + r[..., None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def point_arc(p, c, r, start, span):
    """Distance from points to circular arcs (centre c, radius r, angles [start, start + span])."""
    v = p - c
    rho = np.linalg.norm(v, axis=-1)
    on = _on_arc(np.arctan2(v[..., 1], v[..., 0]), start, span)
    ends = np.minimum(np.linalg.norm(p - _arc_point(c, r, start), axis=-1),
                      np.linalg.norm(p - _arc_point(c, r, start + span), axis=-1))
    return np.where(on, np.abs(rho - r), ends)


def seg_arc(p, q, c, r, start, span):
    """Distance between segments [p, q] and arcs: endpoints, the foot of the centre, crossings."""
    e0, e1 = _arc_point(c, r, start), _arc_point(c, r, start + span)
    d = np.minimum(np.minimum(point_arc(p, c, r, start, span), point_arc(q, c, r, start, span)),
                   np.minimum(point_seg(e0, p, q), point_seg(e1, p, q)))
    pq = q - p
    den = _dot(pq, pq)
    safe = np.where(den > 0, den, 1.0)
    t = np.clip(np.where(den > 0, _dot(c - p, pq) / safe, 0.0), 0.0, 1.0)
    foot = p + pq * t[..., None]
    fv = foot - c
    frho = np.linalg.norm(fv, axis=-1)
    ok = (frho >= r) & _on_arc(np.arctan2(fv[..., 1], fv[..., 0]), start, span)
    d = np.where(ok, np.minimum(d, frho - r), d)
    # crossings of the segment with the circle, on the arc: distance 0
    pc = p - c
    B = 2.0 * _dot(pq, pc)
    C = _dot(pc, pc) - r * r
    disc = B * B - 4.0 * den * C
    root = np.sqrt(np.maximum(disc, 0.0))
    for sgn in (-1.0, 1.0):
        tt = (-B + sgn * root) / (2.0 * safe)
        hit = p + pq * tt[..., None] - c
        cross = (den > 0) & (disc >= 0) & (tt >= 0) & (tt <= 1) & _on_arc(np.arctan2(hit[..., 1], hit[..., 0]), start, span)
        d = np.where(cross, 0.0, d)
    return d


def arc_arc(c1, r1, s1, w1, c2, r2, s2, w2):
    """Distance between two circular arcs: endpoints, the line of centres, crossings."""
    d = np.minimum(
        np.minimum(point_arc(_arc_point(c1, r1, s1), c2, r2, s2, w2), point_arc(_arc_point(c1, r1, s1 + w1), c2, r2, s2, w2)),
        np.minimum(point_arc(_arc_point(c2, r2, s2), c1, r1, s1, w1), point_arc(_arc_point(c2, r2, s2 + w2), c1, r1, s1, w1)),
    )
    v = c2 - c1
    dist = np.linalg.norm(v, axis=-1)
    u = v / np.where(dist > 0, dist, 1.0)[..., None]
    ang = np.arctan2(u[..., 1], u[..., 0])
    for s_a in (0.0, np.pi):
        for s_b in (0.0, np.pi):
            a1 = _arc_point(c1, r1, ang + s_a)
            a2 = _arc_point(c2, r2, ang + s_b)
            ok = (dist > 0) & _on_arc(ang + s_a, s1, w1) & _on_arc(ang + s_b, s2, w2)
            d = np.where(ok, np.minimum(d, np.linalg.norm(a1 - a2, axis=-1)), d)
    # crossings of the two circles, on both arcs: distance 0
    safe = np.where(dist > 0, dist, 1.0)
    a = (dist**2 + r1**2 - r2**2) / (2.0 * safe)
    h2 = r1**2 - a**2
    h = np.sqrt(np.maximum(h2, 0.0))
    mid = c1 + u * a[..., None]
    perp = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    for sgn in (-1.0, 1.0):
        x = mid + perp * (sgn * h)[..., None]
        g1, g2 = x - c1, x - c2
        hit = (dist > 0) & (h2 >= 0) & _on_arc(np.arctan2(g1[..., 1], g1[..., 0]), s1, w1) & _on_arc(np.arctan2(g2[..., 1], g2[..., 0]), s2, w2)
        d = np.where(hit, 0.0, d)
    return d


# =========================================================================== the volumes, exactly
@dataclass(frozen=True)
class OracleVolumes:
    """Every volume of a design, described exactly.

    ``kind`` 0 = carriageway region, 1 = disk (intersection or vertical connector). Regions carry their
    local frame (``origin``, unit ``t`` along the airway, unit ``n`` across, length ``L``, rows
    ``y_lo..y_hi`` across, end radii ``r_u``, ``r_v``) and their boundary: 4 segment slots
    ``seg_p, seg_q`` and 2 arc slots ``arc_c, arc_r, arc_start, arc_span`` (NaN = no element).
    Disks carry ``centre`` and ``radius``. ``airway`` / ``node`` say what each belongs to (-1 = none).
    """

    kind: np.ndarray
    z_lo: np.ndarray
    z_hi: np.ndarray
    airway: np.ndarray
    node: np.ndarray
    side: np.ndarray
    origin: np.ndarray
    t: np.ndarray
    n: np.ndarray
    L: np.ndarray
    y_lo: np.ndarray
    y_hi: np.ndarray
    r_u: np.ndarray
    r_v: np.ndarray
    seg_p: np.ndarray
    seg_q: np.ndarray
    arc_c: np.ndarray
    arc_r: np.ndarray
    arc_start: np.ndarray
    arc_span: np.ndarray
    centre: np.ndarray
    radius: np.ndarray


def _x_lo(y, r):
    return np.sqrt(np.maximum(r * r - y * y, 0.0))


def oracle_volumes(xyz, edges, r_IS, r_IT, h_IT, r_AW, h_AW, level_tol_m=1e-3) -> OracleVolumes:
    """The exact volumes of a design given as plain arrays (metres): two carriageway regions per
    level airway, then a disk per vertical connector and per node."""
    xyz = np.asarray(xyz, float)
    edges = np.asarray(edges, np.int64)
    r_AW = np.broadcast_to(np.asarray(r_AW, float), (len(edges),))
    delta = xyz[edges[:, 1]] - xyz[edges[:, 0]]
    horiz = np.hypot(delta[:, 0], delta[:, 1])
    vertical = horiz <= level_tol_m
    lev = np.flatnonzero(~vertical)
    ver = np.flatnonzero(vertical)
    u, v = edges[lev, 0], edges[lev, 1]
    L = horiz[lev]
    t = delta[lev, :2] / L[:, None]
    left = np.stack([-t[:, 1], t[:, 0]], axis=1)
    a = r_IS[lev] / 2.0
    b = a + r_AW[lev]
    ru, rv = r_IT[u], r_IT[v]
    sides = [_carriageway(s, nrm, xyz, u, v, t, L, a, b, ru, rv, h_AW, lev) for s, nrm in ((0, -left), (1, left))]
    disks = _disks(xyz, edges, ver, r_IS, r_IT, h_IT, r_AW, h_AW)
    kd = len(disks["radius"])
    k_reg = 2 * len(lev)
    cat = np.concatenate

    def column(key, shape_tail, fill=np.nan):
        return cat([s[key] for s in sides] + [np.full((kd,) + shape_tail, fill)])

    return OracleVolumes(
        kind=cat([s["kind"] for s in sides] + [disks["kind"]]),
        z_lo=cat([s["z_lo"] for s in sides] + [disks["z_lo"]]),
        z_hi=cat([s["z_hi"] for s in sides] + [disks["z_hi"]]),
        airway=cat([s["airway"] for s in sides] + [disks["airway"]]).astype(np.int64),
        node=cat([s["node"] for s in sides] + [disks["node"]]).astype(np.int64),
        side=cat([s["side"] for s in sides] + [np.full(kd, -1)]).astype(np.int64),
        origin=column("origin", (2,)), t=column("t", (2,)), n=column("n", (2,)), L=column("L", ()),
        y_lo=column("y_lo", ()), y_hi=column("y_hi", ()), r_u=column("r_u", ()), r_v=column("r_v", ()),
        seg_p=column("seg_p", (4, 2)), seg_q=column("seg_q", (4, 2)),
        arc_c=column("arc_c", (2, 2)), arc_r=column("arc_r", (2,)), arc_start=column("arc_start", (2,)),
        arc_span=column("arc_span", (2,)),
        centre=cat([np.full((k_reg, 2), np.nan), disks["centre"]]),
        radius=cat([np.full(k_reg, np.nan), disks["radius"]]),
    )


def _lowest_row(L, ru, rv, a, b):
    """The lowest non-empty row ``y0`` of each carriageway, and which are empty: rows are the
    x-intervals ``[x_lo(y), L - x_lo_v(y)]``, widening with ``y`` (bisection between ``a`` and ``b``)."""
    def gap(y):
        return L - _x_lo(y, ru) - _x_lo(y, rv)

    lo, hi = a.copy(), b.copy()
    ok_a = gap(a) >= 0
    ok_b = gap(b) >= 0
    for _ in range(80):
        mid = (lo + hi) / 2
        good = gap(mid) >= 0
        hi = np.where(good, mid, hi)
        lo = np.where(good, lo, mid)
    return np.where(ok_a, a, hi), ~ok_b


def _carriageway(s, nrm, xyz, u, v, t, L, a, b, ru, rv, h_AW, lev) -> dict:
    """The region of side ``s`` (across-unit ``nrm``) of every level airway: its frame and boundary."""
    y0, empty = _lowest_row(L, ru, rv, a, b)
    o = xyz[u, :2]
    z = xyz[:, 2]
    nan2 = np.full((len(lev), 2), np.nan)
    sigma = np.sign(_cross(t, nrm))  # +1: n is t turned anticlockwise
    ang_t = np.arctan2(t[:, 1], t[:, 0])

    def world(x, y):
        return o + t * x[:, None] + nrm * y[:, None]

    xl0, xh0 = _x_lo(y0, ru), L - _x_lo(y0, rv)
    xlb, xhb = _x_lo(b, ru), L - _x_lo(b, rv)
    bottom = (world(xl0, y0), world(xh0, y0))
    top = (world(xlb, b), world(xhb, b))
    zero = np.zeros(len(lev))
    lcap_ok = ru < b
    lcap = (np.where(lcap_ok[:, None], world(zero, np.maximum(y0, ru)), nan2), np.where(lcap_ok[:, None], world(zero, b), nan2))
    rcap_ok = rv < b
    rcap = (np.where(rcap_ok[:, None], world(L, np.maximum(y0, rv)), nan2), np.where(rcap_ok[:, None], world(L, b), nan2))
    # arcs: local angle psi of the boundary point (x, y) seen from the arc's centre
    larc_ok = ru > y0
    psi0 = np.arcsin(np.clip(y0 / np.where(ru > 0, ru, 1), -1, 1))
    psi1 = np.arcsin(np.clip(np.minimum(b, ru) / np.where(ru > 0, ru, 1), -1, 1))
    l_lo, l_hi = sigma * psi0, sigma * psi1
    rarc_ok = rv > y0
    phi0 = np.pi - np.arcsin(np.clip(np.minimum(b, rv) / np.where(rv > 0, rv, 1), -1, 1))
    phi1 = np.pi - np.arcsin(np.clip(y0 / np.where(rv > 0, rv, 1), -1, 1))
    r_lo, r_hi = sigma * phi0, sigma * phi1
    return {
        "seg_p": np.stack([bottom[0], top[0], lcap[0], rcap[0]], axis=1),
        "seg_q": np.stack([bottom[1], top[1], lcap[1], rcap[1]], axis=1),
        "arc_c": np.stack([np.where(larc_ok[:, None], o, np.nan), np.where(rarc_ok[:, None], xyz[v, :2], np.nan)], axis=1),
        "arc_r": np.stack([np.where(larc_ok, ru, np.nan), np.where(rarc_ok, rv, np.nan)], axis=1),
        "arc_start": np.stack([ang_t + np.minimum(l_lo, l_hi), ang_t + np.minimum(r_lo, r_hi)], axis=1),
        "arc_span": np.stack([psi1 - psi0, phi1 - phi0], axis=1),
        "kind": np.where(~empty, 0, -1),
        "z_lo": z[u] - h_AW / 2, "z_hi": z[u] + h_AW / 2,
        "airway": lev, "node": np.full(len(lev), -1), "side": np.full(len(lev), s),
        "origin": o, "t": t, "n": nrm, "L": L, "y_lo": y0, "y_hi": b, "r_u": ru, "r_v": rv,
    }


def _disks(xyz, edges, ver, r_IS, r_IT, h_IT, r_AW, h_AW) -> dict:
    """The disks: vertical connectors (radius D/2 round the axis, between the two intersections),
    then the intersections, one per node."""
    z = xyz[:, 2]
    D = np.hypot(h_AW, 2 * r_AW + r_IS)
    cu, cv = edges[ver, 0], edges[ver, 1]
    low = np.where(z[cu] <= z[cv], cu, cv)
    high = np.where(z[cu] <= z[cv], cv, cu)
    n_nodes = len(xyz)
    z_lo = np.concatenate([z[low] + h_IT[low] / 2, z - h_IT / 2])
    z_hi = np.concatenate([z[high] - h_IT[high] / 2, z + h_IT / 2])
    return {
        "centre": np.concatenate([xyz[cu, :2], xyz[:, :2]]),
        "radius": np.concatenate([D[ver] / 2, r_IT]),
        "z_lo": z_lo, "z_hi": z_hi, "kind": np.where(z_lo <= z_hi, 1, -1),
        "airway": np.concatenate([ver, np.full(n_nodes, -1)]),
        "node": np.concatenate([np.full(len(ver), -1), np.arange(n_nodes)]),
    }


def _in_region(vol: OracleVolumes, i, p):
    """Whether points p (k, 2) lie in the regions i (k,)."""
    d = p - vol.origin[i]
    x = _dot(d, vol.t[i])
    y = _dot(d, vol.n[i])
    return (y >= vol.y_lo[i]) & (y <= vol.y_hi[i]) & (x >= _x_lo(y, vol.r_u[i])) & (x <= vol.L[i] - _x_lo(y, vol.r_v[i]))


def _point_region(vol: OracleVolumes, i, p):
    """Distance from points p to regions i (0 inside)."""
    d = np.full(len(i), np.inf)
    for s in range(4):
        ds = point_seg(p, vol.seg_p[i, s], vol.seg_q[i, s])
        d = np.fmin(d, ds)
    for s in range(2):
        da = point_arc(p, vol.arc_c[i, s], vol.arc_r[i, s], vol.arc_start[i, s], vol.arc_span[i, s])
        d = np.fmin(d, da)
    return np.where(_in_region(vol, i, p), 0.0, d)


def _region_region(vol: OracleVolumes, i, j):
    d = np.full(len(i), np.inf)
    for s in range(4):
        for q in range(4):
            d = np.fmin(d, seg_seg(vol.seg_p[i, s], vol.seg_q[i, s], vol.seg_p[j, q], vol.seg_q[j, q]))
        for q in range(2):
            d = np.fmin(d, seg_arc(vol.seg_p[i, s], vol.seg_q[i, s], vol.arc_c[j, q], vol.arc_r[j, q], vol.arc_start[j, q], vol.arc_span[j, q]))
            d = np.fmin(d, seg_arc(vol.seg_p[j, s], vol.seg_q[j, s], vol.arc_c[i, q], vol.arc_r[i, q], vol.arc_start[i, q], vol.arc_span[i, q]))
    for s in range(2):
        for q in range(2):
            d = np.fmin(d, arc_arc(vol.arc_c[i, s], vol.arc_r[i, s], vol.arc_start[i, s], vol.arc_span[i, s],
                                   vol.arc_c[j, q], vol.arc_r[j, q], vol.arc_start[j, q], vol.arc_span[j, q]))
    # one holds a point of the other (the top edge exists in every non-empty region)
    inside = _in_region(vol, j, vol.seg_p[i, 1]) | _in_region(vol, i, vol.seg_p[j, 1])
    return np.where(inside, 0.0, d)


@dataclass(frozen=True)
class OracleClearances:
    """Clearance of every foreign volume pair whose lower bound is below ``within`` (others: ≥ within)."""

    a: np.ndarray
    b: np.ndarray
    clearance: np.ndarray
    volumes: OracleVolumes
    within: float

    def minimum(self, carriageways_only=False, skip_same_airway=False) -> float:
        vol = self.volumes
        keep = np.ones(len(self.a), bool)
        if carriageways_only:
            keep &= (vol.kind[self.a] == 0) & (vol.kind[self.b] == 0)
        if skip_same_airway:
            keep &= ~((vol.kind[self.a] == 0) & (vol.kind[self.b] == 0) & (vol.airway[self.a] == vol.airway[self.b]))
        return float(self.clearance[keep].min()) if keep.any() else math.inf

    def describe(self, k: int, node_ids) -> str:
        vol = self.volumes

        def name(x):
            if vol.kind[x] == 0:
                return f"carriageway {vol.side[x]} of airway {vol.airway[x]}"
            if vol.airway[x] >= 0:
                return f"connector {vol.airway[x]}"
            return f"intersection {node_ids[vol.node[x]]}"

        return f"{name(self.a[k])} | {name(self.b[k])}: {self.clearance[k]:.6g} m"


def oracle_clearances(xyz, edges, r_IS, r_IT, h_IT, r_AW, h_AW, within: float) -> OracleClearances:
    """Exact clearances of foreign volume pairs: every two carriageways (also the two of one airway),
    carriageway or connector vs an intersection it does not meet, connector vs connector, and every
    two intersections. Pairs whose cheap lower bound is at least ``within`` are left out."""
    vol = oracle_volumes(xyz, edges, np.asarray(r_IS, float), np.asarray(r_IT, float), np.asarray(h_IT, float), r_AW, h_AW)
    edges = np.asarray(edges, np.int64)
    live = np.flatnonzero(vol.kind >= 0)
    ia, ib = np.triu_indices(len(live), k=1)
    i, j = live[ia], live[ib]
    ki, kj = vol.kind[i], vol.kind[j]
    # foreign: an intersection and an airway (carriageway or connector) that meets it are not
    def meets(node, airway):
        safe = np.maximum(airway, 0)
        return (node >= 0) & (airway >= 0) & ((edges[safe, 0] == node) | (edges[safe, 1] == node))

    foreign = ~(meets(vol.node[i], vol.airway[j]) | meets(vol.node[j], vol.airway[i]))
    i, j, ki, kj = i[foreign], j[foreign], ki[foreign], kj[foreign]
    gap = np.maximum(0.0, np.maximum(vol.z_lo[i] - vol.z_hi[j], vol.z_lo[j] - vol.z_hi[i]))
    # cheap lower bound of the footprint distance: centre line (or centre) distance less the reaches
    def centre_seg(x):
        p = np.where((vol.kind[x] == 0)[:, None], vol.origin[x], vol.centre[x])
        q = np.where((vol.kind[x] == 0)[:, None], vol.origin[x] + vol.t[x] * vol.L[x][:, None], vol.centre[x])
        reach = np.where(vol.kind[x] == 0, vol.y_hi[x], vol.radius[x])
        return p, q, reach

    pi, qi, ri = centre_seg(i)
    pj, qj, rj = centre_seg(j)
    lb = np.hypot(np.maximum(0.0, seg_seg(pi, qi, pj, qj) - ri - rj), gap)
    near = lb < within
    i, j, ki, kj, gap = i[near], j[near], ki[near], kj[near], gap[near]
    d2 = np.full(len(i), np.inf)
    rr = (ki == 0) & (kj == 0)
    d2[rr] = _region_region(vol, i[rr], j[rr])
    dd = (ki == 1) & (kj == 1)
    d2[dd] = np.maximum(0.0, np.linalg.norm(vol.centre[i[dd]] - vol.centre[j[dd]], axis=1) - vol.radius[i[dd]] - vol.radius[j[dd]])
    rd = (ki == 0) & (kj == 1)
    d2[rd] = np.maximum(0.0, _point_region(vol, i[rd], vol.centre[j[rd]]) - vol.radius[j[rd]])
    dr = (ki == 1) & (kj == 0)
    d2[dr] = np.maximum(0.0, _point_region(vol, j[dr], vol.centre[i[dr]]) - vol.radius[i[dr]])
    return OracleClearances(a=i, b=j, clearance=np.hypot(d2, gap), volumes=vol, within=float(within))


def oracle_for_design(design, within: float | None = None) -> OracleClearances:
    """`oracle_clearances` of a skydesign ``Design`` (only its plain arrays are used)."""
    net = design.network
    within = 4.0 * design.params.r_a if within is None else within
    return oracle_clearances(net.xyz, net.edges, design.r_IS, design.r_IT, design.h_IT, design.r_AW,
                             design.params.h_AW, within)


# =========================================================================== random cases
@dataclass(frozen=True)
class Case:
    """One random network (plain arrays, metres) and its parameters, before sizing."""

    family: str
    xyz: np.ndarray
    edges: np.ndarray
    params: dict


def polar(angle):
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def _hub(rng, k):
    angles = np.sort(rng.uniform(0, TWO_PI, k))
    # keep the airways apart by at least a few degrees (an angle of 0 is a named error, not a case)
    while np.min(np.diff(np.r_[angles, angles[0] + TWO_PI])) < math.radians(3):
        angles = np.sort(rng.uniform(0, TWO_PI, k))
    lengths = rng.uniform(1.0, 2.0, k)
    xy = np.vstack([[0.0, 0.0], polar(angles) * lengths[:, None]])
    return xy, np.array([(0, i + 1) for i in range(k)])


def _chain(rng, n):
    heading = rng.uniform(0, TWO_PI)
    xy = [np.zeros(2)]
    for _ in range(n - 1):
        xy.append(xy[-1] + polar(heading) * rng.uniform(1.0, 2.0))
        heading += rng.choice([-1, 1]) * rng.uniform(0.0, math.radians(150))
    return np.array(xy), np.array([(i, i + 1) for i in range(n - 1)])


def _grid(rng, nx_, ny):
    xy = np.array([(i, j) for i in range(nx_) for j in range(ny)], float) + rng.uniform(-0.15, 0.15, (nx_ * ny, 2))
    edges = []
    for i in range(nx_):
        for j in range(ny):
            a = i * ny + j
            if i + 1 < nx_ and rng.random() > 0.1:
                edges.append((a, a + ny))
            if j + 1 < ny and rng.random() > 0.1:
                edges.append((a, a + 1))
    if not edges:
        edges = [(0, 1)]
    edges = np.array(edges)
    used = np.unique(edges)
    remap = -np.ones(len(xy), int)
    remap[used] = np.arange(len(used))
    return xy[used], remap[edges]


def random_params(rng) -> dict:
    r_a = float(rng.uniform(0.3, 5.0))
    return {
        "r_a": r_a,
        "r_AW": float(r_a * rng.uniform(0.3, 3.0)),
        "h_AW": float(r_a * rng.uniform(0.4, 3.0)),
        "r_t": float(0.0 if rng.random() < 0.5 else r_a * rng.uniform(0.5, 8.0)),
        "margin": float(r_a * 1e-4),
    }


def random_case(rng) -> Case:
    """A random network at unit scale (blocks of length 1-2); `random_design` scales it to its radii."""
    family = str(rng.choice(["hub", "chain", "grid", "multilevel"], p=[0.3, 0.2, 0.2, 0.3]))
    if family == "hub":
        xy, edges = _hub(rng, int(rng.integers(3, 9)))
    elif family == "chain":
        xy, edges = _chain(rng, int(rng.integers(3, 8)))
    elif family == "grid":
        xy, edges = _grid(rng, int(rng.integers(2, 5)), int(rng.integers(2, 4)))
    else:
        base = rng.choice(["hub", "grid", "chain"])
        xy, edges = _hub(rng, int(rng.integers(3, 7))) if base == "hub" else (
            _grid(rng, 2, int(rng.integers(2, 4))) if base == "grid" else _chain(rng, int(rng.integers(3, 6))))
    xyz = np.column_stack([xy, np.zeros(len(xy))])
    return Case(family, xyz, np.asarray(edges, np.int64), random_params(rng))


def _add_levels(rng, xyz, edges, level_gap, airport_depth):
    """Second level above some nodes (a rotated copy of part of the network) and airports below others."""
    n = len(xyz)
    xyz = [tuple(p) for p in xyz]
    edges = [tuple(e) for e in edges]
    nodes = rng.permutation(n)
    up = nodes[: max(1, int(rng.integers(1, max(2, n // 2 + 1))))]
    top = {}
    for i in up:  # a node above, joined by a vertical connector
        top[int(i)] = len(xyz)
        xyz.append((xyz[i][0], xyz[i][1], xyz[i][2] + level_gap))
        edges.append((int(i), top[int(i)]))
    # level airways among the upper nodes along the lower ones (where both ends went up)
    for a, b in list(edges):
        if a in top and b in top and rng.random() < 0.8:
            edges.append((top[a], top[b]))
    # upper nodes with no level airway get one, in a random direction
    deg_level = {}
    for a, b in edges:
        if xyz[a][2] == xyz[b][2]:
            deg_level[a] = deg_level.get(a, 0) + 1
            deg_level[b] = deg_level.get(b, 0) + 1
    for i, t in top.items():
        if not deg_level.get(t) and rng.random() < 0.7:
            d = polar(rng.uniform(0, TWO_PI)) * rng.uniform(1.0, 2.0)
            xyz.append((xyz[t][0] + d[0], xyz[t][1] + d[1], xyz[t][2]))
            edges.append((t, len(xyz) - 1))
    # airports below some nodes (also below nodes that have a connector up: two connectors at a node)
    below = [int(i) for i in nodes if rng.random() < 0.35]
    for i in below:
        xyz.append((xyz[i][0], xyz[i][1], xyz[i][2] - airport_depth))
        edges.append((len(xyz) - 1, i))
    return np.array(xyz, float), np.array(edges, np.int64)


def random_design(rng, case: Case | None = None):
    """A random design near its bounds, as a skydesign ``Design`` (and the case it came from)."""
    from skydesign.design import Design
    from skydesign.network import from_arrays
    from skydesign.params import Params
    from skydesign.sizing import least_design, node_radii

    case = case or random_case(rng)
    params = Params(**case.params)
    # radii do not depend on the lengths: size at unit scale, then scale so that C1 is near binding
    net0 = from_arrays(case.xyz, case.edges)
    d0, _, _ = least_design(net0, params)
    u, v = case.edges[:, 0], case.edges[:, 1]
    need = (d0.r_IT[u] + d0.r_IT[v] + params.r_a) / net0.length_m
    scale = float(need.max() * rng.uniform(0.97, 1.6))
    xyz = case.xyz * scale
    edges = case.edges
    if case.family == "multilevel":
        # vertical distances near what C1 (connectors), C3 and P2 (airways above airways) need, with
        # h_IT up to 1.3 h_AW
        D = float(d0.D.max())
        level_gap = (params.r_a + max(D, 1.3 * params.h_AW)) * rng.uniform(0.97, 1.4)
        airport_depth = (params.r_a + 1.3 * params.h_AW) * rng.uniform(0.97, 1.5)
        xyz, edges = _add_levels(rng, xyz, edges, level_gap, airport_depth)
    net = from_arrays(xyz, edges)
    d, _, _ = least_design(net, params)
    below = float(rng.choice(BELOW_SHARES))
    # strips near their bounds first, then the least radii for those strips, then radii near those
    r_IS = d.r_IS * _factors(rng, net.n_airways, below)
    r_IT_least, bind_it = node_radii(net, params, r_IS, params.r_AW)
    taller = np.where(rng.random(net.n_nodes) < 0.5, 1.0, rng.uniform(1.0, 1.3, net.n_nodes))
    h_IT = np.maximum(params.h_AW, d.h_IT * np.minimum(taller, _factors(rng, net.n_nodes, below) if below else taller))
    d = Design(net, params, r_IS, r_IT_least, h_IT, d.r_AW)
    exact = rng.random() < EXACT_SHARE
    if exact:  # near the exact least radii (below the paper's), to stress the exact method
        from skydesign.sizing.exact import exact_radii

        r_IT_least, _ = exact_radii(d, bind_it)
    r_IT = r_IT_least * _factors(rng, net.n_nodes, below)
    design = Design(net, params, r_IS, r_IT, h_IT, d.r_AW)
    return design, Case(case.family + ("/exact" if exact else ""), xyz, edges, case.params)


#: Share of cases whose radii are drawn near the exact least radii rather than the paper's.
EXACT_SHARE = 0.35
#: Per case, the share of radii drawn below their bound (factor in [0.97, 1)); the others are drawn
#: in [1, 1.05]. A case with many radii below fails some rule almost surely, so most cases have few.
BELOW_SHARES = (0.0, 0.0, 0.05, 0.2, 0.5)


def _factors(rng, k, below):
    return np.where(rng.random(k) < below, rng.uniform(0.97, 1.0, k), rng.uniform(1.0, 1.05, k))


# =========================================================================== one case judged
@dataclass(frozen=True)
class Judgement:
    family: str
    paper: bool
    exact: bool
    clearance_m: float
    r_a: float
    worst: str

    @property
    def counterexample(self) -> bool:
        return (self.paper or self.exact) and not self.clearance_m > self.r_a


def judge(design, family: str = "") -> Judgement:
    from skydesign.certify import certify

    paper = certify(design, "paper").certified
    exact = certify(design, "exact").certified
    cl = oracle_for_design(design)
    k = int(np.argmin(cl.clearance)) if len(cl.clearance) else -1
    worst = cl.describe(k, design.network.node_ids) if k >= 0 else ""
    return Judgement(family, paper, exact, cl.minimum(), design.params.r_a, worst)
