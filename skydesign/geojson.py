"""GeoJSON export of a design's volumes, for QGIS and web maps (issue 6, part 4).

One FeatureCollection; every feature has a ``feature`` property naming its layer:

- ``intersection``: the cylinder's footprint (polygon); id, kind, r_IT, h_IT, z range, binding rule;
- ``carriageway``: two polygons per level airway, the side strips of width ``r_AW`` either side of
  the isolation strip, cut by the intersection polygons; airway ``u``, ``v``, ``side`` (``right``
  carries ``u`` → ``v``, ``left`` carries ``v`` → ``u``; keep right), ``from``/``to``, r_AW, r_IS,
  length, z range;
- ``isolation_strip``: the strip of width ``r_IS`` between them, cut the same way;
- ``connector``: the footprint (radius ``D/2``) of a vertical connector;
- ``airway``: the centre line, with the width the airway can host (``max_r_AW``) when known and the
  cause of its failures (`skydesign.obstacles`);
- ``violation``: where a check fails: a point at the node (P3, P4, T, V, C4), the centre line of
  the airway (C1, P1), or the shortest line between the two places (P2, C2, C3, X); rule, label,
  required, actual, message, fix, cause.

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
from pyproj import CRS, Transformer

from skydesign import __version__
from skydesign.certify import airway_requirements, node_requirements
from skydesign.errors import InputError
from skydesign.geometry import carriageway_rectangles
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
    out = network.to_input_crs(xy)
    if target is not None:
        source = CRS.from_user_input(network.crs)
        if source != target:
            x, y = Transformer.from_crs(source, target, always_xy=True).transform(out[:, 0], out[:, 1])
            out = np.column_stack([x, y])
    decimals = DEGREE_DECIMALS if target is not None and target.is_geographic else LINEAR_DECIMALS
    return shapely.set_coordinates(geoms, np.round(out, decimals))


# --------------------------------------------------------------------------- properties
def _num(x, digits: int = 6):
    if x is None:
        return None
    x = float(x)
    return round(x, digits) if math.isfinite(x) else None


def _edge_attrs(network) -> list[dict]:
    """Per airway, the street ids the prepared network carries (first input edge)."""
    G = network.graph
    out = [{} for _ in range(network.n_airways)]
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
    out = [{} for _ in range(network.n_nodes)]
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
def _violation_places(violations, network, airway_lines, node_points, inter_polys, cw_polys, conn_polys):
    """Per violation, the two geometries its place is between (equal for a single place)."""
    idx = network.index
    pairs = {(int(min(u, v)), int(max(u, v))): e for e, (u, v) in enumerate(network.edges)}
    empty = shapely.Point()

    def airway_of(ab):
        if not ab or len(ab) != 2 or ab[0] not in idx or ab[1] not in idx:
            return None
        return pairs.get(tuple(sorted((idx[ab[0]], idx[ab[1]]))))

    def volume(vol):
        if "intersection" in vol and vol["intersection"] in idx:
            return inter_polys[idx[vol["intersection"]]]
        if "connector" in vol:
            e = airway_of(vol["connector"])
            return empty if e is None else conn_polys.get(e, airway_lines[e])
        ab = vol.get("carriageway")
        e = airway_of(ab)
        if e is None:
            return empty
        side = 0 if idx[ab[0]] == network.edges[e, 0] else 1
        poly = cw_polys[side].get(e)
        return airway_lines[e] if poly is None or shapely.is_empty(poly) else poly

    first, second = [], []
    for v in violations:
        where = v.where or {}
        node = idx.get(where.get("node")) if where.get("node") is not None else None
        e = airway_of(where.get("airway"))
        if v.rule == "X" and len(where.get("volumes", ())) == 2:
            a, b = (volume(x) for x in where["volumes"])
        elif "nodes" in where and len(where["nodes"]) == 2:
            a, b = (node_points[idx[n]] if n in idx else empty for n in where["nodes"])
        elif v.rule == "P2" and len(where.get("airways", ())) == 2:
            ea, eb = (airway_of(ab) for ab in where["airways"])
            a = empty if ea is None else airway_lines[ea]
            b = empty if eb is None else airway_lines[eb]
        elif v.rule == "C3" and node is not None and e is not None:
            a, b = node_points[node], airway_lines[e]
        elif node is not None:
            a = b = node_points[node]
        elif e is not None:
            a = b = airway_lines[e]
        elif where.get("airways"):
            ea = airway_of(where["airways"][0])
            a = b = empty if ea is None else airway_lines[ea]
        else:
            a = b = empty
        first.append(a)
        second.append(b)
    first = np.array(first, dtype=object)
    second = np.array(second, dtype=object)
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
def _features(design, certificate=None, binding_r_IT=None, binding_r_IS=None, allows=None, crs: str = "wgs84"):
    """(geometries in output coordinates, property dicts, top-level members) of the export."""
    net = design.network
    p = design.params
    m, n = net.n_airways, net.n_nodes
    target, needs_member = output_crs(net, crs)
    xy, z = net.xyz[:, :2], net.xyz[:, 2]
    level = np.flatnonzero(~net.vertical)
    vert = np.flatnonzero(net.vertical)
    u_all, v_all = net.edges[:, 0], net.edges[:, 1]
    ids = net.node_ids

    if certificate is not None:
        checks = certificate.paper_checks or certificate.checks
        if binding_r_IT is None:
            binding_r_IT = node_requirements(checks, n)[1]
        if binding_r_IS is None:
            binding_r_IS = airway_requirements(checks, m)[1]
    violations = list(certificate.violations) if certificate is not None else []
    paper_only = list(certificate.paper_violations) if certificate is not None and certificate.method == "both" else []
    if allows is not None:
        violations = list(allows.violations)
        causes = list(allows.causes)
    else:
        causes = [None] * len(violations)
    if paper_only:
        from skydesign.obstacles import certificate_allows

        causes = causes + list(certificate_allows(certificate, paper=True).causes)
    fails_node = np.zeros(n, dtype=bool)
    fails_airway = np.zeros(m, dtype=bool)
    pairs = {(int(min(a, b)), int(max(a, b))): e for e, (a, b) in enumerate(net.edges)}
    for v in violations:
        where = v.where or {}
        names = [where.get("node")] + list(where.get("nodes", ())) + [x.get("intersection") for x in where.get("volumes", ())]
        for name in names:
            if name in net.index:
                fails_node[net.index[name]] = True
        ways = [where.get("airway")] + list(where.get("airways", ())) + [x.get("carriageway") or x.get("connector") for x in where.get("volumes", ())]
        for ab in ways:
            if ab and len(ab) == 2 and ab[0] in net.index and ab[1] in net.index:
                e = pairs.get(tuple(sorted((net.index[ab[0]], net.index[ab[1]]))))
                if e is not None:
                    fails_airway[e] = True
    edge_attrs = _edge_attrs(net)
    node_attrs = _node_attrs(net)

    # ---- shapes in local metres
    inter = circle_polygons(xy, design.r_IT)
    cuts = shapely.union(inter[u_all[level]], inter[v_all[level]])
    right, left = carriageway_rectangles(design)
    cw = [shapely.difference(right[level], cuts), shapely.difference(left[level], cuts)]
    strips = shapely.difference(strip_rectangles(design)[level], cuts)
    conn = circle_polygons(xy[u_all[vert]], design.D[vert] / 2.0) if len(vert) else np.zeros(0, dtype=object)
    lines = centre_lines(net)
    points = shapely.points(xy)

    geoms, props = [], []

    def add(layer_geoms, layer_props):
        keep = ~shapely.is_empty(layer_geoms)
        geoms.append(layer_geoms[keep])
        props.extend(pr for pr, k in zip(layer_props, keep) if k)
        return int((~keep).sum())

    # intersections
    binding = binding_r_IT if binding_r_IT is not None else [None] * n
    add(inter, [{
        "feature": "intersection", "id": ids[i], "kind": KIND_NAMES[net.kind[i]],
        "r_IT": _num(design.r_IT[i]), "h_IT": _num(design.h_IT[i]),
        "z_min_m": _num(z[i] - design.h_IT[i] / 2), "z_max_m": _num(z[i] + design.h_IT[i] / 2),
        "binding": binding[i] or None, "fails": bool(fails_node[i]), **node_attrs[i],
    } for i in range(n)])
    # carriageways and strips
    empty_cw = 0
    for side, polys in enumerate(cw):
        rows = []
        for e in level:
            a, b = ids[u_all[e]], ids[v_all[e]]
            rows.append({
                "feature": "carriageway", "u": a, "v": b, "side": "right" if side == 0 else "left",
                "from": a if side == 0 else b, "to": b if side == 0 else a,
                "r_AW": _num(design.r_AW[e]), "r_IS": _num(design.r_IS[e]), "length_m": _num(net.length_m[e]),
                "z_min_m": _num(z[u_all[e]] - p.h_AW / 2), "z_max_m": _num(z[u_all[e]] + p.h_AW / 2),
                "fails": bool(fails_airway[e]), **edge_attrs[e],
            })
        empty_cw += add(polys, rows)
    empty_strips = add(strips, [{
        "feature": "isolation_strip", "u": ids[u_all[e]], "v": ids[v_all[e]], "r_IS": _num(design.r_IS[e]),
        "length_m": _num(net.length_m[e]), "z_min_m": _num(z[u_all[e]] - p.h_AW / 2),
        "z_max_m": _num(z[u_all[e]] + p.h_AW / 2), **edge_attrs[e],
    } for e in level])
    if len(vert):
        zl, zh = np.minimum(z[u_all], z[v_all]), np.maximum(z[u_all], z[v_all])
        add(conn, [{
            "feature": "connector", "u": ids[u_all[e]], "v": ids[v_all[e]], "radius_m": _num(design.D[e] / 2),
            "r_AW": _num(design.r_AW[e]), "r_IS": _num(design.r_IS[e]), "length_m": _num(net.length_m[e]),
            "z_min_m": _num(zl[e]), "z_max_m": _num(zh[e]), "fails": bool(fails_airway[e]), **edge_attrs[e],
        } for e in vert])
    # centre lines
    hosted = allows.widths.per_airway if allows is not None and allows.widths is not None else None
    cause_of = allows.airway_cause if allows is not None else None
    b_is = binding_r_IS if binding_r_IS is not None else [None] * m
    add(lines, [{
        "feature": "airway", "u": ids[u_all[e]], "v": ids[v_all[e]], "length_m": _num(net.length_m[e]),
        "vertical": bool(net.vertical[e]), "r_AW": _num(design.r_AW[e]), "r_IS": _num(design.r_IS[e]),
        "binding": b_is[e] or None, "fails": bool(fails_airway[e]),
        "max_r_AW": None if hosted is None else _num(hosted[e]),
        "cause": None if cause_of is None else (cause_of[e] or None), **edge_attrs[e],
    } for e in range(m)])
    # violations
    all_v = violations + paper_only
    if all_v:
        cw_by_airway = [dict(zip(level.tolist(), polys)) for polys in cw]
        conn_by_airway = dict(zip(vert.tolist(), conn))
        places = _violation_places(all_v, net, lines, points, inter, cw_by_airway, conn_by_airway)
        from skydesign.obstacles import CAUSE_TITLES

        rows = []
        for k, v in enumerate(all_v):
            cause = causes[k]
            short = None if v.required is None or v.actual is None else v.required - v.actual
            rows.append({
                "feature": "violation", "rule": v.rule, "label": v.label, "quantity": v.quantity,
                "required": _num(v.required), "actual": _num(v.actual), "short_by": _num(short),
                "message": v.message, "fix": v.fix, "decides": k < len(violations),
                "cause": cause, "cause_title": CAUSE_TITLES.get(cause) if cause else None,
            })
        add(places, rows)

    geometry = np.concatenate(geoms) if geoms else np.zeros(0, dtype=object)
    geometry = to_output(net, geometry, target)
    geometry = shapely.orient_polygons(geometry, exterior_cw=False)  # RFC 7946 §3.1.6: exteriors counter-clockwise
    if target is None:
        coordinates = "input x/y as given (local metres; the input has no CRS, so the file is not RFC 7946 lon/lat)"
    elif needs_member:
        coordinates = f"input CRS {net.crs}"
    else:
        coordinates = "WGS 84 longitude/latitude (RFC 7946)"
    meta = {
        "type": "FeatureCollection",
        "name": Path(net.source).name if net.source else "skydesign",
    }
    if needs_member:
        meta["crs"] = crs_member(target)
    status = certificate.status if certificate is not None else None
    meta["skydesign"] = {
        "version": __version__, "input": net.source, "sha256": net.sha256, "input_crs": net.crs,
        "coordinates": coordinates, "parameters": p.to_dict(),
        "method": certificate.method if certificate is not None else None, "status": status,
        "circle_vertices": GEOJSON_CIRCLE_VERTICES, "circles": "circumscribed polygons",
        "empty_carriageways": empty_cw, "empty_isolation_strips": empty_strips,
    }
    return geometry, props, meta


def _text(geometry, props, meta) -> str:
    dumps = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode
    head = dumps(meta)[:-1]  # without the closing brace
    geo = shapely.to_geojson(geometry) if len(geometry) else []
    parts = [f'{{"type":"Feature","properties":{dumps(pr)},"geometry":{g}}}' for pr, g in zip(props, geo)]
    return head + ',"features":[\n' + ",\n".join(parts) + "\n]}\n"


def geojson_text(design, certificate=None, *, binding_r_IT=None, binding_r_IS=None, allows=None, crs: str = "wgs84") -> str:
    """The export of a design (and its certificate's violations) as GeoJSON text (see the module docstring)."""
    return _text(*_features(design, certificate, binding_r_IT, binding_r_IS, allows, crs))


def design_features(design, certificate=None, *, binding_r_IT=None, binding_r_IS=None, allows=None,
                    crs: str = "wgs84") -> dict:
    """The export as a GeoJSON FeatureCollection dict (the parsed `geojson_text`)."""
    return json.loads(geojson_text(design, certificate, binding_r_IT=binding_r_IT, binding_r_IS=binding_r_IS,
                                   allows=allows, crs=crs))


def sizing_geojson_text(result, crs: str = "wgs84") -> str:
    """The export of a `SizingResult`: its design, binding rules, violations and their causes, widths."""
    from skydesign.obstacles import city_allows

    return geojson_text(result.design, result.certificate, binding_r_IT=result.binding_r_IT,
                        binding_r_IS=result.binding_r_IS, allows=city_allows(result), crs=crs)


def sizing_features(result, crs: str = "wgs84") -> dict:
    return json.loads(sizing_geojson_text(result, crs))


def warn_if_local(network, crs: str) -> None:
    """Say so when ``--geojson`` cannot write lon/lat because the input has no CRS."""
    if crs == "wgs84" and network.crs is None:
        log.warning("%s has no CRS, so the GeoJSON holds its local x/y in metres, not RFC 7946 longitude/latitude; "
                    "pass --crs (e.g. --crs EPSG:32635) to place the network on the earth", network.source)
