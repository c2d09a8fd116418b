"""Tests of the swarm simulator (skydesign.simulate): control terms, single-UAV kinematics, pair
interactions, rotary exits, determinism, and an end-to-end check on sized designs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from skydesign.errors import InputError
from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.simulate import METRIC_KEYS, SwarmSettings, simulate
from skydesign.simulate.control import avoidance, barrier_push, bump, curb_terms, lag_barrier, smooth_min1
from skydesign.simulate.legs import ROTARY, LegBuilder, cross3
from skydesign.sizing import size

R_A = 3.0
R_S = 1.0


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def straight():
    """One 200 m airway between two airports, sized by the paper's method."""
    return size(from_arrays([[0, 0, 0], [200, 0, 0]], [[0, 1]]), Params()).design


@pytest.fixture(scope="module")
def star():
    """A five-arm hub with irregular angles, airports 160 m out, sized by the paper's method."""
    angles = np.deg2rad([0.0, 65.0, 150.0, 215.0, 290.0])
    xyz = [[0, 0, 0]] + [[160 * math.cos(a), 160 * math.sin(a), 0] for a in angles]
    return size(from_arrays(xyz, [[0, k] for k in range(1, 6)]), Params()).design


def exact_travel_time(length_m: float, v: float, l: float) -> float:
    """Time for p' = v, v' = -l (v - v_c), |v_c| = v along the track, from rest, to cover length_m."""
    return brentq(lambda t: v * (t - (1.0 - math.exp(-l * t)) / l) - length_m, 1e-9, 1e6)


# ----------------------------------------------------------------------------- control terms
def test_bump_and_fillet_values():
    sigma, dsigma = bump(np.array([0.0, 1.0, 1.5, 2.0, 3.0]), 1.0, 2.0)
    assert np.allclose(sigma, [1.0, 1.0, 0.5, 0.0, 0.0])
    assert np.allclose(dsigma, [0.0, 0.0, -1.5, 0.0, 0.0])
    eps = 0.1
    x = np.array([0.5, 1.0 - eps * (1 - 1 / math.sqrt(2)), 1.0, 1.0 + (math.sqrt(2) - 1) * eps, 2.0])
    s, ds = smooth_min1(x, eps)
    assert s[0] == 0.5 and ds[0] == 1.0 and s[-1] == 1.0 and ds[-1] == 0.0
    assert np.isclose(s[1], x[1]) and np.isclose(ds[1], 1.0)  # tangent to y = x
    assert np.isclose(s[3], 1.0) and np.isclose(ds[3], 0.0, atol=1e-6)  # tangent to y = 1
    # the fillet's middle: circle of radius eps centred at (1 + (sqrt2 - 1) eps, 1 - eps)
    cx, cy = 1 + (math.sqrt(2) - 1) * eps, 1 - eps
    assert np.isclose(s[2], cy + math.sqrt(eps**2 - (1 - cx) ** 2))


def test_barrier_matches_derivative_of_potential():
    """push = -V'(x) (r_a - 2 r_s)**2 with V = sigma / D, checked by central differences of V."""
    eps = 1e-6

    def V(x):
        tau = np.clip((x - 2 * R_S) / (R_A - 2 * R_S), 0, 1)
        sigma = 2 * tau**3 - 3 * tau**2 + 1
        D = (1 + eps) * x - 2 * R_S * np.minimum(x / (2 * R_S), 1.0)
        return sigma / D

    x = np.array([2.05, 2.3, 2.5, 2.75, 2.95])
    h = 1e-6
    expected = -(V(x + h) - V(x - h)) / (2 * h) * (R_A - 2 * R_S) ** 2
    assert np.allclose(barrier_push(x, 2 * R_S, R_A), expected, rtol=1e-5)


def test_avoidance_points_away_at_every_distance_below_r_a():
    """The sign pitfall of docs/flight-control.md: never an attraction, at any distance below r_a."""
    xs = np.concatenate([np.geomspace(1e-9, 2 * R_S, 200), np.linspace(2 * R_S, R_A, 400, endpoint=False)])
    assert np.all(barrier_push(xs, 2 * R_S, R_A) > 0)
    assert np.all(barrier_push(np.array([R_A, R_A + 1, np.inf]), 2 * R_S, R_A) == 0)
    direction = np.array([0.6, -0.8, 0.0])
    for x in xs[::20]:
        xi = np.array([[0.0, 0.0, 0.0], x * direction])
        u = avoidance(xi, np.array([0]), np.array([1]), np.array([1.0]), np.array([1.0]), R_S, R_A)
        assert u[0] @ direction < 0 < u[1] @ direction  # each away from the other
        assert np.allclose(np.cross(u[0], direction), 0, atol=1e-9 * np.linalg.norm(u[0]))


def test_higher_priority_leaves_lower_out_of_its_sum():
    xi = np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0]])
    u = avoidance(xi, np.array([0]), np.array([1]), np.array([0.0]), np.array([1.0]), R_S, R_A)
    assert np.all(u[0] == 0) and u[1, 0] > 0


@pytest.mark.parametrize("offset", [-0.5, 0.0, 0.2, 0.5, 1.0, 1.5, 2.0, 2.9])
def test_curb_pushes_back_into_the_carriageway(offset):
    """A UAV ``offset`` metres inside (negative: outside) a wall is pushed back in, for each wall."""
    n = np.array([[0.0, -1.0, 0.0]])
    b = np.array([[0.0, 0.0, 1.0]])
    lo, hi, flo, fhi = 1.5, 10.5, -4.5, 4.5  # a 9 m x 9 m carriageway
    gain = np.array([5.0])
    centre_y, centre_z = (lo + hi) / 2, 0.0
    for wall, normal, pos in (("lo", n, (lo + offset, centre_z)), ("hi", -n, (hi - offset, centre_z)),
                              ("floor", b, (centre_y, flo + offset)), ("ceiling", -b, (centre_y, fhi - offset))):
        y, z = pos
        rel = y * n + z * b
        u = curb_terms(rel, n, b, np.array([lo]), np.array([hi]), np.array([flo]), np.array([fhi]), gain, R_S, R_A)
        assert (u @ normal[0])[0] > 0, wall
        assert np.all(np.isfinite(u))
    # the centre of a wide carriageway feels nothing
    rel = centre_y * n
    u = curb_terms(rel, n, b, np.array([lo]), np.array([hi]), np.array([flo]), np.array([fhi]), gain, R_S, R_A)
    assert np.allclose(u, 0)


# ----------------------------------------------------------------------------- kinematics
def test_one_uav_reaches_finishing_line_at_its_speed(straight):
    v, l = 6.0, 5.0
    sim = simulate(straight, SwarmSettings(uavs=1, routes=(("0", "1"),), speeds_mps=(v,), l_per_s=l, sample_hz=20))
    m = sim.metrics
    assert m["status"] == "pass" and m["completed"] == 1
    # departure at the airport mouth, arrival at the other airport's mouth
    d = straight
    rho = math.sqrt(max(d.r_IT[0] ** 2 - d.w[0] ** 2, 0.0))
    length = 200.0 - 2 * rho
    expected = exact_travel_time(length, v, l)
    dt_sub = m["dt_s"] / m["substeps"]
    assert abs(m["mean_travel_time_s"] - expected) <= dt_sub + 1e-9
    pos = sim.series["positions"][:, 0]
    t = sim.series["sample_t_s"]
    ok = np.isfinite(pos[:, 0]) & (t > 3.0) & (t < expected - 1.0)
    speed = np.linalg.norm(np.diff(pos[ok], axis=0), axis=1) / np.diff(t[ok])
    assert np.allclose(speed, v, rtol=1e-3)
    assert np.allclose(pos[ok, 1], pos[ok, 1][0]) and np.allclose(pos[ok, 2], 0)  # no lateral drift


@pytest.mark.parametrize("rotation, side", [("cw", 1.0), ("ccw", -1.0)])
def test_head_on_in_opposite_carriageways_never_interact(straight, rotation, side):
    """Each UAV on its lane centre: left of its direction with the paper's clockwise rotation, right
    with counter-clockwise (the default is clockwise, the paper's sense)."""
    v = 7.0
    single = simulate(straight, SwarmSettings(uavs=1, routes=(("0", "1"),), speeds_mps=(v,), rotation=rotation))
    pair = simulate(straight, SwarmSettings(uavs=2, routes=(("0", "1"), ("1", "0")), speeds_mps=(v, v), sample_hz=20,
                                            rotation=rotation))
    assert pair.metrics["status"] == "pass"
    assert np.allclose(pair.traffic["arrive_s"], single.traffic["arrive_s"][0])
    pos = pair.series["positions"]
    c = straight.r_IS[0] / 2 + straight.r_AW[0] / 2
    both = np.all(np.isfinite(pos[:, :, 0]), axis=1)
    assert np.allclose(pos[both, 0, 1], side * c) and np.allclose(pos[both, 1, 1], -side * c)  # each on its lane centre
    gaps = np.linalg.norm(pos[both, 0] - pos[both, 1], axis=1)
    assert gaps.min() >= 2 * c - 1e-6 > R_A


def test_two_in_one_carriageway_keep_safety_radius_and_overtake():
    """A fast UAV catches a slow one in the same carriageway: no collision, and it overtakes."""
    design = size(from_arrays([[0, 0, 0], [600, 0, 0]], [[0, 1]]), Params()).design
    sim = simulate(design, SwarmSettings(uavs=2, routes=(("0", "1"), ("0", "1")), speeds_mps=(5.0, 10.0),
                                         spawn_times_s=(0.0, 2.0)))
    m = sim.metrics
    assert m["status"] == "pass" and m["collisions"] == 0
    assert m["min_separation_m"] >= 2 * m["r_s_m"]
    assert m["min_separation_m"] < R_A  # they did interact
    arrive = sim.traffic["arrive_s"]
    assert arrive[1] < arrive[0]  # overtaken


def _catch_up(design, speeds, spawn, priorities):
    routes = (("0", "1"), ("0", "1"))
    return simulate(design, SwarmSettings(uavs=2, routes=routes, speeds_mps=speeds, spawn_times_s=spawn,
                                          priorities=priorities, sample_hz=20))


def _lateral_span(sim, k):
    y = sim.series["positions"][:, k, 1]
    return float(np.ptp(y[np.isfinite(y)]))


@pytest.mark.parametrize("speeds, spawn", [((6.0, 8.0), (0.0, 4.0)), ((5.0, 10.0), (0.0, 2.0))])
def test_priority_decides_who_yields_not_whether_the_barrier_applies(speeds, spawn):
    """A faster UAV of higher priority catches a slower one in the same carriageway.

    The lower one yields (steps aside, by more than a metre); the higher one keeps only the inner
    barrier, so it is held up less and steps aside less than the lower one and than with equal
    priorities. At 10 vs 5 m/s (closing at 5 m/s: the slower UAV cannot get away across the band
    alone) they collided while the higher-priority UAV left lower ones out of its sum entirely.
    """
    design = size(from_arrays([[0, 0, 0], [600, 0, 0]], [[0, 1]]), Params()).design
    alone = simulate(design, SwarmSettings(uavs=1, routes=(("0", "1"),), speeds_mps=(speeds[1],)))
    ranked = _catch_up(design, speeds, spawn, (0, 1))
    equal = _catch_up(design, speeds, spawn, (0, 0))
    for sim in (ranked, equal):
        m = sim.metrics
        assert m["status"] == "pass" and m["collisions"] == 0
        assert m["min_separation_m"] >= 2 * m["r_s_m"]
    delay = [s.traffic["arrive_s"][1] - s.traffic["spawn_s"][1] - alone.metrics["mean_travel_time_s"] for s in (ranked, equal)]
    assert delay[0] < delay[1]  # priority: held up less than with equal priorities
    assert _lateral_span(ranked, 0) > 1.0  # the lower one stepped aside
    assert _lateral_span(ranked, 1) < _lateral_span(equal, 1)
    assert _lateral_span(ranked, 1) < 0.6 * _lateral_span(ranked, 0)


# ----------------------------------------------------------------------------- vehicle lag
def test_lag_barrier_acts_only_where_true_positions_are_closer():
    """Zero where the true positions are at least as far apart as the filtered ones; else away, and unbounded."""
    r_lag = 2 * R_S + 0.25 * (R_A - 2 * R_S)
    I, J, w = np.array([0]), np.array([1]), np.array([1.0])
    xi = np.array([[0.0, 0.0, 0.0], [2.6, 0.0, 0.0]])
    for gap in (2.6, 2.7, 3.5):  # true positions as far or farther: nothing
        p = np.array([[0.0, 0.0, 0.0], [0.0, gap, 0.0]])
        assert np.all(lag_barrier(p, xi, I, J, w, w, R_S, r_lag) == 0)
    direction = np.array([0.0, 1.0, 0.0])
    sizes = []
    for gap in (2.2, 2.1, 2.01, 2.0001):
        p = np.array([[0.0, 0.0, 0.0], gap * direction])
        u = lag_barrier(p, xi, I, J, w, w, R_S, r_lag)
        assert u[0] @ direction < 0 < u[1] @ direction  # along p_i - p_j, each away from the other
        sizes.append(u[1] @ direction)
    assert np.all(np.diff(sizes) > 0) and sizes[-1] > 1e3


def _head_on(kernel, lag_on, offset_m, speed_mps=10.0, l_per_s=3.5, time_s=3.0):
    """Two UAVs flying head-on along one lane with no walls, ``offset_m`` apart sideways, through the
    sub-step ``kernel``; returns the smallest true and filtered separations and the final state."""
    from skydesign.simulate.legs import STRAIGHT

    r_s, r_a, n = R_S, R_A, 2
    dts = 0.0125  # 2 v dt_sub = 0.25 (r_a - 2 r_s), as the simulator steps 10 m/s
    p = np.array([[-15.0, 0.0, 0.0], [15.0, offset_m, 0.0]])
    v = np.array([[speed_mps, 0.0, 0.0], [-speed_mps, 0.0, 0.0]])
    t = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    nr = np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    z3, inf, zero = np.zeros((n, 3)), np.full(n, np.inf), np.zeros(n)
    vm = np.full(n, speed_mps)
    I, J = np.array([0]), np.array([1])
    wq = vm[:1] * float(lag_on)
    a = math.exp(-l_per_s * dts)
    consts = np.array([l_per_s, dts, a, (1.0 - a) / l_per_s, r_s, r_a, 2 * r_s + 0.5 * (r_a - 2 * r_s), 0.5,
                       0.5 / dts, 2 * r_s + 0.25 * (r_a - 2 * r_s), r_a, 1.0])
    d_p = d_xi = np.inf
    for _ in range(int(round(time_s / dts))):
        kernel(p, v, np.ones(n, dtype=bool), np.full(n, STRAIGHT, dtype=np.int8), z3, t.copy(), nr.copy(),
               np.tile([0.0, 0.0, 1.0], (n, 1)), -inf, inf, -inf, inf, inf, z3, z3, np.full(n, 1e9), z3, z3, zero,
               zero, np.full(n, -1), zero, zero, vm, vm, vm, I, J, vm[I], vm[J], zero[:1], zero[:1], I, J, wq, wq.copy(),
               consts, False, np.zeros(n, dtype=bool), np.zeros(1, dtype=bool))
        xi = p + v / l_per_s
        d_p = min(d_p, float(np.linalg.norm(p[0] - p[1])))
        d_xi = min(d_xi, float(np.linalg.norm(xi[0] - xi[1])))
    return d_p, d_xi, p, v


@pytest.mark.parametrize("offset_m", [0.0, 0.75, 1.0, 1.25, 1.4])
def test_true_positions_kept_apart_when_the_vehicle_lags(offset_m):
    """The barrier on filtered positions holds them >= 2.75 m apart here, but the vehicles lag them by
    v / l (10 m/s at l = 3.5 /s, an accepted setting: 2.9 m); passing head-on at up to 1.4 m offset,
    the lag barrier keeps their true positions 2 r_s = 2 m apart too (without it, 1.93 m at 1.25 m)."""
    from skydesign.simulate.kernel import substep_numpy

    d_p, d_xi, _, _ = _head_on(substep_numpy, True, offset_m)
    assert d_xi >= 2.75  # the filtered barrier was never the problem
    assert d_p >= 2 * R_S


@pytest.mark.slow
def test_lag_barrier_compiled_gives_the_same_numbers():
    pytest.importorskip("numba")
    from skydesign.simulate._compiled import substep_numba
    from skydesign.simulate.kernel import substep_numpy

    a = _head_on(substep_numpy, True, 1.25)
    b = _head_on(substep_numba, True, 1.25)
    assert a[:2] == b[:2] and np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])


# ----------------------------------------------------------------------------- give way
def test_a_uav_that_gives_way_does_not_press_on():
    """A ring UAV yielding to a leaving UAV straight ahead must not keep pushing into it (pinned at the
    outer wall, it would block that UAV and lock the ring): its line term fades to zero at 2 r_s
    straight ahead; abeam, behind, beyond r_a, or when it has the right of way, it is untouched."""
    from skydesign.simulate.yielding import give_way

    t = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    ring, A = np.zeros(2, dtype=bool), np.zeros((2, 3))
    I, J, live = np.array([0]), np.array([1]), np.ones(2, dtype=bool)
    local = np.array([1, 2])  # UAV 0 (ring) yields to UAV 1 (leaving)

    def g(other_xy):
        xi = np.array([[0.0, 0.0, 0.0], [*other_xy, 0.0]])
        return give_way(xi, t, ring, A, local, I, J, live, R_S, R_A)

    assert np.allclose(g((2 * R_S, 0.0)), [0.0, 1.0])  # straight ahead at 2 r_s: stops pressing
    assert np.allclose(g((R_A, 0.0)), [1.0, 1.0]) and np.allclose(g((R_A + 1, 0.0)), [1.0, 1.0])
    assert np.allclose(g((0.0, 2.2)), [1.0, 1.0])  # abeam
    assert np.allclose(g((-2.2, 0.0)), [1.0, 1.0])  # behind
    ahead = [g((x, 0.0))[0] for x in np.linspace(2 * R_S, R_A, 11)]
    assert np.all(np.diff(ahead) > 0)  # fades smoothly with the distance
    oblique = g((2.2 * math.cos(0.5), 2.2 * math.sin(0.5)))[0]
    assert g((2.2, 0.0))[0] < oblique < 1.0  # and with the angle
    # on a ring, the direction of travel is the tangent at xi (counter-clockwise about A)
    xi = np.array([[20.0, 0.0, 0.0], [20.0, 2.2, 0.0]])
    gr = give_way(xi, np.zeros((2, 3)), np.array([True, False]), A, local, I, J, live, R_S, R_A)
    assert gr[0] < 0.5 and gr[1] == 1.0


# ----------------------------------------------------------------------------- rotary island
@pytest.mark.slow
@pytest.mark.parametrize("rotation", ["cw", "ccw"])
def test_rotary_exit_at_the_right_airway_for_every_mouth(star, rotation):
    """For every (in, out) pair of a five-arm hub: circulate in the rotation's sense, leave into the
    right carriageway (keep left clockwise, right counter-clockwise) of the right airway, arrive at
    the right airport. (Clockwise, the paper's sense, is the default.)"""
    net = star.network
    routes = [(str(a), "0", str(b)) for a in range(1, 6) for b in range(1, 6) if a != b]
    sim = simulate(star, SwarmSettings(uavs=len(routes), routes=tuple(routes), speeds_mps=(6.0,) * len(routes),
                                       spawn_times_s=tuple(40.0 * k for k in range(len(routes))), sample_hz=20,
                                       rotation=rotation))
    assert sim.metrics["status"] == "pass"
    pos, modes = sim.series["positions"], sim.series["modes"]
    builder = LegBuilder(star, rotation=rotation)
    sense = 1.0 if rotation == "ccw" else -1.0
    for k, (a, _, b) in enumerate(routes):
        ring = np.flatnonzero(modes[:, k] == ROTARY)
        assert len(ring) > 0
        ang = sense * np.unwrap(np.arctan2(pos[ring, k, 1], pos[ring, k, 0]))
        assert np.all(np.diff(ang) > 0)  # in the rotation's sense all the way
        after = pos[ring[-1] + 1, k]
        e, d = builder.pair_to_airway[(0, net.index[b])]
        _, _, A, t, n, _, _ = builder.frame(e, d)
        lateral = (after - A) @ n
        assert (after - A) @ t > 0
        assert star.r_IS[e] / 2 <= lateral <= star.r_IS[e] / 2 + star.r_AW[e]
        # the sweep is the angle in the rotation's sense from the entry mouth to the exit mouth
        u_in = net.xyz[net.index[a]] / np.linalg.norm(net.xyz[net.index[a]])
        u_out = net.xyz[net.index[b]] / np.linalg.norm(net.xyz[net.index[b]])
        ccw = sense * (math.atan2(u_out[1], u_out[0]) - math.atan2(u_in[1], u_in[0])) % (2 * math.pi)
        assert abs((ang[-1] - ang[0]) - ccw) < math.radians(35)


def test_direct_hub_mode_crosses_without_rotation(star):
    routes = (("1", "0", "3"), ("3", "0", "1"))
    sim = simulate(star, SwarmSettings(uavs=2, routes=routes, hub="direct"))
    assert sim.metrics["status"] == "pass"
    assert not np.any(sim.series["modes"] == ROTARY)


# ----------------------------------------------------------------------------- determinism, metrics
def test_same_seed_same_result_different_seed_different_traffic(star):
    def run(seed):
        return simulate(star, SwarmSettings(uavs=12, seed=seed, spawn_rate_per_s=0.5, duration_s=60))

    a, b, c = run(3), run(3), run(4)
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_s", "real_time_factor")}
    assert strip(a.metrics) == strip(b.metrics)
    assert a.traffic["routes"] == b.traffic["routes"]
    assert np.array_equal(a.series["positions"], b.series["positions"], equal_nan=True)
    assert a.traffic["routes"] != c.traffic["routes"] or not np.array_equal(a.traffic["speed_max_mps"], c.traffic["speed_max_mps"])
    assert not np.array_equal(a.traffic["depart_s"], c.traffic["depart_s"])


def test_metrics_keys_and_json_are_clean(star):
    sim = simulate(star, SwarmSettings(uavs=3, seed=1, duration_s=5))  # too short: routes incomplete
    assert tuple(sim.metrics)[: len(METRIC_KEYS)] == METRIC_KEYS
    text = json.dumps(sim.to_json(), allow_nan=False)
    assert json.loads(text)["simulation"]["status"] == "fail"
    assert sim.metrics["completed"] < 3


@pytest.mark.parametrize("bad", [dict(r_s_m=1.5), dict(mode="train"), dict(hub="square"), dict(uavs=0),
                                 dict(dt_s=-1), dict(speed_min_mps=5, speed_max_mps=2), dict(speeds_mps=(1.0,))])
def test_bad_settings_are_refused(star, bad):
    with pytest.raises(InputError):
        simulate(star, SwarmSettings(**{"uavs": 2, **bad}))


# ----------------------------------------------------------------------------- end to end on sized designs
@pytest.mark.parametrize("hub", ["rotary", "direct"])
@pytest.mark.parametrize("mode", ["highway", "waypoint"])
def test_sized_network_keeps_uavs_apart_and_contained(mode, hub):
    """A small city: hub, connection, airports; sized by the paper's method; 40 UAVs."""
    xyz = [[0, 0, 0], [150, 0, 0], [0, 150, 0], [-150, 0, 0], [0, -150, 0], [150, 120, 0]]
    design = size(from_arrays(xyz, [[0, 1], [0, 2], [0, 3], [0, 4], [1, 5]]), Params()).design
    sim = simulate(design, SwarmSettings(uavs=40, seed=2, mode=mode, hub=hub))
    m = sim.metrics
    assert m["completed"] == 40
    assert m["collisions"] == 0
    assert m["containment_violations"] == 0
    assert m["min_separation_cross_m"] is None or m["min_separation_cross_m"] > R_A
    assert m["min_separation_m"] >= 2 * m["r_s_m"]
    assert m["status"] == "pass"


def test_flight_experiment_with_vertical_connectors():
    """The flight experiment's ladder with airports below nodes 1 and 6 (vertical connectors),
    scaled 1.7x horizontally and raised to z = 1.2 m so that the paper's sizing is feasible."""
    xy = {1: (-1, 2.8), 2: (1.4, 2.8), 3: (-1, 0), 4: (1.4, 0), 5: (-1, -2.8), 6: (1.4, -2.8), 7: (-1, 2.8), 8: (1.4, -2.8)}
    xyz = [[1.7 * x, 1.7 * y, 0.0 if k in (7, 8) else 1.2] for k, (x, y) in xy.items()]
    edges = np.array([(1, 2), (1, 3), (2, 4), (3, 4), (3, 5), (4, 6), (5, 6), (1, 7), (6, 8)]) - 1
    net = from_arrays(xyz, edges, node_ids=[str(k) for k in xy])
    params = Params(r_a=0.4, r_AW=0.6, h_AW=0.6)
    result = size(net, params)
    assert result.feasible
    routes = (("8", "6", "5", "3", "1", "7"), ("7", "1", "3", "5", "6", "8"), ("8", "6", "4", "2", "1", "7"),
              ("7", "1", "3", "4", "6", "8"), ("8", "6", "4", "3", "1", "7"), ("7", "1", "3", "5", "6", "8"))
    sim = simulate(result.design, SwarmSettings(uavs=6, routes=routes, speed_min_mps=0.2, speed_max_mps=0.3))
    m = sim.metrics
    assert m["status"] == "pass", m
    assert m["min_separation_m"] >= 2 * m["r_s_m"]


# ----------------------------------------------------------------------------- stability
@pytest.fixture(scope="module")
def small_city():
    xyz = [[0, 0, 0], [150, 0, 0], [0, 150, 0], [-150, 0, 0], [0, -150, 0], [150, 120, 0]]
    return size(from_arrays(xyz, [[0, 1], [0, 2], [0, 3], [0, 4], [1, 5]]), Params()).design


def _finite_pass(sim, n):
    m = sim.metrics
    pos = sim.series["positions"]
    assert np.all(np.isfinite(pos[np.isfinite(pos[:, :, 0])]))
    json.dumps(sim.to_json(), allow_nan=False)
    assert m["status"] == "pass", m
    assert m["completed"] == n and m["collisions"] == 0 and m["min_separation_m"] >= 2 * m["r_s_m"]


def test_long_control_period_runs_in_substeps(small_city):
    """dt = 0.5 s (10x the default): 40 sub-steps per period keep the band unjumped; same verdict."""
    sim = simulate(small_city, SwarmSettings(uavs=20, seed=2, dt_s=0.5))
    v_top = sim.traffic["speed_max_mps"].max()
    assert sim.metrics["substeps"] == math.ceil(2 * v_top * 0.5 / (0.25 * (R_A - 2 * R_S)))
    _finite_pass(sim, 20)


@pytest.mark.parametrize("bad, words", [(dict(dt_s=100.0), ("dt_s = 100", "sub-steps", "--dt")),
                                        (dict(l_per_s=1.0), ("l_per_s = 1", "lags", "l_per_s >= 3.33"))])
def test_settings_that_cannot_run_stably_are_refused(star, bad, words):
    settings = SwarmSettings(uavs=2, **bad)
    problems = settings.problems(R_A)
    assert len(problems) == 1 and all(w in problems[0] for w in words), problems
    with pytest.raises(InputError) as info:
        simulate(star, settings)
    assert all(w in str(info.value) for w in words)


def test_stiff_velocity_tracking_is_stable(small_city):
    """l dt_sub = 125: the exact zero-order hold has no step-size limit (a forward Euler would blow up)."""
    _finite_pass(simulate(small_city, SwarmSettings(uavs=20, seed=2, l_per_s=1e4)), 20)


def test_dense_spawns_queue_without_collision(straight):
    """40 UAVs ready at t = 0 at one airport: they leave one by one as the departure point clears."""
    n = 40
    sim = simulate(straight, SwarmSettings(uavs=n, routes=(("0", "1"),) * n, spawn_times_s=(0.0,) * n))
    _finite_pass(sim, n)
    spawn = np.sort(sim.traffic["spawn_s"])
    assert np.all(np.diff(spawn) > 0)  # one at a time


def test_coincident_uavs_get_a_defined_push_apart():
    """Two UAVs at exactly the same point: finite, opposite, saturating pushes (no division by zero)."""
    xi = np.array([[5.0, 1.0, 0.0], [5.0, 1.0, 0.0]])
    with np.errstate(all="raise"):
        u = avoidance(xi, np.array([0]), np.array([1]), np.array([2.0]), np.array([2.0]), R_S, R_A)
    assert np.all(np.isfinite(u))
    assert np.allclose(u[0], -u[1]) and u[0, 0] > 0 and np.allclose(u[:, 1:], 0)
    assert np.linalg.norm(u[0]) > 1e6  # far beyond any speed: the saturated command is v_max, away


def test_verlet_lists_do_not_change_the_flight(small_city, monkeypatch):
    """Lists rebuilt 20x more often (tiny skin) fly the same traffic: the lists only drop pairs that
    cannot come within r_a, so results agree up to floating-point summation order."""
    import skydesign.simulate.swarm as swarm

    base = simulate(small_city, SwarmSettings(uavs=40, seed=2, sample_hz=20))
    monkeypatch.setattr(swarm, "SKIN_TIME_S", 0.25 / 20)
    tight = simulate(small_city, SwarmSettings(uavs=40, seed=2, sample_hz=20))
    assert tight.metrics["list_builds"] > 5 * base.metrics["list_builds"]
    for key in ("status", "completed", "collisions", "containment_violations", "steps"):
        assert base.metrics[key] == tight.metrics[key]
    assert math.isclose(base.metrics["min_separation_m"], tight.metrics["min_separation_m"], rel_tol=1e-9)
    a, b = base.series["positions"], tight.series["positions"]
    assert np.array_equal(np.isnan(a), np.isnan(b))
    assert np.nanmax(np.abs(a - b)) < 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("mode, hub", [("highway", "rotary"), ("waypoint", "direct")])
def test_compiled_kernel_gives_the_same_numbers(small_city, monkeypatch, mode, hub):
    """The optional numba sub-step repeats the numpy one operation by operation: bit-identical."""
    pytest.importorskip("numba")
    runs = {}
    for name in ("numpy", "numba"):
        monkeypatch.setenv("SKYDESIGN_SIM_KERNEL", name)
        runs[name] = simulate(small_city, SwarmSettings(uavs=40, seed=2, mode=mode, hub=hub, sample_hz=20))
        assert runs[name].metrics["kernel"] == name
    a, b = runs["numpy"], runs["numba"]
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_s", "real_time_factor", "kernel")}
    assert strip(a.metrics) == strip(b.metrics)
    assert np.array_equal(a.series["positions"], b.series["positions"], equal_nan=True)
    assert np.array_equal(a.traffic["arrive_s"], b.traffic["arrive_s"], equal_nan=True)


def test_the_compiled_kernel_runs_many_uavs_and_long_runs(monkeypatch):
    """``auto`` compiles from 500 UAVs on, or for a run expected to last 1,000 control periods: the size
    command's short simulation of the bundled city (28 UAVs, 5,146 periods) took 18 s on numpy's small
    arrays, 2.4 s compiled; below both, loading the compiled code would cost more than it saves."""
    pytest.importorskip("numba")
    from skydesign.simulate.kernel import AUTO_MIN_PERIODS, AUTO_MIN_UAVS, choose

    monkeypatch.delenv("SKYDESIGN_SIM_KERNEL", raising=False)
    assert choose(AUTO_MIN_UAVS).name == "numba" and choose(28, AUTO_MIN_PERIODS).name == "numba"
    assert choose(AUTO_MIN_UAVS - 1, AUTO_MIN_PERIODS - 1).name == "numpy"
    monkeypatch.setenv("SKYDESIGN_SIM_KERNEL", "numpy")
    assert choose(10_000, 1e6).name == "numpy"
    monkeypatch.delenv("SKYDESIGN_SIM_KERNEL")
    from pathlib import Path

    from skydesign.network import read_network
    from skydesign.pipeline import short_simulation

    design = size(read_network(Path(__file__).resolve().parent.parent / "cases" / "city16.graphml"), Params()).design
    run = short_simulation(design)
    assert run.metrics["kernel"] == "numba" and run.metrics["steps"] >= AUTO_MIN_PERIODS
    assert run.metrics["completed"] == run.metrics["uavs"] == 28


def test_a_first_compile_of_the_kernel_is_announced(tmp_path, caplog):
    """Numba's first call compiles the kernel (about half a minute on 2 cores): `choose` says so when the
    kernel has no cached code, and says nothing once it has, or when numba does not say where its cache is."""
    pytest.importorskip("numba")
    from types import SimpleNamespace

    from skydesign.simulate import _compiled
    from skydesign.simulate.kernel import choose, compiled_cache_is_empty

    def dispatcher(index):
        return SimpleNamespace(_cache=SimpleNamespace(_cache_file=SimpleNamespace(_index_path=str(index))))

    (tmp_path / "kept.nbi").write_bytes(b"")
    assert compiled_cache_is_empty(dispatcher(tmp_path / "none.nbi"))
    assert not compiled_cache_is_empty(dispatcher(tmp_path / "kept.nbi"))
    assert not compiled_cache_is_empty(SimpleNamespace())
    cache = _compiled.step_numba._cache._cache_file
    index = cache._index_path
    try:
        with caplog.at_level("INFO", logger="skydesign"):
            cache._index_path = str(tmp_path / "kept.nbi")
            choose(1000)
            assert "compiling" not in caplog.text
            cache._index_path = str(tmp_path / "none.nbi")
            choose(1000)
    finally:
        cache._index_path = index
    assert "compiling the simulator's kernel for this machine" in caplog.text


# ----------------------------------------------------------------------------- metrics that can fail
def _leg_fields(builder, legs_idx):
    legs = builder.table()
    F = {k: getattr(legs, k)[legs_idx] for k in ("kind", "A", "t", "n", "b", "lat_lo", "lat_hi", "b_lo", "b_hi", "cyl_R",
                                                 "cw", "cw_in", "cw_out", "node", "s_lo", "s_hi", "opposed")}
    F["prev"] = np.full(len(legs_idx), -1)
    return F, legs


@pytest.mark.parametrize("rotation, side", [("cw", 1.0), ("ccw", -1.0)])
def test_lane_check_refuses_the_isolation_strip_and_the_opposite_carriageway(straight, rotation, side):
    """The volume test accepts a UAV anywhere in its airway's cuboid; the lane test only in its own
    carriageway: lateral offset r_IS/2 .. r_IS/2 + r_AW on the keep side (left clockwise)."""
    from skydesign.simulate.metrics import Volumes

    builder = LegBuilder(straight, rotation=rotation)
    leg = builder.airway_leg(0, 0, "term")  # 0 -> 1, along +x
    half, width = straight.r_IS[0] / 2, straight.r_AW[0]
    y = np.array([half + width / 2, half + 1e-6, half / 2, -(half + width / 2), half + width + 0.5])
    p = np.column_stack([np.full(5, 100.0), side * y, np.zeros(5)])
    F, legs = _leg_fields(builder, np.full(5, leg))
    vol = Volumes.of(straight)
    live = np.ones(5, dtype=bool)
    off, depth = vol.out_of_lane(p, live, F, legs, builder.hand)
    assert off.tolist() == [False, False, True, True, True]
    assert depth == pytest.approx(half + width / 2 + half)  # the opposite lane centre: r_IS/2 + r_AW/2 past the curb
    inside = ~vol.outside(p, live, F["cw"] * 0, np.full(5, -1), np.full(5, -1), np.full(5, -1))
    assert inside.tolist() == [True, True, True, True, False]  # the cuboid holds the strip and the other lane


def _connection(theta_deg, arm_m=150.0):
    t = math.radians(theta_deg)
    xyz = [[arm_m, 0, 0], [0, 0, 0], [arm_m * math.cos(t), arm_m * math.sin(t), 0]]
    return from_arrays(xyz, [[0, 1], [1, 2]])


@pytest.mark.parametrize("rotation", ["cw", "ccw"])
@pytest.mark.parametrize("theta_deg", [20.0, 35.0, 50.0])
def test_acute_connection_hands_off_into_the_lane_not_the_strip(theta_deg, rotation):
    """Through a connection of 20-50 degrees, one direction leaves its chord heading into the next
    airway's isolation strip (at up to 80 degrees to it). Finishing the chord when the filtered
    position could reach the strip's edge keeps both UAVs, at the fastest speed drawn (10 m/s), in
    their lanes; with the chord finished at the strip's edge they entered the strip by 0.09-0.6 m."""
    design = size(_connection(theta_deg), Params()).design
    settings = SwarmSettings(uavs=2, routes=(("0", "1", "2"), ("2", "1", "0")), speeds_mps=(10.0, 10.0),
                             rotation=rotation)
    m = simulate(design, settings).metrics
    assert m["lane_violations"] == 0 and m["lane_excursion_max_m"] == 0.0
    assert m["completed"] == 2 and m["status"] == "pass"


def test_network_without_airports_is_refused_with_what_to_add():
    ring = size(from_arrays([[0, 0, 0], [200, 0, 0], [100, 170, 0]], [[0, 1], [1, 2], [2, 0]]), Params()).design
    with pytest.raises(InputError) as err:
        simulate(ring, SwarmSettings(uavs=4))
    assert "has 0 airport(s)" in str(err.value) and "add a node with one airway" in str(err.value)


def test_chord_heading_into_the_strip_finishes_by_the_filtered_lead(star):
    """A strip chord finishes ``handoff_lead_m`` early exactly when it leaves heading into its next
    airway's strip; there its finishing line plus the lead is the strip's edge on the cylinder
    wall (the chord's end)."""
    lead = 2.5
    early, plain = LegBuilder(star, hub_mode="direct", handoff_lead_m=lead), LegBuilder(star, hub_mode="direct")
    for e1, e2 in [(0, 1), (1, 0), (0, 2), (2, 0), (1, 3), (3, 1)]:
        for b in (early, plain):
            b.transit_leg(0, e1, 1, e2, 0)
    T1, T0 = early.table(), plain.table()
    _, _, _, _, n_out, _, _ = zip(*(early.frame(int(e2), 0) for e2 in T1.airway2))
    into = np.einsum("ij,ij->i", T1.t, np.array(n_out)) < 0
    assert into.any() and (~into).any()
    np.testing.assert_allclose(T1.s_end[into], T0.s_end[into] - lead, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(T1.s_end[~into], T0.s_end[~into])


def test_opposite_clearance_sees_a_connection_that_breaks_proposition_4():
    """At a 60 degree connection P4 needs r_IS > r_a / sin 30 = 6 m; with r_IS = 3.001 m (P1 only) the
    two chords are r_IS sin 30 = 1.5 m apart, and UAVs on 2 m wide lanes pass about
    (r_IS + r_AW) sin 30 = 2.5 m apart (4 m with P4's strip). Two UAVs meeting there: the
    opposite-direction clearance sees it (below r_a, fail) where the cross-carriageway check, blind
    inside cylinders, does not."""
    from dataclasses import replace

    routes = (("0", "1", "2"), ("2", "1", "0"))
    settings = SwarmSettings(uavs=2, routes=routes, speeds_mps=(7.0, 7.0))
    good = size(_connection(60.0), Params(r_AW=2.0)).design
    assert good.r_IS.min() > 6.0
    ok = simulate(good, settings).metrics
    assert ok["collisions"] == 0 and ok["completed"] == 2
    assert ok["min_separation_opposite_m"] is None or ok["min_separation_opposite_m"] > R_A
    bad = replace(good, r_IS=np.full(2, 3.001))
    m = simulate(bad, settings).metrics
    assert m["min_separation_opposite_m"] is not None and m["min_separation_opposite_m"] < R_A
    assert m["min_separation_cross_m"] is None
    assert m["status"] == "fail"


def test_mirrored_network_with_the_other_rotation_flies_mirrored(star):
    """Clockwise with left-hand traffic is the mirror image of counter-clockwise with right-hand
    traffic: the star mirrored in x = 0 and flown ccw gives the cw trajectories mirrored (to rounding:
    the neighbour pairs come in another order) and the same metrics."""
    net = star.network
    mirrored = size(from_arrays(net.xyz * [-1.0, 1.0, 1.0], net.edges, node_ids=list(net.node_ids)), Params()).design
    routes = (("1", "0", "3"), ("3", "0", "1"), ("2", "0", "4"), ("4", "0", "5"), ("5", "0", "2"))
    common = {"uavs": 5, "routes": routes, "speeds_mps": (6.0, 7.0, 8.0, 9.0, 10.0), "sample_hz": 10}
    a = simulate(star, SwarmSettings(rotation="cw", **common))
    b = simulate(mirrored, SwarmSettings(rotation="ccw", **common))
    pa, pb = a.series["positions"], b.series["positions"] * np.array([-1.0, 1.0, 1.0], dtype=np.float32)
    assert pa.shape == pb.shape
    assert np.allclose(pa, pb, atol=1e-4, equal_nan=True)
    for key in ("status", "completed", "collisions", "containment_violations", "lane_violations"):
        assert a.metrics[key] == b.metrics[key]
    assert a.metrics["min_separation_m"] == pytest.approx(b.metrics["min_separation_m"], abs=1e-6)
    assert a.metrics["mean_travel_time_s"] == pytest.approx(b.metrics["mean_travel_time_s"], abs=1e-6)


def test_waypoints_along_the_lane_are_captured_in_order(straight):
    """Waypoint mode: the lane centre carries a waypoint every 10 r_a (from the mouth to the finishing
    line); a UAV reaches each one within r_a, in order, and only then heads for the next."""
    builder = LegBuilder(straight, rotation="cw", waypoint_spacing_m=10 * R_A)
    legs_idx = builder.route_legs(np.array([0, 1]))
    legs = builder.table()
    wp = legs.wp[legs_idx]
    first = builder.airway_leg(0, 0, "term")
    span = legs.s_end[first] - legs.s_lo[first]
    assert len(legs_idx) == round(span / (10 * R_A))
    assert np.allclose(np.diff(wp[:, 0]), span / len(legs_idx))
    c = straight.r_IS[0] / 2 + straight.r_AW[0] / 2
    assert np.allclose(wp[:, 1], c)  # on the lane centre, keep left
    sim = simulate(straight, SwarmSettings(uavs=1, routes=(("0", "1"),), speeds_mps=(8.0,), mode="waypoint",
                                           sample_hz=20))
    assert sim.metrics["status"] == "pass"
    pos = sim.series["positions"][:, 0]
    pos = pos[np.isfinite(pos[:, 0])]
    d = np.linalg.norm(pos[:, None, :] - wp[None, :, :], axis=2)
    closest = d.argmin(axis=0)
    assert np.all(d.min(axis=0) <= R_A + 8.0 / 20)  # within r_a (plus one sample's flight)
    assert np.all(np.diff(closest) > 0)  # in order


def test_high_priority_share_draws_two_classes_and_keeps_the_traffic(star):
    base = simulate(star, SwarmSettings(uavs=30, seed=4, spawn_rate_per_s=1.0))
    prio = simulate(star, SwarmSettings(uavs=30, seed=4, spawn_rate_per_s=1.0, high_priority_share=0.1))
    assert base.traffic["routes"] == prio.traffic["routes"]
    assert np.array_equal(base.traffic["speed_max_mps"], prio.traffic["speed_max_mps"])
    high = prio.traffic["priority"] == 1
    assert set(np.unique(prio.traffic["priority"])) <= {0, 1} and 0 < high.sum() < 30
    m = prio.metrics
    travel = prio.traffic["arrive_s"] - prio.traffic["spawn_s"]
    assert m["high_priority_uavs"] == int(high.sum())
    assert m["mean_travel_time_high_priority_s"] == pytest.approx(np.nanmean(travel[high]))
    assert m["mean_travel_time_other_s"] == pytest.approx(np.nanmean(travel[~high]))


def test_paper_rotary_flies_the_ring_without_right_of_way(star, monkeypatch):
    """``rotary-paper`` flies the same ring as ``rotary`` but never asks the local right of way."""
    from skydesign.simulate import yielding

    calls = []
    monkeypatch.setattr(yielding, "right_of_way", lambda p, *leg: calls.append(1) or np.zeros(len(p), dtype=np.int64))
    routes = (("1", "0", "3"),)
    sim = simulate(star, SwarmSettings(uavs=1, routes=routes, hub="rotary-paper"))
    assert sim.metrics["status"] == "pass" and np.any(sim.series["modes"] == ROTARY) and not calls
    simulate(star, SwarmSettings(uavs=1, routes=routes, hub="rotary"))
    assert calls


@settings(max_examples=500, deadline=None)
@given(st.lists(st.floats(allow_nan=False, width=64), min_size=6, max_size=6))
def test_leg_frames_cross_product_is_numpy_s_bit_for_bit(values):
    """`cross3` (the legs' frames) gives ``np.cross``'s bits, signed zeros, infinities and NaNs included."""
    a, b = np.array(values[:3]), np.array(values[3:])
    with np.errstate(invalid="ignore", over="ignore"):
        want = np.cross(a, b)
    assert cross3(a, b).tobytes() == want.tobytes()
