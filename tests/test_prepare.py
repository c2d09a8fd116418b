"""skydesign.prepare: street graphs (OSMnx, BlueSky; every format variant) to straight airways.

Expected numbers are derived independently of the code under test: grid distances by hand in
projected fixtures, pyproj.Geod geodesic distances for lon/lat, the centroid of a symmetric cluster
by hand. The fixtures are written by tests/fixtures/make_street_fixtures.py (their docstrings
describe each street).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from pyproj import Geod

from skydesign.errors import InputError
from skydesign.io import read_graph
from skydesign.network import build_network
from skydesign.prepare import (
    clip_stubs,
    consolidate_labels,
    merge_parallel,
    parse_value,
    prepare,
    write_prepared,
)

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


def only_bend(G, chain: str) -> str:
    bends = [n for n in G if n.startswith(chain + "#")]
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
    bend = only_bend(G, "1~2")
    assert (G.nodes[bend]["x"], G.nodes[bend]["y"]) == (385120.0, 6672000.0)
    lengths = airway_lengths(prepared)
    assert lengths[frozenset(("1", bend))] == pytest.approx(120.0, abs=1e-9)
    assert lengths[frozenset((bend, "2"))] == pytest.approx(80.0, abs=1e-9)
    # the wiggly arm stays within 0.5 m of its chord: one straight airway of 200 m, 3 vertices gone
    assert lengths[frozenset(("1", "3"))] == pytest.approx(200.0, abs=1e-9)
    assert prepared.summary.vertices_simplified == 3
    assert prepared.summary.bends_split == 1
    assert prepared.summary.reciprocal_merged == 3
    # with a tolerance below the wiggle, its vertices stay
    assert prepare(fixture("osmnx_utm"), simplify_tolerance_m=0.2).summary.bends_split == 4


def test_lonlat_bend_lengths_are_geodesic_distances_and_the_bend_is_square():
    prepared = prepare(fixture("osmnx_lonlat"))
    G = prepared.graph
    bend = only_bend(G, "101~102")
    assert (G.nodes[bend]["x"], G.nodes[bend]["y"]) == pytest.approx((24.942, 60.17), abs=1e-12)
    lengths = airway_lengths(prepared)
    for a, b in (("101", bend), (bend, "102"), ("101", "103"), ("102", "103")):
        assert lengths[frozenset((a, b))] == pytest.approx(geod_m(G, a, b), rel=1e-6)
    # the input `length` (999) is not used
    assert lengths[frozenset(("101", bend))] + lengths[frozenset((bend, "102"))] == pytest.approx(222.44, abs=0.05)
    net = build_network(prepared.graph)
    i = net.index[bend]
    pair = np.flatnonzero(net.node_pairs.node == i)
    assert math.degrees(net.node_pairs.theta[pair[0]]) == pytest.approx(90.0, abs=0.05)


def test_bluesky_digraph_text_lonlat_and_geometry_stored_backwards():
    prepared = prepare(fixture("bluesky"))
    G = prepared.graph
    s = prepared.summary
    assert (s.reciprocal_merged, s.bends_split, s.parallel_kept) == (1, 1, 0)
    bend = only_bend(G, "N1~N2")
    assert G.nodes[bend]["y"] == pytest.approx(round(52.0100 - 60 / 111_250, 7), abs=1e-9)  # WKT has 7 decimals
    lengths = airway_lengths(prepared)
    for a, b in (("N1", bend), (bend, "N2"), ("N2", "N3"), ("N3", "N1")):
        assert lengths[frozenset((a, b))] == pytest.approx(geod_m(G, a, b), rel=1e-6)
    assert json.loads(G.edges["N1", bend]["source_edges"]) == [["N1", "N2"], ["N2", "N1"]]
    assert G.edges["N2", "N3"]["oneway"] is True and G.edges["N2", "N3"]["oneway_from"] == "N2"


# --------------------------------------------------------------------------- parallel edges
def test_parallel_edges_merge_within_tolerance_and_stay_distinct_beyond():
    prepared = prepare(fixture("osmnx_lonlat"))
    G = prepared.graph
    s = prepared.summary
    # B->C key 2 runs 1 m beside key 0: merged; key 1 detours 40 m north: its own chain with a bend
    assert (s.reciprocal_merged, s.parallel_merged, s.parallel_kept) == (1, 1, 1)
    assert json.loads(G.edges["102", "103"]["source_edges"]) == [["102", "103", 0], ["102", "103", 2]]
    detour = only_bend(G, "102~103/1")
    assert json.loads(G.edges["102", detour]["source_edges"]) == [["102", "103", 1]]
    assert json.loads(G.edges["102", detour]["osmid"]) == [5005, 5006]
    # centre lines are compared after simplification: with 2 m, key 2's 1 m offset is straightened
    # away whatever the merge tolerance; with both at 0.5 m it stays a chain of its own
    tight = prepare(fixture("osmnx_lonlat"), simplify_tolerance_m=0.5, merge_tolerance_m=0.5)
    assert (tight.summary.parallel_merged, tight.summary.parallel_kept, tight.summary.bends_split) == (0, 2, 4)
    assert build_network(tight.graph).n_airways == 6 + 3  # three distinct chains B-C, no duplicate airway


def test_merge_parallel_compares_only_edges_of_one_pair():
    line = shapely.linestrings([[0, 0], [100, 0]])
    near = shapely.linestrings([[0, 0], [50, 1], [100, 0]])
    far = shapely.linestrings([[0, 0], [50, 30], [100, 0]])
    other = shapely.linestrings([[0, 0], [100, 0]])  # same shape, different pair
    rep = merge_parallel(np.array([line, far, near, other]), np.array([0, 0, 0, 5]), np.array([1, 1, 1, 6]), 2.0)
    assert rep.tolist() == [0, 1, 0, 3]


# --------------------------------------------------------------------------- consolidation, stubs, loops
def test_three_node_cluster_becomes_one_node_at_its_centroid():
    prepared = prepare(fixture("typed_local"))
    G = prepared.graph
    assert "T1+T2+T3" in G
    node = G.nodes["T1+T2+T3"]
    # equilateral triangle centred at (500, 500): the centroid of the union of the three buffers is
    # the triangle's centre up to the buffers' polygon approximation
    assert (node["x"], node["y"]) == pytest.approx((500.0, 500.0), abs=1e-3)
    assert json.loads(node["source_nodes"]) == ["T1", "T2", "T3"]
    r_m = 6.0 / math.sqrt(3.0)
    for end in ("E1", "E2", "E3"):
        assert G.edges["T1+T2+T3", end]["length_m"] == pytest.approx(150.0 + r_m, abs=1e-3)
    s = prepared.summary
    assert (s.clusters_consolidated, s.nodes_consolidated) == (1, 2)
    assert s.self_loops_dropped == 4  # the three ring streets inside the cluster and the loop road at E2
    assert any("E2-E2" in w for w in prepared.warnings)
    assert (s.stubs_clipped, s.stub_length_clipped_m) == (1, pytest.approx(15.0))
    assert "S1" not in G and G.degree("E1") == 1


def test_feet_crs_tolerances_are_metres():
    prepared = prepare(fixture("feet"))
    G = prepared.graph
    s = prepared.summary
    # H and H2 are 20 ft = 6.1 m apart: one intersection (not if 10 were read as feet)
    assert "H+H2" in G and (G.nodes["H+H2"]["x"], G.nodes["H+H2"]["y"]) == pytest.approx((988000.0, 210010.0), abs=1e-6)
    # the 50 ft = 15.2 m dead end E-S is a stub under 20 m (not if 20 were read as feet)
    assert "S" not in G and (s.stubs_clipped, s.stub_length_clipped_m) == (1, pytest.approx(50 * FT_US_M))
    bend = only_bend(G, "H+H2~E")
    lengths = airway_lengths(prepared)
    assert lengths[frozenset(("H+H2", bend))] == pytest.approx(math.hypot(1000, 10) * FT_US_M, rel=1e-12)
    assert lengths[frozenset((bend, "E"))] == pytest.approx(500 * FT_US_M, rel=1e-12)
    assert lengths[frozenset(("H+H2", "W"))] == pytest.approx(math.hypot(1200, 10) * FT_US_M, rel=1e-12)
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
    bend = only_bend(prepared.graph, "1~2")
    assert prepared.graph.edges["1", bend]["length_m"] == pytest.approx(GEOD.inv(24.94, 60.17, 24.945, 60.17)[2], rel=1e-6)
    assert json.loads(prepared.graph.edges["1", bend]["osmid"]) == [1, 2]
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


def test_ids_never_collide_and_node_z_is_flattened_with_a_warning():
    G = nx.Graph()
    G.add_node("a", x=0.0, y=0.0, z=5.0)
    G.add_node("b", x=3.0, y=0.0, z=0.0)  # within 10 m of a: the intersection "a+b"
    G.add_node("a+b", x=200.0, y=0.0, z=0.0)  # an input node already called so
    G.add_node("a+b'~a+b#1", x=100.0, y=300.0)  # ... and one called as the bend of a+b'~a+b
    G.add_node("c", x=100.0, y=400.0)
    G.add_edge("a", "a+b", geometry="LINESTRING (0 0, 100 50, 200 0)")
    G.add_edge("a+b'~a+b#1", "c")
    G.add_edge("a", "b")
    prepared = prepare(G)
    H = prepared.graph
    assert {"a+b", "a+b'", "a+b'~a+b#1", "a+b'~a+b#1'"} == set(H) - {"c"}
    assert H.nodes["a+b'~a+b#1'"]["role"] == "bend" and H.nodes["a+b'~a+b#1"]["y"] == 300.0
    assert any("altitude" in w for w in prepared.warnings)
    net = build_network(H)
    assert net.n_airways == 3 and np.all(net.xyz[:, 2] == 0.0)


def test_no_crs_degree_like_values_warn():
    G = nx.Graph()
    G.add_node("a", x=24.9401234, y=60.1701234)
    G.add_node("b", x=24.9501234, y=60.1701234)
    G.add_edge("a", "b")
    prepared = prepare(G)
    assert any("--crs EPSG:4326" in w for w in prepared.warnings)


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
    assert json.loads(back.graph.edges["101", "103"]["source_edges"]) == [["101", "103", 0]]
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
    # Measured with the defaults (simplify 2 m, consolidate 10 m, stubs 20 m), and checked by reading
    # the output: 152 nodes / 291 directed edges. 14 junction nodes fold into 11 intersections (one
    # of 6 nodes) and the 18 edges inside them drop as self-loops. 74 reciprocal merges: the 77
    # two-way pairs less those that became self-loops, plus the two one-way carriageways of
    # Pitkäsilta, which now join the same two intersections 1371624190+1371624191 and
    # 1371624233+1371624234. 1 parallel merge: two one-way edges (Mannerheimintie, Bulevardi) from
    # two nodes of the cluster 246630384+434149261 to 913255820. 3 parallel chains kept: the file's
    # own pairs (Arkadiankatu beside Mannerheimintie, 256669737->1371750104; Saariniemenkatu beside
    # Paasivuorenkatu, 1371624299->1371624312), whose centre lines are more than 10 m apart, and one
    # pair made by consolidation. 127 bends remain after simplification. 8 chains (13 directed
    # edges) are clipped as stubs under 20 m: street ends cut by the extract's boundary.
    assert (s.input_nodes, s.input_edges) == (152, 291)
    assert (s.clusters_consolidated, s.nodes_consolidated, s.self_loops_dropped) == (11, 14, 18)
    assert (s.reciprocal_merged, s.parallel_merged, s.parallel_kept) == (74, 1, 3)
    assert (s.bends_split, s.stubs_clipped) == (127, 8)
    assert (net.n_nodes, net.n_airways) == (257, 317)
    assert (s.output_nodes, s.output_airways) == (257, 317)
    assert net.summary()["connections"] == 127 + sum(1 for n, d in prepared.graph.nodes(data=True) if d["role"] == "junction" and prepared.graph.degree(n) == 2)
    # every airway's length is the geodesic distance between its written lon/lat ends
    G = prepared.graph
    geod = np.array([geod_m(G, *net.airway_ids(e)) for e in range(net.n_airways)])
    np.testing.assert_allclose(net.length_m, geod, rtol=2e-5)
    assert net.length_m.min() == pytest.approx(s.min_airway_length_m, rel=1e-6)
    # every street edge is accounted for: on an airway, inside an intersection, or a clipped stub
    on_airways = {tuple(r) for _, _, d in G.edges(data=True) for r in json.loads(d["source_edges"])}
    assert len(on_airways) == 291 - 18 - 13
    # the airways lie on the streets: every bend node is a vertex of its street's geometry
    for n, d in G.nodes(data=True):
        if d["role"] == "bend":
            u, v, k = json.loads(d["source_edges"])[0]
            street = shapely.from_wkt(helsinki.graph.edges[u, v, k]["geometry"])
            assert shapely.distance(street, shapely.Point(d["x"], d["y"])) < 1e-9


def test_helsinki_prepare_is_fast_and_written_file_builds(helsinki, tmp_path):
    prepared = prepare(helsinki)
    assert prepared.summary.elapsed_s < 2.0
    out = tmp_path / "helsinki.prepared.graphml"
    write_prepared(out, prepared)
    net = build_network(read_graph(out))
    assert (net.n_nodes, net.n_airways) == (257, 317)
    assert net.crs == "epsg:4326"
