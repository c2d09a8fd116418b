"""Route planning of the simulator: the batched planners against the one-route-at-a-time definitions."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from conftest import grid

from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.simulate import SwarmSettings
from skydesign.simulate.legs import LegBuilder
from skydesign.simulate.swarm import route_lengths
from skydesign.simulate.traffic import make_traffic
from skydesign.sizing import size


@pytest.fixture(scope="module")
def city():
    """A 4 x 4 grid (120 m) with an airport beside every node and one under a corner (a connector)."""
    base = grid(4, 4, 120.0)
    xyz = list(base.xyz) + [p + np.array([30.0, 20.0, 0.0]) for p in base.xyz] + [base.xyz[0] - np.array([0, 0, 40.0])]
    n = base.n_nodes
    edges = list(base.edges) + [(k, n + k) for k in range(n)] + [(0, 2 * n)]
    return size(from_arrays(np.array(xyz) + np.array([0, 0, 40.0]), edges), Params()).design


@pytest.mark.parametrize("hub, rotation, spacing", [("rotary", "ccw", None), ("direct", "cw", None), ("rotary", "cw", 30.0)])
def test_batched_route_legs_equal_route_by_route(city, hub, rotation, spacing):
    settings = SwarmSettings(uavs=300, seed=3, hub=hub).validated(3.0)
    traffic = make_traffic(city.network, settings, 3.0, np.random.default_rng(3))
    one = LegBuilder(city, hub, rotation, spacing)
    expected = [one.route_legs(r) for r in traffic.routes]
    batched = LegBuilder(city, hub, rotation, spacing)
    seq, seq_start = batched.routes_legs(traffic.routes)
    assert [seq[a:b].tolist() for a, b in zip(seq_start[:-1], seq_start[1:])] == expected
    assert batched.keys == one.keys  # the same legs, built in the same order: the same table
    a, b = one.table(), batched.table()
    for name in a.__dataclass_fields__.keys() - {"rows"}:  # the fields are views of every column of rows
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), err_msg=name)


def test_routes_are_shortest_paths_between_airports(city):
    net = city.network
    settings = SwarmSettings(uavs=400, seed=1).validated(3.0)
    traffic = make_traffic(net, settings, 3.0, np.random.default_rng(1))
    G = nx.Graph()
    G.add_weighted_edges_from((int(u), int(v), float(w)) for (u, v), w in zip(net.edges, net.length_m))
    ports = set(net.airports.tolist())
    lengths = route_lengths(net.xyz, traffic.routes)
    for r, length in zip(traffic.routes, lengths):
        assert r[0] in ports and r[-1] in ports and r[0] != r[-1]
        assert all(G.has_edge(int(u), int(v)) for u, v in zip(r[:-1], r[1:]))
        assert length == pytest.approx(nx.shortest_path_length(G, int(r[0]), int(r[-1]), weight="weight"), rel=1e-12)
        assert length == pytest.approx(sum(G[int(u)][int(v)]["weight"] for u, v in zip(r[:-1], r[1:])), rel=1e-12)
