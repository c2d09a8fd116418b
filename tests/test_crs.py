"""skydesign.crs: every distance a check uses is a ground distance, whatever the input's CRS.

Ground truth comes from pyproj alone (``Geod`` geodesics, a CRS's own inverse), never from
`skydesign.crs`. The regressions are networks on map coordinates (across the antimeridian, in
projected CRSs with scale distortion, with huge coordinates) whose distances a planar reading of x/y
gets wrong: unsafe designs certified, or a crash (CHANGELOG.md, Fixed).
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from conftest import cli
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pyproj import CRS, Geod, Transformer

from skydesign.certify import certify
from skydesign.crs import FRAME_BUFFER_M, looks_like_lonlat
from skydesign.design import Design
from skydesign.errors import InputError
from skydesign.network import build_network, from_arrays
from skydesign.params import Params
from skydesign.sizing import size

GEOD = Geod(ellps="WGS84")
#: The sized radii of two parallel airways at the paper's values: r_IS = r_a + margin, r_IT = w.
R_IS, R_IT = 3.001, 10.5005


def _write(path, nodes, edges, crs=None, keys=("x", "y")):
    G = nx.Graph(**({"crs": crs} if crs else {}))
    for i, (x, y) in enumerate(nodes):
        G.add_node(str(i), **{keys[0]: float(x), keys[1]: float(y)})
    G.add_edges_from((str(u), str(v)) for u, v in edges)
    nx.write_graphml(G, path)
    return path


def _size(path, *extra):
    return cli("size", path, "--no-report", "--no-simulate", "-o", path.with_suffix(".sized.graphml"), "-q", *extra)


def _certify(path, *extra):
    return cli("certify", path, "--r-it", R_IT, "--r-is", R_IS, "-q", *extra)


def _north_south(lon, lat, length_m=330.0):
    """The two ends of a north-south airway of ``length_m`` centred on (lon, lat)."""
    return [GEOD.fwd(lon, lat, 180.0, length_m / 2)[:2], GEOD.fwd(lon, lat, 0.0, length_m / 2)[:2]]


# --------------------------------------------------------------------------- regressions
def test_antimeridian_airways_21_m_apart_are_not_certified(tmp_path):
    lat = -16.8
    east = 179.9999
    west_of_line = GEOD.fwd(east, lat, 90.0, 21.3)[0]  # -179.99990
    third = GEOD.fwd(east, lat, 270.0, 2000.0)[0]
    assert west_of_line < -179.9998
    nodes = _north_south(east, lat) + _north_south(west_of_line, lat) + _north_south(third, lat)
    path = _write(tmp_path / "antimeridian.graphml", nodes, [(0, 1), (2, 3), (4, 5)], crs="EPSG:4326")
    net = build_network(nx.read_graphml(path))
    short = 1 - net.frame.scale_error  # the frame is never longer than the ground, and this much short at most
    gap = np.linalg.norm(net.xyz[2, :2] - net.xyz[0, :2])
    ground = GEOD.inv(*nodes[0], *nodes[2])[2]  # 21.2998 m at the southern ends
    assert ground * short - 1e-9 <= gap <= ground + 1e-9 and ground == pytest.approx(21.3, abs=1e-3)
    assert np.all((330.0 * short - 1e-9 <= net.length_m) & (net.length_m <= 330.0 + 1e-9))
    code, out, _ = _size(path)
    assert code == 1 and "C2[intersections" in out and "0.3 m apart" in out.replace("0.299", "0.3")
    code, out, _ = _certify(path)
    assert code == 1 and "NOT CERTIFIED" in out.upper()


def test_web_mercator_at_60_north_is_read_as_ground_metres(tmp_path):
    to_merc = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)
    x0, y0 = to_merc.transform(25.0, 60.0)
    nodes = [(x0, y0 - 300), (x0, y0 + 300), (x0 + 43, y0 - 300), (x0 + 43, y0 + 300)]  # 43 "m" apart in the file
    path = _write(tmp_path / "merc.graphml", nodes, [(0, 1), (2, 3)], crs="EPSG:3857")
    to_ll = Transformer.from_crs("EPSG:3857", "EPSG:4326", always_xy=True)
    ground = GEOD.inv(*to_ll.transform(*nodes[0]), *to_ll.transform(*nodes[2]))[2]
    assert ground == pytest.approx(43 * math.cos(math.radians(60)), rel=0.005)  # Mercator is 1/cos(60°) = 2x there
    net = build_network(nx.read_graphml(path))
    assert np.linalg.norm(net.xyz[2, :2] - net.xyz[0, :2]) == pytest.approx(ground, rel=net.frame.scale_error + 1e-12)
    assert _size(path)[0] == 1 and _certify(path)[0] == 1


def test_utm_at_its_zone_edge_scale_does_not_certify_a_p2_gap_short_on_the_ground(tmp_path):
    # UTM 31N on the equator, 334 km west of the central meridian: scale 1.00097. Two parallel
    # airways 25.86 UTM metres apart pass P2 (bound 25.848 m) in the file but are 25.835 m apart.
    crs = "EPSG:32631"
    x0, y0 = 166_000.0, 100_000.0
    gap_file = 25.86
    nodes = [(x0, y0), (x0, y0 + 300), (x0 + gap_file, y0), (x0 + gap_file, y0 + 300)]
    path = _write(tmp_path / "utm_edge.graphml", nodes, [(0, 1), (2, 3)], crs=crs)
    to_ll = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    ground = GEOD.inv(*to_ll.transform(*nodes[0]), *to_ll.transform(*nodes[2]))[2]
    w = 9.0 + R_IS / 2
    p2_bound = 3.0 + math.hypot(9.0, 2 * w)
    assert ground < p2_bound - 0.01 < gap_file - 0.01  # the construction: the file passes, the ground does not
    code, out, _ = _size(path)
    assert code == 1 and "P2[airways" in out
    assert _certify(path, "--method", "paper")[0] == 1


@pytest.mark.parametrize("value", [1e200, 1e308])
def test_huge_finite_coordinates_exit_2(tmp_path, value):
    # a vertical airway from y = -value to +value crossed by a 200 m one
    path = _write(tmp_path / "huge.graphml", [(0, -value), (0, value), (-100, 0), (100, 0)], [(0, 1), (2, 3)])
    for code, _, err in (_size(path), _certify(path), _certify(path, "--method", "exact")):
        assert code == 2 and "no network is that large" in err and "Traceback" not in err


def test_projected_coordinates_outside_the_crs_exit_2(tmp_path):
    path = _write(tmp_path / "far.graphml", [(1e200, 0), (1e200, 300)], [(0, 1)], crs="EPSG:32635")
    code, _, err = _size(path)
    assert code == 2 and "cannot be placed on the ground" in err


def test_lat_lon_only_nodes_are_read_by_size_and_certify(tmp_path):
    nodes = [(24.9370245, 60.1643249), (24.9404286, 60.164349), (24.9370245, 60.1673249)]
    path = _write(tmp_path / "latlon.graphml", nodes, [(0, 1), (0, 2)], keys=("lon", "lat"))
    code, out, err = _size(path, "--json", "-")
    assert code == 0 and "read as EPSG:4326" in err
    import json

    data = json.loads(out[out.index("{\n"):])
    lengths = sorted(a["length"] for a in data["airways"])
    expected = sorted(GEOD.inv(*nodes[0], *nodes[k])[2] for k in (1, 2))
    assert lengths == pytest.approx(expected, abs=1e-5)
    assert _certify(tmp_path / "latlon.sized.graphml", "--method", "exact")[0] == 0
    with pytest.raises(InputError, match="not longitude/latitude"):
        G = nx.read_graphml(path)
        G.graph["crs"] = "EPSG:32635"
        build_network(G)


def _two_crosses(tmp_path, apart_m: float):
    nodes = []
    edges = []
    for dx in (0.0, apart_m):
        hub = GEOD.fwd(10.0, 45.0, 90.0, dx)[:2]
        nodes.append(hub)
        for az in (0.0, 90.0, 180.0, 270.0):
            nodes.append(GEOD.fwd(*hub, az, 300.0)[:2])
            edges.append((nodes.index(hub), len(nodes) - 1))
    return _write(tmp_path / f"wide{apart_m:.0f}.graphml", nodes, edges, crs="EPSG:4326")


def test_a_network_wider_than_the_margin_allows_is_refused_with_the_reason(tmp_path):
    # two crosses 200 km apart east-west: the frame's scale error 1 - 1/cosh(101.3 km / R) = 1.27e-4 on
    # an intersection as large as the longest airway (300 m) is 3.8 cm, more than the 1 mm margin
    path = _two_crosses(tmp_path, 200_000.0)
    code, _, err = _size(path)
    assert code == 2 and "spans 201 km" in err and "reaches 0.038 m" in err and "more than the margin 0.001 m" in err and "--margin" in err
    assert _size(path, "--margin", "0.05")[0] == 0


def test_a_city_20_km_wide_is_not_refused(tmp_path):
    # 20 km apart: 1 - 1/cosh(11.3 km / R) = 1.6e-6, times 300 m = 0.5 mm, within the 1 mm margin
    path = _two_crosses(tmp_path, 20_000.0)
    assert _size(path)[0] == 0


# --------------------------------------------------------------------------- the frame's bound
@settings(max_examples=30, deadline=None)
@given(lat=st.floats(-85, 85), lon=st.floats(-180, 180), width_km=st.floats(0.1, 300), seed=st.integers(0, 2**31))
def test_frame_distances_are_never_longer_than_the_ground_and_short_by_at_most_the_bound(lat, lon, width_km, seed):
    rng = np.random.default_rng(seed)
    pts = [GEOD.fwd(lon, lat, az, d)[:2] for az, d in zip(rng.uniform(0, 360, 12), rng.uniform(0, width_km * 500, 12))]
    G = nx.Graph(crs="EPSG:4326")
    for i, (x, y) in enumerate(pts):
        G.add_node(str(i), x=x, y=y)
    G.add_edges_from((str(i), str(i + 1)) for i in range(len(pts) - 1))
    net = build_network(G)
    i, j = np.triu_indices(len(pts), k=1)
    frame_m = np.linalg.norm(net.xyz[i, :2] - net.xyz[j, :2], axis=1)
    ground_m = np.array([GEOD.inv(*pts[a], *pts[b])[2] for a, b in zip(i, j)])
    err = net.frame.scale_error
    numeric_m = 2e-8  # PROJ's transverse Mercator is exact to nanometres
    assert np.all(frame_m <= ground_m + numeric_m)
    assert np.all(frame_m >= ground_m * (1 - err) - numeric_m)
    assert net.frame.error_m <= err * net.frame.span_m * (1 + 1e-12)
    half_width_m = width_km * 500 + FRAME_BUFFER_M
    assert err <= math.cosh(half_width_m / 6.33e6) - 1 + 1e-15  # the bound grows as the square of the extent


def test_looks_like_lonlat_is_one_rule():
    assert looks_like_lonlat([(24.937, 60.164), (24.940, 60.165)])
    assert not looks_like_lonlat([(0.0, 0.0), (300.0, 0.0)])  # metres
    assert not looks_like_lonlat([(500_000.0, 6_600_000.0), (500_300.0, 6_600_000.0)])  # UTM
    assert not looks_like_lonlat([(0.1, 0.2), (0.5, 0.9)])  # a lab network near the origin
    assert not looks_like_lonlat([(np.nan, np.nan)])


# --------------------------------------------------------------------------- property: every map, same answer
@st.composite
def local_networks(draw):
    """A small network in local ground metres, centred near the origin: a hub, a chain or a grid."""
    kind = draw(st.sampled_from(["hub", "chain", "grid"]))
    if kind == "hub":
        angles = draw(st.lists(st.floats(0, 360), min_size=3, max_size=5))
        lengths = draw(st.lists(st.floats(80, 400), min_size=len(angles), max_size=len(angles)))
        xy = [(0.0, 0.0)] + [(r * math.cos(math.radians(a)), r * math.sin(math.radians(a))) for a, r in zip(angles, lengths)]
        edges = [(0, k + 1) for k in range(len(angles))]
    elif kind == "chain":
        turns = draw(st.lists(st.floats(-150, 150), min_size=2, max_size=4))
        lengths = draw(st.lists(st.floats(80, 400), min_size=len(turns), max_size=len(turns)))
        heading, p, xy = draw(st.floats(0, 360)), np.zeros(2), [(0.0, 0.0)]
        for t, r in zip(turns, lengths):
            heading += t
            p = p + r * np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
            xy.append(tuple(p))
        edges = [(k, k + 1) for k in range(len(turns))]
    else:
        nx_, ny = draw(st.sampled_from([(2, 2), (2, 3), (3, 2)]))
        spacing = draw(st.floats(80, 300))
        jitter = draw(st.lists(st.floats(-15, 15), min_size=2 * nx_ * ny, max_size=2 * nx_ * ny))
        xy = [(i * spacing + jitter[2 * (i * ny + j)], j * spacing + jitter[2 * (i * ny + j) + 1]) for i in range(nx_) for j in range(ny)]
        edges = [(i * ny + j, (i + 1) * ny + j) for i in range(nx_ - 1) for j in range(ny)]
        edges += [(i * ny + j, i * ny + j + 1) for i in range(nx_) for j in range(ny - 1)]
    xy = np.array(xy, dtype=float)
    return xy - xy.mean(axis=0), edges


def _place(xy_m: np.ndarray, lon0: float, lat0: float, target: str) -> np.ndarray:
    """The local network laid on the ellipsoid at (lon0, lat0) (pyproj's azimuthal equidistant
    frame, exact on the ground to 1e-9 of a distance here) and written in ``target``."""
    aeqd = CRS.from_proj4(f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +ellps=WGS84 +units=m")
    x, y = Transformer.from_crs(aeqd, CRS.from_user_input(target), always_xy=True).transform(xy_m[:, 0], xy_m[:, 1])
    return np.column_stack([x, y])


def _utm(lon: float, lat: float) -> str:
    zone = min(60, int((lon + 180.0) // 6.0) + 1)
    return f"EPSG:{32600 + zone if lat >= 0 else 32700 + zone}"


def _closest_call_m(cert) -> float:
    """How close the certificate's nearest check came to flipping, metres."""
    gaps = [np.abs(np.asarray(c.actual, dtype=float) - np.asarray(c.required, dtype=float)) for c in cert.checks if len(c)]
    gaps = np.concatenate(gaps) if gaps else np.array([np.inf])
    gaps = gaps[np.isfinite(gaps)]
    return float(gaps.min()) if len(gaps) else math.inf


PLACES = st.one_of(
    st.tuples(st.floats(-180, 180), st.floats(-85, 85)),  # anywhere
    st.tuples(st.sampled_from([179.9995, -179.9995, 180.0]), st.floats(-60, 60)),  # across the antimeridian
    st.tuples(st.floats(-180, 180), st.sampled_from([-84.9, 84.9])),  # near the poles
)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(network=local_networks(), place=PLACES, feet_place=st.tuples(st.floats(-74.1, -73.8), st.floats(40.6, 40.85)))
def test_every_map_gives_the_verdict_and_radii_of_local_metres(network, place, feet_place):
    xy_m, edges = network
    params = Params()
    local = from_arrays(xy_m, edges)
    ref = size(local, params)
    assume(_closest_call_m(ref.certificate) > 1e-4)  # a verdict decided by less cannot be compared
    lon0, lat0 = place
    targets = [("EPSG:4326", place), ("EPSG:3857", place), (_utm(lon0, lat0), place), ("EPSG:2263", feet_place)]
    for target, (lon, lat) in targets:
        xy = _place(xy_m, lon, lat, target)
        G = nx.Graph(crs=target)
        for i, (x, y) in enumerate(xy):
            G.add_node(str(i), x=float(x), y=float(y))
        G.add_edges_from((str(u), str(v)) for u, v in edges)
        mapped = build_network(G)
        assert mapped.frame.error_m <= params.margin
        assert mapped.length_m == pytest.approx(local.length_m, abs=1e-5), target
        got = size(mapped, params)
        assert got.status == ref.status, (target, place)
        assert np.abs(got.design.r_IT - ref.design.r_IT).max() <= params.margin, target
        assert np.abs(got.design.r_IS - ref.design.r_IS).max() <= params.margin, target
        same = Design(mapped, params, ref.design.r_IS, ref.design.r_IT, ref.design.h_IT, ref.design.r_AW)
        assert certify(same, "exact").certified == certify(ref.design, "exact").certified, target


def test_rule_x_adds_the_frame_slack_of_the_largest_cut_disk_to_r_a():
    # a cross whose hub is too small: X fails; in a frame with scale error 1e-3 the requirement is
    # r_a + 1e-3 * max r_IT, by hand
    from dataclasses import replace as _replace

    from skydesign.rules.exact import x_check
    from skydesign.crs import LocalFrame
    from skydesign.design import Design

    net = from_arrays([(0, 0), (300, 0), (0, 300), (-300, 0), (0, -300)], [(0, 1), (0, 2), (0, 3), (0, 4)])
    params = Params()
    r_IT = np.array([12.0, 15.0, 15.0, 15.0, 15.0])
    r_IS = np.full(4, 3.5)
    h_IT = np.full(5, params.h_AW)
    flat, _ = x_check(Design(net, params, r_IS, r_IT, h_IT, params.r_AW))
    mapped = _replace(net, frame=LocalFrame(crs="EPSG:4326", scale_error=1e-3))
    check, _ = x_check(Design(mapped, params, r_IS, r_IT, h_IT, params.r_AW))
    assert len(check) and np.all(flat.required == params.r_a)
    assert np.all(check.required == pytest.approx(params.r_a + 1e-3 * 15.0, abs=1e-12))
