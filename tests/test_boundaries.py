"""Every safety bound pinned at its boundary, on geometry whose bound is derived by hand.

For each rule a design is built with the quantity the rule bounds set to ``bound * (1 + EPS)``
(it must pass) and ``bound * (1 - EPS)`` (it must fail, with that rule named), and, where the
bound is a float the test can reproduce exactly, to the bound itself (a strict ``>`` fails there,
``>=`` passes). ``EPS`` is far below 1 %, so loosening any bound by 1 % (``benchmarks/mutation.py``
does this to each one) turns a test red. Both methods are tested where the rule has a counterpart
in them: ``paper`` (P1–P4, C1–C4, T, V) and ``exact`` (X, plus P1, P4, C4, T, V).

Sizing is pinned the same way: the sized value sits at its bound plus the margin, to rounding.
Default parameters unless said: ``r_a = 3``, ``r_AW = h_AW = 9``, ``r_t = 0``, ``margin = 0.001``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import star

from skydesign.certify import certify
from skydesign.design import Design
from skydesign.geometry import Strips
from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.sizing import capacity, size

P = Params()
#: Relative step off a bound: 1e-5 of it, a thousand times finer than a 1 % loosening.
EPS = 1e-5


def design(net, r_IT, r_IS, h_IT=None, params=P) -> Design:
    """A design with the given radii (scalars or one value per node / airway)."""
    n, m = net.n_nodes, net.n_airways
    h = np.full(n, params.h_AW) if h_IT is None else np.broadcast_to(np.asarray(h_IT, float), (n,)).copy()
    return Design(net, params, np.broadcast_to(np.asarray(r_IS, float), (m,)).copy(),
                  np.broadcast_to(np.asarray(r_IT, float), (n,)).copy(), h, np.full(m, params.r_AW))


def failed(d: Design, method: str) -> set:
    return {v.rule for v in certify(d, method).violations}


def assert_boundary(make, bound: float, expect: dict, strict: bool, exact_float: bool = True):
    """``make(value)`` just above ``bound`` passes every method in ``expect``; just below fails with
    exactly the rules ``expect[method]``; at ``bound`` itself (when it is an exact float of the
    same expression the check evaluates) a strict rule fails and a ``>=`` rule passes."""
    for method, rules in expect.items():
        assert failed(make(bound * (1 + EPS)), method) == set(), (method, "just above")
        assert failed(make(bound * (1 - EPS)), method) == set(rules), (method, "just below")
        if exact_float:
            assert failed(make(bound), method) == (set(rules) if strict else set()), (method, "at the bound")


def D_of(r_IS: float, p: Params = P) -> float:
    """Cross-section diagonal sqrt(h_AW² + (2 r_AW + r_IS)²), evaluated as the design does."""
    return float(np.hypot(p.h_AW, 2.0 * p.r_AW + r_IS))


def w_of(r_IS: float, p: Params = P) -> float:
    """Half-width r_AW + r_IS/2."""
    return p.r_AW + r_IS / 2.0


# =========================================================================== P1, P4
def test_p1_strip_wider_than_r_a():
    # one airway; P1: r_IS > r_a = 3 (the strip is the gap between the two carriageways)
    net = from_arrays([(0, 0), (300, 0)], [(0, 1)])
    assert_boundary(lambda r_IS: design(net, 20.0, r_IS), P.r_a, {"paper": {"P1"}, "exact": {"P1"}}, strict=True)


def test_p4_right_angle_connection():
    # θ = 90°: the two chords through the connection are r_IS sin 45° apart: r_IS > r_a / sin 45° = 3 √2
    net = from_arrays([(300, 0), (0, 0), (0, 300)], [(0, 1), (1, 2)])
    bound = P.r_a / (math.sqrt(2.0) / 2.0)
    assert_boundary(lambda r_IS: design(net, [15.0, 30.0, 15.0], r_IS), bound,
                    {"paper": {"P4"}, "exact": {"P4"}}, strict=True, exact_float=False)


def test_p4_straight_connection_is_strict():
    # θ = π: sin(θ/2) = 1 exactly, P4 = r_a = P1: at r_IS = r_a both fail, just above both pass
    net = from_arrays([(-300, 0), (0, 0), (300, 0)], [(0, 1), (1, 2)])
    assert_boundary(lambda r_IS: design(net, [15.0, 30.0, 15.0], r_IS), P.r_a,
                    {"paper": {"P1", "P4"}, "exact": {"P1", "P4"}}, strict=True)


# =========================================================================== P3
def test_p3_hub_with_unequal_strips():
    # a T hub (0°, 90°, 180°); the 90° airway has r_IS = 6, the others 3.1. The binding pairs are at
    # 90°: r_IT > sqrt(w_jk² + (A_jk / (2 sin 45°))²), w_jk = max(w) = 9 + 3 = 12 (the wider airway),
    # A_jk = r_a + (D(3.1) + D(6))/2. The 180° pair needs only sqrt(10.55² + ((3 + D(3.1))/2)²).
    net = star([0, 90, 180])
    r_IS = [3.1, 6.0, 3.1]
    A = P.r_a + (D_of(3.1) + D_of(6.0)) / 2
    bound = math.hypot(w_of(6.0), A / (2 * math.sin(math.pi / 4)))
    assert bound == pytest.approx(22.72, abs=0.01)
    assert_boundary(lambda r: design(net, [r, 14.0, 14.0, 14.0], r_IS), bound, {"paper": {"P3"}}, strict=True,
                    exact_float=False)


def test_p3_straight_connection_is_strict():
    # θ = π, sin(θ/2) = 1 exactly: r_IT > sqrt(w² + ((r_a + D)/2)²), the same float expression
    net = star([0, 180])
    D = D_of(3.1)
    bound = float(np.hypot(w_of(3.1), (P.r_a + (D + D) / 2.0) / 2.0))
    assert_boundary(lambda r: design(net, [r, 14.0, 14.0], 3.1), bound, {"paper": {"P3"}}, strict=True)


# =========================================================================== P2
def test_p2_parallel_airways():
    # two parallel 300 m airways g apart (ends r_IT = w, the least T allows): P2 needs g > r_a + D = 25.94;
    # C2, C3 and X need only g > 2 w + r_a = 24.1
    bound = P.r_a + D_of(3.1)

    def make(g):
        net = from_arrays([(0, 0), (300, 0), (0, g), (300, g)], [(0, 1), (2, 3)])
        return design(net, w_of(3.1), 3.1)

    assert_boundary(make, bound, {"paper": {"P2"}}, strict=True)


def test_p2_airways_crossing_at_two_altitudes():
    # centre lines crossing in plan, g apart vertically: their distance is g (3-D), P2 needs g > r_a + D
    bound = P.r_a + D_of(3.1)

    def make(g):
        net = from_arrays([(-150, 0, 0), (150, 0, 0), (0, -150, g), (0, 150, g)], [(0, 1), (2, 3)])
        return design(net, w_of(3.1), 3.1)

    assert_boundary(make, bound, {"paper": {"P2"}, "exact": set()}, strict=True)


# =========================================================================== C1
def test_c1_level_airway_fits_both_intersections():
    # r_IT = 20 at both ends: l > 20 + 20 + r_a = 43; the exact check sees the two cylinders l - 40 apart
    def make(length):
        return design(from_arrays([(0, 0), (length, 0)], [(0, 1)]), 20.0, 3.1)

    assert_boundary(make, 43.0, {"paper": {"C1"}, "exact": {"X"}}, strict=True)


def test_c1_vertical_connector_fits_both_intersections():
    # an airport straight below a node at height z (h_IT = 9 at both): l = z > (9 + 9)/2 + r_a = 12.
    # At that height the airport's cylinder is also z - 9 below the node's level airway: C3 too.
    def make(z):
        net = from_arrays([(0, 0, z), (300, 0, z), (0, 0, 0)], [(0, 1), (0, 2)])
        return design(net, [16.0, 12.0, 12.0], 3.1)

    assert_boundary(make, 12.0, {"paper": {"C1", "C3"}, "exact": {"X"}}, strict=True)


# =========================================================================== C2
def test_c2_intersections_apart_horizontally():
    # two collinear airways whose facing ends (r_IT = 18.5) are d apart: clearance d - 37 > r_a: d > 40
    def make(d):
        net = from_arrays([(0, 0), (-300, 0), (d, 0), (d + 300, 0)], [(0, 1), (2, 3)])
        return design(net, [18.5, 12.0, 18.5, 12.0], 3.1)

    assert_boundary(make, 40.0, {"paper": {"C2"}, "exact": {"X"}}, strict=True)


def test_c2_counts_the_vertical_gap_at_the_boundary():
    # the same, the second airway 11.4 m higher: vertical gap 11.4 - 9 = 2.4, horizontal gap d - 37;
    # clearance sqrt((d - 37)² + 2.4²) > 3 needs d - 37 > 1.8 (a 3-4-5 triangle): d > 38.8
    def make(d):
        net = from_arrays([(0, 0, 0), (-300, 0, 0), (d, 0, 11.4), (d + 300, 0, 11.4)], [(0, 1), (2, 3)])
        return design(net, [18.5, 12.0, 18.5, 12.0], 3.1)

    assert_boundary(make, 38.8, {"paper": {"C2"}, "exact": {"X"}}, strict=True, exact_float=False)


# =========================================================================== C3
def test_c3_intersection_apart_from_a_foreign_airway():
    # node 2 (r_IT = 20) at height y above the centre line of airway 0-1 (w = 10.75):
    # clearance y - 20 - 10.75 > r_a: y > 33.75 (an exact float)
    def make(y):
        net = from_arrays([(-150, 0), (150, 0), (0, y), (0, y + 300)], [(0, 1), (2, 3)])
        return design(net, [12.0, 12.0, 20.0, 12.0], 3.5)

    assert_boundary(make, 33.75, {"paper": {"C3"}, "exact": {"X"}}, strict=True)


# =========================================================================== C4, T
def test_c4_turning_radius_is_above_r_t():
    # r_t = 25 at a T hub whose P3 bound is 21.2: r_IT > 25, strict (the r_t term of the paper's P3,
    # r_IT > max(..., r_t): strict, so equality fails)
    p = Params(r_t=25.0)
    net = star([0, 90, 180])
    assert_boundary(lambda r: design(net, [r, 12.0, 12.0, 12.0], 3.1, params=p), 25.0,
                    {"paper": {"C4"}, "exact": {"C4"}}, strict=True)


def test_t_termination_holds_the_mouth():
    # r_IT >= w = r_AW + r_IS/2 = 10.55 at both terminations of one airway (equality passes)
    net = from_arrays([(0, 0), (300, 0)], [(0, 1)])
    assert_boundary(lambda r: design(net, r, 3.1), w_of(3.1), {"paper": {"T"}, "exact": {"T"}}, strict=False)


# =========================================================================== V
def _airport_below(r_IT_node, r_IT_airport):
    # node 0 at z = 30 with one level airway and an airport straight below it (node 2)
    net = from_arrays([(0, 0, 30), (300, 0, 30), (0, 0, 0)], [(0, 1), (0, 2)])
    return design(net, [r_IT_node, 12.0, r_IT_airport], 3.1)


def test_v_connector_clear_of_the_level_airways():
    # the connector lies within D/2 of its axis, the level carriageways start at r_IT: r_IT > r_a + D/2.
    # The exact check measures the same: connector disk to the carriageway cut by the cylinder.
    bound = P.r_a + D_of(3.1) / 2.0
    assert_boundary(lambda r: _airport_below(r, 12.0), bound, {"paper": {"V"}, "exact": {"X"}}, strict=True,
                    exact_float=False)
    assert failed(_airport_below(bound, 12.0), "paper") == {"V"}  # strict at the bound, same float expression


def test_v_airport_holds_the_connector():
    # at the airport (no level airway) the cylinder holds the connector: r_IT >= D/2 (equality passes)
    assert_boundary(lambda r: _airport_below(16.0, r), D_of(3.1) / 2.0, {"paper": {"V"}, "exact": {"V"}}, strict=False)


def test_v_stacked_connectors_are_h_IT_apart():
    # connectors up and down from node B are coaxial, only the height of B's cylinder apart: h_IT > r_a.
    # r_a = 3, r_AW = h_AW = 2, r_IS = 3.5: D = sqrt(2² + 7.5²), every radius far from its own bound.
    p = Params(r_a=3.0, r_AW=2.0, h_AW=2.0)
    xyz = [(0, 0, 20), (200, 0, 20), (200, 0, 0), (200, 0, 40), (0, 200, 40)]
    net = from_arrays(xyz, [(0, 1), (1, 2), (1, 3), (3, 4)], node_ids=["A", "B", "airport", "C", "D"])

    def make(h):
        return design(net, [5.0, 8.0, 5.0, 8.0, 5.0], 3.5, h_IT=[2.0, h, 2.0, 2.0, 2.0], params=p)

    assert_boundary(make, 3.0, {"paper": {"V"}, "exact": {"X"}}, strict=True)


# =========================================================================== X (exact only)
def test_x_airways_crossing_at_two_altitudes():
    # crossing airways z apart: the volumes are z - h_AW apart vertically: z > 9 + 3 = 12.
    # (P2 needs z > r_a + D = 25.9 here, so only the exact method is at its boundary.)
    def make(z):
        net = from_arrays([(-300, 0, 0), (300, 0, 0), (0, -300, z), (0, 300, z)], [(0, 1), (2, 3)])
        return design(net, 12.0, 3.1)

    assert_boundary(make, 12.0, {"exact": {"X"}}, strict=True)


def test_x_parallel_airways():
    # parallel airways g apart, w = 10.75, ends r_IT = w: curbs (and end cylinders) g - 21.5 apart: g > 24.5
    def make(g):
        net = from_arrays([(0, 0), (300, 0), (0, g), (300, g)], [(0, 1), (2, 3)])
        return design(net, w_of(3.5), 3.5)

    assert_boundary(make, 24.5, {"exact": {"X"}}, strict=True)


def test_x_right_angle_hub():
    # a cross hub: the inner carriageways of neighbouring airways come nearest at their curb corners
    # (sqrt(r² - w²), w) and (w, sqrt(r² - w²)), sqrt(2) (sqrt(r² - w²) - w) apart (the corners are
    # vertices of the footprint, so this is exact). > r_a: r > r* = sqrt(w² + (w + r_a/√2)²) = 16.49
    w = w_of(3.1)
    bound = math.hypot(w, w + P.r_a / math.sqrt(2))
    xy = [(0, 0), (400, 0), (0, 400), (-400, 0), (0, -400)]
    for edges in ([(0, 1), (0, 2), (0, 3), (0, 4)], [(1, 0), (2, 0), (3, 0), (4, 0)]):  # out of / into the hub
        net = from_arrays(xy, edges)
        assert_boundary(lambda r, net=net: design(net, [r, 12.0, 12.0, 12.0, 12.0], 3.1), bound, {"exact": {"X"}},
                        strict=True, exact_float=False)


# =========================================================================== sizing: bound + margin
def test_sizing_single_airway_sits_at_p1_plus_margin_and_t():
    r = size(from_arrays([(0, 0), (300, 0)], [(0, 1)]), P)
    r_IS = P.r_a + P.margin
    assert r.design.r_IS[0] == pytest.approx(r_IS, rel=1e-12, abs=0)
    np.testing.assert_allclose(r.design.r_IT, w_of(r_IS), rtol=1e-12, atol=0)  # T: >=, no margin
    assert r.feasible


def test_sizing_right_angle_connection_sits_at_p4_and_p3_plus_margin():
    r = size(from_arrays([(300, 0), (0, 0), (0, 300)], [(0, 1), (1, 2)]), P)
    r_IS = P.r_a / math.sin(math.pi / 4) + P.margin
    np.testing.assert_allclose(r.design.r_IS, r_IS, rtol=1e-12, atol=0)
    p3 = math.hypot(w_of(r_IS), (P.r_a + D_of(r_IS)) / (2 * math.sin(math.pi / 4)))
    assert r.design.r_IT[1] == pytest.approx(p3 + P.margin, rel=1e-12, abs=0)


def test_sizing_turning_radius_sits_at_r_t_plus_margin():
    p = Params(r_t=40.0)
    r = size(star([0, 90, 180]), p)
    assert r.design.r_IT[0] == 40.0 + p.margin and r.binding_r_IT[0] == "C4"


def test_sizing_airport_below_sits_at_v_plus_margin():
    # node 0 at z = 40: r_IT = r_a + D/2 + margin (V beats T's w); the airport: D/2 (>=, no margin)
    net = from_arrays([(0, 0, 40), (300, 0, 40), (0, 0, 0)], [(0, 1), (0, 2)])
    r = size(net, P)
    D = D_of(P.r_a + P.margin)
    assert r.design.r_IT[0] == pytest.approx(P.r_a + D / 2 + P.margin, rel=1e-12, abs=0)
    assert r.design.r_IT[2] == pytest.approx(D / 2, rel=1e-12, abs=0)
    assert list(r.binding_r_IT[[0, 2]]) == ["V", "V"]


def test_sizing_stacked_connectors_raise_h_IT_to_r_a_plus_margin():
    p = Params(r_a=3.0, r_AW=2.0, h_AW=2.0, margin=0.01)
    xyz = [(0, 0, 20), (200, 0, 20), (200, 0, 0), (200, 0, 40), (0, 200, 40)]
    net = from_arrays(xyz, [(0, 1), (1, 2), (1, 3), (3, 4)])
    r = size(net, p)
    assert r.design.h_IT[1] == pytest.approx(3.01, rel=1e-12, abs=0)
    np.testing.assert_array_equal(r.design.h_IT[[0, 2, 3, 4]], 2.0)


# the exact sizing: least radius for which the exact clearance is r_a + margin, found by bisection to
# EXACT_RADIUS_TOL_M = 1e-5 from above. A margin of 0.1 makes a 1 % change of it (1 mm) visible.
PM = Params(margin=0.1)


def test_exact_sizing_straight_connection():
    # the carriageway ends on one side face each other across the cylinder, their curb corners
    # 2 sqrt(r² - w²) apart: r* = sqrt(w² + ((r_a + margin)/2)²), w = r_AW + (r_a + margin)/2
    r = size(from_arrays([(-300, 0), (0, 0), (300, 0)], [(0, 1), (1, 2)]), PM, method="exact")
    w = w_of(PM.r_a + PM.margin, PM)
    expected = math.hypot(w, (PM.r_a + PM.margin) / 2)
    assert expected - 1e-9 <= r.design.r_IT[1] <= expected + 2e-5
    assert r.binding_r_IT[1] == "X" and r.feasible
    np.testing.assert_allclose(r.design.r_IT[[0, 2]], w, rtol=1e-12, atol=0)  # T at the terminations


def test_exact_sizing_turning_radius_sits_at_r_t_plus_margin():
    r = size(star([0, 90, 180]), PM.with_(r_t=40.0), method="exact")
    assert r.design.r_IT[0] == 40.0 + PM.margin and r.binding_r_IT[0] == "C4"


def test_exact_sizing_right_angle_hub():
    # sqrt(2) (sqrt(r² - w²) - w) = r_a + margin at the curb corners: r* = sqrt(w² + (w + (r_a + m)/√2)²)
    r = size(star([0, 90, 180, 270]), PM, method="exact")
    w = w_of(PM.r_a + PM.margin, PM)
    expected = math.hypot(w, w + (PM.r_a + PM.margin) / math.sqrt(2))
    assert expected - 1e-9 <= r.design.r_IT[0] <= expected + 2e-5
    assert r.feasible


def test_exact_sizing_airport_below_sits_at_v():
    # no pair of level airways at node 0: its radius is V's, r_a + D/2 + margin, as in paper sizing
    net = from_arrays([(0, 0, 40), (300, 0, 40), (0, 0, 0)], [(0, 1), (0, 2)])
    r = size(net, PM, method="exact")
    D = D_of(PM.r_a + PM.margin, PM)
    assert r.design.r_IT[0] == pytest.approx(PM.r_a + D / 2 + PM.margin, rel=1e-12, abs=0)
    assert r.design.r_IT[2] == pytest.approx(D / 2, rel=1e-12, abs=0)


# =========================================================================== capacity (widest r_AW)
def test_capacity_parallel_airways_p2_limit():
    # P2 binds: r_a + sqrt(h_AW² + (2 r + r_IS)²) < g, r_IS = r_a + margin:
    # r* = (sqrt((g - r_a)² - h_AW²) - r_IS) / 2; size() keeps the margin below it
    g = 60.0
    net = from_arrays([(0, 0), (400, 0), (0, g), (400, g)], [(0, 1), (2, 3)])
    r_IS = P.r_a + P.margin
    expected = (math.sqrt((g - P.r_a) ** 2 - P.h_AW ** 2) - r_IS) / 2
    assert capacity(net, P).max_r_AW == pytest.approx(expected, rel=1e-8)
    assert size(net, P, maximize_width=True).max_r_AW == pytest.approx(expected - P.margin, rel=1e-8)


def test_capacity_single_airway_c1_limit():
    # C1 binds: both terminations have r_IT = w = r + r_IS/2: 2 r + r_IS + r_a < l: r* = (l - r_a - r_IS)/2
    length = 60.0
    net = from_arrays([(0, 0), (length, 0)], [(0, 1)])
    expected = (length - P.r_a - (P.r_a + P.margin)) / 2
    assert capacity(net, P).max_r_AW == pytest.approx(expected, rel=1e-8)


def test_capacity_straight_connection_c1_limit():
    # the middle node of a straight road needs r_m = sqrt(w² + ((r_a + D)/2)²) + margin (P3 at θ = π),
    # the terminations w: C1 on each block: r_m + w + r_a < l. Solved for r_AW by a scalar bisection.
    length = 90.0
    net = from_arrays([(0, 0), (length, 0), (2 * length, 0)], [(0, 1), (1, 2)])
    r_IS = P.r_a + P.margin

    def slack(r_AW):
        w = r_AW + r_IS / 2
        D = math.hypot(P.h_AW, 2 * r_AW + r_IS)
        return length - (math.hypot(w, (P.r_a + D) / 2) + P.margin + w + P.r_a)

    lo, hi = 0.0, length
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if slack(mid) > 0 else (lo, mid)
    assert capacity(net, P).max_r_AW == pytest.approx(lo, rel=1e-8)


def _p3_radius(theta: float, r_AW: float, p: Params = P) -> float:
    """Least paper radius (P3 + margin) where two airways of strip r_a + margin meet at angle θ."""
    r_IS = p.r_a + p.margin
    w, D = r_AW + r_IS / 2, math.hypot(p.h_AW, 2 * r_AW + r_IS)
    return math.hypot(w, (p.r_a + D) / (2 * math.sin(theta / 2))) + p.margin


def _largest(ok, hi: float) -> float:
    """Largest r in [0, hi] where the monotone predicate ok holds (scalar bisection)."""
    lo = 0.0
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def test_capacity_turning_radius_c1_limit():
    # r_t = 100 beats P3 at the middle of a straight road: C1 on a block: r_t + margin + w + r_a < l
    p = Params(r_t=100.0)
    length = 150.0
    net = from_arrays([(0, 0), (length, 0), (2 * length, 0)], [(0, 1), (1, 2)])
    expected = length - (p.r_t + p.margin) - p.r_a - (p.r_a + p.margin) / 2
    assert _p3_radius(math.pi, expected) < p.r_t
    assert capacity(net, p).max_r_AW == pytest.approx(expected, rel=1e-8)


def test_capacity_airport_below_c1_limit():
    # node 0 (z = 40) needs r_a + D/2 + margin (V) for its connector: C1 on its level airway:
    # r_a + D/2 + margin + w + r_a < l
    length = 70.0
    net = from_arrays([(0, 0, 40), (length, 0, 40), (0, 0, 0)], [(0, 1), (0, 2)])
    r_IS = P.r_a + P.margin

    def ok(r):
        D = math.hypot(P.h_AW, 2 * r + r_IS)
        return P.r_a + D / 2 + P.margin + (r + r_IS / 2) + P.r_a < length

    assert capacity(net, P).max_r_AW == pytest.approx(_largest(ok, length), rel=1e-8)


def test_capacity_two_hubs_c2_limit():
    # two T hubs d apart, their arms pointing away from each other (90° pairs): C2 binds first,
    # d - 2 r_hub > r_a (P2 between the parallel arms needs only d > r_a + D, C3 d > r_a + r_hub + w)
    d, arm = 60.0, 300.0
    xy = [(0, 0), (0, arm), (-arm, 0), (0, -arm), (d, 0), (d, arm), (d + arm, 0), (d, -arm)]
    net = from_arrays(xy, [(0, 1), (0, 2), (0, 3), (4, 5), (4, 6), (4, 7)])
    expected = _largest(lambda r: d - 2 * _p3_radius(math.pi / 2, r) > P.r_a, d)
    assert capacity(net, P).max_r_AW == pytest.approx(expected, rel=1e-8)


def test_capacity_hub_beside_a_foreign_airway_c3_limit():
    # a T hub y above a foreign airway, its arms parallel to it: C3 binds first, y - r_hub - w > r_a
    y, arm = 60.0, 300.0
    xy = [(-arm, 0), (arm, 0), (0, y), (-arm, y), (arm, y), (0, y + arm)]
    net = from_arrays(xy, [(0, 1), (2, 3), (2, 4), (2, 5)])
    r_IS = P.r_a + P.margin
    expected = _largest(lambda r: y - _p3_radius(math.pi / 2, r) - (r + r_IS / 2) > P.r_a, y)
    assert capacity(net, P).max_r_AW == pytest.approx(expected, rel=1e-8)


def test_strip_distance_just_past_the_cut_corner():
    # A carriageway strip (n from 1.55 to 10.55) cut by a disk of radius 30 round its start: its curb
    # edge begins at the corner s_c = sqrt(30² - 10.55²). A point 3 m beyond the curb, 0.1 m past the
    # corner, is exactly 3 m from the strip (its foot lies on the curb edge); a cut 1 % longer would
    # put it 3.0017 m away (to the corner). In a whole design the cutting cylinder itself is nearer
    # such a point than the strip is, so this pins the distance function, not a verdict.
    s_c = math.sqrt(30.0 ** 2 - 10.55 ** 2)
    one = np.zeros(1)
    strips = Strips(start=np.zeros((1, 2)), t=np.array([[1.0, 0.0]]), normal=np.array([[0.0, 1.0]]),
                    n_in=one + 1.55, n_out=one + 10.55, length=one + 300.0, r_start=one + 30.0, r_end=one)
    p = np.array([[s_c + 0.1, 10.55 + 3.0], [s_c - 0.1, 10.55 + 3.0]])
    d = strips.point_distance(p, np.zeros(2, dtype=np.int64))
    assert d[0] == pytest.approx(3.0, abs=1e-12)
    # before the corner the nearest point is the arc's end, the corner itself
    assert d[1] == pytest.approx(math.hypot(0.1, 3.0), abs=1e-12)


def test_every_mutant_of_the_mutation_run_still_applies_to_the_code(monkeypatch):
    """`benchmarks/mutation.py` loosens each bound pinned here by 1 %; a mutant whose function or
    expression moved would be reported stale there, not killed, so the list must follow the code."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "mutation.py"
    spec = importlib.util.spec_from_file_location("mutation", path)
    mutation = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "mutation", mutation)  # its dataclasses look their module up there
    spec.loader.exec_module(mutation)
    stale = []
    for m in mutation._mutants():
        source = (mutation.PACKAGE / m.module).read_text(encoding="utf-8")
        try:
            assert mutation.mutated_source(source, m) != source
        except LookupError as exc:
            stale.append(f"{m.id}: {exc}")
    assert not stale, stale
