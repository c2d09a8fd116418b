"""Step 8, the prepared network: `airway_graph` gives short ids in a stable order (``n1``, ``n2`` ...
west to east, ``a1`` ...), the street-graph ids (``source_nodes``, ``source_edges``, ``osmid``) and
names as attributes; `write_prepared` writes it. All nodes are at one altitude (no ``z`` is
written; a graph ``altitude`` attribute is kept). `airway_arrays` gives what
`skydesign.network.build_network` reads from that graph, in its order, as arrays (`AirwayArrays`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import networkx as nx
import numpy as np

from skydesign import __version__
from skydesign.io import RawGraph, graphml_text, refuse_overwriting_input, write_text_atomic
from skydesign.params import Params
from skydesign.prepare.chains import Chains
from skydesign.prepare.pieces import Pieces
from skydesign.prepare.streets import Streets, as_list, truthy
from skydesign.prepare.tolerances import Tolerances


#: Graph attributes prepare writes: where the network came from and the settings that made it.
PROVENANCE_ATTRS = ("prepared_by", "prepared_from", "prepared_sha256", "simplify_tolerance_m",
                    "consolidate_tolerance_m", "merge_tolerance_m", "min_stub_m", "min_airway_m",
                    "prepared_r_a", "prepared_r_AW", "prepared_h_AW", "prepared_r_t")
#: Node attributes not copied to the prepared graph: positions (rewritten), and values that
#: describe the street graph and would be stale or contradictory for the airway network.
_NODE_ATTRS_DROPPED = frozenset({"x", "y", "z", "lon", "lat", "street_count", "kind", "r_IT", "h_IT"})
#: ``json.dumps(value, default=str)``, one encoder for every attribute (the same text, without an encoder a call).
_dumps = json.JSONEncoder(default=str).encode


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


def provenance(raw: RawGraph, tol: Tolerances, params: Params) -> dict:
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


def stable_order(xy_m: np.ndarray) -> np.ndarray:
    """Rank of each point west to east (then south to north), positions rounded to the millimetre."""
    r = np.round(np.asarray(xy_m, dtype=float), 3)
    order = np.lexsort((np.arange(len(r)), r[:, 1], r[:, 0]))
    rank = np.empty(len(r), dtype=np.int64)
    rank[order] = np.arange(len(r))
    return rank


def graph_attributes(st: Streets, raw: RawGraph, tol: Tolerances, params: Params) -> dict:
    """The prepared graph's attributes: the input's, its ``crs``, then `provenance`."""
    attrs = dict(st.graph_attrs)
    if st.frame.crs is not None:
        attrs["crs"] = st.frame.crs
    attrs.update(provenance(raw, tol, params))
    return attrs


def _graph_order(pieces: Pieces) -> tuple[np.ndarray, list, np.ndarray, np.ndarray]:
    """Each node's rank (its place among the graph's nodes, id ``n{rank + 1}``), the ids of the nodes,
    the airways' ends as ranks (lower first) and the order the airways are added in (by those ends)."""
    rank = stable_order(pieces.node_xy_m)
    ids = [f"n{r + 1}" for r in rank]
    edges = np.sort(rank[pieces.edges], axis=1) if len(pieces.edges) else pieces.edges
    order = np.lexsort((edges[:, 1], edges[:, 0])) if len(edges) else np.zeros(0, dtype=np.int64)
    return rank, ids, edges, order


def airway_lengths_m(pieces: Pieces) -> np.ndarray:
    """(m,) the length of each airway piece, metres."""
    if not len(pieces.edges):
        return np.zeros(0)
    return np.linalg.norm(pieces.node_xy_m[pieces.edges[:, 0]] - pieces.node_xy_m[pieces.edges[:, 1]], axis=1)


def _roles(pieces: Pieces) -> list:
    """Per node, ``bend`` (a bend between two airways) or ``junction``."""
    degree = np.bincount(pieces.edges.ravel(), minlength=len(pieces.node_xy_m)).tolist()
    return ["bend" if bend and degree[i] == 2 else "junction" for i, bend in enumerate(pieces.is_bend.tolist())]


def airway_graph(st: Streets, chains: Chains, pieces: Pieces, attrs: dict, length_m: np.ndarray) -> nx.Graph:
    """The nx.Graph of straight airways with short ids (``n1`` ..., ``a1`` ...) and street attributes;
    ``attrs`` its graph attributes (`graph_attributes`), ``length_m`` the pieces' lengths
    (`airway_lengths_m`)."""
    G = nx.Graph()
    G.graph.update(attrs)
    rank, ids, _, order = _graph_order(pieces)
    chain_attrs = [_chain_attrs(st, chains, c, ids, pieces) for c in range(len(chains.a))]
    street_names: list[set] = [set() for _ in range(len(ids))]
    for row, (p, q) in enumerate(pieces.edges.tolist()):
        for c in pieces.chains_of[row]:
            for name in chain_attrs[c].get("_names", ()):
                street_names[p].add(str(name))
                street_names[q].add(str(name))
    bend_streets: dict = {}
    for c, seq in enumerate(pieces.chain_nodes):
        for i in seq[1:-1]:
            bend_streets.setdefault(i, _dumps(chain_attrs[c]["source_edges"]))
    xy_in, role = pieces.node_xy_in.tolist(), _roles(pieces)  # read a node at a time
    for i in np.argsort(rank, kind="stable").tolist():
        attrs_i: dict[str, str | float] = {k: str(v) for k, v in pieces.node_attrs[i].items()
                                           if k not in _NODE_ATTRS_DROPPED and v is not None}
        x, y = xy_in[i]
        attrs_i.update(x=float(x), y=float(y), role=role[i], source_nodes=_dumps(pieces.node_sources[i]))
        if street_names[i]:
            attrs_i["streets"] = "; ".join(sorted(street_names[i]))
        if role[i] == "bend" and i in bend_streets:
            attrs_i["source_edges"] = bend_streets[i]
        G.add_node(ids[i], **attrs_i)
    edge_ends, lengths = pieces.edges.tolist(), length_m.tolist()
    for k, row in enumerate(order.tolist()):
        p, q = edge_ends[row]
        edge_attrs = _airway_attrs([chain_attrs[c] for c in pieces.chains_of[row]])
        G.add_edge(ids[p], ids[q], id=f"a{k + 1}", **edge_attrs, length_m=lengths[row])
    return G


@dataclass(frozen=True, eq=False)
class AirwayArrays:
    """What `skydesign.network.build_network` and `skydesign.plan.streets.read_streets` read from
    `airway_graph`'s graph, as arrays in the graph's order, without the other street attributes.

    Attributes
    ----------
    node_ids : ``n1``, ``n2`` ... in the graph's order.
    xy_in : (k, 2) their positions in the input CRS.
    role : per node, ``junction`` or ``bend``.
    source_nodes : per node, the street-graph node ids it stands for.
    edges : (m, 2) the two nodes of each airway (indices into ``node_ids``, the lower first), in
        the graph's order of airways (`skydesign.network.build_network`'s).
    name, highway : per airway, the names and classes of its streets joined by "; " (None: none).
    graph_attrs : the graph attributes (`graph_attributes`).
    """

    node_ids: tuple
    xy_in: np.ndarray
    role: tuple
    source_nodes: tuple
    edges: np.ndarray
    name: tuple
    highway: tuple
    graph_attrs: dict


def airway_arrays(st: Streets, chains: Chains, pieces: Pieces, attrs: dict) -> AirwayArrays:
    """`AirwayArrays` of the graph `airway_graph` makes (``attrs``: its graph attributes)."""
    rank, ids, edges, order = _graph_order(pieces)
    node = np.argsort(rank, kind="stable")  # the piece node at each place of the graph
    streets = [_chain_streets(st, chains, c) for c in range(len(chains.a))]
    role = _roles(pieces)
    name, highway = [], []
    for row in order.tolist():
        of = [streets[c] for c in pieces.chains_of[row]]
        names, highways = _merged([s[0] for s in of]), _merged([s[2] for s in of])
        name.append(_joined(names))
        highway.append(_joined(highways))
    nodes = node.tolist()
    return AirwayArrays(
        node_ids=tuple(ids[i] for i in nodes), xy_in=pieces.node_xy_in[node],
        role=tuple(role[i] for i in nodes), source_nodes=tuple(tuple(pieces.node_sources[i]) for i in nodes),
        edges=edges[order], name=tuple(name), highway=tuple(highway), graph_attrs=attrs,
    )


def _chain_streets(st: Streets, chains: Chains, c: int) -> tuple[list, list, list]:
    """The names, OSM ids and classes on chain ``c``'s street edges, each once, in order."""
    names: list[object] = []
    osmids: list[object] = []
    highways: list[object] = []
    for i in chains.members[c]:
        d = st.edge_attrs[i]
        for target, attr in ((names, "name"), (osmids, "osmid"), (highways, "highway")):
            for item in as_list(d.get(attr)):
                if item is not None and item not in target:
                    target.append(item)
    return names, osmids, highways


def _chain_attrs(st: Streets, chains: Chains, c: int, ids: list, pieces: Pieces) -> dict:
    """Street attributes of chain ``c``: its source edges, ids, names, classes and direction."""
    src = chains.members[c]
    names, osmids, highways = _chain_streets(st, chains, c)
    directions = {bool(f) for f in chains.forward[c]}
    oneway = len(directions) == 1 if st.directed else any(truthy(st.edge_attrs[i].get("oneway")) for i in src)
    seq = pieces.chain_nodes[c]
    ends = (ids[seq[0]], ids[seq[-1]]) if seq else ("", "")
    out = {"source_edges": [list(st.refs[i]) for i in src], "chain": f"{ends[0]}~{ends[1]}", "oneway": bool(oneway),
           "_names": names, "_osmids": osmids, "_highways": highways}
    if oneway and st.directed:
        out["oneway_from"] = ends[0] if True in directions else ends[1]
    return out


def _merged(lists: list) -> list:
    """The items of the chains' lists of one airway: of one chain, its list as it is; of several, the
    first's, then each next one's items not in the lists before it."""
    if len(lists) == 1:
        return lists[0]
    out: list = []
    for items in lists:
        out += [x for x in items if x not in out]
    return out


def _airway_attrs(chain_attrs: list) -> dict:
    """Edge attributes of one airway from the attributes of the chains it lies on (usually one)."""
    first = chain_attrs[0]
    merged = {key: _merged([ca[key] for ca in chain_attrs]) for key in ("source_edges", "_names", "_osmids", "_highways")}
    out = {"source_edges": _dumps(merged["source_edges"]),
           "chain": "; ".join(dict.fromkeys(ca["chain"] for ca in chain_attrs)),
           "oneway": bool(first["oneway"]) and len(chain_attrs) == 1}
    if out["oneway"] and "oneway_from" in first:
        out["oneway_from"] = first["oneway_from"]
    if merged["_names"]:
        out["name"] = _joined(merged["_names"])
    if merged["_osmids"]:
        out["osmid"] = _dumps(merged["_osmids"])
    if merged["_highways"]:
        out["highway"] = _joined(merged["_highways"])
    return out


def _joined(items: list) -> str | None:
    """An airway's street names or classes as its ``name`` / ``highway`` attribute: joined by "; " (None:
    none), the one format of `airway_graph` and `airway_arrays`."""
    return "; ".join(map(str, items)) if items else None


def write_prepared(path: str | Path, prepared: PreparedNetwork) -> None:
    """Write the prepared airway graph as GraphML, atomically; never over its input file."""
    if not prepared.source.startswith("<"):
        refuse_overwriting_input(path, prepared.source)
    write_text_atomic(path, graphml_text(prepared.graph))
