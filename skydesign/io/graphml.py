"""GraphML: reading networks safely (size and element caps, no entity expansion) and writing them."""

from __future__ import annotations

import contextlib
import gc
import hashlib
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import networkx as nx
import numpy as np
from defusedxml import DefusedXmlException
from defusedxml.ElementTree import fromstring as defused_fromstring
from networkx.readwrite.graphml import GraphMLReader

from skydesign.errors import InputError

#: Largest GraphML file read by default (bytes). A whole city of 100k airways is ~60 MB.
MAX_INPUT_BYTES = int(os.environ.get("SKYDESIGN_MAX_INPUT_BYTES", 1 << 30))


#: Most XML elements read by default. Each costs ~350 bytes of memory once parsed, whatever its
#: size in the file (an empty ``<node/>`` is 7 bytes), so the byte cap alone would admit ~45 GB;
#: a 100k-airway city has ~0.5 M elements, an OSMnx street graph ~11 per street.
MAX_INPUT_ELEMENTS = int(os.environ.get("SKYDESIGN_MAX_INPUT_ELEMENTS", 5_000_000))


@contextlib.contextmanager
def gc_paused():
    """Pause Python's cyclic garbage collector while building many small, acyclic containers.

    Reading, validating or writing a city creates millions of dicts and strings; the collector would
    rescan them again and again as they pile up (40 % of a 100k-airway read). Nothing built here
    forms a cycle, so pausing it frees no less memory.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


#: Objects put in the oldest generation by `gc_deferred` since that generation was last collected, and
#: its size then (CPython's own bookkeeping is not exposed).
_DEFERRED = {"promoted": 0, "old": 0}


@contextlib.contextmanager
def gc_deferred():
    """Pause the cyclic garbage collector for a step and collect once when it ends.

    For steps that build (and drop) containers by the hundred thousand, some in cycles (a networkx
    graph holds views of itself), beside a large long-lived heap: run by its thresholds, the collector
    would traverse that whole heap each time the step's survivors grow by a quarter of it, several
    times in one step. Here the young generations (what the step made and kept, and its cycles) are
    collected at the end, and the whole heap too when the steps have moved more than a quarter of
    the oldest generation's size into it since it was last collected (CPython's rule, which a paused
    collector never applies), which frees the cycles of earlier steps' dropped results. Nested inside
    a paused collector, it leaves it paused and collects nothing.
    """
    enabled = gc.isenabled()
    with gc_paused():
        try:
            yield
        finally:
            if enabled:  # collected before the collector runs again
                _DEFERRED["promoted"] += len(gc.get_objects(generation=0)) + len(gc.get_objects(generation=1))
                if 4 * _DEFERRED["promoted"] > _DEFERRED["old"]:
                    gc.collect()
                    _DEFERRED.update(promoted=0, old=len(gc.get_objects(generation=2)))
                else:
                    gc.collect(1)


@dataclass(frozen=True)
class RawGraph:
    """A parsed GraphML graph with where it came from.

    ``declared`` holds the node ids declared by ``<node>`` elements (networkx silently adds the
    endpoints of edges that name undeclared nodes; validation reports them).
    """

    graph: nx.Graph
    path: str
    sha256: str
    declared: frozenset

    @classmethod
    def of(cls, source: "RawGraph | nx.Graph") -> "RawGraph":
        """``source`` as a `RawGraph`: a networkx graph built in memory (``<graph>``, every node declared)."""
        if isinstance(source, RawGraph):
            return source
        return cls(graph=source, path="<graph>", sha256="", declared=frozenset(map(str, source.nodes)))


def read_graph(path: str | Path) -> RawGraph:
    """Read a GraphML file with a size cap and no DTD, entities or external references."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}; check the path")
    if path.is_dir():
        raise InputError(f"{path} is a folder, not a GraphML file")
    if size > MAX_INPUT_BYTES:
        raise InputError(
            f"{path} is {size / 2**20:.0f} MiB, over the {MAX_INPUT_BYTES / 2**20:.0f} MiB limit; "
            "raise SKYDESIGN_MAX_INPUT_BYTES if the file is trusted"
        )
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}")
    return parse_graph(data, source=str(path))


def parse_graph(data: bytes | str, source: str = "<string>") -> RawGraph:
    """Parse GraphML text or bytes (see `read_graph`)."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    if len(data) > MAX_INPUT_BYTES:
        raise InputError(f"{source} is over the {MAX_INPUT_BYTES / 2**20:.0f} MiB input limit")
    sha256 = hashlib.sha256(data).hexdigest()
    if not data.strip():
        raise InputError(f"{source} is empty: give a GraphML network file")
    if b"\x00" in data[:4096] and not data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise InputError(f"{source} is binary, not GraphML text: give a GraphML network file")
    elements = count_elements(data)
    if elements > MAX_INPUT_ELEMENTS:
        raise InputError(
            f"{source} holds about {elements:,} XML elements, over the limit of {MAX_INPUT_ELEMENTS:,} "
            "(each costs memory once parsed); raise SKYDESIGN_MAX_INPUT_ELEMENTS if the file is trusted"
        )
    with gc_paused():
        return _parse_graph(data, source, sha256)


def count_elements(data: bytes) -> int:
    """The number of start tags in XML bytes, counted without parsing (C speed, no memory).

    Exact unless ``<`` appears inside comments, CDATA or processing instructions, where it counts
    too (an upper bound, then).
    """
    return data.count(b"<") - data.count(b"</") - data.count(b"<?") - data.count(b"<!")


def _duplicates(values) -> list:
    seen, twice = set(), []
    for value in values:
        if value in seen and value not in twice:
            twice.append(value)
        seen.add(value)
    return twice


def _unique_ids(source: str, root, graph, ns: str) -> frozenset:
    """The declared node ids; `InputError` when a node id or a key id appears twice (networkx would
    silently keep the later one: a network other than the one in the file)."""
    problems = []
    keys = _duplicates(key.get("id") for key in root.iter(f"{{{ns}}}key"))
    if keys:
        problems.append(f"{source}: key id(s) {', '.join(map(repr, keys[:5]))} are declared more than once; "
                        "give each <key> its own id")
    ids = [node.get("id") for node in graph.iter(f"{{{ns}}}node")]
    declared = frozenset(ids)
    if None in declared:
        problems.append(f"{source}: {ids.count(None)} <node> element(s) have no id attribute; give each <node> an id")
        ids = [i for i in ids if i is not None]
    if len(set(ids)) < len(ids):
        twice = _duplicates(ids)
        more = f" and {len(twice) - 5} more" if len(twice) > 5 else ""
        problems.append(f"{source}: node id(s) {', '.join(map(repr, twice[:5]))}{more} are declared more than once; "
                        "give each <node> its own id")
    if problems:
        raise InputError(problems)
    return declared


def _parse_graph(data: bytes, source: str, sha256: str) -> RawGraph:
    try:
        root = defused_fromstring(data, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    except DefusedXmlException as exc:
        raise InputError(
            f"{source} declares a DTD, entities or external references ({type(exc).__name__}); "
            "GraphML needs none, and they are refused for safety: remove the <!DOCTYPE ...> block"
        )
    except Exception as exc:  # ParseError, and decoding errors of malformed encodings
        raise InputError(f"{source} is not well-formed XML: {exc}; is it a GraphML file?")
    reader = GraphMLReader(node_type=str)
    ns = reader.NS_GRAPHML
    if root.tag != f"{{{ns}}}graphml":
        raise InputError(
            f"{source} is XML but not GraphML (root element <{root.tag}>, expected <graphml> "
            f"in the namespace {ns})"
        )
    graphs = root.findall(f"{{{ns}}}graph")
    if not graphs:
        raise InputError(f"{source} holds no <graph> element: it has no network")
    if len(graphs) > 1:
        raise InputError(f"{source} holds {len(graphs)} graphs; skydesign reads one network per file")
    declared = _unique_ids(source, root, graphs[0], ns)
    try:
        reader.xml = root
        with warnings.catch_warnings():  # a <key> without attr.type is a string, GraphML's default: nothing to warn of
            warnings.filterwarnings("ignore", message="No key type for id", category=UserWarning)
            keys, defaults = reader.find_graphml_keys(root)
        graph = _make_graph(reader, graphs[0], keys, defaults)
    except (nx.NetworkXError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{source}: invalid GraphML: {exc}")
    return RawGraph(graph=graph, path=source, sha256=sha256, declared=declared)


class _Unusual(Exception):
    """A GraphML feature the direct reader leaves to networkx (nested graphs, ports, yfiles data)."""


def _make_graph(reader: GraphMLReader, graph_xml, keys: dict, defaults: dict) -> nx.Graph:
    """The graph networkx's ``GraphMLReader.make_graph`` builds, built in one pass over the elements.

    Same node and edge order, attribute types, multigraph detection and edge ids; anything
    unusual (nested graphs, ports, yfiles data, hyperedges) goes to networkx itself.
    """
    try:
        return _make_graph_directly(reader, graph_xml, keys, defaults)
    except _Unusual:
        return reader.make_graph(graph_xml, keys, defaults)


# one pass over every element of a city file: the per-element work stays in this frame (a call per
# element would cost what reading directly saves)
def _make_graph_directly(reader: GraphMLReader, graph_xml, keys: dict, defaults: dict) -> nx.Graph:  # noqa: C901, PLR0915
    ns = f"{{{reader.NS_GRAPHML}}}"
    node_tag, edge_tag, data_tag = f"{ns}node", f"{ns}edge", f"{ns}data"
    unusual = {f"{ns}port", f"{ns}graph", f"{ns}hyperedge"}
    names = {k: v["name"] for k, v in keys.items()}
    types = {k: v["type"] for k, v in keys.items()}
    to_bool = reader.convert_bool

    def decode(element) -> dict:
        data = {}
        for child in element:
            if child.tag != data_tag:
                if child.tag in unusual:
                    raise _Unusual
                continue
            if len(child):
                raise _Unusual
            key = child.get("key")
            if key not in names:
                raise nx.NetworkXError(f"Bad GraphML data: no key {key}")
            text = child.text
            if text is not None:
                kind = types[key]
                data[names[key]] = to_bool[text.lower()] if kind is bool else kind(text)
        return data

    directed = graph_xml.get("edgedefault") == "directed"
    nodes, edges, edge_ids, seen = [], [], {}, set()
    multigraph = False
    for element in graph_xml:
        tag = element.tag
        if tag == node_tag:
            if element.get("yfiles.foldertype") == "group":
                raise _Unusual
            nodes.append((str(element.get("id")), decode(element)))
        elif tag == edge_tag:
            flag = element.get("directed")
            if directed and flag == "false":
                raise nx.NetworkXError("directed=false edge found in directed graph.")
            if not directed and flag == "true":
                raise nx.NetworkXError("directed=true edge found in undirected graph.")
            source, target = str(element.get("source")), str(element.get("target"))
            data = decode(element)
            edge_id = element.get("id")
            if edge_id:
                edge_ids[source, target] = edge_id
                try:
                    edge_id = int(edge_id)
                except ValueError:
                    pass
            else:
                edge_id = data.get("key")
            if (source, target) in seen or (not directed and (target, source) in seen):
                multigraph = True
            seen.add((source, target))
            edges.append((source, target, edge_id, data))
        elif tag in unusual:
            raise _Unusual
    if multigraph:
        G = nx.MultiDiGraph() if directed else nx.MultiGraph()
    else:
        G = nx.DiGraph() if directed else nx.Graph()
    G.graph["node_default"] = {}
    G.graph["edge_default"] = {}
    for key_id, value in defaults.items():
        scope = keys[key_id]["for"]
        if scope in ("node", "edge"):
            G.graph[f"{scope}_default"][keys[key_id]["name"]] = keys[key_id]["type"](value)
    G.add_nodes_from(nodes)
    if multigraph:
        G.add_edges_from(edges)
    else:
        G.add_edges_from((u, v, data) for u, v, _, data in edges)
        for (u, v), edge_id in edge_ids.items():
            G.edges[u, v]["id"] = edge_id
    G.graph.update(decode(graph_xml))
    return G


# --------------------------------------------------------------------------- GraphML writing
_GRAPHML_HEAD = (
    "<?xml version='1.0' encoding='utf-8'?>\n"
    '<graphml xmlns="http://graphml.graphdrawing.org/xmlns" '
    'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
    'xsi:schemaLocation="http://graphml.graphdrawing.org/xmlns '
    'http://graphml.graphdrawing.org/xmlns/1.0/graphml.xsd">\n'
)


#: GraphML attr.type of the plain Python types, as networkx writes them.
_XML_TYPES = {bool: "boolean", int: "long", float: "double", str: "string"}


def _xml_type(value) -> str | None:
    """GraphML attr.type of a value as networkx writes it (None: not a plain scalar)."""
    kind = _XML_TYPES.get(type(value))
    if kind is not None:
        return kind
    if isinstance(value, (bool, np.bool_)):
        return "boolean"
    if isinstance(value, (int, np.integer)):
        return "long"
    if isinstance(value, (float, np.floating)):
        return "double"
    return "string" if isinstance(value, str) else None


def _attr(value) -> str:
    """A quoted XML attribute value (ids are most often plain, so quote them without escaping)."""
    s = str(value)
    return f'"{s}"' if s.isalnum() else quoteattr(s)


def graphml_text(graph: nx.Graph, extra_graph: dict | None = None, extra_nodes: dict | None = None,
                 extra_edges: dict | None = None, drop_defaults: bool = False) -> str:
    """GraphML of a graph, read back by networkx as the same graph (types as networkx writes them).

    ``extra_*`` add attributes on the way out, as if set on a copy of the graph (nodes keyed as in
    the graph, edges ``(u, v)`` or ``(u, v, key)``); ``drop_defaults`` leaves out the graph's
    ``node_default``/``edge_default``. Written directly as text, without networkx's element tree;
    graphs with values other than str/int/float/bool, or with attribute defaults, go through
    networkx's writer.
    """
    with gc_paused():
        return _graphml_text(graph, extra_graph, extra_nodes, extra_edges, drop_defaults)


# one pass writing every element of a city (see _make_graph_directly)
def _graphml_text(graph: nx.Graph, extra_graph, extra_nodes, extra_edges, drop_defaults: bool) -> str:  # noqa: C901
    def fallback() -> str:
        return _networkx_graphml(with_attributes(graph, extra_graph, extra_nodes, extra_edges, drop_defaults))

    if not drop_defaults and (graph.graph.get("node_default") or graph.graph.get("edge_default")):
        return fallback()  # attribute defaults: networkx writes them into the keys
    extra_nodes = extra_nodes or {}
    extra_edges = extra_edges or {}
    keys: dict[tuple, str] = {}
    body: list[str] = []

    heads: dict[tuple, str] = {}  # (name, scope, Python type) -> the opening <data> tag

    def add_data(attrs: dict, scope: str, indent: str) -> bool:
        for name, value in attrs.items():
            kind = type(value)
            head = heads.get((name, scope, kind))
            if head is None:
                xml_type = _xml_type(value)
                if xml_type is None:
                    return False
                key = keys[(name, scope, kind)] = f"d{len(keys)}"
                kinds[key] = (name, scope, xml_type)
                head = heads[(name, scope, kind)] = f'{indent}<data key="{key}">'
            body.append(head + (escape(value) if kind is str else str(value)) + "</data>")
        return True

    kinds: dict[str, tuple] = {}
    graph_data = {k: v for k, v in graph.graph.items() if k not in ("node_default", "edge_default")}
    graph_data.update(extra_graph or {})
    if not add_data(graph_data, "graph", "    "):
        return fallback()
    undirected = not graph.is_directed()
    for node, attrs in graph.nodes(data=True):
        extra = extra_nodes.get(node)
        if extra:
            attrs = {**attrs, **extra}
        if not attrs:
            body.append(f"    <node id={_attr(node)} />")
            continue
        body.append(f"    <node id={_attr(node)}>")
        if not add_data(attrs, "node", "      "):
            return fallback()
        body.append("    </node>")
    multi = graph.is_multigraph()
    for edge in graph.edges(keys=True, data=True) if multi else graph.edges(data=True):
        head = f"    <edge source={_attr(edge[0])} target={_attr(edge[1])}" + (f" id={_attr(edge[2])}" if multi else "")
        attrs = edge[-1]
        if extra_edges:
            extra = extra_edges.get(edge[:-1])
            if extra is None and undirected:
                extra = extra_edges.get((edge[1], edge[0], *edge[2:-1]))
            if extra:
                attrs = {**attrs, **extra}
        if not attrs:
            body.append(head + " />")
            continue
        body.append(head + ">")
        if not add_data(attrs, "edge", "      "):
            return fallback()
        body.append("    </edge>")
    # one key per (name, scope, type), as networkx does; keys of the same GraphML type are merged
    merged: dict[tuple, str] = {}
    rename = {}
    for key, triple in kinds.items():
        rename[key] = merged.setdefault(triple, key)
    key_lines = [f'  <key id="{key}" for="{scope}" attr.name={quoteattr(name)} attr.type="{kind}" />'
                 for (name, scope, kind), key in merged.items()]
    text = "\n".join(body)
    if len(merged) < len(kinds):
        for key, to in rename.items():
            if key != to:
                text = text.replace(f'<data key="{key}">', f'<data key="{to}">')
    direction = "directed" if graph.is_directed() else "undirected"
    return "".join([_GRAPHML_HEAD, "\n".join(key_lines), "\n" if key_lines else "",
                    f'  <graph edgedefault="{direction}">\n', text, "\n" if body else "",
                    "  </graph>\n</graphml>\n"])


def with_attributes(graph: nx.Graph, extra_graph=None, extra_nodes=None, extra_edges=None,
                    drop_defaults: bool = False) -> nx.Graph:
    """A copy of the graph with the extra attributes set (see `graphml_text`)."""
    G = graph.copy()
    for node, extra in (extra_nodes or {}).items():
        G.nodes[node].update(extra)
    for edge, extra in (extra_edges or {}).items():
        G.edges[edge].update(extra)
    G.graph.update(extra_graph or {})
    if drop_defaults:
        G.graph.pop("node_default", None)
        G.graph.pop("edge_default", None)
    return G


def _networkx_graphml(graph: nx.Graph) -> str:
    return "\n".join(nx.generate_graphml(graph, prettyprint=True)) + "\n"
