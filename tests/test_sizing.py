"""Sizing: hand-derived least designs, the convex program, capacity, exact sizing, infeasibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import NETWORKS, grid, star
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skydesign.certify import certify
from skydesign.network import from_arrays, read_network
from skydesign.params import Params
from skydesign.sizing import capacity, convex, least_design, size

P = Params()
M = P.margin


def D_of(r_IS, p=P):
    return math.hypot(p.h_AW, 2 * p.r_AW + r_IS)


def p3(theta, r_IS, p=P):
    w = p.r_AW + r_IS / 2
    return math.hypot(w, (p.r_a + D_of(r_IS, p)) / (2 * math.sin(theta / 2)))


def test_straight_road_least_design():
    # θ = π at the connection: P4 = r_a / sin(π/2) = r_a ties P1; r_IT = sqrt(w^2 + (A/2)^2)
    r = size(NETWORKS["collinear"](), P)
    r_IS = P.r_a + M
    np.testing.assert_allclose(r.design.r_IS, r_IS, rtol=1e-12)
    assert list(r.binding_r_IS) == ["P1", "P1"]
    assert r.design.r_IT[1] == pytest.approx(p3(math.pi, r_IS) + M, rel=1e-12)
    assert r.binding_r_IT[1] == "P3"
    assert r.design.r_IT[0] == pytest.approx(P.r_AW + r_IS / 2) and r.binding_r_IT[0] == "T"
    assert r.feasible


def test_right_angle_connection_least_design():
    r = size(NETWORKS["right_angle"](), P)
    r_IS = P.r_a / math.sin(math.pi / 4) + M
    np.testing.assert_allclose(r.design.r_IS, r_IS, rtol=1e-12)
    assert set(r.binding_r_IS) == {"P4"}
    assert r.design.r_IT[1] == pytest.approx(p3(math.pi / 2, r_IS) + M, rel=1e-12)


def test_five_way_hub_with_irregular_angles():
    angles = [0, 50, 130, 200, 290]
    r = size(star(angles), P)
    # every airway ends at a termination and starts at the hub: no connection, so r_IS = r_a + margin
    r_IS = P.r_a + M
    gaps = [50, 80, 70, 90, 70]  # smallest angle between neighbours is 50 degrees
    assert r.design.r_IT[0] == pytest.approx(p3(math.radians(min(gaps)), r_IS) + M, rel=1e-12)
    assert r.binding_r_IT[0] == "P3"


def test_zigzag_of_connections():
    net = NETWORKS["zigzag"]()
    r = size(net, P)
    # turn angles at nodes 1, 2, 3 (angle between the two airways at each node)
    def angle(a, b, c):
        xyz = net.xyz
        u, v = xyz[a] - xyz[b], xyz[c] - xyz[b]
        return math.acos(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v))

    th = [angle(0, 1, 2), angle(1, 2, 3), angle(2, 3, 4)]
    p4 = [P.r_a / math.sin(t / 2) + M for t in th]
    expected_r_IS = [p4[0], max(p4[0], p4[1]), max(p4[1], p4[2]), p4[2]]
    np.testing.assert_allclose(r.design.r_IS, expected_r_IS, rtol=1e-12)
    for node, t in zip((1, 2, 3), th):
        he = net.half_edges
        es = he.airway[he.start[node]:he.start[node + 1]]
        w = P.r_AW + max(r.design.r_IS[es]) / 2
        A = P.r_a + sum(D_of(r.design.r_IS[e]) for e in es) / 2
        assert r.design.r_IT[node] == pytest.approx(math.hypot(w, A / (2 * math.sin(t / 2))) + M, rel=1e-12)


@pytest.mark.parametrize("name", sorted(NETWORKS))
def test_closed_form_equals_convex_program(name):
    net = NETWORKS[name]()
    design, bind_is, bind_it = least_design(net, P)
    solved = convex.solve(net, P, design)
    if not certify(design, "paper").certified:
        assert solved.status == "infeasible"
        return
    assert solved.status == "feasible"
    np.testing.assert_allclose(solved.design.r_IS, design.r_IS, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(solved.design.r_IT, design.r_IT, rtol=1e-6, atol=1e-6)
    assert list(solved.binding_r_IT) == list(bind_it)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.integers(3, 5))
def test_closed_form_equals_convex_program_on_random_grids(seed, k):
    rng = np.random.default_rng(seed)
    net = grid(k, k, 150.0)
    xyz = net.xyz + np.column_stack([rng.uniform(-30, 30, (net.n_nodes, 2)), np.zeros(net.n_nodes)])
    net = from_arrays(xyz, net.edges)
    design, _, bind_it = least_design(net, P)
    solved = convex.solve(net, P, design)
    if not certify(design, "paper").certified:
        assert solved.status == "infeasible"
        return
    np.testing.assert_allclose(solved.design.r_IT, design.r_IT, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(solved.design.r_IS, design.r_IS, rtol=1e-6, atol=1e-6)


def _bisection_max_width(net, p):
    """Reference: global bisection of the least design's feasibility over r_AW."""
    lo, hi = 0.0, float(net.length_m.max())
    for _ in range(80):
        mid = (lo + hi) / 2
        if certify(least_design(net, p.with_(r_AW=mid))[0], "paper").certified:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("spacing", [60.0, 90.0, 140.0])
def test_capacity_against_bisection(spacing):
    net = grid(5, 5, spacing)
    cap = capacity(net, P)
    assert cap.max_r_AW == pytest.approx(_bisection_max_width(net, P), rel=1e-8)
    r = size(net, P, maximize_width=True)
    assert r.max_r_AW == pytest.approx(cap.max_r_AW - M, rel=1e-9)
    assert r.feasible and r.design.params.r_AW == r.max_r_AW


def test_capacity_convex_agrees_with_closed_form():
    net = grid(5, 5, 70.0)
    p0 = P.with_(margin=0.0)
    cap = capacity(net, p0)
    trial = least_design(net, p0.with_(r_AW=2 * cap.max_r_AW))[0]
    solved = convex.solve(net, p0, trial, maximize_width=True)
    assert solved.max_r_AW == pytest.approx(cap.max_r_AW, rel=1e-5)


def test_parallel_airways_too_close_is_p2():
    net = from_arrays([(0, 0), (400, 0), (0, 20), (400, 20)], [(0, 1), (2, 3)])
    r = size(net, P)
    assert not r.feasible
    v = [v for v in r.violations if v.rule == "P2"][0]
    assert v.actual == pytest.approx(20.0) and v.required == pytest.approx(P.r_a + D_of(P.r_a + M))
    assert "widest carriageway that passes here" in v.fix


def test_block_too_short_is_c1_with_length_fix():
    net = from_arrays([(0, 0), (300, 0), (300, 30), (600, 30)], [(0, 1), (1, 2), (2, 3)])
    r = size(net, P)
    c1 = [v for v in r.violations if v.rule == "C1"]
    assert c1 and c1[0].airways == (1,) and c1[0].where(net) == {"airway": ["1", "2"]}
    assert f"lengthen the airway by {c1[0].required - 30:.3f}".rstrip("0") in c1[0].fix
    assert c1[0].actual == pytest.approx(30.0)


def test_acute_fork_names_the_angle():
    """A 4° fork of 200 m airways: P3 asks for r_IT = 370 m, past the end of both airways, so no
    intersection separates them (degenerate): one named problem, and a radius that stays bounded."""
    r = size(star([0, 4, 180], length=200.0), P)
    assert not r.feasible
    p3v = [v for v in r.violations if v.rule == "P3"]
    assert len(p3v) == 1 and "at 4°" in p3v[0].message and "overlap" in p3v[0].message
    assert p3v[0].required == pytest.approx(p3(math.radians(4), P.r_a + M), rel=1e-9)
    # the radius is what the node's other pairs need (the 176° pair binds), far below 200 m
    assert r.binding_r_IT[0] == "P3"
    assert r.design.r_IT[0] == pytest.approx(p3(math.radians(176), P.r_a + M) + M, rel=1e-9)
    assert all(np.isfinite([v.required for v in r.violations if v.required is not None]))


def test_exact_sizing_never_above_paper_and_certified():
    for name in ("cross", "T", "star5", "grid", "zigzag", "collinear"):
        net = NETWORKS[name]()
        r = size(net, P, method="exact")
        assert np.all(r.design.r_IT <= r.paper_r_IT + 1e-12)
        assert r.feasible == certify(r.design, "exact").certified
        assert r.feasible, name


def test_exact_sizing_right_angle_by_hand():
    # a 90 degree hub: the least exact radius makes sqrt(2) (sqrt(r^2 - w^2) - w) = r_a + margin
    net = star([0, 90, 180, 270])
    r = size(net, P, method="exact")
    w = P.r_AW + (P.r_a + M) / 2
    s = w + (P.r_a + M) / math.sqrt(2)
    expected = math.sqrt(s * s + w * w)
    assert r.design.r_IT[0] == pytest.approx(expected, abs=0.01)
    assert r.design.r_IT[0] >= expected - 1e-9  # the inscribed polygon cut is conservative


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(angles=st.lists(st.floats(0, 360), min_size=3, max_size=6).filter(
    lambda a: min((x - y) % 360 for i, x in enumerate(a) for j, y in enumerate(a) if i != j) > 15))
def test_exact_sizing_random_hubs(angles):
    net = star(angles, length=600.0)
    r = size(net, P, method="exact")
    assert r.design.r_IT[0] <= r.paper_r_IT[0]
    assert certify(r.design, "exact").certified
    # 1 % smaller at the hub fails the exact check
    shrunk = type(r.design)(net, P, r.design.r_IS, np.where(np.arange(net.n_nodes) == 0, r.design.r_IT * 0.99, r.design.r_IT), r.design.h_IT, r.design.r_AW)
    if r.binding_r_IT[0] == "X":
        assert not certify(shrunk, "exact").certified


def _all_pairs(halves, r, pa, pb):
    """The distance of every strip pair, disks cut out (+inf where one is covered)."""
    import shapely

    from skydesign.geometry import Strips

    cut = Strips(halves.start, halves.t, halves.normal, halves.n_in, halves.n_out, halves.length, r, halves.r_end).polygons()
    a, b = cut[pa], cut[pb]
    return np.where(shapely.is_empty(a) | shapely.is_empty(b), np.inf, shapely.distance(a, b))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hubs=st.lists(st.tuples(st.lists(st.floats(0, 360), min_size=2, max_size=7),
                               st.lists(st.floats(2.0, 400.0), min_size=7, max_size=7),
                               st.floats(0.0, 90.0)), min_size=1, max_size=3),
       offset=st.sampled_from([0.0, 5e5, 1e7]), r_IS=st.floats(3.0, 12.0))
def test_exact_sizing_pruned_pair_search_gives_every_pairs_least_distance(hubs, offset, r_IS):
    # hubs of 2-7 airways at any angles (coincident ones included), lengths from 2 m, any disk radius
    # (none, overlapping, covering), far from the origin: the least distance per node, bit for bit
    from skydesign.design import Design
    from skydesign.sizing.exact import _cones, _half_strips, _least_distances, _local_pairs

    xy, edges, radius = [], [], []
    for i, (angles, lengths, r) in enumerate(hubs):
        hub = len(xy)
        xy.append((offset + 2000.0 * i, offset))
        radius.append(r)
        for a, length in zip(angles, lengths):
            edges.append((hub, len(xy)))
            xy.append((offset + 2000.0 * i + length * math.cos(math.radians(a)), offset + length * math.sin(math.radians(a))))
            radius.append(0.0)
    net = from_arrays(xy, edges)
    design = Design(net, P, np.full(net.n_airways, r_IS), np.array(radius), np.full(net.n_nodes, P.h_AW),
                    np.full(net.n_airways, P.r_AW))
    pn, pa, pb = _local_pairs(design)
    halves = _half_strips(design)
    r = np.array(radius)[np.repeat(net.half_edges.node, 2)]
    d = _all_pairs(halves, r, pa, pb)
    assert np.all(_cones(halves).lower_bound(r, pa, pb)[0] <= d)
    least = np.full(net.n_nodes, np.inf)
    np.fmin.at(least, pn, d)
    np.testing.assert_array_equal(_least_distances(halves, r, _cones(halves), pn, pa, pb, net.n_nodes), least)


def test_flight_experiment_as_published_is_infeasible():
    """The paper's flight experiment (cases/flight_experiment.graphml): r_a = 0.4, r_AW = h_AW = 0.6."""
    from pathlib import Path

    net = read_network(Path(__file__).parent.parent / "cases" / "flight_experiment.graphml")
    p = Params(r_a=0.4, r_AW=0.6, h_AW=0.6)
    r = size(net, p)
    assert not r.feasible
    by_rule = {v.label: v for v in r.violations}
    # the vertical connectors are 1 m long: two 0.6 m tall cylinders leave exactly r_a = 0.4 m, not more
    assert by_rule["C1[airway 1-7]"].required == pytest.approx(1.0) and by_rule["C1[airway 1-7]"].actual == pytest.approx(1.0)
    # the 2.4 m blocks cannot hold two P3 intersections
    assert by_rule["C1[airway 1-2]"].actual == pytest.approx(2.4)
    assert by_rule["C1[airway 1-2]"].required == pytest.approx(4.013, abs=1e-3)
    assert capacity(net, p).max_r_AW == 0.0


@pytest.mark.parametrize("run, message", [
    (lambda net: size(net, P, method="closed"), r"method must be one of paper, exact, not 'closed'"),
    (lambda net: certify(least_design(net, P), "closed"), r"method must be one of paper, exact, both, not 'closed'"),
    (lambda net: size(net, P, engine="exact"), r"engine must be one of closed, convex, auto, not 'exact'"),
], ids=["size", "certify", "engine"])
def test_a_bad_method_is_one_input_error_from_the_api(run, message):
    """size and certify refuse an unknown method (and size an unknown engine) alike, naming the
    choices, not a command-line flag."""
    from skydesign.errors import InputError

    with pytest.raises(InputError, match=message) as err:
        run(star([0.0, 90.0, 180.0]))
    assert "--" not in str(err.value)
