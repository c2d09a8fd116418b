"""Departures: at most one UAV per airport and control period, when its departure point is clear."""

from __future__ import annotations

import numpy as np

from skydesign.simulate.neighbours import Slots
from skydesign.simulate.state import FLYING_UAV, WAITING_UAV, Fleet, Plan


def depart(plan: Plan, fleet: Fleet, slots: Slots, t: float, n_live: int) -> np.ndarray:
    """Let the first ready UAV of each airport leave when its point is clear; return those that left.

    A UAV is ready once ``depart_s <= t``; it leaves when its departure point is farther than
    ``clear_m = r_a + 2 v_max dt`` from every live UAV's true and filtered positions
    (`neighbours.Slots.clear_of`). It stands still at that point now, starts moving with the next
    period (``t_spawn = t + dt``) and joins the slots then.
    """
    ready = np.flatnonzero((fleet.status == WAITING_UAV) & (plan.depart_s <= t + 1e-12))
    if not len(ready):
        return np.zeros(0, dtype=np.int64)
    cand = ready[_first_of_each(plan.port_of[ready], int(plan.port_of.max()) + 1)]
    pts = plan.spawn_pt[cand]
    if n_live:
        ok = slots.clear_of(plan, pts)
    else:
        ok = np.ones(len(cand), dtype=bool)
    go = cand[ok]
    fleet.status[go] = FLYING_UAV
    fleet.p[go] = plan.spawn_pt[go]
    fleet.v[go] = 0.0
    fleet.t_spawn[go] = t + plan.dt_s
    return go


def _first_of_each(group: np.ndarray, n_groups: int) -> np.ndarray:
    """Position of the first element of each group present in ``group``, in group order (what
    ``np.unique(group, return_index=True)[1]`` gives, without its sort: O(n))."""
    first = np.full(n_groups, len(group))
    np.minimum.at(first, group, np.arange(len(group)))
    return first[first < len(group)]
