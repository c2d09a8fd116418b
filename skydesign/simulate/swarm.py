"""The stepping loop: spawn, neighbour lists, control sub-steps, leg switching, metrics.

One control period ``dt`` is: departures (at most one per airport, when its departure point is
clear), one k-d tree on the filtered positions ``xi`` and one on the positions ``p`` of the UAVs in
flight with a skin of ``2 v_max dt`` (so the lists hold every pair that can come within ``r_a``
during the period), then ``n_sub`` sub-steps of the zero-order-hold update, each evaluating every
term on all UAVs and pairs at once, measuring separations on ``p`` and switching legs.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from scipy.spatial import cKDTree

from skydesign.design import Design
from skydesign.simulate.control import NORM_FLOOR_M, avoidance, barrier_push, curb_terms, sat
from skydesign.simulate.legs import ARRIVED, HIGHWAY, MODE_NAMES, RING, WAITING, WAYPOINT, LegBuilder
from skydesign.simulate.metrics import METRIC_KEYS, SimulationResult, Volumes, clean
from skydesign.simulate.settings import SwarmSettings
from skydesign.simulate.traffic import make_traffic

log = logging.getLogger("skydesign")

#: Sideways share of the avoidance term of a UAV straight behind (toward its left) or straight
#: ahead (toward its right) of another one.
OVERTAKE_SHARE = 0.5

_FIELDS3 = ("A", "t", "n", "b", "exit_t", "exit_n", "wp")
_FIELDS1 = ("kind", "mode", "s_end", "lat_lo", "lat_hi", "b_lo", "b_hi", "cyl_R", "exit_lo", "exit_hi",
            "cw", "s_lo", "s_hi", "airway", "airway2", "node", "node2")


def substeps(settings: SwarmSettings, v_max_mps: float, r_a: float, r_s: float) -> int:
    """Sub-steps per control period so that ``2 v_max dt_sub <= fraction (r_a - 2 r_s)``."""
    band = r_a - 2.0 * r_s
    return max(1, math.ceil(2.0 * v_max_mps * settings.dt_s / (settings.substep_band_fraction * band)))


def right_of_way(F: dict, p: np.ndarray) -> np.ndarray:
    """Local right of way at rotary islands (higher goes first).

    A UAV leaving the ring (on its next airway, still inside the cylinder) goes before the ring,
    and the ring goes before UAVs approaching it: entering traffic yields to circulating traffic,
    which yields to leaving traffic. Without this order, UAVs entering, circulating and leaving a
    busy ring push against each other in a cycle and the ring locks (measured: a 4-arm hub at 200
    UAVs). Unlike a UAV's own priority, right of way does not switch avoidance off: the UAV that
    has it keeps a shorter barrier (outer edge halfway through the band), so separation is mutual
    near ``2 r_s``.
    """
    sp = np.einsum("ij,ij->i", p - F["A"], F["t"])
    leaving = (F["cw"] >= 0) & (sp < F["s_lo"])
    local = np.where(F["kind"] == RING, 1, np.where(leaving, 2, 0))
    return local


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
        (containment_violations = 0), and no two UAVs in different carriageways came within ``r_a``
        (``min_separation_cross_m`` > r_a, or None when no such pair came within the search radius).
    """
    settings = (settings or SwarmSettings()).validated(design.params.r_a)
    wall0 = time.perf_counter()
    params = design.params
    r_a = float(params.r_a)
    r_s = float(settings.r_s_m) if settings.r_s_m is not None else r_a / 3.0
    rng = rng if rng is not None else np.random.default_rng(settings.seed)
    traffic = make_traffic(design.network, settings, r_a, rng)
    N = traffic.n
    builder = LegBuilder(design, settings.hub)
    seqs = [builder.route_legs(r) for r in traffic.routes]
    legs = builder.table()
    seq_start = np.zeros(N + 1, dtype=np.int64)
    np.cumsum([len(s) for s in seqs], out=seq_start[1:])
    seq = np.concatenate([np.asarray(s, dtype=np.int64) for s in seqs])
    spawn_pt = np.array([builder.spawn_point(s[0]) for s in seqs])
    origin = np.array([int(r[0]) for r in traffic.routes])
    volumes = Volumes.of(design)
    centre_of_node = design.network.xyz

    vmax = traffic.speed_max_mps
    v_top = float(vmax.max())
    dt = float(settings.dt_s)
    lrate = float(settings.l_per_s)
    n_sub = substeps(settings, v_top, r_a, r_s)
    dts = dt / n_sub
    a_zoh = math.exp(-lrate * dts)
    b_zoh = (1.0 - a_zoh) / lrate
    skin = 2.0 * v_top * dt
    list_r = r_a + skin
    clear_m = r_a + skin
    r_near = 2.0 * r_s + 0.5 * (r_a - 2.0 * r_s)
    waypoint = settings.mode == "waypoint"

    # duration bound
    route_len = np.array([design.network.length_m[[builder.pair_to_airway[(int(u), int(v))][0]
                                                     for u, v in zip(r[:-1], r[1:])]].sum() for r in traffic.routes])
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

    t = 0.0
    step = 0
    last_report = -1.0
    while step < n_steps_max and not np.all(status == 2):
        step_wall0 = time.perf_counter()
        idx = np.flatnonzero(status == 1)
        na = len(idx)
        step_min = math.inf
        step_cross = math.inf
        # ---- k-d trees of the UAVs in flight (used for the lists and for the departure check)
        tree_x = tree_p = None
        if na:
            p = p_all[idx].copy()
            v = v_all[idx].copy()
            xi0 = p + v / lrate
            tree_x, tree_p = cKDTree(xi0), cKDTree(p)
        # ---- departures: the first ready UAV of each airport, when its point is clear of every
        # UAV in flight by r_a + 2 v_max dt (it joins the lists next period, standing still now)
        ready = np.flatnonzero((status == 0) & (traffic.depart_s <= t + 1e-12))
        if len(ready):
            _, first = np.unique(port_of[ready], return_index=True)
            cand = ready[first]
            pts = spawn_pt[cand]
            if na:
                dp, _ = tree_p.query(pts, k=1, distance_upper_bound=clear_m * 1.01)
                dx, _ = tree_x.query(pts, k=1, distance_upper_bound=clear_m * 1.01)
                ok = (dp > clear_m) & (dx > clear_m)
            else:
                ok = np.ones(len(cand), dtype=bool)
            go = cand[ok]
            status[go] = 1
            p_all[go] = spawn_pt[go]
            v_all[go] = 0.0
            t_spawn[go] = t + dt  # it starts moving with the next period

        if na:
            live = np.ones(na, dtype=bool)
            vm = vmax[idx]
            ak = avoid_k[idx]
            ck = curb_k[idx]
            pr = prio[idx]
            leg = seq[ptr[idx]]
            F = {k: np.take(getattr(legs, k), leg, axis=0) for k in _FIELDS3 + _FIELDS1}
            F["C"] = centre_of_node[F["node"]]
            # neighbour lists (skin 2 v_max dt covers the whole period)
            if na >= 2:
                PX = tree_x.query_pairs(list_r, output_type="ndarray")
                PP = tree_p.query_pairs(list_r, output_type="ndarray")
            else:
                PX = PP = np.zeros((0, 2), dtype=np.int64)
            IX, JX = PX[:, 0], PX[:, 1]
            IP, JP = PP[:, 0], PP[:, 1]
            local = right_of_way(F, p)
            user_i = pr[IX] <= pr[JX]
            user_j = pr[JX] <= pr[IX]
            full_i = (user_i & (local[IX] <= local[JX])).astype(float)
            full_j = (user_j & (local[JX] <= local[IX])).astype(float)
            near_i = user_i - full_i
            near_j = user_j - full_j
            wf_i, wf_j = ak[IX] * full_i, ak[JX] * full_j
            wn_i, wn_j = ak[IX] * near_i, ak[JX] * near_j
            for sub in range(n_sub):
                ring = F["kind"] == RING
                xi = p + v / lrate
                rel = xi - F["A"]
                T, Nn, B = F["t"], F["n"], F["b"]
                if np.any(ring):
                    rr = rel[ring, :2]
                    r = np.maximum(np.hypot(rr[:, 0], rr[:, 1]), NORM_FLOOR_M)
                    er = rr / r[:, None]
                    T[ring] = np.column_stack([-er[:, 1], er[:, 0], np.zeros(len(r))])
                    Nn[ring] = np.column_stack([er, np.zeros(len(r))])
                u = curb_terms(rel, Nn, B, F["lat_lo"], F["lat_hi"], F["b_lo"], F["b_hi"], ck, r_s, r_a, 0.5 / dts)
                cyl = np.isfinite(F["cyl_R"])
                if np.any(cyl):
                    rh = xi[cyl, :2] - F["C"][cyl, :2]
                    r = np.maximum(np.hypot(rh[:, 0], rh[:, 1]), NORM_FLOOR_M)
                    pc = barrier_push(F["cyl_R"][cyl] - r, r_s, r_a) * ck[cyl]
                    u[cyl, :2] -= (pc / r)[:, None] * rh
                if waypoint:
                    to = F["wp"] - xi
                    dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", to, to)), NORM_FLOOR_M)
                    line = np.where(ring[:, None], T, to / dist[:, None]) * vm[:, None]
                else:
                    line = T * vm[:, None]
                u += line
                if not live.all():
                    lv = (live[IX] & live[JX]).astype(float)
                    w = (wf_i * lv, wf_j * lv, wn_i * lv, wn_j * lv)
                else:
                    w = (wf_i, wf_j, wn_i, wn_j)
                u += avoidance(xi, IX, JX, w[0], w[1], r_s, r_a, w[2], w[3], r_near, T, Nn, OVERTAKE_SHARE)
                vc = sat(u, vm)
                vc[~live] = 0.0
                p = p + vc * dts + (v - vc) * b_zoh
                v = vc + (v - vc) * a_zoh
                now = t + (sub + 1) * dts
                # ---- separation on p
                sp = np.einsum("ij,ij->i", p - F["A"], T)
                if len(IP):
                    lp = live[IP] & live[JP]
                    dpp = np.take(p, IP, axis=0) - np.take(p, JP, axis=0)
                    dist = np.sqrt(np.einsum("ij,ij->i", dpp, dpp))
                    dist = np.where(lp, dist, np.inf)
                    m = dist.min()
                    step_min = min(step_min, m)
                    if m < 2.0 * r_s:
                        for k in np.flatnonzero(dist < 2.0 * r_s):
                            collided_pairs.add((int(idx[IP[k]]), int(idx[JP[k]])))
                    in_cw = (F["cw"] >= 0) & (sp >= F["s_lo"]) & (sp <= F["s_hi"])
                    cross = in_cw[IP] & in_cw[JP] & (F["cw"][IP] != F["cw"][JP])
                    if np.any(cross):
                        step_cross = min(step_cross, dist[cross].min())
                # ---- finishing lines and ring exits
                fin = ~ring & (sp >= F["s_end"])
                if waypoint:
                    fin |= ~ring & (np.einsum("ij,ij->i", xi - F["A"], T) >= F["s_end"])
                if np.any(ring):
                    relp = p[ring] - F["A"][ring]
                    ahead = np.einsum("ij,ij->i", relp, F["exit_t"][ring]) > 0
                    lat = np.einsum("ij,ij->i", relp, F["exit_n"][ring])
                    fin[ring] = ahead & (lat >= F["exit_lo"][ring]) & (lat <= F["exit_hi"][ring])
                fin &= live
                if np.any(fin):
                    rows = np.flatnonzero(fin)
                    g = idx[rows]
                    ptr[g] += 1
                    done = ptr[g] >= seq_start[g + 1]
                    if np.any(done):
                        gd = g[done]
                        status[gd] = 2
                        t_arrive[gd] = now
                        live[rows[done]] = False
                    keep = rows[~done]
                    if len(keep):
                        newleg = seq[ptr[idx[keep]]]
                        for k in _FIELDS3 + _FIELDS1:
                            F[k][keep] = getattr(legs, k)[newleg]
                        F["C"][keep] = centre_of_node[F["node"][keep]]
            # ---- containment (end of period, on p)
            out = live & ~volumes.in_airway(p, F["airway"])
            for check, key in ((volumes.in_cylinder, "node2"), (volumes.in_cylinder, "node"),
                               (volumes.in_airway, "airway2")):
                if np.any(out):
                    rows = np.flatnonzero(out)
                    out[rows[check(p[rows], F[key][rows])]] = False
            if np.any(out):
                ever_out[idx[out]] = True
            p_all[idx] = p
            v_all[idx] = v
            p_all[idx[~live]] = np.nan
            min_sep = min(min_sep, step_min)
            min_cross = min(min_cross, step_cross)
            cur_mode = F["mode"]
        t = (step + 1) * dt
        series_t.append(t)
        series_min.append(step_min)
        series_cross.append(step_cross)
        series_n.append(int(np.sum(status == 1)))
        series_wall.append(time.perf_counter() - step_wall0)
        if step % sample_every == 0:
            fl = np.flatnonzero(status == 1)
            if len(fl) >= 2:
                dd, _ = cKDTree(p_all[fl]).query(p_all[fl], k=2)
                exact = float(dd[:, 1].min())
                min_sep = min(min_sep, exact)
            else:
                exact = math.nan
            modes = np.where(status == 0, WAITING, ARRIVED).astype(np.int8)
            if na:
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
    ok = completed == N and collisions == 0 and violations == 0 and cross_ok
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
        "r_a_m": r_a,
        "r_s_m": r_s,
        "collision_distance_m": 2.0 * r_s,
        "search_radius_m": list_r,
        "dt_s": dt,
        "substeps": n_sub,
        "mode": settings.mode,
        "hub": settings.hub,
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
    log.info("simulate: %d UAVs, %d arrived, min separation %s m, %d collisions, %d containment violations, "
             "%d steps x %d sub-steps in %.2f s", N, completed, metrics["min_separation_m"], collisions, violations,
             step, n_sub, wall)
    return SimulationResult(metrics=metrics, series=series, traffic=traffic_out, settings=settings.to_dict())
