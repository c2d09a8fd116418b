"""Capacity mode on crowded places: the C2 pairs it settles early (`widest._c2_pairs`) give the same
limits as measuring every pair of nodes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skydesign.errors import InputError
from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.sizing import capacity, size
from skydesign.sizing import widest


def _every_pair(trial, radius):
    """Reference: every node pair (u < v), for `c2_candidates` to filter."""
    n = trial.network.n_nodes
    u, v = np.triu_indices(n, k=1)
    return u.astype(np.int64), v.astype(np.int64)


def _fan(rng, xy, z):
    """A hub with airways within a fraction of a degree to airports 300-600 m out, some centimetres apart."""
    k = int(rng.integers(2, 25))
    spread = math.radians(rng.uniform(0.05, 2.0))
    heading = rng.uniform(0, 2 * math.pi)
    length = 300.0 + 300.0 * (np.arange(k) + rng.uniform(0, 1, k)) / k * rng.uniform(0.001, 1.0)
    angle = heading + rng.uniform(0, spread, k)
    ends = xy + np.column_stack([length * np.cos(angle), length * np.sin(angle)])
    return [(*xy, z)] + [(*p, z) for p in ends], [(0, i + 1) for i in range(k)]


def _crowd(rng, xy, z):
    """Airports within a few metres of each other, each on its own airway out of the crowd."""
    k = int(rng.integers(2, 12))
    at = xy + rng.uniform(-1, 1, (k, 2)) * rng.uniform(0.05, 15.0)
    angle = rng.uniform(0, 2 * math.pi, k)
    far = at + np.column_stack([np.cos(angle), np.sin(angle)]) * rng.uniform(150, 400, (k, 1))
    zs = z + rng.choice([0.0, 0.0, 4.0, 30.0], k)  # some at another altitude: a vertical gap
    nodes = [(*p, h) for p, h in zip(at, zs)] + [(*p, h) for p, h in zip(far, zs)]
    return nodes, [(i, i + k) for i in range(k)]


def _fork(rng, xy, z):
    """An ordinary junction: three or four streets at 25° or more."""
    k = int(rng.integers(3, 5))
    angle = np.radians(rng.uniform(0, 360) + np.cumsum(rng.uniform(25, 360 / k, k)))
    far = xy + np.column_stack([np.cos(angle), np.sin(angle)]) * rng.uniform(60, 400, (k, 1))
    return [(*xy, z)] + [(*p, z) for p in far], [(0, i + 1) for i in range(k)]


def _place(seed: int, kinds: list[int]):
    """Components (fan, crowd or fork by ``kinds``) scattered over a few hundred metres, often overlapping."""
    rng = np.random.default_rng(seed)
    nodes: list = []
    edges: list = []
    for kind in kinds:
        part_nodes, part_edges = (_fan, _crowd, _fork)[kind](rng, rng.uniform(-150, 150, 2), float(rng.choice([0.0, 0.0, 12.0])))
        edges += [(u + len(nodes), v + len(nodes)) for u, v in part_edges]
        nodes += part_nodes
    return from_arrays(nodes, edges)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), kinds=st.lists(st.integers(0, 2), min_size=1, max_size=4),
       r_AW=st.sampled_from([0.5, 2.0, 9.0]))
def test_capacity_on_crowded_places_matches_every_pair(seed, kinds, r_AW):
    """Per node and per airway the same widest width, limiting rule and network limit as with every
    node pair measured; and the same diagnosis (violations and their hints) in ``size``."""
    try:
        net = _place(seed, kinds)
    except InputError:
        return  # two airports generated at one place: not a network
    p = Params(r_AW=r_AW)
    got = capacity(net, p)
    got_size = size(net, p)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(widest, "_c2_pairs", _every_pair)
        want = capacity(net, p)
        want_size = size(net, p)
    assert got.max_r_AW == want.max_r_AW and got.cap == want.cap
    np.testing.assert_array_equal(got.per_node, want.per_node)
    np.testing.assert_array_equal(got.per_airway, want.per_airway)
    assert list(got.limit_rule) == list(want.limit_rule)
    assert got_size.certificate.n_failed == want_size.certificate.n_failed
    assert [(v.label, v.fix) for v in got_size.violations] == [(v.label, v.fix) for v in want_size.violations]


def test_fan_airports_settle_at_width_zero():
    """A 0.3° fan of 40 airways to airports 0.2 m apart along it: each airport's nearest neighbour
    overlaps it at any width (C2 fails as r_AW -> 0), so every airport's limit is 0, and the pairs
    listed for C2 are a few per airport, not all 780 of them."""
    k = 40
    length = 400.0 + 0.2 * np.arange(k)
    angle = np.radians(np.linspace(0.0, 0.3, k))
    xy = [(0.0, 0.0)] + list(zip(length * np.cos(angle), length * np.sin(angle)))
    net = from_arrays(xy, [(0, i + 1) for i in range(k)])
    listed = []

    def spy(trial, radius):
        u, v = widest_c2_pairs(trial, radius)
        listed.append(len(u))
        return u, v

    widest_c2_pairs = widest._c2_pairs
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(widest, "_c2_pairs", spy)
        got = capacity(net, Params())
    assert got.max_r_AW == 0.0
    np.testing.assert_array_equal(got.per_node[1:], 0.0)
    # the hub's pairs (all joined to it, then dropped) and a few per airport, of 780 airport pairs
    assert listed and max(listed) <= (k + 1) * (1 + 2 * widest.SETTLE_NEIGHBOURS) < k * (k - 1) // 2


def _listed_by_full_sort(check, per_element, per_rule):
    """Reference for `reported`: every failure sorted, worst first (ties by index), ranked per element."""
    bad = [i for i in range(len(check)) if not check.passed[i]]
    short = {i: (math.inf if math.isnan(check.shortfall[i]) else check.shortfall[i]) for i in bad}
    order = sorted(bad, key=lambda i: (-short[i], i))
    seen: dict = {}
    out = []
    for i in order:
        places = [(c, int(col[i])) for c, col in enumerate((check.node, check.node2, check.airway, check.airway2)) if col[i] >= 0]
        if all(seen.get(place, 0) < per_element for place in places):
            out.append(i)
        for place in places:
            seen[place] = seen.get(place, 0) + 1
    return out[:per_rule]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 3000), elements=st.integers(1, 400),
       per_element=st.integers(1, 4), per_rule=st.sampled_from([1, 5, 50, 1000]), first=st.sampled_from([1, 3, 64]))
def test_reported_matches_a_full_sort(seed, k, elements, per_element, per_rule, first):
    """The listed failures (ranked on the first few in order, all only when too few are listed) are
    those of sorting every failure: ties (many equal shortfalls, as at a fan) kept in index order."""
    from skydesign.rules.check import Check, no_index, reported
    from skydesign.rules import check as check_module

    rng = np.random.default_rng(seed)
    actual = rng.choice([0.0, 0.0, 1.0, 2.5, 3.0, 4.0, np.nan], k) if seed % 2 else rng.uniform(0, 4, k)
    node2 = rng.integers(0, elements, k) if seed % 3 else no_index(k)
    airway = rng.integers(-1, elements, k) if seed % 5 == 0 else no_index(k)
    check = Check("C2", "clearance", np.full(k, 3.0), actual, bool(seed % 4), rng.integers(-1, elements, k), airway, node2=node2)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(check_module, "FIRST_RANKED", first)
        got = list(reported(check, per_element, per_rule))
    assert got == _listed_by_full_sort(check, per_element, per_rule)


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 2500))
def test_crowded_counts_like_one_query_of_the_whole_sample(seed, n):
    """`_crowded` stops counting once the bound is passed: the same answer as counting every hit of the
    sample at once (the plain count, against an STRtree of every node's box), at radii from none to
    every node reaching hundreds of others."""
    from shapely import STRtree, box

    rng = np.random.default_rng(seed)
    side = 1000.0 * math.sqrt(n / 2500)  # 2,500 nodes a square kilometre
    net = from_arrays(np.column_stack([rng.uniform(0, side, (n, 2)), np.zeros(n)]), [(i, i + 1) for i in range(n - 1)])
    xy, pick = net.xyz[:, :2], np.random.default_rng(0).permutation(n)[:2000]
    answers = set()
    for scale in np.linspace(0.0, 150.0, 41):
        r_IT = scale * rng.uniform(0.5, 1.5, n)
        grow = (r_IT + 1.5)[:, None]
        boxes = box(*(xy - grow).T, *(xy + grow).T)
        crowded = STRtree(boxes).query(boxes[pick]).shape[1] / len(pick) > widest.CROWDED_NEIGHBOURS + 1
        assert widest._crowded(net, r_IT, 3.0) == crowded
        answers.add(crowded)
    assert answers == {False, True} or n < 200
