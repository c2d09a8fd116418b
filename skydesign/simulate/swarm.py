"""The swarm run: plan, then control periods of departures, neighbour lists and the step; results.

One control period ``dt`` is: last period's departures join the UAVs in flight and the neighbour
lists are refreshed (`skydesign.simulate.neighbours`), departures (at most one per airport, when
its departure point is clear: `skydesign.simulate.departures`), the local right of way and the
give-way factor (`skydesign.simulate.yielding`), then ``n_sub`` sub-steps of the zero-order-hold
update, each evaluating every term on all UAVs and pairs at once, measuring separations on ``p``
and switching legs, and the containment checks at the end of the period (`skydesign.simulate.step`).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from skydesign.design import Design
from skydesign.errors import InputError
from skydesign.simulate.departures import depart
from skydesign.simulate.kernel import choose
from skydesign.simulate.legs import LegBuilder
from skydesign.simulate.metrics import METRIC_KEYS, SimulationResult, Volumes, clean
from skydesign.simulate.neighbours import Slots, refresh
from skydesign.simulate.record import Recorder
from skydesign.simulate.settings import MAX_SUBSTEPS, SwarmSettings, substep_problem, substeps
from skydesign.simulate.state import ARRIVED_UAV, FLYING_UAV, Fleet, Plan, Tally
from skydesign.simulate.step import check_volumes, fly_period
from skydesign.simulate.traffic import Traffic, make_traffic

log = logging.getLogger("skydesign")

#: Sideways share of the avoidance term of a UAV straight behind (toward its left) or straight
#: ahead (toward its right) of another one.
OVERTAKE_SHARE = 0.5

#: Share of the avoidance band ``r_a - 2 r_s`` (from its inner edge) in which the lag barrier on
#: true positions acts (`skydesign.simulate.control.lag_barrier`).
LAG_BAND_SHARE = 0.25

#: The lists are rebuilt before the fastest UAV can have flown this long from its reference
#: position (skin = 2 v_max SKIN_TIME_S): at 10 m/s a 5 m skin, rebuilt every ~4 periods of 0.05 s.
SKIN_TIME_S = 0.25


def route_lengths(xyz: np.ndarray, routes) -> np.ndarray:
    """(N,) length of each route (node index arrays): the sum of its airways' centre-line lengths."""
    nodes = np.concatenate([np.asarray(r, dtype=np.int64) for r in routes])
    ends = np.cumsum([len(r) for r in routes])
    hop = np.ones(len(nodes) - 1, dtype=bool)
    hop[ends[:-1] - 1] = False  # no hop from one route's arrival to the next one's departure
    hop_len = np.linalg.norm(xyz[nodes[1:][hop]] - xyz[nodes[:-1][hop]], axis=1)
    hop_end = np.cumsum([len(r) - 1 for r in routes])
    return np.array([hop_len[a:b].sum() for a, b in zip(np.r_[0, hop_end[:-1]], hop_end)])


def _plan(design: Design, settings: SwarmSettings, traffic: Traffic, r_s: float, route_len: np.ndarray) -> Plan:
    """Legs, departure points, gains and the step's constants of a run (``route_len``: each route's
    length, `route_lengths`)."""
    r_a = float(design.params.r_a)
    waypoint = settings.mode == "waypoint"
    spacing = (settings.waypoint_spacing_m or 10.0 * r_a) if waypoint else None
    vmax = traffic.speed_max_mps
    v_top = float(vmax.max())
    dt = float(settings.dt_s)
    lrate = float(settings.l_per_s)
    n_sub = substeps(settings, v_top, r_a, r_s)
    if n_sub > MAX_SUBSTEPS:
        raise InputError(substep_problem(settings, v_top, r_a, r_s))
    dts = dt / n_sub
    builder = LegBuilder(design, settings.hub, settings.rotation, spacing, handoff_lead_m=v_top * (1.0 / lrate + dts))
    seq, seq_start = builder.routes_legs(traffic.routes)
    legs = builder.table()
    first_legs, first_of = np.unique(seq[seq_start[:-1]], return_inverse=True)
    spawn_pt = np.array([builder.spawn_point(int(leg)) for leg in first_legs]).reshape(-1, 3)[first_of.ravel()]
    origin = np.array([r[0] for r in traffic.routes], dtype=np.int64)
    a_zoh = math.exp(-lrate * dts)
    b_zoh = -math.expm1(-lrate * dts) / lrate  # (1 - a) / l without cancellation when l dt_sub is tiny
    # Verlet lists: pairs within r_a + skin of the reference positions, rebuilt before any UAV can
    # have moved skin / 2 from its reference (|p'| = |v| <= v_max and |xi'| = |v_c| <= v_max)
    half_skin = v_top * SKIN_TIME_S
    check_every = min(max(1, int(0.5 * SKIN_TIME_S / dts)), n_sub)  # sub-steps between checks (v_max h <= skin / 4)
    r_near = 2.0 * r_s + 0.5 * (r_a - 2.0 * r_s)
    # the lag barrier on true positions (control.lag_barrier) acts last, in the innermost quarter of
    # the band: a safety barrier, it leaves who yields to the priorities and right of way
    r_lag = 2.0 * r_s + LAG_BAND_SHARE * (r_a - 2.0 * r_s)
    r_capture = float(settings.waypoint_capture_m or r_a)
    consts = np.array([lrate, dts, a_zoh, b_zoh, r_s, r_a, r_near, OVERTAKE_SHARE, 0.5 / dts, r_lag, r_capture,
                       builder.hand])
    return Plan(legs=legs, seq=seq, seq_start=seq_start, spawn_pt=spawn_pt, port_of=np.unique(origin, return_inverse=True)[1],
                depart_s=traffic.depart_s, volumes=Volumes.of(design), vmax=vmax, v_top=v_top,
                avoid_k=settings.avoid_gain * vmax, curb_k=settings.curb_gain * vmax, prio=traffic.priority, dt_s=dt,
                dts=dts, n_sub=n_sub, lrate=lrate, r_a=r_a, r_s=r_s, hand=builder.hand, waypoint=waypoint,
                paper_rotary=settings.hub == "rotary-paper", half_skin=half_skin, list_r=r_a + 2.0 * half_skin,
                check_every=check_every, clear_m=r_a + 2.0 * v_top * dt, consts=consts,
                kernel=choose(traffic.n, _expected_periods(settings, traffic, route_len)))


def _expected_periods(settings: SwarmSettings, traffic: Traffic, route_len: np.ndarray) -> float:
    """Control periods until the last UAV would arrive unhindered (its departure time plus its route
    at its top speed), within the duration set: what the kernel's choice weighs (`kernel.choose`)."""
    if not traffic.n:
        return 0.0
    last_s = float(np.max(traffic.depart_s + route_len / traffic.speed_max_mps))
    if settings.duration_s is not None:
        last_s = min(last_s, float(settings.duration_s))
    return last_s / float(settings.dt_s)


def _duration(settings: SwarmSettings, traffic: Traffic, plan: Plan, route_len: np.ndarray) -> float:
    """The simulated time limit: the setting, or long enough for the last departure's queue and the
    longest route at the slowest speed (three times over) plus 10 s."""
    if settings.duration_s is not None:
        return float(settings.duration_s)
    queue = np.bincount(np.array([r[0] for r in traffic.routes], dtype=np.int64)).max()
    vmax = traffic.speed_max_mps
    return float(traffic.depart_s.max() + queue * 2.0 * plan.clear_m / vmax.min() + 3.0 * (route_len / vmax).max()
                 + 10.0)


def _yielding(plan: Plan, slots: Slots) -> tuple[np.ndarray, np.ndarray]:
    """The local right of way of each slot and the speed of its line term (`skydesign.simulate.yielding`)."""
    F = slots.F
    return plan.kernel.yielding(slots.p, slots.v, F["A"], F["t"], F["cw"], F["s_lo"], F["kind"], slots.live, slots.vm,
                                slots.PX[:, 0], slots.PX[:, 1], plan.lrate, plan.r_s, plan.r_a, plan.hand,
                                plan.paper_rotary)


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
    r_a = float(design.params.r_a)
    r_s = float(settings.r_s_m) if settings.r_s_m is not None else r_a / 3.0
    rng = rng if rng is not None else np.random.default_rng(settings.seed)
    traffic = make_traffic(design.network, settings, r_a, rng)
    route_len = route_lengths(design.network.xyz, traffic.routes) if traffic.n else np.zeros(0)
    plan = _plan(design, settings, traffic, r_s, route_len)
    duration = _duration(settings, traffic, plan, route_len)
    n_steps_max = int(math.ceil(duration / plan.dt_s - 1e-9))
    sample_every = max(1, int(round(1.0 / (settings.sample_hz * plan.dt_s))))
    fleet, tally, slots, rec = Fleet.start(plan), Tally(), Slots(), Recorder(settings.record_trajectory)
    pending = np.zeros(0, dtype=np.int64)  # departed last period: they join now
    t, step, last_report = 0.0, 0, -1.0
    while step < n_steps_max and np.count_nonzero(fleet.status != ARRIVED_UAV):
        step_wall0, step_cpu0 = time.perf_counter(), time.process_time()
        refresh(slots, plan, fleet, pending)
        n_live = int(np.count_nonzero(slots.live))
        pending = depart(plan, fleet, slots, t, n_live)
        step_min = step_cross = math.inf
        if n_live:
            local, vl = _yielding(plan, slots)
            step_min, step_cross = fly_period(plan, fleet, slots, tally, t, local, vl)
            check_volumes(plan, fleet, slots, tally, (step + 1) * plan.dt_s)
            tally.min_sep = min(tally.min_sep, step_min)
            tally.min_cross = min(tally.min_cross, step_cross)
        t = (step + 1) * plan.dt_s
        rec.period(t, step_min, step_cross, int(np.count_nonzero(fleet.status == FLYING_UAV)), time.perf_counter() - step_wall0,
                   time.process_time() - step_cpu0)
        if step % sample_every == 0:
            rec.sample(t, plan, fleet, slots, tally)
        step += 1
        if progress is not None and (t / duration - last_report >= 0.02):
            last_report = t / duration
            progress(min(1.0, t / duration), f"t = {t:.1f} s, {int(np.count_nonzero(fleet.status == ARRIVED_UAV))}/{plan.n} arrived")
    wall = time.perf_counter() - wall0
    metrics = _metrics(settings, plan, traffic, fleet, tally, slots, t=t, steps=step, wall_s=wall, duration_s=duration)
    log.info("simulate: %d UAVs, %d arrived, min separation %s, %d collisions, %d containment violations, "
             "%d steps x %d sub-steps in %.2f s", plan.n, metrics["completed"],
             "n/a" if metrics["min_separation_m"] is None else f"{metrics['min_separation_m']:.3f} m",
             metrics["collisions"], metrics["containment_violations"], step, plan.n_sub, wall)
    return SimulationResult(metrics=metrics, series=rec.series(plan.n), traffic=_traffic_out(design, traffic, fleet),
                            settings=settings.to_dict())


def _metrics(settings: SwarmSettings, plan: Plan, traffic: Traffic, fleet: Fleet, tally: Tally, slots: Slots, *,
             t: float, steps: int, wall_s: float, duration_s: float) -> dict:
    """The `SimulationResult.metrics` of a finished run (``t`` the simulated time)."""
    r_a, N, status = plan.r_a, plan.n, fleet.status
    completed = int(np.sum(status == ARRIVED_UAV))
    collisions = len(tally.collided)
    violations = int(fleet.ever_out.sum())
    travel = fleet.t_arrive - fleet.t_spawn
    cross_ok = (not math.isfinite(tally.min_cross)) or tally.min_cross > r_a
    opposite_ok = (not math.isfinite(tally.min_opposite)) or tally.min_opposite > r_a
    off_lane = int(fleet.ever_off_lane.sum())
    ok = completed == N and collisions == 0 and violations == 0 and cross_ok and off_lane == 0 and opposite_ok
    high = plan.prio > 0
    metrics = {
        "status": "pass" if ok else "fail",
        "uavs": N,
        "completed": completed,
        "duration_s": clean(t),
        "min_separation_m": clean(tally.min_sep),
        "min_separation_cross_m": clean(tally.min_cross),
        "collisions": collisions,
        "containment_violations": violations,
        "throughput_per_min": clean(completed * 60.0 / t) if t > 0 else None,
        "mean_travel_time_s": clean(np.nanmean(travel)) if completed else None,
        "steps": steps,
        "wall_s": clean(wall_s),
        # extras
        "lane_violations": off_lane,
        "lane_excursion_max_m": tally.lane_depth,
        "min_separation_opposite_m": clean(tally.min_opposite),
        "mean_travel_time_high_priority_s": clean(np.nanmean(travel[high])) if np.any(high & (status == 2)) else None,
        "mean_travel_time_other_s": clean(np.nanmean(travel[~high])) if np.any(~high & (status == 2)) else None,
        "high_priority_uavs": int(high.sum()),
        "r_a_m": r_a,
        "r_s_m": plan.r_s,
        "collision_distance_m": 2.0 * plan.r_s,
        "search_radius_m": plan.list_r,
        "list_builds": slots.builds,
        "kernel": plan.kernel.name,
        "dt_s": plan.dt_s,
        "substeps": plan.n_sub,
        "mode": settings.mode,
        "hub": settings.hub,
        "rotation": settings.rotation,
        "seed": settings.seed,
        "duration_limit_s": duration_s,
        "mean_wait_s": clean(np.nanmean(fleet.t_spawn - traffic.depart_s)) if np.any(np.isfinite(fleet.t_spawn)) else None,
        "real_time_factor": clean(t / wall_s) if wall_s > 0 else None,
    }
    assert tuple(metrics)[: len(METRIC_KEYS)] == METRIC_KEYS
    return metrics


def _traffic_out(design: Design, traffic: Traffic, fleet: Fleet) -> dict:
    ids = design.network.node_ids
    return {
        "routes": [[ids[i] for i in r] for r in traffic.routes],
        "speed_max_mps": traffic.speed_max_mps.copy(),
        "priority": traffic.priority.copy(),
        "depart_s": traffic.depart_s.copy(),
        "spawn_s": fleet.t_spawn,
        "arrive_s": fleet.t_arrive,
    }
