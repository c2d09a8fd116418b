"""P2 between near-parallel chains held as windows along strips (`skydesign.plan.windows`): on small
random fans and hubs (sub-degree and ordinary forks, braids of streets between the leaves, mixed
lengths) the conflicts they imply, with the pairs still listed, are those of the all-pairs analysis,
in the order of reading every failed row; the copies the C2 and C3 searches skip are those the windows
hold; the greedy keeps the same chains for the same reasons as on every pair listed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix

from skydesign.plan import conflicts as K
from skydesign.plan import select
from skydesign.plan import windows as W
from skydesign.plan.conflicts import ConflictRows, _shared_view, apart_pairs, p2_strips, side_by_side, static_conflicts
from skydesign.rules.added import c2_intersections, c3_intersection_airway
from skydesign.sizing import least_design
from test_plan_conflicts import PAPER, all_pairs_static, hub_candidates, row_by_row_static


@st.composite
def fans(draw):
    """A hub's streets: most in one fan (0.0001°, 0.5° or 3° wide), the others at any heading; leaves
    300-600 m out or anywhere from 40 m; streets between leaves of the fan ``h`` apart in order of
    length (a braid along the fan); some bent; a second hub close by."""
    degree = draw(st.integers(3, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    spread = math.radians(draw(st.sampled_from([1e-4, 0.5, 3.0])))
    heading = rng.uniform(-math.pi, math.pi) + rng.uniform(0.0, spread, degree)
    ordinary = rng.random(degree) < draw(st.sampled_from([0.0, 0.2]))
    heading[ordinary] = rng.uniform(-math.pi, math.pi, int(ordinary.sum()))
    length = rng.uniform(300.0, 600.0, degree) if draw(st.booleans()) else rng.uniform(40.0, 600.0, degree)
    bent = rng.random(degree) < draw(st.sampled_from([0.0, 0.1]))
    fan = np.flatnonzero(~ordinary)
    by_length = fan[np.argsort(length[fan])]
    h = max(1, len(fan) // draw(st.sampled_from([2, 3, 40])))
    braid = np.stack([by_length[:-h], by_length[h:]], axis=1)
    braid = braid[rng.random(len(braid)) < draw(st.sampled_from([0.0, 0.5, 1.0]))]
    return heading, length, bent, braid.reshape(-1, 2), rng.uniform(30, 200), draw(st.sampled_from([0, 3]))


def windowed(mp, min_airways=2, span_deg=1.0, fraction=0.5, search_strips=16):
    mp.setattr(K, "PLAIN_SEARCH_STRIPS", search_strips)  # 0: C3's view pairs in one search, masked
    mp.setattr(W, "MIN_STRIP_AIRWAYS", min_airways)
    mp.setattr(W, "MIN_HELD_PER_AIRWAY", 0)
    mp.setattr(W, "GROUP_SPAN_RAD", math.radians(span_deg))
    mp.setattr(W, "WIDTH_FRACTION", fraction)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fans(), st.sampled_from([2, 4]), st.sampled_from([1.0, 5.0]), st.sampled_from([0.5, 0.95]), st.sampled_from([0, 16]))
def test_windows_and_listed_pairs_are_the_all_pairs_conflicts_in_order(fan, min_airways, span_deg, fraction, search_strips):
    *hub, to_second = fan
    cands = hub_candidates(*hub, to_second=to_second)
    with pytest.MonkeyPatch.context() as mp:
        windowed(mp, min_airways, span_deg, fraction, search_strips)
        banned, static = static_conflicts(cands, PAPER)
    want_banned, want = all_pairs_static(cands, PAPER)
    assert banned == want_banned
    got = [(c.chains, c.rule) for c in static]
    assert dict(got) == want and len(got) == len(want) == len(static)
    assert got == row_by_row_static(cands, PAPER)[1]
    if static.windows is not None:  # each held pair is a P2 conflict no row repeats
        pairs, keys = static.windows.pairs()
        assert not set(map(tuple, pairs.tolist())) & {static.row(k).chains for k in range(static.n_rows)}
        assert all(static.windows.conflict(k) == select.Conflict(tuple(p), "P2") for p, k in zip(pairs.tolist(), keys.tolist()))


def test_a_fan_holds_most_of_its_p2_conflicts_as_windows():
    """200 streets in a 0.5° fan, 100-600 m long, and 100 between leaves 100 apart in order of length:
    those overlap along the fan (P2 fails) but at the hub's streets' ends; the windows hold most of
    their pairs (the braid's streets, up to 1.2° off the fan, make other strips), the rows list the rest."""
    rng = np.random.default_rng(4)
    heading = np.radians(rng.uniform(0.0, 0.5, 200))
    length = np.sort(rng.uniform(100.0, 600.0, 200))
    braid = np.stack([np.arange(100), np.arange(100, 200)], axis=1)
    cands = hub_candidates(heading, length, np.zeros(200, dtype=bool), braid, 5000.0, to_second=0)
    banned, static = static_conflicts(cands, PAPER)
    assert static.windows is not None
    held = len(static.windows.pairs()[1])
    p2 = sum(c.rule == "P2" for c in static)
    assert held > 0.7 * p2 > 3_000
    assert static.n_rows < len(static) - held + 1


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fans(), st.integers(0, 2**32 - 1))
def test_the_greedy_on_windows_selects_as_on_every_pair_listed(fan, seed):
    """The same chains, covered count and drop reasons (which name the first conflict keeping a chain
    would complete) with the windows as with every conflict of the all-pairs reading listed as rows."""
    *hub, to_second = fan
    cands = hub_candidates(*hub, to_second=to_second)
    with pytest.MonkeyPatch.context() as mp:
        windowed(mp)
        banned, static = static_conflicts(cands, PAPER)
    _, want = row_by_row_static(cands, PAPER)
    rows = np.full((len(want), 2), -1, dtype=np.int64)
    for row, (chains, _) in zip(rows, want):
        row[2 - len(chains):] = chains
    listed = ConflictRows(rows, np.array([r for _, r in want], dtype=object))
    rng = np.random.default_rng(seed)
    cover = csr_matrix((rng.random((cands.n_chains, 30)) < 0.3).astype(float))
    learned = tuple(select.Conflict(tuple(sorted(rng.choice(cands.n_chains, 2, replace=False).tolist())), "X")
                    for _ in range(int(rng.integers(0, 4)))) if cands.n_chains > 1 else ()
    weight = rng.choice([1.0, 2.0, 3.0], cands.n_chains)
    problems = [select.Problem(cands.n_nodes, cands.ends, weight, cands.length_m, cover, banned=dict(banned), static=s)
                for s in (static, listed)]
    for starts in (1, select.GREEDY_STARTS):
        got, exp = (select.greedy(p.with_conflicts(learned), starts) for p in problems)
        assert (got.chains, got.covered, got.reasons) == (exp.chains, exp.covered, exp.reasons)
    assert [(c.chains, c.rule) for c in problems[0].conflict_sets()] == [(c.chains, c.rule) for c in problems[1].conflict_sets()]


def _fan_strips(fan, span_deg, fraction):
    """A drawn fan's candidates, their side-by-side network (airway and node chains), its least design,
    the shared node of each of its nodes and the strips of its one-airway chains."""
    *hub, to_second = fan
    cands = hub_candidates(*hub, to_second=to_second)
    net, a_chain, n_chain, n_cand = side_by_side(cands)
    design, _, _ = least_design(net, PAPER)
    shared = np.where(n_cand >= 0, n_cand, -1 - np.arange(len(n_cand)))
    with pytest.MonkeyPatch.context() as mp:
        windowed(mp, 2, span_deg, fraction)
        strips = p2_strips(design, shared, np.bincount(a_chain, minlength=cands.n_chains)[a_chain] == 1)
    return cands, net, a_chain, n_chain, design, shared, strips


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fans(), st.sampled_from([1.0, 5.0]), st.sampled_from([0.5, 0.95]))
def test_unheld_copies_are_those_the_windows_do_not_hold(fan, span_deg, fraction):
    """For every view node and every member (or none), `HeldCopies.unheld` gives exactly the copies at
    the node whose member the windows do not hold with it (`P2Strips.holds`, pair by pair)."""
    cands, net, a_chain, n_chain, design, shared, strips = _fan_strips(fan, span_deg, fraction)
    if not len(strips):
        return
    view, copies, start, of = _shared_view(net, shared)
    held = W.HeldCopies(strips, net.edges, of, view.n_nodes)
    v, q = (x.ravel() for x in np.meshgrid(np.arange(view.n_nodes), np.arange(-1, len(strips)), indexing="ij"))
    ends = np.where(q[:, None] >= 0, strips.ends[np.maximum(q, 0)], -1)
    got_q, got_copy = held.unheld(v, q, ends)
    got = set(zip(got_q.tolist(), got_copy.tolist()))
    assert len(got) == len(got_q)
    want = set()
    for k, (node, m) in enumerate(zip(v.tolist(), q.tolist())):
        for c in copies[start[node]:start[node + 1]].tolist():
            p = held.member[c]
            if m < 0 or p < 0 or not strips.holds(np.array([p]), np.array([m]))[0]:
                want.add((k, c))
    assert got == want


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fans(), st.sampled_from([1.0, 5.0]), st.sampled_from([0.5, 0.95]), st.sampled_from([0, 16]))
def test_c2_and_c3_keep_every_failing_candidate_the_windows_do_not_hold(fan, span_deg, fraction, search_strips):
    """Of the candidates of C2 and C3 listed without strips, every failing pair whose two chains the
    windows do not hold (or of one chain) is among those listed with them, which skip copies unasked."""
    cands, net, a_chain, n_chain, design, shared, strips = _fan_strips(fan, span_deg, fraction)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(K, "PLAIN_SEARCH_STRIPS", search_strips)
        full, cut = apart_pairs(design, shared), apart_pairs(design, shared, strips)
    position = np.full(cands.n_chains, -1, dtype=np.int64)
    position[a_chain[strips.members]] = np.arange(len(strips))
    for check, other, second in ((c2_intersections, n_chain, "node2"), (c3_intersection_airway, a_chain, "airway")):
        ch = check(design, full[check])
        x, y = ch.node[~ch.passed], getattr(ch, second)[~ch.passed]
        lo, hi = np.minimum(n_chain[x], other[y]), np.maximum(n_chain[x], other[y])
        need = (lo == hi) | ~strips.holds(position[lo], position[hi])
        assert set(zip(x[need].tolist(), y[need].tolist())) <= set(zip(*(z.tolist() for z in cut[check])))
