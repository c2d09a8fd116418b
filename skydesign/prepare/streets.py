"""Step 1: the street graph as arrays in ground metres (`read_streets`).

Node positions (``x``/``y``, or ``lon``/``lat``) and edge centre lines (WKT or shapely
``geometry``, else the straight segment) from typed or all-text attributes of a Graph, DiGraph,
MultiGraph or MultiDiGraph, projected to ground metres in the local frame of `skydesign.crs` (as
`~skydesign.network.build_network` does); geometry ends are snapped onto their nodes. Every length
is recomputed from the projected geometry; an input ``length`` is never used.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass

import numpy as np
import shapely

from skydesign import crs as frames
from skydesign.crs import LocalFrame
from skydesign.errors import InputError
from skydesign.io import RawGraph


#: Geometry ends farther than this from their nodes are reported (they are snapped either way).
SNAP_WARN_M = 1.0
_GRAPH_ATTRS_DROPPED = frozenset({"node_default", "edge_default"})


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


def as_list(value) -> list:
    value = parse_value(value)
    if value is None:
        return []
    if isinstance(value, (list, tuple, set)):
        return list(value)
    return [value]


def truthy(value) -> bool:
    return any(v is True or str(v).strip().lower() in ("true", "yes", "1", "-1") for v in as_list(value))


def _number(value) -> float:
    if value is None or isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def read_streets(raw: RawGraph, crs: str | None) -> Streets:
    """Nodes and oriented edge centre lines of a street graph, in metres; every problem at once."""
    G = raw.graph
    problems: list[str] = []
    warnings: list[str] = []
    graph_attrs = {k: v for k, v in G.graph.items() if k not in _GRAPH_ATTRS_DROPPED}
    x_name, y_name = frames.coordinate_names(d for _, d in G.nodes(data=True))
    xy_in = _node_positions(raw, x_name, y_name, problems)
    _warn_about_z(raw, warnings)
    frame = _street_frame(raw.path, crs, graph_attrs.get("crs"), xy_in, x_name == "lon", warnings, problems)
    u, v, refs, attrs, wkt, geoms = _edge_records(G)
    if problems:
        raise InputError([f"{raw.path}: {p}" for p in problems])
    xy_m = frame.to_m(xy_in) if len(xy_in) else xy_in
    lines_m = _edge_lines(raw.path, xy_m, u, v, refs, wkt, geoms, frame, warnings)
    return Streets(
        node_ids=tuple(str(n) for n in G.nodes),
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


def _node_positions(raw: RawGraph, x_name: str, y_name: str, problems: list) -> np.ndarray:
    """(n, 2) input coordinates of the nodes; an undeclared node or a missing number is a problem."""
    xy_in = np.full((raw.graph.number_of_nodes(), 2), np.nan)
    for i, (node, data) in enumerate(raw.graph.nodes(data=True)):
        if str(node) not in raw.declared:
            problems.append(f"an edge refers to node {str(node)!r}, which is not declared: add <node id=\"{node}\"> with x and y, or remove the edge")
            continue
        x, y = _number(data.get(x_name)), _number(data.get(y_name))
        if not (math.isfinite(x) and math.isfinite(y)):
            problems.append(f"node {str(node)!r} has {x_name} = {data.get(x_name)!r}, {y_name} = {data.get(y_name)!r}: give both as numbers in the CRS's units")
        xy_in[i] = (x, y)
    return xy_in


def _warn_about_z(raw: RawGraph, warnings: list) -> None:
    """Node altitudes that differ are ignored (the prepared airways are level): say so."""
    z = np.array([_number(d.get("z")) for _, d in raw.graph.nodes(data=True)])
    if np.isfinite(z).any() and np.nanmax(z) - np.nanmin(z) > 1e-3:
        warnings.append(
            f"{raw.path}: node z values from {np.nanmin(z):g} to {np.nanmax(z):g} are ignored: the prepared "
            "airways are all at one altitude (set the graph attribute altitude to choose it)"
        )


def _street_frame(source: str, crs: str | None, file_crs, xy_in: np.ndarray, lonlat: bool, warnings: list,
                  problems: list) -> LocalFrame:
    """The local ground frame of the nodes (`skydesign.crs.input_crs` says which CRS)."""
    crs_text, said = frames.input_crs(source, crs, file_crs, xy_in, lonlat)
    warnings.extend(said)
    try:
        return frames.local_frame(crs_text, xy_in, lonlat=lonlat)
    except InputError as err:
        problems.extend(err.problems)
        return LocalFrame()


def _edge_records(G) -> tuple:
    """Per edge: end node indices ``u``, ``v``, its reference, attributes, WKT text and shapely geometry."""
    index = {n: i for i, n in enumerate(G.nodes)}
    multi = G.is_multigraph()
    edge_iter = G.edges(keys=True, data=True) if multi else ((p, q, None, d) for p, q, d in G.edges(data=True))
    u_list: list[int] = []
    v_list: list[int] = []
    refs: list[list] = []
    attrs: list[dict] = []
    wkt: list[str | None] = []
    geoms: list[shapely.Geometry | None] = []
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
    return np.asarray(u_list, dtype=np.int64), np.asarray(v_list, dtype=np.int64), refs, attrs, wkt, geoms


def edge_name(ref) -> str:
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
        for k, g in zip(has_wkt, parsed):
            geoms[k] = g
            if g is None:
                problems.append(f"edge {edge_name(refs[k])} has geometry {wkt[k][:60]!r}, which is not WKT: give a LINESTRING or remove the attribute")
    for e, g in enumerate(geoms):
        if g is None:
            continue
        if g.geom_type == "MultiLineString":
            merged = shapely.line_merge(g)
            if merged.geom_type == "LineString":
                geoms[e] = g = merged
        if g.geom_type != "LineString" or g.is_empty:
            problems.append(f"edge {edge_name(refs[e])} has a {g.geom_type} geometry: a street's geometry is one LINESTRING")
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
                f"(worst {off.max():.1f} m, edge {edge_name(refs[worst])}); their ends were moved onto the nodes"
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
        raise InputError([f"{source}: edge {edge_name(refs[k])} has a geometry vertex that is not a finite point "
                          "(NaN or infinity in the WKT, or off the CRS's area): fix the vertex or remove the geometry"
                          for k in bad[:10]] + more)
