"""One control period of the UAVs in flight: ``n_sub`` sub-steps, leg switching, end-of-period checks.

Each sub-step evaluates every term of the velocity command on all UAVs and listed pairs at once
(`skydesign.simulate.kernel`), integrates the zero-order hold, measures separations on the true
positions and flags the UAVs that finished their leg, which then switch to the next one (or arrive).
Containment, the lane check and the opposite-direction clearance run on the true positions at the
end of the period (`skydesign.simulate.metrics`).
"""

from __future__ import annotations

import math

import numpy as np

from skydesign.simulate.neighbours import Slots, build_lists
from skydesign.simulate.state import ARRIVED_UAV, Fleet, Plan, Tally


def pair_weights(slots: Slots, local: np.ndarray, kernel) -> tuple:
    """The listed pairs and their gains: ``(IX, JX, wf_i, wf_j, wn_i, wn_j, wq_i, wq_j)``, the gains by
    the kernel's ``weights`` (`skydesign.simulate.yielding.weights_numpy`) from the slots' priorities,
    the local right of way ``local`` and the avoidance gains."""
    IX, JX = slots.PX[:, 0], slots.PX[:, 1]
    return (IX, JX) + tuple(kernel.weights(IX, JX, slots.PP[:, 0], slots.PP[:, 1], slots.pr, local, slots.ak))


def _substep_args(plan: Plan, slots: Slots, vl: np.ndarray, W: tuple, fin: np.ndarray, hit: np.ndarray) -> tuple:
    """The arguments of `skydesign.simulate.kernel.substep_numpy` (and of the compiled sub-step)."""
    F = slots.F
    IX, JX, wf_i, wf_j, wn_i, wn_j, wq_i, wq_j = W
    return (slots.p, slots.v, slots.live, F["kind"], F["A"], F["t"], F["n"], F["b"], F["lat_lo"], F["lat_hi"],
            F["b_lo"], F["b_hi"], F["cyl_R"], F["C"], F["wp"], F["s_end"], F["exit_t"], F["exit_n"], F["exit_lo"],
            F["exit_hi"], F["cw"], F["s_lo"], F["s_hi"], slots.vm, vl, slots.ck, IX, JX, wf_i, wf_j, wn_i, wn_j,
            slots.PP[:, 0], slots.PP[:, 1], wq_i, wq_j, plan.consts, plan.waypoint, fin, hit)


def _switch_args(plan: Plan, fleet: Fleet, slots: Slots) -> tuple:
    """The arguments of `skydesign.simulate.kernel.switch_numpy` after ``rows, now_s``."""
    legs, table = slots.legs, plan.legs.rows
    return (slots.idx, fleet.ptr, plan.seq, plan.seq_start, fleet.status, fleet.t_arrive, fleet.p, slots.live, slots.prev,
            slots.until_vol, slots.until_lane, legs.vec, legs.sca, legs.ints, table.vec, table.sca, table.ints, ARRIVED_UAV)


def fly_period(plan: Plan, fleet: Fleet, slots: Slots, tally: Tally, t: float, local: np.ndarray,
               vl: np.ndarray) -> tuple[float, float]:
    """Fly the slots through one control period from time ``t``.

    ``local`` is the local right of way of each slot and ``vl`` the speed of its line term (its
    maximum speed times the give-way factor). Each sub-step is followed by the leg switches of the
    UAVs that finished their leg (the kernel's ``step``: the next leg, or arrival, the slot switched
    off). The lists are checked for staleness every ``check_every`` sub-steps and rebuilt (same
    slots) when needed. Collisions (pairs closer than ``2 r_s``) are added to ``tally.collided``.
    Returns the period's least separation among pairs within ``r_a``, and among such pairs in
    different carriageways (``inf`` if none).
    """
    step_min = step_cross = math.inf
    fin = np.zeros(len(slots.idx), dtype=bool)
    hit = np.zeros(len(slots.PP), dtype=bool)
    sub_args = _substep_args(plan, slots, vl, pair_weights(slots, local, plan.kernel), fin, hit)
    switch_args = _switch_args(plan, fleet, slots)
    n_sub, every = plan.n_sub, plan.check_every
    for sub in range(n_sub):
        if sub and sub % every == 0 and slots.stale(plan, min(every, n_sub - sub) * plan.dts):
            build_lists(slots, plan)  # same slots; the weights follow the new pairs
            hit = np.zeros(len(slots.PP), dtype=bool)
            sub_args = _substep_args(plan, slots, vl, pair_weights(slots, local, plan.kernel), fin, hit)
        m, mc = plan.kernel.step(sub_args, switch_args, t + (sub + 1) * plan.dts)
        slots.flown_s += plan.dts
        step_min = min(step_min, m)
        step_cross = min(step_cross, mc)
        if m < 2.0 * plan.r_s:
            for k in np.flatnonzero(hit):
                a, b = int(slots.idx[slots.PP[k, 0]]), int(slots.idx[slots.PP[k, 1]])
                tally.collided.add((min(a, b), max(a, b)))
    return step_min, step_cross


def check_volumes(plan: Plan, fleet: Fleet, slots: Slots, tally: Tally, now_s: float) -> None:
    """End of a period (at ``now_s``), on the true positions: containment, the lane check and the
    opposite clearance."""
    F, p, live = slots.F, slots.p, slots.live
    out = plan.kernel.outside(plan.volumes, p, live, F["airway"], F["node2"], F["node"], F["airway2"], slots.vm,
                              slots.until_vol, now_s)
    if np.any(out):
        fleet.ever_out[slots.idx[out]] = True
    off, depth = plan.kernel.out_of_lane(plan.volumes, p, live, F, plan.legs, plan.hand, slots.vm, slots.until_lane, now_s)
    if np.any(off):
        fleet.ever_off_lane[slots.idx[off]] = True
        tally.lane_depth = max(tally.lane_depth, depth)
    PP = slots.PP
    tally.min_opposite = min(tally.min_opposite, plan.kernel.opposite(p, live, F, PP[:, 0], PP[:, 1], plan.r_a))
