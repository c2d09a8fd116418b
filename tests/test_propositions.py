"""Each condition against a value derived by hand or in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import NETWORKS, star
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skydesign.certify import PAPER_CHECKS
from skydesign.rules import added, paper
from skydesign.rules.catalogue import RULE_TITLES
from skydesign.design import design_from_network
from skydesign.network import from_arrays
from skydesign.params import Params


def _design(net, params, r_IT=30.0, r_IS=3.5):
    return design_from_network(net, params, r_IT=r_IT, r_IS=r_IS)


@pytest.mark.parametrize("deg", [20, 45, 90, 135, 170, 180])
def test_p4_is_r_a_over_sin_half_angle(deg, params):
    # a connection turning so that the two airways make angle deg at the node
    net = from_arrays([(300, 0), (0, 0), (300 * math.cos(math.radians(deg)), 300 * math.sin(math.radians(deg)))], [(0, 1), (1, 2)])
    check = paper.p4_connection(_design(net, params))
    assert len(check) == 2
    np.testing.assert_allclose(check.required, params.r_a / math.sin(math.radians(deg) / 2), rtol=1e-12)


def _paper_implicit_p3(r_a, D, w, theta):
    """Solve the paper's r = (r_a + D) / (2 cos θ_v sin(θ/2)), θ_v = arcsin(w / r), by bisection."""
    lo, hi = w * (1 + 1e-12), 1e6
    for _ in range(200):
        mid = (lo + hi) / 2
        rhs = (r_a + D) / (2 * math.cos(math.asin(w / mid)) * math.sin(theta / 2))
        if mid < rhs:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("deg", [15, 30, 60, 90, 120, 180])
def test_p3_closed_form_equals_the_papers_implicit_form(deg, params):
    net = star([0, deg])
    d = _design(net, params)
    check = paper.p3_intersection(d)
    w, D = float(d.w[0]), float(d.D[0])
    assert check.required[0] == pytest.approx(_paper_implicit_p3(params.r_a, D, w, math.radians(deg)), rel=1e-9)


def test_p3_hand_value_right_angle():
    # r_a = 3, r_AW = h_AW = 9, r_IS = 3.1: w = 10.55, D = sqrt(81 + 21.1^2), A = 3 + D
    params = Params()
    d = _design(star([0, 90]), params, r_IS=3.1)
    D = math.hypot(9, 21.1)
    expected = math.hypot(10.55, (3 + D) / (2 * math.sin(math.pi / 4)))
    assert paper.p3_intersection(d).required[0] == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(21.1595, abs=1e-4)


def test_p3_unequal_widths_use_the_wider_airway(params):
    net = star([0, 90])
    d = _design(net, params)
    d = type(d)(d.network, d.params, np.array([3.2, 5.0]), d.r_IT, d.h_IT, d.r_AW)
    req = paper.p3_intersection(d).required[0]
    w = 9 + 5.0 / 2
    A = 3 + (math.hypot(9, 21.2) + math.hypot(9, 23.0)) / 2
    assert req == pytest.approx(math.hypot(w, A / (2 * math.sin(math.pi / 4))))


def test_p1_and_c1_by_hand(params):
    net = from_arrays([(0, 0), (100, 0)], [(0, 1)])
    d = design_from_network(net, params, r_IT=20.0, r_IS=2.5)
    p1 = paper.p1_isolation_strip(d)
    assert not p1.passed[0] and p1.required[0] == 3.0 and p1.actual[0] == 2.5
    c1 = added.c1_fit(d)
    assert c1.required[0] == pytest.approx(43.0) and c1.actual[0] == pytest.approx(100.0) and c1.passed[0]


@pytest.mark.parametrize("gap", [20.0, 25.0, 40.0])
def test_p2_parallel_airways_by_hand(gap, params):
    # two parallel 200 m airways `gap` m apart: P2 needs gap > 3 + D with D = hypot(9, 21) = 22.85;
    # pairs farther apart than r_a + max D cannot fail and are not listed
    net = from_arrays([(0, 0), (200, 0), (0, gap), (200, gap)], [(0, 1), (2, 3)])
    d = design_from_network(net, params, r_IT=12.0, r_IS=3.0)
    check = paper.p2_airways(d)
    required = 3 + math.hypot(9, 21)
    if gap > required:
        assert len(check) == 0 or check.passed.all()
    else:
        assert len(check) == 1
        assert check.actual[0] == pytest.approx(gap)
        assert check.required[0] == pytest.approx(required)
        assert not check.passed[0]


def test_c2_counts_the_vertical_gap(params):
    # two intersections 30 m apart horizontally, 20 m apart vertically, r_IT = 14, h_IT = 9:
    # horizontal gap 2, vertical gap 20 - 9 = 11: clearance hypot(2, 11)
    net = from_arrays([(0, 0, 0), (100, 0, 0), (30, 0, 20), (30, 100, 20)], [(0, 1), (2, 3)])
    d = design_from_network(net, params, r_IT=14.0, r_IS=3.1)
    check = added.c2_intersections(d)
    pairs = {(int(a), int(b)): c for a, b, c in zip(check.node, check.node2, check.actual)}
    assert pairs[(0, 2)] == pytest.approx(math.hypot(2.0, 11.0))


def test_c4_turning_radius():
    params = Params(r_t=25.0)
    d = _design(star([0, 90, 180]), params, r_IT=24.0)
    check = paper.c4_turning(d)
    assert list(check.node) == [0] and not check.passed[0]


def test_c4_is_the_strict_r_t_term_of_p3():
    """The paper's P3 is r_IT > max(..., r_t): r_IT equal to r_t fails, and sizing with a binding r_t
    gives r_t + margin, which certifies."""
    from skydesign.certify import certify
    from skydesign.sizing import size

    params = Params(r_t=60.0)
    assert not paper.c4_turning(_design(star([0, 90, 180]), params, r_IT=60.0)).passed[0]
    assert paper.c4_turning(_design(star([0, 90, 180]), params, r_IT=60.0 + params.margin)).passed[0]
    assert "r_t term of Proposition 3" in RULE_TITLES["C4"]
    result = size(star([0, 90, 180], length=400.0), params)
    assert result.feasible
    assert result.design.r_IT[0] == pytest.approx(60.0 + params.margin, abs=1e-12)
    assert certify(result.design, "paper").certified


def test_t_mouth_at_terminations(params):
    d = _design(from_arrays([(0, 0), (100, 0)], [(0, 1)]), params, r_IT=10.0, r_IS=3.1)
    check = added.t_mouth(d)
    assert len(check) == 2
    np.testing.assert_allclose(check.required, 10.55)
    assert not check.passed.any()


def test_v_connector_rule(params):
    # a hub at z = 30 with an airport directly below: r_IT > r_a + D/2 at the hub, >= D/2 at the airport
    net = from_arrays([(0, 0, 30), (200, 0, 30), (0, 200, 30), (0, 0, 0)], [(0, 1), (0, 2), (0, 3)])
    d = _design(net, params, r_IT=20.0, r_IS=3.1)
    check = added.v_connector(d)
    D = math.hypot(9, 21.1)
    got = {int(n): r for n, r in zip(check.node, check.required)}
    assert got[0] == pytest.approx(3 + D / 2) and got[3] == pytest.approx(D / 2)


@pytest.mark.parametrize("name", sorted(NETWORKS))
def test_every_check_is_finite_on_named_networks(name, params):
    d = _design(NETWORKS[name](), params)
    for f in PAPER_CHECKS:
        c = f(d)
        assert np.all(np.isfinite(c.required)) and np.all(np.isfinite(c.actual)), f.__name__


def _all_pairs_p3_max(design):
    """Largest P3 requirement at the hub (node 0) over every pair, by brute force."""
    net, p = design.network, design.params
    best = 0.0
    for j in range(net.n_airways):
        for k in range(j + 1, net.n_airways):
            uj, uk = net.xyz[net.edges[j, 1], :2], net.xyz[net.edges[k, 1], :2]
            uj, uk = uj / np.linalg.norm(uj), uk / np.linalg.norm(uk)
            s = np.linalg.norm(uj - uk) / 2
            best = max(best, float(paper.p3_required(p.r_a, design.w[j], design.w[k], design.D[j], design.D[k], s)))
    return best


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("unequal", [False, True])
def test_p3_at_a_dense_hub_holds_the_largest_pair(seed, unequal, params):
    """At a hub of 60 airways P3 lists O(K d) pairs, not d(d-1)/2, yet its largest requirement is the
    brute-force maximum over all 1,770 pairs, with equal strips and with strips of random widths
    (where the bound on the unlisted pairs makes it list more)."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0, 360, 60)
    angles[:3] = angles[0] + np.array([0.0, 0.05, 0.3])  # a tight cluster
    net = star(list(angles), length=500.0)
    d = _design(net, params)
    if unequal:
        d = design_from_network(net, params, r_IT=30.0, r_IS=3.5)
        d = type(d)(d.network, d.params, rng.uniform(3.1, 12.0, net.n_airways), d.r_IT, d.h_IT, d.r_AW)
    check = paper.p3_intersection(d)
    if not unequal:
        assert len(check) <= 2 * paper.NEIGHBOURS_PER_SIDE * 60
    assert check.required.max() == pytest.approx(_all_pairs_p3_max(d), rel=1e-12)
    assert np.degrees(paper.min_angles(net)[0]) == pytest.approx(0.05, rel=1e-6)


def test_violations_bounded_per_element_and_counted(params):
    """A hub of 60 airways with r_IT = 30 m fails P3 on every listed pair: at most MAX_PER_ELEMENT are
    listed for the hub (worst first), every failure is counted, and JSON and JUnit give the totals."""
    import json
    import xml.etree.ElementTree as ET

    from skydesign.certify import certify
    from skydesign.rules.check import MAX_PER_ELEMENT
    from skydesign.export import certificate_json, junit_xml

    net = star(list(np.linspace(0, 360, 60, endpoint=False)), length=500.0)
    cert = certify(_design(net, params), "paper")
    p3 = next(c for c in cert.checks if c.rule == "P3")
    n_p3 = int((~p3.passed).sum())
    listed = [v for v in cert.violations if v.rule == "P3"]
    assert n_p3 == len(p3) > 100 and len(listed) == MAX_PER_ELEMENT
    assert listed[0].shortfall == pytest.approx(float(p3.shortfall.max()))
    assert cert.n_failed == sum(int((~c.passed).sum()) for c in cert.checks) and not cert.certified
    data = json.loads(json.dumps(certificate_json(cert)))
    assert data["violations_total"] == cert.n_failed
    assert data["violations_truncated"] == cert.n_failed - len(data["violations"]) > 0
    suite = ET.fromstring(junit_xml(cert)).find("testsuite")
    assert int(suite.get("failures")) == cert.n_failed


def _brute_p2(design):
    """Every pair of airways sharing no node with centre lines within r_a + (D_i + D_j)/2: all pairs."""
    from skydesign.geometry import segment_distance

    net = design.network
    i, j = np.triu_indices(net.n_airways, k=1)
    apart = ~(net.edges[i][:, :, None] == net.edges[j][:, None, :]).any(axis=(1, 2))
    i, j = i[apart], j[apart]
    p, q = net.xyz[net.edges[i]], net.xyz[net.edges[j]]
    d = segment_distance(p[:, 0], p[:, 1], q[:, 0], q[:, 1])
    near = d <= design.params.r_a + (design.D[i] + design.D[j]) / 2.0
    return {(int(a), int(b)): float(x) for a, b, x in zip(i[near], j[near], d[near])}


def _brute_c3(design):
    """Every (node, airway not ending there) within r_IT + reach + r_a of the centre line: all pairs."""
    from skydesign.geometry import point_segment_distance

    net = design.network
    v, e = (x.ravel() for x in np.meshgrid(np.arange(net.n_nodes), np.arange(net.n_airways), indexing="ij"))
    foreign = (net.edges[e, 0] != v) & (net.edges[e, 1] != v)
    v, e = v[foreign], e[foreign]
    xy = net.xyz[:, :2]
    d = point_segment_distance(xy[v], xy[net.edges[e, 0]], xy[net.edges[e, 1]])
    near = d <= design.r_IT[v] + design.reach[e] + design.params.r_a
    return {(int(a), int(b)): float(x) for a, b, x in zip(v[near], e[near], d[near])}


@st.composite
def hubs_and_streets(draw):
    """1-3 hubs of degree 3-40 (airways at random headings, some in tight clusters or coincident, some
    joining two hubs) and free airways crossing among them, with random radii."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_hubs = draw(st.integers(1, 3))
    xy = [tuple(rng.uniform(-60, 60, 2)) for _ in range(n_hubs)]
    edges = []
    for h in range(n_hubs):
        base = rng.uniform(0, 2 * np.pi)
        for _ in range(draw(st.integers(3, 40))):
            other = int(rng.integers(n_hubs))
            if rng.random() < 0.1 and other != h and (h, other) not in edges and (other, h) not in edges:
                edges.append((h, other))
                continue
            turn = rng.uniform(0, 2 * np.pi) if rng.random() < 0.6 else rng.choice([0.0, rng.normal(0, 0.02)])
            length = rng.uniform(5.0, 250.0)
            xy.append((xy[h][0] + length * math.cos(base + turn), xy[h][1] + length * math.sin(base + turn)))
            edges.append((h, len(xy) - 1))
    for _ in range(draw(st.integers(0, 8))):
        p = rng.uniform(-200, 200, 2)
        xy += [tuple(p), tuple(p + rng.uniform(-80, 80, 2))]
        edges.append((len(xy) - 2, len(xy) - 1))
    xy = np.asarray(xy)
    keep = np.ones(len(xy), dtype=bool)  # drop far ends that land on another node
    for a in range(len(xy)):
        keep[a] = not any(np.linalg.norm(xy[a] - xy[b]) < 1e-3 for b in range(a) if keep[b])
    edges = [(u, v) for u, v in edges if keep[u] and keep[v]]
    used = sorted({x for e in edges for x in e})
    index = {old: new for new, old in enumerate(used)}
    net = from_arrays(xy[used], [(index[u], index[v]) for u, v in edges])
    params = Params(r_a=draw(st.floats(0.5, 5.0)), r_AW=draw(st.floats(1.0, 10.0)), h_AW=draw(st.floats(1.0, 10.0)))
    r_IT = rng.uniform(0.5, 1.0, net.n_nodes) * draw(st.floats(1.0, 60.0))
    design = design_from_network(net, params, r_IT=1.0, r_IS=params.r_a * 1.1)
    return type(design)(net, params, rng.uniform(1.0, 3.0, net.n_airways) * params.r_a, r_IT, design.h_IT, design.r_AW)


@pytest.mark.parametrize("star_degree", [2, 24])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(design=hubs_and_streets())
def test_p2_and_c3_pairs_at_hubs_equal_brute_force(design, star_degree, monkeypatch):
    """The pairs P2 and C3 list at dense hubs (a star's airways found by azimuth from its hub, never
    paired with each other) are exactly the failing pairs of the brute-force search over every pair,
    with the same distances, whether the hubs are searched as stars (degree > 2) or by boxes; C3 leaves
    out only the pairs inside a run of coincident airways, where P3 fails."""
    from skydesign import geometry

    monkeypatch.setattr(geometry, "STAR_DEGREE", star_degree)
    i, j, d = paper.p2_pairs(design)
    got = {(int(a), int(b)): float(x) for a, b, x in zip(i, j, d)}
    want = _brute_p2(design)
    assert got.keys() == want.keys()
    assert all(got[k] == pytest.approx(want[k], abs=1e-9) for k in want)
    v, e, d_xy, _ = added.c3_candidates(design)
    got = {(int(a), int(b)): float(x) for a, b, x in zip(v, e, d_xy)}
    want = _brute_c3(design)
    assert got.keys() <= want.keys()
    assert all(got[k] == pytest.approx(want[k], abs=1e-9) for k in got)
    for node, airway in want.keys() - got.keys():
        assert _in_coincident_run(design, node, airway, star_degree)


def _in_coincident_run(design, node, airway, star_degree):
    """True when the far end ``node`` of an airway and ``airway`` leave a hub of more than
    ``star_degree`` airways in a run of airways each within 2 asin(r_a / 4 L) of the next (L the
    longest there), and P3 fails at that hub (C3 is not searched there: `coincident_links`)."""
    net, r_a = design.network, design.params.r_a
    for hub in net.edges[airway]:
        at = np.flatnonzero((net.edges == hub).any(axis=1))
        mine = [a for a in at if node in net.edges[a]]
        if len(at) <= star_degree or not mine:
            continue
        far = np.where(net.edges[at, 0] == hub, net.edges[at, 1], net.edges[at, 0])
        vec = net.xyz[far, :2] - net.xyz[hub, :2]
        az = np.arctan2(vec[:, 1], vec[:, 0])
        order = np.argsort(az, kind="stable")
        rank = {int(at[o]): r for r, o in enumerate(order)}
        lo, hi = sorted((rank[int(mine[0])], rank[airway]))
        limit = 2 * math.asin(min(1.0, r_a / (4 * np.hypot(vec[:, 0], vec[:, 1]).max())))
        p3 = paper.p3_intersection(design)
        fails = (~p3.passed & (p3.node == hub)).any()
        if np.all(np.diff(az[order][lo:hi + 1]) <= limit) and fails:
            return True
    return False
