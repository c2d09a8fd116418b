"""GeoJSON export of a design's volumes, for QGIS and web maps.

One FeatureCollection; every feature has a ``feature`` property naming its layer:

- ``intersection``: the cylinder's footprint (polygon); id, kind, r_IT, h_IT, z range, binding rule;
- ``carriageway``: two polygons per level airway, the side strips of width ``r_AW`` either side of
  the isolation strip, cut by the intersection polygons; airway ``u``, ``v``, ``side`` (``right``
  carries ``u`` → ``v``, ``left`` carries ``v`` → ``u``; keep right), ``from``/``to``, r_AW, r_IS,
  length, z range;
- ``isolation_strip``: the strip of width ``r_IS`` between them, cut the same way;
- ``connector``: the footprint (radius ``D/2``) of a vertical connector;
- ``airway``: the centre line, with the width the airway can host (``max_r_AW``) when known and the
  cause of its failures (`skydesign.sizing.diagnosis`);
- ``violation``: where a check fails: a point at the node (P3, P4, T, V, C4), the centre line of
  the airway (C1, P1), or the shortest line between the two places (P2, C2, C3, X); rule, label,
  place (in street names, where the network has them), required, actual, message, fix, cause.

Airway features carry the street ids of a prepared network (``source_edges``, ``osmid``,
``name``, ``chain``, ``highway``) and intersections their ``source_nodes``/``osmid``.

Circles are regular polygons of `GEOJSON_CIRCLE_VERTICES` vertices *circumscribed* about the true
circle (their edges are at most ``r (1/cos(π/k) - 1)`` = 0.5 % of ``r`` outside it). The same polygon is
the intersection and the cut of the carriageways and strips, so the pieces of an airway tile without
overlap and their union contains every true volume.

Coordinates (RFC 7946): with ``crs="wgs84"`` (the default) they are WGS 84 longitude/latitude,
transformed by pyproj from the input's CRS, and there is no ``crs`` member. With ``crs="input"``
they stay in the input's CRS and units, and a ``crs`` member (the GeoJSON 2008 form, which QGIS and
GDAL read) names it, e.g. ``urn:ogc:def:crs:EPSG::32635``. An input without a CRS (metres in a local
frame) cannot be placed on the earth: its x/y are written as they are, with a warning and
``skydesign.coordinates`` saying so. Degrees are rounded to 1e-7 (about 1 cm), other units to 1e-3.

Vectorised: the shapes are shapely 2 array operations and the geometry text comes from
``shapely.to_geojson``; only the properties are built per feature.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np
import shapely
from pyproj import CRS

from skydesign import __version__
from skydesign.certify import airway_requirements, node_requirements
from skydesign.errors import InputError
from skydesign.export.json import violation_places
from skydesign.io import gc_paused
from skydesign.network import KIND_NAMES

log = logging.getLogger("skydesign")

#: Vertices of the polygons that stand for circles in the export.
GEOJSON_CIRCLE_VERTICES = 32
#: ``wgs84``: RFC 7946 longitude/latitude; ``input``: the input's CRS with a ``crs`` member.
CRS_CHOICES = ("wgs84", "input")
#: Decimals of the written coordinates: degrees (1e-7 deg ~ 1 cm) and linear units (mm, or 1e-3 ft).
DEGREE_DECIMALS = 7
LINEAR_DECIMALS = 3
#: Edge / node attributes of a prepared network copied to the features (the ids of the streets).
STREET_EDGE_ATTRS = ("source_edges", "osmid", "name", "chain", "highway")
STREET_NODE_ATTRS = ("source_nodes", "osmid")
WGS84 = CRS.from_epsg(4326)
#: Airways whose carriageways and strips `airway_pieces` builds at once; features `_text` writes at once.
PIECES_BLOCK = 8192
TEXT_BLOCK = 16384


# --------------------------------------------------------------------------- shapes (local metres)
def circle_polygons(center_xy: np.ndarray, radius: np.ndarray, k: int = GEOJSON_CIRCLE_VERTICES) -> np.ndarray:
    """Regular ``k``-gons circumscribed about the circles (centre, radius), counter-clockwise."""
    center_xy = np.asarray(center_xy, dtype=float).reshape(-1, 2)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (len(center_xy),))
    angles = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) / math.cos(math.pi / k)
    coords = center_xy[:, None, :] + radius[:, None, None] * ring[None, :, :]
    coords = np.concatenate([coords, coords[:, :1]], axis=1)
    return shapely.polygons(coords)


def circle_rings(center_xy: np.ndarray, radius: np.ndarray, k: int = GEOJSON_CIRCLE_VERTICES) -> np.ndarray:
    """(n, k, 2) vertices of `circle_polygons` (without the closing vertex)."""
    angles = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) / math.cos(math.pi / k)
    return np.asarray(center_xy, dtype=float)[:, None, :] + np.asarray(radius, dtype=float)[:, None, None] * ring[None, :, :]


class _End:
    """The polygon at one end of each airway, in the airway's frame (x along it, y along the right normal)."""

    def __init__(self, ring, origin, t, nrm, centre_x, facing):
        rel = ring - origin[:, None, :]
        self.ring, self.facing, self.centre_x = ring, facing, centre_x
        self.X = np.einsum("qkd,qd->qk", rel, t)
        self.Y = np.einsum("qkd,qd->qk", rel, nrm)
        self.X1, self.Y1 = np.roll(self.X, -1, axis=1), np.roll(self.Y, -1, axis=1)
        self.W1 = np.roll(ring, -1, axis=1)
        self.side = facing * (self.X - centre_x[:, None]) > 0.0

    def crossing(self, level):
        """Where the facing boundary crosses y = level: world point, local x, and whether it does."""
        X, Y, X1, Y1 = self.X, self.Y, self.X1, self.Y1
        lv = level[:, None]
        hit = ((Y - lv) * (Y1 - lv) <= 0.0) & (Y != Y1)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(hit, (lv - Y) / (Y1 - Y), 0.0)
        xc = X + f * (X1 - X)
        score = np.where(hit, self.facing * (xc - self.centre_x[:, None]), -np.inf)
        j = np.argmax(score, axis=1)
        rows = np.arange(len(X))
        w0 = self.ring[rows, j]
        return w0 + f[rows, j][:, None] * (self.W1[rows, j] - w0), xc[rows, j], score[rows, j] >= 0.0


def airway_pieces(design, level, rings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right and left carriageways and isolation strips of the level airways ``level``, each minus the
    polygons of its two intersections (``rings``: `circle_rings` of every node).

    A piece is a band ``lo <= y <= hi`` across the centre line (y along the right normal). Where both
    end polygons hold the band's whole width (the node's true radius at least ``max(|lo|, |hi|)``,
    so every chord across the band contains the node) the piece is the polygon between the facing
    boundaries of the two, built from their vertices and edge crossings: no boolean operation, and
    the same result as GEOS's difference (a test checks it). Any other airway (an invalid or crowded
    design) falls back to GEOS: the band's rectangle minus the union of the two polygons.

    Built `PIECES_BLOCK` airways at a time (each piece depends on its airway alone), so the per-vertex
    work arrays stay bounded whatever the size of the network.
    """
    level = np.asarray(level, dtype=np.int64)
    blocks = [_pieces_block(design, level[i:i + PIECES_BLOCK], rings) for i in range(0, len(level), PIECES_BLOCK)]
    if not blocks:
        right, left, strips = (np.zeros(0, dtype=object) for _ in range(3))
    else:
        right, left, strips = (np.concatenate([b[k] for b in blocks]) for k in range(3))
    return right, left, strips


def _pieces_block(design, level, rings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    net = design.network
    u, v = net.edges[level, 0], net.edges[level, 1]
    a, b = net.xyz[u, :2], net.xyz[v, :2]
    L = net.length_m[level]
    t = (b - a) / np.maximum(L, 1e-300)[:, None]
    nrm = np.stack([t[:, 1], -t[:, 0]], axis=1)  # right normal, as geometry.carriageway_rectangles
    ends = (_End(rings[u], a, t, nrm, np.zeros(len(level)), 1.0), _End(rings[v], a, t, nrm, L, -1.0))
    half = design.r_IS[level] / 2.0
    outer = half + design.r_AW[level]
    cross = {name: [end.crossing(lv) for end in ends] for name, lv in (("-o", -outer), ("-h", -half), ("+h", half), ("+o", outer))}
    bands = (("+h", "+o", half, outer), ("-o", "-h", -outer, -half), ("-h", "+h", -half, half))
    right, left, strips = (_band(design, u, v, a, b, nrm, rings, ends, cross[lo_key], cross[hi_key], lo, hi)
                           for lo_key, hi_key, lo, hi in bands)
    return right, left, strips


def _band(design, u, v, a, b, nrm, rings, ends, c_lo, c_hi, lo, hi) -> np.ndarray:
    eu, ev = ends
    (ul, uxl, uok_l), (vl, vxl, vok_l) = c_lo
    (uh, uxh, uok_h), (vh, vxh, vok_h) = c_hi
    reach = np.maximum(np.abs(lo), np.abs(hi))
    fast = ((design.r_IT[u] >= reach) & (design.r_IT[v] >= reach) & uok_l & uok_h & vok_l & vok_h
            & (uxl < vxl) & (uxh < vxh))
    k = rings.shape[1]
    q = len(u)
    uin = (eu.Y > lo[:, None]) & (eu.Y < hi[:, None]) & eu.side
    vin = (ev.Y > lo[:, None]) & (ev.Y < hi[:, None]) & ev.side
    rows = np.arange(q)[:, None]
    vorder = np.argsort(np.where(vin, ev.Y, np.inf), axis=1, kind="stable")
    uorder = np.argsort(np.where(uin, -eu.Y, np.inf), axis=1, kind="stable")
    # ring: u at y=lo, v at y=lo, v's boundary up, v at y=hi, u at y=hi, u's boundary down, close
    slots = np.empty((q, 2 * k + 5, 2))
    keep = np.ones((q, 2 * k + 5), dtype=bool)
    slots[:, 0], slots[:, 1] = ul, vl
    slots[:, 2:2 + k] = ev.ring[rows, vorder]
    keep[:, 2:2 + k] = np.take_along_axis(vin, vorder, axis=1)
    slots[:, 2 + k], slots[:, 3 + k] = vh, uh
    slots[:, 4 + k:4 + 2 * k] = eu.ring[rows, uorder]
    keep[:, 4 + k:4 + 2 * k] = np.take_along_axis(uin, uorder, axis=1)
    slots[:, 4 + 2 * k] = ul
    out = np.empty(q, dtype=object)
    if fast.any():
        where = np.flatnonzero(fast)
        kw = keep[where]
        count = kw.sum(axis=1)
        polys = shapely.polygons(shapely.linearrings(slots[where][kw], indices=np.repeat(np.arange(len(where)), count)))
        good = shapely.is_valid(polys) & (shapely.area(polys) > 0.0)
        out[where[good]] = polys[good]
        fast[where[~good]] = False
    slow = np.flatnonzero(~fast)
    if len(slow):
        n_lo, n_hi = nrm[slow] * lo[slow, None], nrm[slow] * hi[slow, None]
        a_s, b_s = a[slow], b[slow]
        rect = shapely.polygons(np.stack([a_s + n_lo, b_s + n_lo, b_s + n_hi, a_s + n_hi, a_s + n_lo], axis=1))
        closed_u = np.concatenate([rings[u[slow]], rings[u[slow], :1]], axis=1)
        closed_v = np.concatenate([rings[v[slow]], rings[v[slow], :1]], axis=1)
        out[slow] = shapely.difference(rect, shapely.union(shapely.polygons(closed_u), shapely.polygons(closed_v)))
    return out


def strip_rectangles(design) -> np.ndarray:
    """(m,) isolation-strip rectangles (width ``r_IS`` about the centre line, full length)."""
    net = design.network
    a = net.xyz[net.edges[:, 0], :2]
    b = net.xyz[net.edges[:, 1], :2]
    t = b - a
    t = t / np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
    n = np.stack([t[:, 1], -t[:, 0]], axis=1) * (design.r_IS / 2.0)[:, None]
    return shapely.polygons(np.stack([a + n, b + n, b - n, a - n, a + n], axis=1))


def centre_lines(network) -> np.ndarray:
    a = network.xyz[network.edges[:, 0], :2]
    b = network.xyz[network.edges[:, 1], :2]
    return shapely.linestrings(np.stack([a, b], axis=1))


# --------------------------------------------------------------------------- coordinates
def output_crs(network, crs: str = "wgs84") -> tuple[CRS | None, bool]:
    """The CRS the coordinates are written in (None: the input's local metres) and whether the
    file needs a ``crs`` member (``crs="input"`` with an input CRS other than WGS 84)."""
    if crs not in CRS_CHOICES:
        raise InputError(f"--geojson-crs must be one of {', '.join(CRS_CHOICES)}, not {crs!r}")
    if network.crs is None:
        return None, False
    source = CRS.from_user_input(network.crs)
    if crs == "wgs84" or source == WGS84:
        return WGS84, False
    return source, True


def crs_member(target: CRS) -> dict:
    """The GeoJSON 2008 ``crs`` member (read by GDAL/QGIS) naming ``target``."""
    code = target.to_epsg(min_confidence=70)
    name = f"urn:ogc:def:crs:EPSG::{code}" if code else target.to_wkt()
    return {"type": "name", "properties": {"name": name}}


def to_output(network, geoms: np.ndarray, target: CRS | None) -> np.ndarray:
    """Geometries in local metres -> the output coordinates (vectorised over every vertex)."""
    if not len(geoms):
        return geoms
    xy = shapely.get_coordinates(geoms)
    out = network.to_input_crs(xy) if target is None else network.frame.to_crs(xy, target)
    decimals = DEGREE_DECIMALS if target is not None and target.is_geographic else LINEAR_DECIMALS
    return shapely.set_coordinates(geoms, np.round(out, decimals))


# --------------------------------------------------------------------------- properties
_DUMPS = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode
_QUOTE = json.encoder.encode_basestring


class _Column:
    """One property over a layer's features: Python values, their JSON text (``kind="text"``), or a
    numpy array of rounded numbers (``"number"``) or booleans (``"bool"``) encoded when written."""

    def __init__(self, values, kind: str = "python"):
        self.values = values
        self.kind = kind

    def take(self, index) -> "_Column":
        if len(index) == len(self.values):
            return self
        if self.kind in ("number", "bool"):
            return _Column(self.values[index], self.kind)
        return _Column([self.values[i] for i in index], self.kind)

    def encoded_values(self, start: int = 0, stop: int | None = None) -> list:
        """The JSON text of values ``start:stop``."""
        values = self.values[start:stop]
        if self.kind == "text":
            return values
        if self.kind == "number":  # NaN and infinities become null (one JSON dump)
            finite = np.isfinite(values)
            text = json.dumps(np.where(finite, values, 0.0).tolist())[1:-1]
            out = np.array(text.split(", ") if text else [], dtype=object)
            out[~finite] = "null"
            return out.tolist()
        if self.kind == "bool":
            return np.where(values, "true", "false").tolist()
        # strings straight through the C quoting that JSONEncoder.encode calls for them (same text)
        return [_QUOTE(v) if type(v) is str else "null" if v is None else _DUMPS(v) for v in values]


def _nums(values, digits: int = 6) -> _Column:
    """A numeric column, rounded; NaN and infinities are written as null."""
    return _Column(np.round(np.asarray(values, dtype=float), digits), "number")


def _bools(values) -> _Column:
    return _Column(np.asarray(values, dtype=bool), "bool")


def _edge_attrs(network) -> list[dict]:
    """Per airway, the street ids the prepared network carries (first input edge)."""
    G = network.graph
    out: list[dict] = [{} for _ in range(network.n_airways)]
    if G is None:
        return out
    multi = G.is_multigraph()
    for e, refs in enumerate(network.edge_refs):
        ref = refs[0]
        data = G.edges[ref] if multi else G.edges[ref[0], ref[1]]
        out[e] = {k: str(data[k]) for k in STREET_EDGE_ATTRS if data.get(k) is not None}
    return out


def _node_attrs(network) -> list[dict]:
    G = network.graph
    out: list[dict] = [{} for _ in range(network.n_nodes)]
    if G is None:
        return out
    by_str = None
    for i, node in enumerate(network.node_ids):
        if node in G.nodes:
            data = G.nodes[node]
        else:
            by_str = by_str or {str(n): n for n in G.nodes}
            data = G.nodes[by_str[node]] if node in by_str else {}
        out[i] = {k: str(data[k]) for k in STREET_NODE_ATTRS if data.get(k) is not None}
    return out


# --------------------------------------------------------------------------- violations
def _violation_places(violations, airway_lines, node_points, inter_polys, cw_polys, conn_polys):
    """Per violation, the two geometries its place is between (equal for a single place)."""
    empty = shapely.Point()

    def volume(ref):
        if ref.airway < 0:
            return inter_polys[ref.node]
        if ref.side < 0:
            return conn_polys.get(ref.airway, airway_lines[ref.airway])
        poly = cw_polys[ref.side].get(ref.airway)
        return airway_lines[ref.airway] if poly is None or shapely.is_empty(poly) else poly

    firsts, seconds = [], []
    for v in violations:
        node = v.nodes[0] if len(v.nodes) == 1 else None
        e = v.airways[0] if len(v.airways) == 1 else None
        if v.rule == "X" and len(v.volumes) == 2:
            a, b = (volume(x) for x in v.volumes)
        elif len(v.nodes) == 2:
            a, b = (node_points[x] for x in v.nodes)
        elif v.rule == "P2" and len(v.airways) == 2:
            a, b = (airway_lines[x] for x in v.airways)
        elif v.rule == "C3" and node is not None and e is not None:
            a, b = node_points[node], airway_lines[e]
        elif node is not None:
            a = b = node_points[node]
        elif e is not None:
            a = b = airway_lines[e]
        elif v.airways:
            a = b = airway_lines[v.airways[0]]
        else:
            a = b = empty
        firsts.append(a)
        seconds.append(b)
    first = np.array(firsts, dtype=object)
    second = np.array(seconds, dtype=object)
    pair = np.array([a is not b for a, b in zip(first, second)], dtype=bool)
    out = first.copy()
    if pair.any():
        line = shapely.shortest_line(first[pair], second[pair])
        short = shapely.length(line) < 1e-9
        if short.any():  # the two places touch: a point where they do
            line[short] = shapely.get_point(line[short], 0)
        out[pair] = line
    return out


# --------------------------------------------------------------------------- the collection
class _Layers:
    """The layers of the export: (geometries, {property: column}, per-row street ids or None) each."""

    def __init__(self) -> None:
        self.layers: list = []

    def add(self, name, geoms, columns, extras=None) -> int:
        """Add the features of ``geoms`` that are not empty; returns how many were empty."""
        keep = np.flatnonzero(~shapely.is_empty(geoms))
        cols = {"feature": _Column(['"' + name + '"'] * len(keep), "text")}
        for key, col in columns.items():
            cols[key] = col.take(keep)
        self.layers.append((geoms[keep], cols, None if extras is None else [extras[i] for i in keep]))
        return len(geoms) - len(keep)


def _strs(values) -> _Column:
    return _Column(list(values))


def _violation_lists(certificate, allows, paper_allows) -> tuple[list, list, list]:
    """The deciding violations, the paper's reported beside them (``method="both"``) and the cause of each."""
    violations = list(certificate.violations) if certificate is not None else []
    paper_only = list(certificate.paper_violations) if certificate is not None and certificate.method == "both" else []
    if allows is not None:
        violations = list(allows.violations)
        causes = list(allows.causes)
    else:
        causes = [None] * len(violations)
    if paper_only:
        causes = causes + (list(paper_allows.causes) if paper_allows is not None else [None] * len(paper_only))
    return violations, paper_only, causes


def _failing(violations, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Which nodes and airways a deciding violation is about."""
    fails_node = np.zeros(n, dtype=bool)
    fails_airway = np.zeros(m, dtype=bool)
    for v in violations:
        nodes, airways = v.elements()
        fails_node[nodes] = True
        fails_airway[airways] = True
    return fails_node, fails_airway


def _add_intersections(layers: _Layers, design, inter, binding_r_IT, fails_node) -> None:
    net = design.network
    z = net.xyz[:, 2]
    binding = binding_r_IT if binding_r_IT is not None else [None] * net.n_nodes
    layers.add("intersection", inter, {
        "id": _strs(net.node_ids), "kind": _strs(KIND_NAMES[k] for k in net.kind),
        "r_IT": _nums(design.r_IT), "h_IT": _nums(design.h_IT),
        "z_min_m": _nums(z - design.h_IT / 2), "z_max_m": _nums(z + design.h_IT / 2),
        "binding": _strs(b or None for b in binding), "fails": _bools(fails_node),
    }, _node_attrs(net))


def _add_volumes(layers: _Layers, design, level, vert, cw, strips, conn, fails_airway, edge_attrs) -> tuple[int, int]:
    """The carriageways and isolation strips of the level airways and the connectors; returns how many
    carriageways and strips were empty (eaten by their intersections)."""
    net = design.network
    z, ids = net.xyz[:, 2], net.node_ids
    u_all, v_all = net.edges[:, 0], net.edges[:, 1]
    lu, lv = [ids[i] for i in u_all[level]], [ids[i] for i in v_all[level]]
    level_attrs = [edge_attrs[e] for e in level]
    common = {
        "r_AW": _nums(design.r_AW[level]), "r_IS": _nums(design.r_IS[level]), "length_m": _nums(net.length_m[level]),
        "z_min_m": _nums(z[u_all[level]] - design.params.h_AW / 2), "z_max_m": _nums(z[u_all[level]] + design.params.h_AW / 2),
    }
    empty_cw = 0
    for side, polys in enumerate(cw):
        empty_cw += layers.add("carriageway", polys, {
            "u": _strs(lu), "v": _strs(lv), "side": _strs(["right" if side == 0 else "left"] * len(level)),
            "from": _strs(lu if side == 0 else lv), "to": _strs(lv if side == 0 else lu),
            **common, "fails": _bools(fails_airway[level]),
        }, level_attrs)
    empty_strips = layers.add("isolation_strip", strips, {
        "u": _strs(lu), "v": _strs(lv), "r_IS": common["r_IS"], "length_m": common["length_m"],
        "z_min_m": common["z_min_m"], "z_max_m": common["z_max_m"],
    }, level_attrs)
    if len(vert):
        zl, zh = np.minimum(z[u_all[vert]], z[v_all[vert]]), np.maximum(z[u_all[vert]], z[v_all[vert]])
        layers.add("connector", conn, {
            "u": _strs(ids[i] for i in u_all[vert]), "v": _strs(ids[i] for i in v_all[vert]),
            "radius_m": _nums(design.D[vert] / 2), "r_AW": _nums(design.r_AW[vert]), "r_IS": _nums(design.r_IS[vert]),
            "length_m": _nums(net.length_m[vert]), "z_min_m": _nums(zl), "z_max_m": _nums(zh),
            "fails": _bools(fails_airway[vert]),
        }, [edge_attrs[e] for e in vert])
    return empty_cw, empty_strips


def _add_centre_lines(layers: _Layers, design, lines, binding_r_IS, fails_airway, allows, edge_attrs) -> None:
    net = design.network
    m, ids = net.n_airways, net.node_ids
    hosted = allows.widths.per_airway if allows is not None and allows.widths is not None else None
    cause_of = allows.airway_cause if allows is not None else [None] * m
    b_is = binding_r_IS if binding_r_IS is not None else [None] * m
    layers.add("airway", lines, {
        "u": _strs(ids[i] for i in net.edges[:, 0]), "v": _strs(ids[i] for i in net.edges[:, 1]),
        "length_m": _nums(net.length_m), "vertical": _bools(net.vertical), "r_AW": _nums(design.r_AW),
        "r_IS": _nums(design.r_IS), "binding": _strs(b or None for b in b_is), "fails": _bools(fails_airway),
        "max_r_AW": _nums(np.full(m, np.nan) if hosted is None else hosted),
        "cause": _strs(c or None for c in cause_of),
    }, edge_attrs)


def _add_violations(layers: _Layers, all_v: list, n_deciding: int, causes: list, places, streets: list) -> None:
    from skydesign.sizing.diagnosis import CAUSE_TITLES

    def num(x):
        return np.nan if x is None else float(x)

    required = np.array([num(v.required) for v in all_v])
    actual = np.array([num(v.actual) for v in all_v])
    layers.add("violation", places, {
        "rule": _strs(v.rule for v in all_v), "label": _strs(v.label for v in all_v), "place": _strs(p or None for p in streets),
        "quantity": _strs(v.quantity for v in all_v), "required": _nums(required), "actual": _nums(actual),
        "short_by": _nums(required - actual), "message": _strs(v.message for v in all_v), "fix": _strs(v.fix for v in all_v),
        "decides": _bools(np.arange(len(all_v)) < n_deciding), "cause": _strs(causes),
        "cause_title": _strs(CAUSE_TITLES.get(c) if c else None for c in causes),
    })


def _meta(design, certificate, target, needs_member: bool, empty_cw: int, empty_strips: int) -> dict:
    """The top-level members: type, name, the ``crs`` member where needed, and ``skydesign`` (what the file holds)."""
    net = design.network
    if target is None:
        coordinates = "input x/y as given (local metres; the input has no CRS, so the file is not RFC 7946 lon/lat)"
    elif needs_member:
        coordinates = f"input CRS {net.crs}"
    else:
        coordinates = "WGS 84 longitude/latitude (RFC 7946)"
    meta: dict[str, object] = {
        "type": "FeatureCollection",
        "name": Path(net.source).name if net.source else "skydesign",
    }
    if needs_member:
        meta["crs"] = crs_member(target)
    status = certificate.status if certificate is not None else None
    meta["skydesign"] = {
        "version": __version__, "input": net.source, "sha256": net.sha256, "input_crs": net.crs,
        "coordinates": coordinates, "parameters": design.params.to_dict(),
        "method": certificate.method if certificate is not None else None, "status": status,
        "circle_vertices": GEOJSON_CIRCLE_VERTICES, "circles": "circumscribed polygons",
        "empty_carriageways": empty_cw, "empty_isolation_strips": empty_strips,
    }
    return meta


def _features(design, certificate=None, binding_r_IT=None, binding_r_IS=None, allows=None, paper_allows=None,
              crs: str = "wgs84"):
    """(geometries in output coordinates, property dicts, top-level members) of the export."""
    net = design.network
    target, needs_member = output_crs(net, crs)
    xy = net.xyz[:, :2]
    level = np.flatnonzero(~net.vertical)
    vert = np.flatnonzero(net.vertical)
    if certificate is not None:
        checks = certificate.paper_checks or certificate.checks
        if binding_r_IT is None:
            binding_r_IT = node_requirements(checks, net.n_nodes)[1]
        if binding_r_IS is None:
            binding_r_IS = airway_requirements(checks, net.n_airways)[1]
    violations, paper_only, causes = _violation_lists(certificate, allows, paper_allows)
    fails_node, fails_airway = _failing(violations, net.n_nodes, net.n_airways)
    edge_attrs = _edge_attrs(net)

    # ---- shapes in local metres
    inter = circle_polygons(xy, design.r_IT)
    right, left, strips = airway_pieces(design, level, circle_rings(xy, design.r_IT))
    cw = [right, left]
    conn = circle_polygons(xy[net.edges[vert, 0]], design.D[vert] / 2.0) if len(vert) else np.zeros(0, dtype=object)
    lines = centre_lines(net)

    layers = _Layers()
    _add_intersections(layers, design, inter, binding_r_IT, fails_node)
    empty_cw, empty_strips = _add_volumes(layers, design, level, vert, cw, strips, conn, fails_airway, edge_attrs)
    _add_centre_lines(layers, design, lines, binding_r_IS, fails_airway, allows, edge_attrs)
    all_v = violations + paper_only
    if all_v:
        cw_by_airway = [dict(zip(level.tolist(), polys)) for polys in cw]
        conn_by_airway = dict(zip(vert.tolist(), conn))
        places = _violation_places(all_v, lines, shapely.points(xy), inter, cw_by_airway, conn_by_airway)
        _add_violations(layers, all_v, len(violations), causes, places, violation_places(all_v, net))

    geometry = np.concatenate([g for g, _, _ in layers.layers])
    geometry = to_output(net, geometry, target)
    geometry = shapely.orient_polygons(geometry, exterior_cw=False)  # RFC 7946 §3.1.6: exteriors counter-clockwise
    meta = _meta(design, certificate, target, needs_member, empty_cw, empty_strips)
    return geometry, [(cols, extras) for _, cols, extras in layers.layers], meta


def _text(geometry, layers, meta) -> str:
    """The GeoJSON text: properties serialised column by column, geometry by GEOS (``to_geojson``),
    `TEXT_BLOCK` features at a time (only the finished text grows with the network)."""
    head = _DUMPS(meta)[:-1]  # without the closing brace
    chunks, start = [], 0
    for cols, extras in layers:
        k = len(next(iter(cols.values())).values)
        names = list(cols)
        template = ('{"type":"Feature","properties":{' + ",".join(f"{_DUMPS(name)}:%s" for name in names)
                    + '%s},"geometry":%s}')
        for i in range(0, k, TEXT_BLOCK):
            j = min(k, i + TEXT_BLOCK)
            encoded = [cols[name].encoded_values(i, j) for name in names]
            more = [""] * (j - i) if extras is None else ["," + _DUMPS(x)[1:-1] if x else "" for x in extras[i:j]]
            geo = shapely.to_geojson(geometry[start + i:start + j]).tolist()
            chunks.append(",\n".join(template % row for row in zip(*encoded, more, geo)))
        start += k
    return head + ',"features":[\n' + ",\n".join(chunks) + "\n]}\n"


def geojson_text(design, certificate=None, *, binding_r_IT=None, binding_r_IS=None, allows=None, paper_allows=None,
                 crs: str = "wgs84") -> str:
    """The export of a design (and its certificate's violations) as GeoJSON text (see the module docstring).

    ``allows`` (a `skydesign.sizing.diagnosis.CityAllows` of the certificate's violations) gives them their
    causes and the airways their causes and hosted widths; ``paper_allows`` the causes of the paper's
    violations reported beside an exact verdict (``method="both"``). Without them the causes are null.
    """
    with gc_paused():  # millions of short strings: the cyclic GC would rescan the whole graph again and again
        return _text(*_features(design, certificate, binding_r_IT, binding_r_IS, allows, paper_allows, crs))


def design_features(design, certificate=None, *, binding_r_IT=None, binding_r_IS=None, allows=None, paper_allows=None,
                    crs: str = "wgs84") -> dict:
    """The export as a GeoJSON FeatureCollection dict (the parsed `geojson_text`)."""
    return json.loads(geojson_text(design, certificate, binding_r_IT=binding_r_IT, binding_r_IS=binding_r_IS,
                                   allows=allows, paper_allows=paper_allows, crs=crs))


def sizing_geojson_text(result, crs: str = "wgs84") -> str:
    """The export of a `SizingResult`: its design, binding rules, violations and their causes, widths."""
    return geojson_text(result.design, result.certificate, binding_r_IT=result.binding_r_IT,
                        binding_r_IS=result.binding_r_IS, allows=result.allows, crs=crs)


def sizing_features(result, crs: str = "wgs84") -> dict:
    return json.loads(sizing_geojson_text(result, crs))


def warn_if_local(network, crs: str) -> None:
    """Say so when ``--geojson`` cannot write lon/lat because the input has no CRS."""
    if crs == "wgs84" and network.crs is None:
        log.warning("%s has no CRS, so the GeoJSON holds its local x/y in metres, not RFC 7946 longitude/latitude; "
                    "pass --crs (e.g. --crs EPSG:32635) to place the network on the earth", network.source)
