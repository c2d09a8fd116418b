"""The street network a design is drawn over: centre lines and junctions in metres.

The street graph is read with `skydesign.prepare.prepare_arrays` at fine tolerances (bends kept to
within ``STREET_TOLERANCE_M`` of the street, nothing clipped) and projected with
`skydesign.network.network_of_level_airways` (the network `skydesign.network.build_network` makes of
prepare's graph, from arrays), so every later distance is a ground distance in one local frame.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import networkx as nx
import numpy as np
import shapely

from skydesign.errors import InputError
from skydesign.io import RawGraph, read_graph
from skydesign.network import Network, network_of_level_airways
from skydesign.prepare.run import prepare_arrays

#: Douglas–Peucker tolerance and junction merge distance of the street base, metres: the street centre
#: lines are kept to within this of the input geometry (coincident points become one).
STREET_TOLERANCE_M = 0.5

#: OSM ``highway`` classes, best first; a street takes the best class it carries. Links (ramps) rank
#: below every through street; unknown or missing classes rank last.
HIGHWAY_RANK = (
    ("motorway", "trunk", "primary"),
    ("secondary",),
    ("tertiary",),
    ("unclassified", "residential", "living_street", "service", "road"),
    ("motorway_link", "trunk_link", "primary_link", "secondary_link", "tertiary_link"),
)
#: Class weight of a street in the selection (higher = kept first), by rank; unknown = the last.
CLASS_WEIGHT = (1.0, 0.8, 0.6, 0.4, 0.2, 0.4)


def highway_rank(value) -> int:
    """Rank of an OSM ``highway`` value (0 best); several values (``"primary; residential"``) take the best."""
    if value is None:
        return len(HIGHWAY_RANK)
    names = [s.strip(" '\"[]") for s in str(value).replace(",", ";").split(";")]
    ranks = [r for name in names for r, group in enumerate(HIGHWAY_RANK) if name in group]
    return min(ranks, default=len(HIGHWAY_RANK))


@dataclass(frozen=True, eq=False)
class Streets:
    """Street centre lines (straight pieces) and junctions, metres in a local frame.

    Attributes
    ----------
    network : the projected street network (`Network`; its airways are the street pieces).
    xy : (n, 2) node positions, metres.
    edges : (m, 2) node indices of each street piece.
    rank : (m,) highway rank of each piece (`highway_rank`).
    names : (m,) street name of each piece ("" when unnamed).
    junction : (n,) True where a number of streets other than two meet (crossings and dead ends).
    source_nodes : (n,) the input street-graph node ids each node stands for.
    """

    network: Network
    xy: np.ndarray
    edges: np.ndarray
    rank: np.ndarray
    names: tuple
    junction: np.ndarray
    source_nodes: tuple

    @cached_property
    def lines(self) -> np.ndarray:
        """(m,) LineStrings of the street pieces."""
        return shapely.linestrings(np.stack([self.xy[self.edges[:, 0]], self.xy[self.edges[:, 1]]], axis=1))

    @cached_property
    def tree(self) -> shapely.STRtree:
        return shapely.STRtree(self.lines)

    @cached_property
    def length_m(self) -> np.ndarray:
        """(m,) length of each street piece, metres."""
        return np.linalg.norm(self.xy[self.edges[:, 1]] - self.xy[self.edges[:, 0]], axis=1)

    @cached_property
    def graph(self) -> nx.Graph:
        """Undirected street graph on node indices, edge ``length`` in metres."""
        G = nx.Graph()
        G.add_nodes_from(range(len(self.xy)))
        length = self.length_m
        for e, (a, b) in enumerate(self.edges.tolist()):
            if not G.has_edge(a, b) or G[a][b]["length"] > length[e]:
                G.add_edge(a, b, length=float(length[e]), piece=e)
        return G

    def distance_m(self, xy: np.ndarray) -> np.ndarray:
        """(k,) distance of each point to the nearest street centre line, metres."""
        return self.nearest(xy)[1]

    def nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(k,) the street piece nearest each point and (k,) the distance to its centre line, metres."""
        pts = shapely.points(xy)
        idx = self.tree.nearest(pts)
        return idx, shapely.distance(pts, self.lines[idx])

    def from_lonlat(self, lonlat: np.ndarray) -> np.ndarray:
        """WGS 84 lon/lat to this frame's metres (`InputError` for a street file without a CRS)."""
        net = self.network
        if net.crs is None:
            raise InputError("vertiports are given in longitude/latitude but the street file has no CRS: "
                             "give them as x,y in the file's units or as node ids, or give the file a crs")
        return net.frame.from_crs(lonlat, "EPSG:4326")

    def to_input(self, xy: np.ndarray) -> np.ndarray:
        """Metres of this frame back to the input's coordinates."""
        return self.network.to_input_crs(xy)


def read_streets(source, crs: str | None = None) -> Streets:
    """The street base of a design from a GraphML path, a `RawGraph` or a networkx graph.

    Raises
    ------
    InputError
        The input problems `prepare` and `build_network` find, or no street at all.
    """
    raw = read_graph(source) if isinstance(source, (str, Path)) else RawGraph.of(source)
    made, _, _ = prepare_arrays(raw, crs=crs, simplify_tolerance_m=STREET_TOLERANCE_M,
                                consolidate_tolerance_m=STREET_TOLERANCE_M, min_stub_m=0.0,
                                merge_tolerance_m=STREET_TOLERANCE_M, min_airway_m=0.0)
    if not len(made.edges):
        raise InputError(f"{raw.path}: the street graph has no street (no edge between two distinct places)")
    net = network_of_level_airways(made.node_ids, made.xy_in, made.edges, made.graph_attrs, raw.path, raw.sha256)
    role = np.array(made.role)
    return Streets(
        network=net,
        xy=net.xyz[:, :2].copy(),
        edges=net.edges.copy(),
        rank=np.array([highway_rank(h) for h in made.highway], dtype=np.int64).reshape(-1),
        names=tuple(str(name or "") for name in made.name),
        junction=(role == "junction") & (net.degree != 2),
        source_nodes=made.source_nodes,
    )


# --------------------------------------------------------------------------- vertiports
@dataclass(frozen=True)
class Vertiport:
    """A place the design must serve: name and position in the street frame, metres."""

    name: str
    xy: tuple


def read_vertiports(path, streets: Streets) -> list[Vertiport]:
    """Vertiports from GeoJSON points (WGS 84), a CSV (``lon,lat`` or ``x,y`` in the street file's
    units, or ``node`` ids of the street graph; optional ``name``), each placed in the street frame.

    Raises
    ------
    InputError
        An unreadable file, a row without coordinates or node, an unknown node id.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the vertiports file ({exc})") from None
    if path.suffix.lower() in (".geojson", ".json") or text.lstrip().startswith("{"):
        return _geojson_vertiports(path, text, streets)
    return _csv_vertiports(path, text, streets)


def _geojson_vertiports(path, text, streets):
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc}): give a GeoJSON FeatureCollection of points") from None
    feats = data.get("features") if isinstance(data, dict) else None
    if feats is None and isinstance(data, dict) and data.get("type") == "Feature":
        feats = [data]
    if not isinstance(feats, list):
        raise InputError(f"{path}: no GeoJSON features: give a FeatureCollection of Point features")
    names, lonlat, problems = [], [], []
    for i, f in enumerate(feats):
        geom = (f or {}).get("geometry") or {}
        coords = geom.get("coordinates")
        if geom.get("type") != "Point" or not isinstance(coords, list) or len(coords) < 2 \
                or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in coords[:2]):
            problems.append(f"{path}: feature {i} is not a Point with numeric lon/lat coordinates")
            continue
        props = f.get("properties") or {}
        names.append(str(props.get("name") or props.get("id") or f"vertiport {i + 1}"))
        lonlat.append(coords[:2])
    if problems:
        raise InputError(problems)
    if not lonlat:
        raise InputError(f"{path}: the file holds no vertiport")
    xy = streets.from_lonlat(np.asarray(lonlat, dtype=float))
    return [Vertiport(n, (float(x), float(y))) for n, (x, y) in zip(names, xy)]


def _csv_vertiports(path, text, streets):
    rows = list(csv.DictReader(text.splitlines()))
    if not rows:
        raise InputError(f"{path}: no rows: give a CSV with a header lon,lat (or x,y, or node) and one vertiport per row")
    cols = {c.strip().lower(): c for c in rows[0] if c}
    node_of = {str(s): i for i, srcs in enumerate(streets.source_nodes) for s in srcs}
    node_of.update({str(n): i for i, n in enumerate(streets.network.node_ids)})
    names, pts, kinds, problems = [], [], [], []
    for r, row in enumerate(rows, start=2):
        get = {k: (row.get(c) or "").strip() for k, c in cols.items()}
        name = get.get("name") or get.get("id") or f"vertiport {r - 1}"
        try:
            if get.get("node"):
                if get["node"] not in node_of:
                    problems.append(f"{path}: line {r}: node {get['node']!r} is not a node of the street graph")
                    continue
                pts.append(streets.xy[node_of[get["node"]]])
                kinds.append("m")
            elif get.get("lon") and get.get("lat"):
                pts.append((float(get["lon"]), float(get["lat"])))
                kinds.append("ll")
            elif get.get("x") and get.get("y"):
                pts.append((float(get["x"]), float(get["y"])))
                kinds.append("xy")
            else:
                problems.append(f"{path}: line {r}: no lon,lat, x,y or node value")
                continue
        except ValueError:
            problems.append(f"{path}: line {r}: coordinates are not numbers")
            continue
        names.append(name)
    if problems:
        raise InputError(problems)
    out = []
    for name, p, kind in zip(names, pts, kinds):
        p = np.asarray(p, dtype=float)[None, :]
        if kind == "ll":
            p = streets.from_lonlat(p)
        elif kind == "xy":
            p = streets.network.frame.to_m(p)
        out.append(Vertiport(name, (float(p[0, 0]), float(p[0, 1]))))
    return out


