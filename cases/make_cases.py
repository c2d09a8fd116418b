"""Write the bundled cases (run from the repository root: python cases/make_cases.py).

- flight_experiment.graphml: the paper's flight experiment (docs/model.md §6): nodes 1-6 at z = 1 m,
  airports 7 and 8 on the ground below nodes 1 and 6, joined by vertical connectors; the airways
  among 1-6 are the 2 x 3 ladder that fits every sentence of the text (the figure is unavailable).
- city16.graphml: a 16-node city-like network in the spirit of the paper's 80-UAV simulation
  (the paper's network is not published): a central five-way hub "16" with irregular angles, a ring
  of eight hubs and connections 300 m out, and seven airports beyond it.
- hub6x3.graphml: a hub-saturating case (built for skydesign, not from the paper): one hub "H" with six
  300 m arms at 60 degrees, each ending in a fork "F1".."F6" that joins three airports 150 m out (at
  -60, 0 and +60 degrees), so that 88 % of the routes (all but those between airports of one arm) cross
  the hub and the 18 airports together can release UAVs faster than the hub can pass them.
"""

from __future__ import annotations

import math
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


def hub6x3() -> nx.Graph:
    G = nx.Graph(r_a=3.0, r_AW=9.0, h_AW=9.0, name="six arms of three airports round one hub (skydesign hub-saturating case)")
    G.add_node("H", x=0.0, y=0.0)
    arm_m, branch_m = 300.0, 150.0
    for k in range(6):
        theta = math.radians(60.0 * k)
        fork = f"F{k + 1}"
        fx, fy = arm_m * math.cos(theta), arm_m * math.sin(theta)
        G.add_node(fork, x=round(fx, 6), y=round(fy, 6))
        G.add_edge("H", fork)
        for j, turn_deg in enumerate((-60.0, 0.0, 60.0)):
            phi = theta + math.radians(turn_deg)
            port = f"A{k + 1}{'abc'[j]}"
            G.add_node(port, x=round(fx + branch_m * math.cos(phi), 6), y=round(fy + branch_m * math.sin(phi), 6),
                       kind="termination")
            G.add_edge(fork, port)
    return G


def main() -> None:
    for name, build in (("flight_experiment", flight_experiment), ("city16", city16), ("hub6x3", hub6x3)):
        path = HERE / f"{name}.graphml"
        nx.write_graphml(build(), path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
