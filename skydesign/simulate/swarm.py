"""The stepping loop: spawn, neighbour lists, control sub-steps, leg switching, metrics.

One control period ``dt`` is: departures (at most one per airport, when its departure point is
clear), then ``n_sub`` sub-steps of the zero-order-hold update (`skydesign.simulate.kernel`), each
evaluating every term on all UAVs and pairs at once, measuring separations on ``p`` and switching
legs; containment is checked at the end of the period.

Neighbour lists are Verlet lists: two k-d trees (filtered positions ``xi`` and true positions
``p``) give every pair within ``list_r = r_a + skin`` of the reference positions, and the lists are
kept until some UAV could have moved ``skin / 2`` from its reference (checked before each period and,
for long periods, every few sub-steps, with the distance it can still fly before the next check:
``|p'| = |v| <= v_max`` and ``|xi'| = |v_c| <= v_max``). Until then a pair not listed is farther
apart than ``list_r - skin = r_a`` in both ``xi`` and ``p``, so no avoidance term and no separation
below ``r_a`` is missed. Departures are appended with their departure point as reference (a pair
of them with any UAV is listed when the references are within ``list_r``, which keeps the same
guarantee), arrivals stay in their slot, switched off, until the next build.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from scipy.spatial import cKDTree

from skydesign.design import Design
from skydesign.errors import InputError
from skydesign.simulate.control import NORM_FLOOR_M, bump
from skydesign.simulate.kernel import choose
from skydesign.simulate.legs import ARRIVED, HIGHWAY, MODE_NAMES, RING, WAITING, WAYPOINT, LegBuilder
from skydesign.simulate.metrics import METRIC_KEYS, SimulationResult, Volumes, clean, opposite_separation
from skydesign.simulate.settings import MAX_SUBSTEPS, SwarmSettings, substep_problem, substeps
from skydesign.simulate.traffic import make_traffic

log = logging.getLogger("skydesign")

#: Sideways share of the avoidance term of a UAV straight behind (toward its left) or straight
#: ahead (toward its right) of another one.
OVERTAKE_SHARE = 0.5

#: Share of the avoidance band ``r_a - 2 r_s`` (from its inner edge) in which the lag barrier on
#: true positions acts (`skydesign.simulate.control.lag_barrier`).
LAG_BAND_SHARE = 0.25

_FIELDS3 = ("A", "t", "n", "b", "exit_t", "exit_n", "wp")
_FIELDS1 = ("kind", "mode", "s_end", "lat_lo", "lat_hi", "b_lo", "b_hi", "cyl_R", "exit_lo", "exit_hi",
            "cw", "s_lo", "s_hi", "airway", "airway2", "node", "node2", "cw_in", "cw_out", "opposed")


#: The lists are rebuilt before the fastest UAV can have flown this long from its reference
#: position (skin = 2 v_max SKIN_TIME_S): at 10 m/s a 5 m skin, rebuilt every ~4 periods of 0.05 s.
SKIN_TIME_S = 0.25


class _Slots:
    """The UAVs in flight between two list builds (rows = slots), their lists and trees."""

    def __init__(self, legs):
        z3 = np.zeros((0, 3))
        self.idx = np.zeros(0, dtype=np.int64)
        self.p, self.v, self.refx, self.refp = z3, z3.copy(), z3.copy(), z3.copy()
        self.live = np.zeros(0, dtype=bool)
        self.vm = self.ak = self.ck = np.zeros(0)
        self.pr = np.zeros(0, dtype=np.int64)
        self.F = None
        self.n_tree = 0
        self.tree_x = self.tree_p = None
        self.tree_mem = np.zeros(0, dtype=np.int64)
        self.PX = self.PP = np.zeros((0, 2), dtype=np.int64)

    @classmethod
    def empty(cls, legs) -> "_Slots":
        return cls(legs)

    _ROWS = ("idx", "p", "v", "live", "vm", "ak", "ck", "pr")

    def set(self, d: dict) -> None:
        for k in self._ROWS:
            setattr(self, k, d[k])
        self.F = d["F"]

    def extend(self, d: dict) -> None:
        for k in self._ROWS:
            setattr(self, k, np.concatenate([getattr(self, k), d[k]]))
        if self.F is None:
            self.F = d["F"]
        else:
            self.F = {k: np.concatenate([self.F[k], d["F"][k]]) for k in self.F}

    def write_back(self, p_all: np.ndarray, v_all: np.ndarray) -> None:
        lv = self.live
        if np.any(lv):
            p_all[self.idx[lv]] = self.p[lv]
            v_all[self.idx[lv]] = self.v[lv]

    def dead_share(self) -> float:
        return 1.0 - float(self.live.mean()) if len(self.live) else 0.0

    def clear_of(self, pts: np.ndarray, clear_m: float, half_skin: float, lrate: float) -> np.ndarray:
        """Whether each point is farther than ``clear_m`` from every live UAV's ``p`` and ``xi``.

        Exact on the current positions: the trees (built on the references) give every UAV within
        ``clear_m + skin / 2`` of the point, a superset of those within ``clear_m`` now; the UAVs
        appended since the build are checked on a small tree of their current positions.
        """
        ok = np.ones(len(pts), dtype=bool)
        tp = cKDTree(pts)

        def check(pairs, slots_of, use_xi):
            if not len(pairs):
                return
            rows, slots = pairs["i"], slots_of[pairs["j"]]
            pos = self.p[slots] + self.v[slots] / lrate if use_xi else self.p[slots]
            d = pos - pts[rows]
            bad = self.live[slots] & (np.sqrt(np.sum(d * d, axis=1)) <= clear_m)
            ok[rows[bad]] = False

        if self.tree_p is not None:
            for tree, use_xi in ((self.tree_p, False), (self.tree_x, True)):
                check(tp.sparse_distance_matrix(tree, clear_m + half_skin, output_type="ndarray"), self.tree_mem, use_xi)
        late = np.arange(self.n_tree, len(self.idx))
        if len(late):
            for use_xi in (False, True):
                pos = self.p[late] + self.v[late] / lrate if use_xi else self.p[late]
                check(tp.sparse_distance_matrix(cKDTree(pos), clear_m * 1.001 + 1e-9, output_type="ndarray"), late, use_xi)
        return ok


def right_of_way(F: dict, p: np.ndarray) -> np.ndarray:
    """Local right of way at rotary islands (higher goes first).

    A UAV leaving the ring (on its next airway, still inside the cylinder) goes before the ring,
    and the ring goes before UAVs approaching it: entering traffic yields to circulating traffic,
    which yields to leaving traffic. Without this order, UAVs entering, circulating and leaving a
    busy ring push against each other in a cycle and the ring locks (measured: a 4-arm hub at 200
    UAVs). Like a UAV's own priority, right of way does not switch avoidance off: the UAV that
    has it keeps a shorter barrier (outer edge halfway through the band), so separation is mutual
    near ``2 r_s``.
    """
    sp = np.einsum("ij,ij->i", p - F["A"], F["t"])
    leaving = (F["cw"] >= 0) & (sp < F["s_lo"])
    local = np.where(F["kind"] == RING, 1, np.where(leaving, 2, 0))
    return local


def give_way(xi: np.ndarray, t: np.ndarray, ring: np.ndarray, A: np.ndarray, local: np.ndarray, I: np.ndarray,
             J: np.ndarray, live: np.ndarray, r_s: float, r_a: float, hand: float = 1.0) -> np.ndarray:
    """The factor (n,) on each UAV's line term: a UAV that gives way does not press on.

    A UAV that yields under the local right of way (`right_of_way`) to a UAV *ahead* of it (along its
    own direction of travel ``t``) within the avoidance band fades its line term by
    ``1 - sigma(x; 2 r_s, r_a) max(0, cos)`` (``x = |xi_i - xi_j|``, ``cos`` the angle between ``t``
    and the direction to the other UAV: zero at ``2 r_s`` straight ahead, one at ``r_a`` or abeam;
    continuous), the smallest over such pairs; the avoidance and curb terms are unchanged. Without it, a ring UAV
    that yields to a leaving UAV but whose own exit lies across the leaving lane kept pushing along
    the ring into it; pinned between that UAV and the outer wall (which it cannot yield through),
    it stopped the leaving UAV behind it, and that one the ring: the rotary lock
    (measured on hub6x3 at 1,200-2,400 UAVs: the head of the stopped leaving queue 2.3 m behind
    two ring UAVs at 1.5 m from the wall). Fading, the yielding UAV is pushed back by the barrier
    and opens the way. The order (entering < ring < leaving) has no cycle, so neither does this.
    ``hand``: +1 rings turn counter-clockwise, -1 clockwise.
    """
    g = np.ones(len(xi))
    differ = local[I] != local[J]  # only a pair with a right of way between them can give way
    if not np.any(differ):
        return g
    I, J = I[differ], J[differ]
    if np.any(ring):  # the ring tangent at xi (the legs' t of a ring is set by the sub-step)
        rr = xi[ring, :2] - A[ring, :2]
        r = np.maximum(np.sqrt(rr[:, 0] * rr[:, 0] + rr[:, 1] * rr[:, 1]), NORM_FLOOR_M)
        t = t.copy()
        t[ring] = np.column_stack([-hand * rr[:, 1] / r, hand * rr[:, 0] / r, np.zeros(len(r))])
    lv = live[I] & live[J]
    d = np.take(xi, J, axis=0) - np.take(xi, I, axis=0)
    x = np.sqrt(np.einsum("ij,ij->i", d, d))
    band = lv & (x < r_a)
    if not np.any(band):
        return g
    sigma = bump(x, 2.0 * r_s, r_a)[0]
    xs = np.maximum(x, NORM_FLOOR_M)
    ahead_i = np.maximum(np.einsum("ij,ij->i", d, np.take(t, I, axis=0)) / xs, 0.0)  # cos, J ahead of I
    ahead_j = np.maximum(-np.einsum("ij,ij->i", d, np.take(t, J, axis=0)) / xs, 0.0)
    i_gives = band & (local[I] < local[J])
    j_gives = band & (local[J] < local[I])
    np.minimum.at(g, I[i_gives], 1.0 - (sigma * ahead_i)[i_gives])
    np.minimum.at(g, J[j_gives], 1.0 - (sigma * ahead_j)[j_gives])
    return g


def route_lengths(xyz: np.ndarray, routes) -> np.ndarray:
    """(N,) length of each route (node index arrays): the sum of its airways' centre-line lengths."""
    nodes = np.concatenate([np.asarray(r, dtype=np.int64) for r in routes])
    ends = np.cumsum([len(r) for r in routes])
    hop = np.ones(len(nodes) - 1, dtype=bool)
    hop[ends[:-1] - 1] = False  # no hop from one route's arrival to the next one's departure
    hop_len = np.linalg.norm(xyz[nodes[1:][hop]] - xyz[nodes[:-1][hop]], axis=1)
    hop_end = np.cumsum([len(r) - 1 for r in routes])
    return np.array([hop_len[a:b].sum() for a, b in zip(np.r_[0, hop_end[:-1]], hop_end)])


def simulate(design: Design, settings: SwarmSettings | None = None, rng: np.random.Generator | None = None,
             progress=None) -> SimulationResult:
    """Fly a swarm through ``design`` and measure separation, containment and completion.

    Parameters
    ----------
    design : the sized network (radii of every strip and intersection).
    settings : `SwarmSettings` (validated here; `InputError` on bad values).
    rng : random generator for the traffic; default ``numpy.random.default_rng(settings.seed)``.
    progress : optional ``callable(fraction, message)``.

    Returns
    -------
    SimulationResult
        ``status`` is ``"pass"`` iff every UAV arrived within the duration, no two UAVs came closer
        than ``2 r_s`` (collisions = 0), no UAV left every airway and intersection volume
        (containment_violations = 0), no UAV left its own lane (lane_violations = 0, see
        `skydesign.simulate.metrics`), no two UAVs in different carriageways came within ``r_a``
        (``min_separation_cross_m`` > r_a, or None when no such pair came within r_a), and no two
        UAVs of opposite directions came within ``r_a`` inside an intersection
        (``min_separation_opposite_m``, likewise).
    """
    settings = (settings or SwarmSettings()).validated(design.params.r_a)
    wall0 = time.perf_counter()
    params = design.params
    r_a = float(params.r_a)
    r_s = float(settings.r_s_m) if settings.r_s_m is not None else r_a / 3.0
    rng = rng if rng is not None else np.random.default_rng(settings.seed)
    traffic = make_traffic(design.network, settings, r_a, rng)
    N = traffic.n
    waypoint = settings.mode == "waypoint"
    spacing = (settings.waypoint_spacing_m or 10.0 * r_a) if waypoint else None
    r_capture = float(settings.waypoint_capture_m or r_a)
    builder = LegBuilder(design, settings.hub, settings.rotation, spacing)
    hand = builder.hand
    paper_rotary = settings.hub == "rotary-paper"  # the paper's rotary island: no local right of way
    seq, seq_start = builder.routes_legs(traffic.routes)
    legs = builder.table()
    first_legs, first_of = np.unique(seq[seq_start[:-1]], return_inverse=True)
    spawn_pt = np.array([builder.spawn_point(int(leg)) for leg in first_legs]).reshape(-1, 3)[first_of.ravel()]
    origin = np.array([r[0] for r in traffic.routes], dtype=np.int64)
    volumes = Volumes.of(design)
    centre_of_node = design.network.xyz

    vmax = traffic.speed_max_mps
    v_top = float(vmax.max())
    dt = float(settings.dt_s)
    lrate = float(settings.l_per_s)
    n_sub = substeps(settings, v_top, r_a, r_s)
    if n_sub > MAX_SUBSTEPS:
        raise InputError(substep_problem(settings, v_top, r_a, r_s))
    dts = dt / n_sub
    a_zoh = math.exp(-lrate * dts)
    b_zoh = -math.expm1(-lrate * dts) / lrate  # (1 - a) / l without cancellation when l dt_sub is tiny
    # Verlet lists: pairs within r_a + skin of the reference positions, rebuilt before any UAV can
    # have moved skin / 2 from its reference (|p'| = |v| <= v_max and |xi'| = |v_c| <= v_max)
    half_skin = v_top * SKIN_TIME_S
    list_r = r_a + 2.0 * half_skin
    check_every = max(1, int(0.5 * SKIN_TIME_S / dts))  # sub-steps between checks (v_max h <= skin / 4)
    check_every = min(check_every, n_sub)
    clear_m = r_a + 2.0 * v_top * dt
    K = choose(N)
    kernel = K.substep
    r_near = 2.0 * r_s + 0.5 * (r_a - 2.0 * r_s)
    # the lag barrier on true positions (control.lag_barrier) acts last, in the innermost quarter of
    # the band: a safety barrier, it leaves who yields to the priorities and right of way
    r_lag = 2.0 * r_s + LAG_BAND_SHARE * (r_a - 2.0 * r_s)

    # duration bound
    route_len = route_lengths(design.network.xyz, traffic.routes)
    queue = np.bincount(origin).max()
    if settings.duration_s is not None:
        duration = float(settings.duration_s)
    else:
        duration = float(traffic.depart_s.max() + queue * 2.0 * clear_m / vmax.min()
                         + 3.0 * (route_len / vmax).max() + 10.0)
    n_steps_max = int(math.ceil(duration / dt - 1e-9))

    # state
    status = np.zeros(N, dtype=np.int8)  # 0 waiting, 1 flying, 2 arrived
    p_all = np.full((N, 3), np.nan)
    v_all = np.zeros((N, 3))
    ptr = seq_start[:-1].copy()
    t_spawn = np.full(N, np.nan)
    t_arrive = np.full(N, np.nan)
    ever_out = np.zeros(N, dtype=bool)
    ever_off_lane = np.zeros(N, dtype=bool)
    min_opposite = math.inf
    lane_depth = 0.0
    collided_pairs: set = set()
    min_sep = math.inf
    min_cross = math.inf
    ports, port_of = np.unique(origin, return_inverse=True)

    sample_every = max(1, int(round(1.0 / (settings.sample_hz * dt))))
    series_t, series_min, series_cross, series_n, series_wall = [], [], [], [], []
    samp_t, samp_min, samp_modes, samp_pos = [], [], [], []
    prio = traffic.priority
    avoid_k = settings.avoid_gain * vmax
    curb_k = settings.curb_gain * vmax
    consts = np.array([lrate, dts, a_zoh, b_zoh, r_s, r_a, r_near, OVERTAKE_SHARE, 0.5 / dts, r_lag, r_capture, hand])

    # ---- the UAVs in flight ("slots"), kept from one list build to the next; arrived ones stay
    # in their slot (live = False) until the next build, departures are appended
    S = _Slots.empty(legs)
    pending = np.zeros(0, dtype=np.int64)  # departed last period: they join now
    rebuilds = 0

    def gather(g):
        leg = seq[ptr[g]]
        F = {k: np.take(getattr(legs, k), leg, axis=0) for k in _FIELDS3 + _FIELDS1}
        F["C"] = centre_of_node[F["node"]]
        F["prev"] = np.where(ptr[g] > seq_start[g], seq[np.maximum(ptr[g] - 1, 0)], -1)
        return dict(idx=g, p=p_all[g].copy(), v=v_all[g].copy(), live=np.ones(len(g), dtype=bool),
                    vm=vmax[g], ak=avoid_k[g], ck=curb_k[g], pr=prio[g], F=F)

    def build_lists():
        nonlocal rebuilds
        rebuilds += 1
        S.refx = S.p + S.v / lrate
        S.refp = S.p.copy()
        mem = np.flatnonzero(S.live)
        S.n_tree = len(S.idx)
        if len(mem):
            S.tree_x, S.tree_p, S.tree_mem = cKDTree(S.refx[mem]), cKDTree(S.refp[mem]), mem
        else:
            S.tree_x = S.tree_p = None
            S.tree_mem = mem
        if len(mem) >= 2:
            S.PX = mem[S.tree_x.query_pairs(list_r, output_type="ndarray")]
            S.PP = mem[S.tree_p.query_pairs(list_r, output_type="ndarray")]
        else:
            S.PX = S.PP = np.zeros((0, 2), dtype=np.int64)

    def rebuild(new):
        """Compact the slots to the live UAVs plus ``new`` (sorted by id) and build the lists."""
        S.write_back(p_all, v_all)
        g = np.sort(np.concatenate([S.idx[S.live], new]))
        S.set(gather(g))
        build_lists()

    def append(new):
        """Add just-departed UAVs (standing at their departure points) to the slots and lists.

        Sound without a rebuild: the lists then hold every pair whose *reference* positions (at the
        last build, or at departure for appended UAVs) are within ``list_r``; while every UAV stays
        within ``skin / 2`` of its own reference, a pair not listed is farther apart than
        ``list_r - skin = r_a``.
        """
        k0 = len(S.idx)
        S.extend(gather(new))
        pts = S.p[k0:]
        S.refx = np.concatenate([S.refx, pts])
        S.refp = np.concatenate([S.refp, pts])
        newslot = np.arange(k0, k0 + len(new))
        add_x, add_p = [S.PX], [S.PP]
        tn = cKDTree(pts)
        if S.tree_x is not None:
            for tree, out in ((S.tree_x, add_x), (S.tree_p, add_p)):
                m = tn.sparse_distance_matrix(tree, list_r, output_type="ndarray")
                if len(m):
                    out.append(np.column_stack([S.tree_mem[m["j"]], newslot[m["i"]]]))
        # pairs with the UAVs appended since the build (and among the new ones): reference = departure point
        late = np.arange(S.n_tree, k0 + len(new))
        m = tn.sparse_distance_matrix(cKDTree(S.refp[late]), list_r, output_type="ndarray")
        a, b = newslot[m["i"]], late[m["j"]]
        keep = b < a  # each pair once (new vs earlier slot)
        if np.any(keep):
            pairs = np.column_stack([b[keep], a[keep]])
            add_x.append(pairs)
            add_p.append(pairs)
        S.PX = np.concatenate(add_x) if len(add_x) > 1 else S.PX
        S.PP = np.concatenate(add_p) if len(add_p) > 1 else S.PP

    def lists_stale(horizon_s: float) -> bool:
        """Whether some UAV could move beyond ``skin / 2`` of its reference within ``horizon_s``."""
        return bool(K.stale(S.p, S.v, S.refx, S.refp, S.live, S.vm, lrate, half_skin, horizon_s))

    def weights(local):
        IX, JX = S.PX[:, 0], S.PX[:, 1]
        pr, ak = S.pr, S.ak
        # priorities decide who yields in the avoidance band (the full barrier), never whether the
        # safety barrier applies: whoever does not yield keeps the inner barrier (up to r_near)
        full_i = (pr[IX] <= pr[JX]) & (local[IX] <= local[JX])
        full_j = (pr[JX] <= pr[IX]) & (local[JX] <= local[IX])
        aki, akj = ak[IX], ak[JX]
        # the barrier on true positions (pairs of PP): mutual, whatever the priorities
        wq_i, wq_j = ak[S.PP[:, 0]], ak[S.PP[:, 1]]
        return (IX, JX, aki * full_i, akj * full_j, aki * ~full_i, akj * ~full_j, wq_i, wq_j)

    t = 0.0
    step = 0
    last_report = -1.0
    period_horizon = check_every * dts
    while step < n_steps_max and not np.all(status == 2):
        step_wall0 = time.perf_counter()
        step_min = math.inf
        step_cross = math.inf
        # ---- last period's departures join; the lists are rebuilt when they could go stale
        if len(S.idx) == 0 or lists_stale(period_horizon) or S.dead_share() > 0.5:
            if len(S.idx) or len(pending):
                rebuild(pending)
        elif len(pending):
            append(pending)
        pending = np.zeros(0, dtype=np.int64)
        na = int(S.live.sum())
        # ---- departures: the first ready UAV of each airport, when its point is clear of every
        # UAV in flight by r_a + 2 v_max dt (it joins next period, standing still now)
        ready = np.flatnonzero((status == 0) & (traffic.depart_s <= t + 1e-12))
        if len(ready):
            _, first = np.unique(port_of[ready], return_index=True)
            cand = ready[first]
            pts = spawn_pt[cand]
            ok = S.clear_of(pts, clear_m, half_skin, lrate) if na else np.ones(len(cand), dtype=bool)
            go = cand[ok]
            status[go] = 1
            p_all[go] = spawn_pt[go]
            v_all[go] = 0.0
            t_spawn[go] = t + dt  # it starts moving with the next period
            pending = go

        if na:
            F = S.F
            local = np.zeros(len(S.idx), dtype=np.int64) if paper_rotary else right_of_way(F, S.p)
            IX, JX, wf_i, wf_j, wn_i, wn_j, wq_i, wq_j = weights(local)
            vl = S.vm * give_way(S.p + S.v / lrate, F["t"], F["kind"] == RING, F["A"], local, IX, JX, S.live, r_s, r_a,
                                 hand)
            fin = np.zeros(len(S.idx), dtype=bool)
            for sub in range(n_sub):
                if sub and sub % check_every == 0 and lists_stale(min(check_every, n_sub - sub) * dts):
                    build_lists()  # same slots; the weights follow the new pairs
                    IX, JX, wf_i, wf_j, wn_i, wn_j, wq_i, wq_j = weights(local)
                IP, JP = S.PP[:, 0], S.PP[:, 1]
                hit = np.zeros(len(IP), dtype=bool)
                m, mc = kernel(S.p, S.v, S.live, F["kind"], F["A"], F["t"], F["n"], F["b"], F["lat_lo"], F["lat_hi"],
                               F["b_lo"], F["b_hi"], F["cyl_R"], F["C"], F["wp"], F["s_end"], F["exit_t"],
                               F["exit_n"], F["exit_lo"], F["exit_hi"], F["cw"], F["s_lo"], F["s_hi"], S.vm, vl, S.ck,
                               IX, JX, wf_i, wf_j, wn_i, wn_j, IP, JP, wq_i, wq_j, consts, waypoint, fin, hit)
                step_min = min(step_min, m)
                step_cross = min(step_cross, mc)
                if m < 2.0 * r_s:
                    for k in np.flatnonzero(hit):
                        a, b = int(S.idx[IP[k]]), int(S.idx[JP[k]])
                        collided_pairs.add((min(a, b), max(a, b)))
                if np.any(fin):
                    now = t + (sub + 1) * dts
                    rows = np.flatnonzero(fin)
                    g = S.idx[rows]
                    ptr[g] += 1
                    done = ptr[g] >= seq_start[g + 1]
                    if np.any(done):
                        gd = g[done]
                        status[gd] = 2
                        t_arrive[gd] = now
                        S.live[rows[done]] = False
                        p_all[gd] = np.nan
                    keep = rows[~done]
                    if len(keep):
                        newleg = seq[ptr[S.idx[keep]]]
                        for k in _FIELDS3 + _FIELDS1:
                            F[k][keep] = getattr(legs, k)[newleg]
                        F["C"][keep] = centre_of_node[F["node"][keep]]
                        F["prev"][keep] = seq[ptr[S.idx[keep]] - 1]
            # ---- containment (end of period, on p)
            out = K.outside(volumes, S.p, S.live, F["airway"], F["node2"], F["node"], F["airway2"])
            if np.any(out):
                ever_out[S.idx[out]] = True
            off, depth = volumes.out_of_lane(S.p, S.live, F, legs, hand)
            if np.any(off):
                ever_off_lane[S.idx[off]] = True
                lane_depth = max(lane_depth, depth)
            min_opposite = min(min_opposite, opposite_separation(S.p, S.live, F, S.PP[:, 0], S.PP[:, 1], r_a))
            min_sep = min(min_sep, step_min)
            min_cross = min(min_cross, step_cross)
        t = (step + 1) * dt
        series_t.append(t)
        series_min.append(step_min)
        series_cross.append(step_cross)
        series_n.append(int(np.sum(status == 1)))
        series_wall.append(time.perf_counter() - step_wall0)
        if step % sample_every == 0:
            S.write_back(p_all, v_all)
            fl = np.flatnonzero(status == 1)
            if len(fl) >= 2:
                dd, _ = cKDTree(p_all[fl]).query(p_all[fl], k=2)
                exact = float(dd[:, 1].min())
                min_sep = min(min_sep, exact)
            else:
                exact = math.nan
            modes = np.where(status == 0, WAITING, ARRIVED).astype(np.int8)
            if len(fl):
                lm = legs.mode[seq[np.minimum(ptr[fl], len(seq) - 1)]]
                if waypoint:
                    lm = np.where(lm == HIGHWAY, WAYPOINT, lm)
                modes[fl] = lm
            samp_t.append(t)
            samp_min.append(exact)
            samp_modes.append(modes)
            if settings.record_trajectory:
                samp_pos.append(p_all.astype(np.float32))
        step += 1
        if progress is not None and (t / duration - last_report >= 0.02):
            last_report = t / duration
            progress(min(1.0, t / duration), f"t = {t:.1f} s, {int(np.sum(status == 2))}/{N} arrived")

    wall = time.perf_counter() - wall0
    completed = int(np.sum(status == 2))
    collisions = len(collided_pairs)
    violations = int(ever_out.sum())
    sim_time = t
    travel = t_arrive - t_spawn
    cross_ok = (not math.isfinite(min_cross)) or min_cross > r_a
    opposite_ok = (not math.isfinite(min_opposite)) or min_opposite > r_a
    off_lane = int(ever_off_lane.sum())
    ok = completed == N and collisions == 0 and violations == 0 and cross_ok and off_lane == 0 and opposite_ok
    high = prio > 0
    metrics = {
        "status": "pass" if ok else "fail",
        "uavs": N,
        "completed": completed,
        "duration_s": clean(sim_time),
        "min_separation_m": clean(min_sep),
        "min_separation_cross_m": clean(min_cross),
        "collisions": collisions,
        "containment_violations": violations,
        "throughput_per_min": clean(completed * 60.0 / sim_time) if sim_time > 0 else None,
        "mean_travel_time_s": clean(np.nanmean(travel)) if completed else None,
        "steps": step,
        "wall_s": clean(wall),
        # extras
        "lane_violations": off_lane,
        "lane_excursion_max_m": lane_depth,
        "min_separation_opposite_m": clean(min_opposite),
        "mean_travel_time_high_priority_s": clean(np.nanmean(travel[high])) if np.any(high & (status == 2)) else None,
        "mean_travel_time_other_s": clean(np.nanmean(travel[~high])) if np.any(~high & (status == 2)) else None,
        "high_priority_uavs": int(high.sum()),
        "r_a_m": r_a,
        "r_s_m": r_s,
        "collision_distance_m": 2.0 * r_s,
        "search_radius_m": list_r,
        "list_builds": rebuilds,
        "kernel": K.name,
        "dt_s": dt,
        "substeps": n_sub,
        "mode": settings.mode,
        "hub": settings.hub,
        "rotation": settings.rotation,
        "seed": settings.seed,
        "duration_limit_s": duration,
        "mean_wait_s": clean(np.nanmean(t_spawn - traffic.depart_s)) if np.any(np.isfinite(t_spawn)) else None,
        "real_time_factor": clean(sim_time / wall) if wall > 0 else None,
    }
    assert tuple(metrics)[: len(METRIC_KEYS)] == METRIC_KEYS
    S = len(samp_t)
    series = {
        "t_s": np.asarray(series_t),
        "min_separation_m": np.where(np.isfinite(series_min), series_min, np.nan),
        "min_separation_cross_m": np.where(np.isfinite(series_cross), series_cross, np.nan),
        "in_flight": np.asarray(series_n),
        "step_wall_s": np.asarray(series_wall),
        "sample_t_s": np.asarray(samp_t),
        "sample_min_separation_m": np.asarray(samp_min, dtype=float),
        "modes": np.asarray(samp_modes, dtype=np.int8).reshape(S, N),
        "mode_names": MODE_NAMES,
        "positions": np.asarray(samp_pos, dtype=np.float32).reshape(-1, N, 3),
    }
    ids = design.network.node_ids
    traffic_out = {
        "routes": [[ids[i] for i in r] for r in traffic.routes],
        "speed_max_mps": vmax.copy(),
        "priority": prio.copy(),
        "depart_s": traffic.depart_s.copy(),
        "spawn_s": t_spawn,
        "arrive_s": t_arrive,
    }
    sep = metrics["min_separation_m"]
    log.info("simulate: %d UAVs, %d arrived, min separation %s, %d collisions, %d containment violations, "
             "%d steps x %d sub-steps in %.2f s", N, completed, "n/a" if sep is None else f"{sep:.3f} m", collisions,
             violations, step, n_sub, wall)
    return SimulationResult(metrics=metrics, series=series, traffic=traffic_out, settings=settings.to_dict())
