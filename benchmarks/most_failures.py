"""How near the generated worst cases of `bench_core.py` come to `skydesign.rules.check.MAX_FAILED`, the
failures of one check after which a check built in pieces (C2, X) stops counting: per case, the most
failures of one check in `certify --method both` of the least design by the paper's method, and whether
every check counted all its instances.

    python benchmarks/most_failures.py                  # the default cases
    python benchmarks/most_failures.py --fans 10000     # only these (any of --cities, --hubs, --coincident, --fans)
"""

from __future__ import annotations

import argparse

from bench_core import coincident_star, fan_star, hub_star, street_city

from skydesign.certify import certify
from skydesign.network import build_network
from skydesign.params import Params
from skydesign.rules.check import MAX_FAILED
from skydesign.sizing import least_design


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cities", type=int, nargs="*", default=None, help="airways of the infeasible street-like city")
    ap.add_argument("--hubs", type=int, nargs="*", default=None, help="hub degrees")
    ap.add_argument("--coincident", type=int, nargs="*", default=None, help="coincident airways")
    ap.add_argument("--fans", type=int, nargs="*", default=None, help="airways of a 0.5° fan")
    args = ap.parse_args()
    chosen = [a for a in (args.cities, args.hubs, args.coincident, args.fans) if a is not None]
    pick = (lambda given, default: given or []) if chosen else (lambda given, default: default)
    cases = ([(f"city {n}", street_city, n) for n in pick(args.cities, [10000, 100000])]
             + [(f"hub {n}", hub_star, n) for n in pick(args.hubs, [1000, 10000])]
             + [(f"coincident {n}", coincident_star, n) for n in pick(args.coincident, [3000])]
             + [(f"fan {n}", fan_star, n) for n in pick(args.fans, [3000, 10000])])
    print(f"a check stops counting after {MAX_FAILED:,} failures")
    print(f"{'case':<18}{'most failures of one check':>28}  rule  counted all")
    for name, make, n in cases:
        cert = certify(least_design(build_network(make(n)), Params())[0], "both")
        most, rule = max((c.n_failed, str(c.rule)) for c in (*cert.checks, *cert.paper_checks))
        print(f"{name:<18}{most:>28,}  {rule:<4}  {cert.counted_all and cert.paper_counted_all}", flush=True)


if __name__ == "__main__":
    main()
