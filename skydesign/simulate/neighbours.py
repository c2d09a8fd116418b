"""The UAVs in flight ("slots") and their Verlet neighbour lists.

The lists hold every pair within ``list_r = r_a + skin`` of the reference positions (filtered
positions ``xi`` in ``PX``, true positions ``p`` in ``PP``), found by two k-d trees, and are kept
until some UAV could have moved ``skin / 2`` from its reference (`Slots.stale`, checked with the
distance it can still fly before the next check: ``|p'| = |v| <= v_max`` and ``|xi'| = |v_c| <=
v_max``). Until then a pair not listed is farther apart than ``list_r - skin = r_a`` in both ``xi``
and ``p``, so no avoidance term and no separation below ``r_a`` is missed. Departures are appended
with their departure point as reference (`append`: a pair of them with any UAV is listed when the
references are within ``list_r``, which keeps the same guarantee); arrivals stay in their slot,
switched off (``live = False``), until the next build (`rebuild`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from skydesign.simulate.state import LEG_FIELDS, Fleet, Plan

_NO_PAIRS = np.zeros((0, 2), dtype=np.int64)


def _rows3() -> np.ndarray:
    return np.zeros((0, 3))


@dataclass(eq=False)
class Slots:
    """The UAVs in flight between two list builds (rows = slots), their lists and trees.

    Attributes
    ----------
    idx : (k,) UAV of each slot; ``p, v`` its position and velocity; ``live`` False once arrived.
    vm, ak, ck, pr : per slot maximum speed, avoidance and curb gains, priority.
    F : the fields of each slot's current leg (`state.LEG_FIELDS`, plus ``C`` the centre of its
        node and ``prev`` the leg flown before, -1 for none).
    refx, refp : reference filtered and true positions of the lists.
    n_tree : slots present at the last build (the trees hold the live ones, ``tree_mem``).
    PX, PP : (m, 2) listed slot pairs on filtered and true positions.
    builds : number of list builds so far.
    """

    idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    p: np.ndarray = field(default_factory=_rows3)
    v: np.ndarray = field(default_factory=_rows3)
    live: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    vm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ak: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ck: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pr: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    F: dict | None = None
    refx: np.ndarray = field(default_factory=_rows3)
    refp: np.ndarray = field(default_factory=_rows3)
    n_tree: int = 0
    tree_x: cKDTree | None = None
    tree_p: cKDTree | None = None
    tree_mem: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    PX: np.ndarray = field(default_factory=lambda: _NO_PAIRS)
    PP: np.ndarray = field(default_factory=lambda: _NO_PAIRS)
    builds: int = 0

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

    def write_back(self, fleet: Fleet) -> None:
        """Copy the live slots' positions and velocities to the fleet's per-UAV arrays."""
        lv = self.live
        if np.any(lv):
            fleet.p[self.idx[lv]] = self.p[lv]
            fleet.v[self.idx[lv]] = self.v[lv]

    def dead_share(self) -> float:
        return 1.0 - float(self.live.mean()) if len(self.live) else 0.0

    def stale(self, plan: Plan, horizon_s: float) -> bool:
        """Whether some UAV could move beyond ``skin / 2`` of its reference within ``horizon_s``."""
        return bool(plan.kernel.stale(self.p, self.v, self.refx, self.refp, self.live, self.vm, plan.lrate,
                                      plan.half_skin, horizon_s))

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


def gather(plan: Plan, fleet: Fleet, g: np.ndarray) -> dict:
    """The slot rows of UAVs ``g``: state, gains and the fields of their current legs."""
    ptr = fleet.ptr
    leg = plan.seq[ptr[g]]
    F = {k: np.take(getattr(plan.legs, k), leg, axis=0) for k in LEG_FIELDS}
    F["C"] = plan.centre_of_node[F["node"]]
    F["prev"] = np.where(ptr[g] > plan.seq_start[g], plan.seq[np.maximum(ptr[g] - 1, 0)], -1)
    return dict(idx=g, p=fleet.p[g].copy(), v=fleet.v[g].copy(), live=np.ones(len(g), dtype=bool),
                vm=plan.vmax[g], ak=plan.avoid_k[g], ck=plan.curb_k[g], pr=plan.prio[g], F=F)


def build_lists(slots: Slots, plan: Plan) -> None:
    """Rebuild the trees and both pair lists on the current positions (same slots)."""
    slots.builds += 1
    slots.refx = slots.p + slots.v / plan.lrate
    slots.refp = slots.p.copy()
    mem = np.flatnonzero(slots.live)
    slots.n_tree = len(slots.idx)
    if len(mem):
        slots.tree_x, slots.tree_p, slots.tree_mem = cKDTree(slots.refx[mem]), cKDTree(slots.refp[mem]), mem
    else:
        slots.tree_x = slots.tree_p = None
        slots.tree_mem = mem
    if len(mem) >= 2:
        slots.PX = mem[slots.tree_x.query_pairs(plan.list_r, output_type="ndarray")]
        slots.PP = mem[slots.tree_p.query_pairs(plan.list_r, output_type="ndarray")]
    else:
        slots.PX = slots.PP = _NO_PAIRS


def rebuild(slots: Slots, plan: Plan, fleet: Fleet, new: np.ndarray) -> None:
    """Compact the slots to the live UAVs plus ``new`` (sorted by id) and build the lists."""
    slots.write_back(fleet)
    g = np.sort(np.concatenate([slots.idx[slots.live], new]))
    slots.set(gather(plan, fleet, g))
    build_lists(slots, plan)


def append(slots: Slots, plan: Plan, fleet: Fleet, new: np.ndarray) -> None:
    """Add just-departed UAVs (standing at their departure points) to the slots and lists.

    Sound without a rebuild: the lists then hold every pair whose *reference* positions (at the
    last build, or at departure for appended UAVs) are within ``list_r``; while every UAV stays
    within ``skin / 2`` of its own reference, a pair not listed is farther apart than
    ``list_r - skin = r_a``.
    """
    list_r = plan.list_r
    k0 = len(slots.idx)
    slots.extend(gather(plan, fleet, new))
    pts = slots.p[k0:]
    slots.refx = np.concatenate([slots.refx, pts])
    slots.refp = np.concatenate([slots.refp, pts])
    newslot = np.arange(k0, k0 + len(new))
    add_x, add_p = [slots.PX], [slots.PP]
    tn = cKDTree(pts)
    if slots.tree_x is not None:
        for tree, out in ((slots.tree_x, add_x), (slots.tree_p, add_p)):
            m = tn.sparse_distance_matrix(tree, list_r, output_type="ndarray")
            if len(m):
                out.append(np.column_stack([slots.tree_mem[m["j"]], newslot[m["i"]]]))
    # pairs with the UAVs appended since the build (and among the new ones): reference = departure point
    late = np.arange(slots.n_tree, k0 + len(new))
    m = tn.sparse_distance_matrix(cKDTree(slots.refp[late]), list_r, output_type="ndarray")
    a, b = newslot[m["i"]], late[m["j"]]
    keep = b < a  # each pair once (new vs earlier slot)
    if np.any(keep):
        pairs = np.column_stack([b[keep], a[keep]])
        add_x.append(pairs)
        add_p.append(pairs)
    slots.PX = np.concatenate(add_x) if len(add_x) > 1 else slots.PX
    slots.PP = np.concatenate(add_p) if len(add_p) > 1 else slots.PP


def refresh(slots: Slots, plan: Plan, fleet: Fleet, pending: np.ndarray) -> None:
    """Start of a period: last period's departures join; the lists are rebuilt when they could go
    stale within the period's first check interval or when most slots are dead."""
    if len(slots.idx) == 0 or slots.stale(plan, plan.check_every * plan.dts) or slots.dead_share() > 0.5:
        if len(slots.idx) or len(pending):
            rebuild(slots, plan, fleet, pending)
    elif len(pending):
        append(slots, plan, fleet, pending)
