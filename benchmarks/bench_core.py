"""Benchmark of the core stages on synthetic grid cities (figures, not timed tests).

    python benchmarks/bench_core.py [--sizes 1000 10000 100000] [--convex-max 10000]
    python benchmarks/bench_core.py --pathological [--sizes 1000 10000 100000] [--hubs 1000 10000]
                                    [--coincident 3000] [--fans 3000] [--copies 3000] [--spokes 1000]
                                    [--memory-cap-mb 8000] [--timeout 600] [--only design ...]

For each city (a jittered square grid of blocks, deterministic) it writes a GraphML file and prints
the time of each stage, the ratio of each to networkx's own parse of the same file, and the wall
time and peak RSS of ``skydesign size`` run as a separate process (also against a process that
only imports networkx and parses the file).

``--pathological`` runs every command (prepare, reading the case as a street graph in metres; size,
certify --method paper / exact / both on the sized file, size --maximize-width, size --method exact,
size and certify with --json and --geojson, and with the HTML report; design, reading the case as a
street graph) as a separate process, with its address space capped
(``ulimit -v``), on generated worst cases: infeasible street-like cities (`street_city`: short blocks,
acute forks down to 0.1°), hubs of high degree (`hub_star`), coincident airways (`coincident_star`),
distinct airways in one sub-degree fan (`fan_star`), and (none by default) copies of one street between
distinct junctions (`street_copies`) and hubs of streets shorter than the least airway (`short_spokes`),
and prints wall time, CPU time (user + system: less sensitive to a loaded machine), peak RSS and exit code
of each (skydesign's bytecode compiled first, as an install has it: `compile_bytecode`), and the fitted
exponent of the CPU time over the sizes of each family given more than once, between two readings of
the host's speed (`host.say_probe`: compare figures measured when it read about the same).
``--only`` keeps the commands whose label starts with one of the words given (``--sizes``,
``--coincident`` and ``--fans`` with no value leave those families out), e.g. the design on the hubs alone:
``--pathological --sizes --coincident --fans --hubs 1000 3000 10000 --only design``, or on the cities alone:
``--pathological --hubs --coincident --fans --only design``.
"""

from __future__ import annotations

import argparse
import math
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import networkx as nx
import numpy as np
from host import say_probe


def grid_city(n_airways: int, spacing_m: float = 120.0, seed: int = 0) -> nx.Graph:
    """A k x k grid (2 k (k - 1) ≈ n_airways airways) with nodes jittered by up to 10 % of a block."""
    k = max(2, int(round((1 + math.sqrt(1 + 2 * n_airways)) / 2)))
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-0.1, 0.1, (k * k, 2)) * spacing_m
    G = nx.Graph()
    for i in range(k):
        for j in range(k):
            a = i * k + j
            G.add_node(str(a), x=float(i * spacing_m + jitter[a, 0]), y=float(j * spacing_m + jitter[a, 1]))
    for i in range(k):
        for j in range(k):
            a = i * k + j
            if i + 1 < k:
                G.add_edge(str(a), str(a + k))
            if j + 1 < k:
                G.add_edge(str(a), str(a + 1))
    return G


def street_city(n_airways: int, spacing_m: float = 90.0, seed: int = 0) -> nx.Graph:
    """An infeasible street-like city of about ``n_airways`` airways: a jittered grid where 5 % of the
    blocks are split 6-12 m from a junction (short blocks) and 3 % of the junctions get an extra street
    leaving at 0.1°-20° (log-uniform, about 40 % of them under 1°) from one of their streets (acute forks)."""
    k = max(3, round(math.sqrt(n_airways / 2.2)))
    rng = np.random.default_rng(seed)
    G = grid_city(2 * k * (k - 1), spacing_m, seed)
    pos = {v: np.array([d["x"], d["y"]]) for v, d in G.nodes(data=True)}
    extra = 0
    for u, v in list(G.edges()):
        if rng.random() < 0.05:
            a, b = pos[u], pos[v]
            t = rng.uniform(6.0, 12.0) / np.linalg.norm(b - a)
            x = f"s{extra}"
            extra += 1
            p = a + t * (b - a)
            G.add_node(x, x=float(p[0]), y=float(p[1]))
            G.remove_edge(u, v)
            G.add_edge(u, x)
            G.add_edge(x, v)
            pos[x] = p
    nodes = [v for v in G.nodes if not str(v).startswith("s")]
    for v in rng.choice(nodes, size=max(1, int(0.03 * len(nodes))), replace=False):
        w = next(iter(G.adj[v]))
        d = pos[w] - pos[v]
        angle = math.atan2(d[1], d[0]) + math.radians(10 ** rng.uniform(-1.0, math.log10(20.0))) * rng.choice([-1, 1])
        length = rng.uniform(40.0, 80.0)
        x = f"f{extra}"
        extra += 1
        G.add_node(x, x=float(pos[v][0] + length * math.cos(angle)), y=float(pos[v][1] + length * math.sin(angle)))
        G.add_edge(v, x)
    return G


def hub_star(degree: int, seed: int = 0) -> nx.Graph:
    """One hub with ``degree`` airways at uniformly random headings, 300-600 m long, to airports."""
    rng = np.random.default_rng(seed)
    G = nx.Graph()
    G.add_node("h", x=0.0, y=0.0)
    angle = rng.uniform(0.0, 2 * math.pi, degree)
    length = rng.uniform(300.0, 600.0, degree)
    for i in range(degree):
        G.add_node(str(i), x=float(length[i] * math.cos(angle[i])), y=float(length[i] * math.sin(angle[i])))
        G.add_edge("h", str(i))
    return G


def coincident_star(n: int) -> nx.Graph:
    """``n`` coincident airways: all leave one hub along the same ray (0° apart), ending 0.5 m apart."""
    G = nx.Graph()
    G.add_node("h", x=0.0, y=0.0)
    for i in range(n):
        G.add_node(str(i), x=100.0 + 0.5 * i, y=0.0)
        G.add_edge("h", str(i))
    return G


def fan_star(n: int, spread_deg: float = 0.5, seed: int = 0) -> nx.Graph:
    """``n`` distinct airways from one hub within ``spread_deg`` of each other (headings uniform in the
    fan), to airports 300-600 m away at distinct distances: every pair is a sub-degree fork. Read as
    streets (``design``), each airport within the street tolerance of a longer airway is a junction on it:
    a braid of near-parallel streets between the hub and the merged junctions along the fan."""
    rng = np.random.default_rng(seed)
    G = nx.Graph()
    G.add_node("h", x=0.0, y=0.0)
    angle = np.radians(rng.uniform(0.0, spread_deg, n))
    length = 300.0 + 300.0 * (np.arange(n) + rng.uniform(0.0, 1.0, n)) / n
    for i in range(n):
        G.add_node(str(i), x=float(length[i] * math.cos(angle[i])), y=float(length[i] * math.sin(angle[i])))
        G.add_edge("h", str(i))
    return G


def street_copies(k: int) -> nx.Graph:
    """``k`` copies of one 1 km street, each between its own two junctions (the junctions of all copies
    at the same two places, each with a side street), and ``k`` junctions 3 m beside the street's
    middle, each with a street away from it: one place holds k junctions and one pair of places k
    identical streets."""
    G = nx.Graph()
    for i in range(k):
        G.add_node(f"a{i}", x=0.0, y=0.0)
        G.add_node(f"b{i}", x=1000.0, y=0.0)
        G.add_node(f"c{i}", x=-100.0, y=100.0 + i)
        G.add_node(f"d{i}", x=1100.0, y=100.0 + i)
        G.add_edges_from([(f"a{i}", f"b{i}"), (f"a{i}", f"c{i}"), (f"b{i}", f"d{i}")])
    for j in range(k):
        x = 100.0 + 800.0 * j / k
        G.add_node(f"e{j}", x=x, y=3.0)
        G.add_node(f"f{j}", x=x, y=300.0)
        G.add_node(f"g{j}", x=x + 50.0, y=300.0)
        G.add_edges_from([(f"e{j}", f"f{j}"), (f"f{j}", f"g{j}")])
    return G


def short_spokes(degree: int) -> nx.Graph:
    """A hub with ``degree`` streets 20 m long (shorter than the least airway: each is contracted) to
    junctions evenly round it, each forking into two 300 m streets."""
    G = nx.Graph()
    G.add_node("h", x=0.0, y=0.0)
    for i in range(degree):
        a = 2 * math.pi * i / degree
        G.add_node(f"s{i}", x=20.0 * math.cos(a), y=20.0 * math.sin(a))
        G.add_edge("h", f"s{i}")
        for k, turn in enumerate((-0.03, 0.03)):
            G.add_node(f"t{i}_{k}", x=300.0 * math.cos(a + turn), y=300.0 * math.sin(a + turn))
            G.add_edge(f"s{i}", f"t{i}_{k}")
    return G


def timed(fn, *args, **kwargs):
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


#: Runs ``python -m skydesign ...`` and prints the process's own peak RSS at exit: VmHWM of its memory
#: map, which starts anew at exec (ru_maxrss does not: it would count the pages of this big parent
#: that the forked child held before it exec'd).
_LAUNCH = ("import atexit, runpy, sys\n"
           "def peak():\n"
           "    hwm = [l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')]\n"
           "    print('peak_rss_kb', hwm[0] if hwm else 'nan', file=sys.stderr)\n"
           "atexit.register(peak)\n"
           "sys.argv = ['skydesign'] + sys.argv[1:]\n"
           "runpy.run_module('skydesign', run_name='__main__')\n")


def child_cpu_s() -> float:
    """User + system CPU seconds of the waited-for children so far."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def child_peak_rss_mb(args, cap_mb: float | None = None, timeout_s: float | None = None) -> tuple[float, float, int]:
    """Wall time, peak RSS and exit code of ``skydesign ARGS`` run as a separate process (its address
    space capped at ``cap_mb`` when given; exit code -9 when it ran out of ``timeout_s``)."""
    import resource

    def limit():
        if cap_mb:
            resource.setrlimit(resource.RLIMIT_AS, (int(cap_mb * 2**20), int(cap_mb * 2**20)))

    t = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-c", _LAUNCH, *args], check=False, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, preexec_fn=limit, timeout=timeout_s,
                              cwd=tempfile.gettempdir())  # not the checkout: the skydesign of PYTHONPATH runs
    except subprocess.TimeoutExpired:
        return time.perf_counter() - t, float("nan"), -9
    wall = time.perf_counter() - t
    peak = [line.split()[1] for line in done.stderr.splitlines() if line.startswith("peak_rss_kb")]
    return wall, float(peak[-1]) / 1024.0 if peak else float("nan"), done.returncode


def compile_bytecode() -> None:
    """Compile the skydesign that runs to bytecode once, as ``pip install`` does. Otherwise an editable
    install under ``PYTHONDONTWRITEBYTECODE=1`` (or a read-only checkout) compiles its sources again in
    every timed process: about 0.2 s a process on a 2 GHz core."""
    import compileall

    import skydesign

    compileall.compile_dir(Path(skydesign.__file__).parent, quiet=1)


def pathological(args) -> None:
    """Every command on the generated worst cases, each a capped process (see the module docstring)."""
    compile_bytecode()
    say_probe("before")
    cases = [(f"city_{n}", street_city(n)) for n in args.sizes]
    cases += [(f"hub_{d}", hub_star(d)) for d in args.hubs]
    cases += [(f"coincident_{n}", coincident_star(n)) for n in args.coincident]
    cases += [(f"fan_{n}", fan_star(n)) for n in args.fans]
    cases += [(f"copies_{k}", street_copies(k)) for k in args.copies]
    cases += [(f"spokes_{d}", short_spokes(d)) for d in args.spokes]
    header = f"{'case':<16} {'airways':>8} {'command':<26} {'wall s':>8} {'CPU s':>8} {'peak MB':>8} {'exit':>5}"
    print(header)
    print("-" * len(header))
    fits: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, G in cases:
            path = Path(tmp) / f"{name}.graphml"
            nx.write_graphml(G, path)
            sized = Path(tmp) / f"{name}.sized.graphml"
            commands = [
                ("prepare", ["prepare", str(path), "-o", str(Path(tmp) / "p.graphml")]),
                ("size", ["size", str(path), "-o", str(sized)]),
                ("certify --method paper", ["certify", str(sized), "--method", "paper"]),
                ("certify --method exact", ["certify", str(sized), "--method", "exact"]),
                ("certify --method both", ["certify", str(sized), "--method", "both"]),
                ("size --maximize-width", ["size", str(path), "--maximize-width", "-o", str(Path(tmp) / "w.graphml")]),
                ("size --method exact", ["size", str(path), "--method", "exact", "-o", str(Path(tmp) / "x.graphml")]),
                ("size --json --geojson", ["size", str(path), "--json", str(Path(tmp) / "s.json"), "--geojson",
                                           str(Path(tmp) / "s.geojson"), "-o", str(Path(tmp) / "s.graphml")]),
                ("size (HTML report)", ["size", str(path), "--report", str(Path(tmp) / "s.html"), "-o", str(Path(tmp) / "r.graphml")]),
                ("certify --json --geojson", ["certify", str(sized), "--json", str(Path(tmp) / "c.json"), "--geojson",
                                              str(Path(tmp) / "c.geojson")]),
                ("certify (HTML report)", ["certify", str(sized), "--report", str(Path(tmp) / "c.html")]),
            ]
            commands.append(("design", ["design", str(path), "--no-report", "-o", str(Path(tmp) / "d.graphml")]))  # as streets
            for label, cmd in commands:
                if args.only and not any(label.startswith(word) for word in args.only):
                    continue
                if cmd[0] == "size":
                    cmd += ["--no-simulate"] + ([] if "--report" in cmd else ["--no-report"])
                cpu = child_cpu_s()
                wall, rss, code = child_peak_rss_mb([*cmd, "-q"], args.memory_cap_mb, args.timeout)
                cpu = child_cpu_s() - cpu
                print(f"{name:<16} {G.number_of_edges():>8} {label:<26} {wall:>8.2f} {cpu:>8.2f} {rss:>8.0f} {code:>5}", flush=True)
                fits.setdefault((name.split("_")[0], label), []).append((G.number_of_edges(), cpu))
    families = {"city": "infeasible cities", "hub": "hubs", "coincident": "coincident airways", "fan": "sub-degree fans",
                "copies": "copies of a street", "spokes": "hubs of short spokes"}
    for (family, label), rows in fits.items():
        if len(rows) >= 2:
            slope = np.polyfit(np.log([r[0] for r in rows]), np.log([r[1] for r in rows]), 1)[0]
            print(f"fitted exponent of {label} (process CPU time) vs airways, {families[family]}: {slope:.2f}")
    say_probe("after")


def process_wall_s(code: str) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    return time.perf_counter() - t


def main() -> None:
    from skydesign.certify import certify
    from skydesign.io import read_graph
    from skydesign.network import build_network
    from skydesign.params import Params
    from skydesign.sizing import capacity, convex, least_design, size

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--convex-max", type=int, default=10000, help="largest city for the convex program")
    ap.add_argument("--pathological", action="store_true", help="every command on the generated worst cases")
    ap.add_argument("--hubs", type=int, nargs="*", default=[1000, 10000], help="hub degrees (--pathological)")
    ap.add_argument("--coincident", type=int, nargs="*", default=[3000], help="coincident airways (--pathological)")
    ap.add_argument("--fans", type=int, nargs="*", default=[3000], help="airways of a 0.5° fan (--pathological)")
    ap.add_argument("--copies", type=int, nargs="*", default=[], help="copies of one street (--pathological)")
    ap.add_argument("--spokes", type=int, nargs="*", default=[], help="degree of a hub of 20 m streets (--pathological)")
    ap.add_argument("--memory-cap-mb", type=float, default=8000.0, help="address-space cap of each process (--pathological)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds before a process is stopped (--pathological)")
    ap.add_argument("--only", nargs="*", default=[], help="run only the commands whose label starts with one of these (--pathological)")
    args = ap.parse_args()
    if args.pathological:
        pathological(args)
        return
    params = Params()
    print(f"machine: {platform.machine()}, {platform.python_implementation()} {platform.python_version()}, "
          f"{__import__('os').cpu_count()} cores")
    header = f"{'airways':>8} {'stage':<28} {'seconds':>9} {'x parse':>8}"
    print(header)
    print("-" * len(header))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            path = Path(tmp) / f"grid_{n}.graphml"
            nx.write_graphml(grid_city(n), path)
            _, t_nx = timed(nx.read_graphml, path)
            raw, t_read = timed(read_graph, path)
            net, t_build = timed(build_network, raw)
            m = net.n_airways
            result, t_size = timed(size, net, params)
            _, t_cert_paper = timed(certify, result.design, "paper")
            _, t_cert_both = timed(certify, result.design, "both")
            _, t_cap = timed(capacity, net, params)
            stages = [
                ("networkx read_graphml", t_nx),
                ("read (safe parse)", t_read),
                ("validate + model", t_build),
                ("size --method paper", t_size),
                ("size end to end (in process)", t_read + t_build + t_size),
                ("certify --method paper", t_cert_paper),
                ("certify --method both", t_cert_both),
                ("certify both end to end", t_read + t_build + t_cert_both),
                ("capacity (uniform width)", t_cap),
                ("size --maximize-width e2e", t_read + t_build + t_size + t_cap),
            ]
            if m <= args.convex_max:
                design, _, _ = least_design(net, params)
                solved, t_cvx = timed(convex.solve, net, params, design)
                stages.append(("convex: cvxpy compile", solved.compile_s))
                stages.append(("convex: Clarabel solve", solved.solve_s))
            wall, rss, _ = child_peak_rss_mb(["size", str(path), "--no-report", "--no-simulate", "-q",
                                              "-o", str(Path(tmp) / f"out_{n}.graphml")])
            t_nx_process = process_wall_s(f"import networkx; networkx.read_graphml({str(path)!r})")
            stages.append(("networkx parse (process)", t_nx_process))
            stages.append(("skydesign size CLI (process)", wall))
            for name, t in stages:
                print(f"{m:>8} {name:<28} {t:>9.3f} {t / t_nx:>8.2f}")
            print(f"{m:>8} {'size CLI / nx parse process':<28} {wall / t_nx_process:>9.2f}")
            print(f"{m:>8} {'peak RSS of size CLI (MB)':<28} {rss:>9.0f}")
            rows.append((m, t_read + t_build + t_size))
    if len(rows) >= 2:
        ms, ts = np.log([r[0] for r in rows]), np.log([r[1] for r in rows])
        slope = np.polyfit(ms, ts, 1)[0]
        print(f"fitted exponent of size end to end vs airways: {slope:.2f}")


if __name__ == "__main__":
    main()
