"""Mutation run: loosen every safety bound and strict comparison by 1 %, count the mutants the tests kill.

    python benchmarks/mutation.py                 # every mutant, one worker (~10 min on 2 loaded cores)
    python benchmarks/mutation.py --jobs 2 --only X-bound X-strict
    python benchmarks/mutation.py --list          # the mutants: id, location, expression -> mutant

Each mutant rewrites one expression inside one function of the checking code (the propositions,
certify's rule X, the geometry distances and volumes, sizing, capacity and exact sizing) in the
direction that makes the checker accept more, or the sizing return less:

- a bound ``b`` becomes ``0.99 * b`` (``r_a``, ``r_a + (D_i + D_j)/2``, ``r_a / sin(θ/2)``, the margin);
- a measured distance ``d`` becomes ``1.01 * d`` (segment distances, clearances, gaps);
- a strict rule becomes non-strict (``>`` to ``>=``, or the rule's ``strict`` flag to False);
- a shape is shrunk by 1 % (carriageway width, intersection and connector radii, heights).

The expression is found by its source text (``ast.unparse``-normalised) inside the named function, so
the mutants survive reformatting; a mutant whose expression is no longer found is reported as
``stale`` and the run fails (the list below must follow the code). Every mutant is applied to a
temporary copy of the package and the test subset is run against it with ``pytest -x`` (the copy
first on ``PYTHONPATH``, hypothesis seeded), after a baseline run on the unmutated copy, which must
pass. A mutant is killed when the tests fail. The run prints
one row per mutant and the score, and exits 1 if any mutant survived or is stale.
"""

from __future__ import annotations

import argparse
import ast
import functools
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "skydesign"
#: Test stages run against each mutant, in order, each with ``pytest -x``; the first that fails kills it
#: (the boundary tests first: they are the fast ones).
STAGES = (("tests/test_boundaries.py",),
          ("tests/test_propositions.py", "tests/test_geometry.py", "tests/test_sizing.py"))


@dataclass(frozen=True)
class Mutant:
    """Replace expression ``old`` (every occurrence) by ``new`` inside ``function`` of ``module`` (the
    module that defines it, found by `_module_of`).

    ``old == "strict"`` stands for the ``strict`` argument (the fifth) of every ``Check(...)`` call.
    """

    id: str
    function: str
    old: str
    new: str
    module: str = ""

    @property
    def location(self) -> str:
        return f"{self.module}:{self.function}"


def _scale(mid, function, expr, factor):
    return Mutant(mid, function, expr, f"{factor} * ({expr})")


@functools.cache
def _defined_in() -> dict[str, list[str]]:
    """Each top-level function or class name of the package: the modules (paths under skydesign/) defining it."""
    where: dict[str, list[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for n in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(n, (ast.FunctionDef, ast.ClassDef)):
                where.setdefault(n.name, []).append(str(path.relative_to(PACKAGE)))
    return where


def _module_of(function: str) -> str:
    """The module (path under skydesign/) that defines the top-level function or class of ``function``."""
    name = function.split(".")[0]
    found = _defined_in().get(name, [])
    if len(found) != 1:
        raise LookupError(f"{name!r} is defined in {found or 'no module'}")
    return found[0]


def _mutants() -> list[Mutant]:
    lo, hi = 0.99, 1.01
    s = _scale
    listed = [
        # --- the comparison every paper rule shares
        Mutant("check-strict", "Check.passed", "self.actual > self.required", "self.actual >= self.required"),
        Mutant("check-nonstrict", "Check.passed", "self.actual >= self.required", "self.actual >= 0.99 * self.required"),
        # --- P1, P4, P3
        s("P1-bound", "p1_isolation_strip", "design.params.r_a", lo),
        Mutant("P1-strict", "p1_isolation_strip", "strict", "False"),
        s("P4-bound", "p4_required", "r_a / np.maximum(sin_half, MIN_SIN_HALF)", lo),
        Mutant("P4-strict", "p4_connection", "strict", "False"),
        s("P3-bound", "p3_required", "np.hypot(np.maximum(w_j, w_k), A / (2.0 * np.maximum(sin_half, MIN_SIN_HALF)))", lo),
        s("P3-A", "p3_required", "r_a + (D_j + D_k) / 2.0", lo),
        s("P3-r_a", "p3_required", "r_a", lo),
        s("P3-diagonals", "p3_required", "(D_j + D_k) / 2.0", lo),
        Mutant("P3-max-w", "p3_required", "np.maximum(w_j, w_k)", "np.minimum(w_j, w_k)"),
        Mutant("P3-strict", "p3_intersection", "strict", "False"),
        # --- C4, T, V
        s("C4-bound", "c4_turning", "design.params.r_t", lo),
        Mutant("C4-strict", "c4_turning", "strict", "False"),
        s("T-bound", "t_mouth", "design.w[airway]", lo),
        s("V-level-bound", "v_required", "r_a + D_v / 2.0", lo),
        Mutant("V-fit-bound", "v_required", "np.where(with_level, r_a + D_v / 2.0, D_v / 2.0)",
               "np.where(with_level, r_a + D_v / 2.0, 0.99 * (D_v / 2.0))"),
        Mutant("V-level-strict", "v_connector", "strict", "False"),
        s("V-stacked-bound", "v_stacked", "design.params.r_a", lo),
        Mutant("V-stacked-strict", "v_stacked", "strict", "False"),
        # --- C1
        s("C1-level-bound", "c1_required", "r_IT[u] + r_IT[v] + design.params.r_a", lo),
        s("C1-vertical-bound", "c1_required", "(h_IT[u] + h_IT[v]) / 2.0 + design.params.r_a", lo),
        Mutant("C1-strict", "c1_fit", "strict", "False"),
        # --- C2
        s("C2-reach", "c2_candidates", "design.r_IT[i] + design.r_IT[j] + r_a", lo),
        s("C2-clearance", "c2_pairs", "prism_clearance(d_xy - design.r_IT[i] - design.r_IT[j], gap)", hi),
        s("C2-bound", "c2_intersections", "design.params.r_a", lo),
        Mutant("C2-strict", "c2_intersections", "strict", "False"),
        # --- C3
        s("C3-reach", "c3_candidates", "design.r_IT[v] + design.reach[e] + r_a", lo),
        s("C3-airway-reach", "c3_pairs", "design.reach[e]", lo),
        s("C3-clearance", "c3_pairs", "prism_clearance(d_xy - design.r_IT[v] - design.reach[e], gap)", hi),
        s("C3-bound", "c3_intersection_airway", "design.params.r_a", lo),
        Mutant("C3-strict", "c3_intersection_airway", "strict", "False"),
        # --- P2
        s("P2-reach", "p2_pairs", "design.D / 2.0 + r_a / 2.0", lo),
        s("P2-distance", "p2_pairs", "segment_distance(p0, p1, q0, q1)", hi),
        s("P2-bound", "p2_airways", "design.params.r_a + (design.D[i] + design.D[j]) / 2.0", lo),
        Mutant("P2-strict", "p2_airways", "strict", "False"),
        # --- geometry: distances, candidates, volumes
        s("segment-distance", "segment_distance", "np.linalg.norm(closest, axis=1)", hi),
        s("interval-gap", "interval_gap", "np.maximum(0.0, np.maximum(lo1 - hi2, lo2 - hi1))", hi),
        s("prism-clearance", "prism_clearance", "np.hypot(np.maximum(d_2d, 0.0), np.maximum(gap_z, 0.0))", hi),
        s("airway-z-half", "airway_z_range", "design.params.h_AW / 2.0", lo),
        s("volume-z-half", "volumes", "design.params.h_AW / 2", lo),
        s("intersection-height", "volumes", "design.h_IT / 2", lo),
        s("connector-top", "volumes", "design.h_IT[high] / 2", hi),
        s("connector-bottom", "volumes", "design.h_IT[low] / 2", hi),
        s("connector-radius", "volumes", "design.D[vert] / 2.0", lo),
        s("intersection-radius", "volumes", "design.r_IT.astype(float)", lo),
        s("carriageway-width", "carriageway_strips", "design.r_AW", lo),
        s("carriageway-inner-edge", "carriageway_strips", "design.r_IS / 2.0", lo),
        s("cut-radius-start", "carriageway_strips", "design.r_IT[net.edges[:, 0]]", hi),
        s("cut-radius-end", "carriageway_strips", "design.r_IT[net.edges[:, 1]]", hi),
        s("cut-reach", "Strips.reach", "np.sqrt(np.maximum(r * r - offset * offset, 0.0))", hi),
        s("cut-chord-vertices", "_end_points", "r[owner]", hi),
        s("strip-point-distance", "Strips.point_distance", "np.where(inside, 0.0, best)", hi),
        s("disk-disk-distance", "footprint_distance", "gap - vol.radius[i[both]] - vol.radius[j[both]]", hi),
        s("disk-strip-distance", "footprint_distance", "d - vol.radius[disk]", hi),
        s("strip-strip-distance", "footprint_distance", "shapely.distance(vol.polygon[i[none]], vol.polygon[j[none]])", hi),
        # --- rule X and the exact method's own checks
        s("X-bound", "x_rows", "design.params.r_a", lo),
        Mutant("X-strict", "x_rows", "strict", "False"),
        s("exact-T-bound", "t_all_mouths", "design.w[airway]", lo),
        s("exact-V-fit-bound", "v_fit", "design.D[airway] / 2.0", lo),
        # --- sizing: the least design sits at bound + margin
        s("size-P1-margin", "least_strips", "params.margin", lo),
        s("size-P1-bound", "least_strips", "params.r_a + params.margin", lo),
        s("size-P4-bound", "least_strips", "p4_required(params.r_a, sin_half)", lo),
        s("size-P3-bound", "_p3_terms", "p3_required(params.r_a, w[j], w[k], D[j], D[k], rules.p3_sin)", lo),
        s("size-P3-margin", "_p3_terms", "params.margin", lo),
        s("size-margin", "node_radii", "params.margin", lo),
        s("size-C4-bound", "node_radii", "np.full(int(rules.c4.sum()), params.r_t + params.margin)", lo),
        s("size-T-bound", "node_radii", "w[rules.t_airway]", lo),
        s("size-V-bound", "node_radii", "v_required(params.r_a, D[rules.v_airway], rules.v_with_level)", lo),
        s("size-h_IT-stacked", "least_h_IT", "params.r_a + params.margin", lo),
        replace(s("size-width-margin", "_widest", "params.margin", lo), module="sizing/result.py"),
        # --- capacity (widest r_AW): every limit loosened
        s("cap-P3-bound", "_RadiusAt.at", "p3_required(p.r_a, wj, wk, Dj, Dk, sin[i])", lo),
        s("cap-margin", "_RadiusAt.at", "p.margin", lo),
        s("cap-C4-bound", "_RadiusAt.at", "p.r_t", lo),
        s("cap-T-bound", "_RadiusAt.at", "r_AW[q] + r_IS[ta[i]] / 2", lo),
        s("cap-V-bound", "_RadiusAt.at", "v_required(p.r_a, Dv, vl[i])", lo),
        s("cap-C1-bound", "_c1_limits.c1_ok", "radius.at(u[s], r) + radius.at(v[s], r) + params.r_a", lo),
        s("cap-P2-bound", "_spacing_limits.p2_ok",
          "params.r_a + (np.hypot(params.h_AW, 2 * r + r_IS[i[s]]) + np.hypot(params.h_AW, 2 * r + r_IS[j[s]])) / 2", lo),
        s("cap-C2-bound", "_c2_clear", "params.r_a", lo),
        s("cap-C3-bound", "_spacing_limits.c3_ok", "params.r_a", lo),
        s("cap-C3-reach", "_spacing_limits.c3_ok", "np.where(vertical[e], np.hypot(params.h_AW, 2 * r + r_IS[e]) / 2, r + r_IS[e] / 2)", lo),
        # --- exact sizing: least radius with clearance r_a + margin
        s("exact-size-r_a", "exact_radii", "p.r_a + p.margin", lo),
        Mutant("exact-size-margin", "exact_radii", "p.r_a + p.margin", "p.r_a + 0.99 * p.margin"),
        s("exact-size-T", "exact_radii", "design.w[airway]", lo),
        s("exact-size-C4", "exact_radii", "np.where(turning, p.r_t + p.margin, 0.0)", lo),
        s("exact-size-V", "exact_radii", "v_required(p.r_a, design.D[vair], vlevel)", lo),
        s("exact-size-width", "_half_strips", "np.repeat(design.r_AW[he.airway], 2)", lo),
        s("exact-size-inner-edge", "_half_strips", "np.repeat(design.r_IS[he.airway] / 2.0, 2)", lo),
        Mutant("exact-size-bracket", "exact_radii", "np.where(todo, high, lo)", "np.where(todo, low, lo)"),
    ]
    return [m if m.module else replace(m, module=_module_of(m.function)) for m in listed]


# --------------------------------------------------------------------------- applying a mutant
def _norm(text: str) -> str:
    return ast.unparse(ast.parse(text, mode="eval").body)


def _find_function(tree: ast.Module, qualname: str) -> ast.AST:
    node: ast.AST = tree
    for part in qualname.split("."):
        found = [n for n in ast.walk(node) if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name == part]
        if not found:
            raise LookupError(f"no function or class {part!r}")
        node = found[0]
    return node


class _Replace(ast.NodeTransformer):
    def __init__(self, old: str, new: str):
        self.old, self.new, self.count = old, _norm(new), 0

    def visit(self, node):
        if self.old == "strict":
            if isinstance(node, ast.Call) and ast.unparse(node.func) in ("Check", "P.Check") and len(node.args) >= 5:
                node.args[4] = ast.parse(self.new, mode="eval").body
                self.count += 1
        elif isinstance(node, ast.expr) and ast.unparse(node) == self.old:
            self.count += 1
            return ast.copy_location(ast.parse(self.new, mode="eval").body, node)
        return self.generic_visit(node)


def mutated_source(source: str, mutant: Mutant) -> str:
    """The module's source with the mutant applied; raises LookupError when it does not apply."""
    tree = ast.parse(source)
    func = _find_function(tree, mutant.function)
    old = mutant.old if mutant.old == "strict" else _norm(mutant.old)
    replacer = _Replace(old, mutant.new)
    for field, value in ast.iter_fields(func):
        if isinstance(value, list):
            setattr(func, field, [replacer.visit(v) if isinstance(v, ast.AST) else v for v in value])
    if not replacer.count:
        raise LookupError(f"{mutant.old!r} not found")
    return ast.unparse(ast.fix_missing_locations(tree))


# --------------------------------------------------------------------------- running the tests
def _copy_package(dest: Path) -> Path:
    shutil.copytree(PACKAGE, dest / "skydesign", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def run_tests(copy: Path, stages, timeout_s: float) -> tuple[bool, float]:
    """(every stage passed, seconds) with the package copy first on the path."""
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    t0 = time.perf_counter()
    for tests in stages:
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--hypothesis-seed=0",
               "--rootdir", str(ROOT), *[str(ROOT / t) for t in tests]]
        try:
            proc = subprocess.run(cmd, check=False, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return False, time.perf_counter() - t0  # a hang is a failure of the tests: killed
        if proc.returncode != 0:
            return False, time.perf_counter() - t0
    return True, time.perf_counter() - t0


def _check_copy_is_imported(copy: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, "-c", "import skydesign; print(skydesign.__file__)"], cwd=copy, env=env,
                         capture_output=True, text=True, check=True).stdout.strip()
    if not Path(out).resolve().is_relative_to(copy.resolve()):
        sys.exit(f"mutation: the tests would import {out}, not the mutated copy in {copy}")


def _worker(mutants: list[Mutant], stages, timeout_s: float, report) -> None:
    with tempfile.TemporaryDirectory(prefix="skydesign-mutant-") as tmp:
        copy = _copy_package(Path(tmp))
        _check_copy_is_imported(copy)
        for m in mutants:
            target = copy / "skydesign" / m.module
            original = (PACKAGE / m.module).read_text(encoding="utf-8")
            try:
                target.write_text(mutated_source(original, m), encoding="utf-8")
            except LookupError as exc:
                report(m, "stale", 0.0, str(exc))
                continue
            passed, seconds = run_tests(copy, stages, timeout_s)
            target.write_text(original, encoding="utf-8")
            report(m, "survived" if passed else "killed", seconds, "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="mutant ids to run (default: all)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--jobs", type=int, default=1, help="parallel workers (each with its own copy)")
    ap.add_argument("--tests", nargs="*", help="test files run against each mutant, as one stage "
                    "(default: the boundary tests, then the proposition, geometry and sizing tests)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds before a test run counts as killed")
    args = ap.parse_args(argv)
    mutants = _mutants()
    if args.only:
        unknown = set(args.only) - {m.id for m in mutants}
        if unknown:
            ap.error(f"unknown mutant id(s): {', '.join(sorted(unknown))}")
        mutants = [m for m in mutants if m.id in args.only]
    if args.list:
        for m in mutants:
            print(f"{m.id:24s} {m.location:36s} {m.old}  ->  {m.new}")
        return 0
    stages = (tuple(args.tests),) if args.tests else STAGES
    print(f"{len(mutants)} mutants; tests: {' then '.join(' '.join(st) for st in stages)}")
    print(f"{'mutant':24s} {'location':36s} {'result':9s} {'s':>6s}")
    results: dict[str, str] = {}

    def report(m: Mutant, status: str, seconds: float, note: str) -> None:
        results[m.id] = status
        print(f"{m.id:24s} {m.location:36s} {status:9s} {seconds:6.1f} {note}", flush=True)

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="skydesign-mutant-") as tmp:  # the unmutated code must pass
        copy = _copy_package(Path(tmp))
        _check_copy_is_imported(copy)
        passed, seconds = run_tests(copy, stages, args.timeout)
    print(f"{'(none: baseline)':24s} {'':36s} {'passed' if passed else 'FAILED':9s} {seconds:6.1f}", flush=True)
    if not passed:
        print("mutation: the tests fail on the unmutated code; fix them first")
        return 2
    jobs = max(1, args.jobs)
    chunks = [mutants[i::jobs] for i in range(jobs)]
    with ThreadPoolExecutor(jobs) as pool:
        for f in [pool.submit(_worker, c, stages, args.timeout, report) for c in chunks]:
            f.result()
    killed = sum(s == "killed" for s in results.values())
    bad = sorted(k for k, s in results.items() if s != "killed")
    print(f"score: {killed}/{len(mutants)} mutants killed ({100.0 * killed / max(len(mutants), 1):.1f} %) "
          f"in {time.perf_counter() - t0:.0f} s")
    if bad:
        print("not killed: " + ", ".join(f"{k} ({results[k]})" for k in bad))
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
