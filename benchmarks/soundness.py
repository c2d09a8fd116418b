"""Soundness at scale: random networks near their bounds, certified by skydesign, judged by the oracle.

    python benchmarks/soundness.py --cases 5000 --seed 0 [--out soundness-counterexamples]

The cases and the oracle are those of ``tests/oracle.py`` (see its docstring). A case where a method
certifies a design whose volumes the oracle finds within ``r_a`` of each other is a counterexample: it
is written as GraphML (with the design and the parameters as attributes) so that
``skydesign certify FILE --method paper|exact`` reproduces it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracle import judge, random_design  # noqa: E402


def save_case(path: Path, design) -> None:
    """The design as GraphML: positions, r_IT, h_IT, r_IS and the parameters (certify reads it)."""
    import networkx as nx

    net = design.network
    G = nx.Graph(**{k: float(v) for k, v in design.params.to_dict().items()})
    for i, node in enumerate(net.node_ids):
        x, y, z = (float(c) for c in net.xyz[i])
        G.add_node(node, x=x, y=y, z=z, r_IT=float(design.r_IT[i]), h_IT=float(design.h_IT[i]))
    for e, (a, b) in enumerate(net.edges):
        G.add_edge(net.node_ids[a], net.node_ids[b], r_IS=float(design.r_IS[e]))
    nx.write_graphml(G, path)


def main(argv=None) -> int:
    import logging

    logging.getLogger("skydesign").setLevel(logging.ERROR)  # from_arrays warns on unit-scale networks
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="soundness-counterexamples", help="folder for counterexample GraphML files")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    counts = {"cases": 0, "paper": 0, "exact": 0, "both": 0, "counterexamples": 0}
    by_family: dict[str, list[int]] = {}
    margin = {"paper": math.inf, "exact": math.inf}
    rel = {"paper": math.inf, "exact": math.inf}
    t0 = time.perf_counter()
    for c in range(args.cases):
        design, case = random_design(rng)
        j = judge(design, case.family)
        counts["cases"] += 1
        counts["paper"] += j.paper
        counts["exact"] += j.exact
        counts["both"] += j.exact  # method both: the exact check decides
        fam = by_family.setdefault(case.family, [0, 0, 0])
        fam[0] += 1
        fam[1] += j.paper
        fam[2] += j.exact
        for m, ok in (("paper", j.paper), ("exact", j.exact)):
            if ok:
                margin[m] = min(margin[m], j.clearance_m - j.r_a)
                rel[m] = min(rel[m], (j.clearance_m - j.r_a) / j.r_a)
        if j.counterexample:
            counts["counterexamples"] += 1
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            path = out / f"case_{args.seed}_{c}.graphml"
            save_case(path, design)
            print(f"COUNTEREXAMPLE case {c} ({case.family}): paper={j.paper} exact={j.exact} "
                  f"clearance {j.clearance_m:.6g} m <= r_a = {j.r_a:.6g} m ({j.worst}); saved {path}", flush=True)
    wall = time.perf_counter() - t0
    print(f"soundness: {counts['cases']} cases (seed {args.seed}) in {wall:.1f} s")
    print(f"  certified: paper {counts['paper']}, exact {counts['exact']}, both {counts['both']}")
    for fam, (n, p, e) in sorted(by_family.items()):
        print(f"    {fam:<10} {n:>6} cases, paper {p:>6}, exact {e:>6}")
    print(f"  counterexamples: {counts['counterexamples']}")
    for m in ("paper", "exact"):
        if math.isfinite(margin[m]):
            print(f"  least margin (oracle clearance - r_a) over {m}-certified cases: {margin[m]:.6g} m ({rel[m]:.3g} r_a)")
    return 1 if counts["counterexamples"] else 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
