"""From a street graph to a network of straight airways.

A street network saved by OSMnx (``ox.save_graphml``) or used by BlueSky's urban plugins is not yet
a sky-highway network: streets bend (a WKT ``geometry`` on the edge), a two-way street is two
directed edges, a boulevard is two one-way carriageways a few metres apart, two streets may join
the same two junctions, one road junction is often a cluster of OSM nodes a few metres apart, and
short stubs hang off the junctions. `prepare` turns such a graph into an undirected graph of
straight, level airways that `skydesign.network.build_network` accepts, with the original ids and
street names kept as attributes so that results map back to streets.

The steps, in order (each a single-purpose public function; `prepare` chains them and logs one
line):

1. `read_streets`: node positions (``x``/``y``, or ``lon``/``lat``) and edge centre lines (WKT or
   shapely ``geometry``, else the straight segment) from typed or all-text attributes of a Graph,
   DiGraph, MultiGraph or MultiDiGraph, projected to ground metres in the local frame of
   `skydesign.crs` (as `~skydesign.network.build_network` does); geometry ends are snapped onto
   their nodes;
2. `dual_carriageway_links` and `consolidate_labels`: junction nodes closer than
   ``consolidate_tolerance_m``, and the ends of the two one-way carriageways of one street, become
   one intersection at the centroid of the union of their buffers (as osmnx
   ``consolidate_intersections``); `rewire` moves the streets onto it and drops the street
   geometry inside the junction area;
3. self-loops (streets that now start and end at one intersection) are dropped;
4. every centre line is simplified (Douglas–Peucker, ``simplify_tolerance_m``) and
   `merge_parallel` merges the edges between the same two intersections whose centre lines are
   within ``merge_tolerance_m`` of each other (Hausdorff distance);
5. `clip_stubs` clips dead-end branches shorter than ``min_stub_m``;
6. `prune_bends`: each chain is split at its remaining bends, but never into an airway shorter
   than ``min_airway_m`` (a bend next to a shorter piece is removed, the one that moves the line
   least first);
7. `merge_close_points`: a bend closer than ``consolidate_tolerance_m`` to a node of another
   chain becomes one node with it (coincident bends would be 0° forks);
   `snap_points_to_airways`: a node that close to the middle of a foreign airway becomes a node
   of it (the far end of one carriageway beside the other); `contract_short_airways`: the two
   ends of an airway shorter than ``min_airway_m`` between two non-terminal nodes become one
   intersection; the airways all this makes twice are one (`merge_duplicate_airways`);
8. `airway_graph`: short ids in a stable order (``n1``, ``n2`` ... west to east, ``a1`` ...),
   the street-graph ids (``source_nodes``, ``source_edges``, ``osmid``) and names as attributes.

The default tolerances come from the design parameters (`default_tolerances`): an airway shorter
than two least intersections with ``r_a`` between them can never hold both (rule C1), whatever the
rest of the design, so prepare makes none from bends, and clips dead ends that short.

Every length is recomputed from the projected geometry; an input ``length`` is never used.
All nodes are put at one altitude (no ``z`` is written; a graph ``altitude`` attribute is kept).
"""

from __future__ import annotations

import ast
import heapq
import itertools
import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import networkx as nx
import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skydesign import __version__
from skydesign import crs as frames
from skydesign.crs import LocalFrame
from skydesign.errors import InputError
from skydesign.io import (
    RawGraph,
    graphml_text,
    refuse_overwriting_input,
    write_text_atomic,
)
from skydesign.params import Params
from skydesign.propositions import p3_required
from skydesign.simplify import simplify_lines

log = logging.getLogger("skydesign")

#: Two points closer than this are one point (matches ``network.MIN_LENGTH_M``).
SAME_POINT_M = 1e-6
#: Geometry ends farther than this from their nodes are reported (they are snapped either way).
SNAP_WARN_M = 1.0
#: Rounds of snapping nodes onto airways and contracting short airways, at most (each may make work
#: for the other; real cities settle in two).
MERGE_ROUNDS = 4
#: Graph attributes prepare writes: where the network came from and the settings that made it.
PROVENANCE_ATTRS = ("prepared_by", "prepared_from", "prepared_sha256", "simplify_tolerance_m",
                    "consolidate_tolerance_m", "merge_tolerance_m", "min_stub_m", "min_airway_m",
                    "prepared_r_a", "prepared_r_AW", "prepared_h_AW", "prepared_r_t")

#: Node attributes not copied to the prepared graph: positions (rewritten), and values that
#: describe the street graph and would be stale or contradictory for the airway network.
_NODE_ATTRS_DROPPED = frozenset({"x", "y", "z", "lon", "lat", "street_count", "kind", "r_IT", "h_IT"})
_GRAPH_ATTRS_DROPPED = frozenset({"node_default", "edge_default"})


# --------------------------------------------------------------------------- tolerances
@dataclass(frozen=True)
class Tolerances:
    """The distances, metres, that decide what prepare merges, straightens and clips.

    Attributes
    ----------
    simplify_m : Douglas–Peucker tolerance: a bend is kept only where the street leaves the chord
        by more than this.
    consolidate_m : junction nodes closer than this are one intersection; a bend closer than this
        to a node of another street merges with it.
    merge_m : two edges between the same two intersections whose centre lines are within this
        Hausdorff distance are one airway; the two carriageways of one street within it are one.
    min_stub_m : dead-end branches shorter than this are clipped.
    min_airway_m : no airway shorter than this is made by splitting a street at its bends.
    """

    simplify_m: float
    consolidate_m: float
    merge_m: float
    min_stub_m: float
    min_airway_m: float

    def problems(self) -> list[str]:
        return [
            f"{name} = {value!r}: give a number of metres >= 0"
            for name, value in asdict(self).items()
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0)
        ]


@dataclass(frozen=True)
class LeastLengths:
    """Lengths every design with the given parameters needs, metres (paper method, least strips).

    Attributes
    ----------
    r_IT_m : the least intersection radius at a connection of a straight street (θ = π), from
        Proposition 3 with the least strip ``r_IS = r_a`` (P1, P4 at θ = π), and C4 (``r_t``):
        ``max(sqrt(w**2 + (A / 2)**2), r_t)``, ``w = r_AW + r_a / 2``, ``A = r_a + D``,
        ``D = sqrt(h_AW**2 + (2 r_AW + r_a)**2)``; every other angle needs more.
    airway_m : the shortest airway that can hold its two intersections, ``2 r_IT_m + r_a`` (C1).
    stub_m : the shortest dead end that can hold a junction's intersection and the termination's
        (``r_IT >= w``, rule T), ``r_IT_m + w + r_a`` (C1).
    apart_m : two airways whose centre lines are closer than ``r_a + D`` fail P2.
    """

    r_IT_m: float
    airway_m: float
    stub_m: float
    apart_m: float


def least_lengths(params: Params) -> LeastLengths:
    """The `LeastLengths` of ``params`` (the margins of strict inequalities left out)."""
    r_a = float(params.r_a)
    w = params.r_AW + r_a / 2.0
    D = math.hypot(params.h_AW, 2.0 * params.r_AW + r_a)
    r_IT = max(float(p3_required(r_a, w, w, D, D, 1.0)), float(params.r_t))
    return LeastLengths(r_IT_m=r_IT, airway_m=2.0 * r_IT + r_a, stub_m=r_IT + w + r_a, apart_m=r_a + D)


def default_tolerances(params: Params | None = None) -> Tolerances:
    """Tolerances derived from the design parameters (the paper's when ``params`` is None).

    ``simplify_m = r_a`` (a street straightened by less than the UAVs' separation distance);
    ``consolidate_m`` = the least intersection radius (a junction within it lies inside the other's
    cylinder); ``merge_m = r_a + D`` (two streets between one pair of junctions closer than this
    cannot be two airways, P2); ``min_stub_m`` and ``min_airway_m`` the shortest dead end and
    airway that can hold their intersections (`least_lengths`). At the paper's values
    (``r_a = 3``, ``r_AW = h_AW = 9``): 3, 16.65, 25.85, 30.15 and 36.3 m.
    """
    least = least_lengths(params or Params())
    return Tolerances(simplify_m=float((params or Params()).r_a), consolidate_m=least.r_IT_m, merge_m=least.apart_m,
                      min_stub_m=least.stub_m, min_airway_m=least.airway_m)


def resolve_tolerances(params: Params | None = None, **given) -> Tolerances:
    """`default_tolerances` with the values given (not None) put in; every bad value reported at once.

    Keywords are the `Tolerances` fields with ``_tolerance`` spelt out as `prepare` takes them:
    ``simplify_tolerance_m``, ``consolidate_tolerance_m``, ``merge_tolerance_m``, ``min_stub_m``,
    ``min_airway_m``.
    """
    d = default_tolerances(params)
    names = {"simplify_tolerance_m": "simplify_m", "consolidate_tolerance_m": "consolidate_m",
             "merge_tolerance_m": "merge_m", "min_stub_m": "min_stub_m", "min_airway_m": "min_airway_m"}
    values = {field: getattr(d, field) for field in names.values()}
    bad = []
    for key, value in given.items():
        if value is None:
            continue
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
            bad.append(f"{key} = {value!r}: give a number of metres >= 0")
            continue
        values[names[key]] = float(value)
    if bad:
        raise InputError(bad)
    return Tolerances(**values)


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
    bends_pruned : bends removed because an airway next to them would be shorter than
        ``min_airway_m``.
    bends_split : connection nodes made at the bends that remain (each splits a chain).
    clusters_consolidated : intersections made from two or more junction nodes.
    nodes_consolidated : junction nodes merged away (members minus clusters).
    dual_carriageways : pairs of one-way carriageways of one street whose ends were linked.
    self_loops_dropped : edges whose two ends fell into one intersection (or were one node).
    reciprocal_merged : directed edges merged into their opposite twin (a two-way street).
    parallel_merged : further edges between the same two intersections merged into another one
        within ``merge_tolerance_m``.
    parallel_kept : extra chains kept between two intersections already joined by a chain.
    stubs_clipped : chains removed as parts of dead-end branches shorter than ``min_stub_m``.
    stub_length_clipped_m : their total length.
    points_merged : bends merged into a close node of another chain (nodes merged away).
    points_snapped : nodes made nodes of a foreign airway they lay beside (`snap_points_to_airways`).
    short_airways_contracted : nodes merged away by `contract_short_airways`.
    airways_merged : airways that point merging made twice (dropped, their streets kept on the other).
    output_nodes, output_airways : size of the prepared network.
    min_airway_length_m, total_airway_length_m : its shortest airway and the sum of all.
    max_offset_m : the farthest any street centre line lies from its airways (Hausdorff distance
        of each chain to the street it came from, after consolidation).
    """

    input_nodes: int
    input_edges: int
    bent_edges: int
    vertices_simplified: int
    bends_pruned: int
    bends_split: int
    clusters_consolidated: int
    nodes_consolidated: int
    dual_carriageways: int
    self_loops_dropped: int
    reciprocal_merged: int
    parallel_merged: int
    parallel_kept: int
    stubs_clipped: int
    stub_length_clipped_m: float
    points_merged: int
    points_snapped: int
    short_airways_contracted: int
    airways_merged: int
    output_nodes: int
    output_airways: int
    min_airway_length_m: float
    total_airway_length_m: float
    max_offset_m: float
    simplify_tolerance_m: float
    consolidate_tolerance_m: float
    merge_tolerance_m: float
    min_stub_m: float
    min_airway_m: float
    crs: str | None
    elapsed_s: float

    def as_dict(self) -> dict:
        return asdict(self)

    def line(self) -> str:
        """One log line with the counts."""
        return (
            f"prepared {self.input_nodes} nodes / {self.input_edges} edges -> {self.output_nodes} nodes / "
            f"{self.output_airways} airways: {self.bends_split} bends split ({self.bends_pruned} pruned under "
            f"{self.min_airway_m:.3g} m), {self.nodes_consolidated} nodes consolidated into "
            f"{self.clusters_consolidated} intersections ({self.dual_carriageways} dual carriageways), "
            f"{self.reciprocal_merged} reciprocal and {self.parallel_merged} parallel edges merged "
            f"({self.parallel_kept} parallel kept), {self.points_merged} close points merged, "
            f"{self.points_snapped} snapped onto airways, {self.short_airways_contracted} short airways contracted, "
            f"{self.stubs_clipped} stubs clipped, {self.self_loops_dropped} self-loops dropped "
            f"in {self.elapsed_s:.2f} s"
        )


@dataclass(frozen=True, eq=False)
class PreparedNetwork:
    """A network of straight airways made from a street graph.

    Attributes
    ----------
    graph : undirected ``nx.Graph``; nodes ``n1``, ``n2`` ... with attributes ``x``, ``y`` in the
        input CRS, ``role`` (``junction`` or ``bend``), ``source_nodes`` (JSON list of the
        street-graph node ids an intersection stands for), ``streets`` (the names of the streets
        that meet there); airways with ``id`` (``a1``, ``a2`` ...), ``source_edges`` (JSON list of
        ``[u, v, key]`` or ``[u, v]`` of the street edges the airway lies on), ``chain`` (the
        street chain it is a piece of), ``name``, ``osmid``, ``highway``, ``oneway``
        (``oneway_from``), ``length_m``; graph attribute ``crs`` kept, `PROVENANCE_ATTRS` added.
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
class Streets:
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
    frame: LocalFrame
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


def _nothing_left(source: str, st, edges_in: int) -> str:
    """Why ``prepare`` has no airway to write, and what to try."""
    if st.frame.crs is None and frames.looks_like_lonlat(st.xy_in):
        hint = ("x and y look like longitude/latitude but the file has no crs, so they were read as metres "
                "and every junction is within the consolidation tolerance of the others: pass --crs EPSG:4326")
    else:
        hint = "check the file's crs and the tolerances (--consolidate-tolerance, --min-stub)"
    return f"{source}: nothing is left after preparing its {edges_in} edge(s): no airway to write; {hint}"


def read_streets(raw: RawGraph, crs: str | None) -> Streets:
    """Nodes and oriented edge centre lines of a street graph, in metres; every problem at once."""
    G = raw.graph
    problems: list[str] = []
    warnings: list[str] = []
    graph_attrs = {k: v for k, v in G.graph.items() if k not in _GRAPH_ATTRS_DROPPED}

    node_ids = tuple(str(n) for n in G.nodes)
    index = {n: i for i, n in enumerate(G.nodes)}
    xy_in = np.full((len(node_ids), 2), np.nan)
    x_name, y_name = frames.coordinate_names(d for _, d in G.nodes(data=True))
    for i, (node, data) in enumerate(G.nodes(data=True)):
        if str(node) not in raw.declared:
            problems.append(f"an edge refers to node {str(node)!r}, which is not declared: add <node id=\"{node}\"> with x and y, or remove the edge")
            continue
        x, y = _number(data.get(x_name)), _number(data.get(y_name))
        if not (math.isfinite(x) and math.isfinite(y)):
            problems.append(f"node {str(node)!r} has {x_name} = {data.get(x_name)!r}, {y_name} = {data.get(y_name)!r}: give both as numbers in the CRS's units")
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
    if crs_text is None and x_name == "lon":
        crs_text = "EPSG:4326"
        warnings.append(f"{raw.path}: nodes carry lon/lat and no crs: read as EPSG:4326")
    if crs_text is None and frames.looks_like_lonlat(xy_in):
        warnings.append(
            f"{raw.path}: the file has no crs, so x and y are read as metres, but they look like "
            "longitude/latitude; if they are, pass --crs EPSG:4326"
        )
    try:
        frame = frames.local_frame(crs_text, xy_in, lonlat=x_name == "lon")
    except InputError as err:
        problems.extend(err.problems)
        frame = LocalFrame()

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
    return Streets(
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
        _refuse_non_finite_vertices(source, coords, which, [refs[e] for e in bent])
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


def _refuse_non_finite_vertices(source, coords_m: np.ndarray, which: np.ndarray, refs) -> None:
    """A geometry vertex that is NaN or infinite (or projects to no point) is an error, never dropped."""
    bad = np.unique(which[~np.isfinite(coords_m).all(axis=1)])
    if len(bad):
        more = [f"{source}: and {len(bad) - 10} more such edges"] if len(bad) > 10 else []
        raise InputError([f"{source}: edge {_edge_name(refs[k])} has a geometry vertex that is not a finite point "
                          "(NaN or infinity in the WKT, or off the CRS's area): fix the vertex or remove the geometry"
                          for k in bad[:10]] + more)


# --------------------------------------------------------------------------- step 2: consolidate
def dual_carriageway_links(st: Streets, tolerance_m: float) -> np.ndarray:
    """Pairs of nodes to join: the facing ends of the two one-way carriageways of one street.

    Two one-way edges are the carriageways of one street when they share a ``name``, run in
    opposite directions (undirected input: either), their centre lines are within ``tolerance_m``
    of each other (Hausdorff distance), and each end of one lies within ``tolerance_m`` of an end
    of the other. One-way means ``oneway`` is true, or, in a directed graph, no edge runs back.
    Candidates come from an STRtree ``dwithin`` query, never from all pairs.

    Returns
    -------
    (k, 2) node indices, each pair one intersection to be.
    """
    m = len(st.u)
    if m == 0 or tolerance_m <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    both_ways = set(zip(st.u.tolist(), st.v.tolist()))
    names = [frozenset(str(x) for x in _as_list(d.get("name")) if x is not None and str(x).strip()) for d in st.edge_attrs]
    one = np.array([
        bool(names[e]) and (_truthy(st.edge_attrs[e].get("oneway")) or (st.directed and (int(st.v[e]), int(st.u[e])) not in both_ways))
        for e in range(m)
    ], dtype=bool)
    cand = np.flatnonzero(one & (st.u != st.v))
    if len(cand) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    i, j = shapely.STRtree(st.lines_m[cand]).query(st.lines_m[cand], predicate="dwithin", distance=tolerance_m)
    sel = i < j
    i, j = cand[i[sel]], cand[j[sel]]
    same_name = np.array([bool(names[p] & names[q]) for p, q in zip(i, j)], dtype=bool)
    i, j = i[same_name], j[same_name]
    if not len(i):
        return np.zeros((0, 2), dtype=np.int64)
    xy = st.xy_m
    d_same = np.maximum(np.linalg.norm(xy[st.u[i]] - xy[st.u[j]], axis=1), np.linalg.norm(xy[st.v[i]] - xy[st.v[j]], axis=1))
    d_opp = np.maximum(np.linalg.norm(xy[st.u[i]] - xy[st.v[j]], axis=1), np.linalg.norm(xy[st.v[i]] - xy[st.u[j]], axis=1))
    opposite = d_opp <= d_same if not st.directed else np.ones(len(i), dtype=bool)
    d_ends = np.where(opposite, d_opp, d_same)
    ok = (d_ends <= tolerance_m) & (shapely.hausdorff_distance(st.lines_m[i], st.lines_m[j]) <= tolerance_m)
    i, j, opposite = i[ok], j[ok], opposite[ok]
    far_j_u = np.where(opposite, st.v[j], st.u[j])
    far_j_v = np.where(opposite, st.u[j], st.v[j])
    pairs = np.concatenate([np.column_stack([st.u[i], far_j_u]), np.column_stack([st.v[i], far_j_v])])
    return pairs[pairs[:, 0] != pairs[:, 1]]


def consolidate_labels(xy_m: np.ndarray, u: np.ndarray, v: np.ndarray, tolerance_m: float,
                       links: np.ndarray | None = None) -> np.ndarray:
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
    links : (k, 2) node pairs joined whatever their distance (`dual_carriageway_links`).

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
    links = np.zeros((0, 2), dtype=np.int64) if links is None else np.asarray(links, dtype=np.int64).reshape(-1, 2)
    linked = coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(n, n))
    _, labels = connected_components(streets + coincident + linked, directed=False)
    _, first = np.unique(labels, return_index=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    return relabel[labels]


def cluster_geometry(xy_m: np.ndarray, labels: np.ndarray, tolerance_m: float):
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


def rewire(lines_m: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray, areas: np.ndarray):
    """Move each line's ends to its intersections' centres, dropping the interior vertices that
    lie inside a consolidated junction area next to that end.

    Returns the new lines and the number of interior vertices dropped from each.
    """
    out = lines_m.copy()  # an end at a single node is already on it: only cluster ends move
    dropped = np.zeros(len(lines_m), dtype=np.int64)
    has_area = np.array([x is not None for x in areas], dtype=bool)
    moved = np.flatnonzero(has_area[a] | has_area[b])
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


# --------------------------------------------------------------------------- step 6: bends
def prune_bends(coords_m: np.ndarray, min_length_m: float) -> np.ndarray:
    """The vertices of one chain kept as airway ends: no piece shorter than ``min_length_m``.

    While a piece between two kept vertices is shorter than ``min_length_m`` and one of its ends is
    an interior vertex (a bend), the bend whose removal moves the line least (its distance to the
    chord of its two neighbours) is removed. The chain's two ends are never removed, so a chain
    shorter than ``min_length_m`` becomes one airway.

    Parameters
    ----------
    coords_m : (k, 2) vertices of the chain, metres, its ends first and last.
    min_length_m : shortest airway made at a bend, metres (0: keep every bend).

    Returns
    -------
    (k', 2) the vertices kept.
    """
    c = np.asarray(coords_m, dtype=float)
    if len(c) <= 2 or np.linalg.norm(np.diff(c, axis=0), axis=1).min() >= min_length_m:
        return c
    pts = [(float(x), float(y)) for x, y in c]
    last = len(pts) - 1
    prev = list(range(-1, last))
    nxt = list(range(1, last + 2))
    alive = [True] * len(pts)
    # the shortest piece first, the first along the chain among equals: (length, its first vertex)
    heap = [(math.dist(pts[i], pts[i + 1]), i, i + 1) for i in range(last)]
    heapq.heapify(heap)
    while heap:
        length_m, a, b = heapq.heappop(heap)
        if not (alive[a] and alive[b] and nxt[a] == b):
            continue  # a piece of a bend removed since
        if length_m >= min_length_m:
            break
        cands = [i for i in (a, b) if 0 < i < last]
        if not cands:
            break  # the two ends alone are left
        x = min(cands, key=lambda i: _offset_of(pts[prev[i]], pts[i], pts[nxt[i]]))
        p, q = prev[x], nxt[x]
        alive[x] = False
        nxt[p], prev[q] = q, p
        heapq.heappush(heap, (math.dist(pts[p], pts[q]), p, q))
    return np.array([pt for pt, keep in zip(pts, alive) if keep])


def _offset_of(p: tuple, x: tuple, q: tuple) -> float:
    """Distance from ``x`` to the segment ``[p, q]``."""
    dx, dy = q[0] - p[0], q[1] - p[1]
    t = ((x[0] - p[0]) * dx + (x[1] - p[1]) * dy) / max(dx * dx + dy * dy, SAME_POINT_M**2)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(x[0] - p[0] - t * dx, x[1] - p[1] - t * dy)


# --------------------------------------------------------------------------- step 7: close points
def merge_close_points(xy_m: np.ndarray, is_bend: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Label of each node: a bend within ``tolerance_m`` of another node becomes one node with it.

    Two bends at one place (two streets that share their first metres) would be two airways at
    0°; a bend within an intersection's reach of a junction or of another street's bend is part of
    that intersection. Junction pairs are left to `consolidate_labels` (which keeps junctions apart
    unless a street joins them). Single linkage over STRtree ``dwithin`` pairs.

    Returns
    -------
    (n,) labels 0 .. k-1 in order of each group's first node.
    """
    n = len(xy_m)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    points = shapely.points(xy_m)
    i, j = shapely.STRtree(points).query(points, predicate="dwithin", distance=max(tolerance_m, SAME_POINT_M))
    sel = (i != j) & (is_bend[i] | is_bend[j])
    _, labels = connected_components(coo_matrix((np.ones(int(sel.sum())), (i[sel], j[sel])), shape=(n, n)), directed=False)
    _, first = np.unique(labels, return_index=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    return relabel[labels]


def snap_points_to_airways(xy_m: np.ndarray, edges: np.ndarray, tolerance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes within ``tolerance_m`` of the middle of a foreign airway, to be made a node of it.

    A node that close to an airway it does not end lies inside that airway's intersection zone
    (C3 fails for every design): typically the far end of one carriageway a few metres beside the
    other, which leaves a fork of a fraction of a degree. The node is kept where it is and the
    airway is split there. Only the middle of an airway counts (both ends farther than
    ``tolerance_m`` from the node's projection); pairs from an STRtree ``dwithin`` query.

    Returns
    -------
    (node, airway, t): each node's nearest foreign airway and the position of its projection along
    it (0 at ``edges[airway, 0]``, 1 at the other end); one row per node at most.
    """
    empty = np.zeros(0, dtype=np.int64)
    if not len(edges) or tolerance_m <= 0:
        return empty, empty, np.zeros(0)
    segs = shapely.linestrings(np.stack([xy_m[edges[:, 0]], xy_m[edges[:, 1]]], axis=1))
    node, airway = shapely.STRtree(segs).query(shapely.points(xy_m), predicate="dwithin", distance=tolerance_m)
    foreign = (edges[airway, 0] != node) & (edges[airway, 1] != node)
    node, airway = node[foreign], airway[foreign]
    p, q = xy_m[edges[airway, 0]], xy_m[edges[airway, 1]]
    d = q - p
    length = np.linalg.norm(d, axis=1)
    t = np.einsum("ij,ij->i", xy_m[node] - p, d) / np.maximum(length, SAME_POINT_M) ** 2
    middle = (t * length > tolerance_m) & ((1 - t) * length > tolerance_m)
    node, airway, t = node[middle], airway[middle], t[middle]
    dist = np.linalg.norm(xy_m[node] - (p[middle] + t[:, None] * d[middle]), axis=1)
    order = np.lexsort((dist, node))
    first = np.r_[True, node[order][1:] != node[order][:-1]] if len(order) else np.zeros(0, dtype=bool)
    pick = order[first]
    return node[pick], airway[pick], t[pick]


def contract_short_airways(xy_m: np.ndarray, edges: np.ndarray, min_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge the two ends of every airway shorter than ``min_length_m`` between two non-terminal nodes.

    Such an airway can never hold its two intersections (C1: each is at least the least radius of a
    straight connection, `least_lengths`), so its ends are one intersection. Shortest first; the
    merged node is at the centroid of the nodes it stands for and the airways at it are measured
    again, so a street of short blocks shrinks block by block, not into one point. An airway with a
    dead end (a node of one airway) is left to `clip_stubs`.

    Parameters
    ----------
    xy_m : (n, 2) node positions, metres.
    edges : (m, 2) node indices of the airways.
    min_length_m : shortest airway kept between two non-terminal nodes, metres (0: none merged).

    Returns
    -------
    (labels, xy_m): (n,) group of each node, 0 .. k-1 in order of first node; (k, 2) group positions.
    """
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
    while heap:
        d, p, q = heapq.heappop(heap)
        p, q = find(p), find(q)
        if p == q or q not in adj[p]:
            continue
        if abs(length(p, q) - d) > 1e-9:
            heapq.heappush(heap, (length(p, q), p, q))
            continue
        if d >= min_length_m or len(adj[p]) < 2 or len(adj[q]) < 2:
            continue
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
    roots = np.array([find(i) for i in range(n)], dtype=np.int64)
    _, first, labels = np.unique(roots, return_index=True, return_inverse=True)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    labels = relabel[labels.ravel()]
    out = np.zeros((len(first), 2))
    out[labels] = pos[roots]
    return labels, out


def merge_duplicate_airways(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One airway per pair of nodes; self-loops dropped.

    Parameters
    ----------
    edges : (m, 2) node labels of each airway piece.

    Returns
    -------
    (unique, of): ``unique`` (k, 2) node pairs, smaller label first, sorted; ``of`` (m,) the row
    of ``unique`` each piece became, -1 for a self-loop.
    """
    lo, hi = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    of = np.full(len(edges), -1, dtype=np.int64)
    live = np.flatnonzero(lo != hi)
    if not len(live):
        return np.zeros((0, 2), dtype=np.int64), of
    unique, inverse = np.unique(np.column_stack([lo[live], hi[live]]), axis=0, return_inverse=True)
    of[live] = inverse.ravel()
    return unique, of


# --------------------------------------------------------------------------- the chains
@dataclass(frozen=True, eq=False)
class Chains:
    """The street chains kept after steps 1-5: one per future run of airways between two intersections.

    Attributes
    ----------
    lines_m : (c,) simplified centre lines, metres, from intersection ``a`` to ``b``.
    street_m : (c,) the street centre line each came from (after consolidation, before simplifying).
    a, b : (c,) intersection labels of the ends, ``a < b``.
    members : per chain, the input edge indices it stands for.
    forward : per chain, for each member, whether the street edge runs from ``a`` to ``b``.
    """

    lines_m: np.ndarray
    street_m: np.ndarray
    a: np.ndarray
    b: np.ndarray
    members: tuple
    forward: tuple


@dataclass(frozen=True, eq=False)
class Pieces:
    """Airway pieces of the chains after steps 6-7: nodes (metres) and airways with their chains.

    ``node_xy_m`` (k, 2), ``node_xy_in`` (k, 2) input coordinates, ``is_bend`` (k,),
    ``node_sources`` per node the street-graph node ids, ``node_attrs`` per node the attributes
    copied from its single input node; ``edges`` (m, 2) node indices, ``chains_of`` per airway the
    chain indices it lies on; ``chain_nodes`` per chain its node sequence.
    """

    node_xy_m: np.ndarray
    node_xy_in: np.ndarray
    is_bend: np.ndarray
    node_sources: tuple
    node_attrs: tuple
    edges: np.ndarray
    chains_of: tuple
    chain_nodes: tuple


# --------------------------------------------------------------------------- orchestrator
def prepare(
    raw: RawGraph | nx.Graph,
    crs: str | None = None,
    simplify_tolerance_m: float | None = None,
    consolidate_tolerance_m: float | None = None,
    min_stub_m: float | None = None,
    merge_tolerance_m: float | None = None,
    min_airway_m: float | None = None,
    params: Params | None = None,
) -> PreparedNetwork:
    """Turn a street graph into a network of straight, level airways.

    Parameters
    ----------
    raw : a `RawGraph` from `skydesign.io.read_graph`, or a networkx graph (Graph, DiGraph,
        MultiGraph or MultiDiGraph; attributes typed or all text, as OSMnx writes them).
    crs : CRS of the node coordinates; wins over the graph's ``crs`` attribute. Neither: metres in
        a local frame (but ``lon``/``lat`` node attributes without ``x``/``y`` are EPSG:4326).
    simplify_tolerance_m, consolidate_tolerance_m, merge_tolerance_m, min_stub_m, min_airway_m :
        the `Tolerances`, metres; each one not given comes from ``params`` (`default_tolerances`).
    params : the design parameters the defaults are derived from (default: the paper's).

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
    params = (params or Params()).validated()
    tol = resolve_tolerances(params, simplify_tolerance_m=simplify_tolerance_m, consolidate_tolerance_m=consolidate_tolerance_m,
                             merge_tolerance_m=merge_tolerance_m, min_stub_m=min_stub_m, min_airway_m=min_airway_m)
    if isinstance(raw, nx.Graph):
        raw = RawGraph(graph=raw, path="<graph>", sha256="", declared=frozenset(map(str, raw.nodes)))
    st = read_streets(raw, crs)
    warnings = list(st.warnings)
    counts: dict = {}
    chains, labels, centre = _street_chains(st, tol, counts, warnings, raw.path)
    pieces = _pieces(st, chains, labels, centre, tol, counts)
    graph, airway_m = airway_graph(st, chains, pieces)
    graph.graph.update(_provenance(raw, tol, params))
    summary = PrepareSummary(
        input_nodes=len(st.node_ids),
        input_edges=len(st.u),
        **counts,
        output_nodes=graph.number_of_nodes(),
        output_airways=graph.number_of_edges(),
        min_airway_length_m=float(airway_m.min()) if len(airway_m) else 0.0,
        total_airway_length_m=float(airway_m.sum()),
        max_offset_m=_max_offset(chains, pieces),
        simplify_tolerance_m=tol.simplify_m,
        consolidate_tolerance_m=tol.consolidate_m,
        merge_tolerance_m=tol.merge_m,
        min_stub_m=tol.min_stub_m,
        min_airway_m=tol.min_airway_m,
        crs=st.frame.crs,
        elapsed_s=time.perf_counter() - t0,
    )
    if graph.number_of_edges() == 0:
        raise InputError(_nothing_left(raw.path, st, len(st.u)))
    log.info(summary.line())
    for w in warnings:
        log.warning(w)
    return PreparedNetwork(graph=graph, summary=summary, warnings=tuple(warnings), source=raw.path, sha256=raw.sha256)


def _provenance(raw: RawGraph, tol: Tolerances, params: Params) -> dict:
    """The graph attributes that record where a prepared network came from and how it was made."""
    return {
        "prepared_by": f"skydesign {__version__} prepare",
        "prepared_from": raw.path,
        "prepared_sha256": raw.sha256,
        "simplify_tolerance_m": tol.simplify_m,
        "consolidate_tolerance_m": tol.consolidate_m,
        "merge_tolerance_m": tol.merge_m,
        "min_stub_m": tol.min_stub_m,
        "min_airway_m": tol.min_airway_m,
        "prepared_r_a": float(params.r_a),
        "prepared_r_AW": float(params.r_AW),
        "prepared_h_AW": float(params.h_AW),
        "prepared_r_t": float(params.r_t),
    }


def _street_chains(st: Streets, tol: Tolerances, counts: dict, warnings: list, source: str):
    """Steps 2-5: consolidate, drop self-loops, simplify, merge parallel edges, clip stubs."""
    m_in = len(st.u)
    counts["bent_edges"] = int(np.count_nonzero(shapely.get_num_coordinates(st.lines_m) > 2)) if m_in else 0
    links = dual_carriageway_links(st, tol.merge_m)
    labels = consolidate_labels(st.xy_m, st.u, st.v, tol.consolidate_m, links)
    centre, areas, size = cluster_geometry(st.xy_m, labels, tol.consolidate_m)
    counts.update(clusters_consolidated=int(np.count_nonzero(size > 1)), nodes_consolidated=int((size[size > 1] - 1).sum()),
                  dual_carriageways=len(links) // 2)
    a, b = labels[st.u], labels[st.v]
    loop = a == b
    counts["self_loops_dropped"] = int(np.count_nonzero(loop))
    if m_in:
        long_loops = np.flatnonzero(loop & (shapely.length(st.lines_m) > 2 * max(tol.consolidate_m, tol.simplify_m, 1.0)))
        if len(long_loops):
            shown = ", ".join(_edge_name(st.refs[e]) for e in long_loops[:5])
            warnings.append(f"{source}: {len(long_loops)} street loop(s) that start and end at one intersection were dropped: {shown}")
    keep = np.flatnonzero(~loop)
    lines, dropped_inside = rewire(st.lines_m[keep], a[keep], b[keep], centre, areas)
    a, b = a[keep], b[keep]
    flip = a > b
    if flip.any():
        lines[flip] = shapely.reverse(lines[flip])
    forward = ~flip  # the input edge runs from a to b
    a, b = np.minimum(a, b), np.maximum(a, b)
    street = lines.copy()
    before = shapely.get_num_coordinates(lines)
    lines = shapely.remove_repeated_points(simplify_lines(lines, tol.simplify_m), SAME_POINT_M)  # GEOS recursion bounded
    rep = merge_parallel(lines, a, b, tol.merge_m)
    reps = np.unique(rep)
    # counted on the chains kept (a two-way street's twin would count every vertex twice)
    counts["vertices_simplified"] = int((dropped_inside + before - shapely.get_num_coordinates(lines))[reps].sum())
    fwd_count = np.bincount(rep, weights=forward, minlength=len(rep))[reps]
    all_count = np.bincount(rep, minlength=len(rep))[reps]
    # within a chain, edges of opposite directions pair up as reciprocal twins; the rest are parallel
    recip = np.minimum(fwd_count, all_count - fwd_count).astype(int) if st.directed else np.zeros(len(reps), dtype=int)
    pair_key = a[reps] * (len(centre) + 1) + b[reps]
    counts.update(reciprocal_merged=int(recip.sum()), parallel_merged=int((all_count - 1 - recip).sum()),
                  parallel_kept=int(len(pair_key) - len(np.unique(pair_key))))
    length_m = shapely.length(lines[reps]) if len(reps) else np.zeros(0)
    kept = clip_stubs(a[reps], b[reps], length_m, tol.min_stub_m)
    counts.update(stubs_clipped=int(np.count_nonzero(~kept)), stub_length_clipped_m=float(length_m[~kept].sum()))
    reps = reps[kept]
    order = np.argsort(rep, kind="stable")
    bounds = np.searchsorted(rep[order], reps), np.searchsorted(rep[order], reps, side="right")
    members = tuple(order[lo:hi] for lo, hi in zip(*bounds))
    chains = Chains(lines_m=lines[reps], street_m=street[reps], a=a[reps], b=b[reps],
                    members=tuple(keep[g] for g in members), forward=tuple(forward[g] for g in members))
    return chains, labels, centre


def _pieces(st: Streets, chains: Chains, labels: np.ndarray, centre: np.ndarray, tol: Tolerances, counts: dict) -> Pieces:
    """Steps 6-7: split the chains at their bends (pruned), then merge close points and twice-made airways."""
    used = np.unique(np.concatenate([chains.a, chains.b])) if len(chains.a) else np.zeros(0, dtype=np.int64)
    where = np.full(len(centre), -1, dtype=np.int64)
    where[used] = np.arange(len(used))
    members_of = [[] for _ in range(len(centre))]
    for i, lab in enumerate(labels):
        members_of[lab].append(i)
    xy_m = [centre[used]]
    sources = [[st.node_ids[i] for i in members_of[c]] for c in used]
    attrs = [dict(st.node_attrs[members_of[c][0]]) if len(members_of[c]) == 1 else {} for c in used]
    n = len(used)
    seqs, pruned = [], 0
    for line, ca, cb in zip(chains.lines_m, chains.a, chains.b):
        coords = shapely.get_coordinates(line)
        kept = prune_bends(coords, tol.min_airway_m)
        pruned += len(coords) - len(kept)
        inner = kept[1:-1]
        xy_m.append(inner)
        seqs.append([int(where[ca]), *range(n, n + len(inner)), int(where[cb])])
        n += len(inner)
    xy_m = np.concatenate(xy_m) if xy_m else np.zeros((0, 2))
    is_bend = np.arange(n) >= len(used)
    sources += [[] for _ in range(n - len(used))]
    attrs += [{} for _ in range(n - len(used))]
    counts.update(bends_pruned=pruned, bends_split=int(np.count_nonzero(is_bend)))
    # single junctions keep their exact input coordinates
    xy_in = st.frame.from_m(xy_m) if n else np.zeros((0, 2))
    for row, c in enumerate(used):
        if len(members_of[c]) == 1:
            xy_in[row] = st.xy_in[members_of[c][0]]
    return _merged_pieces(_Nodes(xy_m, xy_in, is_bend, tuple(sources), tuple(attrs)), seqs, st, tol, counts)


@dataclass(frozen=True, eq=False)
class _Nodes:
    """Airway nodes while they are merged: metres, input coordinates, bend flag, street ids, attributes."""

    xy_m: np.ndarray
    xy_in: np.ndarray
    is_bend: np.ndarray
    sources: tuple
    attrs: tuple


def _regroup(nodes: _Nodes, group: np.ndarray, frame, xy_m: np.ndarray | None = None) -> _Nodes:
    """The nodes of each group made one: at ``xy_m`` (per group) if given, else at the mean of the
    group's junctions (of its bends if it has none); a group of one keeps its node as it is."""
    k = int(group.max()) + 1 if len(group) else 0
    size = np.bincount(group, minlength=k)
    junctions = np.bincount(group, weights=~nodes.is_bend, minlength=k)
    if xy_m is None:
        weight = np.where(junctions[group] > 0, (~nodes.is_bend).astype(float), 1.0)
        total = np.bincount(group, weights=weight, minlength=k)
        xy_m = np.column_stack([np.bincount(group, weights=weight * nodes.xy_m[:, d], minlength=k) for d in (0, 1)]) / total[:, None]
    xy_m = np.array(xy_m, dtype=float).reshape(k, 2)
    xy_in = frame.from_m(xy_m) if k else np.zeros((0, 2))
    lone = np.flatnonzero(size[group] == 1)
    xy_in[group[lone]] = nodes.xy_in[lone]
    xy_m[group[lone]] = nodes.xy_m[lone]
    sources: list[list] = [[] for _ in range(k)]
    attrs: list[dict] = [{} for _ in range(k)]
    for i, g in enumerate(group):
        sources[g].extend(nodes.sources[i])
        if size[g] == 1:
            attrs[g] = nodes.attrs[i]
    return _Nodes(xy_m=xy_m, xy_in=xy_in, is_bend=(junctions == 0) & (size == 1), sources=tuple(sources), attrs=tuple(attrs))


def _merged_pieces(nodes: _Nodes, seqs: list, st: Streets, tol: Tolerances, counts: dict) -> Pieces:
    """Step 7 on the split chains: close points merged, nodes beside airways snapped onto them,
    too-short airways contracted; each airway made twice kept once."""
    group = merge_close_points(nodes.xy_m, nodes.is_bend, tol.consolidate_m)
    counts["points_merged"] = len(group) - (int(group.max()) + 1 if len(group) else 0)
    nodes = _regroup(nodes, group, st.frame)
    seqs = [_dedup_runs([int(group[s]) for s in seq]) for seq in seqs]
    counts.update(points_snapped=0, short_airways_contracted=0)
    for _ in range(MERGE_ROUNDS):  # a contraction can put a node beside another airway, and so on
        seqs, snapped = _snap_chains(nodes.xy_m, seqs, tol.consolidate_m)
        group, xy_m = contract_short_airways(nodes.xy_m, _unique_pieces(seqs), tol.min_airway_m)
        counts["points_snapped"] += snapped
        counts["short_airways_contracted"] += len(group) - len(xy_m)
        nodes = _regroup(nodes, group, st.frame, xy_m)
        seqs = [_dedup_runs([int(group[s]) for s in seq]) for seq in seqs]
        if not snapped and len(group) == len(xy_m):
            break
    pieces = [(p, q, c) for c, seq in enumerate(seqs) for p, q in itertools.pairwise(seq)]
    edges = np.array([(p, q) for p, q, _ in pieces], dtype=np.int64).reshape(-1, 2)
    unique, of = merge_duplicate_airways(edges)
    # contraction can leave a dead end shorter than a stub: clipped as in step 5
    short_end = clip_stubs(unique[:, 0], unique[:, 1], np.linalg.norm(nodes.xy_m[unique[:, 0]] - nodes.xy_m[unique[:, 1]], axis=1),
                           tol.min_stub_m)
    counts["stubs_clipped"] += int(np.count_nonzero(~short_end))
    row_of = np.where(short_end, np.cumsum(short_end) - 1, -1)
    of = np.where(of >= 0, row_of[np.maximum(of, 0)], -1)
    unique = unique[short_end]
    chains_of: list[list] = [[] for _ in range(len(unique))]
    for (_, _, c), row in zip(pieces, of):
        if row >= 0 and c not in chains_of[row]:
            chains_of[row].append(c)
    counts["airways_merged"] = int(np.count_nonzero(of >= 0) - len(unique) - _repeats_within_chain(pieces, of))
    used = np.zeros(len(nodes.xy_m), dtype=bool)
    used[unique.ravel()] = True
    remap = np.cumsum(used) - 1
    kept = np.flatnonzero(used)
    return Pieces(
        node_xy_m=nodes.xy_m[used], node_xy_in=nodes.xy_in[used], is_bend=nodes.is_bend[used],
        node_sources=tuple(nodes.sources[g] for g in kept), node_attrs=tuple(nodes.attrs[g] for g in kept),
        edges=remap[unique], chains_of=tuple(chains_of),
        chain_nodes=tuple([int(remap[s]) for s in seq if used[s]] for seq in seqs),
    )


def _unique_pieces(seqs: list) -> np.ndarray:
    """(m, 2) the distinct node pairs, smaller first, of consecutive nodes of the chains."""
    pairs = [(p, q) for seq in seqs for p, q in itertools.pairwise(seq) if p != q]
    if not pairs:
        return np.zeros((0, 2), dtype=np.int64)
    return np.unique(np.sort(np.array(pairs, dtype=np.int64), axis=1), axis=0)


def _dedup_runs(seq: list) -> list:
    """A node sequence without consecutive repeats (pieces that point merging made self-loops)."""
    return [x for i, x in enumerate(seq) if i == 0 or x != seq[i - 1]]


def _snap_chains(xy_m: np.ndarray, seqs: list, tolerance_m: float) -> tuple[list, int]:
    """Insert into the chains' node sequences the nodes `snap_points_to_airways` finds beside them.

    Returns the new sequences and the number of nodes snapped.
    """
    pieces = [(p, q) for seq in seqs for p, q in itertools.pairwise(seq)]
    if not pieces:
        return seqs, 0
    edges = np.unique(np.sort(np.array(pieces, dtype=np.int64), axis=1), axis=0)
    node, airway, t = snap_points_to_airways(xy_m, edges, tolerance_m)
    if not len(node):
        return seqs, 0
    inserted: dict = {}
    for n_, e, tt in sorted(zip(node.tolist(), airway.tolist(), t.tolist()), key=lambda r: r[2]):
        inserted.setdefault(tuple(edges[e]), []).append(n_)
    out = []
    for seq in seqs:
        new = [seq[0]]
        for p, q in itertools.pairwise(seq):
            if (p, q) in inserted:
                new += inserted[(p, q)]
            elif (q, p) in inserted:
                new += inserted[(q, p)][::-1]
            new.append(q)
        out.append(_dedup_runs(new))
    return out, len(node)


def _repeats_within_chain(pieces, of) -> int:
    """Airway pieces that repeat an earlier piece of the same chain (a chain folding back on a merged point)."""
    seen, n = set(), 0
    for (_, _, c), row in zip(pieces, of):
        if row >= 0:
            n += (row, c) in seen
            seen.add((row, c))
    return n


def _max_offset(chains: Chains, pieces: Pieces) -> float:
    """The farthest a street centre line lies from the airways made of it (Hausdorff), metres."""
    if not len(chains.street_m):
        return 0.0
    made = np.array([shapely.linestrings(pieces.node_xy_m[s]) if len(s) > 1 else shapely.points(pieces.node_xy_m[s[0]])
                     for s in pieces.chain_nodes if len(s)], dtype=object)
    streets = chains.street_m[[len(s) > 0 for s in pieces.chain_nodes]]
    return float(np.max(shapely.hausdorff_distance(streets, made))) if len(made) else 0.0


# --------------------------------------------------------------------------- step 8: the graph
def stable_order(xy_m: np.ndarray) -> np.ndarray:
    """Rank of each point west to east (then south to north), positions rounded to the millimetre."""
    r = np.round(np.asarray(xy_m, dtype=float), 3)
    order = np.lexsort((np.arange(len(r)), r[:, 1], r[:, 0]))
    rank = np.empty(len(r), dtype=np.int64)
    rank[order] = np.arange(len(r))
    return rank


def airway_graph(st: Streets, chains: Chains, pieces: Pieces) -> tuple[nx.Graph, np.ndarray]:
    """The nx.Graph of straight airways with short ids (``n1`` ..., ``a1`` ...) and street attributes.

    Returns the graph and the airway lengths, metres.
    """
    G = nx.Graph()
    G.graph.update(st.graph_attrs)
    if st.frame.crs is not None:
        G.graph["crs"] = st.frame.crs
    rank = stable_order(pieces.node_xy_m)
    ids = [f"n{r + 1}" for r in rank]
    edges = np.sort(rank[pieces.edges], axis=1) if len(pieces.edges) else pieces.edges
    order = np.lexsort((edges[:, 1], edges[:, 0])) if len(edges) else np.zeros(0, dtype=np.int64)
    chain_attrs = [_chain_attrs(st, chains, c, ids, pieces) for c in range(len(chains.a))]
    street_names: list[set] = [set() for _ in range(len(ids))]
    for row, (p, q) in enumerate(pieces.edges):
        for c in pieces.chains_of[row]:
            for name in chain_attrs[c].get("_names", ()):
                street_names[p].add(str(name))
                street_names[q].add(str(name))
    degree = np.bincount(pieces.edges.ravel(), minlength=len(ids))
    bend_streets: dict = {}
    for c, seq in enumerate(pieces.chain_nodes):
        for i in seq[1:-1]:
            bend_streets.setdefault(i, json.dumps(chain_attrs[c]["source_edges"], default=str))
    for i in np.argsort(rank, kind="stable"):
        attrs = {k: str(v) for k, v in pieces.node_attrs[i].items() if k not in _NODE_ATTRS_DROPPED and v is not None}
        x, y = pieces.node_xy_in[i]
        attrs.update(x=float(x), y=float(y), role="bend" if pieces.is_bend[i] and degree[i] == 2 else "junction",
                     source_nodes=json.dumps(pieces.node_sources[i], default=str))
        if street_names[i]:
            attrs["streets"] = "; ".join(sorted(street_names[i]))
        if attrs["role"] == "bend" and i in bend_streets:
            attrs["source_edges"] = bend_streets[i]
        G.add_node(ids[i], **attrs)
    length_m = np.linalg.norm(pieces.node_xy_m[pieces.edges[:, 0]] - pieces.node_xy_m[pieces.edges[:, 1]], axis=1) \
        if len(pieces.edges) else np.zeros(0)
    for k, row in enumerate(order):
        p, q = pieces.edges[row]
        attrs = _airway_attrs([chain_attrs[c] for c in pieces.chains_of[row]])
        G.add_edge(ids[p], ids[q], id=f"a{k + 1}", **attrs, length_m=float(length_m[row]))
    return G, length_m


def _chain_attrs(st: Streets, chains: Chains, c: int, ids: list, pieces: Pieces) -> dict:
    """Street attributes of chain ``c``: its source edges, ids, names, classes and direction."""
    src = chains.members[c]
    names, osmids, highways = [], [], []
    for i in src:
        d = st.edge_attrs[i]
        for target, attr in ((names, "name"), (osmids, "osmid"), (highways, "highway")):
            for item in _as_list(d.get(attr)):
                if item is not None and item not in target:
                    target.append(item)
    directions = {bool(f) for f in chains.forward[c]}
    oneway = len(directions) == 1 if st.directed else any(_truthy(st.edge_attrs[i].get("oneway")) for i in src)
    seq = pieces.chain_nodes[c]
    ends = (ids[seq[0]], ids[seq[-1]]) if seq else ("", "")
    out = {"source_edges": [list(st.refs[i]) for i in src], "chain": f"{ends[0]}~{ends[1]}", "oneway": bool(oneway),
           "_names": names, "_osmids": osmids, "_highways": highways}
    if oneway and st.directed:
        out["oneway_from"] = ends[0] if True in directions else ends[1]
    return out


def _airway_attrs(chain_attrs: list) -> dict:
    """Edge attributes of one airway from the attributes of the chains it lies on (usually one)."""
    first = chain_attrs[0]
    merged: dict = {"source_edges": [], "_names": [], "_osmids": [], "_highways": []}
    for ca in chain_attrs:
        for key, values in merged.items():
            values += [x for x in ca[key] if x not in values]
    out = {"source_edges": json.dumps(merged["source_edges"], default=str),
           "chain": "; ".join(dict.fromkeys(ca["chain"] for ca in chain_attrs)),
           "oneway": bool(first["oneway"]) and len(chain_attrs) == 1}
    if out["oneway"] and "oneway_from" in first:
        out["oneway_from"] = first["oneway_from"]
    if merged["_names"]:
        out["name"] = "; ".join(map(str, merged["_names"]))
    if merged["_osmids"]:
        out["osmid"] = json.dumps(merged["_osmids"], default=str)
    if merged["_highways"]:
        out["highway"] = "; ".join(map(str, merged["_highways"]))
    return out


def write_prepared(path: str | Path, prepared: PreparedNetwork) -> None:
    """Write the prepared airway graph as GraphML, atomically; never over its input file."""
    if not prepared.source.startswith("<"):
        refuse_overwriting_input(path, prepared.source)
    write_text_atomic(path, graphml_text(prepared.graph))
