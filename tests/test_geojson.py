"""skydesign.export.geojson: the designed volumes and the violations as GeoJSON, in WGS 84 or the input's CRS.

Fixtures (tests/fixtures/make_geojson_fixtures.py): a T of three 300 m airways, hub H with arms west
(T1), east (T2) and north (T3), in UTM 35N (EPSG:32635) and in lon/lat. Sized with the paper's
parameters it is feasible, and by hand: r_IS = r_a + margin = 3.001 on every airway (no
connections), r_IT(H) = sqrt(w² + (A / (2 sin 45°))²) + margin (Proposition 3 at the right angle),
r_IT = w at the terminations (rule T), with w = r_AW + r_IS/2 and A = r_a + sqrt(h_AW² + (2 r_AW + r_IS)²).

The hand values are ground values: UTM x/y are positions, so each airway's length is its geodesic
length (pyproj.Geod, 300.07 m: UTM's scale is 0.99976 there) and the angle at H the angle between the
geodesic azimuths (90° to 2.4e-5°); areas written in UTM are ground areas times UTM's areal scale.

Areas against closed forms: a carriageway is the strip ``r_IS/2 <= y <= r_IS/2 + r_AW`` along the
airway minus the two intersection polygons. Those are regular 32-gons circumscribed about the
circles, so they contain the disk of radius ``R`` and lie in the disk of radius ``R / cos(π/32)``:
the area lies between the closed forms with the two radii, ``r_AW L - S(R_u) - S(R_v)`` with
``S(R) = ∫ sqrt(R² - y²) dy`` over the strip's width. Coordinates are written to 1 mm, so areas may
move by up to half a millimetre times the perimeter.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from pyproj import Geod, Proj, Transformer

from skydesign.certify import certify
from skydesign.export.geojson import GEOJSON_CIRCLE_VERTICES, design_features, geojson_text, sizing_features
from skydesign.network import from_arrays, read_network
from skydesign.params import Params
from skydesign.sizing import size

FIXTURES = Path(__file__).parent / "fixtures"
UTM = FIXTURES / "airways_utm35.graphml"
LONLAT = FIXTURES / "airways_lonlat.graphml"
NODES_UTM = {"T1": (385000.0, 6672000.0), "H": (385300.0, 6672000.0), "T2": (385600.0, 6672000.0), "T3": (385300.0, 6672300.0)}
K = GEOJSON_CIRCLE_VERTICES
R_A, R_AW, H_AW, MARGIN = 3.0, 9.0, 9.0, 0.001
R_IS = R_A + MARGIN
W = R_AW + R_IS / 2
A = R_A + math.hypot(H_AW, 2 * R_AW + R_IS)
TO_LONLAT = Transformer.from_crs("EPSG:32635", "EPSG:4326", always_xy=True)
LONLAT_UTM = {n: TO_LONLAT.transform(*xy) for n, xy in NODES_UTM.items()}
GEOD = Geod(ellps="WGS84")


def geodesic(a: str, b: str) -> tuple[float, float]:
    """Azimuth (degrees) and length (m) of the geodesic from node a to node b of the UTM fixture."""
    az, _, dist = GEOD.inv(*LONLAT_UTM[a], *LONLAT_UTM[b])
    return az, dist


def p3_radius(theta: float) -> float:
    return math.hypot(W, A / (2 * math.sin(theta / 2))) + MARGIN


R_HUB = max(p3_radius(math.radians(abs(geodesic("H", t)[0] - geodesic("H", "T3")[0]))) for t in ("T1", "T2"))
R_END = W


def strip_cut(R: float, lo: float, hi: float) -> float:
    """Area of the disk of radius R (centred at the origin) in the band lo <= y <= hi, x >= 0."""
    hi = min(hi, R)
    if lo >= hi:
        return 0.0

    def F(y):
        return (y * math.sqrt(max(R * R - y * y, 0.0)) + R * R * math.asin(y / R)) / 2

    return F(hi) - F(lo)


def by_feature(fc) -> dict:
    out: dict = {}
    for f in fc["features"]:
        out.setdefault(f["properties"]["feature"], []).append(f)
    return out


@pytest.fixture(scope="module")
def utm_result():
    return size(read_network(UTM), Params())


@pytest.fixture(scope="module")
def utm_input(utm_result):
    return sizing_features(utm_result, crs="input")


def test_counts_and_radii_by_hand(utm_result, utm_input):
    assert utm_result.feasible
    kinds = by_feature(utm_input)
    assert {k: len(v) for k, v in kinds.items()} == {"intersection": 4, "carriageway": 6, "isolation_strip": 3, "airway": 3}
    r = {f["properties"]["id"]: f["properties"]["r_IT"] for f in kinds["intersection"]}
    assert r["H"] == pytest.approx(R_HUB, abs=1e-6)
    assert r["T1"] == r["T2"] == r["T3"] == pytest.approx(R_END, abs=1e-6)
    assert {f["properties"]["binding"] for f in kinds["intersection"]} == {"P3", "T"}
    assert all(f["properties"]["r_IS"] == pytest.approx(R_IS) for f in kinds["carriageway"])
    assert utm_input["skydesign"]["status"] == "certified"


def test_intersection_area_is_the_circumscribed_polygon(utm_input):
    for f in by_feature(utm_input)["intersection"]:
        poly = shapely.geometry.shape(f["geometry"])
        R = f["properties"]["r_IT"]
        areal_scale = Proj("EPSG:32635").get_factors(*LONLAT_UTM[f["properties"]["id"]]).areal_scale
        assert len(poly.exterior.coords) == K + 1
        assert poly.area / areal_scale == pytest.approx(K * R * R * math.tan(math.pi / K), abs=poly.length * 5e-4)
        assert poly.exterior.is_ccw  # RFC 7946 §3.1.6


def test_carriageway_and_strip_areas_against_closed_forms(utm_result, utm_input):
    kinds = by_feature(utm_input)
    frame = utm_result.design.network.frame
    grow = 1 / math.cos(math.pi / K)
    for f in kinds["carriageway"] + kinds["isolation_strip"]:
        p = f["properties"]
        L = geodesic(p["u"], p["v"])[1]
        assert L * (1 - frame.scale_error) - 1e-6 <= p["length_m"] <= L + 1e-6  # never longer than on the ground
        mid = np.mean([LONLAT_UTM[p["u"]], LONLAT_UTM[p["v"]]], axis=0)
        areal_scale = Proj("EPSG:32635").get_factors(*mid).areal_scale  # UTM area per ground area
        radii = [R_HUB if n == "H" else R_END for n in (p["u"], p["v"])]
        if p["feature"] == "carriageway":
            lo, hi, full, twice = R_IS / 2, R_IS / 2 + R_AW, R_AW * L, 1
        else:
            lo, hi, full, twice = 0.0, R_IS / 2, R_IS * L, 2
        largest = full - twice * sum(strip_cut(R, lo, hi) for R in radii)
        smallest = full - twice * sum(strip_cut(R * grow, lo, hi) for R in radii)
        poly = shapely.geometry.shape(f["geometry"])
        slack = poly.length * 5e-4
        area = poly.area / areal_scale
        assert smallest - slack <= area <= largest + slack, (p, area, smallest, largest)
        assert largest - smallest < 0.01 * full  # the bracket is tight: the test can fail


def test_carriageways_keep_right_and_tile_the_airway(utm_input):
    kinds = by_feature(utm_input)
    cw = [f for f in kinds["carriageway"] if {f["properties"]["u"], f["properties"]["v"]} == {"T1", "H"}]
    assert sorted(f["properties"]["side"] for f in cw) == ["left", "right"]
    for f in cw:
        p = f["properties"]
        y = shapely.geometry.shape(f["geometry"]).centroid.y
        east = (p["from"], p["to"]) == ("T1", "H")  # T1 is west of H
        assert (y < 6672000.0) == east  # traffic heading east keeps right: south of the centre line
        assert p["name"] == "street T1-H" and p["z_max_m"] - p["z_min_m"] == pytest.approx(H_AW)
    pieces = [shapely.geometry.shape(f["geometry"]) for f in kinds["carriageway"] + kinds["isolation_strip"] + kinds["intersection"]]
    union = shapely.union_all(pieces)
    assert union.area == pytest.approx(sum(p.area for p in pieces), rel=1e-6)  # no overlaps


def test_input_crs_member_and_coordinates(utm_input):
    assert utm_input["crs"] == {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32635"}}
    for f in by_feature(utm_input)["airway"]:
        p = f["properties"]
        (x0, y0), (x1, y1) = f["geometry"]["coordinates"]
        assert (x0, y0) == pytest.approx(NODES_UTM[p["u"]], abs=1e-9)
        assert (x1, y1) == pytest.approx(NODES_UTM[p["v"]], abs=1e-9)


def test_wgs84_from_a_projected_input(utm_result):
    fc = sizing_features(utm_result)  # default: RFC 7946 lon/lat
    assert "crs" not in fc
    to_ll = Transformer.from_crs("EPSG:32635", "EPSG:4326", always_xy=True)
    for f in by_feature(fc)["airway"]:
        p = f["properties"]
        for name, got in zip((p["u"], p["v"]), f["geometry"]["coordinates"]):
            assert got == pytest.approx(to_ll.transform(*NODES_UTM[name]), abs=1e-7)
    ring = by_feature(fc)["intersection"][0]["geometry"]["coordinates"][0]
    assert all(24.9 < x < 25.0 and 60.1 < y < 60.2 for x, y in ring)


def test_lonlat_input_round_trip():
    net = read_network(LONLAT)
    given = {n: (net.graph.nodes[n]["x"], net.graph.nodes[n]["y"]) for n in net.node_ids}
    result = size(net, Params())
    for crs in ("wgs84", "input"):  # the input is WGS 84: both are RFC 7946, no crs member
        fc = sizing_features(result, crs=crs)
        assert "crs" not in fc
        kinds = by_feature(fc)
        assert {k: len(v) for k, v in kinds.items()} == {"intersection": 4, "carriageway": 6, "isolation_strip": 3, "airway": 3}
        for f in kinds["airway"]:
            p = f["properties"]
            for name, got in zip((p["u"], p["v"]), f["geometry"]["coordinates"]):
                assert got == pytest.approx(given[name], abs=1e-7)


def test_local_input_keeps_its_coordinates_and_says_so(caplog):
    from skydesign.pipeline import write_size_geojson

    net = from_arrays([(0, 0), (300, 0)], [(0, 1)])
    result = size(net, Params())
    fc = design_features(result.design, result.certificate)
    assert "local metres" in fc["skydesign"]["coordinates"] and "crs" not in fc
    line = by_feature(fc)["airway"][0]["geometry"]["coordinates"]
    assert line == [[0.0, 0.0], [300.0, 0.0]]
    with caplog.at_level(logging.WARNING, logger="skydesign"):
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            write_size_geojson(Path(tmp) / "out.geojson", result)
    assert "has no CRS" in caplog.text


def test_violations_at_their_places():
    """The obstacles fixture of test_obstacles.py: 14 violations, each where it is, with its cause."""
    from test_obstacles import three_obstacles

    from skydesign.sizing.diagnosis import city_allows

    result = size(three_obstacles(), Params())
    fc = sizing_features(result)
    viol = {f["properties"]["label"]: f for f in by_feature(fc)["violation"]}
    assert len(viol) == len(result.violations) == 14
    causes = dict(zip((v.label for v in result.violations), city_allows(result).causes))
    assert all(f["properties"]["cause"] == causes[label] and f["properties"]["decides"] for label, f in viol.items())

    def length(label):
        g = shapely.geometry.shape(viol[label]["geometry"])
        assert g.geom_type == "LineString"
        return g.length

    assert length("C1[airway A-B]") == pytest.approx(30.0)  # the airway itself
    assert length("P2[airways P1-P2,Q1-Q2]") == pytest.approx(20.0)  # the gap between the two streets
    assert length("C2[intersections P1,Q1]") == pytest.approx(20.0)  # node to node
    assert length("C3[intersection A: airway B-BN]") == pytest.approx(30.0)  # node to the foreign airway
    assert length("C3[intersection Q1: airway P1-P2]") == pytest.approx(20.0)
    v = viol["C1[airway F-FE]"]["properties"]
    assert v["cause"] == "acute_fork" and v["required"] > v["actual"] == pytest.approx(80.0)
    fails = {f["properties"]["id"] for f in by_feature(fc)["intersection"] if f["properties"]["fails"]}
    assert fails == {"A", "B", "P1", "P2", "Q1", "Q2"}  # F fails only through its airways' C1
    airways = {(f["properties"]["u"], f["properties"]["v"]): f["properties"] for f in by_feature(fc)["airway"]}
    assert airways[("F", "FW")]["cause"] is None and airways[("F", "FT")]["cause"] == "acute_fork"
    assert airways[("P1", "P2")]["max_r_AW"] == pytest.approx((math.sqrt(17**2 - 81) - 3.001) / 2, abs=1e-6)
    # a carriageway eaten by its two intersections (the 30 m block between 21 m cylinders) is left out
    assert fc["skydesign"]["empty_carriageways"] == 2


def test_certificate_with_both_methods_marks_which_decide():
    from test_obstacles import three_obstacles

    cert = certify(size(three_obstacles(), Params()).design, "both")
    fc = json.loads(geojson_text(cert.design, cert))
    viol = by_feature(fc)["violation"]
    assert len(viol) == len(cert.violations) + len(cert.paper_violations)
    assert sum(f["properties"]["decides"] for f in viol) == len(cert.violations)
    assert {f["properties"]["rule"] for f in viol if f["properties"]["decides"]} <= {"X", "P1", "P4", "C4", "T", "V"}
    x = [f for f in viol if f["properties"]["label"] == "X[intersection A | intersection B]"]
    assert x and x[0]["geometry"]["type"] == "Point"  # the two cylinders overlap: a point where they touch


def test_cli_size_and_certify_write_geojson(tmp_path):
    from skydesign.cli import main

    runner = CliRunner()
    out, sized = tmp_path / "t.geojson", tmp_path / "t.sized.graphml"
    res = runner.invoke(main, ["size", str(UTM), "--no-report", "-q", "-o", str(sized), "--geojson", str(out),
                               "--geojson-crs", "input"])
    assert res.exit_code == 0, res.output
    fc = json.loads(out.read_text())
    assert fc["crs"]["properties"]["name"].endswith("32635") and len(fc["features"]) == 16
    cert_out = tmp_path / "c.geojson"
    res = runner.invoke(main, ["certify", str(sized), "-q", "--geojson", str(cert_out)])
    assert res.exit_code == 0, res.output
    fc = json.loads(cert_out.read_text())
    assert "crs" not in fc and fc["skydesign"]["status"] == "certified" and fc["skydesign"]["method"] == "both"
    res = runner.invoke(main, ["size", str(sized), "--no-report", "-q", "-o", str(tmp_path / "x.graphml"), "--geojson", str(sized)])
    assert res.exit_code == 2 and "never overwrites its input" in res.output


@pytest.mark.parametrize("which", ["jittered grid", "three obstacles", "radii below the half-width"])
def test_vectorised_cut_equals_the_geos_difference(which):
    """`airway_pieces` (vertex chains, no boolean operations; GEOS where the radii do not hold the
    band) = rectangle minus the two end polygons by GEOS."""
    from test_obstacles import three_obstacles

    from skydesign.export.geojson import airway_pieces, circle_polygons, circle_rings, strip_rectangles
    from skydesign.geometry import carriageway_rectangles

    if which == "jittered grid":
        rng = np.random.default_rng(3)
        k, step = 6, 120.0
        xy = np.array([(i * step, j * step) for i in range(k) for j in range(k)]) + rng.uniform(-12, 12, (k * k, 2))
        edges = [(i * k + j, i * k + j + 1) for i in range(k) for j in range(k - 1)] + \
                [(i * k + j, (i + 1) * k + j) for i in range(k - 1) for j in range(k)]
        net = from_arrays(xy, edges)
    else:
        net = three_obstacles()
    d = size(net, Params()).design
    if which == "radii below the half-width":  # a stored design the fast path must leave to GEOS
        from dataclasses import replace

        d = replace(d, r_IT=np.where(np.arange(net.n_nodes) % 2 == 0, 4.0, d.r_IT))
    level = np.flatnonzero(~net.vertical)
    polys = circle_polygons(net.xyz[:, :2], d.r_IT)
    cuts = shapely.union(polys[net.edges[level, 0]], polys[net.edges[level, 1]])
    right, left = carriageway_rectangles(d)
    pieces = airway_pieces(d, level, circle_rings(net.xyz[:, :2], d.r_IT))
    for fast, rect in zip(pieces, (right[level], left[level], strip_rectangles(d)[level])):
        ref = shapely.difference(rect, cuts)
        assert np.array_equal(shapely.is_empty(fast), shapely.is_empty(ref))
        assert shapely.area(shapely.symmetric_difference(fast, ref)).max() < 1e-8
