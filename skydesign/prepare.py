"""From a street graph to a network of straight airways (issue 6, parts 1, 2 and 5).

A street network saved by OSMnx (``ox.save_graphml``) or used by BlueSky's urban plugins is not yet
a sky-highway network: streets bend (a WKT ``geometry`` on the edge), a two-way street is two
directed edges, two streets may join the same two junctions, one road junction is often a cluster
of OSM nodes a few metres apart, and short stubs hang off the junctions. `prepare` turns such a
graph into the model of ``geometry.md`` §1: an undirected graph of straight, level airways that
`skydesign.network.build_network` accepts, with the original ids kept as attributes so that
results map back to streets.

The steps, in order (each a single-purpose function; `prepare` chains them and logs one line):

1. read: node positions (``x``/``y``, or ``lon``/``lat``) and edge centre lines (WKT or shapely
   ``geometry``, else the straight segment) from typed or all-text attributes of a Graph,
   DiGraph, MultiGraph or MultiDiGraph; project them to metres (a local transverse Mercator for
   lon/lat, the CRS's unit for projected CRSs, e.g. US survey feet, exactly as
   `~skydesign.network.build_network` does); geometry ends are snapped onto their nodes;
2. consolidate: junction nodes closer than ``consolidate_tolerance_m`` become one intersection
   at the centroid of the union of their buffers (as osmnx ``consolidate_intersections``);
   edges are rewired to it; street geometry inside the junction area is dropped;
3. drop self-loops (streets that now start and end at one intersection);
4. simplify every centre line (Douglas–Peucker, ``simplify_tolerance_m``, on projected
   coordinates) and merge the edges between the same two intersections whose centre lines are
   within ``merge_tolerance_m`` of each other (Hausdorff distance): reciprocal directed edges
   become one chain; parallel streets farther apart stay distinct chains;
5. clip dead-end branches shorter than ``min_stub_m``;
6. split each chain at its remaining bends: straight airways joined by connection nodes.

Every length is recomputed from the projected geometry; an input ``length`` is never used.
All nodes are put at one altitude (no ``z`` is written; a graph ``altitude`` attribute is kept).
"""

from __future__ import annotations

import ast
import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import networkx as nx
import numpy as np
import shapely
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skydesign import __version__
from skydesign.errors import InputError
from skydesign.io import RawGraph, graphml_text, refuse_overwriting_input, write_text_atomic

log = logging.getLogger("skydesign")

#: Default Douglas–Peucker tolerance, metres: a bend is straightened where the street stays within
#: this of the chord. Small against an airway's half-width (r_AW + r_IS/2 ~ 10 m, paper's values).
SIMPLIFY_TOLERANCE_M = 2.0
#: Default junction consolidation distance, metres: junction nodes closer than this are one
#: intersection (an intersection cylinder of the paper's sizes is ~20 m in radius).
CONSOLIDATE_TOLERANCE_M = 10.0
#: Default stub length, metres: the chains within this of a dead end are clipped (twice the
#: consolidation distance, so a stub is what consolidation did not already absorb).
MIN_STUB_M = 20.0
#: Two points closer than this are one point (matches ``network.MIN_LENGTH_M``).
SAME_POINT_M = 1e-6
#: Geometry ends farther than this from their nodes are reported (they are snapped either way).
SNAP_WARN_M = 1.0

#: Node attributes not copied to the prepared graph: positions (rewritten), and values that
#: describe the street graph and would be stale or contradictory for the airway network.
_NODE_ATTRS_DROPPED = frozenset({"x", "y", "z", "lon", "lat", "street_count", "kind", "r_IT", "h_IT"})
_GRAPH_ATTRS_DROPPED = frozenset({"node_default", "edge_default"})


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class PrepareSummary:
    """What `prepare` did, in counts (and metres where named so).

    Attributes
    ----------
    input_nodes, input_edges : nodes and (directed or undirected) edges of the street graph.
    bent_edges : input edges whose geometry has interior vertices.
    vertices_simplified : interior geometry vertices of the chains removed by Douglas–Peucker or
        because they lay inside a consolidated junction area.
    bends_split : connection nodes inserted at the bends that remain (each splits a chain).
    clusters_consolidated : intersections made from two or more junction nodes.
    nodes_consolidated : junction nodes merged away (members minus clusters).
    self_loops_dropped : edges whose two ends fell into one intersection (or were one node).
    reciprocal_merged : directed edges merged into their opposite twin (a two-way street).
    parallel_merged : further edges between the same two intersections merged into another one
        within ``merge_tolerance_m``.
    parallel_kept : extra chains kept between two intersections already joined by a chain.
    stubs_clipped : chains removed as parts of dead-end branches shorter than ``min_stub_m``.
    stub_length_clipped_m : their total length.
    output_nodes, output_airways : size of the prepared network.
    min_airway_length_m, total_airway_length_m : its shortest airway and the sum of all.
    elapsed_s : wall time of `prepare`.
    """

    input_nodes: int
    input_edges: int
    bent_edges: int
    vertices_simplified: int
    bends_split: int
    clusters_consolidated: int
    nodes_consolidated: int
    self_loops_dropped: int
    reciprocal_merged: int
    parallel_merged: int
    parallel_kept: int
    stubs_clipped: int
    stub_length_clipped_m: float
    output_nodes: int
    output_airways: int
    min_airway_length_m: float
    total_airway_length_m: float
    simplify_tolerance_m: float
    consolidate_tolerance_m: float
    merge_tolerance_m: float
    min_stub_m: float
    crs: str | None
    elapsed_s: float

    def as_dict(self) -> dict:
        return asdict(self)

    def line(self) -> str:
        """One log line with the counts."""
        return (
            f"prepared {self.input_nodes} nodes / {self.input_edges} edges -> {self.output_nodes} nodes / "
            f"{self.output_airways} airways: {self.bends_split} bends split, {self.nodes_consolidated} nodes "
            f"consolidated into {self.clusters_consolidated} intersections, {self.reciprocal_merged} reciprocal and "
            f"{self.parallel_merged} parallel edges merged ({self.parallel_kept} parallel kept), "
            f"{self.stubs_clipped} stubs clipped, {self.self_loops_dropped} self-loops dropped "
            f"in {self.elapsed_s:.2f} s"
        )


@dataclass(frozen=True, eq=False)
class PreparedNetwork:
    """A network of straight airways made from a street graph.

    Attributes
    ----------
    graph : undirected ``nx.Graph``; node attributes ``x``, ``y`` in the input CRS, ``role``
        (``junction`` or ``bend``), ``source_nodes`` (JSON list of the street-graph node ids an
        intersection stands for); edge attributes ``source_edges`` (JSON list of ``[u, v, key]``
        or ``[u, v]`` of the street edges the airway lies on), ``chain`` (id of the street chain
        it is a piece of), ``name``, ``osmid``, ``highway``, ``oneway`` (``oneway_from``),
        ``length_m``; graph attribute ``crs`` kept, ``prepared_*`` and tolerance attributes added.
    summary : counts of what was done.
    warnings : sentences about the input the user may want to know.
    source, sha256 : the input file, when read from one.
    """

    graph: nx.Graph
    summary: PrepareSummary
    warnings: tuple = ()
    source: str = "<graph>"
    sha256: str = ""


# --------------------------------------------------------------------------- step 1: read
@dataclass(frozen=True, eq=False)
class _Frame:
    """Input coordinates <-> metres in a local frame."""

    crs_text: str | None
    unit_m: float = 1.0
    forward: Transformer | None = None
    inverse: Transformer | None = None

    def to_m(self, xy: np.ndarray) -> np.ndarray:
        if self.forward is None:
            return xy * self.unit_m
        x, y = self.forward.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])

    def from_m(self, xy_m: np.ndarray) -> np.ndarray:
        if self.inverse is None:
            return xy_m / self.unit_m
        x, y = self.inverse.transform(xy_m[:, 0], xy_m[:, 1])
        return np.column_stack([x, y])


@dataclass(frozen=True, eq=False)
class _Streets:
    """The street graph as arrays: nodes, and each input edge's centre line from ``u`` to ``v``."""

    node_ids: tuple
    node_attrs: tuple
    xy_in: np.ndarray  # (n, 2) input coordinates
    xy_m: np.ndarray  # (n, 2) metres
    u: np.ndarray  # (m,) node index
    v: np.ndarray
    lines_m: np.ndarray  # (m,) shapely LineStrings in metres, from node u to node v
    refs: tuple  # (m,) [u, v, key] or [u, v]
    edge_attrs: tuple
    directed: bool
    frame: _Frame
    graph_attrs: dict
    warnings: tuple


def parse_value(value):
    """A Python value from an OSMnx-style text attribute.

    OSMnx writes every attribute as text: ``"True"``, ``"12.5"``, lists as Python reprs such as
    ``"[30568275, 36729015]"`` or ``"['30', '40']"``. Lists are read with `ast.literal_eval`
    (literals only, never code); ``"True"``/``"False"`` become booleans; anything else is returned
    unchanged.
    """
    if isinstance(value, str):
        text = value.strip()
        if text.startswith("[") and text.endswith("]") and len(text) < 100_000:
            try:
                parsed = ast.literal_eval(text)
            except (ValueError, SyntaxError, MemoryError, RecursionError):
                return value
            if isinstance(parsed, list):
                return parsed
        if text in ("True", "False"):
            return text == "True"
    return value


def _as_list(value) -> list:
    value = parse_value(value)
    if value is None:
        return []
    if isinstance(value, (list, tuple, set)):
        return list(value)
    return [value]


def _truthy(value) -> bool:
    return any(v is True or str(v).strip().lower() in ("true", "yes", "1", "-1") for v in _as_list(value))


def _number(value) -> float:
    if value is None or isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _frame(crs_text, xy_in: np.ndarray, problems: list) -> _Frame:
    """The metric frame of the input: a local transverse Mercator for lon/lat (as build_network)."""
    if crs_text is None:
        return _Frame(None)
    try:
        crs = CRS.from_user_input(crs_text)
    except (CRSError, TypeError, ValueError):
        problems.append(f"CRS {crs_text!r} is not a CRS pyproj knows: give an EPSG code (e.g. EPSG:4326) or a PROJ string")
        return _Frame(None)
    if crs.is_geographic:
        finite = xy_in[np.isfinite(xy_in).all(axis=1)]
        if len(finite) and not (np.all(np.abs(finite[:, 1]) <= 90) and np.all(np.abs(finite[:, 0]) <= 360)):
            problems.append(f"coordinates are outside longitude/latitude ranges but the CRS {crs_text} is geographic: check the crs attribute or --crs")
            return _Frame(str(crs_text))
        lon0, lat0 = (float(c) for c in (finite.mean(axis=0) if len(finite) else (0.0, 0.0)))
        local = CRS.from_user_input(
            f"+proj=tmerc +lat_0={lat0:.7f} +lon_0={lon0:.7f} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        return _Frame(
            str(crs_text),
            forward=Transformer.from_crs(crs, local, always_xy=True),
            inverse=Transformer.from_crs(local, crs, always_xy=True),
        )
    try:
        unit_m = float(crs.axis_info[0].unit_conversion_factor or 1.0)
    except (IndexError, AttributeError):
        unit_m = 1.0
    return _Frame(str(crs_text), unit_m=unit_m)


def _looks_like_degrees(xy_in: np.ndarray) -> bool:
    finite = xy_in[np.isfinite(xy_in).all(axis=1)]
    if not len(finite):
        return False
    in_range = np.all(np.abs(finite[:, 0]) <= 180) and np.all(np.abs(finite[:, 1]) <= 90)
    span = finite.max(axis=0) - finite.min(axis=0)
    return bool(in_range and np.all(span < 2.0) and np.any(np.abs(finite.mean(axis=0)) > 2.0))


def _read_streets(raw: RawGraph, crs: str | None) -> _Streets:
    """Nodes and oriented edge centre lines of a street graph, in metres; every problem at once."""
    G = raw.graph
    problems: list[str] = []
    warnings: list[str] = []
    graph_attrs = {k: v for k, v in G.graph.items() if k not in _GRAPH_ATTRS_DROPPED}

    node_ids = tuple(str(n) for n in G.nodes)
    index = {n: i for i, n in enumerate(G.nodes)}
    xy_in = np.full((len(node_ids), 2), np.nan)
    used_lonlat = False
    for i, (node, data) in enumerate(G.nodes(data=True)):
        if str(node) not in raw.declared:
            problems.append(f"an edge refers to node {str(node)!r}, which is not declared: add <node id=\"{node}\"> with x and y, or remove the edge")
            continue
        x, y = _number(data.get("x")), _number(data.get("y"))
        if data.get("x") is None and data.get("y") is None and data.get("lon") is not None:
            x, y = _number(data.get("lon")), _number(data.get("lat"))
            used_lonlat = True
        if not (math.isfinite(x) and math.isfinite(y)):
            problems.append(f"node {str(node)!r} has x = {data.get('x')!r}, y = {data.get('y')!r}: give both as numbers in the CRS's units")
        xy_in[i] = (x, y)

    z = np.array([_number(d.get("z")) for _, d in G.nodes(data=True)])
    if np.isfinite(z).any() and np.nanmax(z) - np.nanmin(z) > 1e-3:
        warnings.append(
            f"{raw.path}: node z values from {np.nanmin(z):g} to {np.nanmax(z):g} are ignored: the prepared "
            "airways are all at one altitude (set the graph attribute altitude to choose it)"
        )
    crs_text = crs if crs is not None else graph_attrs.get("crs")
    if crs is not None and graph_attrs.get("crs") is not None and str(crs).lower() != str(graph_attrs["crs"]).lower():
        warnings.append(f"{raw.path}: --crs {crs} overrides the file's crs {graph_attrs['crs']}")
    if crs_text is None and used_lonlat:
        crs_text = "EPSG:4326"
        warnings.append(f"{raw.path}: nodes carry lon/lat and no crs: read as EPSG:4326")
    if crs_text is None and _looks_like_degrees(xy_in):
        warnings.append(
            f"{raw.path}: the file has no crs, so x and y are read as metres, but they look like "
            "longitude/latitude; if they are, pass --crs EPSG:4326"
        )
    frame = _frame(crs_text, xy_in, problems)

    multi = G.is_multigraph()
    edge_iter = G.edges(keys=True, data=True) if multi else ((p, q, None, d) for p, q, d in G.edges(data=True))
    u_list, v_list, refs, attrs, wkt, geoms = [], [], [], [], [], []
    for p, q, key, data in edge_iter:
        u_list.append(index[p])
        v_list.append(index[q])
        refs.append([str(p), str(q), key] if multi else [str(p), str(q)])
        attrs.append(data)
        geom = data.get("geometry")
        if isinstance(geom, shapely.Geometry):
            geoms.append(geom)
            wkt.append(None)
        else:
            geoms.append(None)
            wkt.append(None if geom is None or str(geom).strip() == "" else str(geom))
    if problems:
        raise InputError([f"{raw.path}: {p}" for p in problems])

    u = np.asarray(u_list, dtype=np.int64)
    v = np.asarray(v_list, dtype=np.int64)
    xy_m = frame.to_m(xy_in) if len(xy_in) else xy_in
    lines_m = _edge_lines(raw.path, xy_m, u, v, refs, wkt, geoms, frame, warnings)
    return _Streets(
        node_ids=node_ids,
        node_attrs=tuple(dict(d) for _, d in G.nodes(data=True)),
        xy_in=xy_in,
        xy_m=xy_m,
        u=u,
        v=v,
        lines_m=lines_m,
        refs=tuple(refs),
        edge_attrs=tuple(attrs),
        directed=G.is_directed(),
        frame=frame,
        graph_attrs=graph_attrs,
        warnings=tuple(warnings),
    )


def _edge_name(ref) -> str:
    return "-".join(str(r) for r in ref)


def _edge_lines(source, xy_m, u, v, refs, wkt, geoms, frame, warnings) -> np.ndarray:
    """Each edge's centre line in metres, running from node u to node v with its ends on them.

    A geometry is oriented so that its first vertex is at node u (OSMnx guarantees it; other
    writers may not), and its two ends are moved exactly onto the nodes.
    """
    m = len(u)
    lines = np.empty(m, dtype=object)
    problems = []
    has_wkt = np.flatnonzero([w is not None for w in wkt])
    if len(has_wkt):
        parsed = shapely.from_wkt(np.array([wkt[e] for e in has_wkt], dtype=object), on_invalid="ignore")
        for e, g in zip(has_wkt, parsed):
            geoms[e] = g
            if g is None:
                problems.append(f"edge {_edge_name(refs[e])} has geometry {wkt[e][:60]!r}, which is not WKT: give a LINESTRING or remove the attribute")
    for e, g in enumerate(geoms):
        if g is None:
            continue
        if g.geom_type == "MultiLineString":
            merged = shapely.line_merge(g)
            if merged.geom_type == "LineString":
                geoms[e] = g = merged
        if g.geom_type != "LineString" or g.is_empty:
            problems.append(f"edge {_edge_name(refs[e])} has a {g.geom_type} geometry: a street's geometry is one LINESTRING")
    if problems:
        raise InputError([f"{source}: {p}" for p in problems])

    with_geom = np.array([g is not None for g in geoms], dtype=bool)
    straight = np.flatnonzero(~with_geom)
    if len(straight):
        lines[straight] = shapely.linestrings(np.stack([xy_m[u[straight]], xy_m[v[straight]]], axis=1))
    bent = np.flatnonzero(with_geom)
    if len(bent):
        coords, which = shapely.get_coordinates(np.array([geoms[e] for e in bent], dtype=object), return_index=True)
        coords = frame.to_m(coords)
        first = np.searchsorted(which, np.arange(len(bent)), side="left")
        last = np.searchsorted(which, np.arange(len(bent)), side="right") - 1
        pu, pv = xy_m[u[bent]], xy_m[v[bent]]
        d_keep = np.linalg.norm(coords[first] - pu, axis=1) + np.linalg.norm(coords[last] - pv, axis=1)
        d_flip = np.linalg.norm(coords[first] - pv, axis=1) + np.linalg.norm(coords[last] - pu, axis=1)
        flip = d_flip < d_keep
        start = np.where(flip, last, first)
        end = np.where(flip, first, last)
        off = np.maximum(np.linalg.norm(coords[start] - pu, axis=1), np.linalg.norm(coords[end] - pv, axis=1))
        n_far = int(np.count_nonzero(off > SNAP_WARN_M))
        if n_far:
            worst = int(bent[np.argmax(off)])
            warnings.append(
                f"{source}: {n_far} edge geometries end more than {SNAP_WARN_M:g} m from their nodes "
                f"(worst {off.max():.1f} m, edge {_edge_name(refs[worst])}); their ends were moved onto the nodes"
            )
        coords[start] = pu
        coords[end] = pv
        bent_lines = shapely.linestrings(coords, indices=which)
        bent_lines[flip] = shapely.reverse(bent_lines[flip])
        lines[bent] = bent_lines
    return lines


# --------------------------------------------------------------------------- step 2: consolidate
def consolidate_labels(xy_m: np.ndarray, u: np.ndarray, v: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Cluster label of each node: junctions closer than ``tolerance_m`` form one intersection.

    Nodes within ``tolerance_m`` of each other are joined (single linkage, pairs from an STRtree
    ``dwithin`` query; the same as buffering each node by ``tolerance_m / 2`` and taking the union,
    so osmnx's ``tolerance`` is half of this). As in osmnx, a cluster whose nodes are not joined to
    each other by streets is split into its street-connected parts.

    Parameters
    ----------
    xy_m : (n, 2) node positions, metres.
    u, v : (m,) node indices of the street edges.
    tolerance_m : consolidation distance, metres (0 merges only coincident nodes).

    Returns
    -------
    (n,) int labels 0 .. k-1, numbered in order of each cluster's first node.
    """
    n = len(xy_m)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    points = shapely.points(xy_m)
    i, j = shapely.STRtree(points).query(points, predicate="dwithin", distance=max(tolerance_m, 0.0))
    _, proximity = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    inside = proximity[u] == proximity[v]
    streets = coo_matrix((np.ones(int(inside.sum())), (u[inside], v[inside])), shape=(n, n))
    # street-connected parts of each proximity cluster (the edges join same-cluster nodes only);
    # coincident nodes are one point whether or not a street joins them
    same = np.linalg.norm(xy_m[i] - xy_m[j], axis=1) <= SAME_POINT_M
    coincident = coo_matrix((np.ones(int(same.sum())), (i[same], j[same])), shape=(n, n))
    _, labels = connected_components(streets + coincident, directed=False)
    _, first = np.unique(labels, return_index=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    return relabel[labels]


def _cluster_geometry(xy_m: np.ndarray, labels: np.ndarray, tolerance_m: float):
    """Centre (metres), junction area (polygon; None for single nodes) and size of each cluster.

    The centre of a cluster of two or more nodes is the centroid of the union of the nodes'
    ``tolerance_m / 2`` buffers (osmnx: buffer, union, centroid).
    """
    k = int(labels.max()) + 1 if len(labels) else 0
    size = np.bincount(labels, minlength=k)
    centre = np.zeros((k, 2))
    node_of = np.full(k, -1)
    node_of[labels] = np.arange(len(labels))
    single = size == 1
    centre[single] = xy_m[node_of[single]]
    areas = np.full(k, None, dtype=object)
    multi = np.flatnonzero(~single)
    if len(multi):
        buffers = shapely.buffer(shapely.points(xy_m), max(tolerance_m / 2.0, SAME_POINT_M))
        order = np.argsort(labels, kind="stable")
        bounds = np.concatenate([[0], np.cumsum(size)])
        for c in multi:
            area = shapely.union_all(buffers[order[bounds[c]:bounds[c + 1]]])
            areas[c] = area
            cen = shapely.centroid(area)
            centre[c] = (shapely.get_x(cen), shapely.get_y(cen))
    return centre, areas, size


def _rewire(lines_m: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray, areas: np.ndarray):
    """Move each line's ends to its intersections' centres, dropping the interior vertices that
    lie inside a consolidated junction area next to that end.

    Returns the new lines and the number of interior vertices dropped from each.
    """
    out = lines_m.copy()  # an end at a single node is already on it: only cluster ends move
    dropped = np.zeros(len(lines_m), dtype=np.int64)
    moved = np.flatnonzero((areas[a] != None) | (areas[b] != None))  # noqa: E711 (object array)
    for e in moved:
        c = shapely.get_coordinates(lines_m[e])[1:-1]
        n0 = len(c)
        if len(c) and areas[a[e]] is not None:
            inside = shapely.contains_xy(areas[a[e]], c[:, 0], c[:, 1])
            c = c[:0] if inside.all() else c[np.argmin(inside):]
        if len(c) and areas[b[e]] is not None:
            inside = shapely.contains_xy(areas[b[e]], c[::-1, 0], c[::-1, 1])
            c = c[:0] if inside.all() else c[:len(c) - np.argmin(inside)]
        dropped[e] = n0 - len(c)
        out[e] = shapely.linestrings(np.vstack([centre[a[e]], c, centre[b[e]]]))
    return out, dropped


# --------------------------------------------------------------------------- step 4: merge
def merge_parallel(lines: np.ndarray, a: np.ndarray, b: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Representative of each edge: edges joining the same two intersections whose centre lines
    are within ``tolerance_m`` of each other (Hausdorff distance) are one chain.

    Parameters
    ----------
    lines : (m,) LineStrings in metres, each oriented from ``a`` to ``b``.
    a, b : (m,) intersection labels of the two ends, ``a < b``.
    tolerance_m : largest Hausdorff distance, metres, of two centre lines that are one chain.

    Returns
    -------
    (m,) index of the representative (the first in input order) of each edge's chain. Only edges
    of one pair of intersections are compared (groups from a sort, never all pairs).
    """
    m = len(lines)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort((np.arange(m), b, a))
    key = a[order] * (int(b.max()) + 1) + b[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    sizes = np.diff(np.r_[starts, m])
    ii, jj = [], []
    for g in np.unique(sizes[sizes > 1]):  # all groups of one size at once
        p, q = np.triu_indices(g, k=1)
        base = starts[sizes == g][:, None]
        ii.append(order[(base + p).ravel()])
        jj.append(order[(base + q).ravel()])
    if not ii:
        return np.arange(m)
    ii = np.concatenate(ii)
    jj = np.concatenate(jj)
    close = shapely.hausdorff_distance(lines[ii], lines[jj]) <= tolerance_m
    _, comp = connected_components(coo_matrix((np.ones(int(close.sum())), (ii[close], jj[close])), shape=(m, m)), directed=False)
    rep = np.full(comp.max() + 1, m)
    np.minimum.at(rep, comp, np.arange(m))
    return rep[comp]


# --------------------------------------------------------------------------- step 5: stubs
def clip_stubs(a: np.ndarray, b: np.ndarray, length_m: np.ndarray, min_stub_m: float) -> np.ndarray:
    """Mask of the chains kept after clipping stubs: the ends of dead-end branches.

    From each node with one chain, walk along the branch (through nodes with two chains) and
    remove the chains that lie entirely within ``min_stub_m`` of the dead end; stop at the first
    chain that reaches farther, or at a node with three or more chains. So a stub sticking a few
    metres past a junction goes, a whole tiny dead-end street goes, and a long street loses at most
    its last pieces shorter than ``min_stub_m`` in total. Repeated until nothing changes (a
    junction whose other chains were all stubs becomes a dead end itself).

    Parameters
    ----------
    a, b : (m,) end labels of the chains.
    length_m : (m,) chain lengths, metres.
    min_stub_m : length of the end of a dead-end branch that is clipped, metres (0: none).
    """
    keep = np.ones(len(a), dtype=bool)
    if min_stub_m <= 0 or not len(a):
        return keep
    G = nx.MultiGraph()
    G.add_edges_from((int(x), int(y), e) for e, (x, y) in enumerate(zip(a, b)))
    while True:
        removed: list[int] = []
        for node in [n for n, d in G.degree() if d == 1]:
            total_m = 0.0
            while G.degree(node) == 1:
                (x, y, e), = G.edges(node, keys=True)
                if total_m + float(length_m[e]) >= min_stub_m:
                    break
                total_m += float(length_m[e])
                G.remove_edge(x, y, e)
                removed.append(e)
                node = y if x == node else x
        if not removed:
            return keep
        keep[removed] = False


# --------------------------------------------------------------------------- orchestrator
def prepare(
    raw: RawGraph | nx.Graph,
    crs: str | None = None,
    simplify_tolerance_m: float = SIMPLIFY_TOLERANCE_M,
    consolidate_tolerance_m: float = CONSOLIDATE_TOLERANCE_M,
    min_stub_m: float = MIN_STUB_M,
    merge_tolerance_m: float | None = None,
) -> PreparedNetwork:
    """Turn a street graph into a network of straight, level airways.

    Parameters
    ----------
    raw : a `RawGraph` from `skydesign.io.read_graph`, or a networkx graph (Graph, DiGraph,
        MultiGraph or MultiDiGraph; attributes typed or all text, as OSMnx writes them).
    crs : CRS of the node coordinates; wins over the graph's ``crs`` attribute. Neither: metres in
        a local frame (but ``lon``/``lat`` node attributes without ``x``/``y`` are EPSG:4326).
    simplify_tolerance_m : Douglas–Peucker tolerance on projected coordinates, metres: a bend is
        kept only where the street leaves the straight chord by more than this.
    consolidate_tolerance_m : junction nodes closer than this, metres, become one intersection at
        the centroid of the union of their ``consolidate_tolerance_m / 2`` buffers.
    min_stub_m : dead-end branches shorter than this, metres, are clipped.
    merge_tolerance_m : edges between the same two intersections whose simplified centre lines are
        within this Hausdorff distance, metres, are one chain (default ``consolidate_tolerance_m``:
        two carriageways of one street closer than a junction's extent are one sky street).

    Returns
    -------
    PreparedNetwork
        ``.graph`` is accepted by `skydesign.network.build_network` (no duplicate, zero-length or
        sloped airways); ``.summary`` counts what was done.

    Raises
    ------
    InputError
        Listing every problem: missing or non-numeric coordinates, bad WKT, unknown CRS, bad
        tolerances.
    """
    t0 = time.perf_counter()
    bad = [
        f"{name} = {value!r}: give a number of metres >= 0"
        for name, value in (
            ("simplify_tolerance_m", simplify_tolerance_m),
            ("consolidate_tolerance_m", consolidate_tolerance_m),
            ("min_stub_m", min_stub_m),
            ("merge_tolerance_m", merge_tolerance_m),
        )
        if value is not None
        and not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0)
    ]
    if bad:
        raise InputError(bad)
    merge_tol = float(consolidate_tolerance_m if merge_tolerance_m is None else merge_tolerance_m)
    if isinstance(raw, nx.Graph):
        raw = RawGraph(graph=raw, path="<graph>", sha256="", declared=frozenset(map(str, raw.nodes)))
    st = _read_streets(raw, crs)
    warnings = list(st.warnings)
    n_in, m_in = len(st.node_ids), len(st.u)
    bent_edges = int(np.count_nonzero(shapely.get_num_coordinates(st.lines_m) > 2)) if m_in else 0

    # 2. consolidate junctions
    labels = consolidate_labels(st.xy_m, st.u, st.v, consolidate_tolerance_m)
    centre, areas, size = _cluster_geometry(st.xy_m, labels, consolidate_tolerance_m)
    a, b = labels[st.u], labels[st.v]

    # 3. self-loops
    loop = a == b
    if m_in:
        long_loops = np.flatnonzero(loop & (shapely.length(st.lines_m) > 2 * max(consolidate_tolerance_m, simplify_tolerance_m, 1.0)))
        if len(long_loops):
            shown = ", ".join(_edge_name(st.refs[e]) for e in long_loops[:5])
            warnings.append(f"{raw.path}: {len(long_loops)} street loop(s) that start and end at one intersection were dropped: {shown}")
    keep = np.flatnonzero(~loop)
    lines, dropped_inside = _rewire(st.lines_m[keep], a[keep], b[keep], centre, areas)
    a, b = a[keep], b[keep]

    # 4. orient a < b, simplify, merge
    flip = a > b
    if flip.any():
        lines[flip] = shapely.reverse(lines[flip])
    forward = ~flip  # the input edge runs from a to b
    a, b = np.minimum(a, b), np.maximum(a, b)
    before = shapely.get_num_coordinates(lines)
    lines = shapely.simplify(lines, simplify_tolerance_m, preserve_topology=False)
    lines = shapely.remove_repeated_points(lines, SAME_POINT_M)
    rep = merge_parallel(lines, a, b, merge_tol)
    chains = np.unique(rep)
    # counted on the chains kept (a two-way street's twin would count every vertex twice)
    vertices_simplified = int((dropped_inside + before - shapely.get_num_coordinates(lines))[chains].sum())
    fwd_count = np.bincount(rep, weights=forward, minlength=len(rep))[chains]
    all_count = np.bincount(rep, minlength=len(rep))[chains]
    # within a chain, edges of opposite directions pair up as reciprocal twins; the rest are parallel
    recip = np.minimum(fwd_count, all_count - fwd_count).astype(int) if st.directed else np.zeros(len(chains), dtype=int)
    pair_key = a[chains] * (len(centre) + 1) + b[chains]

    # 5. clip stubs
    length_m = shapely.length(lines[chains]) if len(chains) else np.zeros(0)
    kept = clip_stubs(a[chains], b[chains], length_m, min_stub_m)

    # 6. split chains into airways and build the graph
    members_of = [[] for _ in range(len(centre))]
    for i, lab in enumerate(labels):
        members_of[lab].append(i)
    groups = [[] for _ in range(len(rep))]
    for e, r in enumerate(rep):
        groups[r].append(e)
    graph, bends, airway_m = _build_graph(st, members_of, centre, lines, a, b, forward, keep, chains[kept], groups)
    graph.graph.update(
        prepared_by=f"skydesign {__version__} prepare",
        prepared_from=raw.path,
        prepared_sha256=raw.sha256,
        simplify_tolerance_m=float(simplify_tolerance_m),
        consolidate_tolerance_m=float(consolidate_tolerance_m),
        merge_tolerance_m=merge_tol,
        min_stub_m=float(min_stub_m),
    )
    summary = PrepareSummary(
        input_nodes=n_in,
        input_edges=m_in,
        bent_edges=bent_edges,
        vertices_simplified=vertices_simplified,
        bends_split=bends,
        clusters_consolidated=int(np.count_nonzero(size > 1)),
        nodes_consolidated=int((size[size > 1] - 1).sum()),
        self_loops_dropped=int(np.count_nonzero(loop)),
        reciprocal_merged=int(recip.sum()),
        parallel_merged=int((all_count - 1 - recip).sum()),
        parallel_kept=int(len(pair_key) - len(np.unique(pair_key))),
        stubs_clipped=int(np.count_nonzero(~kept)),
        stub_length_clipped_m=float(length_m[~kept].sum()),
        output_nodes=graph.number_of_nodes(),
        output_airways=graph.number_of_edges(),
        min_airway_length_m=float(min(airway_m)) if airway_m else 0.0,
        total_airway_length_m=float(sum(airway_m)),
        simplify_tolerance_m=float(simplify_tolerance_m),
        consolidate_tolerance_m=float(consolidate_tolerance_m),
        merge_tolerance_m=merge_tol,
        min_stub_m=float(min_stub_m),
        crs=st.frame.crs_text,
        elapsed_s=time.perf_counter() - t0,
    )
    if graph.number_of_edges() == 0:
        warnings.append(f"{raw.path}: nothing is left after preparing: the network has no airways")
    log.info(summary.line())
    for w in warnings:
        log.warning(w)
    return PreparedNetwork(graph=graph, summary=summary, warnings=tuple(warnings), source=raw.path, sha256=raw.sha256)


def _build_graph(st, members_of, centre, lines, a, b, forward, keep, chains, groups):
    """The nx.Graph of straight airways; returns (graph, number of bend nodes, airway lengths)."""
    G = nx.Graph()
    G.graph.update(st.graph_attrs)
    if st.frame.crs_text is not None:
        G.graph["crs"] = st.frame.crs_text
    # intersection ids: the node's own id, or its members' ids joined by '+' (primed if that is
    # already the id of another input node)
    taken = set(st.node_ids)
    ids = []
    for m in members_of:
        nid = st.node_ids[m[0]]
        if len(m) > 1:
            nid = "+".join(sorted(st.node_ids[i] for i in m))
            while nid in taken:
                nid += "'"
            taken.add(nid)
        ids.append(nid)
    used = np.zeros(len(centre), dtype=bool)
    used[a[chains]] = True
    used[b[chains]] = True
    used_idx = np.flatnonzero(used)
    xy_out = st.frame.from_m(centre[used_idx]) if len(used_idx) else np.zeros((0, 2))
    for row, c in enumerate(used_idx):
        members = members_of[c]
        attrs = {}
        if len(members) == 1:  # a single node keeps its exact input coordinates and attributes
            x, y = st.xy_in[members[0]]
            attrs.update({k: str(v) for k, v in st.node_attrs[members[0]].items() if k not in _NODE_ATTRS_DROPPED and v is not None})
        else:
            x, y = xy_out[row]
        attrs.update(x=float(x), y=float(y), role="junction", source_nodes=json.dumps([st.node_ids[i] for i in members]))
        G.add_node(ids[c], **attrs)

    bends = 0
    airway_m: list[float] = []
    pair_count: dict = {}
    for e in chains:
        members = groups[e]
        src = [int(keep[i]) for i in members]  # input edge indices
        ca, cb = ids[a[e]], ids[b[e]]
        k = pair_count.get((ca, cb), 0)
        pair_count[(ca, cb)] = k + 1
        chain_id = f"{ca}~{cb}" + (f"/{k}" if k else "")
        names, osmids, highways = [], [], []
        for i in src:
            d = st.edge_attrs[i]
            for target, attr in ((names, "name"), (osmids, "osmid"), (highways, "highway")):
                for item in _as_list(d.get(attr)):
                    if item is not None and item not in target:
                        target.append(item)
        directions = {bool(forward[i]) for i in members}
        oneway = len(directions) == 1 if st.directed else any(_truthy(st.edge_attrs[i].get("oneway")) for i in src)
        edge_attrs = {
            "source_edges": json.dumps([list(st.refs[i]) for i in src], default=str),
            "chain": chain_id,
            "oneway": bool(oneway),
        }
        if oneway and st.directed:
            edge_attrs["oneway_from"] = ca if True in directions else cb
        if names:
            edge_attrs["name"] = "; ".join(map(str, names))
        if osmids:
            edge_attrs["osmid"] = json.dumps(osmids, default=str)
        if highways:
            edge_attrs["highway"] = "; ".join(map(str, highways))
        coords_m = shapely.get_coordinates(lines[e])
        seq = [ca]
        if len(coords_m) > 2:
            for j, (x, y) in enumerate(st.frame.from_m(coords_m[1:-1]), start=1):
                nid = f"{chain_id}#{j}"
                while nid in G:  # an input node already has this id (never in OSMnx files)
                    nid += "'"
                G.add_node(nid, x=float(x), y=float(y), role="bend", source_nodes="[]", source_edges=edge_attrs["source_edges"])
                seq.append(nid)
            bends += len(coords_m) - 2
        seq.append(cb)
        seg_m = np.linalg.norm(np.diff(coords_m, axis=0), axis=1)
        for j in range(len(seq) - 1):
            G.add_edge(seq[j], seq[j + 1], **edge_attrs, length_m=float(seg_m[j]))
        airway_m.extend(seg_m.tolist())
    return G, bends, airway_m


def write_prepared(path: str | Path, prepared: PreparedNetwork) -> None:
    """Write the prepared airway graph as GraphML, atomically; never over its input file."""
    if not prepared.source.startswith("<"):
        refuse_overwriting_input(path, prepared.source)
    write_text_atomic(path, graphml_text(prepared.graph))
