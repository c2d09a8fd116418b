"""Run the simulation demonstrations and the flight-mode comparison recorded in cases/README.md.

    python cases/simulate_cases.py                 # everything (a few minutes on 2 cores)
    python cases/simulate_cases.py demos           # only the two demonstrations
    python cases/simulate_cases.py compare         # only the comparison table

Prints Markdown tables. Every design is sized by ``skydesign.sizing.size(..., method="paper")``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path


from skydesign.network import from_arrays, read_network
from skydesign.params import resolve_params
from skydesign.simulate import SwarmSettings, simulate
from skydesign.sizing import size

HERE = Path(__file__).resolve().parent

#: The flight experiment's six routes between airports 7 and 8: UAV 3 enters the carriageway 6 -> 4
#: and UAVs 2, 4, 6 pass hub 3 (docs/model.md §6); every other choice is ours.
FLIGHT_ROUTES = (("8", "6", "5", "3", "1", "7"), ("7", "1", "3", "5", "6", "8"), ("8", "6", "4", "2", "1", "7"),
                 ("7", "1", "3", "4", "6", "8"), ("8", "6", "4", "3", "1", "7"), ("7", "1", "3", "5", "6", "8"))
FLIGHT_SPEEDS = dict(speed_min_mps=0.2, speed_max_mps=0.3)
FLIGHT_SCALE = 1.7
FLIGHT_Z = 1.2

KEYS = ("status", "completed", "duration_s", "min_separation_m", "min_separation_cross_m", "min_separation_opposite_m",
        "collisions", "containment_violations", "lane_violations", "throughput_per_min", "mean_travel_time_s", "wall_s")


def fmt(value) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def load(name: str):
    net = read_network(HERE / f"{name}.graphml")
    return net, resolve_params(graph_attrs=net.graph_attrs)


def flight_feasible():
    """The flight experiment scaled 1.7x horizontally, nodes 1-6 raised from 1.0 to 1.2 m."""
    net, params = load("flight_experiment")
    xyz = net.xyz.copy()
    xyz[:, :2] *= FLIGHT_SCALE
    xyz[xyz[:, 2] > 0.5, 2] = FLIGHT_Z
    kind = ["termination" if net.kind[i] == 0 else None for i in range(net.n_nodes)]
    return from_arrays(xyz, net.edges, node_ids=list(net.node_ids), kind=kind), params


def row(label: str, m: dict) -> str:
    return "| " + label + " | " + " | ".join(fmt(m[k]) for k in KEYS) + " |"


def header(first: str) -> str:
    return "| " + first + " | " + " | ".join(KEYS) + " |\n|" + "---|" * (len(KEYS) + 1)


def demos() -> None:
    print(header("case"))
    net, params = load("flight_experiment")
    published = size(net, params)
    print(f"<!-- published flight experiment: sizing {published.status}: "
          f"{', '.join(v.label for v in published.violations[:6])} ... -->")
    for hub in ("rotary", "direct"):
        sim = simulate(published.design, SwarmSettings(uavs=6, routes=FLIGHT_ROUTES, hub=hub, **FLIGHT_SPEEDS))
        print(row(f"flight experiment as published (sizing infeasible), {hub}", sim.metrics))
    net2, params2 = flight_feasible()
    feasible = size(net2, params2)
    assert feasible.feasible, feasible.violations
    for hub in ("rotary", "direct"):
        sim = simulate(feasible.design, SwarmSettings(uavs=6, routes=FLIGHT_ROUTES, hub=hub, **FLIGHT_SPEEDS))
        print(row(f"flight experiment x{FLIGHT_SCALE}, z = {FLIGHT_Z} m (feasible), {hub}", sim.metrics))
    net, params = load("city16")
    city = size(net, params)
    assert city.feasible, city.violations
    for seed in (0, 1, 2):
        sim = simulate(city.design, SwarmSettings(uavs=80, seed=seed))
        print(row(f"city16, 80 UAVs, seed {seed}", sim.metrics))


def compare() -> None:
    net, params = load("city16")
    design = size(net, params).design
    print("| UAVs | mode | hub | completed | duration_s | throughput_per_min | mean_travel_time_s | mean_wait_s | "
          "min_separation_m | collisions | containment_violations |\n|" + "---|" * 11)
    for n in (40, 80, 160, 320):
        for mode in ("highway", "waypoint"):
            for hub in ("rotary", "direct"):
                m = simulate(design, SwarmSettings(uavs=n, seed=0, mode=mode, hub=hub, record_trajectory=False)).metrics
                print(f"| {n} | {mode} | {hub} | {m['completed']} | {fmt(m['duration_s'])} | {fmt(m['throughput_per_min'])} | "
                      f"{fmt(m['mean_travel_time_s'])} | {fmt(m['mean_wait_s'])} | {fmt(m['min_separation_m'])} | "
                      f"{m['collisions']} | {m['containment_violations']} |", flush=True)


if __name__ == "__main__":
    what = sys.argv[1:] or ["demos", "compare"]
    t0 = time.perf_counter()
    if "demos" in what:
        demos()
        print()
    if "compare" in what:
        compare()
    print(f"\n<!-- {time.perf_counter() - t0:.0f} s -->")
