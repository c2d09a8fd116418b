"""The design's coverage held as quadtree blocks and single junctions (`skydesign.plan.coverage`) against
measuring every chain-junction pair with shapely, on small random fans (sub-degree forks) and hubs
(ordinary forks) of streets of mixed lengths, some bent, with junctions along and beside them (some
coincident); and the greedy selection on the blocks against the same selection on every pair listed."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix

from skydesign.plan import coverage as cov
from skydesign.plan import select
from skydesign.plan.coverage import Coverage, chain_coverage


@st.composite
def streets(draw):
    """(polylines, junctions, radius, skip, ends): a fan (headings within 0.1-1 degree) or a hub (any
    heading) of 3-40 streets 40-600 m long from the origin, a fifth bent at their middle, and junctions
    at the streets' ends, spread along and up to 2 radii beside them, and some repeated exactly."""
    degree = draw(st.integers(3, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    fan = draw(st.booleans())
    heading = rng.uniform(0.0, math.radians(rng.uniform(0.1, 1.0)), degree) if fan else rng.uniform(-math.pi, math.pi, degree)
    length = rng.uniform(40.0, 600.0, degree)
    radius = float(rng.uniform(20.0, 200.0))
    polylines, ends = [], []
    for i in range(degree):
        tip = length[i] * np.array([math.cos(heading[i]), math.sin(heading[i])])
        if rng.random() < 0.2:
            mid = tip / 2 + rng.uniform(-30, 30) * np.array([-math.sin(heading[i]), math.cos(heading[i])])
            polylines.append(np.array([[0.0, 0.0], mid, tip]))
        else:
            polylines.append(np.array([[0.0, 0.0], tip]))
        ends.append((0, 1 + i))
    along = rng.integers(0, degree, int(rng.integers(0, 300)))
    t = rng.random(len(along))
    pts = [p[-1] for p in polylines] + [polylines[k][0] + t[n] * (polylines[k][-1] - polylines[k][0]) for n, k in enumerate(along)]
    xy = np.asarray(pts) + rng.normal(0.0, 1.0, (len(pts), 2)) * rng.choice([0.0, 1.0, 2.0 * radius], (len(pts), 1))
    xy = np.vstack([xy, xy[rng.integers(0, len(xy), int(rng.integers(0, 20)))]])  # coincident junctions
    skip = rng.choice(degree, int(rng.integers(0, 3)), replace=False)
    return polylines, xy, radius, skip, np.asarray(ends)


def all_pairs(polylines, xy, radius, skip) -> np.ndarray:
    """(c, J) bool: every pair measured by shapely's ``dwithin`` (the skipped rows empty)."""
    lines = [shapely.LineString(p) for p in polylines]
    out = np.array([shapely.dwithin(line, shapely.points(xy), radius) for line in lines])
    out[np.asarray(skip, dtype=np.int64)] = False
    return out


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(streets(), st.sampled_from([1, 3, 16]), st.sampled_from([0, 0, 40]), st.sampled_from([5, 1 << 18]))
def test_blocks_and_single_junctions_are_the_pairs_measured_one_by_one(case, leaf, sparse, piece):
    polylines, xy, radius, skip, _ = case
    want = all_pairs(polylines, xy, radius, skip)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cov, "LEAF_JUNCTIONS", leaf)
        mp.setattr(cov, "SPARSE_JUNCTIONS", sparse)  # 0: every chain near a junction through the tree
        mp.setattr(cov, "SINGLES_PIECE", piece)  # the leaves' junctions measured a few at a time, or at once
        got = chain_coverage(xy, polylines, radius, skip=skip)
    assert got.shape == want.shape
    assert np.array_equal(got.to_csr().toarray() > 0, want)
    assert got.counts().tolist() == want.sum(axis=1).tolist()
    rng = np.random.default_rng(len(xy))
    for c in range(len(polylines)):
        assert sorted(got.junctions(c).tolist()) == np.flatnonzero(want[c]).tolist()  # each once: blocks and singles disjoint
    some = rng.choice(len(polylines), int(rng.integers(0, len(polylines) + 1)))
    assert np.sort(got.order[got.covered_by(some)]).tolist() == np.flatnonzero(want[some].any(axis=0)).tolist()
    pos = rng.choice(len(xy), int(rng.integers(1, len(xy) + 1)), replace=False)
    per_chain = want[:, got.order[pos]].sum(axis=1)
    for few in (0, cov.FEW_POSITIONS):  # gathered through `ranges`, and by slices
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(cov, "FEW_POSITIONS", few)
            hit, count = got.covering(pos)
        assert (count > 0).all()  # entries may repeat a chain: their counts add up to its own
        assert np.bincount(hit, weights=count, minlength=len(polylines)).tolist() == per_chain.tolist()


def test_a_fan_is_held_in_far_fewer_blocks_than_pairs():
    """The 0.5 degree fan of 300 streets and 3,000 junctions along it: every pair within the radius, held
    as blocks and a few single junctions (the same pairs)."""
    rng = np.random.default_rng(1)
    heading = np.radians(rng.uniform(0.0, 0.5, 300))
    length = rng.uniform(300.0, 600.0, 300)
    polylines = [np.array([[0.0, 0.0], [L * math.cos(h), L * math.sin(h)]]) for h, L in zip(heading, length)]
    r = rng.uniform(0.0, 600.0, 3000)
    h = np.radians(rng.uniform(0.0, 0.5, 3000))
    xy = np.stack([r * np.cos(h), r * np.sin(h)], axis=1)
    got = chain_coverage(xy, polylines, 150.0)  # every chain near hundreds of junctions: through the tree
    want = all_pairs(polylines, xy, 150.0, [])
    assert np.array_equal(got.to_csr().toarray() > 0, want)
    assert want.sum() > 700_000
    assert len(got.block_node) + len(got.single_pos) < want.sum() / 50


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(streets(), st.sampled_from([1, 3, 16]), st.integers(0, 2**32 - 1))
def test_the_greedy_on_blocks_selects_as_on_every_pair(case, leaf, seed):
    """The same chains kept, junctions covered and drop reasons, with random pair conflicts and bans."""
    polylines, xy, radius, skip, ends = case
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cov, "LEAF_JUNCTIONS", leaf)
        mp.setattr(cov, "SPARSE_JUNCTIONS", 0)
        blocks = chain_coverage(xy, polylines, radius, skip=skip)
    rng = np.random.default_rng(seed)
    n = len(polylines)
    pairs = {tuple(sorted(p)) for p in rng.integers(0, n, (int(rng.integers(0, 2 * n)), 2)).tolist() if p[0] != p[1]}
    conflicts = tuple(select.Conflict(p, "P2") for p in sorted(pairs))
    banned = {int(c): "C1" for c in skip}
    weight = rng.choice([1.0, 2.0, 3.0], n)
    problem = select.Problem(n + 1, ends, weight, rng.uniform(50, 500, n), blocks, banned=banned, conflicts=conflicts)
    listed = select.Problem(n + 1, ends, weight, problem.length_m, blocks.to_csr(), banned=banned, conflicts=conflicts)
    got, want = select.greedy(problem), select.greedy(listed)
    assert (got.chains, got.covered, got.reasons) == (want.chains, want.covered, want.reasons)
    assert got.covered == int(all_pairs(polylines, xy, radius, skip)[list(got.chains)].any(axis=0).sum())


def test_of_matrix_holds_every_entry_as_a_single_position():
    m = np.array([[1, 0, 1], [0, 0, 0], [0, 1, 1]], dtype=float)
    c = Coverage.of_matrix(m)
    assert np.array_equal(c.to_csr().toarray(), m)
    assert c.counts().tolist() == [2, 0, 2]
    hit, count = c.covering(np.array([1, 2]))
    assert sorted(zip(hit.tolist(), count.tolist())) == [(0, 1), (2, 1), (2, 1)]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_unblocked_chains_are_those_blocker_finds_nothing_against(seed):
    """`_State.unblocked` (the greedy's seeds, in one pass) against `_State.blocker` chain by chain, with
    bans, single-chain conflicts and pairs, before and after chains are kept."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 30))
    ends = rng.integers(0, 8, (n, 2))
    cover = csr_matrix(rng.random((n, 12)) < 0.3, dtype=float)
    sets = [tuple(sorted(set(rng.integers(0, n, int(rng.integers(1, 3))).tolist()))) for _ in range(int(rng.integers(0, n)))]
    banned = {int(c): "C1" for c in rng.choice(n, int(rng.integers(0, n // 2 + 1)), replace=False)}
    problem = select.Problem(8, ends, rng.choice([1.0, 2.0], n), rng.uniform(50, 500, n), cover, banned=banned,
                             conflicts=tuple(select.Conflict(s, "P2") for s in sets))
    state = select._State(problem)
    for c in [None, *rng.permutation(n)[: n // 2].tolist()]:
        if c is not None:
            state.add(int(c))
        assert state.unblocked().tolist() == [state.blocker(d) is None for d in range(n)]
