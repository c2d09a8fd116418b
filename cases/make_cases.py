"""Write the bundled cases (run from the repository root: python cases/make_cases.py).

- flight_experiment.graphml: the paper's flight experiment (geometry.md §6): nodes 1-6 at z = 1 m,
  airports 7 and 8 on the ground below nodes 1 and 6, joined by vertical connectors; the airways
  among 1-6 are the 2 x 3 ladder that fits every sentence of the text (the figure is unavailable).
- city16.graphml: a 16-node city-like network in the spirit of the paper's 80-UAV simulation
  (the paper's network is not published): a central five-way hub "16" with irregular angles, a ring
  of eight hubs and connections 300 m out, and seven airports beyond it.
"""

from __future__ import annotations

from pathlib import Path

import networkx as nx

HERE = Path(__file__).resolve().parent


def flight_experiment() -> nx.Graph:
    G = nx.Graph(r_a=0.4, r_AW=0.6, h_AW=0.6, name="Quan & Li flight experiment (ladder reconstruction)")
    nodes = {1: (-1.0, 2.8, 1.0), 2: (1.4, 2.8, 1.0), 3: (-1.0, 0.0, 1.0), 4: (1.4, 0.0, 1.0),
             5: (-1.0, -2.8, 1.0), 6: (1.4, -2.8, 1.0), 7: (-1.0, 2.8, 0.0), 8: (1.4, -2.8, 0.0)}
    for node, (x, y, z) in nodes.items():
        G.add_node(str(node), x=x, y=y, z=z)
    G.nodes["7"]["kind"] = "termination"
    G.nodes["8"]["kind"] = "termination"
    for u, v in [(1, 2), (1, 3), (2, 4), (3, 4), (3, 5), (4, 6), (5, 6), (1, 7), (6, 8)]:
        G.add_edge(str(u), str(v))
    return G


def city16() -> nx.Graph:
    G = nx.Graph(r_a=3.0, r_AW=9.0, h_AW=9.0, name="city-like network with hub 16 (skydesign reconstruction)")
    nodes = {
        16: (0, 0), 1: (300, 0), 2: (0, 300), 3: (-300, 0), 4: (0, -300),
        5: (300, 300), 6: (-300, 300), 7: (-300, -300), 8: (300, -300),
        9: (650, 0), 10: (0, 650), 11: (-650, 60), 12: (0, -650), 13: (560, 560), 14: (-560, -560), 15: (340, -650),
    }
    for node, (x, y) in nodes.items():
        G.add_node(str(node), x=float(x), y=float(y))
    ring = [1, 5, 2, 6, 3, 7, 4, 8, 1]
    edges = [(16, 1), (16, 2), (16, 3), (16, 4), (16, 5)]
    edges += list(zip(ring[:-1], ring[1:]))
    edges += [(1, 9), (2, 10), (3, 11), (4, 12), (5, 13), (7, 14), (8, 15)]
    for u, v in edges:
        G.add_edge(str(u), str(v))
    return G


def main() -> None:
    for name, build in (("flight_experiment", flight_experiment), ("city16", city16)):
        path = HERE / f"{name}.graphml"
        nx.write_graphml(build(), path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
