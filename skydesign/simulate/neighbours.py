"""The UAVs in flight ("slots") and their Verlet neighbour lists.

The lists hold every pair within ``list_r = r_a + skin`` of the reference positions (filtered
positions ``xi`` in ``PX``, true positions ``p`` in ``PP``), found by the kernel's neighbour search
(`kernel.Kernel`: a cell grid when compiled, k-d trees otherwise) and put in the canonical order of
`kernel.canonical_pairs` (the kernel's ``canonical``). They are kept until some UAV could have moved ``skin / 2`` from its
reference (`Slots.stale`, checked with the distance it can still fly before the next check: ``|p'| =
|v| <= v_max`` and ``|xi'| = |v_c| <= v_max``). Until then a pair not listed is farther apart than
``list_r - skin = r_a`` in both ``xi`` and ``p``, so no avoidance term and no separation below
``r_a`` is missed. Departures are appended with their departure point as reference (`append`: a
pair of them with any UAV is listed when the references are within ``list_r``, which keeps the same
guarantee); arrivals stay in their slot, switched off (``live = False``), until the slots are
compacted (`rebuild`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skydesign.simulate.legs import LegRows
from skydesign.simulate.state import Fleet, Plan

_NO_PAIRS = np.zeros((0, 2), dtype=np.int64)

#: Relative slack of `Slots.stale`'s bound from the time flown: far above the rounding of positions
#: of a few kilometres, far below any skin.
STALE_SLACK = 1e-9


def _rows3() -> np.ndarray:
    return np.zeros((0, 3))


@dataclass(eq=False)
class Slots:
    """The UAVs in flight between two list builds (rows = slots), their lists and trees.

    Attributes
    ----------
    idx : (k,) UAV of each slot; ``p, v`` its position and velocity; ``live`` False once arrived.
    vm, ak, ck, pr : per slot maximum speed, avoidance and curb gains, priority.
    legs : each slot's copy of its current leg's row (`legs.LegRows`; a ring leg's ``t`` and ``n``
        are rewritten in flight); ``prev`` the leg flown before (-1 for none); ``F`` the fields
        of ``legs`` by name (contiguous views) and ``prev``.
    until_vol, until_lane : per slot, the time until which its UAV is certainly still inside its
        volumes and its lane (the compiled checks' margins, `kernel.Kernel`); -inf: check it.
    refx, refp : reference filtered and true positions of the lists.
    mem : the slots live at the last build; ``index_x, index_p`` the kernel's index of their
        references (None when there were none); ``n_index`` the slots present at that build (those
        after it were appended since).
    PX, PP : (m, 2) listed slot pairs on filtered and true positions.
    flown_s : time flown since the last build (appended UAVs have flown less since their reference).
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
    legs: LegRows = field(default_factory=LegRows.zeros)
    prev: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    until_vol: np.ndarray = field(default_factory=lambda: np.zeros(0))
    until_lane: np.ndarray = field(default_factory=lambda: np.zeros(0))
    F: dict = field(default_factory=dict)
    refx: np.ndarray = field(default_factory=_rows3)
    refp: np.ndarray = field(default_factory=_rows3)
    mem: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    index_x: object = None
    index_p: object = None
    n_index: int = 0
    PX: np.ndarray = field(default_factory=lambda: _NO_PAIRS)
    PP: np.ndarray = field(default_factory=lambda: _NO_PAIRS)
    flown_s: float = 0.0
    builds: int = 0

    _ROWS = ("idx", "p", "v", "live", "vm", "ak", "ck", "pr", "prev", "until_vol", "until_lane")

    def set(self, d: dict) -> None:
        for k in self._ROWS:
            setattr(self, k, d[k])
        self.legs = d["legs"]
        self.F = {**self.legs.fields(), "prev": self.prev}

    def extend(self, d: dict) -> None:
        self.set({**{k: np.concatenate([getattr(self, k), d[k]]) for k in self._ROWS}, "legs": self.legs.concat(d["legs"])})

    def write_back(self, fleet: Fleet) -> None:
        """Copy the live slots' positions and velocities to the fleet's per-UAV arrays."""
        rows = np.flatnonzero(self.live)
        if len(rows):  # np.take and flat rows: a third of the time of boolean-mask indexing
            g = self.idx[rows]
            fleet.p[g] = np.take(self.p, rows, axis=0)
            fleet.v[g] = np.take(self.v, rows, axis=0)

    def dead_share(self) -> float:
        return 1.0 - np.count_nonzero(self.live) / len(self.live) if len(self.live) else 0.0

    def stale(self, plan: Plan, horizon_s: float) -> bool:
        """Whether some UAV could move beyond ``skin / 2`` of its reference within ``horizon_s``.

        No UAV has moved more than ``v_max flown_s`` from its reference (``|p'|, |xi'| <= v_max``), so
        while ``v_top (flown_s + horizon_s)`` is short of the half skin (with a relative slack for
        the rounding of the positions) the answer is no without the pass over the slots.
        """
        if plan.v_top * (self.flown_s + horizon_s) < plan.half_skin * (1.0 - STALE_SLACK):
            return False
        return bool(plan.kernel.stale(self.p, self.v, self.refx, self.refp, self.live, self.vm, plan.lrate,
                                      plan.half_skin, horizon_s))

    def clear_of(self, plan: Plan, pts: np.ndarray) -> np.ndarray:
        """Whether each point is farther than ``plan.clear_m`` from every live UAV's ``p`` and ``xi``.

        Exact on the current positions: the index (built on the references) gives every UAV within
        ``clear_m + skin / 2`` of the point, a superset of those within ``clear_m`` now.
        """
        ok = np.ones(len(pts), dtype=bool)
        K, clear_m = plan.kernel, plan.clear_m

        def check(rows, slots, use_xi):
            pos = self.p[slots] + self.v[slots] / plan.lrate if use_xi else self.p[slots]
            d = pos - pts[rows]
            bad = self.live[slots] & (np.sqrt(np.sum(d * d, axis=1)) <= clear_m)
            ok[rows[bad]] = False

        if self.index_p is not None:
            for index, use_xi in ((self.index_p, False), (self.index_x, True)):
                rows, j = K.near(index, pts, clear_m + plan.half_skin)
                check(rows, self.mem[j], use_xi)
        late = np.arange(self.n_index, len(self.idx))
        if len(late):
            for use_xi in (False, True):
                pos = self.p[late] + self.v[late] / plan.lrate if use_xi else self.p[late]
                rows, j = K.near(K.index(pos, plan.list_r), pts, clear_m * 1.001 + 1e-9)
                check(rows, late[j], use_xi)
        return ok


def gather(plan: Plan, fleet: Fleet, g: np.ndarray) -> dict:
    """The slot rows of UAVs ``g``: state, gains and the fields of their current legs."""
    ptr = fleet.ptr
    prev = np.where(ptr[g] > plan.seq_start[g], plan.seq[np.maximum(ptr[g] - 1, 0)], -1)
    return dict(idx=g, p=fleet.p[g].copy(), v=fleet.v[g].copy(), live=np.ones(len(g), dtype=bool),
                vm=plan.vmax[g], ak=plan.avoid_k[g], ck=plan.curb_k[g], pr=plan.prio[g], prev=prev,
                until_vol=np.full(len(g), -np.inf), until_lane=np.full(len(g), -np.inf),
                legs=plan.legs.rows.take(plan.seq[ptr[g]]))


def build_lists(slots: Slots, plan: Plan) -> None:
    """Build both pair lists on the current positions of the live slots (same slots)."""
    slots.builds += 1
    slots.flown_s = 0.0
    slots.refx = slots.p + slots.v / plan.lrate
    slots.refp = slots.p.copy()
    mem = np.flatnonzero(slots.live)
    slots.mem, slots.n_index = mem, len(slots.idx)
    slots.index_x = slots.index_p = None
    slots.PX = slots.PP = _NO_PAIRS
    if not len(mem):
        return
    K, r = plan.kernel, plan.list_r
    slots.index_x, slots.index_p = K.index(slots.refx[mem], r), K.index(slots.refp[mem], r)
    if len(mem) >= 2:
        slots.PX = K.canonical(mem[K.pairs(slots.index_x, r)], slots.idx)
        slots.PP = K.canonical(mem[K.pairs(slots.index_p, r)], slots.idx)


def slot_order(plan: Plan, fleet: Fleet, g: np.ndarray) -> np.ndarray:
    """UAVs ``g`` (sorted ids) in the order of their slots: grouped by the mode of their current leg
    (highway, transit, rotary), by id within a group.

    The per-UAV passes then take the same branches over long runs of slots (a sub-step 13 % faster
    than in id order, measured on a captured 10,000-UAV state). No result depends on the slot
    order: pair terms are summed in the canonical order of the UAV ids (`kernel.canonical_pairs`),
    everything else is per UAV or a minimum.
    """
    return g[np.argsort(plan.legs.mode[plan.seq[fleet.ptr[g]]], kind="stable")]


def rebuild(slots: Slots, plan: Plan, fleet: Fleet, new: np.ndarray) -> None:
    """Compact the slots to the live UAVs plus ``new`` (in `slot_order`) and build the lists."""
    slots.write_back(fleet)
    g = slot_order(plan, fleet, np.sort(np.concatenate([slots.idx[slots.live], new])))
    slots.set(gather(plan, fleet, g))
    build_lists(slots, plan)


def append(slots: Slots, plan: Plan, fleet: Fleet, new: np.ndarray) -> None:
    """Add just-departed UAVs (standing at their departure points) to the slots and lists.

    Sound without a rebuild: the lists then hold every pair whose *reference* positions (at the
    last build, or at departure for appended UAVs) are within ``list_r``; while every UAV stays
    within ``skin / 2`` of its own reference, a pair not listed is farther apart than
    ``list_r - skin = r_a``.
    """
    K, r = plan.kernel, plan.list_r
    k0 = len(slots.idx)
    slots.extend(gather(plan, fleet, new))
    pts = slots.p[k0:]
    slots.refx = np.concatenate([slots.refx, pts])
    slots.refp = np.concatenate([slots.refp, pts])
    newslot = np.arange(k0, k0 + len(new))
    add_x, add_p = [slots.PX], [slots.PP]
    if slots.index_x is not None:
        for index, out in ((slots.index_x, add_x), (slots.index_p, add_p)):
            i, j = K.near(index, pts, r)
            out.append(np.column_stack([slots.mem[j], newslot[i]]))
    # pairs with the UAVs appended since the build (and among the new ones): reference = departure point
    late = np.arange(slots.n_index, k0 + len(new))
    i, j = K.near(K.index(slots.refp[late], r), pts, r)
    a, b = newslot[i], late[j]
    keep = b < a  # each pair once (new vs earlier slot)
    pairs = np.column_stack([b[keep], a[keep]])
    slots.PX = K.canonical(np.concatenate(add_x + [pairs]), slots.idx)
    slots.PP = K.canonical(np.concatenate(add_p + [pairs]), slots.idx)


def refresh(slots: Slots, plan: Plan, fleet: Fleet, pending: np.ndarray) -> None:
    """Start of a period: last period's departures join; the lists are built again when they could
    go stale within the period's first check interval (the slots compacted then if some have
    arrived), and the slots compacted whenever most have arrived."""
    stale = len(slots.idx) > 0 and slots.stale(plan, plan.check_every * plan.dts)
    if len(slots.idx) == 0 or slots.dead_share() > 0.5 or (stale and not slots.live.all()):
        if len(slots.idx) or len(pending):
            rebuild(slots, plan, fleet, pending)
    elif stale:
        if len(pending):
            slots.extend(gather(plan, fleet, pending))
        build_lists(slots, plan)
    elif len(pending):
        append(slots, plan, fleet, pending)
