"""The validated network: node positions in metres, airways, node kinds and angles between airways.

``build_network`` turns a raw GraphML graph into a `Network`, collecting every input problem before
it raises (each says what failed, where, and how to fix it). Everything downstream works on the
arrays of a `Network`; the raw graph is kept only so that outputs can carry every input attribute.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import networkx as nx
import numpy as np

from skydesign import crs as frames
from skydesign.crs import LocalFrame
from skydesign.errors import InputError
from skydesign.io import RawGraph, gc_paused, read_graph

log = logging.getLogger("skydesign")

KIND_NAMES = ("termination", "connection", "hub")
TERMINATION, CONNECTION, HUB = 0, 1, 2

#: Two ends whose altitudes differ by at most this make a level airway; an airway whose ends are at
#: most this far apart horizontally is vertical (a connector to an airport below or above).
LEVEL_TOL_M = 1e-3
#: Airways shorter than this are zero-length.
MIN_LENGTH_M = 1e-6

#: The r_IS of two directed edges of one airway agree when they differ by at most this, relatively.
R_IS_AGREEMENT_RTOL = 1e-9

#: A problem list is cut after this many entries per kind of problem, so a broken city file does
#: not print a hundred thousand lines.
MAX_PROBLEMS_PER_KIND = 20


@dataclass(frozen=True, eq=False)
class Network:
    """A UAV network: nodes with positions (metres, local frame) and straight airways between them.

    Attributes
    ----------
    node_ids : node ids exactly as in the file.
    xyz : (n, 3) positions in ground metres in the network's local frame (`skydesign.crs`).
    edges : (m, 2) node indices of each airway, in the orientation first met in the file.
    kind : (n,) node kind codes, indices into `KIND_NAMES`.
    r_IT, h_IT : (n,) stored intersection radius and height (NaN where the file has none).
    r_IS : (m,) stored isolation-strip width per airway (NaN where the file has none).
    crs : the CRS of the input coordinates (None: metres in a local frame).
    frame : the local ground frame: input coordinates <-> ``xyz``, and its error bound.
    graph : the raw graph as read, for writing results with every input attribute kept.
    edge_refs : per airway, the raw edges it stands for (``(u, v)`` or ``(u, v, key)``).
    """

    node_ids: tuple
    xyz: np.ndarray
    edges: np.ndarray
    kind: np.ndarray
    r_IT: np.ndarray
    h_IT: np.ndarray
    r_IS: np.ndarray
    crs: str | None = None
    frame: LocalFrame = field(default_factory=LocalFrame)
    graph: nx.Graph | None = None
    edge_refs: tuple = ()
    source: str = "<memory>"
    sha256: str = ""
    graph_attrs: dict = field(default_factory=dict)
    warnings: tuple = ()

    # ----------------------------------------------------------------- sizes and lookups
    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_airways(self) -> int:
        return len(self.edges)

    @cached_property
    def index(self) -> dict:
        """Node id -> node index."""
        return {node: i for i, node in enumerate(self.node_ids)}

    def airway_name(self, e: int) -> str:
        u, v = self.edges[e]
        return f"{self.node_ids[u]}-{self.node_ids[v]}"

    def airway_ids(self, e: int) -> list:
        u, v = self.edges[e]
        return [self.node_ids[u], self.node_ids[v]]

    # ----------------------------------------------------------------- airway geometry
    @cached_property
    def delta(self) -> np.ndarray:
        """(m, 3) vector from the first to the second end of each airway."""
        return self.xyz[self.edges[:, 1]] - self.xyz[self.edges[:, 0]]

    @cached_property
    def length_m(self) -> np.ndarray:
        """(m,) length of each airway's centre line, l_e."""
        return np.linalg.norm(self.delta, axis=1)

    @cached_property
    def vertical(self) -> np.ndarray:
        """(m,) True for vertical connectors (no horizontal extent)."""
        return np.hypot(self.delta[:, 0], self.delta[:, 1]) <= LEVEL_TOL_M

    @cached_property
    def degree(self) -> np.ndarray:
        return np.bincount(self.edges.ravel(), minlength=self.n_nodes)

    @cached_property
    def airports(self) -> np.ndarray:
        """Node indices of the airports, where UAVs take off and land: terminations with exactly one airway."""
        return np.flatnonzero((self.kind == TERMINATION) & (self.degree == 1))

    @cached_property
    def half_edges(self) -> "HalfEdges":
        """Each airway seen from each of its two ends, grouped by node."""
        m = self.n_airways
        node = self.edges.T.ravel()  # first ends, then second ends
        airway = np.concatenate([np.arange(m), np.arange(m)])
        far = self.edges[:, ::-1].T.ravel()
        vec = self.xyz[far] - self.xyz[node]
        unit = vec / np.maximum(np.linalg.norm(vec, axis=1), MIN_LENGTH_M)[:, None]
        order = np.argsort(node, kind="stable")
        start = np.zeros(self.n_nodes + 1, dtype=np.int64)
        np.cumsum(np.bincount(node, minlength=self.n_nodes), out=start[1:])
        return HalfEdges(node=node[order], airway=airway[order], far=far[order], unit=unit[order], start=start)

    @cached_property
    def bounds(self) -> tuple:
        """(xmin, ymin, xmax, ymax) of the nodes, metres."""
        if not self.n_nodes:
            return (0.0, 0.0, 0.0, 0.0)
        lo = self.xyz[:, :2].min(axis=0)
        hi = self.xyz[:, :2].max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    @property
    def origin_m(self) -> tuple:
        """The metric position subtracted from every node of a linear frame (keeps numbers small)."""
        return (*self.frame.origin_m, 0.0)

    def to_input_crs(self, xy: np.ndarray) -> np.ndarray:
        """Local metric x, y back to the input's coordinates (for GeoJSON and maps)."""
        return self.frame.from_m(xy)

    def summary(self) -> dict:
        counts = np.bincount(self.kind, minlength=3)
        return {
            "nodes": self.n_nodes,
            "airways": self.n_airways,
            **{KIND_NAMES[i] + "s": int(counts[i]) for i in range(3)},
        }


@dataclass(frozen=True)
class HalfEdges:
    """Airway ends grouped by node: the ends at node ``v`` are ``start[v]:start[v+1]``."""

    node: np.ndarray
    airway: np.ndarray
    far: np.ndarray
    unit: np.ndarray
    start: np.ndarray


# --------------------------------------------------------------------------- building a Network
class _Problems:
    """Collects input problems, at most `MAX_PROBLEMS_PER_KIND` of each kind."""

    def __init__(self, source: str):
        self.source = source
        self.items: list[str] = []
        self.counts: dict[str, int] = {}

    def add(self, kind: str, message: str) -> None:
        n = self.counts.get(kind, 0)
        self.counts[kind] = n + 1
        if n < MAX_PROBLEMS_PER_KIND:
            self.items.append(f"{self.source}: {message}")

    def raise_if_any(self) -> None:
        if not self.counts:
            return
        for kind, n in self.counts.items():
            if n > MAX_PROBLEMS_PER_KIND:
                self.items.append(f"{self.source}: ... and {n - MAX_PROBLEMS_PER_KIND} more problems of the kind '{kind}'")
        raise InputError(self.items)


def _number(value) -> float | None:
    """A finite float from a typed or string attribute; None when absent, NaN when not a number."""
    if value is None:
        return None
    if isinstance(value, bool):
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _numbers(values: list) -> tuple[np.ndarray, np.ndarray]:
    """`_number` of every value as a float array (NaN where absent or not a number), and which are present."""
    if all(type(v) is float for v in values):  # typed GraphML: the common case, converted at once
        return np.array(values, dtype=float), np.ones(len(values), dtype=bool)
    present = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    numbers = np.fromiter((math.nan if v is None else _number(v) for v in values), dtype=float, count=len(values))
    return numbers, present


def _to_frame(crs_text, xyz: np.ndarray, problems: _Problems, lonlat: bool) -> tuple[LocalFrame | None, np.ndarray]:
    """The local ground frame and the positions in it (metres); (None, input) after a problem."""
    try:
        frame = frames.local_frame(crs_text, xyz[:, :2], lonlat=lonlat)
        z_m = xyz[:, 2] * frame.z_unit_m
        frames.refuse_far_heights(z_m)
    except InputError as err:
        for message in err.problems:
            problems.add("crs", message)
        return None, xyz
    return frame, np.column_stack([frame.to_m(xyz[:, :2]), z_m])


def build_network(raw: RawGraph | nx.Graph, crs: str | None = None) -> Network:
    """Validate a raw graph and build the `Network`; raise `InputError` listing every problem.

    Parameters
    ----------
    raw : a `RawGraph` from `read_graph`, or a networkx graph built in memory.
    crs : CRS of x/y when the graph carries none (a ``crs`` graph attribute wins over it only when
        this is None).
    """
    with gc_paused():
        return _build_network(RawGraph.of(raw), crs)


def _build_network(raw: RawGraph, crs: str | None) -> Network:
    """`build_network` on a `RawGraph`: nodes, airways, frame, shapes and kinds checked in turn."""
    G = raw.graph
    problems = _Problems(raw.path)
    warnings: list[str] = []
    graph_attrs = dict(G.graph)
    _check_declared(G, raw.declared, problems)
    default_z = _default_altitude(graph_attrs, problems)
    keep = _nodes_with_airways(G, raw, warnings)
    node_ids = tuple(str(n) for n in keep)
    datas = [G.nodes[node] for node in keep]
    declared = np.fromiter((str(node) in raw.declared for node in keep), dtype=bool, count=len(keep))
    x_name, y_name = frames.coordinate_names(datas)
    xyz, placed = _node_positions(node_ids, datas, declared, (x_name, y_name), default_z, problems)
    r_IT, h_IT = (_node_radius(node_ids, datas, name, problems) for name in ("r_IT", "h_IT"))
    kind_attr = _kind_attributes(node_ids, datas, problems)
    edges, refs, r_IS = _airways(G, {n: i for i, n in enumerate(keep)}, node_ids, raw.path, problems, warnings)
    if not len(keep) or not len(edges):
        problems.add("empty", "the network has no airways: a network needs at least one edge between two nodes with x and y")
        problems.raise_if_any()
    crs_text, said = frames.input_crs(raw.path, crs, graph_attrs.get("crs"), xyz[:, :2], lonlat=x_name == "lon")
    warnings.extend(said)
    return _assembled(node_ids, xyz, placed, edges, crs_text, problems, warnings, lonlat=x_name == "lon", kind_attr=kind_attr,
                      r_IT=r_IT, h_IT=h_IT, r_IS=r_IS, graph=G, edge_refs=tuple(tuple(r) for r in refs), source=raw.path,
                      sha256=raw.sha256, graph_attrs=graph_attrs)


def _assembled(node_ids: tuple, xyz: np.ndarray, placed: np.ndarray, edges: np.ndarray, crs_text, problems: _Problems,
               warnings: list, lonlat: bool = False, kind_attr: list | None = None, r_IT: np.ndarray | None = None,
               h_IT: np.ndarray | None = None, r_IS: np.ndarray | None = None, **meta) -> Network:
    """The `Network` of checked nodes and airways: positions to the local frame of ``crs_text``, the
    airways' shapes and the nodes' kinds checked, every problem raised, the warnings logged; ``meta``
    the other fields (`Network`). Missing ``r_IT``, ``h_IT``, ``r_IS``: none stored."""
    n = len(node_ids)
    frame, xyz_m = _to_frame(crs_text, xyz, problems, lonlat=lonlat)
    if frame is not None:
        _check_shapes(xyz_m, edges, placed, node_ids, problems)
    kind = _node_kinds(edges, kind_attr if kind_attr is not None else [None] * n, node_ids, problems)
    problems.raise_if_any()
    assert frame is not None  # _to_frame gives none only after adding the CRS's problems, raised just above
    for w in warnings:
        log.warning(w)
    return Network(node_ids=node_ids, xyz=xyz_m, edges=edges, kind=kind,
                   r_IT=r_IT if r_IT is not None else np.full(n, np.nan), h_IT=h_IT if h_IT is not None else np.full(n, np.nan),
                   r_IS=r_IS if r_IS is not None else np.full(len(edges), np.nan),
                   crs=None if crs_text is None else str(crs_text), frame=frame, warnings=tuple(warnings), **meta)


def network_of_level_airways(node_ids, xy: np.ndarray, edges: np.ndarray, graph_attrs: dict, source: str = "<graph>",
                             sha256: str = "") -> Network:
    """The `Network` `build_network` makes of a graph of these nodes (ids, x and y in the CRS of
    ``graph_attrs``'s ``crs``; metres without one) and airways (node indices, each once, the lower
    first, in the order networkx gives a graph's edges), at the graph's ``altitude``, with no stored
    radius, kind or strip, read from the arrays: what `skydesign.prepare.prepare_arrays` gives. The
    same checks (a position that is not a number, a zero-length airway, the CRS); ``graph`` is None."""
    node_ids = tuple(str(i) for i in node_ids)
    problems = _Problems(source)
    default_z = _default_altitude(graph_attrs, problems)
    xyz = np.column_stack([np.asarray(xy, dtype=float).reshape(-1, 2), np.full(len(node_ids), default_z)])
    placed = np.isfinite(xyz[:, :2]).all(axis=1)
    for i in np.flatnonzero(~np.isfinite(xyz[:, :2])):
        for name, value in zip(("x", "y"), xyz[i, :2]):
            if not np.isfinite(value):
                problems.add("coordinates", f"node {node_ids[i]!r} has {name} = {value!r}, not a finite number: give {name} in the CRS's units")
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if not len(edges):
        problems.add("empty", "the network has no airways: a network needs at least one edge between two nodes with x and y")
        problems.raise_if_any()
    crs_text, warnings = frames.input_crs(source, None, graph_attrs.get("crs"), xyz[:, :2], lonlat=False)
    return _assembled(node_ids, xyz, placed, edges, crs_text, problems, list(warnings),
                      edge_refs=tuple(((node_ids[a], node_ids[b]),) for a, b in edges.tolist()), source=source,
                      sha256=sha256, graph_attrs=dict(graph_attrs))


def _check_declared(G: nx.Graph, declared: frozenset, problems: _Problems) -> None:
    """An edge may only join nodes the file declares (a node made by an edge alone has no position)."""
    for node in sorted(str(n) for n in G.nodes if str(n) not in declared):
        users = [f"{u}-{v}" for u, v in list(G.edges(node))[:3]] if not G.is_directed() else \
            [f"{u}-{v}" for u, v in list(G.in_edges(node))[:2] + list(G.out_edges(node))[:2]]
        problems.add("undeclared", f"airway {', '.join(users)} refers to node {node!r}, which is not declared: add <node id=\"{node}\"> with x and y, or remove the edge")


def _default_altitude(graph_attrs: dict, problems: _Problems) -> float:
    """The ``z`` of a node without one: the graph attribute ``altitude``, else 0."""
    altitude = _number(graph_attrs.get("altitude"))
    if altitude is not None and not math.isfinite(altitude):
        problems.add("altitude", f"graph attribute altitude = {graph_attrs['altitude']!r} is not a number")
        altitude = 0.0
    return altitude if altitude is not None else 0.0


def _nodes_with_airways(G: nx.Graph, raw: RawGraph, warnings: list) -> list:
    """The nodes of at least one airway; isolated declared nodes are dropped with a warning."""
    isolated = [n for n in G.nodes if G.degree(n) == 0 and str(n) in raw.declared]
    if isolated:
        shown = ", ".join(repr(str(n)) for n in isolated[:5])
        more = f" and {len(isolated) - 5} more" if len(isolated) > 5 else ""
        warnings.append(f"{raw.path}: {len(isolated)} node(s) with no airway ignored: {shown}{more}")
    return [n for n in G.nodes if G.degree(n) > 0]


def _node_positions(node_ids: tuple, datas: list, declared: np.ndarray, xy_names: tuple, default_z: float,
                    problems: _Problems) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) input coordinates (NaN where missing or bad; ``default_z`` for a node without z) and
    which nodes have both x and y (a missing or bad one is its own problem)."""
    n = len(node_ids)
    xyz = np.zeros((n, 3))
    placed = np.ones(n, dtype=bool)
    for axis, name in enumerate((*xy_names, "z")):
        value, present = _numbers([d.get(name) for d in datas])
        bad = present & ~np.isfinite(value)
        placed &= (present & ~bad) if name != "z" else True
        for i in np.flatnonzero(bad):
            problems.add("coordinates", f"node {node_ids[i]!r} has {name} = {datas[i].get(name)!r}, not a finite number: give {name} in the CRS's units")
        if name != "z":
            for i in np.flatnonzero(~present & declared):
                problems.add("coordinates", f"node {node_ids[i]!r} has no {name} coordinate: add a numeric {name} attribute")
        xyz[:, axis] = np.where(present & ~bad, value, default_z if name == "z" else np.nan)
    return xyz, placed


def _node_radius(node_ids: tuple, datas: list, name: str, problems: _Problems) -> np.ndarray:
    """(n,) the stored ``r_IT`` or ``h_IT`` of each node (NaN where absent or bad: a problem)."""
    value, present = _numbers([d.get(name) for d in datas])
    bad = present & ~(value > 0)  # NaN and infinity fail too
    bad |= present & ~np.isfinite(value)
    for i in np.flatnonzero(bad):
        problems.add("geometry", f"node {node_ids[i]!r} has {name} = {datas[i].get(name)!r}: it must be a positive number of metres")
    return np.where(present & ~bad, value, np.nan)


def _kind_attributes(node_ids: tuple, datas: list, problems: _Problems) -> list:
    """Per node, the ``kind`` attribute in `KIND_NAMES` (None where absent or unknown: a problem)."""
    kind_attr: list = [None] * len(datas)
    for i in (i for i, d in enumerate(datas) if d.get("kind") is not None):
        k = str(datas[i]["kind"]).strip().lower()
        if k not in KIND_NAMES:
            problems.add("kind", f"node {node_ids[i]!r} has kind = {datas[i]['kind']!r}: use termination, connection or hub")
        else:
            kind_attr[i] = k
    return kind_attr


def _airways(G: nx.Graph, index: dict, node_ids: tuple, source: str, problems: _Problems,
             warnings: list) -> tuple[np.ndarray, list, np.ndarray]:
    """The airways of the edges (reciprocal directed edges are one airway): (m, 2) node indices, the
    raw edges of each, and the stored ``r_IS`` (NaN where none)."""
    multi = G.is_multigraph()
    directed = G.is_directed()
    pair_of: dict = {}
    refs: list[list] = []
    ends: list[tuple] = []
    seen_dir: dict = {}
    r_IS_values: list[list] = []
    bent_count = 0
    edge_iter = G.edges(keys=True, data=True) if multi else ((u, v, None, d) for u, v, d in G.edges(data=True))
    for u, v, key, data in edge_iter:
        if u == v:
            which = f"edge {u}-{v} (key {key})" if multi and G.number_of_edges(u, v) > 1 else f"edge {u}-{v}"
            problems.add("self-loop", f"{which} is a self-loop: an airway joins two different nodes; remove it (for a street network, run skydesign prepare first)")
            continue
        iu, iv = index[u], index[v]
        pair = (min(iu, iv), max(iu, iv))
        direction = (iu, iv) if directed else pair
        count = seen_dir.get(direction, 0) + 1
        seen_dir[direction] = count
        if count == 2:
            problems.add("duplicate", f"airway {u}-{v} appears more than once: keep one edge per airway (one per direction in a directed graph); for a street network, skydesign prepare merges or splits parallel streets")
        if bent_count < 1 and isinstance(data.get("geometry"), str) and data["geometry"].count(",") >= 2:
            bent_count += 1
            warnings.append(
                f"{source}: edge {u}-{v} has a bent geometry (WKT with interior vertices), but an airway is the straight "
                "segment between its nodes; run skydesign prepare to turn bent streets into chains of straight airways"
            )
        if pair not in pair_of:
            pair_of[pair] = len(ends)
            ends.append((iu, iv))
            refs.append([])
            r_IS_values.append([])
        e = pair_of[pair]
        refs[e].append((u, v, key) if multi else (u, v))
        value = _number(data.get("r_IS"))
        if value is not None:
            if not math.isfinite(value) or value <= 0:
                problems.add("geometry", f"airway {u}-{v} has r_IS = {data.get('r_IS')!r}: it must be a positive number of metres")
            else:
                r_IS_values[e].append(value)
    edges = np.array(ends, dtype=np.int64).reshape(len(ends), 2)
    return edges, refs, _agreed_r_IS(r_IS_values, edges, node_ids, problems)


def _agreed_r_IS(r_IS_values: list, edges: np.ndarray, node_ids: tuple, problems: _Problems) -> np.ndarray:
    """(m,) one ``r_IS`` per airway from the values on its directed edges (which must agree)."""
    r_IS = np.full(len(edges), np.nan)
    for e, values in enumerate(r_IS_values):
        if values:
            if max(values) - min(values) > R_IS_AGREEMENT_RTOL * max(values):
                problems.add("geometry", f"airway {node_ids[edges[e, 0]]}-{node_ids[edges[e, 1]]} has different r_IS on its two directed edges ({min(values):g} and {max(values):g}): give one value")
            r_IS[e] = max(values)
    return r_IS


def _check_shapes(xyz_m: np.ndarray, edges: np.ndarray, placed: np.ndarray, node_ids: tuple, problems: _Problems) -> None:
    """Every airway has a length, and is level or vertical (the model has no sloped airways)."""
    delta = xyz_m[edges[:, 1]] - xyz_m[edges[:, 0]]
    length = np.linalg.norm(delta, axis=1)
    horizontal = np.hypot(delta[:, 0], delta[:, 1])
    for e in np.flatnonzero((length < MIN_LENGTH_M) & placed[edges[:, 0]] & placed[edges[:, 1]]):
        a, b = node_ids[edges[e, 0]], node_ids[edges[e, 1]]
        problems.add("zero-length", f"airway {a}-{b} has zero length (both nodes at the same position): merge the two nodes or move one")
    sloped = (np.abs(delta[:, 2]) > LEVEL_TOL_M) & (horizontal > LEVEL_TOL_M) & (length >= MIN_LENGTH_M)
    for e in np.flatnonzero(sloped):
        a, b = node_ids[edges[e, 0]], node_ids[edges[e, 1]]
        problems.add(
            "sloped",
            f"airway {a}-{b} climbs {delta[e, 2]:+.3f} m over {horizontal[e]:.3f} m horizontally; the model has level "
            "airways and vertical connectors only (the paper covers one altitude): put both nodes at one z, or insert "
            "a node above one end and join it by a vertical connector",
        )


def _node_kinds(edges: np.ndarray, kind_attr: list, node_ids: tuple, problems: _Problems) -> np.ndarray:
    """(n,) kind codes by degree (one airway: termination, two: connection, more: hub), a ``kind``
    attribute honoured where the degree allows it."""
    n = len(kind_attr)
    degree = np.bincount(edges.ravel(), minlength=n) if len(edges) else np.zeros(n, dtype=np.int64)
    kind = np.where(degree <= 1, TERMINATION, np.where(degree == 2, CONNECTION, HUB)).astype(np.int8)
    for i, k in enumerate(kind_attr):
        if k is None:
            continue
        if k == "termination":
            kind[i] = TERMINATION
        elif degree[i] <= 1:
            problems.add("kind", f"node {node_ids[i]!r} has kind = {k} but only one airway: a node with one airway is a termination")
        elif k == "connection" and degree[i] > 2:
            problems.add("kind", f"node {node_ids[i]!r} has kind = connection but {degree[i]} airways: a connection joins exactly two; use hub")
        else:
            kind[i] = CONNECTION if k == "connection" else HUB
    return kind


def read_network(path, crs: str | None = None) -> Network:
    """Read and validate a GraphML network file (see `build_network`)."""
    return build_network(read_graph(path), crs=crs)


def from_arrays(xyz, edges, node_ids=None, r_IT=None, h_IT=None, r_IS=None, kind=None, graph: bool = True) -> Network:
    """A `Network` straight from arrays in metres (for tests, generators and the API).

    ``graph=False`` builds no networkx graph (``Network.graph`` is None, so there is nothing to write
    results into) and, where every node has an airway, no two airways join the same nodes and only
    positions are given, reads the arrays directly instead of through one (`_plain_network`): the
    same network, several times faster on a city (`skydesign.plan` builds one per design round).
    """
    xyz = np.asarray(xyz, dtype=float)
    if xyz.shape[1] == 2:
        xyz = np.column_stack([xyz, np.zeros(len(xyz))])
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    n = len(xyz)
    ids = node_ids if node_ids is not None else [str(i) for i in range(n)]
    if not graph:
        plain = _plain_network(xyz, edges, ids) if (r_IT, h_IT, r_IS, kind) == (None,) * 4 else None
        if plain is not None:
            return plain
        return replace(from_arrays(xyz, edges, ids, r_IT, h_IT, r_IS, kind), graph=None)
    G = nx.Graph()
    for i, node in enumerate(ids):
        attrs = {"x": float(xyz[i, 0]), "y": float(xyz[i, 1]), "z": float(xyz[i, 2])}
        if kind is not None and kind[i] is not None:
            attrs["kind"] = kind[i]
        if r_IT is not None and np.isfinite(r_IT[i]):
            attrs["r_IT"] = float(r_IT[i])
        if h_IT is not None and np.isfinite(h_IT[i]):
            attrs["h_IT"] = float(h_IT[i])
        G.add_node(str(node), **attrs)
    for e, (u, v) in enumerate(edges):
        attrs = {}
        if r_IS is not None and np.isfinite(r_IS[e]):
            attrs["r_IS"] = float(r_IS[e])
        G.add_edge(str(ids[u]), str(ids[v]), **attrs)
    return build_network(G)


def _plain_network(xyz: np.ndarray, edges: np.ndarray, ids) -> Network | None:
    """`from_arrays` of positions and airways without its networkx graph: the nodes in the order given,
    the airways in the order networkx gives them (by their first node, in the order added, each from
    its first node); None where that needs the graph (a repeated id, a node without an airway, a loop,
    two airways between the same nodes, a position that is not a number), whose checks say why."""
    node_ids = tuple(str(i) for i in ids)
    n = len(node_ids)
    lo, hi = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    key = np.sort(lo * np.int64(max(n, 1)) + hi)
    if (not len(edges) or len(set(node_ids)) < n or (lo == hi).any() or not np.isfinite(xyz).all()
            or np.count_nonzero(np.bincount(edges.ravel(), minlength=n)) < n or (key[1:] == key[:-1]).any()):
        return None
    order = np.lexsort((np.arange(len(edges)), lo))
    ends = np.column_stack([lo[order], hi[order]])
    problems = _Problems("<graph>")
    crs_text, warnings = frames.input_crs("<graph>", None, None, xyz[:, :2], lonlat=False)
    return _assembled(node_ids, xyz, np.ones(n, dtype=bool), ends, crs_text, problems, list(warnings),
                      edge_refs=tuple(((node_ids[a], node_ids[b]),) for a, b in ends.tolist()), source="<graph>")
