"""Which chains to keep: maximum coverage, one connected network, no conflict set complete.

Two methods on the same model (`Problem`):

- `greedy`: the network grows from a seed (the first vertiport, or the best chain): first the
  shortest conflict-free paths to the other vertiports, then, among the chains that touch it and
  complete no conflict, the one of largest ``(1 + new junctions covered) * class weight``, until none is left;
- `milp`: the integer program, solved by HiGHS (`scipy.optimize.milp`):

      max  sum_j y_j + eps sum_c weight_c x_c
      y_j <= sum_{c covers j} x_c                   (junction j covered)
      sum_{c in S} x_c <= |S| - 1                   (every conflict set S)
      z_v >= x_c (c at v),  z_v <= sum_{c at v} x_c (node v in the network); z_v = 1 at vertiports
      one root: sum_v r_v = 1, r_v <= z_v; single-commodity flow from the root: every node of the
      network takes one unit, flow only on kept chains (f <= N x_c): the network is connected.
"""

from __future__ import annotations

import bisect
import heapq
import itertools
import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix

from skydesign.geometry import ranges
from skydesign.plan.conflicts import Conflict, ConflictRows
from skydesign.plan.coverage import Coverage

#: Seeds the greedy selection grows a network from (the best chains by score); the best network is kept.
GREEDY_STARTS = 6


@dataclass(frozen=True, eq=False)
class Problem:
    """The selection model.

    Attributes
    ----------
    n_nodes : number of candidate intersections.
    ends : (c, 2) intersections at the ends of each chain.
    weight : (c,) class weight of each chain.
    length_m : (c,) length of each chain.
    cover : which chains cover which junctions: a `Coverage`, or a (c, J) sparse 0/1 matrix (chain c
        covers junction j).
    forced : intersections that must be in the network (vertiports).
    banned : chains that cannot be kept (chain -> rule).
    conflicts : conflict sets.
    static : conflict sets held as arrays (`ConflictRows`), numbered before ``conflicts``.
    base : a problem whose conflicts are the first of these (`with_conflicts`): its index is extended,
        not built again.
    """

    n_nodes: int
    ends: np.ndarray
    weight: np.ndarray
    length_m: np.ndarray
    cover: "Coverage | csr_matrix"
    forced: tuple = ()
    banned: dict = field(default_factory=dict)
    conflicts: tuple = ()
    static: ConflictRows = field(default_factory=ConflictRows.empty)
    base: "Problem | None" = field(default=None, repr=False)

    @property
    def n_chains(self) -> int:
        return len(self.ends)

    @property
    def n_conflicts(self) -> int:
        """Conflict sets held as rows: ``static``'s (its windows' left out), then ``conflicts``."""
        return self.static.n_rows + len(self.conflicts)

    def conflict(self, k: int) -> Conflict:
        """The ``k``-th conflict set held as a row: of ``static``, then of ``conflicts``."""
        return self.static.row(k) if k < self.static.n_rows else self.conflicts[k - self.static.n_rows]

    def conflict_sets(self):
        """Every conflict set in order (``static``, then ``conflicts``)."""
        return itertools.chain(self.static, self.conflicts)

    def with_conflicts(self, more) -> "Problem":
        """This problem with the conflicts ``more`` after its own (its index is reused)."""
        return replace(self, conflicts=self.conflicts + tuple(more), base=self)

    @cached_property
    def coverage(self) -> Coverage:
        """``cover`` as a `Coverage`."""
        return self.cover if isinstance(self.cover, Coverage) else Coverage.of_matrix(self.cover)

    @property
    def n_junctions(self) -> int:
        return self.cover.shape[1]

    @cached_property
    def index(self) -> "ProblemIndex":
        """The lookups the greedy selection needs, built once per problem (`ProblemIndex`)."""
        return ProblemIndex.of(self)


@dataclass(frozen=True, eq=False)
class ProblemIndex:
    """A `Problem`'s conflicts held as rows and its intersections as flat arrays (CSR: row ``i`` is
    ``x[start[i]:start[i + 1]]``).

    Attributes
    ----------
    conflicts_of, conflicts_start : per chain, the conflicts it is in (increasing).
    members, members_start : per conflict, its chains.
    size : (k,) chains per conflict.
    key : (k,) the order of each among every conflict, increasing: the static rows' keys (the
        windows' among them, `ConflictRows`), then ``next_key`` on.
    next_key : the key of a conflict added next (`extended`).
    at : per intersection, the chains that end there.
    ends : per chain, its two intersections as Python ints (the greedy loop reads them one chain at a time).
    """

    conflicts_of: np.ndarray
    conflicts_start: np.ndarray
    members: np.ndarray
    members_start: np.ndarray
    size: np.ndarray
    key: np.ndarray
    next_key: int
    at: tuple
    ends: list

    @cached_property
    def conflict_starts(self) -> list:
        """``conflicts_start`` as a Python list (read a chain at a time)."""
        return self.conflicts_start.tolist()

    @classmethod
    def of(cls, problem: "Problem") -> "ProblemIndex":
        if problem.base is not None:
            return problem.base.index.extended(problem.conflicts[len(problem.base.conflicts):], problem.n_chains)
        size, members, conflicts_of, conflicts_start = _static_rows(problem.static.members, problem.n_chains)
        at: list = [[] for _ in range(problem.n_nodes)]
        ends = problem.ends.tolist()
        for c, (a, b) in enumerate(ends):
            at[a].append(c)
            if b != a:
                at[b].append(c)
        key, key_end = problem.static.key, problem.static.key_end
        assert key is not None and key_end is not None  # ConflictRows.__post_init__ fills those not given
        static = cls(conflicts_of=conflicts_of, conflicts_start=conflicts_start, members=members,
                     members_start=np.r_[0, np.cumsum(size)], size=size, key=key, next_key=key_end, at=tuple(at), ends=ends)
        return static.extended(problem.conflicts, problem.n_chains) if problem.conflicts else static

    def extended(self, more, n_chains: int) -> "ProblemIndex":
        """The index with the conflicts ``more`` after this one's (each chain's new ones after its old)."""
        more = tuple(more)
        size, members, of, start = _conflict_rows(more, len(self.size), n_chains)
        old, new = np.diff(self.conflicts_start), np.diff(start)
        merged = np.r_[0, np.cumsum(old + new)]
        conflicts_of = np.empty(len(self.conflicts_of) + len(of), dtype=np.int64)
        chain = np.repeat(np.arange(n_chains), old)
        conflicts_of[np.arange(len(chain)) - self.conflicts_start[chain] + merged[chain]] = self.conflicts_of
        chain = np.repeat(np.arange(n_chains), new)
        conflicts_of[np.arange(len(chain)) - start[chain] + merged[chain] + old[chain]] = of
        key = np.r_[self.key, self.next_key + np.arange(len(more))]
        size = np.concatenate([self.size, size])
        return replace(self, conflicts_of=conflicts_of, conflicts_start=merged, members=np.concatenate([self.members, members]),
                       members_start=np.r_[0, np.cumsum(size)], size=size, key=key, next_key=self.next_key + len(more))


def _conflict_rows(conflicts, offset: int, n_chains: int):
    """(size, members) of each conflict and, per chain, the conflicts it is in (numbered from ``offset``,
    increasing) as CSR (indices, start)."""
    sets = [s.chains for s in conflicts]
    size = np.fromiter(map(len, sets), dtype=np.int64, count=len(sets))
    members = np.fromiter(itertools.chain.from_iterable(sets), dtype=np.int64, count=int(size.sum()))
    return _rows_index(size, members, offset, n_chains)


def _static_rows(rows: np.ndarray, n_chains: int):
    """`_conflict_rows` of `ConflictRows.members` (numbered from 0)."""
    live = rows >= 0
    return _rows_index(live.sum(axis=1), rows[live], 0, n_chains)


def _rows_index(size: np.ndarray, members: np.ndarray, offset: int, n_chains: int):
    """`_conflict_rows` of the conflicts' sizes and their members one after another."""
    owner = np.repeat(np.arange(len(size)), size) + offset
    order = np.argsort(members, kind="stable")  # owners are increasing: stable keeps them so per chain
    return size, members, owner[order], np.r_[0, np.cumsum(np.bincount(members, minlength=n_chains))]


@dataclass(frozen=True)
class Selection:
    """Kept chains and, for the others, the rule that kept each out (when one did)."""

    chains: tuple
    reasons: dict
    method: str
    covered: int
    bound: float | None = None
    status: str = ""


def covered_count(problem: Problem, chains) -> int:
    """Junctions covered by the chains."""
    if not len(chains) or problem.n_junctions == 0:
        return 0
    return int(np.count_nonzero(problem.coverage.covered_by(list(chains))))


# --------------------------------------------------------------------------- greedy
class _State:
    """A selection being grown: its chains and nodes, the junctions covered, and per chain the
    junctions it would newly cover (``gains``), its score ``(1 + gain) * weight`` and the key of the
    first conflict keeping it would complete (``armed``: of a row, or of a pair the static windows hold)."""

    #: ``armed`` of a chain no conflict blocks.
    FREE = np.iinfo(np.int64).max

    def __init__(self, problem: Problem):
        self.p = problem
        self.ix = problem.index
        self.sel: set = set()
        self.kept = np.zeros(problem.n_chains, dtype=bool)
        self.in_node = np.zeros(problem.n_nodes, dtype=bool)
        self.cov = problem.coverage
        self.covered = np.zeros(problem.n_junctions, dtype=bool)  # by position of the coverage's order
        self.gains = self.cov.counts()
        self.weight = np.asarray(problem.weight, dtype=float)
        self.scores = (1.0 + self.gains) * self.weight
        self.count = np.zeros(problem.n_conflicts, dtype=np.int64)
        self.armed = np.full(problem.n_chains, self.FREE, dtype=np.int64)
        self._arm(np.flatnonzero(self.ix.size == 1))
        self.at = self.ix.at

    def _arm(self, conflicts: np.ndarray) -> None:
        """Conflicts whose chains but one are kept: that one (not kept) is blocked by the first of them."""
        ix = self.ix
        if (ix.size[conflicts] == 2).all():  # pairs, the common case: the member not kept
            first = ix.members[ix.members_start[conflicts]]
            chain = np.where(self.kept[first], ix.members[ix.members_start[conflicts] + 1], first)
            np.minimum.at(self.armed, chain, ix.key[conflicts])
            return
        q, pos = ranges(ix.members_start[conflicts], ix.size[conflicts])
        chain = ix.members[pos]
        free = ~self.kept[chain]
        np.minimum.at(self.armed, chain[free], ix.key[conflicts[q[free]]])

    def blocker(self, c: int):
        """The conflict set that keeping ``c`` would complete (the first in the problem's order), or None."""
        if c in self.p.banned:
            return Conflict((c,), self.p.banned[c])
        key = self.armed[c]
        if key == self.FREE:
            return None
        k = int(np.searchsorted(self.ix.key, key))
        if k < len(self.ix.key) and self.ix.key[k] == key:
            return self.p.conflict(k)
        windows = self.p.static.windows
        assert windows is not None  # a key that is no row's was armed by windows.partners in `add`
        return windows.conflict(int(key))

    def unblocked(self) -> np.ndarray:
        """(c,) True for the chains `blocker` finds nothing against: no ban and no conflict armed."""
        free = self.armed == self.FREE
        free[np.fromiter(self.p.banned, dtype=np.int64, count=len(self.p.banned))] = False
        return free

    def score(self, c: int) -> float:
        return float(self.scores[c])

    def add(self, c: int) -> None:
        self.sel.add(c)
        self.kept[c] = True
        ix = self.ix
        lo, hi = ix.conflict_starts[c], ix.conflict_starts[c + 1]
        if hi > lo:
            ks = ix.conflicts_of[lo:hi]
            self.count[ks] += 1
            armed = ks[self.count[ks] == ix.size[ks] - 1]
            if len(armed):
                self._arm(armed)
        if self.p.static.windows is not None:
            partners, keys = self.p.static.windows.partners(c)
            free = ~self.kept[partners]
            np.minimum.at(self.armed, partners[free], keys[free])
        a, b = ix.ends[c]
        self.in_node[a] = self.in_node[b] = True
        pos = self.cov.positions(c)
        new = pos[~self.covered[pos]]
        if len(new):  # the chains covering them, with how many each (not a count over every chain)
            hit, lost = self.cov.covering(new)
            np.subtract.at(self.gains, hit, lost)
            self.covered[new] = True
            self.scores[hit] = (1.0 + self.gains[hit]) * self.weight[hit]


def greedy(problem: Problem, starts: int = GREEDY_STARTS, traces: dict | None = None) -> Selection:
    """The greedy selection (module docstring), from each of the ``starts`` best seeds; the one
    covering most junctions is kept (ties: the first seed). A selection that covers every junction
    some keepable chain covers (one no ban and no single-chain conflict rules out) cannot be beaten:
    the seeds after it are not grown. ``starts`` must be at least 1 (ValueError).

    ``traces`` (seed -> `GrowthTrace`, filled here) lets a later call on a problem with more
    conflicts resume each seed's growth where the new conflicts first change it (`GrowthTrace`):
    the selection is the one growing afresh gives."""
    if starts < 1:
        raise ValueError(f"greedy needs at least one seed to grow (starts = {starts})")
    if problem.n_chains == 0:
        return Selection((), {}, "greedy", 0)
    if problem.forced:
        return _grow(problem, None)
    st = _State(problem)
    c = np.flatnonzero(st.unblocked())  # no ban and no single-chain conflict
    seeds = c[np.lexsort((c, -np.asarray(problem.length_m, dtype=float)[c], -st.scores[c]))].tolist()  # best score, then longest
    if not seeds:
        return Selection((), {c: Conflict((c,), problem.banned.get(c, "")) for c in range(problem.n_chains)}, "greedy", 0)
    bound = covered_count(problem, seeds)
    best = _grow(problem, seeds[0], traces)
    for seed in seeds[1:starts]:
        if best.covered == bound:
            break
        sel = _grow(problem, seed, traces)
        if sel.covered > best.covered:
            best = sel
    return best


@dataclass
class GrowthTrace:
    """One growth of the greedy from a seed, as events numbered by the heap's pops.

    A problem with more conflicts after this one's (`Problem.with_conflicts`) grows the same way up to
    the pop at which keeping a chain first completes one of the new conflicts: until then every
    blocker is the same (the new conflicts come last in the order) and so is the heap. `_grow`
    resumes there from the state these events rebuild. The heap's pops depend only on its contents
    (its entries are numbered, so they differ), not on its layout.

    Attributes
    ----------
    conflicts, static : the conflicts of the problem grown (a prefix of the next one's) and its static
        rows (the same object).
    added, added_at : the chains kept, in order, and the pop that kept each (-1: the seed).
    entries, pushed_at, popped_at : every heap entry ``(-score, chain, number)`` (numbered in push
        order: the first heap may hold a chain twice, at its two ends), the pop after which it was
        pushed (-1: into the first heap) and the pop that took it out (`NEVER`: still in).
    reasons : ``(pop, chain, conflict or None)`` in order: the conflict that blocked the chain at that
        pop, or None when it was kept (its reason dropped).
    """

    #: ``popped_at`` of an entry still in the heap.
    NEVER = 1 << 62

    conflicts: tuple
    static: ConflictRows
    added: list = field(default_factory=list)
    added_at: list = field(default_factory=list)
    entries: list = field(default_factory=list)
    pushed_at: list = field(default_factory=list)
    popped_at: list = field(default_factory=list)
    reasons: list = field(default_factory=list)

    def resume_pop(self, problem: Problem) -> int | None:
        """The first pop at which growing on ``problem`` differs from this trace (`NEVER`: none), or
        None when it must grow afresh: ``problem`` does not extend the problem grown, or the seed
        alone completes one of its new conflicts."""
        n = len(self.conflicts)
        if problem.static is not self.static or len(problem.conflicts) < n or any(
                a is not b for a, b in zip(problem.conflicts, self.conflicts)):
            return None
        where = {c: i for i, c in enumerate(self.added)}
        never = first = len(self.added)
        for k in problem.conflicts[n:]:  # a conflict completes when the last of its chains is kept
            first = min(first, max(where.get(c, never) for c in k.chains))
        if first == never:
            return self.NEVER
        return None if first == 0 else self.added_at[first]

    def until(self, pop: int, problem: Problem) -> "GrowthTrace":
        """This trace's events before ``pop``, as the trace of growing on ``problem``."""
        kept = bisect.bisect_left(self.added_at, pop)
        pushed = bisect.bisect_left(self.pushed_at, pop)
        held = bisect.bisect_left(self.reasons, pop, key=lambda e: e[0])
        return GrowthTrace(problem.conflicts, problem.static, self.added[:kept], self.added_at[:kept],
                           self.entries[:pushed], self.pushed_at[:pushed],
                           [t if t < pop else self.NEVER for t in self.popped_at[:pushed]], self.reasons[:held])

    def replay(self, st: _State) -> tuple[list, set, dict]:
        """Keep this trace's chains in ``st``; the heap, the chains ever queued and the reasons at its end."""
        for c in self.added:
            st.add(c)
        reasons: dict = {}
        for _, c, why in self.reasons:
            if why is None:
                reasons.pop(c, None)
            else:
                reasons[c] = why
        heap = [e for e, t in zip(self.entries, self.popped_at) if t == self.NEVER]
        heapq.heapify(heap)
        return heap, {e[1] for e in self.entries}, reasons


def _grow(problem: Problem, seed: int | None, traces: dict | None = None) -> Selection:
    """Grow one network from ``seed`` (a chain), or from the vertiports when ``seed`` is None; with
    ``traces``, resume the growth ``traces[seed]`` recorded (`GrowthTrace`) and record this one there."""
    st = _State(problem)
    reasons: dict = {}
    old = traces.get(seed) if traces is not None and seed is not None else None
    pop_at = old.resume_pop(problem) if old is not None else None
    if old is not None and pop_at is not None:
        trace = old.until(pop_at, problem)
        heap, queued, reasons = trace.replay(st)
        t = pop_at - 1  # the pop before the one to make
    else:
        trace, heap, queued = _start(st, seed, reasons)
        t = -1
    if traces is not None and seed is not None:
        traces[seed] = trace
    scores, pop = st.scores, heapq.heappop

    def push(score: float, c: int) -> None:
        item = (score, c, len(trace.entries))
        trace.entries.append(item)
        trace.pushed_at.append(t)
        trace.popped_at.append(GrowthTrace.NEVER)
        heapq.heappush(heap, item)

    while heap:
        t += 1  # this pop's number
        _, c, i = pop(heap)
        trace.popped_at[i] = t
        if c in st.sel:
            continue
        s = float(scores[c])
        if heap and s < -heap[0][0] - 1e-12:
            push(-s, c)
            continue
        b = st.blocker(c)
        if b is not None:
            reasons[c] = b
            trace.reasons.append((t, c, b))
            continue
        reasons.pop(c, None)
        trace.reasons.append((t, c, None))
        trace.added.append(c)
        trace.added_at.append(t)
        new_nodes = [v for v in st.ix.ends[c] if not st.in_node[v]]
        st.add(c)
        for v in new_nodes:
            for d in st.at[v]:
                if d not in st.sel and d not in queued:
                    queued.add(d)
                    push(-st.score(d), d)
    for c in range(problem.n_chains):
        if c not in st.sel and c not in reasons:
            reasons[c] = None  # not reachable from the network without a conflict
    return Selection(tuple(sorted(st.sel)), reasons, "greedy", int(st.covered.sum()))


def _start(st: _State, seed: int | None, reasons: dict) -> tuple[GrowthTrace, list, set]:
    """Keep the seed in ``st`` (or, when None, the paths between the vertiports); its trace, the first
    heap (the chains at the network's nodes) and the chains queued."""
    p = st.p
    trace = GrowthTrace(p.conflicts, p.static)
    if seed is None:
        st.in_node[p.forced[0]] = True
        for f in p.forced[1:]:
            _connect(st, int(f), reasons)
    else:
        st.add(seed)
        trace.added.append(seed)
        trace.added_at.append(-1)
    first = (c for v in np.flatnonzero(st.in_node) for c in st.at[v] if c not in st.sel)
    heap = [(-st.score(c), c, i) for i, c in enumerate(first)]
    trace.entries += heap
    trace.pushed_at += [-1] * len(heap)
    trace.popped_at += [GrowthTrace.NEVER] * len(heap)
    heapq.heapify(heap)
    return trace, heap, {e[1] for e in heap}


def _connect(st: _State, target: int, reasons: dict, attempts: int = 20) -> bool:
    """Add the shortest path of addable chains from the network to ``target``."""
    skip: set = set()
    for _ in range(attempts):
        if st.in_node[target]:
            return True
        path = _shortest(st, target, skip)
        if path is None:
            return False
        for c in path:
            b = st.blocker(c)
            if b is not None:
                skip.add(c)
                reasons[c] = b
                break
            st.add(c)
    return bool(st.in_node[target])


def _shortest(st: _State, target: int, skip: set):
    p = st.p
    dist = {int(v): 0.0 for v in np.flatnonzero(st.in_node)}
    prev: dict = {}
    heap = [(0.0, v) for v in dist]
    heapq.heapify(heap)
    while heap:
        d, v = heapq.heappop(heap)
        if v == target:
            break
        if d > dist.get(v, math.inf):
            continue
        for c in st.at[v]:
            if c in st.sel or c in skip or st.blocker(c) is not None:
                continue
            a, b = st.ix.ends[c]
            u = b if a == v else a
            nd = d + float(p.length_m[c])
            if nd < dist.get(u, math.inf):
                dist[u] = nd
                prev[u] = (v, c)
                heapq.heappush(heap, (nd, u))
    if target not in dist:
        return None
    path = []
    v = target
    while v in prev:
        v, c = prev[v]
        path.append(c)
    return path[::-1]


# --------------------------------------------------------------------------- integer program
def milp_select(problem: Problem, time_limit_s: float = 20.0, eps: float | None = None) -> Selection:
    """The integer program (module docstring), by HiGHS; a time limit keeps the best found."""
    from scipy.optimize import Bounds, LinearConstraint, milp  # 0.2 s of imports the greedy does not need
    C, V, J = problem.n_chains, problem.n_nodes, problem.n_junctions
    if C == 0:
        return Selection((), {}, "milp", 0, status="empty")
    eps = 1.0 / (2.0 * (float(problem.weight.sum()) + 1.0)) if eps is None else eps
    # variable blocks: x (C), y (J), z (V), r (V), g (V, root supply), f+ (C), f- (C)
    ox, oy, oz, orr, og, ofp, ofm = 0, C, C + J, C + J + V, C + J + 2 * V, C + J + 3 * V, 2 * C + J + 3 * V
    n = 3 * C + J + 3 * V
    N = float(V)
    rows, cols, vals, lo, hi = [], [], [], [], []
    r = 0

    def row(entries, lb, ub):
        nonlocal r
        for cidx, val in entries:
            rows.append(r)
            cols.append(cidx)
            vals.append(val)
        lo.append(lb)
        hi.append(ub)
        r += 1

    cover = problem.coverage.to_csr().tocsc()
    for j in range(J):  # y_j - sum x_c <= 0
        cs = cover.indices[cover.indptr[j]:cover.indptr[j + 1]]
        row([(oy + j, 1.0)] + [(ox + int(c), -1.0) for c in cs], -np.inf, 0.0)
    for s in problem.conflict_sets():
        row([(ox + c, 1.0) for c in s.chains], -np.inf, len(s.chains) - 1)
    at: list[list[int]] = [[] for _ in range(V)]  # per intersection, the chains that end there
    for c, (a, b) in enumerate(problem.ends.tolist()):
        at[a].append(c)
        at[b].append(c)
        for v in (a, b):
            row([(oz + v, 1.0), (ox + c, -1.0)], 0.0, np.inf)
        row([(ofp + c, 1.0), (ox + c, -N)], -np.inf, 0.0)
        row([(ofm + c, 1.0), (ox + c, -N)], -np.inf, 0.0)
    for v in range(V):
        row([(oz + v, 1.0)] + [(ox + c, -1.0) for c in at[v]], -np.inf, 0.0)
        row([(orr + v, 1.0), (oz + v, -1.0)], -np.inf, 0.0)
        row([(og + v, 1.0), (orr + v, -N)], -np.inf, 0.0)
        # flow balance: inflow + g - outflow = z   (f+ runs ends[0] -> ends[1])
        entries = [(og + v, 1.0), (oz + v, -1.0)]
        for c in at[v]:
            a, b = (int(x) for x in problem.ends[c])
            entries += [(ofp + c, 1.0 if b == v else -1.0), (ofm + c, 1.0 if a == v else -1.0)]
        row(entries, 0.0, 0.0)
    row([(orr + v, 1.0) for v in range(V)], 1.0, 1.0)
    A = coo_matrix((vals, (rows, cols)), shape=(r, n)).tocsr()
    lb = np.zeros(n)
    ub = np.ones(n)
    ub[og:og + V] = N
    ub[ofp:] = N
    for c in problem.banned:
        ub[ox + c] = 0.0
    for v in problem.forced:
        lb[oz + int(v)] = 1.0
    integrality = np.zeros(n)
    integrality[ox:ox + C] = 1
    integrality[oz:oz + V] = 1
    integrality[orr:orr + V] = 1
    cost = np.zeros(n)
    cost[oy:oy + J] = -1.0
    cost[ox:ox + C] = -eps * problem.weight
    res = milp(cost, constraints=LinearConstraint(A, lo, hi), integrality=integrality, bounds=Bounds(lb, ub),
               options={"time_limit": float(time_limit_s), "disp": False})
    if res.x is None:
        return Selection((), {}, "milp", 0, status=str(res.message))
    chains = tuple(int(c) for c in np.flatnonzero(res.x[ox:ox + C] > 0.5))
    bound = getattr(res, "mip_dual_bound", None)
    bound = None if bound is None or not np.isfinite(bound) else float(-bound)
    return Selection(chains, {}, "milp", covered_count(problem, chains), bound=bound,
                     status="optimal" if res.status == 0 else str(res.message))
