"""GraphML writing: the fast writer gives networkx the same graph as networkx's own writer."""

from __future__ import annotations

import math

import networkx as nx
from hypothesis import given, settings
from hypothesis import strategies as st

from skydesign.io import _networkx_graphml, graphml_text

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


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from([nx.Graph, nx.DiGraph, nx.MultiGraph, nx.MultiDiGraph]),
       nodes=st.lists(st.tuples(names, st.dictionaries(names, values, max_size=3)), min_size=1, max_size=6,
                      unique_by=lambda t: t[0]),
       edges=st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5), st.dictionaries(names, values, max_size=2)),
                      max_size=8),
       graph_attrs=st.dictionaries(names.filter(lambda s: s not in ("node_default", "edge_default")), values,
                                   max_size=3))
def test_graphml_text_reads_back_as_networkx_writes(kind, nodes, edges, graph_attrs):
    G = kind()
    G.graph.update(graph_attrs)
    for node, attrs in nodes:
        G.add_node(node, **attrs)
    ids = [n for n, _ in nodes]
    for u, v, attrs in edges:
        G.add_edge(ids[u % len(ids)], ids[v % len(ids)], **attrs)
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
