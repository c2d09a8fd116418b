"""skydesign.prepare: street graphs (OSMnx, BlueSky; every format variant) to straight airways.

Expected numbers are derived independently of the code under test: grid distances by hand in
projected fixtures, pyproj.Geod geodesic distances for lon/lat, the centroid of a symmetric cluster
by hand. The fixtures are written by tests/fixtures/make_street_fixtures.py (their docstrings
describe each street).
"""

from __future__ import annotations

import heapq
import json
import math
from pathlib import Path
from unittest import mock

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as hst
from pyproj import CRS, Geod, Transformer
from scipy.spatial import cKDTree

from skydesign.errors import InputError
from skydesign.io import read_graph
from skydesign.network import build_network
from skydesign.params import Params
from skydesign.prepare import consolidate, points
from skydesign.prepare.consolidate import proximity_pairs
from skydesign.prepare import (
    clip_stubs,
    consolidate_labels,
    contract_short_airways,
    default_tolerances,
    least_lengths,
    merge_close_points,
    merge_parallel,
    parse_value,
    prepare,
    prune_bends,
    snap_points_to_airways,
    write_prepared,
)
from skydesign.rules.paper import angle_pairs
from skydesign.sizing import size

FIXTURES = Path(__file__).parent / "fixtures"
HELSINKI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "helsinki_center_drive.graphml"
GEOD = Geod(ellps="WGS84")
FT_US_M = 1200.0 / 3937.0  # US survey foot, metres


def fixture(name: str):
    return read_graph(FIXTURES / f"streets_{name}.graphml")


def airway_lengths(prepared) -> dict:
    """frozenset({u, v}) -> length_m of each airway of a prepared graph."""
    return {frozenset((u, v)): d["length_m"] for u, v, d in prepared.graph.edges(data=True)}


def geod_m(G, a, b) -> float:
    (x1, y1), (x2, y2) = ((G.nodes[n]["x"], G.nodes[n]["y"]) for n in (a, b))
    return GEOD.inv(x1, y1, x2, y2)[2]


def node_of(G, *sources: str) -> str:
    """The prepared node that stands for exactly the street-graph nodes ``sources``."""
    found = [n for n, d in G.nodes(data=True) if sorted(json.loads(d["source_nodes"])) == sorted(sources)]
    assert len(found) == 1, (sources, found)
    return found[0]


def ground_m(crs_text: str, a, b) -> float:
    """Geodesic length (m) between two points given in a projected CRS (pyproj only)."""
    crs = CRS.from_user_input(crs_text)
    to_lonlat = Transformer.from_crs(crs, crs.geodetic_crs, always_xy=True)
    (x1, y1), (x2, y2) = to_lonlat.transform(*a), to_lonlat.transform(*b)
    return crs.get_geod().inv(x1, y1, x2, y2)[2]


#: Lengths on the local frame are short of the ground's by at most its scale error (about 1e-8 at
#: these fixtures' sizes, see skydesign.crs).
GROUND_RTOL = 1e-7
UTM35 = "+proj=utm +zone=35 +ellps=WGS84 +datum=WGS84 +units=m +no_defs +type=crs"


def only_bend(G, a: str, b: str) -> str:
    """The one bend node between the prepared nodes ``a`` and ``b``."""
    bends = [n for n, d in G.nodes(data=True) if d["role"] == "bend" and set(G[n]) == {a, b}]
    assert len(bends) == 1, bends
    return bends[0]


# --------------------------------------------------------------------------- every variant builds
@pytest.mark.parametrize(
    "name, graph_type, nodes, airways",
    [
        ("osmnx_lonlat", nx.MultiDiGraph, 5, 6),
        ("osmnx_utm", nx.DiGraph, 5, 4),  # networkx reads a multigraph without parallel edges as DiGraph
        ("feet", nx.DiGraph, 5, 4),
        ("bluesky", nx.DiGraph, 4, 4),
        ("typed_local", nx.Graph, 4, 3),
    ],
)
def test_each_variant_prepares_into_a_network_build_network_accepts(name, graph_type, nodes, airways):
    raw = fixture(name)
    assert type(raw.graph) is graph_type
    prepared = prepare(raw)
    net = build_network(prepared.graph)
    assert (net.n_nodes, net.n_airways) == (nodes, airways)
    assert (prepared.summary.output_nodes, prepared.summary.output_airways) == (nodes, airways)
    assert np.all(net.xyz[:, 2] == 0.0)
    assert net.length_m.min() > 1.0
    # the prepared metres agree with build_network's own projection of the written x, y
    stored = np.array([prepared.graph.edges[net.airway_ids(e)]["length_m"] for e in range(net.n_airways)])
    np.testing.assert_allclose(net.length_m, stored, rtol=1e-6)


# --------------------------------------------------------------------------- bends
def test_projected_utm_bend_becomes_two_airways_of_the_two_legs():
    prepared = prepare(fixture("osmnx_utm"))
    G = prepared.graph
    assert G.graph["crs"].startswith("+proj=utm +zone=35")
    J, P, Q = node_of(G, "1"), node_of(G, "2"), node_of(G, "3")
    bend = only_bend(G, J, P)
    # the bend is the input vertex, back from the ground frame to within its round trip (nanometres)
    assert (G.nodes[bend]["x"], G.nodes[bend]["y"]) == pytest.approx((385120.0, 6672000.0), abs=1e-6)
    # lengths are ground lengths: 120, 80 and 200 UTM metres are 120.03, 80.02 and 200.05 m there
    x0, y0 = 385000.0, 6672000.0
    lengths = airway_lengths(prepared)
    assert lengths[frozenset((J, bend))] == pytest.approx(ground_m(UTM35, (x0, y0), (x0 + 120, y0)), rel=GROUND_RTOL)
    assert lengths[frozenset((bend, P))] == pytest.approx(ground_m(UTM35, (x0 + 120, y0), (x0 + 120, y0 + 80)), rel=GROUND_RTOL)
    assert lengths[frozenset((J, bend))] > 120.02
    # the wiggly arm stays within 0.5 m of its chord: one straight airway of 200 m, 3 vertices gone
    assert lengths[frozenset((J, Q))] == pytest.approx(ground_m(UTM35, (x0, y0), (x0 - 200, y0)), rel=GROUND_RTOL)
    assert prepared.summary.vertices_simplified == 3
    assert prepared.summary.bends_split == 1
    assert prepared.summary.reciprocal_merged == 3
    # with a tolerance below the wiggle, its vertices stay
    assert prepare(fixture("osmnx_utm"), simplify_tolerance_m=0.2).summary.bends_split == 4


def test_lonlat_bend_lengths_are_geodesic_distances_and_the_bend_is_square():
    prepared = prepare(fixture("osmnx_lonlat"))
    G = prepared.graph
    A, B, C = node_of(G, "101"), node_of(G, "102"), node_of(G, "103")
    bend = only_bend(G, A, B)
    assert (G.nodes[bend]["x"], G.nodes[bend]["y"]) == pytest.approx((24.942, 60.17), abs=1e-12)
    lengths = airway_lengths(prepared)
    for a, b in ((A, bend), (bend, B), (A, C), (B, C)):
        assert lengths[frozenset((a, b))] == pytest.approx(geod_m(G, a, b), rel=1e-6)
    # the input `length` (999) is not used
    assert lengths[frozenset((A, bend))] + lengths[frozenset((bend, B))] == pytest.approx(222.44, abs=0.05)
    net = build_network(prepared.graph)
    i = net.index[bend]
    pair = np.flatnonzero(angle_pairs(net).node == i)
    assert math.degrees(angle_pairs(net).theta[pair[0]]) == pytest.approx(90.0, abs=0.05)


def test_bluesky_digraph_text_lonlat_and_geometry_stored_backwards():
    prepared = prepare(fixture("bluesky"))
    G = prepared.graph
    s = prepared.summary
    assert (s.reciprocal_merged, s.bends_split, s.parallel_kept) == (1, 1, 0)
    N1, N2, N3 = node_of(G, "N1"), node_of(G, "N2"), node_of(G, "N3")
    bend = only_bend(G, N1, N2)
    assert G.nodes[bend]["y"] == pytest.approx(round(52.0100 - 60 / 111_250, 7), abs=1e-9)  # WKT has 7 decimals
    lengths = airway_lengths(prepared)
    for a, b in ((N1, bend), (bend, N2), (N2, N3), (N3, N1)):
        assert lengths[frozenset((a, b))] == pytest.approx(geod_m(G, a, b), rel=1e-6)
    assert json.loads(G.edges[N1, bend]["source_edges"]) == [["N1", "N2"], ["N2", "N1"]]
    assert G.edges[N2, N3]["oneway"] is True and G.edges[N2, N3]["oneway_from"] == N2


# --------------------------------------------------------------------------- parallel edges
def test_parallel_edges_merge_within_tolerance_and_stay_distinct_beyond():
    prepared = prepare(fixture("osmnx_lonlat"))
    G = prepared.graph
    s = prepared.summary
    # B->C key 2 runs 1 m beside key 0: merged; key 1 detours 40 m north (more than the default
    # merge tolerance r_a + D = 25.85 m): its own chain with a bend
    assert (s.reciprocal_merged, s.parallel_merged, s.parallel_kept) == (1, 1, 1)
    B, C = node_of(G, "102"), node_of(G, "103")
    assert json.loads(G.edges[B, C]["source_edges"]) == [["102", "103", 0], ["102", "103", 2]]
    detour = only_bend(G, B, C)
    assert json.loads(G.edges[B, detour]["source_edges"]) == [["102", "103", 1]]
    assert json.loads(G.edges[B, detour]["osmid"]) == [5005, 5006]
    # with a merge tolerance above 40 m the detour is one airway with the straight street
    wide = prepare(fixture("osmnx_lonlat"), merge_tolerance_m=45.0)
    assert (wide.summary.parallel_merged, wide.summary.parallel_kept, wide.summary.bends_split) == (2, 0, 1)
    # centre lines are compared after simplification: with 3 m, key 2's 1 m offset is straightened
    # away whatever the merge tolerance; with both at 0.5 m it stays a chain of its own
    # (and no bend pruning or point merging, which would take key 2's bends 1.1 m from B and C)
    tight = prepare(fixture("osmnx_lonlat"), simplify_tolerance_m=0.5, merge_tolerance_m=0.5, consolidate_tolerance_m=0.5,
                    min_airway_m=0.0)
    assert (tight.summary.parallel_merged, tight.summary.parallel_kept, tight.summary.bends_split) == (0, 2, 4)
    assert build_network(tight.graph).n_airways == 6 + 3  # three distinct chains B-C, no duplicate airway


def test_merge_parallel_compares_only_edges_of_one_pair():
    line = shapely.linestrings([[0, 0], [100, 0]])
    near = shapely.linestrings([[0, 0], [50, 1], [100, 0]])
    far = shapely.linestrings([[0, 0], [50, 30], [100, 0]])
    other = shapely.linestrings([[0, 0], [100, 0]])  # same shape, different pair
    rep = merge_parallel(np.array([line, far, near, other]), np.array([0, 0, 0, 5]), np.array([1, 1, 1, 6]), 2.0)
    assert rep.tolist() == [0, 1, 0, 3]


def _merge_parallel_all_pairs(lines, a, b, tol):
    """Every pair of edges of one pair of intersections compared by Hausdorff distance."""
    m = len(lines)
    i, j = np.triu_indices(m, k=1)
    same = (a[i] == a[j]) & (b[i] == b[j])
    i, j = i[same], j[same]
    close = shapely.hausdorff_distance(lines[i], lines[j]) <= tol
    g = nx.Graph()
    g.add_nodes_from(range(m))
    g.add_edges_from(zip(i[close].tolist(), j[close].tolist()))
    rep = np.zeros(m, dtype=np.int64)
    for comp in nx.connected_components(g):
        rep[list(comp)] = min(comp)
    return rep.tolist()


@settings(max_examples=60, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), m=hst.integers(1, 40), copies=hst.integers(0, 30), tol=hst.sampled_from([0.0, 1.0, 5.0]))
def test_merge_parallel_with_copies_equals_comparing_every_pair(seed, m, copies, tol):
    # streets between a few pairs of intersections, bent by 0-8 m, some of them repeated exactly
    # (the same coordinates: compared once, `_same_lines`)
    rng = np.random.default_rng(seed)
    a = rng.integers(0, 3, m)
    b = a + 1 + rng.integers(0, 2, m)
    bend = np.round(rng.uniform(0, 8, m))
    lines = np.array([shapely.linestrings([[0, 0], [50, bend[e]], [100, 0]]) for e in range(m)])
    pick = rng.integers(0, m, copies)
    lines, a, b = np.r_[lines, lines[pick]], np.r_[a, a[pick]], np.r_[b, b[pick]]
    order = rng.permutation(len(a))
    lines, a, b = lines[order], a[order], b[order]
    assert merge_parallel(lines, a, b, tol).tolist() == _merge_parallel_all_pairs(lines, a, b, tol)


def _components(n, i, j):
    """Each point's component (its smallest member) over the pairs (i, j)."""
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(zip(np.asarray(i).tolist(), np.asarray(j).tolist()))
    out = np.zeros(n, dtype=np.int64)
    for comp in nx.connected_components(g):
        out[list(comp)] = min(comp)
    return out.tolist()


def _points(rng, n, layout, origin):
    """Random points: uniform (over 60 m or, dense, 25 m); on a 2 m grid (cocircular quadruples, distances of exactly 2 and 4 m);
    on one line; in clumps with repeated points and points 1e-9 m apart; on two cocircular rings
    (a hub of many spokes: 20 m and 300 m, some points repeated)."""
    if layout in ("uniform", "dense"):
        xy = rng.uniform(0, 60 if layout == "uniform" else 25, (n, 2))
    elif layout == "grid":
        xy = rng.integers(0, 8, (n, 2)) * 2.0
    elif layout == "line":
        xy = rng.uniform(0, 60, n)[:, None] * np.array([[0.6, 0.8]])
    elif layout == "clumps":
        centres = rng.uniform(0, 60, (4, 2))
        xy = centres[rng.integers(0, 4, n)] + rng.choice([0.0, 1e-9, 1.5], (n, 2))
    else:
        k = max(n // 2, 1)
        a = 2 * np.pi * rng.integers(0, k, n) / k
        xy = rng.choice([20.0, 300.0], n)[:, None] * np.column_stack([np.cos(a), np.sin(a)])
    return xy + origin


class _FarthestTree(cKDTree):
    """A k-d tree whose nearest point is the farthest within the bound: as if it rounded the
    distances otherwise than GEOS does."""

    def query(self, x, k=1, distance_upper_bound=np.inf):
        far = np.full(len(x), self.n)
        for r, near in enumerate(self.query_ball_point(x, distance_upper_bound)):
            if near:
                far[r] = max(near, key=lambda q: (np.sum((self.data[q] - x[r]) ** 2), q))
        return None, far


@settings(max_examples=400, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), n=hst.integers(1, 120),
       layout=hst.sampled_from(["uniform", "dense", "grid", "line", "clumps", "rings"]),
       distance=hst.sampled_from([0.0, 1e-6, 2.0, 2.7, 5.0, 16.65]), origin=hst.sampled_from([0.0, 385000.0]),
       farthest=hst.booleans())
def test_proximity_pairs_join_what_every_pair_within_the_distance_joins(seed, n, layout, distance, origin, farthest):
    # the grid's pairs (forced whatever the count; with the "nearest" point of each search the
    # farthest within a widening of 30 %) against every pair within the distance; 2.7 m on the 2 m
    # grid: 2 x 2 of its points in a cell, 2.83 m apart across
    xy = _points(np.random.default_rng(seed), n, layout, origin)
    points = shapely.points(xy)
    all_i, all_j = shapely.STRtree(points).query(points, predicate="dwithin", distance=distance)
    with mock.patch.object(consolidate, "PROXIMITY_PAIRS_PER_POINT", 0):  # gridded whatever the pairs
        if farthest:
            with mock.patch.object(consolidate, "kd_tree", _FarthestTree), mock.patch.object(consolidate, "GRID_SLACK", 0.3):
                i, j = proximity_pairs(xy, distance)
        else:
            i, j = proximity_pairs(xy, distance)
    assert shapely.dwithin(points[i], points[j], distance).all()
    assert _components(n, i, j) == _components(n, all_i, all_j)
    if len(all_i) <= consolidate.PROXIMITY_PAIRS_PER_POINT * n:  # few pairs: every one of them, listed
        with mock.patch.object(consolidate, "PROXIMITY_CHUNK", 7):  # queried 7 points at a time
            i, j = proximity_pairs(xy, distance)
        assert (i.tolist(), j.tolist()) == (all_i.tolist(), all_j.tolist())


def _consolidate_labels_all_pairs(xy, u, v, tolerance_m, links):
    """`consolidate_labels` from every pair of points: clusters of the pairs within the tolerance,
    split into the parts joined by streets inside a cluster, pairs within SAME_POINT_M (and within
    the tolerance) or links; numbered in order of first node."""
    points = shapely.points(xy)
    i, j = shapely.STRtree(points).query(points, predicate="dwithin", distance=tolerance_m)
    cluster = _components(len(xy), i, j)
    same = shapely.dwithin(points[i], points[j], min(tolerance_m, 1e-6))
    inside = [(a, b) for a, b in zip(u.tolist(), v.tolist()) if cluster[a] == cluster[b]]
    joined = inside + list(zip(i[same].tolist(), j[same].tolist())) + [tuple(r) for r in links.tolist()]
    root = _components(len(xy), [a for a, _ in joined], [b for _, b in joined])
    number: dict = {}
    return [number.setdefault(r, len(number)) for r in root]


@settings(max_examples=100, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), n=hst.integers(1, 100),
       layout=hst.sampled_from(["grid", "clumps", "rings"]), tol=hst.sampled_from([0.0, 2.0, 16.65]),
       gridded=hst.booleans())
def test_consolidate_labels_equal_those_from_every_pair(seed, n, layout, tol, gridded):
    # both distances consolidation reads (the tolerance and SAME_POINT_M) from the grid or from
    # every pair listed: the clusters of every pair, cut by the streets, coincident points joined
    rng = np.random.default_rng(seed)
    xy = _points(rng, n, layout, 385000.0)
    m = int(rng.integers(0, 2 * n + 1))
    u, v = rng.integers(0, n, m), rng.integers(0, n, m)
    links = rng.integers(0, n, (int(rng.integers(0, 3)), 2))
    with mock.patch.object(consolidate, "PROXIMITY_PAIRS_PER_POINT", 0 if gridded else 10**9):
        labels = consolidate_labels(xy, u, v, tol, links)
    assert labels.tolist() == _consolidate_labels_all_pairs(xy, u, v, tol, links)


@settings(max_examples=60, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), n=hst.integers(1, 80), tol=hst.sampled_from([0.0, 3.0, 16.65]))
def test_merge_close_points_equals_measuring_every_pair(seed, n, tol):
    rng = np.random.default_rng(seed)
    xy = np.round(rng.uniform(0, 80, (n, 2)) / 2.0) * 2.0
    is_bend = rng.random(n) < 0.5
    points = shapely.points(xy)
    i, j = shapely.STRtree(points).query(points, predicate="dwithin", distance=max(tol, 1e-6))
    sel = (i != j) & (is_bend[i] | is_bend[j])
    want = np.unique(_components(n, i[sel], j[sel]), return_inverse=True)[1]
    _, first = np.unique(want, return_index=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    assert merge_close_points(xy, is_bend, tol).tolist() == relabel[want].tolist()


# --------------------------------------------------------------------------- consolidation, stubs, loops
def test_three_node_cluster_becomes_one_node_at_its_centroid():
    # the fixture's distances are set round 10 m / 20 m tolerances (with the default 16.65 m, the
    # 15 m stub's end would be consolidated into E1 instead of clipped)
    prepared = prepare(fixture("typed_local"), consolidate_tolerance_m=10.0, min_stub_m=20.0)
    G = prepared.graph
    T = node_of(G, "T1", "T2", "T3")
    node = G.nodes[T]
    # equilateral triangle centred at (500, 500): the centroid of the union of the three buffers is
    # the triangle's centre up to the buffers' polygon approximation
    assert (node["x"], node["y"]) == pytest.approx((500.0, 500.0), abs=1e-3)
    assert json.loads(node["source_nodes"]) == ["T1", "T2", "T3"]
    r_m = 6.0 / math.sqrt(3.0)
    for end in ("E1", "E2", "E3"):
        assert G.edges[T, node_of(G, end)]["length_m"] == pytest.approx(150.0 + r_m, abs=1e-3)
    s = prepared.summary
    assert (s.clusters_consolidated, s.nodes_consolidated) == (1, 2)
    assert s.self_loops_dropped == 4  # the three ring streets inside the cluster and the loop road at E2
    assert any("E2-E2" in w for w in prepared.warnings)
    assert (s.stubs_clipped, s.stub_length_clipped_m) == (1, pytest.approx(15.0))
    assert all(json.loads(d["source_nodes"]) != ["S1"] for _, d in G.nodes(data=True)) and G.degree(node_of(G, "E1")) == 1


def test_feet_crs_tolerances_are_metres():
    prepared = prepare(fixture("feet"), consolidate_tolerance_m=10.0, min_stub_m=20.0)
    G = prepared.graph
    s = prepared.summary
    # H and H2 are 20 ft = 6.1 m apart: one intersection (not if 10 were read as feet)
    H = node_of(G, "H", "H2")
    assert (G.nodes[H]["x"], G.nodes[H]["y"]) == pytest.approx((988000.0, 210010.0), abs=1e-6)
    # the 50 ft = 15.2 m dead end E-S is a stub under 20 m (not if 20 were read as feet)
    x0, y0 = 988000.0, 210000.0
    stub_m = ground_m("EPSG:2263", (x0 + 1000, y0 + 500), (x0 + 1050, y0 + 500))
    assert stub_m == pytest.approx(50 * FT_US_M, rel=1e-5)  # the state plane's scale is 0.99999 here
    assert (s.stubs_clipped, s.stub_length_clipped_m) == (1, pytest.approx(stub_m, rel=GROUND_RTOL))
    E, W = node_of(G, "E"), node_of(G, "W")
    bend = only_bend(G, H, E)
    lengths = airway_lengths(prepared)
    assert lengths[frozenset((H, bend))] == pytest.approx(ground_m("EPSG:2263", (x0, y0 + 10), (x0 + 1000, y0)), rel=GROUND_RTOL)
    assert lengths[frozenset((bend, E))] == pytest.approx(ground_m("EPSG:2263", (x0 + 1000, y0), (x0 + 1000, y0 + 500)), rel=GROUND_RTOL)
    assert lengths[frozenset((H, W))] == pytest.approx(ground_m("EPSG:2263", (x0, y0 + 10), (x0 - 1200, y0 + 20)), rel=GROUND_RTOL)
    net = build_network(prepared.graph)
    assert net.length_m.sum() == pytest.approx(s.total_airway_length_m, rel=1e-9)


def test_consolidate_labels_single_linkage_and_street_connected_parts():
    xy = np.array([[0, 0], [4, 0], [8, 0], [100, 0], [0, 3], [50, 50]], dtype=float)
    u = np.array([0, 1, 0, 3])
    v = np.array([1, 2, 3, 5])
    labels = consolidate_labels(xy, u, v, 5.0)
    # 0-1-2 chain within 5 m and joined by streets: one; node 4 is within 3 m of node 0 but no
    # street joins it to the cluster: its own part (as osmnx splits clusters)
    assert labels.tolist() == [0, 0, 0, 1, 2, 3]
    assert consolidate_labels(np.array([[1.0, 1.0], [1.0, 1.0]]), np.zeros(0, int), np.zeros(0, int), 0.0).tolist() == [0, 0]


def test_clip_stubs_removes_only_what_lies_within_the_stub_length_of_a_dead_end():
    # hub 0 with a long street to 1 and two stubs to 2 (5 m) and 3 (8 m); a street 1-4-5 of
    # pieces 6 m + 100 m ending at 5; an isolated 3 m + 3 m path 6-7-8
    a = np.array([0, 0, 0, 1, 4, 6, 7])
    b = np.array([1, 2, 3, 4, 5, 7, 8])
    length = np.array([300.0, 5.0, 8.0, 6.0, 100.0, 3.0, 3.0])
    keep = clip_stubs(a, b, length, 10.0)
    assert keep.tolist() == [True, False, False, True, True, False, False]


# --------------------------------------------------------------------------- tolerances from the parameters
def test_least_lengths_are_the_closed_form_and_what_the_sizer_gives_a_straight_connection():
    # by hand at the paper's values: w = 9 + 3/2, D = sqrt(9^2 + 21^2), A = 3 + D
    w, D = 10.5, math.sqrt(81 + 441)
    r_IT = math.sqrt(w**2 + ((3 + D) / 2) ** 2)
    least = least_lengths(Params())
    assert least.r_IT_m == pytest.approx(r_IT, rel=1e-12) and least.r_IT_m == pytest.approx(16.651, abs=1e-3)
    assert (least.airway_m, least.stub_m, least.apart_m) == pytest.approx((2 * r_IT + 3, r_IT + w + 3, 3 + D), rel=1e-12)
    # second method: the sizer's least radius at the middle of a straight street is that (margin 0:
    # the sizer's strict inequalities as equalities, r_IS = r_a)
    G = nx.Graph()
    for i, x in enumerate((0.0, 100.0, 200.0)):
        G.add_node(i, x=x, y=0.0)
    G.add_edges_from([(0, 1), (1, 2)])
    sized = size(build_network(G), Params(margin=0.0))
    assert sized.design.r_IT[1] == pytest.approx(least.r_IT_m, rel=1e-12)
    # and a block between two such connections shorter than airway_m fails C1; longer passes
    for length_m, feasible in ((least.airway_m - 0.01, False), (least.airway_m + 0.01, True)):
        H = nx.Graph()
        for i, (x, y) in enumerate(((0, -100), (0, 0), (length_m, 0), (length_m, -100))):
            H.add_node(i, x=float(x), y=float(y))
        H.add_node(4, x=-100.0, y=0.0)
        H.add_node(5, x=length_m + 100.0, y=0.0)
        H.add_edges_from([(4, 1), (1, 2), (2, 5)])
        assert size(build_network(H), Params()).feasible is feasible


def test_default_tolerances_follow_the_parameters():
    d = default_tolerances()
    assert (d.simplify_m, d.consolidate_m, d.merge_m, d.min_stub_m, d.min_airway_m) == pytest.approx(
        (3.0, 16.651, 25.847, 30.151, 36.302), abs=1e-3)
    narrow = default_tolerances(Params(r_a=1.0, r_AW=2.0, h_AW=2.0))
    # w = 2.5, D = sqrt(4 + 25), r_IT = sqrt(w^2 + ((1 + D)/2)^2)
    r_IT = math.sqrt(2.5**2 + ((1 + math.sqrt(29)) / 2) ** 2)
    assert (narrow.simplify_m, narrow.consolidate_m, narrow.min_airway_m) == pytest.approx((1.0, r_IT, 2 * r_IT + 1), rel=1e-12)
    assert default_tolerances(Params(r_t=40.0)).consolidate_m == 40.0  # C4: no connection radius below r_t
    prepared = prepare(fixture("osmnx_utm"), params=Params(r_a=1.0, r_AW=2.0, h_AW=2.0), min_stub_m=5.0)
    s = prepared.summary
    assert (s.simplify_tolerance_m, s.consolidate_tolerance_m, s.min_stub_m) == pytest.approx((1.0, r_IT, 5.0))
    assert prepared.graph.graph["prepared_r_AW"] == 2.0 and prepared.graph.graph["min_stub_m"] == 5.0
    with pytest.raises(InputError, match="min_airway_m"):
        prepare(fixture("osmnx_utm"), min_airway_m=float("nan"))


# --------------------------------------------------------------------------- what prepare must not make
def test_dual_carriageway_becomes_one_airway_between_two_intersections():
    prepared = prepare(fixture("dual"))
    G, s = prepared.graph, prepared.summary
    # the ends of the carriageways (20 m apart) are linked, W1+W2 and E1+E2 at the midpoints
    # (the midpoints are taken on the ground: 0.6 um from the file's at 500 km from EPSG:3067's meridian)
    W, E = node_of(G, "W1", "W2"), node_of(G, "E1", "E2")
    assert (G.nodes[W]["x"], G.nodes[W]["y"]) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert (G.nodes[E]["x"], G.nodes[E]["y"]) == pytest.approx((300.0, 0.0), abs=1e-6)
    assert s.dual_carriageways == 1 and (s.output_nodes, s.output_airways) == (6, 5)
    boulevard = G.edges[W, E]
    assert boulevard["name"] == "Bulevardi" and boulevard["oneway"] is False
    assert boulevard["length_m"] == pytest.approx(ground_m("epsg:3067", (0, 0), (300, 0)), rel=GROUND_RTOL)
    assert json.loads(boulevard["source_edges"]) == [["W1", "E1"], ["E2", "W2"]]  # read as a DiGraph (no parallel edges)
    # the 20 m links between the carriageways are inside the intersections now; the four arms 210 m
    assert s.self_loops_dropped == 4
    arms = sorted(ground_m("epsg:3067", (x, 0), (x, y)) for x in (0, 300) for y in (210, -210))
    assert sorted(d["length_m"] for _, _, d in G.edges(data=True))[:4] == pytest.approx(arms, rel=GROUND_RTOL)
    # with a merge tolerance under 20 m the ends are not linked, but the 20 m links are airways too
    # short for two intersections: contracted, so the carriageways end at one pair of nodes again
    linked_later = prepare(fixture("dual"), merge_tolerance_m=15.0)
    s2 = linked_later.summary
    assert (s2.dual_carriageways, s2.short_airways_contracted, s2.output_nodes, s2.output_airways) == (0, 2, 6, 5)
    # and with neither, they stay two airways 20 m apart
    apart = prepare(fixture("dual"), merge_tolerance_m=15.0, min_airway_m=0.0)
    assert (apart.summary.dual_carriageways, apart.summary.output_nodes, apart.summary.output_airways) == (0, 8, 8)


def test_coincident_bends_of_two_streets_become_one_node_not_a_zero_degree_fork():
    prepared = prepare(fixture("fork"))
    G = prepared.graph
    J = node_of(G, "J")
    fork = next(n for n in G[J] if G.nodes[n]["role"] == "junction" and json.loads(G.nodes[n]["source_nodes"]) == [])
    # the two bends (50, 0) and (50, 0.4) are one node at their mean; J-fork is one airway of both streets
    assert (G.nodes[fork]["x"], G.nodes[fork]["y"]) == pytest.approx((50.0, 0.2), abs=1e-12)
    assert G.edges[J, fork]["name"] == "Ylä; Ala" and G.edges[J, fork]["length_m"] == pytest.approx(math.hypot(50, 0.2))
    assert G.edges[fork, node_of(G, "P")]["length_m"] == pytest.approx(math.hypot(150, 99.8), rel=1e-12)
    assert (prepared.summary.points_merged, prepared.summary.output_nodes, prepared.summary.output_airways) == (1, 5, 4)
    net = build_network(G)
    fork_deg = math.degrees(math.atan2(99.8, 150) + math.atan2(100.2, 150))
    assert np.degrees(angle_pairs(net).theta).min() == pytest.approx(fork_deg, abs=1e-9)  # 67.4 degrees
    # without merging, the two first airways leave J 0.46 degrees apart
    raw = build_network(prepare(fixture("fork"), consolidate_tolerance_m=0.1).graph)
    assert np.degrees(angle_pairs(raw).theta).min() == pytest.approx(math.degrees(math.atan2(0.4, 50)), abs=1e-9)


def test_a_bend_never_makes_an_airway_too_short_for_two_intersections():
    prepared = prepare(fixture("short_bend"))
    G, s = prepared.graph, prepared.summary
    # the 10 m chamfer (100, 0) -> (108, 6): removing (100, 0) moves the line 5.547 m (its distance to
    # the chord (0, 0) -> (108, 6)), removing (108, 6) 7.526 m, so (100, 0) goes
    A, B = node_of(G, "A"), node_of(G, "B")
    bend = only_bend(G, A, B)
    assert (G.nodes[bend]["x"], G.nodes[bend]["y"]) == (108.0, 6.0)
    assert sorted(airway_lengths(prepared).values()) == pytest.approx([100.0, math.hypot(108, 6)])
    assert (s.bends_pruned, s.bends_split) == (1, 1)
    assert s.max_offset_m == pytest.approx(600 / math.hypot(108, 6), rel=1e-9)
    every = prepare(fixture("short_bend"), min_airway_m=0.0, consolidate_tolerance_m=0.0)  # (else the 10 m apart bends merge)
    assert sorted(airway_lengths(every).values()) == pytest.approx([10.0, 100.0, 100.0])


def test_prune_bends_contract_snap_and_merge_points_by_hand():
    c = np.array([[0, 0], [100, 0], [108, 6], [108, 106]], dtype=float)
    assert prune_bends(c, 36.3).tolist() == [[0, 0], [108, 6], [108, 106]]
    assert prune_bends(c, 0.0).tolist() == c.tolist()
    assert prune_bends(np.array([[0, 0], [10, 5], [20, 0]], dtype=float), 36.3).tolist() == [[0, 0], [20, 0]]
    # a street of four hubs 30 m apart, each with an arm 100 m north: shortest first, so 0-1 merge at
    # x = 15, then 15 -> 60 is 45 m (kept) and 2-3 merge at 75; the arms' ends are dead ends
    xy = np.array([[0, 0], [30, 0], [60, 0], [90, 0], [0, 100], [30, 100], [60, 100], [90, 100]], dtype=float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [0, 4], [1, 5], [2, 6], [3, 7]])
    labels, pos = contract_short_airways(xy, edges, 36.3)
    assert labels.tolist() == [0, 0, 1, 1, 2, 3, 4, 5]
    assert pos[:2].tolist() == [[15.0, 0.0], [75.0, 0.0]]
    # a 20 m dead end is not contracted (it is a stub's business)
    labels, _ = contract_short_airways(np.array([[0, 0], [20, 0], [0, 100], [-100, 0]], float), np.array([[0, 1], [0, 2], [0, 3]]), 36.3)
    assert labels.tolist() == [0, 1, 2, 3]
    # a node 5 m beside the middle of a foreign airway is snapped onto it; one near the airway's end is not
    xy = np.array([[0, 0], [100, 0], [50, 5], [3, 2], [50, 40]], dtype=float)
    node, airway, t = snap_points_to_airways(xy, np.array([[0, 1], [2, 4]]), 10.0)
    assert (node.tolist(), airway.tolist(), t.tolist()) == ([2], [0], [0.5])
    # two junctions 1 m apart stay apart (consolidation decides those); a bend 1 m off a junction merges
    assert merge_close_points(np.array([[0, 0], [1, 0]], float), np.array([False, False]), 5.0).tolist() == [0, 1]
    assert merge_close_points(np.array([[0, 0], [1, 0]], float), np.array([False, True]), 5.0).tolist() == [0, 0]


def _contract_by_reference(xy_m: np.ndarray, edges: np.ndarray, min_length_m: float):
    """`contract_short_airways` as first written: a heap entry per short airway at the merged node
    after every merge (d² at a hub of d), each entry taken with its length measured again; and
    whether an entry queued at a merge decided after its node had moved again (merged there, its
    length unchanged, or queued again for the other end, `_contract_by_reference`'s leftovers)."""
    n = len(xy_m)
    parent = np.arange(n)
    pos = np.array(xy_m, dtype=float).reshape(n, 2)
    weight = np.ones(n)
    adj: list[set] = [set() for _ in range(n)]
    for p, q in edges:
        if p != q:
            adj[p].add(int(q))
            adj[q].add(int(p))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = int(parent[x])
        return x

    def length(p: int, q: int) -> float:
        return float(np.hypot(*(pos[p] - pos[q])))

    heap = [(length(int(p), int(q)), int(p), int(q)) for p, q in edges if p != q and min_length_m > 0]
    heap = [h for h in heap if h[0] < min_length_m]
    heapq.heapify(heap)
    queued_at = {h: -1 for h in heap}  # the merge after which each entry was queued (-1: as given)
    moved = np.full(n, -1)
    merges, leftover = 0, False
    while heap:
        entry = heapq.heappop(heap)
        d, p, q = entry
        stale = queued_at.get(entry, -1) >= 0 and moved[find(p)] > queued_at[entry]
        p, q = find(p), find(q)
        if p == q or q not in adj[p]:
            continue
        if abs(length(p, q) - d) > 1e-9:
            leftover |= stale and moved[p] < moved[q] and length(p, q) < min_length_m
            heapq.heappush(heap, (length(p, q), p, q))
            continue
        if d >= min_length_m or len(adj[p]) < 2 or len(adj[q]) < 2:
            continue
        leftover |= stale
        merges += 1
        moved[p] = merges
        pos[p] = (weight[p] * pos[p] + weight[q] * pos[q]) / (weight[p] + weight[q])
        weight[p] += weight[q]
        parent[q] = p
        for w in adj[q]:
            adj[w].discard(q)
            if w != p:
                adj[w].add(p)
                adj[p].add(w)
        adj[p].discard(q)
        adj[q] = set()
        for w in adj[p]:
            if length(p, w) < min_length_m:
                heapq.heappush(heap, (length(p, w), p, w))
                queued_at.setdefault((length(p, w), p, w), merges)
    roots = np.array([find(i) for i in range(n)], dtype=np.int64)
    _, first, labels = np.unique(roots, return_index=True, return_inverse=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    labels = relabel[labels.ravel()]
    out = np.zeros((len(first), 2))
    out[labels] = pos[roots]
    return labels, out, leftover


def _short_airway_graph(rng: np.random.Generator, layout: str, n: int, step_m: float):
    """Nodes and airways with many airways shorter than 36.3 m: ``grid``, blocks of ``step_m`` on
    a grid, some junctions moved by whole metres (chains of short blocks, lengths that tie
    exactly); ``hub``, a hub of n spokes of ``step_m`` (evenly round it or not, on whole metres or
    not), each end forking into two longer airways joined in a ring; ``random``, whole-metre
    nodes and random airways; ``coincident``, as random with a third of the nodes copies of others.
    The nodes are numbered at random."""
    if layout == "grid":
        k = max(2, int(round(n ** 0.5)))
        xy = np.array([(i, j) for i in range(k) for j in range(k)], dtype=float) * step_m
        xy += rng.integers(-1, 2, xy.shape) * rng.choice([0.0, 1.0, 4.0])
        edges = [(i * k + j, i * k + j + 1) for i in range(k) for j in range(k - 1)]
        edges += [(i * k + j, (i + 1) * k + j) for i in range(k - 1) for j in range(k)]
    elif layout == "hub":
        a = 2 * np.pi * (np.arange(n) / n if rng.random() < 0.5 else rng.random(n))
        ends = step_m * np.column_stack([np.cos(a), np.sin(a)])
        ends = np.round(ends) if rng.random() < 0.5 else ends
        xy = np.vstack([[[0.0, 0.0]], ends, 4 * ends])
        edges = [(0, 1 + i) for i in range(n)] + [(1 + i, 1 + n + i) for i in range(n)]
        edges += [(1 + n + i, 1 + n + (i + 1) % n) for i in range(n)]
    else:
        xy = rng.integers(0, 8, (n, 2)).astype(float) * step_m / 4
        if layout == "coincident":
            xy[rng.random(n) < 1 / 3] = xy[rng.integers(0, n)]
        edges = rng.integers(0, n, (int(rng.integers(1, 3 * n)), 2)).tolist()
    perm = rng.permutation(len(xy))
    edges = np.argsort(perm)[np.array(edges, dtype=np.int64).reshape(-1, 2)]
    return xy[perm], edges


@settings(max_examples=250, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), layout=hst.sampled_from(["grid", "hub", "random", "coincident"]),
       n=hst.integers(2, 40), step_m=hst.sampled_from([5.0, 10.0, 20.0, 30.0]), sorted_pairs=hst.booleans(),
       min_length_m=hst.sampled_from([10.0, 25.0, 36.3]), tree=hst.sampled_from([(4, 2), (8, 3), (64, 16)]))
def test_contract_short_airways_equals_the_reference(seed, layout, n, step_m, sorted_pairs, min_length_m, tree):
    # the same groups and bit for bit the same positions (so the same merges in the same order:
    # each centroid is rounded in order) as the heap of every short airway after every merge, on
    # airways as prepare gives them (distinct pairs, smaller node first) or as they come; except
    # where the reference merged with (or queued again for the other end) an entry left from before
    # its node moved again, whose length ties exactly with today's (a third of these runs, mostly on
    # whole metres; 13 of 4,000 differ, all of them such runs). Nodes of more than 4 or 8 airways
    # (with 2 or 3 points a leaf) look for their nearest in a k-d tree, to test it on small graphs
    xy, edges = _short_airway_graph(np.random.default_rng(seed), layout, n, step_m)
    if sorted_pairs:
        edges = np.unique(np.sort(edges, axis=1), axis=0)
        edges = edges[edges[:, 0] != edges[:, 1]]
    with mock.patch.object(points, "TREE_DEGREE", tree[0]), mock.patch.object(points, "TREE_LEAF", tree[1]):
        labels, pos = contract_short_airways(xy, edges, min_length_m)
    want_labels, want_pos, leftover = _contract_by_reference(xy, edges, min_length_m)
    same = labels.tolist() == want_labels.tolist() and pos.tobytes() == want_pos.tobytes()
    assert same or leftover
    assert _short_between_junctions(edges, labels, pos, min_length_m) == 0  # in every run, the marked ones too


def _short_between_junctions(edges: np.ndarray, labels: np.ndarray, pos: np.ndarray, min_length_m: float) -> int:
    """Airways of the contracted graph shorter than ``min_length_m`` whose two ends each have two
    airways or more (what `contract_short_airways` must leave none of; dead ends are `clip_stubs`')."""
    e = labels[np.asarray(edges, dtype=np.int64).reshape(-1, 2)]
    e = np.unique(np.sort(e[e[:, 0] != e[:, 1]], axis=1), axis=0)
    degree = np.bincount(e.ravel(), minlength=len(pos))
    short = np.hypot(*(pos[e[:, 0]] - pos[e[:, 1]]).T) < min_length_m
    return int(np.sum(short & (degree[e[:, 0]] >= 2) & (degree[e[:, 1]] >= 2)))


@settings(max_examples=200, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), layout=hst.sampled_from(["grid", "hub", "random", "coincident"]),
       n=hst.integers(2, 60), step_m=hst.sampled_from([5.0, 10.0, 20.0, 30.0]),
       min_length_m=hst.sampled_from([10.0, 25.0, 36.3]), tree=hst.sampled_from([(4, 2), (4, 8), (8, 3)]))
def test_contract_short_airways_nearest_by_tree_equals_a_scan(seed, layout, n, step_m, min_length_m, tree):
    # the nearest short airway of a node of many airways found in its k-d tree (here from 5 or 9
    # airways on, 2 to 8 points a leaf) is the one a pass over all its airways finds: the same
    # groups, bit for bit the same positions
    xy, edges = _short_airway_graph(np.random.default_rng(seed), layout, n, step_m)
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    edges = edges[edges[:, 0] != edges[:, 1]]
    with mock.patch.object(points, "TREE_DEGREE", tree[0]), mock.patch.object(points, "TREE_LEAF", tree[1]):
        labels, pos = contract_short_airways(xy, edges, min_length_m)
    with mock.patch.object(points, "TREE_DEGREE", len(xy) + 1):
        want_labels, want_pos = contract_short_airways(xy, edges, min_length_m)
    assert labels.tolist() == want_labels.tolist()
    assert pos.tobytes() == want_pos.tobytes()


def _snap_by_brute_force(xy: np.ndarray, edges: np.ndarray, tol: float):
    """Every (node, airway) pair measured: a node's projection on a foreign airway farther than
    ``tol`` from both ends and at most ``tol`` from the node; the nearest, lowest airway among ties."""
    p, d = xy[edges[:, 0]][None], (xy[edges[:, 1]] - xy[edges[:, 0]])[None]
    length = np.linalg.norm(d, axis=2)
    t = np.einsum("ijk,ijk->ij", xy[:, None] - p, d) / np.maximum(length, 1e-6) ** 2
    dist = np.linalg.norm(xy[:, None] - (p + t[..., None] * d), axis=2)
    node_ids = np.arange(len(xy))[:, None]
    ok = (edges[None, :, 0] != node_ids) & (edges[None, :, 1] != node_ids)
    ok &= (t * length > tol) & ((1 - t) * length > tol) & (dist <= tol)
    rows = []
    for n in range(len(xy)):
        cand = np.flatnonzero(ok[n])
        if len(cand):
            best = cand[np.lexsort((cand, dist[n, cand]))[0]]
            rows.append((n, int(best), float(t[n, best])))
    return [r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows]


@settings(max_examples=200, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), n=hst.integers(2, 60), m=hst.integers(1, 80), grid=hst.booleans(),
       span=hst.sampled_from([20.0, 100.0, 400.0]), tol=hst.sampled_from([0.5, 3.0, 10.0, 16.65]),
       star=hst.booleans(), blocks=hst.sampled_from([points.SNAP_BLOCK_MEMBERS, 0, 3]))
def test_snap_points_to_airways_equals_measuring_every_pair(seed, n, m, grid, span, tol, star, blocks):
    # random nodes (on a 1 m grid, so that nodes lie on airways and distances tie, or anywhere) and
    # airways between them, or a star: every airway from node 0, its ranges of more than 0 or 3
    # airways taken from the blocks of the star's tree
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-span, span, (n, 2))
    if grid:
        xy = np.round(xy / 5.0) * 5.0
    a = np.zeros(m, dtype=np.int64) if star else rng.integers(0, n, m)
    b = rng.integers(1, n, m) if star else rng.integers(0, n, m)
    edges = np.unique(np.sort(np.column_stack([a, b])[a != b], axis=1), axis=0)
    if not len(edges):
        return
    with mock.patch.object(points, "SNAP_BLOCK_MEMBERS", blocks):
        node, airway, t = snap_points_to_airways(xy, edges, tol)
    want_node, want_airway, want_t = _snap_by_brute_force(xy, edges, tol)
    assert node.tolist() == want_node
    assert airway.tolist() == want_airway
    assert t.tolist() == want_t


@settings(max_examples=60, deadline=None)
@given(seed=hst.integers(0, 2**32 - 1), k=hst.integers(65, 160), heading=hst.floats(-math.pi, math.pi),
       spacing=hst.sampled_from([0.0, 0.5, 1.0, 3.7]), tol=hst.sampled_from([3.0, 16.65]),
       origin=hst.sampled_from([0.0, 385000.0]))
def test_snap_points_to_airways_equals_measuring_every_pair_on_many_ties(seed, k, heading, spacing, tol, origin):
    # k airways from one hub along one ray (collinear and overlapping; spacing 0: exact copies, to
    # distinct airports at one place), in random order and orientation, and nodes on the ray and
    # just beside it: each node lies on dozens of airways at distances that tie exactly (or differ
    # by rounding, off the axes), the case where the search goes by airway index
    rng = np.random.default_rng(seed)
    u = np.array([math.cos(heading), math.sin(heading)])
    reach = 100.0 + spacing * np.arange(k) + (rng.uniform(0, 300, k) if spacing == 0.0 else 0.0)
    free = rng.uniform(0, reach.max() + 20, 40)
    offset = np.r_[np.zeros(30), rng.uniform(-0.3, 0.3, 10)]
    xy = np.vstack([[0.0, 0.0], reach[:, None] * u, free[:, None] * u + offset[:, None] * u[::-1] * [-1, 1]]) + origin
    edges = np.column_stack([np.zeros(k, dtype=np.int64), np.arange(1, k + 1)])[rng.permutation(k)]
    flip = rng.random(k) < 0.5
    edges[flip] = edges[flip, ::-1]
    node, airway, t = snap_points_to_airways(xy, edges, tol)
    want_node, want_airway, want_t = _snap_by_brute_force(xy, edges, tol)
    assert node.tolist() == want_node
    assert airway.tolist() == want_airway
    assert t.tolist() == want_t


def test_snap_points_to_airways_at_a_hub_and_on_coincident_airways():
    # a hub of 400 airways: 200 of 400 m at headings 0.9 i degrees, 200 of 230 m at 0.9 i + 0.3;
    # each short one's airport lies 230 sin(0.3 deg) = 1.2 m from the long airway i (2.4 m from
    # i + 1, and inside the middle of both) and snaps onto it; a long one's airport projects past
    # the middle (400 cos(0.9 deg) = 399.95 > 400 - 16.65) of every other airway
    angle = np.radians(np.r_[np.arange(200) * 0.9, np.arange(200) * 0.9 + 0.3])
    length = np.r_[np.full(200, 400.0), np.full(200, 230.0)]
    xy = np.vstack([[0.0, 0.0], np.column_stack([length * np.cos(angle), length * np.sin(angle)])])
    edges = np.column_stack([np.zeros(400, dtype=np.int64), np.arange(1, 401)])
    node, airway, t = snap_points_to_airways(xy, edges, 16.65)
    assert node.tolist() == list(range(201, 401))
    assert airway.tolist() == list(range(200))
    assert np.allclose(t, 230.0 * math.cos(math.radians(0.3)) / 400.0)
    # 100 coincident airways from node 0 along the x axis to nodes 0.5 m apart: node i (at
    # 99.5 + 0.5 i) lies on airway j - 1 (to node j), in its middle when 0.5 (j - i) > 16.65
    line = np.column_stack([np.r_[0.0, 100.0 + 0.5 * np.arange(100)], np.zeros(101)])
    node, airway, _ = snap_points_to_airways(line, np.column_stack([np.zeros(100, dtype=np.int64), np.arange(1, 101)]), 16.65)
    assert node.tolist() == list(range(1, 67))
    assert all(j + 1 >= i + 34 for i, j in zip(node, airway))


# --------------------------------------------------------------------------- readers
def test_parse_value_reads_osmnx_text():
    assert parse_value("[30568275, 36729015]") == [30568275, 36729015]
    assert parse_value("['30', '40']") == ["30", "40"]
    assert parse_value("[False, True]") == [False, True]
    assert parse_value("True") is True
    assert parse_value("Bulevardi") == "Bulevardi"
    assert parse_value("[__import__('os')]") == "[__import__('os')]"  # never evaluated


def test_in_memory_typed_osmnx_graph_with_shapely_geometry_and_lonlat_nodes():
    G = nx.MultiDiGraph()
    G.add_node(1, lon=24.94, lat=60.17)
    G.add_node(2, lon=24.945, lat=60.172)
    G.add_edge(1, 2, 0, osmid=[1, 2], geometry=shapely.LineString([(24.94, 60.17), (24.945, 60.17), (24.945, 60.172)]))
    prepared = prepare(G)
    assert prepared.summary.crs == "EPSG:4326" and any("lon/lat" in w for w in prepared.warnings)
    H = prepared.graph
    one = node_of(H, "1")
    bend = only_bend(H, one, node_of(H, "2"))
    assert H.edges[one, bend]["length_m"] == pytest.approx(GEOD.inv(24.94, 60.17, 24.945, 60.17)[2], rel=1e-6)
    assert json.loads(H.edges[one, bend]["osmid"]) == [1, 2]
    build_network(prepared.graph)


def test_every_input_problem_is_reported_at_once():
    G = nx.MultiDiGraph(crs="EPSG:4326")
    G.add_node("a", x="24.9", y="60.1")
    G.add_node("b", x="east", y="60.1")
    G.add_node("c")
    G.add_edge("a", "b", geometry="LINESTRING (24.9 60.1, oops)")
    G.add_edge("a", "c")
    with pytest.raises(InputError) as info:
        prepare(G)
    text = str(info.value)
    assert "node 'b'" in text and "node 'c'" in text
    with pytest.raises(InputError, match="not a CRS"):
        prepare(G, crs="EPSG:999999")
    G.nodes["b"]["x"] = "24.91"
    G.nodes["c"].update(x="24.92", y="60.1")
    with pytest.raises(InputError, match="not WKT"):
        prepare(G)
    with pytest.raises(InputError, match="simplify_tolerance_m"):
        prepare(G, simplify_tolerance_m=-1)


def test_ids_are_short_ordered_west_to_east_and_keep_the_street_ids_and_node_z_is_flattened():
    G = nx.Graph()
    G.add_node("n2", x=-300.0, y=0.0, z=5.0)  # an input node already called like an output node
    G.add_node("a", x=0.0, y=0.0, z=0.0)
    G.add_node("b", x=3.0, y=0.0, z=0.0)  # within the consolidation tolerance of a: one intersection
    G.add_node("c", x=200.0, y=0.0, z=0.0)
    G.add_node("d", x=100.0, y=400.0)
    G.add_edge("n2", "a", name="Länsikatu")
    G.add_edge("a", "b")
    G.add_edge("b", "c", name="Itäkatu", geometry="LINESTRING (3 0, 100 50, 200 0)")
    G.add_edge("c", "d", name="Pohjoiskatu")
    prepared = prepare(G)
    H = prepared.graph
    # west to east: the input's n2 at x = -300, a+b at 1.5, the bend at 100 (south of d), d, c at 200
    assert sorted(H) == ["n1", "n2", "n3", "n4", "n5"]
    assert [json.loads(H.nodes[n]["source_nodes"]) for n in ("n1", "n2", "n3", "n4", "n5")] == [["n2"], ["a", "b"], [], ["d"], ["c"]]
    assert H.nodes["n3"]["role"] == "bend" and (H.nodes["n3"]["x"], H.nodes["n3"]["y"]) == (100.0, 50.0)
    assert H.nodes["n5"]["streets"] == "Itäkatu; Pohjoiskatu"
    ids = {d["id"]: (u, v) for u, v, d in H.edges(data=True)}
    assert ids == {"a1": ("n1", "n2"), "a2": ("n2", "n3"), "a3": ("n3", "n5"), "a4": ("n4", "n5")}
    assert H.edges["n1", "n2"]["name"] == "Länsikatu" and json.loads(H.edges["n4", "n5"]["source_edges"]) == [["c", "d"]]
    assert list(prepare(G).graph.edges(data="id")) == list(H.edges(data="id"))  # the same input, the same ids
    assert any("altitude" in w for w in prepared.warnings)
    net = build_network(H)
    assert net.n_airways == 4 and np.all(net.xyz[:, 2] == 0.0)


def test_no_crs_degree_like_values_warn():
    G = nx.Graph()
    G.add_node("a", x=24.9401234, y=60.1701234)
    G.add_node("b", x=24.9501234, y=60.1701234)
    G.add_edge("a", "b")
    with pytest.raises(InputError, match="nothing is left.*look like longitude/latitude.*--crs EPSG:4326"):
        prepare(G)  # read as metres, the 0.01-degree street is shorter than any tolerance: no airway is left


@pytest.mark.parametrize("every_s, said", [(0.0, 3), (1e9, 0)])
def test_prepare_says_each_stage_once_one_is_due(monkeypatch, caplog, every_s, said):
    """With `skydesign.progress.EVERY_S` at 0 each of the three stages after the read is said, in order;
    with it far off none is (a run of a second says nothing)."""
    from skydesign import progress

    monkeypatch.setattr(progress, "EVERY_S", every_s)
    G = nx.Graph()
    for k in range(4):
        G.add_node(str(k), x=300.0 * k, y=0.0)
        if k:
            G.add_edge(str(k - 1), str(k))
    with caplog.at_level("INFO", logger="skydesign"):
        prepare(G, crs="EPSG:3067")
    stages = [r.getMessage() for r in caplog.records if r.getMessage().startswith("prepare: ")]
    assert [m.split(" (")[0] for m in stages] == [
        "prepare: the street chains: junctions consolidated, parallel edges merged, stubs clipped",
        "prepare: the airway pieces: bends split, close points and twice-made airways merged",
        "prepare: the airway graph"][:said]


@pytest.mark.parametrize("nodes", [0, 2])
def test_a_graph_without_edges_is_said_to_have_none(nodes):
    """An empty extract: the message says there is no street, not to check the crs or the tolerances."""
    G = nx.Graph()
    for k in range(nodes):
        G.add_node(str(k), x=100.0 * k, y=0.0)
    with pytest.raises(InputError) as err:
        prepare(G, crs="EPSG:3067")
    assert err.value.problems == [f"<graph> has no edges ({nodes} node(s)): a street graph needs at least one street "
                                  "between two nodes; is it the whole file, or an empty extract?"]


# --------------------------------------------------------------------------- writing
def test_write_prepared_round_trips_and_never_overwrites_its_input(tmp_path):
    src = tmp_path / "city.graphml"
    src.write_bytes((FIXTURES / "streets_osmnx_lonlat.graphml").read_bytes())
    prepared = prepare(read_graph(src))
    out = tmp_path / "city.prepared.graphml"
    write_prepared(out, prepared)
    back = read_graph(out)
    net = build_network(back)
    assert (net.n_nodes, net.n_airways) == (5, 6)
    assert back.graph.graph["crs"] == "epsg:4326"
    assert back.graph.graph["prepared_sha256"] == prepared.sha256
    ends = node_of(back.graph, "101"), node_of(back.graph, "103")
    assert json.loads(back.graph.edges[ends]["source_edges"]) == [["101", "103", 0]]
    # the settings that made it are recorded for size's advice
    assert back.graph.graph["consolidate_tolerance_m"] == pytest.approx(prepared.summary.consolidate_tolerance_m)
    assert back.graph.graph["prepared_r_AW"] == 9.0
    with pytest.raises(InputError, match="never overwrites"):
        write_prepared(src, prepared)


# --------------------------------------------------------------------------- Helsinki
@pytest.fixture(scope="module")
def helsinki():
    if not HELSINKI.exists():
        pytest.skip(f"{HELSINKI} not present")
    return read_graph(HELSINKI)


def test_helsinki_prepares_into_a_valid_airway_network(helsinki):
    # As read, the city is refused: two pairs of parallel directed edges (256669737->1371750104,
    # 1371624299->1371624312, keys 0 and 1) are duplicate airways to build_network.
    with pytest.raises(InputError, match="appears more than once"):
        build_network(helsinki)
    prepared = prepare(helsinki)
    s = prepared.summary
    net = build_network(prepared.graph)  # no duplicate, zero-length or sloped airway
    assert (s.input_nodes, s.input_edges) == (152, 291)
    assert (net.n_nodes, net.n_airways) == (s.output_nodes, s.output_airways)
    G = prepared.graph
    # prepare makes no failure of its own: no two nodes within 0.5 m (a 0-degree fork) ...
    xy = net.xyz[:, :2]
    i, j = shapely.STRtree(shapely.points(xy)).query(shapely.points(xy), predicate="dwithin", distance=0.5)
    assert np.all(i == j)
    # ... and no airway between two non-terminal nodes shorter than two least intersections plus r_a,
    # no dead end shorter than a stub that holds its two intersections
    least = least_lengths(Params())
    inner = (net.degree[net.edges[:, 0]] > 1) & (net.degree[net.edges[:, 1]] > 1)
    assert net.length_m[inner].min() >= least.airway_m
    assert net.length_m.min() >= least.stub_m
    # every airway's length is the geodesic distance between its written lon/lat ends
    geod = np.array([geod_m(G, *net.airway_ids(e)) for e in range(net.n_airways)])
    np.testing.assert_allclose(net.length_m, geod, rtol=2e-5)
    assert net.length_m.min() == pytest.approx(s.min_airway_length_m, rel=1e-6)
    # every street edge on an airway is one of the city's, each on one airway's list at most once
    on_airways = [tuple(r) for _, _, d in G.edges(data=True) for r in json.loads(d["source_edges"])]
    assert set(on_airways) <= {(str(u), str(v), k) for u, v, k in helsinki.graph.edges(keys=True)}
    # the airways lie on the streets: every bend node is a vertex of its street's geometry
    for n, d in G.nodes(data=True):
        if d["role"] == "bend":
            u, v, k = json.loads(d["source_edges"])[0]
            street = shapely.from_wkt(helsinki.graph.edges[u, v, k]["geometry"])
            assert shapely.distance(street, shapely.Point(d["x"], d["y"])) < 1e-9
    # the names of the streets are kept: Mannerheimintie runs through the centre
    assert any("Mannerheimintie" in d.get("name", "") for _, _, d in G.edges(data=True))


def test_helsinki_prepare_is_fast_and_written_file_builds(helsinki, tmp_path):
    prepared = prepare(helsinki)
    assert prepared.summary.elapsed_s < 2.0
    out = tmp_path / "helsinki.prepared.graphml"
    write_prepared(out, prepared)
    net = build_network(read_graph(out))
    assert (net.n_nodes, net.n_airways) == (prepared.summary.output_nodes, prepared.summary.output_airways)
    assert net.crs == "epsg:4326"


# --------------------------------------------------------------------------- command line
def test_cli_prepare_derives_its_tolerances_from_the_parameter_flags_and_writes_json(tmp_path):
    from click.testing import CliRunner

    from skydesign.cli import main

    out, js = tmp_path / "utm.airways.graphml", tmp_path / "prepare.json"
    src = str(FIXTURES / "streets_osmnx_utm.graphml")
    done = CliRunner().invoke(main, ["prepare", src, "-o", str(out), "--r-aw", "4", "--min-stub", "10", "--json", str(js), "-q"])
    assert done.exit_code == 0, done.output
    data = json.loads(js.read_text())
    w, D = 4 + 1.5, math.hypot(9, 8 + 3)  # r_AW = 4, r_a = 3, h_AW = 9
    r_IT = math.hypot(w, (3 + D) / 2)
    assert data["summary"]["consolidate_tolerance_m"] == pytest.approx(r_IT, rel=1e-9)
    assert (data["summary"]["min_stub_m"], data["parameters"]["r_AW"]) == (10.0, 4.0)
    assert read_graph(out).graph.graph["min_airway_m"] == pytest.approx(2 * r_IT + 3, rel=1e-9)
    bad = CliRunner().invoke(main, ["prepare", src, "-o", str(tmp_path / "x.graphml"), "--min-airway", "-1"])
    assert bad.exit_code == 2 and "min_airway_m = -1.0" in bad.output
    assert not (tmp_path / "x.graphml").exists()


def _prune_bends_by_rescan(coords_m, min_length_m):
    """The rule of `prune_bends` written the plain way: rescan every piece after each removal."""
    import itertools
    import math

    from skydesign.prepare.bends import _offset_of

    pts = [tuple(map(float, p)) for p in coords_m]
    while len(pts) > 2:
        seg = [math.dist(p, q) for p, q in itertools.pairwise(pts)]
        s = min(range(len(seg)), key=seg.__getitem__)
        if seg[s] >= min_length_m:
            break
        cands = [i for i in (s, s + 1) if 0 < i < len(pts) - 1]
        del pts[min(cands, key=lambda i: _offset_of(pts[i - 1], pts[i], pts[i + 1]))]
    return np.array(pts)


def test_prune_bends_keeps_the_vertices_a_plain_rescan_keeps():
    from skydesign.prepare import prune_bends

    rng = np.random.default_rng(7)
    for trial in range(400):
        c = np.cumsum(rng.normal(size=(int(rng.integers(3, 40)), 2)) * rng.uniform(1, 30), axis=0)
        if trial % 4 == 0:
            c = np.round(c)  # equal pieces: the first along the chain goes first
        m = float(rng.uniform(0, 60))
        assert np.array_equal(prune_bends(c, m), _prune_bends_by_rescan(c, m)), trial
