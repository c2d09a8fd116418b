"""Traffic: who flies where and when (routes between airports, departure times, speeds, priorities)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from skydesign.errors import InputError
from skydesign.network import Network
from skydesign.simulate.settings import SwarmSettings, default_speeds


@dataclass(frozen=True, eq=False)
class Traffic:
    """One row per UAV.

    Attributes
    ----------
    routes : tuple of (k,) int arrays, node indices from the departure airport to the arrival airport.
    depart_s : (N,) earliest departure time.
    speed_max_mps : (N,) maximum speed.
    priority : (N,) integer priority (higher does not yield to lower).
    """

    routes: tuple
    depart_s: np.ndarray
    speed_max_mps: np.ndarray
    priority: np.ndarray

    @property
    def n(self) -> int:
        return len(self.routes)


def make_traffic(network: Network, settings: SwarmSettings, r_a: float, rng: np.random.Generator) -> Traffic:
    """Draw routes, departures, speeds and priorities for ``settings.uavs`` UAVs.

    Random routes join two different airports, uniformly drawn, by the shortest path by length.
    Draws happen in a fixed order (routes, departures, speeds, priorities), so a seed fixes all.
    """
    n = settings.uavs
    ports = network.airports
    if settings.routes is not None:
        routes = tuple(_explicit_route(network, r, k) for k, r in enumerate(settings.routes))
    else:
        if len(ports) < 2:
            raise InputError(
                f"{network.source}: the network has {len(ports)} airport(s) (termination nodes with one airway); "
                "UAVs fly between airports, so it needs at least two: add a node with one airway where UAVs take off "
                "and land (a designed network has one only where its streets end)"
            )
        w = csr_matrix((np.r_[network.length_m, network.length_m],
                        (np.r_[network.edges[:, 0], network.edges[:, 1]], np.r_[network.edges[:, 1], network.edges[:, 0]])),
                       shape=(network.n_nodes, network.n_nodes))
        dist, pred = dijkstra(w, directed=True, indices=ports, return_predecessors=True)
        reach = np.isfinite(dist[:, ports])
        np.fill_diagonal(reach, False)
        pairs = np.argwhere(reach)
        if not len(pairs):
            raise InputError(f"{network.source}: no airport can reach another: the airports lie in different components")
        pick = pairs[rng.integers(0, len(pairs), size=n)]
        routes = shortest_routes(ports, pred, pick)
    if settings.spawn_times_s is not None:
        depart = np.asarray(settings.spawn_times_s, dtype=float)
    elif settings.spawn_rate_per_s is not None:
        depart = np.cumsum(rng.exponential(1.0 / settings.spawn_rate_per_s, size=n))
        depart -= depart[0]
    else:
        depart = np.zeros(n)
    lo, hi = default_speeds(r_a)
    lo = settings.speed_min_mps if settings.speed_min_mps is not None else lo
    hi = settings.speed_max_mps if settings.speed_max_mps is not None else max(hi, lo)
    speed = rng.uniform(lo, hi, size=n) if hi > lo else np.full(n, float(lo))
    priority = rng.integers(0, settings.priority_levels, size=n)
    if settings.high_priority_share > 0:
        priority = (rng.random(n) < settings.high_priority_share).astype(np.int64)
    if settings.speeds_mps is not None:
        speed = np.asarray(settings.speeds_mps, dtype=float)
    if settings.priorities is not None:
        priority = np.asarray(settings.priorities, dtype=np.int64)
    return Traffic(routes=routes, depart_s=depart, speed_max_mps=speed, priority=priority)


def shortest_routes(ports: np.ndarray, pred: np.ndarray, pick: np.ndarray) -> tuple:
    """The node path of each picked airport pair (rows ``(a, b)`` of indices into ``ports``).

    ``pred`` holds the shortest-path predecessors from each airport (`scipy.sparse.csgraph.dijkstra`).
    Every distinct pair is walked back from its arrival airport once, all pairs in lockstep (one
    vectorised step per node of the longest route); UAVs with the same pair share one route array.
    """
    pair_code = pick[:, 0] * len(ports) + pick[:, 1]
    codes, inverse = np.unique(pair_code, return_inverse=True)
    a, b = codes // len(ports), codes % len(ports)
    start = ports[a]
    cur = ports[b].astype(np.int64)
    steps = [cur]
    open_ = cur != start
    while np.any(open_):
        cur = np.where(open_, pred[a, cur], cur)
        steps.append(cur)
        open_ = cur != start
    walk = np.stack(steps, axis=1)  # (pairs, longest): arrival first, then the departure repeated
    length = 1 + np.argmax(walk == start[:, None], axis=1)
    paths = [walk[i, length[i] - 1::-1].copy() for i in range(len(codes))]
    return tuple(paths[i] for i in inverse.ravel())


def _explicit_route(network: Network, route, k: int) -> np.ndarray:
    index = network.index
    try:
        nodes = np.array([index[str(v)] for v in route], dtype=np.int64)
    except KeyError as exc:
        raise InputError(f"route {k}: node {exc.args[0]!r} is not in the network")
    if len(nodes) < 2:
        raise InputError(f"route {k}: a route needs at least two nodes")
    ports = set(network.airports.tolist())
    if nodes[0] not in ports or nodes[-1] not in ports:
        raise InputError(f"route {k}: a route starts and ends at an airport (a termination with one airway)")
    edge_set = {(int(u), int(v)) for u, v in network.edges} | {(int(v), int(u)) for u, v in network.edges}
    for u, v in zip(nodes[:-1], nodes[1:]):
        if (int(u), int(v)) not in edge_set:
            raise InputError(f"route {k}: no airway joins {network.node_ids[u]!r} and {network.node_ids[v]!r}")
    if len(set(nodes.tolist())) != len(nodes):
        raise InputError(f"route {k}: a route must not visit a node twice")
    return nodes
