"""The design's conflict analysis and selection at hubs: the bounded searches (shared intersections as
stars, forks by azimuth window, P3's binding pair from `p3_pairs`) against the all-pairs computations they
replace, on small random hubs with near-coincident streets; coincident chains decided as one group against
what the all-pairs analysis of every copy implies; the greedy's incremental bookkeeping against recounting
from scratch."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix

from skydesign.certify import PAPER_CHECKS, paper_checks
from skydesign.geometry import azimuth_window_pairs
from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.plan import select
from skydesign.plan.candidates import Candidates, least_w
from skydesign.plan import conflicts as K
from skydesign.plan.conflicts import COINCIDENT, _first_rows, _packed, _row_tuples, binding_airways, coincident_chains, side_by_side, static_conflicts
from skydesign.rules.paper import p3_required
from skydesign.sizing import least_design

PAPER = Params(r_a=3.0, r_AW=9.0, h_AW=9.0)


# --------------------------------------------------------------------------- random hubs
@st.composite
def hubs(draw):
    """Headings and lengths of a hub's streets: some in tight bundles (down to 1e-7 rad apart, and 0),
    some bent halfway, a few joining two leaves, and a second hub close by."""
    degree = draw(st.integers(3, 40))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-math.pi, math.pi, degree)
    bundle = rng.random(degree) < draw(st.sampled_from([0.0, 0.3, 0.7]))
    spread = 10.0 ** rng.uniform(-7, -1, degree)
    for i in np.flatnonzero(bundle)[1:]:  # each bundled street close to the one before it (or on it)
        heading[i] = heading[i - 1] + (0.0 if rng.random() < 0.2 else spread[i] * rng.choice([-1, 1]))
    length = rng.uniform(40.0, 600.0, degree)
    return heading, length, rng.random(degree) < 0.2, rng.integers(0, degree, (degree // 8, 2)), rng.uniform(30, 200)


def hub_candidates(heading, length, bent, links, second_m, to_second=3) -> Candidates:
    """Candidate intersections and chains: hub 0 at the origin, hub 1 ``second_m`` east of it, every
    street from hub 0 (bent ones with a vertex 15 m off their middle), a street to hub 1 from every
    ``to_second``-th leaf (none: 0), and streets between the leaf pairs ``links`` (each pair once)."""
    d = len(heading)
    leaf = np.stack([length * np.cos(heading), length * np.sin(heading)], axis=1)
    node_xy = np.vstack([[0.0, 0.0], [second_m, 0.0], leaf])
    ends, verts = [], []

    def chain(a, b, bend=False):
        p, q = node_xy[a], node_xy[b]
        if np.hypot(*(q - p)) < 1.0:
            return
        mid = (p + q) / 2 + (np.array([-(q - p)[1], (q - p)[0]]) / np.hypot(*(q - p)) * 15.0 if bend else 0.0)
        ends.append((a, b))
        verts.append(np.array([p, mid, q]) if bend else np.array([p, q]))

    for i in range(d):
        chain(0, 2 + i, bool(bent[i]))
        if to_second and i % to_second == 0:
            chain(2 + i, 1)
    for a, b in sorted({(min(a, b), max(a, b)) for a, b in links.tolist() if a != b}):  # each pair once: no copies
        chain(2 + a, 2 + b)
    k = len(node_xy)
    return Candidates(
        node_xy=node_xy, node_street=np.arange(k), members=tuple((i,) for i in range(k)), forced=np.zeros(k, dtype=bool),
        vertiport=("",) * k, ends=np.asarray(ends, dtype=np.int64).reshape(-1, 2), raw=tuple(verts), vertices=tuple(verts),
        street_nodes=tuple((int(a), int(b)) for a, b in ends), rank=np.zeros(len(ends), dtype=np.int64),
        name=("",) * len(ends), length_m=np.array([np.linalg.norm(np.diff(v, axis=0), axis=1).sum() for v in verts]),
        dropped=(), merge_radius_m=0.0, corridor_m=15.0)


# --------------------------------------------------------------------------- the all-pairs analysis
def all_pairs_static(cands: Candidates, params: Params):
    """Bans and conflicts by every pair: the paper's checks on the side-by-side network (pairs from
    its STRtree, every copy of an intersection paired with every other), less the pairs that only meet
    at a shared intersection, and every pair of chain ends at each intersection tested for a fork."""
    net, a_chain, n_chain, n_cand = side_by_side(cands)
    design, _, _ = least_design(net, params)
    shared = np.where(n_cand >= 0, n_cand, -1 - np.arange(len(n_cand)))
    ends_of = [set(shared[net.edges[e]].tolist()) for e in range(net.n_airways)]
    banned, conflicts = {}, {}
    for ch in paper_checks(design):
        for i in np.flatnonzero(~ch.passed):
            airways = [int(x) for x in (ch.airway[i], ch.airway2[i]) if x >= 0]
            nodes = [] if ch.rule == "C1" else [int(x) for x in (ch.node[i], ch.node2[i]) if x >= 0]
            chains = {int(a_chain[e]) for e in airways} | {int(n_chain[v]) for v in nodes}
            if len(chains) == 1:
                banned.setdefault(chains.pop(), ch.rule)
                continue
            meet = {"P2": lambda: bool(ends_of[airways[0]] & ends_of[airways[1]]),
                    "C2": lambda: shared[nodes[0]] == shared[nodes[1]],
                    "C3": lambda: shared[nodes[0]] in ends_of[airways[0]]}.get(ch.rule, lambda: False)
            if not meet():
                conflicts.setdefault(tuple(sorted(chains)), ch.rule)
    for pair in all_pairs_forks(cands, design, net, n_chain, params):
        conflicts.setdefault(pair, "P3")
    return banned, {c: r for c, r in conflicts.items() if not any(x in banned for x in c)}


def all_pairs_forks(cands, design, net, n_chain, params):
    first = {}
    base = np.r_[0, np.cumsum([len(vs) for vs in cands.vertices])]
    for e, (u, v) in enumerate(net.edges.tolist()):
        c = int(n_chain[u])
        for end, node, far in ((0, u, v), (1, v, u)):
            if node - base[c] == (0 if end == 0 else len(cands.vertices[c]) - 1):
                d = net.xyz[far, :2] - net.xyz[node, :2]
                L = float(np.hypot(*d))
                first[(c, end)] = (e, d / L, L, float(design.r_IT[far]))
    at: dict = {}
    for c in range(cands.n_chains):
        for end in (0, 1):
            at.setdefault(int(cands.ends[c, end]), []).append((c, end))
    out = []
    for items in at.values():
        for i in range(len(items)):
            for j in range(i + 1, len(items)):
                (ci, ei), (cj, ej) = items[i], items[j]
                a, b = first[(ci, ei)], first[(cj, ej)]
                sin_half = np.linalg.norm(a[1] - b[1]) / 2.0
                r = max(float(p3_required(params.r_a, design.w[a[0]], design.w[b[0]], design.D[a[0]], design.D[b[0]],
                                          max(sin_half, 1e-9))), least_w(params))
                if ci != cj and (a[2] <= r + a[3] + params.r_a or b[2] <= r + b[3] + params.r_a):
                    out.append(tuple(sorted((ci, cj))))
    return out


# --------------------------------------------------------------------------- tests
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hubs())
def test_static_conflicts_equal_the_all_pairs_analysis(hub):
    cands = hub_candidates(*hub)
    banned, static = static_conflicts(cands, PAPER)
    want_banned, want = all_pairs_static(cands, PAPER)
    assert banned == want_banned
    got = {c.chains: c.rule for c in static}
    assert len(got) == len(static)  # each pair once
    assert got == want


def test_a_dense_hub_has_one_fork_conflict_and_no_pair_that_only_meets_there():
    """30 streets of 300 m from one hub every 12°, and one 5° from the first. At r_a = 3, r_AW = h_AW = 9
    the 5° fork needs a cylinder of sqrt(10.5² + (25.85 / (2 sin 2.5°))²) = 296.5 m, which with the far
    end's 10.5 m and r_a leaves no room in 300 m (C1); the 7° and 12° forks need 211.8 m and 123.7 m.
    Their far ends are 26.1 m from the other's airway, more than C3's 24.0 m: the one conflict is P3.
    Every pair meets at the hub, which no conflict names."""
    heading = np.radians(np.r_[np.arange(30) * 12.0, 5.0])
    cands = hub_candidates(heading, np.full(31, 300.0), np.zeros(31, dtype=bool), np.zeros((0, 2), dtype=np.int64),
                           5000.0, to_second=0)
    banned, static = static_conflicts(cands, PAPER)
    assert banned == {}
    assert [(c.chains, c.rule) for c in static] == [((0, 30), "P3")]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hubs())
def test_binding_pair_holds_the_largest_p3_requirement_of_every_node(hub):
    heading, length, _, _, _ = hub
    d = len(heading)
    xy = np.vstack([[0.0, 0.0], np.stack([length * np.cos(heading), length * np.sin(heading)], axis=1)])
    net = from_arrays(xy, [(0, 1 + i) for i in range(d) if length[i] > 1.0 and np.hypot(*xy[1 + i]) > 1.0])
    design, _, _ = least_design(net, PAPER)
    binding = binding_airways(design)
    he = net.half_edges
    for v in range(net.n_nodes):
        at = he.airway[he.start[v]:he.start[v + 1]]
        if len(at) == 1:
            assert binding[v].tolist() == [int(at[0]), -1]
            continue
        unit = he.unit[he.start[v]:he.start[v + 1]]
        j, k = np.triu_indices(len(at), k=1)
        s = np.linalg.norm(unit[j] - unit[k], axis=1) / 2.0
        req = p3_required(PAPER.r_a, design.w[at[j]], design.w[at[k]], design.D[at[j]], design.D[at[k]], s)
        e, f = binding[v]
        pos = {int(x): i for i, x in enumerate(at)}
        s_ef = np.linalg.norm(unit[pos[int(e)]] - unit[pos[int(f)]]) / 2.0
        assert p3_required(PAPER.r_a, design.w[e], design.w[f], design.D[e], design.D[f], s_ef) == pytest.approx(req.max(), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 60), st.integers(0, 2**32 - 1))
def test_azimuth_window_pairs_are_every_pair_within_either_window(k, seed):
    rng = np.random.default_rng(seed)
    group = rng.integers(0, 3, k)
    azimuth = rng.uniform(-math.pi, math.pi, k)
    azimuth[: k // 3] = azimuth[0] + rng.choice([0.0, 1e-9, -1e-7], k // 3)  # coincident and nearly so
    azimuth = np.clip(azimuth, -math.pi, math.pi)
    window = rng.uniform(0.0, 1.3 * math.pi, k) * (rng.random(k) < 0.8)
    a, b = azimuth_window_pairs(group, azimuth, window)
    want = set()
    for i in range(k):
        for j in range(i + 1, k):
            gap = abs(azimuth[i] - azimuth[j])
            if group[i] == group[j] and min(gap, 2 * math.pi - gap) <= max(window[i], window[j]):
                want.add((i, j))
    assert set(zip(a.tolist(), b.tolist())) == want


def row_by_row_static(cands: Candidates, params: Params):
    """Bans and conflicts of distinct chains by reading every failed row of every check on all of the
    candidates the pair searches give, in order: each chain set's first row names its rule."""
    net, a_chain, n_chain, n_cand = side_by_side(cands)
    design, _, _ = least_design(net, params)
    apart = K.apart_pairs(design, np.where(n_cand >= 0, n_cand, -1 - np.arange(len(n_cand))))
    fail = K.failures_of(tuple(f(design, apart[f]) if f in apart else f(design) for f in PAPER_CHECKS), net)
    banned, conflicts = {}, {}
    for rule, airways, nodes in zip(fail.rule, fail.airways.tolist(), fail.nodes.tolist()):
        chains = {int(a_chain[e]) for e in airways if e >= 0} | {int(n_chain[v]) for v in nodes if v >= 0 and rule != "C1"}
        if len(chains) == 1:
            banned.setdefault(chains.pop(), rule)
        else:
            conflicts.setdefault(tuple(sorted(chains)), rule)
    names = np.arange(cands.n_chains)
    for pair in zip(*(x.tolist() for x in K._acute_forks(cands, design, net, n_chain, params, banned, names))):
        conflicts.setdefault(pair, "P3")
    return banned, [(c, r) for c, r in conflicts.items() if not set(c) & set(banned)]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hubs())
def test_static_conflicts_come_in_the_order_of_their_first_failed_row(hub):
    """The candidates left out of C2 and C3 (chains that already fail an earlier check) and the packed
    first rows give the conflicts, rules and order of reading every row: the greedy names the first."""
    cands = hub_candidates(*hub)
    banned, static = static_conflicts(cands, PAPER)
    want_banned, want = row_by_row_static(cands, PAPER)
    assert banned == want_banned
    assert [(c.chains, c.rule) for c in static] == want


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 60), st.integers(1, 5), st.sampled_from([2, 30, 2**20, 2**40, 2**62]), st.integers(0, 2**32 - 1))
def test_first_rows_are_the_first_occurrence_of_every_distinct_row(n, k, top, seed):
    """Rows packed into one key (small values), several (large ones) or one a column (values near 2^62)
    give the first index of every distinct row, in the order of the rows, as a scan with a set does; each
    kept row's values (but the -1) are its tuple."""
    rng = np.random.default_rng(seed)
    values = rng.integers(-1, min(top, 5), (n, k)) if rng.random() < 0.5 else rng.integers(-1, top, (n, k))
    rows = np.vstack([values, values[rng.integers(0, max(n, 1), n // 2)]]) if n else values  # repeats
    rows = -np.sort(-rows, axis=1)[:, ::-1]  # right-aligned as `_distinct` leaves them
    seen, want = set(), []
    for i, row in enumerate(rows.tolist()):
        if tuple(row) not in seen:
            seen.add(tuple(row))
            want.append(i)
    assert _first_rows(rows).tolist() == want
    assert _row_tuples(rows[want]) == [tuple(x for x in row if x >= 0) for row in rows[want].tolist()]


@pytest.mark.parametrize("base", [2, 3, 31, 2**13, 2**21, 2**22 - 1, 2**31, 2**40, 2**61])
def test_packed_keys_hold_their_rows_exactly(base):
    """Each key packs as many columns as stay below 2^62 (counted in exact integers), and is their value in
    base ``base``: no key wraps."""
    rows = np.array([[base - 1] * 7, [0] * 6 + [base - 1], list(range(7)) if base > 7 else [1] * 7], dtype=np.int64)
    keys = _packed(rows, base)
    per_key = max(p for p in range(1, 8) if p == 1 or base**p < 2**62)
    assert len(keys) == -(-7 // per_key)
    for r, row in enumerate(rows.tolist()):
        for k, key in enumerate(keys):
            want = 0
            for v in row[k * per_key:(k + 1) * per_key]:
                want = want * base + v
            assert int(key[r]) == want < 2**62


def with_copies(cands: Candidates, seed: int) -> Candidates:
    """The chains with copies in random order: exact ones (some reversed, of other classes) and near ones
    (the same ends, a vertex 1e-6 m or 2 m off the straight line), which are other airways."""
    rng = np.random.default_rng(seed)
    ends, verts, rank = [], [], []
    for c in range(cands.n_chains):
        a, b = (int(x) for x in cands.ends[c])
        v = cands.vertices[c]
        for k in range(1 + int(rng.integers(1, 4)) * bool(rng.random() < 0.4)):
            flip = k > 0 and rng.random() < 0.5
            ends.append((b, a) if flip else (a, b))
            verts.append(v[::-1].copy() if flip else v.copy())
            rank.append(int(rng.integers(0, 3)))
        if rng.random() < 0.15:
            p, q = v[0], v[-1]
            normal = np.array([-(q - p)[1], (q - p)[0]]) / np.hypot(*(q - p))
            ends.append((a, b))
            verts.append(np.array([p, (p + q) / 2 + normal * rng.choice([1e-6, 2.0]), q]))
            rank.append(int(rng.integers(0, 3)))
    order = rng.permutation(len(ends))
    ends, verts = np.asarray(ends, dtype=np.int64)[order], tuple(verts[i] for i in order)
    return replace(cands, ends=ends, raw=verts, vertices=verts, street_nodes=tuple((int(a), int(b)) for a, b in ends),
                   rank=np.asarray(rank, dtype=np.int64)[order], name=("",) * len(ends),
                   length_m=np.array([np.linalg.norm(np.diff(v, axis=0), axis=1).sum() for v in verts]))


def brute_groups(cands: Candidates) -> list:
    """Chains of the same two intersections and the same vertices (either way), by comparing every pair."""
    n = cands.n_chains
    same = [[j for j in range(n) if (cands.ends[i].tolist() == cands.ends[j].tolist() and np.array_equal(cands.vertices[i], cands.vertices[j]))
             or (cands.ends[i].tolist() == cands.ends[j].tolist()[::-1] and np.array_equal(cands.vertices[i], cands.vertices[j][::-1]))]
            for i in range(n)]
    return sorted({tuple(g) for g in same})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hubs(), st.integers(0, 2**32 - 1))
def test_coincident_chains_are_one_group_decided_as_the_all_pairs_analysis_implies(hub, seed):
    """Every two copies of one airway conflict (or are banned alike) in the all-pairs analysis of all the
    chains, and each has its copies' conflicts with every other chain: keeping the best of them (largest
    class weight, then first) and banning the rest loses nothing. The group analysis gives exactly the
    all-pairs bans and conflicts of the chains kept, and bans the others as coincident."""
    cands = with_copies(hub_candidates(*hub), seed)
    want_banned, want = all_pairs_static(cands, PAPER)
    groups = brute_groups(cands)
    stands = {c: min(g, key=lambda x: (-cands.weight[x], x)) for g in groups for c in g}
    assert coincident_chains(cands).tolist() == [stands[c] for c in range(cands.n_chains)]
    for g in groups:
        r = stands[g[0]]
        for c in g:
            assert (c in want_banned) == (r in want_banned)
            if c in want_banned:
                continue
            assert all(tuple(sorted((c, d))) in want for d in g if d != c)
            mine = {(k[0] if k[1] == c else k[1]): rule for k, rule in want.items() if c in k}
            theirs = {(k[0] if k[1] == r else k[1]): rule for k, rule in want.items() if r in k}
            assert {d: x for d, x in mine.items() if d not in g} == {d: x for d, x in theirs.items() if d not in g}
    banned, static = static_conflicts(cands, PAPER)
    kept = {stands[c] for c in stands}
    assert banned == {**{c: rule for c, rule in want_banned.items() if c in kept}, **{c: COINCIDENT for c in stands if c not in kept}}
    assert {k.chains: k.rule for k in static} == {k: rule for k, rule in want.items() if set(k) <= kept}
    assert len(static) == len({k.chains for k in static})


# --------------------------------------------------------------------------- the greedy's bookkeeping
class _NaiveState(select._State):
    """The greedy's state recomputed from scratch at every question: gain by counting the uncovered
    junctions of the chain, blocker by scanning its conflicts in order."""

    def score(self, c):
        return (1.0 + int(np.count_nonzero(~self.covered[self.p.coverage.positions(c)]))) * float(self.p.weight[c])

    def blocker(self, c):
        if c in self.p.banned:
            return select.Conflict((c,), self.p.banned[c])
        for k in self.p.conflict_sets():
            if c in k.chains and all(x in self.sel for x in k.chains if x != c):
                return k
        return None


def random_problem(seed: int) -> select.Problem:
    rng = np.random.default_rng(seed)
    nodes = int(rng.integers(3, 12))
    chains = int(rng.integers(2, 30))
    ends = rng.integers(0, nodes, (chains, 2))
    junctions = int(rng.integers(1, 25))
    cover = csr_matrix((rng.random((chains, junctions)) < 0.25).astype(float))
    conflicts = tuple(select.Conflict(tuple(sorted(rng.choice(chains, int(rng.integers(1, min(chains, 3) + 1)), replace=False).tolist())),
                                      str(rng.choice(["P2", "C3", "X"]))) for _ in range(int(rng.integers(0, 30))))
    banned = {int(c): "C1" for c in rng.choice(chains, int(rng.integers(0, 3)), replace=False)}
    held = int(rng.integers(0, len(conflicts) + 1))  # the first ones held as arrays, as the static conflicts are
    rows = np.full((held, 3), -1, dtype=np.int64)
    for row, k in zip(rows, conflicts[:held]):
        row[3 - len(k.chains):] = k.chains
    static = K.ConflictRows(rows, np.array([k.rule for k in conflicts[:held]], dtype=object))
    assert [(k.chains, k.rule) for k in static] == [(k.chains, k.rule) for k in conflicts[:held]]
    assert [static[i] for i in range(held)] == list(conflicts[:held])
    return select.Problem(nodes, ends, rng.choice([1.0, 2.0, 3.0], chains), rng.uniform(50, 500, chains), cover,
                          banned=banned, conflicts=conflicts[held:], static=static)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 30))
def test_greedy_bookkeeping_decides_as_recounting_everything(seed, split):
    """The incremental gains and completed conflicts (and the index extended by `with_conflicts`) give the
    selection, covered count and reasons that recounting from scratch gives."""
    problem = random_problem(seed)
    first = replace(problem, conflicts=problem.conflicts[:split])
    extended = first.with_conflicts(problem.conflicts[split:])
    got = select.greedy(extended)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(select, "_State", _NaiveState)
        want = select.greedy(problem)
    assert (got.chains, got.covered, got.reasons) == (want.chains, want.covered, want.reasons)
    built = select.ProblemIndex.of(problem)
    for name in ("conflicts_of", "conflicts_start", "members", "members_start", "size"):
        assert np.array_equal(getattr(extended.index, name), getattr(built, name))


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_covered_count_is_the_junctions_some_chain_covers(seed):
    problem = random_problem(seed)
    rng = np.random.default_rng(seed)
    chains = rng.choice(problem.n_chains, int(rng.integers(0, problem.n_chains + 1)), replace=True).tolist()
    want = {int(j) for c in chains for j in problem.cover[c].indices}
    assert select.covered_count(problem, chains) == len(want)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_greedy_keeps_the_best_growth_of_all_its_seeds(seed):
    """The seeds not grown once a selection covers every junction the keepable chains cover could not
    have won: the greedy's choice is the first best of growing every one of its seeds."""
    problem = random_problem(seed)
    fresh = select._State(problem)
    seeds = sorted((c for c in range(problem.n_chains) if fresh.blocker(c) is None),
                   key=lambda c: (-fresh.score(c), -problem.length_m[c], c))[:select.GREEDY_STARTS]
    got = select.greedy(problem)
    if not seeds:
        assert got.chains == ()
        return
    grown = [select._grow(problem, s) for s in seeds]
    want = grown[int(np.argmax([g.covered for g in grown]))]
    assert (got.chains, got.covered, got.reasons) == (want.chains, want.covered, want.reasons)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6))
def test_greedy_resumed_from_its_traces_selects_as_growing_afresh(seed, rounds):
    """Round after round, as the design loop does (conflicts learned among the chains kept, a chain given
    up alone now and then), the greedy resuming each seed's growth from its trace keeps the same chains
    for the same reasons as growing every seed afresh, and its traces are those growing afresh records."""
    problem = random_problem(seed)
    rng = np.random.default_rng(seed + 1)
    traces: dict = {}
    learned: list = []
    for _ in range(rounds):
        current = problem.with_conflicts(learned)
        got = select.greedy(current, traces=traces)
        fresh: dict = {}
        want = select.greedy(current, traces=fresh)
        plain = select.greedy(current)  # no traces at all
        assert (got.chains, got.covered, got.reasons) == (want.chains, want.covered, want.reasons)
        assert (got.chains, got.covered, got.reasons) == (plain.chains, plain.covered, plain.reasons)
        for s, trace in fresh.items():
            mine = traces[s]
            assert (mine.added, mine.added_at, mine.entries, mine.pushed_at, mine.popped_at, mine.reasons) == (
                trace.added, trace.added_at, trace.entries, trace.pushed_at, trace.popped_at, trace.reasons)
        kept = list(got.chains)
        if not kept:
            break
        if rng.random() < 0.2:
            learned.append(select.Conflict((int(rng.choice(kept)),), "X"))
        for _ in range(int(rng.integers(1, 4))):
            k = rng.choice(kept, int(rng.integers(1, min(len(kept), 3) + 1)), replace=False)
            learned.append(select.Conflict(tuple(sorted(int(c) for c in k)), "C1"))
