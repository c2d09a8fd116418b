"""skydesign design: from streets to a certified network (tiny hand-built street graphs).

Every design is judged by the independent soundness oracle (tests/oracle.py), its airways are
measured against the streets with shapely, its coverage recounted with shapely, and bad input exits 2.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from scipy.sparse import csr_matrix

import oracle
from conftest import cli

from skydesign.errors import InputError
from skydesign import progress as progress_module
from skydesign.params import Params
from skydesign.plan.conflicts import Conflict, ConflictRows
from skydesign.plan import design as plan_design
from skydesign.plan.coverage import chain_coverage
from skydesign.plan.design import DesignSettings, design_network
from skydesign.plan.select import Problem, greedy, milp_select
from skydesign.plan.streets import Vertiport, read_streets

PAPER = Params(r_a=3.0, r_AW=9.0, h_AW=9.0)


def grid_streets(nx_=4, ny=4, block_m=200.0, origin=(0.0, 0.0), prefix="", wiggle_m=0.0) -> nx.Graph:
    """A grid of straight streets (local metres); with ``wiggle_m`` every horizontal block gets a bend
    of that offset at its middle (a winding street)."""
    G = nx.Graph()
    for i in range(nx_):
        for j in range(ny):
            G.add_node(f"{prefix}{i}_{j}", x=origin[0] + i * block_m, y=origin[1] + j * block_m)
    for i in range(nx_):
        for j in range(ny):
            if i + 1 < nx_:
                a, b = f"{prefix}{i}_{j}", f"{prefix}{i + 1}_{j}"
                if wiggle_m:
                    mid = f"{prefix}m{i}_{j}"
                    G.add_node(mid, x=origin[0] + (i + 0.5) * block_m, y=origin[1] + j * block_m + wiggle_m)
                    G.add_edge(a, mid, highway="primary", name=f"Row {j}")
                    G.add_edge(mid, b, highway="primary", name=f"Row {j}")
                else:
                    G.add_edge(a, b, highway="primary", name=f"Row {j}")
            if j + 1 < ny:
                G.add_edge(f"{prefix}{i}_{j}", f"{prefix}{i}_{j + 1}", highway="residential", name=f"Column {i}")
    return G


def street_lines(G: nx.Graph):
    return shapely.union_all([shapely.LineString([(G.nodes[u]["x"], G.nodes[u]["y"]), (G.nodes[v]["x"], G.nodes[v]["y"])])
                              for u, v in G.edges])


def junction_xy(G: nx.Graph) -> np.ndarray:
    return np.array([(G.nodes[n]["x"], G.nodes[n]["y"]) for n in G.nodes if G.degree(n) != 2])


def check_design(result, G_streets, corridor_m=15.0, radius_m=150.0):
    """The checks every design must pass, each computed independently of skydesign.plan."""
    d = result.sizing.design
    assert result.certified
    # the oracle: every two foreign volumes more than r_a apart
    assert oracle.oracle_for_design(d).minimum() > d.params.r_a
    out = result.graph
    assert nx.is_connected(out)
    # airways over streets: centre line outside the two cylinders within the corridor
    streets = street_lines(G_streets)
    r_IT = dict(zip(d.network.node_ids, d.r_IT.tolist()))
    worst = 0.0
    for u, v in out.edges:
        line = shapely.LineString([(out.nodes[u]["x"], out.nodes[u]["y"]), (out.nodes[v]["x"], out.nodes[v]["y"])])
        disks = shapely.union(shapely.Point(line.coords[0]).buffer(r_IT[u], 256), shapely.Point(line.coords[1]).buffer(r_IT[v], 256))
        outside = shapely.segmentize(shapely.difference(line, disks), 0.05)
        pts = shapely.get_coordinates(outside)
        if len(pts):
            worst = max(worst, float(shapely.distance(shapely.points(pts), streets).max()))
    assert worst <= corridor_m
    assert result.summary()["corridor_max_m"] == pytest.approx(worst, abs=0.3)
    # coverage: junctions within the radius of the design's centre lines
    design_lines = shapely.union_all([shapely.LineString([(out.nodes[u]["x"], out.nodes[u]["y"]), (out.nodes[v]["x"], out.nodes[v]["y"])])
                                      for u, v in out.edges])
    J = junction_xy(G_streets)
    share = float((shapely.distance(shapely.points(J), design_lines) <= radius_m).mean())
    assert result.coverage == pytest.approx(share, abs=1e-12)
    return worst


FIXTURES = Path(__file__).parent / "fixtures"


@pytest.mark.parametrize("source", ["streets_osmnx_lonlat.graphml", "streets_osmnx_utm.graphml", "streets_dual.graphml",
                                    "streets_feet.graphml", "streets_fork.graphml", "streets_bluesky.graphml", "grid"])
def test_street_read_is_the_network_build_network_reads_from_prepare_s_graph(source):
    """`read_streets` builds its network from `prepare_arrays`, not from prepare's graph read back: the
    same node ids, positions (bit for bit), airways in the same order, kinds, CRS, frame, graph
    attributes, warnings; the same classes, names, junctions and street ids as that graph gives."""
    from skydesign.io import read_graph
    from skydesign.network import build_network
    from skydesign.plan import streets as plan_streets
    from skydesign.prepare import prepare

    raw = read_graph(FIXTURES / source) if source != "grid" else grid_streets(wiggle_m=3.0)
    tolerance = plan_streets.STREET_TOLERANCE_M
    G = prepare(raw, simplify_tolerance_m=tolerance, consolidate_tolerance_m=tolerance, min_stub_m=0.0,
                merge_tolerance_m=tolerance, min_airway_m=0.0).graph
    want = build_network(G)
    got = read_streets(raw)
    net = got.network
    assert net.node_ids == want.node_ids and net.edge_refs == want.edge_refs
    assert np.array_equal(net.xyz, want.xyz) and np.array_equal(net.edges, want.edges) and np.array_equal(net.kind, want.kind)
    assert (net.crs, repr(net.frame), net.graph_attrs, net.warnings) == (want.crs, repr(want.frame), want.graph_attrs, want.warnings)
    edge = [G.edges[refs[0]] for refs in want.edge_refs]
    assert got.rank.tolist() == [plan_streets.highway_rank(d.get("highway")) for d in edge]
    assert list(got.names) == [str(d.get("name") or "") for d in edge]
    role = np.array([G.nodes[n]["role"] for n in want.node_ids])
    assert np.array_equal(got.junction, (role == "junction") & (want.degree != 2))
    assert got.source_nodes == tuple(tuple(json.loads(G.nodes[n]["source_nodes"])) for n in want.node_ids)


def test_grid_design_is_certified_over_the_streets_and_covers_every_junction():
    G = grid_streets()
    result = design_network(G, PAPER)
    check_design(result, G)
    assert result.coverage == 1.0  # every junction of a 200 m grid is on a street a design can keep
    assert result.summary()["connected"]


def test_winding_street_is_straightened_within_the_corridor():
    G = grid_streets(3, 3, 300.0, wiggle_m=8.0)  # bends 8 m off the chord: one straight airway per block
    result = design_network(G, PAPER)
    worst = check_design(result, G)
    assert 7.0 < worst <= 15.0  # the straightened airway runs up to the bend's offset from the street
    assert result.summary()["straightened"]
    bends = {(d["x"], d["y"]) for _, d in result.graph.nodes(data=True) if d["role"] == "bend"}
    assert bends == {(0.0, 0.0), (600.0, 0.0), (0.0, 600.0), (600.0, 600.0)}  # the grid's corners, not the wiggles
    # with a corridor narrower than the bend's offset, the bends stay
    narrow = design_network(G, PAPER.with_(r_AW=4.0), DesignSettings(corridor_m=5.0))
    check_design(narrow, G, corridor_m=5.0)
    assert any(d["role"] == "bend" for _, d in narrow.graph.nodes(data=True))


def _parallel_streets() -> nx.Graph:
    """A primary street and a residential one 20 m beside it (closer than P2 allows), crossed at both ends."""
    G = nx.Graph()
    for n, (x, y) in {"a": (0, 0), "b": (600, 0), "c": (0, 20), "d": (600, 20), "n": (0, 320), "s": (0, -300),
                      "n2": (600, 320), "s2": (600, -300)}.items():
        G.add_node(n, x=float(x), y=float(y))
    G.add_edge("a", "b", highway="primary", name="Main")
    G.add_edge("c", "d", highway="residential", name="Back")
    for u, v in (("s", "a"), ("a", "c"), ("c", "n"), ("s2", "b"), ("b", "d"), ("d", "n2")):
        G.add_edge(u, v, highway="secondary", name="Cross")
    return G


def test_of_two_parallel_streets_too_close_the_main_one_is_kept():
    G = _parallel_streets()
    result = design_network(G, PAPER)
    check_design(result, G)
    names = {d.get("name") for _, _, d in result.graph.edges(data=True)}
    assert "Main" in names and "Back" not in names


def test_a_street_on_the_same_airway_as_another_is_one_group_and_the_main_one_is_kept():
    """A service lane beside Row 0 (3 m off its middle, within the corridor) straightens onto Row 0's very
    airway: the two are one group, Row 0 (primary) stands for it and the lane is dropped as coincident."""
    G = grid_streets(3, 3, 200.0)
    G.add_node("lane", x=100.0, y=3.0)
    G.add_edge("0_0", "lane", highway="service", name="Lane")
    G.add_edge("lane", "1_0", highway="service", name="Lane")
    result = design_network(G, PAPER)
    check_design(result, G)
    assert result.coverage == 1.0
    names = {n for _, _, d in result.graph.edges(data=True) for n in d.get("name", "").split("; ")}
    assert "Row 0" in names and "Lane" not in names
    dropped = {d["cause"]: d["streets"] for d in result.summary()["dropped"]}
    assert dropped["the same airway as Row 0 (coincident streets: one kept at most)"] == ["Lane"]


def test_coverage_leaves_the_skipped_chains_empty_and_the_others_as_measured():
    rng = np.random.default_rng(5)
    junctions = rng.uniform(0, 1000, (60, 2))
    polylines = [rng.uniform(0, 1000, (int(rng.integers(2, 5)), 2)) for _ in range(12)]
    got = chain_coverage(junctions, polylines, 150.0, skip=[3, 7, 8]).to_csr().toarray()
    for c, p in enumerate(polylines):
        near = shapely.distance(shapely.points(junctions), shapely.LineString(p)) <= 150.0
        assert got[c].tolist() == ([0.0] * 60 if c in (3, 7, 8) else near.astype(float).tolist())


@pytest.mark.parametrize("stride", [8, plan_design.COARSE_STRIDE])
@pytest.mark.parametrize("seed", range(6))
def test_farthest_point_from_the_streets_is_the_largest_of_every_point_measured(seed, stride, monkeypatch):
    """Runs of points along, over and beside a winding street: the largest distance to the nearest street
    equals that of measuring every point (to CORRIDOR_SLACK_M, below it never above), whatever the
    stride of the first search."""
    monkeypatch.setattr(plan_design, "COARSE_STRIDE", stride)
    rng = np.random.default_rng(seed)
    G = grid_streets(3, 3, 150.0, wiggle_m=float(rng.uniform(0, 12)))
    streets = read_streets(G)
    runs = []
    for _ in range(40):
        p, q = rng.uniform(-20, 320, 2), rng.uniform(-20, 320, 2)
        if rng.random() < 0.3:  # exactly along a street piece: every distance 0
            a, b = streets.edges[rng.integers(len(streets.edges))]
            p, q = streets.xy[a], streets.xy[b]
        n = int(rng.integers(2, 300))
        runs.append(p + np.linspace(0, 1, n)[:, None] * (q - p))
    got = plan_design._farthest_of_runs(streets, np.vstack(runs), np.array([len(r) for r in runs]))
    want = np.array([streets.distance_m(r).max() for r in runs])
    assert np.all(got <= want + 1e-12) and np.all(got >= want - plan_design.CORRIDOR_SLACK_M)


def test_vertiports_are_intersections_of_one_connected_design():
    G = grid_streets(3, 3, 250.0)
    vps = [Vertiport("north-west", (0.0, 500.0)), Vertiport("mid-block", (125.0, 5.0)), Vertiport("east", (500.0, 250.0))]
    result = design_network(G, PAPER, vertiports=vps)
    check_design(result, G)
    served = {d["vertiport"] for _, d in result.graph.nodes(data=True) if "vertiport" in d}
    assert served == {"north-west", "mid-block", "east"}
    assert result.summary()["detour"]["pairs"] == 3


def _write(G, path):
    nx.write_graphml(G, path)
    return path


def test_cli_design_then_certify_round_trip(tmp_path):
    streets = _write(grid_streets(3, 3, 250.0), tmp_path / "streets.graphml")
    out, js = tmp_path / "d.graphml", tmp_path / "d.json"
    code, stdout, err = cli("design", streets, "-o", out, "--json", js, "--no-report", "-q")
    assert code == 0, err
    data = json.loads(js.read_text())
    block = data["design"]
    for key in ("coverage", "corridor_max_m", "airway_km", "vertiports_connected", "detour", "kept", "merged",
                "straightened", "dropped", "raised"):
        assert key in block
    assert data["status"] == "certified"
    offsets = [row["street_offset_m"] for row in data["airways"]]
    assert len(offsets) == block["airways"] and max(offsets) <= 15.0
    assert max(offsets) == pytest.approx(block["corridor_max_m"], abs=1e-3)
    code, stdout, err = cli("certify", out, "--method", "both", "-q")
    assert code == 0, stdout + err


@pytest.mark.parametrize("case, message", [
    ("far", "farther than the corridor"),
    ("components", "different components"),
    ("narrow", "narrower than the carriageway"),
    ("short", "no street is left"),
])
def test_cli_bad_input_exits_2(tmp_path, case, message):
    G = grid_streets(3, 3, 250.0)
    args = []
    if case == "far":
        (tmp_path / "v.csv").write_text("name,x,y\nfield,125,100\n")
        args = ["--vertiports", tmp_path / "v.csv"]
    elif case == "components":
        G = nx.union(G, grid_streets(3, 3, 250.0, origin=(5000.0, 0.0), prefix="B"))
        (tmp_path / "v.csv").write_text("name,node\nwest,0_0\neast,B0_0\n")
        args = ["--vertiports", tmp_path / "v.csv"]
    elif case == "narrow":
        args = ["--corridor", "5"]
    elif case == "short":
        G = grid_streets(3, 3, 12.0)
    streets = _write(G, tmp_path / "streets.graphml")
    code, stdout, err = cli("design", streets, "-o", tmp_path / "d.graphml", "--no-report", *args)
    assert code == 2, stdout + err
    assert message in err
    assert "Traceback" not in err
    assert not (tmp_path / "d.graphml").exists()


def test_api_bad_vertiport_names_it():
    G = grid_streets(3, 3, 250.0)
    with pytest.raises(InputError, match="'field' is 100.0 m"):
        design_network(G, PAPER, vertiports=[Vertiport("field", (125.0, 100.0))])


# --------------------------------------------------------------------------- the integer program
def _problem(conflicts, banned=None):
    """Chains 0: 0-1 covers {0, 1}; 1: 1-2 covers {2}; 2: 1-3 covers {3, 4, 5}; 3: 0-3 covers {5};
    4: 4-5 covers {6, 7, 8, 9}; 5: 3-4 covers nothing."""
    covers = [[0, 1], [2], [3, 4, 5], [5], [6, 7, 8, 9], []]
    rows = [c for c, js in enumerate(covers) for _ in js]
    cols = [j for js in covers for j in js]
    cover = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(6, 10))
    ends = np.array([[0, 1], [1, 2], [1, 3], [0, 3], [4, 5], [3, 4]])
    return Problem(6, ends, np.ones(6), np.full(6, 100.0), cover, (), dict(banned or {}), tuple(conflicts))


@pytest.mark.parametrize("held", [0, 1, 2])
def test_milp_optimum_by_hand_conflicts_and_connectivity(held):
    # chains 1 and 2 conflict, and so do 4 and 5: chain 4 (4 junctions) is reachable only through 5.
    # Connected choices: {0, 2, 3, 5} covers {0, 1, 3, 4, 5} = 5; {4} covers 4; {0, 1, 3, 5} covers 4.
    # Without connectivity {0, 2, 3, 4} would cover 9. The first ``held`` conflicts held as arrays.
    p = _problem([Conflict((1, 2), "P2"), Conflict((4, 5), "P2")])
    p = replace(p, conflicts=p.conflicts[held:], static=ConflictRows(np.array([[1, 2], [4, 5]][:held], dtype=np.int64).reshape(-1, 2),
                                                                     np.array(["P2"] * held, dtype=object)))
    sel = milp_select(p, time_limit_s=10)
    assert sel.covered == 5
    assert {0, 2, 3} <= set(sel.chains) and not {1, 4} & set(sel.chains)


def test_milp_and_greedy_agree_without_conflicts_and_respect_bans():
    p = _problem([], banned={5: "C1"})  # no way to chain 4: the best connected network is 0-3 with 0, 1, 2, 3
    for sel in (milp_select(p, time_limit_s=10), greedy(p)):
        assert sel.covered == 6
        assert set(sel.chains) == {0, 1, 2, 3}


def test_greedy_asked_to_grow_no_seed_says_so():
    # with no seed grown there is no selection to return
    with pytest.raises(ValueError, match="at least one seed"):
        greedy(_problem([]), starts=0)


def test_milp_selection_gives_a_certified_design():
    G = grid_streets(3, 3, 250.0)
    result = design_network(G, PAPER, DesignSettings(selection="milp", milp_time_s=10))
    check_design(result, G)
    assert result.coverage == 1.0


def test_widest_design_reaches_the_floor_and_the_next_width_does_not():
    from skydesign.plan.design import WIDTH_RESOLUTION_M, widest_design
    from skydesign.plan.streets import read_streets

    G = grid_streets(3, 3, 250.0)
    streets = read_streets(G)
    settings = DesignSettings(corridor_m=15.0)
    result = widest_design(streets, PAPER, settings, [], coverage_floor=1.0)
    check_design(result, G)
    widest = result.params.r_AW
    assert result.summary()["max_r_AW"] == pytest.approx(widest, abs=1e-3)
    assert widest >= PAPER.r_AW  # the 9 m design covers every junction (test above), so the widest is no narrower
    above = [p for p in result.tradeoff if widest < p["r_AW"] <= widest + WIDTH_RESOLUTION_M + 1e-9]
    assert widest == pytest.approx(settings.corridor_m) or any(p["coverage"] < 1.0 for p in above)


def test_cli_vertiports_from_geojson_in_lon_lat(tmp_path):
    lat0, lon0 = 60.17, 24.94
    m_per_deg_lat, m_per_deg_lon = 111_132.0, 111_320.0 * np.cos(np.radians(lat0))
    G = grid_streets(3, 3, 250.0)
    for n, d in G.nodes(data=True):
        d["x"], d["y"] = lon0 + d["x"] / m_per_deg_lon, lat0 + d["y"] / m_per_deg_lat
    G.graph["crs"] = "EPSG:4326"
    streets = _write(G, tmp_path / "streets.graphml")
    feats = [{"type": "Feature", "properties": {"name": name},
              "geometry": {"type": "Point", "coordinates": [lon0 + x / m_per_deg_lon, lat0 + y / m_per_deg_lat]}}
             for name, (x, y) in {"pad A": (0.0, 0.0), "pad B": (500.0, 376.0)}.items()]
    vp = tmp_path / "vp.geojson"
    vp.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    out, js = tmp_path / "d.graphml", tmp_path / "d.json"
    code, stdout, err = cli("design", streets, "--vertiports", vp, "-o", out, "--json", js, "--no-report", "-q")
    assert code == 0, err
    D = nx.read_graphml(out)
    assert sorted(d["vertiport"] for _, d in D.nodes(data=True) if "vertiport" in d) == ["pad A", "pad B"]
    assert nx.is_connected(D)
    assert json.loads(js.read_text())["design"]["vertiports_connected"] == 2
    code, stdout, err = cli("certify", out, "-q")
    assert code == 0, stdout + err


def test_vertiports_too_close_for_two_intersections_are_no_design_naming_one():
    from skydesign.plan.design import NoDesignFound

    G = grid_streets(3, 3, 250.0)
    # 8 m apart on one street: two intersections need 2 w + r_a = 24 m between centres (C2) at the least
    with pytest.raises(NoDesignFound, match="b could not be joined"):
        design_network(G, PAPER, vertiports=[Vertiport("a", (100.0, 0.0)), Vertiport("b", (108.0, 0.0))])


def test_report_draws_streets_design_coverage_and_what_was_dropped():
    from skydesign.report.design import render_design_html

    G = _parallel_streets()
    result = design_network(G, PAPER, tradeoff=True)
    page = render_design_html(result)
    J = len(result.junctions)
    assert page.count('r="2.2" fill="#1f7a3f"') == int(result.covered.sum())
    assert page.count('r="2.2" fill="#b42318"') == J - int(result.covered.sum())
    assert "Back" in page.split("<b>Dropped</b>")[1]
    assert "coverage against carriageway width" in page
    assert len(result.tradeoff) == 5 and [p["r_AW"] for p in result.tradeoff] == sorted(p["r_AW"] for p in result.tradeoff)


def test_summary_text_accounts_for_every_dropped_street():
    """The terminal summary lists four causes; the others are one line, and the counts sum to the total."""
    from types import SimpleNamespace

    from skydesign.plan.output import summary_text

    dropped = [{"cause": f"cause {k}", "streets": ["s"] * n, "count": n} for k, n in enumerate((5, 4, 3, 2, 2, 1))]
    summary = {"detour": {"pairs": 0}, "coverage": 1.0, "junctions": 10, "coverage_radius_m": 100, "airways": 3,
               "airway_km": 1.0, "intersections": 4, "corridor_max_m": 1.0, "corridor_m": 15, "vertiports": 0,
               "airports": 2, "kept": [], "merged": [], "straightened": [], "dropped": dropped}
    result = SimpleNamespace(summary=lambda: summary, certified=True, params=Params())
    lines = summary_text(result).splitlines()
    assert lines[3] == "  2 airports (terminations with one airway)"
    assert lines[4].endswith("17 dropped")
    per_cause = [int(line.split()[1].rstrip(":")) for line in lines[5:]]
    assert per_cause == [5, 4, 3, 2, 3] and sum(per_cause) == 17
    assert lines[-1].strip() == "dropped 3 more for 2 other causes (see the report)"


def test_summary_counts_the_airports_and_says_when_simulate_has_too_few():
    """A grid's design has no dead end, so no airport: the summary says `simulate` needs two (and why);
    the same grid with two streets leaving it has two airports and no such line. Counted against the
    degree-1 nodes of the design graph."""
    from skydesign.plan.output import AIRPORTS_NOTE, summary_text

    closed = grid_streets()
    open_ = grid_streets()
    for name, (x, y), at in (("w", (-200.0, 200.0), "0_1"), ("e", (800.0, 400.0), "3_2")):
        open_.add_node(name, x=x, y=y)
        open_.add_edge(name, at, highway="primary", name=f"Spur {name}")
    for G, want in ((closed, 0), (open_, 2)):
        result = design_network(G, PAPER)
        ends = sum(1 for n in result.graph if result.graph.degree(n) == 1)
        assert result.summary()["airports"] == ends == want
        text = summary_text(result)
        assert f"  {want} airports (terminations with one airway)" in text
        assert (AIRPORTS_NOTE in text) == (want < 2)


def test_design_says_its_stages_and_every_round_when_due(monkeypatch):
    """``progress`` hears the candidates, the conflict stage and the end; with `skydesign.progress.EVERY_S` at 0,
    each round too, and with it far off no round."""
    monkeypatch.setattr(progress_module, "EVERY_S", 0.0)
    heard: list = []
    result = design_network(_parallel_streets(), PAPER, progress=heard.append)
    rounds = [m for m in heard if m.startswith("round ")]
    stages = [m for m in heard if not m.startswith("round ")]
    assert stages[0].endswith("intersections") and stages[0].split()[1:3] == ["candidate", "streets"]
    assert stages[1] == "the conflicts between candidate streets: the paper's checks on them side by side"
    assert stages[-1] == f"design certified after {result.rounds} rounds: {result.sizing.design.network.n_airways} airways"
    assert [m.split(":")[0] for m in rounds] == [f"round {k}" for k in range(1, result.rounds + 1)]
    monkeypatch.setattr(progress_module, "EVERY_S", 1e9)
    heard.clear()
    design_network(_parallel_streets(), PAPER, progress=heard.append)
    assert not any(m.startswith("round ") for m in heard)
