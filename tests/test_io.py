"""GraphML writing: the fast writer gives networkx the same graph as networkx's own writer."""

from __future__ import annotations

import math

import networkx as nx
from hypothesis import given, settings
from hypothesis import strategies as st

from skydesign.io import graphml_text
from skydesign.io.graphml import _networkx_graphml

names = st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), min_size=1, max_size=6)
values = st.one_of(st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=False), names)


def _same(g1: nx.Graph, g2: nx.Graph) -> None:
    """Equal graphs: type, graph attributes, nodes and edges in order, values and their types."""
    assert type(g1) is type(g2)
    assert g1.graph == g2.graph
    assert list(g1.nodes(data=True)) == list(g2.nodes(data=True))
    e1 = g1.edges(keys=True, data=True) if g1.is_multigraph() else g1.edges(data=True)
    e2 = g2.edges(keys=True, data=True) if g2.is_multigraph() else g2.edges(data=True)
    assert list(e1) == list(e2)
    for (_, a1), (_, a2) in zip(g1.nodes(data=True), g2.nodes(data=True)):
        assert [type(v) for v in a1.values()] == [type(v) for v in a2.values()]


@st.composite
def random_graphs(draw, graph_attrs: bool = True) -> nx.Graph:
    """Any of the four graph types, up to 6 nodes and 8 edges, with attributes of every plain type."""
    G = draw(st.sampled_from([nx.Graph, nx.DiGraph, nx.MultiGraph, nx.MultiDiGraph]))()
    if graph_attrs:
        keys = names.filter(lambda s: s not in ("node_default", "edge_default"))
        G.graph.update(draw(st.dictionaries(keys, values, max_size=3)))
    nodes = draw(st.lists(st.tuples(names, st.dictionaries(names, values, max_size=3)), min_size=1, max_size=6,
                          unique_by=lambda t: t[0]))
    for node, attrs in nodes:
        G.add_node(node, **attrs)
    ids = [n for n, _ in nodes]
    for u, v, attrs in draw(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5),
                                               st.dictionaries(names, values, max_size=2)), max_size=8)):
        G.add_edge(ids[u % len(ids)], ids[v % len(ids)], **attrs)
    return G


@settings(max_examples=60, deadline=None)
@given(G=random_graphs())
def test_graphml_text_reads_back_as_networkx_writes(G):
    _same(nx.parse_graphml(graphml_text(G)), nx.parse_graphml(_networkx_graphml(G)))


def test_graphml_text_falls_back_for_values_networkx_must_judge():
    G = nx.Graph()
    G.add_node("a", tags=[1, 2])  # networkx refuses lists: the same error as before
    try:
        graphml_text(G)
    except nx.NetworkXError as exc:
        assert "list" in str(exc)
    else:  # pragma: no cover - networkx accepted it
        raise AssertionError("a list attribute was written")
    read_back = nx.parse_graphml(graphml_text(nx.path_graph(3)))  # the reader adds empty defaults
    assert read_back.graph == {"node_default": {}, "edge_default": {}}
    assert nx.parse_graphml(graphml_text(read_back)).graph == read_back.graph
    H = nx.Graph(node_default={"r_IT": 1.0})
    H.add_node("a", x=math.pi)
    assert nx.parse_graphml(graphml_text(H)).nodes["a"]["x"] == math.pi


# --------------------------------------------------------------------------- GraphML reading
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from skydesign.io import parse_graph  # noqa: E402

ROOT = Path(__file__).resolve().parent
GRAPHML_FILES = sorted((ROOT / "fixtures").glob("*.graphml")) + sorted((ROOT.parent / "cases").glob("*.graphml")) \
    + sorted((ROOT.parent.parent / "shared" / "data").glob("*.graphml"))


def _same_as_networkx(text: bytes) -> None:
    ours = parse_graph(text).graph
    theirs = nx.parse_graphml(text, node_type=str)
    _same(ours, theirs)
    e1 = ours.edges(keys=True, data=True) if ours.is_multigraph() else ours.edges(data=True)
    e2 = theirs.edges(keys=True, data=True) if theirs.is_multigraph() else theirs.edges(data=True)
    for a, b in zip(e1, e2):
        assert [type(v) for v in a[-1].values()] == [type(v) for v in b[-1].values()]


@pytest.mark.parametrize("path", GRAPHML_FILES, ids=lambda p: p.name)
def test_reader_builds_the_graph_networkx_builds(path):
    _same_as_networkx(path.read_bytes())


@settings(max_examples=60, deadline=None)
@given(G=random_graphs(graph_attrs=False), edge_ids=st.booleans())
def test_reader_matches_networkx_on_random_graphs(G, edge_ids):
    text = _networkx_graphml(G)
    if edge_ids and not G.is_multigraph():  # ids on edges of a simple graph become an "id" attribute
        text = text.replace("<edge ", '<edge id="e" ', 1)
    _same_as_networkx(text.encode("utf-8"))


def test_reader_leaves_yfiles_and_nested_graphs_to_networkx():
    text = b"""<?xml version='1.0' encoding='utf-8'?>
<graphml xmlns="http://graphml.graphdrawing.org/xmlns" xmlns:y="http://www.yworks.com/xml/graphml">
  <key id="d0" for="node" yfiles.type="nodegraphics"/>
  <graph edgedefault="directed">
    <node id="a"><data key="d0"><y:ShapeNode><y:NodeLabel>A</y:NodeLabel></y:ShapeNode></data></node>
    <node id="b"/>
    <edge source="a" target="b"/>
  </graph>
</graphml>"""
    _same_as_networkx(text)
    assert parse_graph(text).graph.nodes["a"]["label"] == "A"


@pytest.mark.parametrize("kind", [nx.Graph, nx.DiGraph, nx.MultiGraph, nx.MultiDiGraph])
def test_graphml_text_extras_are_written_as_if_set_on_a_copy(kind):
    from skydesign.io import with_attributes

    G = kind(node_default={"q": 1})
    G.add_edge("a", "b", w=1.0)
    G.add_edge("c", "b")
    edge = ("b", "a", 0) if G.is_multigraph() else ("b", "a")  # undirected: either orientation
    if G.is_directed():
        edge = ("a", "b", 0) if G.is_multigraph() else ("a", "b")
    extras = ({"method": "paper"}, {"a": {"r_IT": 12.5}}, {edge: {"r_IS": 3.0}})
    text = graphml_text(G, *extras, drop_defaults=True)
    _same(nx.parse_graphml(text), nx.parse_graphml(_networkx_graphml(with_attributes(G, *extras, drop_defaults=True))))
    back = nx.parse_graphml(text)
    assert back.nodes["a"]["r_IT"] == 12.5 and back.graph["method"] == "paper"
    assert (back.edges["a", "b", 0] if back.is_multigraph() else back.edges["a", "b"])["r_IS"] == 3.0
    assert "r_IT" not in G.nodes["a"]  # the input graph is left as it was


# --------------------------------------------------------------------------- nothing lost
def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    import os

    from skydesign.io import write_text_atomic

    out = tmp_path / "city.sized.graphml"
    out.write_text("the previous result\n")

    def interrupted(fd):
        raise KeyboardInterrupt  # Ctrl-C while the new text is being flushed to disk

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(out, "half of a new result")
    assert out.read_text() == "the previous result\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["city.sized.graphml"]


def test_cli_says_when_the_output_folder_cannot_be_written(tmp_path):
    import subprocess
    import sys

    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the output folder should be\n")
    net = ROOT.parent / "cases" / "city16.graphml"
    before = net.read_bytes()
    proc = subprocess.run([sys.executable, "-m", "skydesign", "size", str(net), "--no-report", "--no-simulate", "-q",
                           "-o", str(blocker / "out.graphml")], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert "cannot write" in proc.stderr and "choose a writable folder" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert net.read_bytes() == before


def test_sized_graph_keeps_the_keys_of_a_graph_built_in_memory():
    from skydesign.network import build_network
    from skydesign.params import Params
    from skydesign.pipeline import sized_graph
    from skydesign.sizing import size

    G = nx.Graph()
    for k, (x, y) in enumerate([(0, 0), (300, 0), (0, 300), (-300, 20)]):
        G.add_node(k, x=float(x), y=float(y))  # integer keys, as networkx generators make them
    G.add_edges_from([(0, 1), (0, 2), (0, 3)])
    result = size(build_network(G), Params())
    H = sized_graph(result)
    assert sorted(H.nodes) == [0, 1, 2, 3]
    ids = result.design.network.node_ids
    assert [H.nodes[int(i)]["r_IT"] for i in ids] == result.design.r_IT.tolist()
    assert "r_IT" not in G.nodes[0]  # the input graph is left as it was


def test_sized_outputs_of_a_network_without_its_input_graph_say_so(tmp_path):
    # a Network made directly (graph None by default) has no graph to extend: an InputError, not a TypeError
    import dataclasses

    from skydesign.errors import InputError
    from skydesign.network import from_arrays
    from skydesign.params import Params
    from skydesign.pipeline import sized_graph, write_sized
    from skydesign.sizing import size

    net = dataclasses.replace(from_arrays([(0, 0), (300, 0), (0, 300)], [(0, 1), (0, 2)]), graph=None)
    result = size(net, Params())
    with pytest.raises(InputError, match=r"no input graph .* build it with build_network"):
        sized_graph(result)
    out = tmp_path / "sized.graphml"
    with pytest.raises(InputError, match="no input graph"):
        write_sized(out, result)
    assert not out.exists()


def _network_fields(net):
    """The fields of a Network as comparable values (arrays as lists, NaN as None; the frame by its repr)."""
    import numpy as np

    arrays = [np.where(np.isnan(a), None, a).tolist() if a.dtype.kind == "f" else a.tolist()
              for a in (net.xyz, net.edges, net.kind, net.r_IT, net.h_IT, net.r_IS)]
    return (net.node_ids, *arrays, net.crs, repr(net.frame), net.edge_refs, net.source, net.sha256, net.graph_attrs,
            net.warnings)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 25), extra=st.integers(0, 40),
       odd=st.sampled_from(["none", "loop", "repeat", "isolated", "zero-length", "lonlat"]))
def test_from_arrays_without_a_graph_is_the_network_built_through_one(seed, n, extra, odd):
    # every node on a random path plus random extra airways in random order and orientation, read
    # directly; with a loop, a repeated airway or a node without one, through the graph; positions
    # on a 50 m grid (airways that cross nodes), two at one place, or looking like lon/lat
    import numpy as np

    from skydesign.errors import InputError
    from skydesign.network import from_arrays

    rng = np.random.default_rng(seed)
    xyz = np.column_stack([np.round(rng.uniform(-400, 400, (n, 2)) / 50.0) * 50.0, np.zeros(n)])
    xyz[:, 0] += np.arange(n)  # distinct positions
    path = rng.permutation(n)
    pairs = {(min(a, b), max(a, b)) for a, b in zip(path[:-1], path[1:])}
    pairs |= {(min(a, b), max(a, b)) for a, b in rng.integers(0, n, (extra, 2)) if a != b}
    edges = np.array(sorted(pairs))[rng.permutation(len(pairs))]
    flip = rng.random(len(edges)) < 0.5
    edges[flip] = edges[flip][:, ::-1]
    if odd == "loop":
        edges = np.vstack([edges, [[path[0], path[0]]]])
    elif odd == "repeat":
        edges = np.vstack([edges, edges[:1, ::-1]])
    elif odd == "isolated":
        xyz = np.vstack([xyz, [[1000.0, 1000.0, 0.0]]])
    elif odd == "zero-length":
        xyz[edges[0, 1]] = xyz[edges[0, 0]]
    elif odd == "lonlat":
        xyz[:, :2] = 24.0 + xyz[:, :2] / 2000.0
    ids = [f"n{k}" for k in rng.permutation(len(xyz))]
    built = []
    for graph in (True, False):
        try:
            net = from_arrays(xyz, edges, node_ids=ids, graph=graph)
        except InputError as err:
            built.append(("error", err.problems))
        else:
            assert (net.graph is None) == (not graph)
            built.append(_network_fields(net))
    assert built[0] == built[1]


def test_from_arrays_orders_airways_as_networkx_does_with_or_without_the_graph():
    # networkx lists an edge from the node it meets first, in the order the edges touched that node:
    # (2, 0) then (0, 1) from node 0, then (1, 2) from node 1
    from skydesign.network import from_arrays

    for graph in (True, False):
        net = from_arrays([(0, 0), (300, 0), (0, 300)], [(2, 0), (0, 1), (1, 2)], graph=graph)
        assert net.edges.tolist() == [[0, 2], [0, 1], [1, 2]]
        assert net.edge_refs == ((("0", "2"),), (("0", "1"),), (("1", "2"),))


def test_gc_deferred_frees_the_cycles_of_its_step_and_leaves_the_collector_as_it_found_it():
    import gc
    import weakref

    from skydesign.io import gc_deferred

    class Node:
        pass

    assert gc.isenabled()
    with pytest.raises(ValueError):
        with gc_deferred():
            assert not gc.isenabled()
            a, b = Node(), Node()
            a.other, b.other = b, a  # a cycle, unreachable once the step's names are gone
            gone = weakref.ref(a)
            del a, b
            raise ValueError("a failing step")
    assert gc.isenabled() and gone() is None  # collected at the step's end, even when it fails
    gc.disable()
    try:
        with gc_deferred():
            pass
        assert not gc.isenabled()  # a paused collector stays paused
    finally:
        gc.enable()


def test_gc_deferred_steps_free_the_cycles_of_results_dropped_by_later_steps():
    import weakref

    from skydesign.io import gc_deferred

    class Result:
        pass

    first, kept = None, None
    for _ in range(60):  # each step keeps a result in a cycle (as a networkx graph is) and drops the last one
        with gc_deferred():
            result = Result()
            result.me, result.load = result, [[] for _ in range(20_000)]
            first = first or weakref.ref(result)
            kept = result
            del result
    assert kept is not None and first() is None  # the heap was collected along the way, not only the young steps


def test_a_key_without_attr_type_is_read_as_text_without_a_warning():
    """GraphML's default attr.type is string: networkx reads such a key as text and warns; the reader
    reads it alike and says nothing (a warning of a library is not the user's)."""
    import warnings

    text = ('<?xml version="1.0"?><graphml xmlns="http://graphml.graphdrawing.org/xmlns">'
            '<key id="x" for="node" attr.name="x"/><key id="y" for="node" attr.name="y" attr.type="double"/>'
            '<graph edgedefault="undirected"><node id="a"><data key="x">0</data><data key="y">1.5</data></node></graph>'
            '</graphml>')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        raw = parse_graph(text, source="t.graphml")
    assert raw.graph.nodes["a"] == {"x": "0", "y": 1.5}
