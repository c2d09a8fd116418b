"""Benchmark of the swarm simulator: steps per second and real-time factor at 100, 1,000 and 10,000
UAVs, and the cost of a full control period against the bare neighbour query at the same N.

    python benchmarks/bench_simulate.py            # 100, 1000, 10000 UAVs
    python benchmarks/bench_simulate.py 1000       # chosen sizes
    python benchmarks/bench_simulate.py --whole 10000    # the whole 60 s run: planning, ramp-up, steady state
    python benchmarks/bench_simulate.py --fraction 0.5   # coarser sub-steps (default 0.25)
    SKYDESIGN_SIM_KERNEL=numpy python benchmarks/bench_simulate.py   # without the numba sub-step

Network: a 20 x 20 grid of hubs 300 m apart, each with its own airport 100 m off the grid (400
airports, 1160 airways), sized by the paper's method at r_a = 3 m, r_AW = h_AW = 9 m. UAVs depart
from every airport as fast as the departure points clear (all ready at t = 0) and fly shortest
paths at 6-10 m/s; dt = 0.05 s. Figures are measured over the control periods with at least 95 %
of the UAVs in flight (steady state), after the departures ramp up.

"bare query" = one cKDTree build + query_pairs(r_a) on the UAV positions at the end of the
measured window; a control period runs its sub-steps on Verlet lists (two trees, filtered and true
positions, queried at r_a + skin and rebuilt every few periods), so "step / query" is the cost of
a whole control period against one bare neighbour query. "kernel" is the sub-step used (numba when
installed and >= 500 UAVs or a run of >= 1,000 periods, else numpy: same numbers).

``--whole``: one 60 s run of `simulate` per size, after a short warm-up run (whose time is printed:
the first time ever, numba compiles the kernel there, about 8 s; later it loads it from its cache),
timed from the call to its return: "whole x" is
simulated time over that wall time; "setup" is the wall time outside the control periods (traffic,
route planning, legs, results); "ramp" the control periods before 95 % of the UAVs are in flight
(departures); "steady x" the median real-time factor of the periods after; "whole/steady" their
ratio (1 = the whole run as fast as its steady state; less load-sensitive than either figure).
"whole x cpu" and "steady x cpu" are the same rates over the process's CPU time instead of wall
time: on a loaded machine they show what the run costs, whatever else shares the cores. The host's
speed is read before and after (`host.say_probe`).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from host import say_probe
from scipy.spatial import cKDTree

from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.simulate import SwarmSettings, simulate
from skydesign.sizing import size


def grid_city(k: int = 20, spacing_m: float = 300.0, arm_m: float = 100.0):
    xyz, edges = [], []
    node = {}
    for i in range(k):
        for j in range(k):
            node[i, j] = len(xyz)
            xyz.append([i * spacing_m, j * spacing_m, 0.0])
    for i in range(k):
        for j in range(k):
            if i + 1 < k:
                edges.append([node[i, j], node[i + 1, j]])
            if j + 1 < k:
                edges.append([node[i, j], node[i, j + 1]])
    for i in range(k):
        for j in range(k):
            a = len(xyz)
            xyz.append([i * spacing_m + arm_m / np.sqrt(2), j * spacing_m + arm_m / np.sqrt(2), 0.0])
            edges.append([node[i, j], a])
    return from_arrays(xyz, edges)


def bench(design, n: int, seed: int = 0, fraction: float = 0.25) -> dict:
    duration = 30.0 if n <= 1000 else 45.0
    settings = SwarmSettings(uavs=n, seed=seed, duration_s=duration, record_trajectory=True, sample_hz=0.5,
                             substep_band_fraction=fraction)
    res = simulate(design, settings)
    s = res.series
    steady = s["in_flight"] >= 0.95 * n
    if not steady.any():
        steady = s["in_flight"] >= 0.95 * s["in_flight"].max()
    walls = s["step_wall_s"][steady]
    per_step = float(np.median(walls))
    pos = s["positions"][-1]
    pos = pos[np.isfinite(pos[:, 0])].astype(float)
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        cKDTree(pos).query_pairs(design.params.r_a, output_type="ndarray")
    bare = (time.perf_counter() - t0) / reps
    m = res.metrics
    return {
        "uavs": n,
        "in_flight": int(np.median(s["in_flight"][steady])),
        "substeps": m["substeps"],
        "steps_per_s": 1.0 / per_step,
        "real_time_factor": settings.dt_s / per_step,
        "bare_query_ms": bare * 1e3,
        "step_ms": per_step * 1e3,
        "ratio": per_step / bare,
        "collisions": m["collisions"],
        "min_separation_m": m["min_separation_m"],
        "containment_violations": m["containment_violations"],
        "kernel": m["kernel"],
        "builds": m["list_builds"] / max(m["steps"], 1),
    }


def bench_whole(design, n: int, duration_s: float = 60.0, seed: int = 0) -> dict:
    """Figures of one whole run of `simulate` (see the module docstring, ``--whole``)."""
    settings = SwarmSettings(uavs=n, seed=seed, duration_s=duration_s)
    t0, c0 = time.perf_counter(), time.process_time()
    res = simulate(design, settings)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = res.series
    walls = s["step_wall_s"]
    steady = s["in_flight"] >= 0.95 * n
    nan = float("nan")
    steady_x = settings.dt_s / float(np.median(walls[steady])) if steady.any() else nan
    steady_x_cpu = settings.dt_s / float(np.median(s["step_cpu_s"][steady])) if steady.any() else nan
    sim_s = float(s["t_s"][-1])
    whole_x = sim_s / wall
    return {"uavs": n, "sim_s": sim_s, "wall_s": wall, "whole_x": whole_x, "cpu_s": cpu, "whole_x_cpu": sim_s / cpu,
            "setup_s": wall - float(walls.sum()), "ramp_s": float(walls[~steady].sum()),
            "ramp_sim_s": float(np.sum(~steady) * settings.dt_s), "steady_s": float(walls[steady].sum()),
            "steady_x": steady_x, "steady_x_cpu": steady_x_cpu, "ratio": whole_x / steady_x,
            "completed": res.metrics["completed"]}


def main_whole(sizes: list[int]) -> None:
    say_probe("before")
    design = size(grid_city(), Params()).design
    t0 = time.perf_counter()
    simulate(design, SwarmSettings(uavs=600, seed=0, duration_s=0.5))  # the compiled kernel: loaded or compiled
    print(f"warm-up run (600 UAVs, 0.5 s; numba compiles the kernel here the first time, then loads it from its "
          f"cache): {time.perf_counter() - t0:.1f} s")
    print(f"whole runs of 60 s on a 20 x 20 grid city ({design.network.n_airways} airways), dt = 0.05 s")
    print(f"{'UAVs':>6} {'wall s':>7} {'whole x':>8} {'setup s':>8} {'ramp s (sim s)':>15} {'steady s':>9} "
          f"{'steady x':>9} {'whole/steady':>12} {'cpu s':>6} {'whole x cpu':>11} {'steady x cpu':>12}")
    for n in sizes:
        r = bench_whole(design, n)
        print(f"{r['uavs']:>6} {r['wall_s']:>7.1f} {r['whole_x']:>8.2f} {r['setup_s']:>8.2f} "
              f"{r['ramp_s']:>7.1f} ({r['ramp_sim_s']:>4.1f}) {r['steady_s']:>9.1f} {r['steady_x']:>9.2f} "
              f"{r['ratio']:>12.2f} {r['cpu_s']:>6.1f} {r['whole_x_cpu']:>11.2f} {r['steady_x_cpu']:>12.2f}", flush=True)
    say_probe("after")


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    parser.add_argument("sizes", nargs="*", type=int, help="numbers of UAVs (default 100 1000 10000; --whole: 10000)")
    parser.add_argument("--whole", action="store_true", help="one whole 60 s run of simulate per size")
    parser.add_argument("--fraction", type=float, default=0.25, help="substep_band_fraction (default 0.25)")
    args = parser.parse_args(argv)
    if args.whole:
        main_whole(args.sizes or [10000])
        return
    fraction = args.fraction
    sizes = args.sizes or [100, 1000, 10000]
    print(f"dt = 0.05 s, substep_band_fraction = {fraction}")
    t0 = time.perf_counter()
    design = size(grid_city(), Params()).design
    print(f"network: {design.network.n_nodes} nodes, {design.network.n_airways} airways (sized in {time.perf_counter() - t0:.1f} s)")
    print(f"{'UAVs':>6} {'in flight':>9} {'sub':>3} {'steps/s':>8} {'x real time':>11} {'step ms':>8} "
          f"{'bare query ms':>13} {'step/query':>10} {'collisions':>10} {'min sep m':>9} {'contain':>7} {'kernel':>6} {'builds/step':>11}")
    for n in sizes:
        r = bench(design, n, fraction=fraction)
        print(f"{r['uavs']:>6} {r['in_flight']:>9} {r['substeps']:>3} {r['steps_per_s']:>8.1f} {r['real_time_factor']:>11.2f} "
              f"{r['step_ms']:>8.2f} {r['bare_query_ms']:>13.2f} {r['ratio']:>10.1f} {r['collisions']:>10} "
              f"{r['min_separation_m']:>9.3f} {r['containment_violations']:>7} {r['kernel']:>6} {r['builds']:>11.2f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
