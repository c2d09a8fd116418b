"""The simulator's neighbour search and its compiled per-period checks against their references.

The compiled kernel finds pairs on a cell grid and checks lanes and the opposite-direction clearance
in compiled loops; the numpy kernel uses k-d trees and the numpy checks of `simulate.metrics`. Both
must give the same pairs and the same safety figures, and the flight must not depend on how often
the neighbour lists are rebuilt.
"""

from __future__ import annotations

import numpy as np
import pytest

from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.simulate import SwarmSettings, simulate
from skydesign.simulate.kernel import choose
from skydesign.sizing import size


@pytest.fixture(scope="module")
def small_city():
    xyz = [[0, 0, 0], [150, 0, 0], [0, 150, 0], [-150, 0, 0], [0, -150, 0], [150, 120, 0]]
    return size(from_arrays(xyz, [[0, 1], [0, 2], [0, 3], [0, 4], [1, 5]]), Params()).design


def _clouds(rng):
    """Point sets: uniform, flat, a line, coincident points, clustered, far apart."""
    line = np.column_stack([np.linspace(0, 50, 400), np.zeros(400), np.zeros(400)])
    return [rng.uniform(0, 100, (3000, 3)), rng.uniform(-50, 50, (2000, 3)) * [1, 1, 0.01], line, np.zeros((6, 3)),
            rng.normal(size=(1500, 3)) * [30, 2, 1] + rng.integers(0, 4, (1500, 1)) * 200.0,
            rng.normal(size=(3, 3)) * 1e4]


@pytest.mark.parametrize("r_m, cell_m", [(0.5, 0.5), (3.0, 3.0), (3.0, 8.0), (8.0, 3.0), (20.0, 8.0)])
def test_grid_finds_the_pairs_the_kd_tree_finds(r_m, cell_m):
    """Every pair within r (each once, in the canonical order by the compiled sort and by numpy's),
    every query hit within r, and the closest pair's exact distance, whatever the cell size against r."""
    pytest.importorskip("numba")
    grid, tree = choose(10_000), choose(1)
    assert grid.name == "numba" and tree.name == "numpy"
    rng = np.random.default_rng(7)
    for pts in _clouds(rng):
        key = rng.choice(50 * len(pts), len(pts), replace=False)  # UAV ids: unique, with gaps
        a = grid.canonical(grid.pairs(grid.index(pts, cell_m), r_m), key)
        b = tree.canonical(tree.pairs(tree.index(pts, cell_m), r_m), key)
        assert np.array_equal(a, b)
        if len(a):
            assert np.all(key[a[:, 0]] < key[a[:, 1]])  # canonical: oriented and sorted by key
            k = key[a[:, 0]] * (int(key.max()) + 1) + key[a[:, 1]]
            assert np.all(np.diff(k) > 0)
        q = rng.uniform(pts.min(axis=0) - 10, pts.max(axis=0) + 10, (60, 3))
        hits_grid = sorted(zip(*grid.near(grid.index(pts, cell_m), q, r_m)))
        hits_tree = sorted(zip(*tree.near(tree.index(pts, cell_m), q, r_m)))
        assert hits_grid == hits_tree
        assert grid.closest(pts, cell_m) == tree.closest(pts, cell_m)


def test_flight_does_not_depend_on_the_skin(small_city, monkeypatch):
    """Pair terms are summed in the canonical order of the UAV ids, so lists rebuilt 20x more often
    (tiny skin) fly the same traffic bit for bit, not only up to summation order."""
    import skydesign.simulate.swarm as swarm

    settings = SwarmSettings(uavs=40, seed=2, sample_hz=20)
    base = simulate(small_city, settings)
    monkeypatch.setattr(swarm, "SKIN_TIME_S", 0.25 / 20)
    tight = simulate(small_city, settings)
    assert tight.metrics["list_builds"] > 5 * base.metrics["list_builds"]
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_s", "real_time_factor", "list_builds",
                                                               "search_radius_m")}
    assert strip(base.metrics) == strip(tight.metrics)
    assert np.array_equal(base.series["positions"], tight.series["positions"], equal_nan=True)


@pytest.mark.parametrize("uavs, kernel", [(60, "numpy"), (600, "numba")])
def test_staleness_bound_from_the_time_flown_skips_only_lists_the_pass_finds_fresh(small_city, monkeypatch, uavs,
                                                                                    kernel):
    """`Slots.stale` answers "fresh" without its pass while no UAV can have left its half skin: the
    pass, run at every check, agrees each time the bound answers, the bound answers at most checks
    (lists last about the skin time), and the flight and its list builds are those of the pass alone."""
    if kernel == "numba":
        pytest.importorskip("numba")
    from skydesign.simulate import neighbours

    monkeypatch.setenv("SKYDESIGN_SIM_KERNEL", kernel)
    settings = SwarmSettings(uavs=uavs, seed=3, sample_hz=20, duration_s=20)
    bounded = simulate(small_city, settings)
    answered = []
    stale = neighbours.Slots.stale

    def checked(self, plan, horizon_s):
        full = bool(plan.kernel.stale(self.p, self.v, self.refx, self.refp, self.live, self.vm, plan.lrate,
                                      plan.half_skin, horizon_s))
        fast = plan.v_top * (self.flown_s + horizon_s) < plan.half_skin * (1.0 - neighbours.STALE_SLACK)
        assert stale(self, plan, horizon_s) == full
        assert not (fast and full)
        answered.append(fast)
        return full

    monkeypatch.setattr(neighbours.Slots, "stale", checked)
    full = simulate(small_city, settings)
    assert 0.5 < np.mean(answered) < 1.0
    assert bounded.metrics["list_builds"] == full.metrics["list_builds"]
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_s", "real_time_factor")}
    assert strip(bounded.metrics) == strip(full.metrics)
    assert np.array_equal(bounded.series["positions"], full.series["positions"], equal_nan=True)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_flight_does_not_depend_on_the_order_of_the_slots(small_city, monkeypatch, kernel):
    """Slots grouped by leg mode (the default), in id order or in reverse id order fly the same
    traffic bit for bit, and the default groups the slots by mode after each compaction."""
    if kernel == "numba":
        pytest.importorskip("numba")
    from skydesign.simulate import neighbours

    monkeypatch.setenv("SKYDESIGN_SIM_KERNEL", kernel)
    settings = SwarmSettings(uavs=120, seed=4, sample_hz=20, duration_s=40)
    grouped = []
    default = neighbours.slot_order

    def recorded(plan, fleet, g):
        out = default(plan, fleet, g)
        grouped.append(np.all(np.diff(plan.legs.mode[plan.seq[fleet.ptr[out]]]) >= 0))
        return out

    monkeypatch.setattr(neighbours, "slot_order", recorded)
    runs = [simulate(small_city, settings)]
    for order in (lambda plan, fleet, g: g, lambda plan, fleet, g: g[::-1]):
        monkeypatch.setattr(neighbours, "slot_order", order)
        runs.append(simulate(small_city, settings))
    assert len(grouped) >= 3 and all(grouped)  # compactions, each reordering the slots
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_s", "real_time_factor")}
    for other in runs[1:]:
        assert strip(other.metrics) == strip(runs[0].metrics)
        assert np.array_equal(other.series["positions"], runs[0].series["positions"], equal_nan=True)
        assert np.array_equal(other.traffic["arrive_s"], runs[0].traffic["arrive_s"], equal_nan=True)


def test_compiled_checks_match_numpy_on_perturbed_flights(small_city, monkeypatch):
    """The compiled lane check and opposite clearance give the numpy numbers (flags, deepest
    excursion, least distance) on the states of a real run, moved off their lanes by noise of
    0-6 m so that many UAVs are out of lane."""
    pytest.importorskip("numba")
    import skydesign.simulate.swarm as swarm
    from skydesign.simulate.kernel import _out_of_lane_numpy
    from skydesign.simulate.metrics import opposite_separation

    rng = np.random.default_rng(0)
    seen = {"states": 0, "off_lane": 0}
    real = swarm.check_volumes

    def check(plan, fleet, slots, tally, now_s):
        K, F = plan.kernel, slots.F
        for scale in (0.0, 2.0, 6.0):
            p = slots.p + rng.normal(size=slots.p.shape) * scale
            off_a, depth_a = _out_of_lane_numpy(plan.volumes, p, slots.live, F, plan.legs, plan.hand)
            unknown = np.full(len(p), -np.inf)  # no margin known: every UAV checked
            off_b, depth_b = K.out_of_lane(plan.volumes, p, slots.live, F, plan.legs, plan.hand, slots.vm, unknown, now_s)
            assert np.array_equal(off_a, off_b) and depth_a == depth_b
            I, J = np.triu_indices(len(p), 1)
            r = plan.r_a + 5 * scale
            assert opposite_separation(p, slots.live, F, I, J, r) == K.opposite(p, slots.live, F, I, J, r)
            seen["states"] += 1
            seen["off_lane"] += int(off_a.sum())
        return real(plan, fleet, slots, tally, now_s)

    monkeypatch.setattr(swarm, "check_volumes", check)
    monkeypatch.setenv("SKYDESIGN_SIM_KERNEL", "numba")
    for hub in ("rotary", "direct"):
        simulate(small_city, SwarmSettings(uavs=30, seed=1, duration_s=20, hub=hub))
    assert seen["states"] > 100 and seen["off_lane"] > 1000


def test_compiled_checks_skip_only_the_uavs_their_margin_proves_inside(small_city, monkeypatch):
    """The compiled containment and lane checks skip a UAV until its margin at an earlier check, flown
    at its maximum speed, is used up. On the legs of a real run, UAVs flying straight at their
    maximum speed (a third sideways along their leg's ``n``, a third along ``b``, a third at random,
    either way) are flagged at every period end exactly as by checking every UAV; many leave their
    lane and volume, and many checks are skipped (a margin 1 % too generous fails this)."""
    pytest.importorskip("numba")
    import skydesign.simulate.swarm as swarm

    states = []
    real = swarm.check_volumes

    def capture(plan, fleet, slots, tally, now_s):
        states.append((plan, slots.p.copy(), slots.live.copy(), {k: v.copy() for k, v in slots.F.items()},
                       slots.vm.copy(), now_s))
        return real(plan, fleet, slots, tally, now_s)

    monkeypatch.setattr(swarm, "check_volumes", capture)
    monkeypatch.setenv("SKYDESIGN_SIM_KERNEL", "numba")
    for hub in ("rotary", "direct"):
        simulate(small_city, SwarmSettings(uavs=30, seed=3, duration_s=20, hub=hub))
    rng = np.random.default_rng(5)
    flipped = skipped = checked = 0
    for plan, p0, live, F, vm, t0 in states[::10]:
        K, vol, n = plan.kernel, plan.volumes, len(p0)
        way = rng.choice([-1.0, 1.0], n)[:, None]
        d = np.where((np.arange(n) % 3 == 0)[:, None], F["n"], np.where((np.arange(n) % 3 == 1)[:, None], F["b"],
                                                                           rng.normal(size=(n, 3)))) * way
        d /= np.linalg.norm(d, axis=1)[:, None]
        until_vol, until_lane = np.full(n, -np.inf), np.full(n, -np.inf)
        was_out = np.zeros(n, dtype=bool)
        for k in range(40):
            now = t0 + k * plan.dt_s
            p = p0 + d * (vm * (now - t0))[:, None]
            skipped += int(np.sum(live & (now < until_vol))) + int(np.sum(live & (now < until_lane)))
            checked += 2 * int(live.sum())
            out_a = vol.outside(p, live, F["airway"], F["node2"], F["node"], F["airway2"])
            out_b = K.outside(vol, p, live, F["airway"], F["node2"], F["node"], F["airway2"], vm, until_vol, now)
            off_a, depth_a = vol.out_of_lane(p, live, F, plan.legs, plan.hand)
            off_b, depth_b = K.out_of_lane(vol, p, live, F, plan.legs, plan.hand, vm, until_lane, now)
            assert np.array_equal(out_a, out_b) and np.array_equal(off_a, off_b) and depth_a == depth_b
            flipped += int(np.sum(off_a & ~was_out))
            was_out |= off_a
    assert flipped > 50 and skipped > 0.3 * checked


def _crowd(rng, n: int, m: int):
    """A crowd of ``n`` UAVs within a few r_a of each other (some on rings, some leaving, some not live,
    mixed priorities) and ``m`` random pairs of them."""
    p = rng.normal(size=(n, 3)) * [4.0, 4.0, 1.0]
    v = rng.normal(size=(n, 3)) * 3.0
    A = rng.normal(size=(n, 3)) * 5.0
    t = rng.normal(size=(n, 3))
    t /= np.linalg.norm(t, axis=1)[:, None]
    kind = rng.integers(0, 2, n).astype(np.int8)
    cw = rng.integers(-1, 6, n)
    s_lo = rng.normal(size=n) * 3.0
    live = rng.random(n) > 0.1
    p[~live] = np.nan
    vm = rng.uniform(6.0, 10.0, n)
    pairs = rng.integers(0, n, (m, 2))
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return p, v, A, t, cw, s_lo, kind, live, vm, pairs, rng.integers(0, 2, n), rng.uniform(1.0, 3.0, n)


@pytest.mark.parametrize("paper_rotary, hand", [(False, 1.0), (False, -1.0), (True, 1.0)])
def test_compiled_yielding_and_pair_gains_match_numpy_bit_for_bit(paper_rotary, hand):
    """The right of way, the give-way factor on the line term and the pair gains: the compiled pass
    gives the numpy reference's numbers exactly, on crowds where many pairs give way."""
    pytest.importorskip("numba")
    grid, tree = choose(10_000), choose(1)
    rng = np.random.default_rng(7)
    gave_way = 0
    for _ in range(5):
        p, v, A, t, cw, s_lo, kind, live, vm, pairs, pr, ak = _crowd(rng, 400, 3000)
        I, J = pairs[:, 0], pairs[:, 1]
        args = (p, v, A, t, cw, s_lo, kind, live, vm, I, J, 4.0, 1.0, 3.0, hand, paper_rotary)
        local_a, vl_a = tree.yielding(*args)
        local_b, vl_b = grid.yielding(*args)
        assert np.array_equal(local_a, local_b) and np.array_equal(vl_a, vl_b)
        gave_way += int(np.sum(vl_a < vm))
        wa = tree.weights(I, J, J[::-1].copy(), I[::-1].copy(), pr, local_a, ak)
        wb = grid.weights(I, J, J[::-1].copy(), I[::-1].copy(), pr, local_a, ak)
        assert all(np.array_equal(a, b) for a, b in zip(wa, wb, strict=True))
    assert gave_way == 0 if paper_rotary else gave_way > 100  # no right of way, nobody gives way


def test_first_ready_uav_of_each_airport_is_what_unique_gives():
    """The departures' O(n) choice of each airport's first ready UAV equals np.unique's first indices."""
    from skydesign.simulate.departures import _first_of_each

    rng = np.random.default_rng(3)
    for n, ports in ((1, 1), (37, 400), (5000, 3), (10_000, 400)):
        group = rng.integers(0, ports, n)
        assert np.array_equal(_first_of_each(group, ports), np.unique(group, return_index=True)[1])

