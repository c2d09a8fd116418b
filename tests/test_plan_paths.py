"""Route lengths of `skydesign design`'s detour ratios, checked against networkx's Dijkstra.

`path_lengths_m` runs scipy's csgraph Dijkstra, where a zero-length edge is an explicit stored zero:
these tests pin that such an edge joins its nodes, that parallel edges count by the shortest, that
unreachable nodes are infinite, and that every length equals networkx's to the last bit.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from skydesign.plan.design import PATH_BLOCK_VALUES, path_lengths_m


def networkx_lengths(n_nodes: int, edges, length_m, nodes) -> np.ndarray:
    """The same table by networkx (a simple graph keeping the shortest of parallel edges)."""
    G = nx.Graph()
    G.add_nodes_from(range(n_nodes))
    for (a, b), w in zip(edges, length_m):
        if a != b and (not G.has_edge(a, b) or G[a][b]["length"] > w):
            G.add_edge(int(a), int(b), length=float(w))
    out = np.full((len(nodes), len(nodes)), np.inf)
    for i, a in enumerate(nodes):
        dist = nx.single_source_dijkstra_path_length(G, int(a), weight="length")
        for j, b in enumerate(nodes):
            if int(b) in dist:
                out[i, j] = dist[int(b)]
    return out


def random_graph(seed: int, n_nodes: int = 60):
    """Two components and an isolated node, with zero-length edges, parallel edges and loops; lengths
    with long decimal expansions (so a different order of additions would show in the last bits)."""
    rng = np.random.default_rng(seed)
    half = n_nodes // 2
    edges = []
    for lo, hi in ((0, half), (half, n_nodes - 1)):  # node n_nodes - 1 is isolated
        edges += [(int(a), int(b)) for a, b in rng.integers(lo, hi, (3 * (hi - lo), 2))]
    edges += [edges[k] for k in rng.integers(0, len(edges), 10)]  # parallel copies (new lengths below)
    length = rng.uniform(0.1, 250.0, len(edges)) * math.pi
    length[rng.random(len(edges)) < 0.2] = 0.0
    return n_nodes, np.array(edges), length


def test_a_zero_length_edge_joins_its_nodes_at_no_cost():
    # 0 =0= 1 -3- 2,  3 alone: by hand
    got = path_lengths_m(4, np.array([[0, 1], [1, 2]]), np.array([0.0, 3.0]), np.arange(4))
    inf = np.inf
    assert got.tolist() == [[0.0, 0.0, 3.0, inf], [0.0, 0.0, 3.0, inf], [3.0, 3.0, 0.0, inf], [inf, inf, inf, 0.0]]


def test_a_shorter_parallel_edge_wins_whatever_its_place_and_loops_are_ignored():
    edges = np.array([[0, 1], [1, 0], [0, 1], [1, 1]])
    for lengths in ([5.0, 2.0, 7.0, 0.0], [2.0, 7.0, 5.0, 0.0], [7.0, 5.0, 0.0, 1.0]):
        assert path_lengths_m(2, edges, np.array(lengths), np.array([0, 1]))[0, 1] == min(lengths[:3])


@pytest.mark.parametrize("seed", range(8))
def test_every_length_equals_networkx_to_the_last_bit(seed):
    n_nodes, edges, length = random_graph(seed)
    nodes = np.random.default_rng(100 + seed).choice(n_nodes, 12, replace=False)
    nodes[0] = n_nodes - 1  # the isolated node: unreachable from and to every other
    got = path_lengths_m(n_nodes, edges, length, nodes)
    want = networkx_lengths(n_nodes, edges, length, nodes)
    assert np.isinf(want).any() and np.isfinite(want).sum() > len(nodes)  # both components are met
    assert np.array_equal(got, want)  # bit for bit, infinities where networkx finds no route


def test_searching_in_blocks_gives_the_same_table(monkeypatch):
    n_nodes, edges, length = random_graph(3)
    nodes = np.arange(n_nodes)
    whole = path_lengths_m(n_nodes, edges, length, nodes)
    monkeypatch.setattr("skydesign.plan.design.PATH_BLOCK_VALUES", 2 * n_nodes)  # 2 sources per block
    assert PATH_BLOCK_VALUES > 2 * n_nodes
    assert np.array_equal(path_lengths_m(n_nodes, edges, length, nodes), whole)
