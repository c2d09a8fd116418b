"""Exact clearance (rule X) against hand-computed distances and an independent boundary computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import star
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skydesign.certify import certify
from skydesign.design import Design, design_from_network
from skydesign.geometry import CIRCLE_VERTICES, distinct, distinct_pairs, exact_clearances, segment_distance
from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.rules.paper import p3_intersection

#: the inscribed 128-gon cut removes less than the disk: found distances may be short of the true
#: ones by at most about r (1 - cos(pi / 128)) per disk, times two for a pair of cuts
POLYGON_TOL = lambda r: 2 * r * (1 - math.cos(math.pi / CIRCLE_VERTICES)) + 1e-9  # noqa: E731


def min_clearance(design, within=None, carriageways_only=False):
    cl = exact_clearances(design, within=within or 4 * design.params.r_a + 100)
    keep = np.ones(len(cl.a), dtype=bool)
    if carriageways_only:
        keep = (cl.volumes.owner_airway[cl.a] >= 0) & (cl.volumes.owner_airway[cl.b] >= 0)
    return float(cl.clearance[keep].min()) if keep.any() else math.inf


def test_segment_distance_against_brute_force():
    rng = np.random.default_rng(1)
    p0, p1, q0, q1 = (rng.normal(size=(300, 3)) for _ in range(4))
    p1[:50] = p0[:50] + (q1[:50] - q0[:50])  # parallel pairs
    q1[50:60] = q0[50:60]  # degenerate (point) segments
    d = segment_distance(p0, p1, q0, q1)
    s = np.linspace(0, 1, 801)
    for k in range(0, 300, 7):
        P = p0[k] + np.outer(s, p1[k] - p0[k])
        Q = q0[k] + np.outer(s, q1[k] - q0[k])
        brute = np.min(np.linalg.norm(P[:, None] - Q[None], axis=2))
        assert d[k] <= brute + 1e-12
        assert brute - d[k] < 5e-3


def test_right_angle_hub_clearance_by_hand():
    # airways along +x and +y from a node: the near carriageways' corners are at (sqrt(r^2 - w^2), w)
    # and (w, sqrt(r^2 - w^2)), so the exact clearance is sqrt(2) (sqrt(r^2 - w^2) - w)
    params = Params()
    r, r_IS = 16.0, 3.1
    w = params.r_AW + r_IS / 2
    d = design_from_network(star([0, 90]), params, r_IT=r, r_IS=r_IS)
    expected = math.sqrt(2) * (math.sqrt(r * r - w * w) - w)
    got = min_clearance(d)
    assert got <= expected + 1e-9
    assert expected - got < POLYGON_TOL(r) * 2


def test_straight_through_connection_clearance_by_hand():
    # a straight road through a connection: the carriageway ends on one side face each other across
    # the cylinder, 2 sqrt(r^2 - w^2) apart at the curb
    params = Params()
    r_IS = 3.1
    w = params.r_AW + r_IS / 2
    r = w + 0.2
    net = from_arrays([(-300, 0), (0, 0), (300, 0)], [(0, 1), (1, 2)])
    d = design_from_network(net, params, r_IT=r, r_IS=r_IS)
    expected = 2 * math.sqrt(r * r - w * w)
    got = min_clearance(d)
    assert got <= expected + 1e-9 and expected - got < 0.05


def test_parallel_airways_clearance_by_hand():
    # two parallel airways 50 m apart: facing curbs are 50 - 2 w apart; the end cylinders
    # (r_IT = 12) are exactly 50 - 24 apart (cylinders are distances to their axes, not polygons)
    params = Params()
    net = from_arrays([(0, 0), (300, 0), (0, 50), (300, 50)], [(0, 1), (2, 3)])
    d = design_from_network(net, params, r_IT=12.0, r_IS=3.1)
    assert min_clearance(d, carriageways_only=True) == pytest.approx(50 - 2 * 10.55, abs=1e-9)
    assert min_clearance(d) == pytest.approx(50 - 24, abs=1e-9)


def test_vertical_gap_between_levels():
    # two airways crossing at different altitudes, 15 m apart vertically, h_AW = 9: clearance 6
    params = Params()
    net = from_arrays([(-300, 0, 0), (300, 0, 0), (0, -300, 15), (0, 300, 15)], [(0, 1), (2, 3)])
    d = design_from_network(net, params, r_IT=12.0, r_IS=3.1)
    assert min_clearance(d) == pytest.approx(6.0, abs=1e-9)
    cert = certify(d, "exact")
    assert cert.certified  # 6 > r_a = 3
    d2 = design_from_network(from_arrays([(-300, 0, 0), (300, 0, 0), (0, -300, 11), (0, 300, 11)], [(0, 1), (2, 3)]), params, r_IT=12.0, r_IS=3.1)
    cert2 = certify(d2, "exact")
    assert not cert2.certified and cert2.violations[0].rule == "X"
    assert cert2.violations[0].actual == pytest.approx(2.0, abs=1e-9)


def test_same_airway_carriageways_are_not_paired():
    params = Params()
    d = design_from_network(from_arrays([(0, 0), (300, 0)], [(0, 1)]), params, r_IT=12.0, r_IS=2.0)
    cert = certify(d, "exact")
    assert [v.rule for v in cert.violations] == ["P1"]


# --------------------------------------------------------------------------- independent check
def _boundary(design: Design, e: int, sign: float, node: int, s_far: float):
    """Segments and arc samples of the outside part near ``node`` of one carriageway of airway e."""
    net = design.network
    u, v = net.edges[e]
    far = v if u == node else u
    o = net.xyz[node, :2]
    t = net.xyz[far, :2] - o
    t /= np.linalg.norm(t)
    n = np.array([t[1], -t[0]]) * sign
    r = design.r_IT[node]
    a, b = design.r_IS[e] / 2, design.r_IS[e] / 2 + design.r_AW[e]
    segs = []
    for off in (a, b):
        s0 = math.sqrt(max(r * r - off * off, 0.0))
        segs.append((o + s0 * t + off * n, o + s_far * t + off * n))
    offs = np.linspace(a, b, 2001)
    arc = o + np.sqrt(np.maximum(r * r - offs**2, 0.0))[:, None] * t + offs[:, None] * n
    return segs, arc


def _pt_seg(points, p, q):
    ab = q - p
    tt = np.clip(((points - p) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(points - (p + np.outer(tt, ab)), axis=1)


def independent_hub_clearance(design: Design, node: int = 0, s_far: float = 150.0) -> float:
    """Min distance between carriageways of different airways at a hub, from their exact boundaries."""
    from scipy.spatial import cKDTree

    net = design.network
    he = net.half_edges
    airways = he.airway[he.start[node]:he.start[node + 1]]
    parts = [(e, _boundary(design, e, s, node, s_far)) for e in airways for s in (1.0, -1.0)]
    best = math.inf
    for i in range(len(parts)):
        for j in range(i + 1, len(parts)):
            (ea, (sa, arc_a)), (eb, (sb, arc_b)) = parts[i], parts[j]
            if ea == eb:
                continue
            for p, q in sa:
                for p2, q2 in sb:
                    d = segment_distance(np.array([[*p, 0]]), np.array([[*q, 0]]), np.array([[*p2, 0]]), np.array([[*q2, 0]]))[0]
                    best = min(best, d)
                best = min(best, _pt_seg(arc_b, p, q).min())
            for p2, q2 in sb:
                best = min(best, _pt_seg(arc_a, p2, q2).min())
            best = min(best, cKDTree(arc_a).query(arc_b)[0].min())
    return best


hub_angles = st.lists(st.floats(0, 360), min_size=3, max_size=6).filter(
    lambda a: min((x - y) % 360 for i, x in enumerate(a) for j, y in enumerate(a) if i != j) > 20
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(angles=hub_angles, scale=st.floats(0.55, 1.4), r_IS=st.floats(3.01, 6.0))
def test_soundness_random_hubs(angles, scale, r_IS):
    """Certified => independent clearance > r_a; independent clearance < r_a => not certified."""
    params = Params()
    net = star(angles, length=500.0)
    probe = design_from_network(net, params, r_IT=1.0, r_IS=r_IS)
    r_p3 = float(p3_intersection(probe).required.max())
    r = r_p3 * scale
    d = design_from_network(net, params, r_IT=r, r_IS=r_IS)
    d = Design(net, params, d.r_IS, np.where(np.arange(net.n_nodes) == 0, r, 30.0), d.h_IT, d.r_AW)
    truth = independent_hub_clearance(d)
    found = min_clearance(d)
    assert found <= truth + 1e-6
    assert truth - found <= POLYGON_TOL(r) + 1e-3
    cert = certify(d, "both")
    if cert.certified:
        assert truth > params.r_a
    if truth < params.r_a - 1e-3:
        assert not cert.certified
        assert any(v.rule == "X" for v in cert.violations)
    if scale >= 1.0:  # radii at or above the P3 bound: the paper's conditions are sound
        assert truth > params.r_a and found > params.r_a


# --------------------------------------------------------------------------- footprints built point by point
def _strip_minus_disks(length, n_in, n_out, r_u, r_v, shrink=1.0):
    """Reference footprint by boolean operations on fine (4096-gon) circumscribed disks of radius shrink*r."""
    import shapely

    rect = shapely.box(0.0, n_in, length, n_out)
    k = 4096
    grow = shrink / math.cos(math.pi / k)
    disks = [shapely.Point(x, 0.0).buffer(r * grow, quad_segs=k // 4) for x, r in ((0.0, r_u), (length, r_v)) if r > 0]
    return rect.difference(shapely.union_all(disks)) if disks else rect


@settings(max_examples=150, deadline=None)
@given(length=st.floats(1.0, 400.0), n_in=st.floats(0.0, 5.0), width=st.floats(0.5, 12.0),
       r_u=st.just(0.0) | st.floats(1e-3, 60.0), r_v=st.just(0.0) | st.floats(1e-3, 60.0))
def test_strip_footprint_between_true_and_chord_shrunk_disks(length, n_in, width, r_u, r_v):
    """The footprint covers the strip minus the true disks (so no distance is overstated) and lies
    within the strip minus the disks shrunk by the chords' sagitta (so it is no coarser than stated)."""
    import shapely

    from skydesign.geometry import ARC_STEP_RAD, Strips

    n_out = n_in + width
    one = lambda x: np.array([x], dtype=float)  # noqa: E731
    fp = Strips(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]), one(n_in), one(n_out),
                one(length), one(r_u), one(r_v)).polygons()[0]
    assert fp.is_valid
    outer = _strip_minus_disks(length, n_in, n_out, r_u, r_v)  # everything outside the true disks
    inner = _strip_minus_disks(length, n_in, n_out, r_u, r_v, shrink=math.cos(ARC_STEP_RAD / 2) - 1e-9)
    tol = 1e-7 * max(length, 1.0) ** 2
    assert outer.difference(fp).area <= tol
    assert fp.difference(inner).area <= tol
    # consecutive vertices on one arc are at most ARC_STEP_RAD apart (the sagitta bound); where the two
    # cuts meet inside the strip the footprint comes from boolean operations on CIRCLE_VERTICES-gons
    reach = math.sqrt(max(r_u**2 - n_in**2, 0.0)) + math.sqrt(max(r_v**2 - n_in**2, 0.0))
    for part in (shapely.get_parts(fp) if reach < length else ()):
        xy = np.asarray(part.exterior.coords)
        for cx, r in ((0.0, r_u), (length, r_v)):
            polar = np.arctan2(xy[:, 1], xy[:, 0] - cx)
            on = np.abs(np.hypot(xy[:, 0] - cx, xy[:, 1]) - r) <= 1e-9 * max(r, 1.0)
            both = on[:-1] & on[1:]
            assert np.all(np.abs(np.diff(polar))[both] <= ARC_STEP_RAD * (1 + 1e-9))


@settings(max_examples=150, deadline=None)
@given(length=st.floats(1.0, 400.0), n_in=st.floats(0.0, 5.0), width=st.floats(0.5, 12.0),
       r_u=st.just(0.0) | st.floats(1e-3, 60.0), r_v=st.just(0.0) | st.floats(1e-3, 60.0),
       px=st.floats(-80.0, 480.0), py=st.floats(-40.0, 40.0))
def test_point_to_strip_distance_is_exact(length, n_in, width, r_u, r_v, px, py):
    """Closed-form point-to-carriageway distance against shapely on 4096-gon cuts of the same strip."""
    from skydesign.geometry import Strips

    n_out = n_in + width
    one = lambda x: np.array([x], dtype=float)  # noqa: E731
    strips = Strips(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]), one(n_in), one(n_out),
                    one(length), one(r_u), one(r_v))
    if not strips.regular[0]:
        return
    got = strips.point_distance(np.array([[px, py]]), np.array([0]))[0]
    import shapely

    point = shapely.Point(px, py)
    fine_out = _strip_minus_disks(length, n_in, n_out, r_u, r_v)  # within the true region
    fine_in = _strip_minus_disks(length, n_in, n_out, r_u, r_v, shrink=1 - 1e-6)  # covers it (to 1e-6 r)
    assert fine_in.distance(point) - 1e-9 <= got <= fine_out.distance(point) + 1e-9


def _all_pair_clearances(design, within):
    """Exact clearances of every foreign pair of volumes closer than ``within``: all pairs measured."""
    from skydesign import geometry

    vol = geometry.volumes(design)
    box = geometry._envelopes(vol)
    live = ~(np.isnan(box[:, 0]) | (vol.z_hi < vol.z_lo))
    i, j = np.triu_indices(len(live), k=1)
    a, b, c = geometry._measure(design, vol, live, i, j, within)
    return {(int(x), int(y)): float(z) for x, y, z in zip(a, b, c)}


@pytest.mark.parametrize("star_degree", [2, 24])
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), degree=st.integers(3, 40), hubs=st.integers(1, 2), scale=st.floats(0.5, 1.6),
       cutoff=st.sampled_from([2.0, 12.0]))
def test_exact_clearances_at_dense_hubs_equal_all_pairs(seed, degree, hubs, scale, cutoff, star_degree, monkeypatch):
    """At hubs searched as stars (carriageways found by azimuth from the hub, neighbours measured first),
    X measures exactly the pairs an all-pairs search finds within the cut-off (2 r_a, and 12 r_a, where
    pairs beyond the listed neighbours are near), with the same clearances; it leaves out pairs only at
    a star where a measured pair is already within r_a (X fails there)."""
    from skydesign import geometry
    from skydesign.sizing import least_design

    monkeypatch.setattr(geometry, "STAR_DEGREE", star_degree)
    rng = np.random.default_rng(seed)
    xy, edges = [tuple(rng.uniform(-40, 40, 2)) for _ in range(hubs)], [(0, 1)] if hubs == 2 else []
    for h in range(hubs):
        base, spread = rng.uniform(0, 2 * np.pi), rng.choice([2 * np.pi, 1.0, 0.3])
        for _ in range(degree):
            angle, length = base + rng.uniform(0, spread), rng.uniform(20, 300)
            xy.append((xy[h][0] + length * math.cos(angle), xy[h][1] + length * math.sin(angle)))
            edges.append((h, len(xy) - 1))
    net = from_arrays(np.array(xy), edges)
    params = Params(r_a=float(rng.uniform(1, 4)), r_AW=float(rng.uniform(2, 9)), h_AW=float(rng.uniform(2, 9)))
    least, _, _ = least_design(net, params)
    r_IT = np.where(net.degree > 1, least.r_IT * scale, least.r_IT)
    design = Design(net, params, least.r_IS, r_IT, least.h_IT, least.r_AW)
    cl = exact_clearances(design, cutoff * params.r_a)
    got = {(int(min(a, b)), int(max(a, b))): float(c) for a, b, c in zip(cl.a, cl.b, cl.clearance)}
    assert len(got) == len(cl.a)  # no pair twice
    want = _all_pair_clearances(design, cutoff * params.r_a)
    assert got.keys() <= want.keys()
    assert all(got[k] == pytest.approx(want[k], abs=1e-9) for k in got)
    stars, vol = geometry.airway_stars(net), cl.volumes
    star_of = np.where((vol.owner_airway >= 0) & (vol.side >= 0), stars.owner[np.maximum(vol.owner_airway, 0)], -1)
    failed = {int(star_of[a]) for (a, b), c in got.items() if c <= params.r_a and star_of[a] >= 0 and star_of[a] == star_of[b]}
    for a, b in want.keys() - got.keys():
        disk, strip = (a, b) if vol.owner_node[a] >= 0 else (b, a)
        if vol.owner_node[disk] >= 0:  # the far end of an airway of the star, against the star's carriageways
            hub = stars.centre[star_of[strip]]
            assert star_of[strip] in failed and net.degree[vol.owner_node[disk]] >= 1
            assert any({hub, vol.owner_node[disk]} == set(e.tolist()) for e in net.edges)
        else:  # two carriageways of one star
            assert star_of[a] == star_of[b] and star_of[a] in failed


def test_exact_clearances_at_a_fan_reach_past_the_listed_neighbours(monkeypatch):
    """A fan of 12 airways 5.7° apart round a hub of r_IT = 300 m, searched as a star: with a cut-off of
    60 r_a the pairs up to 9 airways apart are within it, past the 4 neighbours listed on each side; X
    measures every one of them (those `_star_windows` cannot rule out), as all pairs do."""
    from skydesign import geometry

    monkeypatch.setattr(geometry, "STAR_DEGREE", 2)
    angles = np.radians(5.7) * np.arange(12)
    xy = [(0.0, 0.0)] + [(600 * math.cos(a), 600 * math.sin(a)) for a in angles]
    net = from_arrays(np.array(xy), [(0, i + 1) for i in range(12)])
    design = design_from_network(net, Params(), r_IT=10.5, r_IS=3.001)
    design = Design(net, design.params, design.r_IS, np.r_[300.0, np.full(12, 10.5)], design.h_IT, design.r_AW)
    cl = exact_clearances(design, 60 * design.params.r_a)
    want = _all_pair_clearances(design, 60 * design.params.r_a)
    got = {(int(min(a, b)), int(max(a, b))): float(c) for a, b, c in zip(cl.a, cl.b, cl.clearance)}
    far = [k for k in want if abs(int(cl.volumes.owner_airway[k[0]]) - int(cl.volumes.owner_airway[k[1]])) > 4
           and cl.volumes.side[k[0]] >= 0 and cl.volumes.side[k[1]] >= 0]
    assert len(far) > 20 and min(got.values()) > design.params.r_a
    assert got.keys() == want.keys()
    assert all(got[k] == pytest.approx(want[k], abs=1e-9) for k in want)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 400), n=st.integers(1, 50))
def test_distinct_and_distinct_pairs_are_the_sorted_distinct_values_and_pairs(seed, k, n):
    """`geometry.distinct` is ``np.unique`` of integers; `geometry.distinct_pairs` the distinct unordered
    pairs sorted by (lo, hi), as a set of Python tuples sorts them."""
    rng = np.random.default_rng(seed)
    values = rng.integers(-n, n, k)
    np.testing.assert_array_equal(distinct(values), np.unique(values))
    p, q = rng.integers(0, n, k), rng.integers(0, n, k)
    lo, hi = distinct_pairs(p, q, n)
    assert list(zip(lo.tolist(), hi.tolist())) == sorted({(min(a, b), max(a, b)) for a, b in zip(p.tolist(), q.tolist())})
