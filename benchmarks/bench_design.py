"""Benchmark of ``skydesign design`` on real city centres: one row per city.

    python benchmarks/bench_design.py [--data DIR] [--helsinki FILE] [--selection greedy|milp] [--compare-milp N]

For each street graph: coverage (share of street junctions within 150 m of the design), r_AW, airways,
km, detour (median / worst route length on the design over the streets), rounds, wall time of
`skydesign.plan.design.design_network` (read, design, size, certify), and whether the design is
certified by the paper's and the exact checks. ``--compare-milp N`` also designs the N smallest cities
with the integer program and prints the coverage gap of the greedy heuristic to it.
"""

from __future__ import annotations

import argparse
import glob
import logging
import statistics
import time
from pathlib import Path

from skydesign.params import Params
from skydesign.plan.design import DesignSettings, NoDesignFound, design_network
from skydesign.plan.select import milp_select

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"  # ../shared/data beside the checkout


def run(path: str, params: Params, settings: DesignSettings) -> dict:
    t0 = time.perf_counter()
    try:
        r = design_network(path, params, settings)
    except NoDesignFound as exc:
        return {"city": Path(path).stem, "error": str(exc), "time_s": time.perf_counter() - t0}
    s = r.summary()
    return {"city": Path(path).stem, "coverage": s["coverage"], "r_AW": params.r_AW, "airways": s["airways"],
            "km": s["airway_km"], "detour_median": s["detour"]["median"], "detour_worst": s["detour"]["worst"],
            "rounds": s["rounds"], "time_s": time.perf_counter() - t0, "certified": r.certified,
            "connected": s["connected"], "corridor_max_m": s["corridor_max_m"]}


def compare_milp(files, ok, params, n, time_limit_s) -> None:
    """Greedy against the integer program on one model: the conflicts (static and learned) of the
    greedy design's last round. The program's optimum is the most junctions any connected selection
    respecting them covers, so ``optimum - greedy`` is the heuristic's gap on that model. Then the
    design driven by the program itself (its own learned conflicts), certified like every design."""
    print("\n| city | chains | greedy (model) | integer program optimum (model) | status | gap (points) | design by the program (certified) |")
    print("|---|---|---|---|---|---|---|")
    for r in sorted(ok, key=lambda r: r["airways"])[:n]:
        f = next(x for x in files if Path(x).stem == r["city"])
        res = design_network(f, params)
        J = res.problem.cover.shape[1]
        opt = milp_select(res.problem, time_limit_s)
        g = res.selection.covered / J
        o = opt.covered / J
        m = run(f, params, DesignSettings(selection="milp", milp_time_s=time_limit_s / 3))
        mc = f"{100 * m['coverage']:.1f} %" if "coverage" in m else "none found"
        print(f"| {r['city']} | {res.problem.n_chains} | {100 * g:.1f} % | {100 * o:.1f} % | {opt.status} | {100 * (o - g):+.1f} | {mc} |", flush=True)


#: (r_AW, corridor, coverage radius) of ``--variants``, metres.
VARIANTS = ((3.0, 15.0, 150.0), (6.0, 10.0, 100.0), (12.0, 15.0, 150.0), (15.0, 15.0, 300.0), (9.0, 30.0, 150.0))


def variants(files) -> int:
    """Every city at every variant: one line each, then how many were designed and certified."""
    from skydesign.plan.streets import read_streets

    good = total = 0
    for f in files:
        streets = read_streets(f)
        for r_AW, corridor, radius in VARIANTS:
            total += 1
            t0 = time.perf_counter()
            try:
                r = design_network(None, Params(r_AW=r_AW), DesignSettings(corridor_m=corridor, coverage_radius_m=radius), streets=streets)
            except NoDesignFound as exc:
                print(f"{Path(f).stem} r_AW={r_AW:g} corridor={corridor:g} radius={radius:g}: no design ({exc})", flush=True)
                continue
            good += bool(r.certified)
            print(f"{Path(f).stem} r_AW={r_AW:g} corridor={corridor:g} radius={radius:g}: coverage {100 * r.coverage:.1f} %, "
                  f"{r.sizing.design.network.n_airways} airways, certified {r.certified}, {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"\n{good}/{total} designed and certified")
    return 0 if good == total else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DATA / "cities20"))
    ap.add_argument("--helsinki", default=str(DATA / "helsinki_center_drive.graphml"))
    ap.add_argument("--selection", default="greedy", choices=["greedy", "milp"])
    ap.add_argument("--compare-milp", type=int, default=0, help="also run the integer program on the N smallest cities")
    ap.add_argument("--milp-time", type=float, default=60.0, help="time limit of one integer program (s)")
    ap.add_argument("--variants", action="store_true",
                    help="instead: design every city at the VARIANTS (r_AW, corridor, coverage radius) and count the certified")
    args = ap.parse_args(argv)
    logging.getLogger("skydesign").setLevel(logging.ERROR)
    files = sorted(glob.glob(str(Path(args.data) / "*.graphml")))
    if args.helsinki and Path(args.helsinki).exists():
        files.append(args.helsinki)
    params = Params(r_a=3.0, r_AW=9.0, h_AW=9.0)
    if args.variants:
        return variants(files)
    settings = DesignSettings(selection=args.selection)
    print("| city | coverage | r_AW (m) | airways | km | detour median / worst | corridor max (m) | rounds | time (s) | certified |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for f in files:
        row = run(f, params, settings)
        rows.append(row)
        if "error" in row:
            print(f"| {row['city']} | no design: {row['error']} | | | | | | | {row['time_s']:.1f} | no |", flush=True)
            continue
        print(f"| {row['city']} | {100 * row['coverage']:.1f} % | {row['r_AW']:g} | {row['airways']} | {row['km']:.2f} | "
              f"{row['detour_median']:.2f} / {row['detour_worst']:.2f} | {row['corridor_max_m']:.1f} | {row['rounds']} | "
              f"{row['time_s']:.1f} | {'yes' if row['certified'] and row['connected'] else 'NO'} |", flush=True)
    ok = [r for r in rows if "error" not in r]
    cov = [r["coverage"] for r in ok]
    print(f"\n{len(ok)}/{len(rows)} designed and certified; coverage median {100 * statistics.median(cov):.1f} %, "
          f"least {100 * min(cov):.1f} %; time median {statistics.median(r['time_s'] for r in rows):.1f} s, "
          f"most {max(r['time_s'] for r in rows):.1f} s")
    if args.compare_milp:
        compare_milp(files, ok, params, args.compare_milp, args.milp_time)
    return 0 if len(ok) == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
