"""prepare + size on real street graphs: times, verdicts and peak memory (figures, not timed tests).

    python benchmarks/bench_cities.py [CITY.graphml ...] [--timeout 600] [--memory-gb 4] [--follow-advice]
    python benchmarks/bench_cities.py --grid 20 50 100       # synthetic bent-street grids instead

Without files it runs the 20 city centres of ``../shared/data/cities20`` and Helsinki
(``../shared/data/helsinki_center_drive.graphml``), beside the checkout. Each city runs
``skydesign prepare`` and then ``skydesign size --no-report --no-simulate --json`` as separate
processes, each under an address-space cap (``--memory-gb``) and a timeout, so one bad city cannot
hang the run or the machine; a city that hits either is reported as such and the next one runs.
Printed per city: street nodes / edges, prepared nodes / airways, prepare and size wall time
(each a whole process: interpreter start and imports included; prepare's own time in brackets),
the size status, the number of violations, and the larger peak RSS of the two processes. With
``--follow-advice``, each city is prepared again with the prepare settings size's "what the city
allows" advises (each flag at the largest value advised) and sized: a second table gives the
violations before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import networkx as nx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"


def default_cities(shared: Path = SHARED) -> list[Path]:
    """The 20 city centres of ``shared/cities20`` and Helsinki, those that exist."""
    files = sorted((shared / "cities20").glob("*.graphml"))
    helsinki = shared / "helsinki_center_drive.graphml"
    return files + ([helsinki] if helsinki.exists() else [])


def bent_grid(k: int, block_m: float = 80.0, seed: int = 0) -> nx.MultiDiGraph:
    """A synthetic street graph: a k x k grid of two-way streets (``block_m`` blocks, junctions
    jittered by up to 8 m), every street bent by three vertices up to 4 m off its chord; metres."""
    rng = np.random.default_rng(seed)
    G = nx.MultiDiGraph(crs="EPSG:3067")
    xy = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), axis=-1).reshape(-1, 2) * block_m
    xy = xy + rng.uniform(-8, 8, xy.shape)
    for n, (x, y) in enumerate(xy):
        G.add_node(n, x=float(x), y=float(y))
    for a in range(k * k):
        i, j = divmod(a, k)
        ends = ([(a + k, f"street {j}")] if i + 1 < k else []) + ([(a + 1, f"avenue {i}")] if j + 1 < k else [])
        for b, name in ends:
            mids = xy[a] + np.outer((0.3, 0.45, 0.7), xy[b] - xy[a]) + rng.uniform(-4, 4, (3, 2))
            wkt = "LINESTRING (" + ", ".join(f"{x:.3f} {y:.3f}" for x, y in [xy[a], *mids, xy[b]]) + ")"
            G.add_edge(a, b, geometry=wkt, name=name)
            G.add_edge(b, a, geometry=wkt, name=name)
    return G


def run_capped(cmd: list[str], timeout_s: float, memory_bytes: int) -> dict:
    """Run ``cmd`` under RLIMIT_AS = ``memory_bytes``: its wall time, exit code, peak RSS and stderr.

    ``code`` is None when the process was killed at ``timeout_s``. The peak RSS is the process's
    own (``os.wait4``), not the maximum over every child this script ran.
    """
    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))

    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        # this script starts no threads, so preexec_fn is safe here
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, preexec_fn=cap, cwd=ROOT,  # noqa: PLW1509
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
        killed = False
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() - t0 > timeout_s and not killed:
                proc.kill()
                killed = True
            time.sleep(0.02)
        wall_s = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        stderr = err.read().decode(errors="replace")
    return {"code": None if killed else proc.returncode, "wall_s": wall_s, "peak_rss_mb": usage.ru_maxrss / 1024,
            "stderr": stderr}


def advised(size_json: dict) -> list[str]:
    """The prepare flags size's advice names, each at the largest value it advises."""
    best: dict = {}
    for cause in (size_json.get("city_allows") or {}).get("causes", []):
        for a in cause.get("prepare_advice", []):
            best[a["flag"]] = max(best.get(a["flag"], 0.0), a["value_m"])
    return [x for flag, value in sorted(best.items()) for x in (flag, f"{value:g}")]


def follow_advice(path: Path, work: Path, flags: list[str], timeout_s: float, memory_bytes: int) -> dict:
    """Prepare again with ``flags`` and size: the violations left."""
    prepared = work / f"{path.stem}.advised.graphml"
    out = work / f"{path.stem}.advised.json"
    py = [sys.executable, "-m", "skydesign"]
    prep = run_capped(py + ["prepare", str(path), "-o", str(prepared), "--quiet", *flags], timeout_s, memory_bytes)
    if prep["code"] != 0:
        return {"advised": " ".join(flags), "after": "prepare failed"}
    size = run_capped(py + ["size", str(prepared), "--no-report", "--no-simulate", "--quiet", "--json", str(out),
                            "-o", str(work / f"{path.stem}.advised.sized.graphml")], timeout_s, memory_bytes)
    if size["code"] not in (0, 1) or not out.exists():
        return {"advised": " ".join(flags), "after": "size failed"}
    data = json.loads(out.read_text())
    return {"advised": " ".join(flags), "after": data.get("violations_total", len(data.get("violations", [])))}


def city_row(path: Path, work: Path, timeout_s: float, memory_bytes: int, advice: bool = False) -> dict:
    G = nx.read_graphml(path)
    row = {"city": path.stem, "street_nodes": G.number_of_nodes(), "street_edges": G.number_of_edges()}
    prepared = work / f"{path.stem}.airways.graphml"
    py = [sys.executable, "-m", "skydesign"]
    summary = work / f"{path.stem}.prepare.json"
    prep = run_capped(py + ["prepare", str(path), "-o", str(prepared), "--quiet", "--json", str(summary)], timeout_s, memory_bytes)
    row.update(prepare_s=prep["wall_s"], peak_rss_mb=prep["peak_rss_mb"])
    if prep["code"] != 0:
        row.update(status="prepare timeout" if prep["code"] is None else f"prepare exit {prep['code']}")
        return row
    row["prepare_core_s"] = json.loads(summary.read_text())["summary"]["elapsed_s"]
    P = nx.read_graphml(prepared)
    row.update(nodes=P.number_of_nodes(), airways=P.number_of_edges())
    out = work / f"{path.stem}.json"
    size = run_capped(py + ["size", str(prepared), "--no-report", "--no-simulate", "--quiet", "--json", str(out),
                          "-o", str(work / f"{path.stem}.sized.graphml")], timeout_s, memory_bytes)
    row.update(size_s=size["wall_s"], peak_rss_mb=max(row["peak_rss_mb"], size["peak_rss_mb"]))
    if size["code"] is None:
        row["status"] = "size timeout"
    elif size["code"] in (0, 1) and out.exists():
        data = json.loads(out.read_text())
        row["status"] = data.get("status", "?")
        row["violations"] = data.get("violations_total", len(data.get("violations", [])))
        flags = advised(data)
        if advice and flags:
            row.update(follow_advice(path, work, flags, timeout_s, memory_bytes))
    else:
        row["status"] = f"size exit {size['code']}: {size['stderr'].strip().splitlines()[-1:] or ''}"
    return row


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table ('-' where a step did not run)."""
    head = ("| city | streets nodes/edges | prepared nodes/airways | prepare s (in process) | size s | status | violations "
            "| peak RSS MB |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]

    def num(r, key, fmt="{:.2f}"):
        return fmt.format(r[key]) if key in r else "-"

    for r in rows:
        lines.append(
            f"| {r['city']} | {r['street_nodes']}/{r['street_edges']} | {r.get('nodes', '-')}/{r.get('airways', '-')} | "
            f"{num(r, 'prepare_s')} ({num(r, 'prepare_core_s')}) | {num(r, 'size_s')} | {r['status']} | "
            f"{r.get('violations', '-')} | {num(r, 'peak_rss_mb', '{:.0f}')} |"
        )
    advice = [r for r in rows if "advised" in r]
    if advice:
        lines += ["", "| city | violations | prepare again with (size's advice) | violations then |", "|---|---|---|---|"]
        lines += [f"| {r['city']} | {r['violations']} | `{r['advised']}` | {r['after']} |" for r in advice]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cities", nargs="*", type=Path)
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per command (default 600)")
    ap.add_argument("--shared", type=Path, default=SHARED, help=f"folder of the default cities (default {SHARED})")
    ap.add_argument("--grid", type=int, nargs="*", default=[], metavar="K",
                    help="also synthetic K x K grids of bent two-way streets (2 K (K - 1) streets, 4 K (K - 1) directed edges)")
    ap.add_argument("--follow-advice", action="store_true",
                    help="also prepare each city again with the settings size advises, and size it (a second table)")
    ap.add_argument("--memory-gb", type=float, default=4.0, help="address-space cap per command, GB (default 4)")
    args = ap.parse_args(argv)
    cities = args.cities or ([] if args.grid else default_cities(args.shared))
    if not cities and not args.grid:
        print(f"no cities: give GraphML files, or --shared DIR holding cities20/ (looked in {args.shared})", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in args.grid:
            path = Path(tmp) / f"grid{k}x{k}.graphml"
            nx.write_graphml(bent_grid(k), path)
            cities = [*cities, path]
        for path in cities:
            rows.append(city_row(path, Path(tmp), args.timeout, int(args.memory_gb * 2**30), args.follow_advice))
            r = rows[-1]
            print(f"{r['city']}: {r['status']}, prepare {r['prepare_s']:.2f} s, size {r.get('size_s', float('nan')):.2f} s",
                  file=sys.stderr, flush=True)
    print(f"{len(rows)} cities on {os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')}")
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
